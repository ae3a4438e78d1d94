"""Every kernel in kernels.py against the obvious form of what it computes, bit for bit."""

import ast
import math
import pathlib

import numpy as np
import pytest
from scipy.spatial.distance import pdist as scipy_pdist, squareform

import kernels as k

ROOT = pathlib.Path(__file__).resolve().parent.parent


def _positions(rng, n, batch=()):
    """Positions at mixed scales and signs, so roundings differ from pair to pair."""
    shape = batch + (n, 2)
    return rng.uniform(-1.0, 1.0, shape) * rng.choice([1e-3, 1.0, 7.0, 1e3], size=shape)


@pytest.mark.parametrize("n", [0, 1, 2, 3, 5, 17, 30, 100, 151])
def test_pdist_gives_scipys_bits(n):
    rng = np.random.default_rng(n)
    for _ in range(5):
        pos = _positions(rng, n)
        assert np.array_equal(k.pdist(pos), scipy_pdist(pos))


def test_pdist_on_awkward_inputs_gives_scipys_bits():
    rng = np.random.default_rng(1)
    strided = rng.uniform(0, 10, size=(20, 4))[:, ::2]          # not contiguous
    fortran = np.asfortranarray(rng.uniform(0, 10, size=(20, 2)))
    tiny = rng.uniform(-1, 1, size=(12, 2)) * 1e-160             # squares underflow
    huge = rng.uniform(-1, 1, size=(12, 2)) * 1e200              # squares overflow
    same = np.array([[1.0, 2.0], [1.0, 2.0], [-0.0, 0.0], [0.0, -0.0]])
    for pos in (strided, fortran, tiny, huge, same):
        with np.errstate(over="ignore", under="ignore"):
            assert np.array_equal(k.pdist(pos), scipy_pdist(pos))
    # Other dimensions and dtypes are scipy's own pdist.
    for pos in (rng.uniform(0, 1, (9, 3)), rng.integers(-5, 5, (9, 2)),
                rng.uniform(0, 1, (9, 2)).astype(np.float32)):
        assert np.array_equal(k.pdist(pos), scipy_pdist(pos))


@pytest.mark.parametrize("n", [0, 1, 2, 9, 40])
def test_square_distances_is_squareform_with_inf_on_the_diagonal(n):
    pos = np.random.default_rng(n).random((n, 2)) * 4
    got = k.square_distances(k.pdist(pos), n)
    expected = squareform(scipy_pdist(pos)) if n > 1 else np.zeros((n, n))
    np.fill_diagonal(expected, np.inf)
    assert got.shape == (n, n) and np.array_equal(got, expected)


@pytest.mark.parametrize("n", [3, 15, 16, 70])
def test_pair_squares_and_distances_are_bitwise_pdist(n):
    """Both ways of forming differences (broadcast below OUTER_BY_MATMUL robots, a
    matrix product from it) give exactly scipy's pdist distances."""
    rng = np.random.default_rng(n)
    pos = _positions(rng, n, (4,))
    dist = k.pair_distances(pos)
    squares = k.pair_squares(pos)
    for b in range(4):
        expected = squareform(scipy_pdist(pos[b]))
        assert np.array_equal(dist[b], expected)
        assert np.array_equal(np.sqrt(squares[b]), expected)
    out, scratch = np.empty((4, n, n)), np.empty((4, n, n))
    assert k.pair_squares(pos, out, scratch) is out and np.array_equal(out, squares)
    x = pos[..., 0]
    assert np.array_equal(k.differences(x, np.empty((4, n, n))),
                          x[..., :, None] - x[..., None, :])


def test_square_thresholds_decide_exactly_as_the_square_root():
    """s <= square_threshold(r) exactly when sqrt(s) <= r (and < r when strict),
    checked at the threshold and the doubles next to it."""
    rng = np.random.default_rng(5)
    for r in [3.5, 0.5, 0.21, 1.0, 2.0, 1e-3, 123.456, *rng.uniform(0.01, 50, 20)]:
        for strict in (False, True):
            s = k.square_threshold(r, strict)
            inside = (lambda v: math.sqrt(v) < r) if strict else (lambda v: math.sqrt(v) <= r)
            assert inside(s) and not inside(math.nextafter(s, math.inf))
    assert k.square_threshold(0.0) == 0.0 and k.square_threshold(0.0, True) < 0
    assert k.square_threshold(-1.0) == -math.inf
    assert k.square_threshold(math.inf) == math.inf
    with pytest.raises(ValueError, match="NaN"):
        k.square_threshold(math.nan)


def test_nearest_by_squares_is_the_argmin_of_the_distances_even_on_a_last_bit_tie():
    """Robot 2's square is smaller than robot 1's but both round to the same distance:
    argmin over the squares names robot 2, argmin over the distances robot 1, and so
    does nearest_by_squares."""
    x, e = 0.29, 3e-9
    pos = np.array([[5.0, 5.0], [5.0 + x, 5.0 + e], [5.0 + x, 5.0], [9.0, 9.0]])
    n = len(pos)
    squares = k.pair_squares(pos[None])
    squares[:, np.arange(n), np.arange(n)] = np.inf
    before = squares.copy()
    assert squares[0, 0, 1] > squares[0, 0, 2]
    assert math.sqrt(squares[0, 0, 1]) == math.sqrt(squares[0, 0, 2])
    assert np.argmin(squares, axis=-1)[0, 0] == 2                       # the trap
    nearest, dist = k.nearest_by_squares(squares)
    assert np.array_equal(nearest, np.argmin(np.sqrt(squares), axis=-1))
    assert nearest[0, 0] == 1
    assert np.array_equal(dist, np.sqrt(squares).min(axis=-1))
    assert np.array_equal(squares, before)                              # restored
    rng = np.random.default_rng(2)
    for n in (1, 2, 5, 40):
        sq = k.pair_squares(rng.random((3, n, 2)) * 5)
        sq[:, np.arange(n), np.arange(n)] = np.inf
        nearest, dist = k.nearest_by_squares(sq)
        assert np.array_equal(dist, np.sqrt(sq).min(axis=-1))
        assert np.array_equal(nearest, np.argmin(np.sqrt(sq), axis=-1))
    with pytest.raises(ValueError, match="C-contiguous"):
        k.nearest_by_squares(np.ones((4, 4)).T[:, :3])


def test_gathers_match_fancy_indexing_for_one_run_and_a_batch():
    rng = np.random.default_rng(0)
    for shape in [(7,), (4, 7)]:
        a = rng.random(shape + (5,))
        vectors = rng.random(shape + (2,))
        index = rng.integers(0, 5, shape)
        rows = rng.integers(0, 7, shape)
        lead = np.indices(shape)
        assert np.array_equal(k.entries_at(a, index), a[(*lead, index)])
        assert np.array_equal(k.rows_at(vectors, rows), vectors[(*lead[:-1], rows)])
        flat = k.flat_rows(rows, 7)
        assert np.array_equal(vectors.reshape(-1, 2)[flat], vectors[(*lead[:-1], rows)])
    offsets = k.offsets((2, 3), 5)
    assert offsets.tolist() == [[0, 5, 10], [15, 20, 25]]
    with pytest.raises(ValueError):
        offsets[0, 0] = 1                     # shared between callers: read-only


def test_row_counts_are_the_row_sums():
    rng = np.random.default_rng(3)
    for shape in [(1, 1), (6, 6), (3, 40, 40)]:
        mask = (rng.random(shape) < 0.4).astype(float)
        assert np.array_equal(k.row_counts(mask), mask.sum(axis=-1))


def test_wall_distances_are_the_four_subtractions():
    rng = np.random.default_rng(4)
    arena = (-1.5, 10.25, 0.3, 7.0)
    pos = rng.uniform(-3, 12, size=(3, 20, 2))
    x, y = pos[..., 0], pos[..., 1]
    expected = np.stack([x - arena[0], arena[1] - x, y - arena[2], arena[3] - y], axis=-1)
    assert np.array_equal(k.wall_distances(pos, arena), expected)
    assert np.array_equal(k.wall_distances(pos[0], list(arena)), expected[0])


def test_norms_unit_clip_and_mean():
    v = np.array([[3.0, 4.0], [0.0, 0.0], [-0.0, 0.0], [1e-300, 0.0], [0.3, -0.1],
                  [1e-170, -1e-170]])
    assert np.array_equal(k.norms(v), np.linalg.norm(v, axis=-1))
    rng = np.random.default_rng(6)
    many = rng.normal(size=(3, 50, 2)) * rng.choice([1e-5, 1.0, 1e5], size=(3, 50, 2))
    assert np.array_equal(k.norms(many), np.linalg.norm(many, axis=-1))
    u = k.unit(v)
    assert np.allclose(k.norms(u[[0, 3, 4]]), 1.0)
    assert np.array_equal(np.abs(u[1:3]), np.zeros((2, 2)))            # zero stays zero
    assert np.all(np.isfinite(u))                                    # underflowing squares
    assert np.array_equal(u[5], v[5] / 1e-300)
    assert np.array_equal(u[0], [0.6, 0.8])
    assert np.array_equal(u[4], v[4] / np.linalg.norm(v[4]))          # plain division
    clipped = k.clip_norm(v * 2.0, 1.0)
    assert np.all(k.norms(clipped) <= 1.0 + 1e-15)
    assert np.array_equal(clipped[4], v[4] * 2.0)          # shorter than 1: unchanged, bitwise
    assert np.allclose(clipped[0], [0.6, 0.8])
    total = np.array([[2.0, 4.0], [0.0, 0.0]])
    assert np.array_equal(k.mean_of(total, np.array([[2.0], [0.0]])), [[1.0, 2.0], [0.0, 0.0]])


def test_scatter_add_sums_values_by_index():
    rng = np.random.default_rng(7)
    index = rng.integers(0, 6, 40)
    values = rng.normal(size=(40, 2))
    expected = np.zeros((8, 2))
    np.add.at(expected, index, values)
    assert np.allclose(k.scatter_add(index, values, 8), expected, rtol=0, atol=1e-14)
    assert k.scatter_add(index[:0], values[:0], 3).tolist() == [[0.0, 0.0]] * 3


def test_dense_buffers_share_the_scratch_and_keep_zeros():
    buffers = k.DenseBuffers(3, 5)
    for name in ("dist", "neighbours", "close", "zeros"):
        assert getattr(buffers, name).shape == (3, 5, 5)
    assert buffers.scratch is buffers.neighbours
    assert buffers.close.dtype == bool and not buffers.zeros.any()
    assert buffers.dist[:2].flags.c_contiguous


def _imported_modules(path):
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            yield from (alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            yield node.module


@pytest.mark.parametrize("name", ["kernels.py", "behaviors.py"])
def test_no_private_scipy_modules(name):
    private = [m for m in _imported_modules(ROOT / name)
               if m.startswith("scipy") and any(p.startswith("_") for p in m.split("."))]
    assert private == []
