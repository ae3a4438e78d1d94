"""Aggregation towards the k nearest neighbours (AGGREGATION_NEIGHBOURS), the paper's
"towards its nearest neighbors", the same in every neighbourhood layout."""

import numpy as np
import pytest

import behaviors as b
import config
import flocking_sim as fs
from batch import run_batch


def _brute_nearest_sum(dist, pos, k, sensing_range):
    """sum of p_j over each robot's k nearest neighbours in range (ties at the k-th all
    count), by a loop over the distance matrix ``dist`` (inf on the diagonal)."""
    n = len(pos)
    total, count = np.zeros((n, 2)), np.zeros(n)
    for i in range(n):
        near = np.flatnonzero(dist[i] <= sensing_range)
        if len(near) == 0:
            continue
        kth = np.sort(dist[i, near])[min(k, len(near)) - 1]
        chosen = near[dist[i, near] <= kth]
        total[i], count[i] = pos[chosen].sum(axis=0), len(chosen)
    return total, count


@pytest.mark.parametrize("seed", range(12))
def test_nearest_sum_is_the_k_nearest_in_range_in_both_layouts(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 40))
    pos = rng.uniform(0, 6, (n, 2))
    if seed % 3 == 0:
        pos = np.round(pos * 2) / 2          # a lattice: many ties at the k-th distance
    k = int(rng.integers(1, 8))
    dense = b.neighbourhood(pos, 3.5, 0.5)
    sparse = b.sparse_neighbourhood(pos, 3.5, 0.5)
    expected, count = _brute_nearest_sum(dense.dist, pos, k, 3.5)
    for nb in (dense, sparse):
        total, got = nb.nearest_sum(k, pos)
        np.testing.assert_array_equal(got, count)
        np.testing.assert_allclose(total, expected, rtol=1e-12, atol=1e-12)
    assert (count >= np.minimum(k, dense.count)).all()


def test_k_at_least_every_neighbour_is_aggregation_to_all_in_range():
    pos = np.random.default_rng(1).uniform(0, 5, (15, 2))
    nb = b.neighbourhood(pos, 3.5, 0.5)
    np.testing.assert_array_equal(b.aggregation_velocity(nb, 0.5, 14),
                                  b.aggregation_velocity(nb, 0.5, 0))


def test_one_nearest_neighbour_pulls_towards_it_alone():
    """A robot with a near neighbour on its right and three far ones on its left goes
    left with all in range and right with k = 1."""
    pos = np.array([[5.0, 5.0], [6.0, 5.0], [2.5, 5.0], [2.5, 5.5], [2.5, 4.5]])
    nb = b.neighbourhood(pos, 3.5, 0.5)
    assert b.aggregation_velocity(nb, 0.5, 0)[0, 0] < -0.9
    np.testing.assert_allclose(b.aggregation_velocity(nb, 0.5, 1)[0], [1.0, 0.0])


def test_k_nearest_runs_alone_and_batched_are_bitwise_equal():
    cfg = config.load_config(overrides={"robots": 12, "aggregation_neighbours": 4,
                                        "max_time": 8.0})
    batched = run_batch(cfg, [3, 4], record=True)
    for seed, result in zip([3, 4], batched):
        alone = fs.run(cfg, seed=seed)
        np.testing.assert_array_equal(alone.trajectory["positions"],
                                      result.trajectory["positions"])
    plain = fs.run(cfg.replace(aggregation_neighbours=0), seed=3).trajectory["positions"]
    assert not np.array_equal(plain, batched[0].trajectory["positions"])
