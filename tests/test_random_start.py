"""The paper's experiment: random starts anywhere in the free space, robots that
explore until they sense something to steer by, a seed from the clock."""

import os

import numpy as np
import pytest

import behaviors as b
import config
import flocking_sim as fs

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_the_default_start_is_the_whole_arena():
    cfg = config.load_config()
    assert cfg.start_region == cfg.arena


def test_random_starts_cover_the_free_space():
    """Over many seeds, the start density is uniform over the free space: each cell of a
    5 x 5 grid holds robots in proportion to its free area (within 4 sigma), none
    overlaps another, and each clears walls and obstacles by START_CLEARANCE."""
    cfg = config.load_config(overrides={"robots": 30})
    world = fs.make_world(cfg)
    starts = []
    for seed in range(60):
        pos = fs.place_robots(cfg, world, np.random.default_rng(seed))
        d = np.hypot(*(pos[:, None] - pos[None]).transpose(2, 0, 1))
        assert d[np.triu_indices(len(pos), 1)].min() >= 2 * cfg.radius
        assert fs._clearances(pos, world, cfg.radius).min() >= cfg.start_clearance > 0
        starts.append(pos)
    starts = np.concatenate(starts)
    # Free area per cell, from a fine sample of points where a robot fits.
    grid = np.random.default_rng(99).uniform(0, 10, (200_000, 2))
    free = grid[fs._clearances(grid, world, cfg.radius) >= cfg.start_clearance]
    cells = lambda p: np.minimum((p // 2.0).astype(int), 4) @ np.array([5, 1])  # noqa: E731
    share = np.bincount(cells(free), minlength=25) / len(free)
    counts = np.bincount(cells(starts), minlength=25)
    expected = share * len(starts)
    sigma = np.sqrt(expected * (1 - share)) + 1.0
    assert np.all(np.abs(counts - expected) <= 4 * sigma), (counts, expected.round())
    assert (counts > 0).sum() == (share > 0).sum()


def test_a_lone_robot_far_from_every_landmark_finds_the_route():
    """One robot in the lower-left corner, 7 m from the nearest landmark: it wanders,
    senses a landmark and reaches the target. Seed 4 arrives soonest of seeds 0-7
    (experiments/statistical_checks.py runs them all)."""
    check_lone_robot(seed=4)


def check_lone_robot(seed):
    """Returns the summary of the run with wandering."""
    far = config.load_config(overrides={"robots": 1, "seed": seed,
                                        "start_region": [0.5, 1.0, 0.5, 1.0]})
    result = fs.run(far, record=False)
    assert result.summary["success"], result.summary
    # Without wandering it stays where it started: nothing to steer by. It comes to rest
    # within 5 s, and stays.
    still = fs.run(far.replace(weight_wandering=0.0, max_time=10.0), record=True)
    assert not still.summary["success"]
    path = still.trajectory["positions"][:, 0]
    assert np.hypot(*(path[-1] - path[0])) < 1.0
    assert np.array_equal(path[-100], path[-1])
    return result.summary


def test_only_robots_with_nothing_to_steer_by_wander():
    rng = np.random.default_rng(1)
    pos = np.array([[1.0, 1.0], [9.0, 9.0], [9.5, 9.0]])
    vel = np.array([[0.1, 0.0], [0.0, 0.1], [0.0, 0.0]])
    nb = b.neighbourhood(pos, 3.5, 0.5)
    attractor = np.array([[np.nan, np.nan], [5.0, 5.0], [np.nan, np.nan]])
    out = b.wandering_velocity(nb, vel, attractor, 0.02, rng)
    assert np.allclose(np.hypot(*out[[0, 2]].T), 1.0)
    assert np.array_equal(out[1], [0.0, 0.0])
    # A moving robot keeps its heading within the drift; one at rest goes anywhere.
    assert abs(np.arctan2(out[0, 1], out[0, 0])) <= 0.02


def test_the_quarter_start_is_a_scenario():
    cfg = config.load_config(os.path.join(ROOT, "experiments", "scenarios",
                                          "quarter_start.toml"))
    assert cfg.start_region == (0.4, 4.4, 6.4, 9.6)


def test_a_seed_from_the_clock_is_recorded():
    a = config.load_config(sets=["seed=\"time\""])
    assert isinstance(a.seed, int) and a.seed >= 0
    summary = fs.run(a.replace(robots=2, max_time=0.05), record=False).summary
    assert summary["seed"] == a.seed           # the run can be repeated with --seed


def test_the_run_counts_the_robots_in_the_target_region():
    cfg = config.load_config(overrides={"robots": 4, "max_time": 0.02,
                                        "start_region": [6.6, 8.6, 1.5, 3.5],
                                        "completion": "all"})
    result = fs.run(cfg, record=True)
    pos = result.trajectory["positions"][-1]
    inside = int((np.hypot(*(pos - cfg.target).T) <= cfg.target_region_radius).sum())
    assert result.summary["robots_in_target_region"] == inside
    assert 0 < inside <= 4
