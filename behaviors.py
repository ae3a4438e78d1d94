"""The paper's five basic behaviours as pure vectorised functions over all robots.

One :class:`Neighbourhood` is computed per step from ``pdist`` + ``squareform`` and
shared by every behaviour. Each ``*_velocity`` function returns desired-velocity
contributions of shape (n, 2), dimensionless (1 = full speed), which
:func:`flocking_velocity` weights, sums and scales to each robot's speed.

A robot uses only what it senses: the relative positions and velocities of
robots within ``sensing_range``, and the walls and obstacles around it.

Every function also accepts a batch of independent runs: positions of shape
(B, n, 2) give results of shape (B, n, 2). The arithmetic on each run is the same
element by element as for a single (n, 2) run (distances are differences,
squares and a square root, as ``pdist`` computes them; a batch keeps the squared
distances and takes the root only where a behaviour needs a distance), so a run
gives bitwise the same result alone or in a batch; tests/test_batch.py checks it.
"""

from __future__ import annotations

import functools
import math
import sys
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.distance import pdist as _scipy_pdist, squareform

try:  # pdist's own compiled kernel, without the array-API dispatch (~35 us a call)
    from scipy.spatial._distance_pybind import pdist_euclidean as _pdist_euclidean
except ImportError:  # pragma: no cover - other scipy versions
    _pdist_euclidean = None
try:  # squareform's kernel: fills both triangles, leaves the diagonal as it was
    from scipy.spatial._distance_wrap import to_squareform_from_vector_wrap as _to_square
except ImportError:  # pragma: no cover - other scipy versions
    _to_square = None


def pdist(pos: np.ndarray) -> np.ndarray:
    """``scipy.spatial.distance.pdist(pos)`` (Euclidean, condensed), called directly on
    its compiled kernel when this scipy has it; tests check both give the same bits."""
    if _pdist_euclidean is not None and pos.dtype == np.float64 and pos.flags.c_contiguous:
        return _pdist_euclidean(pos)
    return _scipy_pdist(pos)

from obstacles import ObstacleSet


@dataclass(frozen=True)
class Neighbourhood:
    """Who senses whom in one step, from one ``pdist`` + ``squareform``.

    Attributes
    ----------
    pos : (n, 2) float, metres, the positions it was computed for
    dist : (n, n) float, metres, centre-to-centre (inf on the diagonal, or 0 for a batch
        whose distances were passed unmasked; only off-diagonal entries are used);
        square metres, dx * dx + dy * dy, when ``squared``
    neighbours : (n, n) float, 1 where j is within sensing range of i (never i itself)
    close : (n, n) bool, j closer than the avoidance distance to i (never i)
    count : (n,) float, number of neighbours of each robot
    nearest : (n,) int, index of each robot's nearest other robot (0 when alone)

    With a batch of runs every array gains a leading axis B.
    """

    pos: np.ndarray
    dist: np.ndarray
    neighbours: np.ndarray
    close: np.ndarray
    count: np.ndarray
    nearest: np.ndarray
    # An all-zero array shaped like ``dist`` that close_push may fill and must zero
    # again (the batched engine's reusable buffer); None allocates one per call.
    zeros: np.ndarray | None = None
    # ``dist`` holds squared distances dx * dx + dy * dy (the batched engine: the
    # distances are their square roots, taken only where a behaviour needs them).
    squared: bool = False

    def offsets_to(self, index: np.ndarray) -> np.ndarray:
        """Vectors from each robot i to robot ``index[i]``, (n, 2) metres."""
        return _rows_at(self.pos, index) - self.pos

    def dist_to(self, index: np.ndarray) -> np.ndarray:
        """Distance from each robot i to robot ``index[i]``, (n,) metres."""
        d = _entries_at(self.dist, index)
        return np.sqrt(d) if self.squared else d

    def neighbour_sum(self, values: np.ndarray) -> np.ndarray:
        """sum_j neighbours_ij values_j for values (n, 2): (n, 2)."""
        return self.neighbours @ values

    def close_push(self, radius: float, avoidance_distance: float) -> np.ndarray:
        """sum over close j of strength_ij * unit(p_i - p_j), strength linear from 0 at
        the avoidance distance to 1 at contact: (n, 2)."""
        span = avoidance_distance - 2.0 * radius
        # Close pairs are few: find them once (flat indices, row-major order), drop
        # coincident robots (no direction), and fill only their weights.
        where = np.flatnonzero(self.close)
        d = np.take(self.dist.reshape(-1), where)
        if self.squared:
            d = np.sqrt(d)
        apart = d > 0
        if not apart.all():
            where, d = where[apart], d[apart]
        # weight_ij = strength_ij / d_ij, so sum_j weight_ij (p_i - p_j) sums unit pushes.
        weight = np.zeros(self.dist.shape) if self.zeros is None else self.zeros
        flat = weight.reshape(-1)
        flat[where] = (avoidance_distance - d) / (span * d)
        push = weight.sum(axis=-1)[..., None] * self.pos - weight @ self.pos
        if self.zeros is not None:
            flat[where] = 0.0
        return push


@dataclass(frozen=True)
class SparseNeighbourhood:
    """The same neighbourhood as :class:`Neighbourhood`, as a list of pairs.

    For big swarms, where an (n, n) matrix would not fit or pay: pairs within
    sensing range come from a ``scipy.spatial.cKDTree``. One run only, (n, 2).

    Attributes
    ----------
    pos : (n, 2) float, metres
    i, j : (P,) int, every ordered pair of distinct robots within sensing range
    d : (P,) float, metres, their distances
    count : (n,) float, number of neighbours of each robot
    nearest : (n,) int, each robot's nearest other robot within sensing range
        (itself when it has none)
    nearest_dist : (n,) float, metres, the distance to it (inf when it has none)
    """

    pos: np.ndarray
    i: np.ndarray
    j: np.ndarray
    d: np.ndarray
    count: np.ndarray
    nearest: np.ndarray
    nearest_dist: np.ndarray
    avoidance_distance: float

    def offsets_to(self, index: np.ndarray) -> np.ndarray:
        return self.pos[index] - self.pos

    def dist_to(self, index: np.ndarray) -> np.ndarray:
        if index is self.nearest:
            return self.nearest_dist
        return _norm(self.pos[index] - self.pos)

    def neighbour_sum(self, values: np.ndarray) -> np.ndarray:
        return _scatter_add(self.i, values[self.j], len(self.pos))

    def close_push(self, radius: float, avoidance_distance: float) -> np.ndarray:
        span = avoidance_distance - 2.0 * radius
        close = (self.d < avoidance_distance) & (self.d > 0)
        i, j, d = self.i[close], self.j[close], self.d[close]
        weight = (avoidance_distance - d) / (span * d)
        terms = weight[:, None] * (self.pos[i] - self.pos[j])
        return _scatter_add(i, terms, len(self.pos))


def _scatter_add(index: np.ndarray, values: np.ndarray, n: int) -> np.ndarray:
    """out[k] = sum of values[p] over p with index[p] == k, for values (P, 2): (n, 2)."""
    out = np.empty((n, 2))
    out[:, 0] = np.bincount(index, values[:, 0], minlength=n)
    out[:, 1] = np.bincount(index, values[:, 1], minlength=n)
    return out


def sparse_neighbourhood(pos: np.ndarray, sensing_range: float, avoidance_distance: float,
                         tree=None) -> SparseNeighbourhood:
    """:func:`neighbourhood` from a k-d tree: memory O(pairs), not O(n^2).

    ``tree`` may pass a ``cKDTree`` already built on ``pos``.
    """
    n = len(pos)
    if tree is None:
        tree = cKDTree(pos)
    pairs = tree.query_pairs(sensing_range, output_type="ndarray")
    a, b = pairs[:, 0], pairs[:, 1]
    dx = pos[a, 0] - pos[b, 0]
    dy = pos[a, 1] - pos[b, 1]
    d = np.sqrt(dx * dx + dy * dy)
    keep = d <= sensing_range
    a, b, d = a[keep], b[keep], d[keep]
    i = np.concatenate([a, b])
    j = np.concatenate([b, a])
    dd = np.concatenate([d, d])
    count = np.bincount(i, minlength=n).astype(float)
    # Nearest robot from the pairs: only robots within sensing range can be a
    # threat; a robot with none keeps itself (zero offset) and distance inf.
    nearest_dist = np.full(n, np.inf)
    np.minimum.at(nearest_dist, i, dd)
    tie = dd == nearest_dist[i]
    nearest = np.full(n, n, dtype=np.int64)
    np.minimum.at(nearest, i[tie], j[tie])          # lowest index on ties, as argmin
    alone = nearest == n
    nearest[alone] = np.arange(n)[alone]
    return SparseNeighbourhood(pos, i, j, dd, count, nearest, nearest_dist, avoidance_distance)


# Gathers go through np.take on flat indices: several times cheaper than fancy
# indexing or np.take_along_axis at these sizes, and exact all the same.
_OFFSETS: dict = {}


def _offsets(shape: tuple, stride: int) -> np.ndarray:
    """0, stride, 2 stride, ... shaped ``shape`` (cached: shapes repeat every step)."""
    key = (shape, stride)
    offsets = _OFFSETS.get(key)
    if offsets is None:
        if len(_OFFSETS) > 256:
            _OFFSETS.clear()
        offsets = _OFFSETS[key] = np.arange(0, math.prod(shape) * stride, stride).reshape(shape)
    return offsets


def _entries_at(a: np.ndarray, index: np.ndarray) -> np.ndarray:
    """a[..., i, index[..., i]] for a (..., n, k) and index (..., n): (..., n)."""
    return np.take(a.reshape(-1), index + _offsets(index.shape, a.shape[-1]))


def _rows_at(a: np.ndarray, index: np.ndarray) -> np.ndarray:
    """a[..., index[..., i], :] for a (..., n, 2) and index (..., n): (..., n, 2)."""
    if a.ndim == 2:
        return np.take(a, index, axis=0)
    n = a.shape[-2]
    runs = _offsets(index.shape[:-1] + (1,), n)
    return np.take(a.reshape(-1, a.shape[-1]), index + runs, axis=0)


def pair_distances(pos: np.ndarray, out: np.ndarray | None = None,
                   scratch: np.ndarray | None = None) -> np.ndarray:
    """Full distance matrices of positions (B, n, 2): (B, n, n), metres.

    The same arithmetic as ``scipy.spatial.distance.pdist``: sqrt(dx * dx + dy * dy).
    ``out`` and ``scratch`` (both (B, n, n), C-contiguous) may pass reusable
    buffers: for a batch of 100-robot runs a fresh matrix is most of the cost.
    """
    squares = pair_squares(pos, out, scratch)
    return np.sqrt(squares, out=squares)


def pair_squares(pos: np.ndarray, out: np.ndarray | None = None,
                 scratch: np.ndarray | None = None) -> np.ndarray:
    """Squared distance matrices dx * dx + dy * dy of positions (B, n, 2): (B, n, n).

    Their square roots are bitwise :func:`pair_distances`; buffers as there. The
    square root is most of the cost of a distance matrix (six times a multiply),
    and the batched engine needs it only for a few entries per robot.
    """
    n = pos.shape[-2]
    shape = pos.shape[:-1] + (n,)
    out = np.empty(shape) if out is None else out
    scratch = np.empty(shape) if scratch is None else scratch
    if n >= _OUTER_BY_MATMUL:
        _differences(pos[..., 0], out)
        np.multiply(out, out, out=out)
        _differences(pos[..., 1], scratch)
    else:
        # Contiguous coordinate columns make the broadcast subtractions a quarter faster.
        x, y = np.ascontiguousarray(pos[..., 0]), np.ascontiguousarray(pos[..., 1])
        np.subtract(x[..., :, None], x[..., None, :], out=out)
        np.multiply(out, out, out=out)
        np.subtract(y[..., :, None], y[..., None, :], out=scratch)
    np.multiply(scratch, scratch, out=scratch)
    return np.add(out, scratch, out=out)


@functools.lru_cache(maxsize=64)
def square_threshold(limit: float, strict: bool = False) -> float:
    """The largest double s with sqrt(s) <= limit (sqrt(s) < limit when ``strict``).

    The square root is correctly rounded and monotone, so for every square s >= 0,
    ``s <= square_threshold(r)`` exactly when ``sqrt(s) <= r`` and
    ``s <= square_threshold(r, strict=True)`` exactly when ``sqrt(s) < r``.
    """
    limit = float(limit)
    if math.isnan(limit):
        raise ValueError("square_threshold: limit is NaN")
    if not limit > 0:
        return -math.inf if strict or limit < 0 else 0.0
    if math.isinf(limit):
        return math.inf if not strict else sys.float_info.max

    def inside(s):
        return math.sqrt(s) < limit if strict else math.sqrt(s) <= limit

    s = limit * limit
    while s > 0 and not inside(s):
        s = math.nextafter(s, -math.inf)
    while inside(math.nextafter(s, math.inf)):
        s = math.nextafter(s, math.inf)
    return s


def nearest_by_squares(squares: np.ndarray):
    """Each row's nearest other robot from squared distances (..., n, n), C-contiguous,
    inf on the diagonal: ``(argmin(sqrt(squares), -1), min(sqrt(squares), -1))``,
    exactly, without taking n x n square roots.

    The square root maps a few neighbouring squares to the same distance, and
    argmin takes the first of equal distances, which may come before the smallest
    square. So each row's second-smallest square is looked at too; in the rare row
    where it has the same distance (a tie to the last bit), the row is decided on
    its distances. ``squares`` is written and restored.
    """
    if not squares.flags.c_contiguous:
        raise ValueError("nearest_by_squares: squares must be C-contiguous")
    nearest = np.argmin(squares, axis=-1)
    flat = squares.reshape(-1)
    where = nearest + _offsets(nearest.shape, squares.shape[-1])
    smallest = np.take(flat, where)
    dist = np.sqrt(smallest)
    flat[where] = np.inf
    # (argmin then a gather: three times as fast as min over rows of 100)
    second = np.take(flat, np.argmin(squares, axis=-1) + _offsets(nearest.shape,
                                                                  squares.shape[-1]))
    flat[where] = smallest
    tie = np.sqrt(second) == dist
    if tie.any():
        rows = np.nonzero(tie)
        nearest[rows] = np.argmin(np.sqrt(squares[rows]), axis=-1)
    return nearest, dist


def _nearest_rows(nb, robots: np.ndarray) -> np.ndarray:
    """Each listed robot's nearest other robot, as flat indices into
    ``nb.pos.reshape(-1, 2)``; ``robots`` are flat indices too."""
    nearest = nb.nearest
    if nearest.ndim > 1:                       # a batch: rows of pos.reshape(-1, 2)
        nearest = nearest + _offsets(nearest.shape[:-1] + (1,), nb.pos.shape[-2])
    return np.take(nearest.reshape(-1), robots)


_OUTER_BY_MATMUL = 16       # robots from which _differences beats broadcasting (measured)


def _differences(x: np.ndarray, out: np.ndarray) -> np.ndarray:
    """out[..., i, j] = x[..., i] - x[..., j] for x (B, n), as one matrix product.

    [x_i, 1] . [1, -x_j] = x_i * 1 + 1 * (-x_j): both products are exact and the
    sum is rounded once, so every entry is exactly x_i - x_j (to the sign of a zero
    difference), with or without fused multiply-add, in any BLAS; and the product
    runs three times as fast as the broadcast subtraction at 70 to 100 robots.
    """
    left = np.empty(x.shape + (2,))
    left[..., 0] = x
    left[..., 1] = 1.0
    right = np.empty(x.shape[:-1] + (2, x.shape[-1]))
    right[..., 0, :] = 1.0
    np.negative(x, out=right[..., 1, :])
    return np.matmul(left, right, out=out)


class DenseBuffers:
    """Reusable (B, n, n) arrays for the batched engine, sized for its first batch.

    The batch uses views of the first ``B`` runs (``buffers.dist[:B]``: C-contiguous
    prefixes), so a batch that shrinks as runs finish keeps using the same memory.
    Four matrices in all: the step's distances are dead once the behaviours are
    computed, so the safety check writes the next ones over them, and the neighbour
    matrix, dead by then too, is its scratch. A batch step at 100 robots is bound by
    memory traffic: four matrices instead of six made it 15 % faster (side by side).
    """

    def __init__(self, batch: int, n: int):
        shape = (batch, n, n)
        self.dist = np.empty(shape)
        self.neighbours = np.empty(shape)
        self.scratch = self.neighbours
        self.close = np.empty(shape, dtype=bool)
        self.zeros = np.zeros(shape)


def _count(neighbours: np.ndarray) -> np.ndarray:
    """Row sums of a 0/1 matrix (..., n, n): whole numbers, so exact in any order; a
    matrix-vector product is three times as fast as ``sum(axis=-1)``."""
    n = neighbours.shape[-1]
    ones = _ONES.get(n)
    if ones is None:
        ones = _ONES[n] = np.ones(n)
    return neighbours @ ones


_ONES: dict = {}


def neighbourhood(pos: np.ndarray, sensing_range: float, avoidance_distance: float,
                  pair_dist: np.ndarray | None = None,
                  diagonal_masked: bool = False, nearest: np.ndarray | None = None,
                  buffers: DenseBuffers | None = None, squared: bool = False) -> Neighbourhood:
    """Pairwise distances and neighbour masks for positions ``pos`` (n, 2), metres.

    ``pair_dist`` may pass the distances when already known: the condensed
    ``pdist(pos)`` for one run, or the (B, n, n) matrices for a batch, whose
    diagonal may already hold inf (``diagonal_masked``; the batched safety check
    leaves it so). Only off-diagonal distances enter the behaviours, so both give
    the same results. With the diagonal masked, ``nearest`` may pass its row-wise
    argmin, and ``buffers`` (:class:`DenseBuffers`) the arrays to write into.
    With ``squared`` (batches with buffers only), ``pair_dist`` holds squared
    distances (:func:`pair_squares`); the masks compare them with the exact
    thresholds of :func:`square_threshold`, so they are the same masks.
    """
    if buffers is not None and diagonal_masked and pos.ndim == 3:
        B = len(pos)
        if squared:
            neighbours = np.less_equal(pair_dist, square_threshold(sensing_range),
                                       out=buffers.neighbours[:B])
            close = np.less_equal(pair_dist, square_threshold(avoidance_distance, True),
                                  out=buffers.close[:B])
        else:
            neighbours = np.less_equal(pair_dist, sensing_range, out=buffers.neighbours[:B])
            close = np.less(pair_dist, avoidance_distance, out=buffers.close[:B])
        if nearest is None:
            nearest = np.argmin(pair_dist, axis=-1)
        return Neighbourhood(pos, pair_dist, neighbours, close, _count(neighbours),
                             nearest, buffers.zeros[:B], squared)
    if squared:
        raise ValueError("neighbourhood: squared distances need a batch with buffers")
    n = pos.shape[-2]
    if pos.ndim == 2:
        condensed = pdist(pos) if pair_dist is None else pair_dist
        if n > 1 and _to_square is not None and condensed.dtype == np.float64:
            # squareform's kernel writes the two triangles of an inf-filled matrix:
            # the same matrix as squareform, with the diagonal already masked.
            dist = np.full((n, n), np.inf)
            _to_square(dist, np.ascontiguousarray(condensed))
        else:
            dist = squareform(condensed) if n > 1 else np.zeros((n, n))
            dist.reshape(-1)[::n + 1] = np.inf
        masked = dist
    else:
        dist = pair_distances(pos) if pair_dist is None else pair_dist
        if diagonal_masked:
            masked = dist
        else:
            # The diagonal is 0 and sensing_range > 0, so mask it out explicitly.
            masked = dist.copy()
            masked[..., np.arange(n), np.arange(n)] = np.inf
    nearest = np.argmin(masked, axis=-1) if n > 1 else np.zeros(pos.shape[:-1], dtype=np.int64)
    neighbours = np.less_equal(masked, sensing_range, out=np.empty(masked.shape))
    close = masked < avoidance_distance
    return Neighbourhood(pos, dist, neighbours, close, _count(neighbours), nearest)


WALL_NORMALS = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
# walls = pos[..., _WALL_AXES] * _WALL_SIGNS + (-xmin, xmax, -ymin, ymax): x * 1 + (-xmin)
# and x * -1 + xmax are exactly x - xmin and xmax - x, in three numpy calls, not nine.
_WALL_AXES = np.array([0, 0, 1, 1])
_WALL_SIGNS = np.array([1.0, -1.0, 1.0, -1.0])
_WALL_OFFSETS: dict = {}


def _wall_offsets(arena) -> np.ndarray:
    key = tuple(float(v) for v in arena)
    offsets = _WALL_OFFSETS.get(key)
    if offsets is None:
        xmin, xmax, ymin, ymax = key
        offsets = _WALL_OFFSETS.setdefault(key, np.array([-xmin, xmax, -ymin, ymax]))
    return offsets


@dataclass(frozen=True)
class Surroundings:
    """What each robot senses of walls and obstacles, computed once per step.

    Attributes
    ----------
    walls : (n, 4) float, metres from the centre to the left, right, bottom, top wall
    obstacle_dist : (n,) float, metres from the centre to the nearest obstacle boundary
    obstacle_normal : (n, 2) float, unit vector from that boundary point to the robot
    boundary_dist : (n,) float, metres to the nearest wall or obstacle
    boundary_normal : (n, 2) float, unit vector pointing away from it

    With a batch of runs every array gains a leading axis B.
    """

    walls: np.ndarray
    obstacle_dist: np.ndarray
    obstacle_normal: np.ndarray
    boundary_dist: np.ndarray
    boundary_normal: np.ndarray

    def clearance(self, radius: float) -> np.ndarray:
        """Gap between each robot's edge and the nearest wall or obstacle, (n,) metres.

        Valid for robots outside every obstacle, which the safety check guarantees.
        """
        return self.boundary_dist - radius


def surroundings(pos: np.ndarray, obstacles: ObstacleSet, arena) -> Surroundings:
    """Distances and normals to walls and obstacles for positions ``pos`` (n, 2)."""
    walls = pos[..., _WALL_AXES] * _WALL_SIGNS + _wall_offsets(arena)
    w = np.argmin(walls, axis=-1)
    boundary_dist = _entries_at(walls, w)
    boundary_normal = np.take(WALL_NORMALS, w, axis=0)
    if len(obstacles):
        flat = pos.reshape(-1, 2)
        odist, closest = obstacles.nearest(flat)
        odist = odist.reshape(pos.shape[:-1])
        onormal = _unit(pos - closest.reshape(pos.shape))
        nearer = odist < boundary_dist
        boundary_dist = np.where(nearer, odist, boundary_dist)
        boundary_normal = np.where(nearer[..., None], onormal, boundary_normal)
    else:
        odist = np.full(pos.shape[:-1], np.inf)
        onormal = np.zeros(pos.shape)
    return Surroundings(walls, odist, onormal, boundary_dist, boundary_normal)


_NORM_FLOOR = 1e-300      # below every non-zero norm of doubles (see _unit)
_QUARTER_CLOCKWISE = np.array([[0.0, -1.0], [1.0, 0.0]])    # v @ it = (vy, -vx)


def norms(vectors: np.ndarray) -> np.ndarray:
    """Norms of (..., 2) vectors, (...,): sqrt(x * x + y * y), bitwise
    ``np.linalg.norm(vectors, axis=-1)``, in a third of the time."""
    squares = vectors * vectors
    return np.sqrt(squares[..., 0] + squares[..., 1])


_norm = norms


def _unit(vectors: np.ndarray, norm: np.ndarray | None = None) -> np.ndarray:
    """Unit vectors of (..., 2) vectors; zero vectors stay zero. ``norm`` may pass
    ``_norm(vectors)`` when the caller has it.

    The divisor is max(norm, 1e-300) (a masked ``np.divide(where=)`` costs three
    times as much). A non-zero norm is at least sqrt(5e-324) ~ 2e-162, so only
    zero norms change: a zero vector stays zero (keeping its signs of zero, which
    nothing downstream can tell apart), and one whose squares underflow (components
    below 1e-154) still comes out finite, at most unit length.
    """
    if norm is None:
        norm = _norm(vectors)
    return vectors / np.maximum(norm, _NORM_FLOOR)[..., None]


def _mean(total: np.ndarray, count: np.ndarray) -> np.ndarray:
    """total / count for counts (..., 1), whole numbers >= 0; rows with count 0 (whose
    total is 0) stay 0."""
    return total / np.maximum(count, 1.0)


def _clip_norm(vectors: np.ndarray, limit: float = 1.0) -> np.ndarray:
    norm = _norm(vectors)[..., None]
    return vectors * (limit / np.maximum(norm, limit))     # limit / limit is exactly 1


def _uniform(rng, shape) -> np.ndarray:
    """Uniform [0, 1) draws of ``shape``: one Generator for one run, one per run in a
    sequence for a batch, or an object with ``draw(shape)`` (batch.BlockRandom)."""
    if isinstance(rng, np.random.Generator):
        return rng.random(shape)
    if hasattr(rng, "draw"):
        return rng.draw(shape)
    return np.stack([g.random(shape[1:]) for g in rng])


# --------------------------------------------------------------------------------------
# The five behaviours
# --------------------------------------------------------------------------------------
def aggregation_velocity(nb: Neighbourhood, avoidance_distance: float) -> np.ndarray:
    """Towards the centroid of the neighbours within sensing range, (n, 2).

    Unit length when the centroid is farther than the avoidance distance, fading
    linearly to zero at it, so aggregation never pushes robots into each other.
    """
    # sum_j a_ij (p_j - p_i) = A @ p - deg * p, with no (n, n, 2) offsets array.
    count = nb.count[..., None]
    total = nb.neighbour_sum(nb.pos) - count * nb.pos
    centroid = _mean(total, count)
    norm = _norm(centroid)
    strength = np.minimum(norm / avoidance_distance, 1.0)      # norm >= 0
    return _unit(centroid, norm) * strength[..., None]


def dispersion_velocity(nb: Neighbourhood, radius: float, avoidance_distance: float) -> np.ndarray:
    """Away from every robot closer than the avoidance distance, (n, 2).

    Each close robot pushes with strength rising linearly from 0 at the avoidance
    distance to 1 at contact (centre distance 2 x radius); pushes add up.
    Coincident robots give no direction here; safe wandering separates them.
    """
    return nb.close_push(radius, avoidance_distance)


def following_velocity(nb: Neighbourhood, vel: np.ndarray, max_speed: float) -> np.ndarray:
    """Mean velocity of the neighbours within sensing range, in units of max speed, (n, 2)."""
    return _mean(nb.neighbour_sum(vel), nb.count[..., None]) / max_speed


def homing_velocity(pos: np.ndarray, attractor: np.ndarray) -> np.ndarray:
    """Unit vectors from each robot towards its attractor, (n, 2).

    ``attractor`` is (n, 2), metres; a row of NaN means the navigation strategy
    gives that robot no attractor (it senses no landmark), so homing is zero.
    """
    has = np.isfinite(attractor[..., 0]) & np.isfinite(attractor[..., 1])
    delta = np.where(has[..., None], attractor - pos, 0.0)
    return _unit(delta)


_BY_ROWS = 500      # robots from which escapes and slides are computed only where needed


def _away_from_nearest(nb: Neighbourhood, robot_dist: np.ndarray | None) -> np.ndarray:
    """Unit vectors from each robot's nearest robot to it (zero when alone), (n, 2)."""
    if robot_dist is None:
        return np.zeros(nb.pos.shape)
    return _unit(nb.pos - _rows_at(nb.pos, nb.nearest), robot_dist)


def safe_wandering_velocity(nb: Neighbourhood, env: Surroundings, radius: float,
                            avoidance_distance: float, rng) -> np.ndarray:
    """Keep clear of walls and obstacles; escape in a random safe direction, (n, 2).

    Walls and obstacle boundaries closer than the avoidance distance push the robot
    away (strength 0 at the avoidance distance, 1 at contact). When a possible
    collision is detected (a robot, wall or obstacle within half of the avoidance
    margin), the robot also moves in a random direction that does not close the gap
    to that nearest threat: the paper's rule. One uniform draw per robot per step
    from ``rng`` (a Generator, or one Generator per run for a batch).
    """
    n = nb.pos.shape[-2]
    span = avoidance_distance - radius
    wall_push = np.maximum((avoidance_distance - env.walls) / span, 0.0)
    pairs = wall_push.reshape(wall_push.shape[:-1] + (2, 2))   # (left, right), (bottom, top)
    push = pairs[..., 0] - pairs[..., 1]
    strength = np.maximum((avoidance_distance - env.obstacle_dist) / span, 0.0)
    push += strength[..., None] * env.obstacle_normal

    # The nearest threat, measured as the free gap between bodies.
    boundary_gap = env.boundary_dist - radius
    if n > 1:
        # |p_i - p_nearest| is that pair's distance to the bit (pdist's formula).
        robot_dist = nb.dist_to(nb.nearest)
        robot_gap = robot_dist - 2.0 * radius
    else:
        robot_dist = None
        robot_gap = np.full(boundary_gap.shape, np.inf)
    robot_first = robot_gap < boundary_gap
    gap = np.where(robot_first, robot_gap, boundary_gap)

    angle = _uniform(rng, nb.pos.shape[:-1]) * (2.0 * np.pi)   # drawn in danger or not
    danger = gap < 0.5 * (avoidance_distance - 2.0 * radius)
    if not danger.any():
        return push
    if danger.size < _BY_ROWS:
        away = np.where(robot_first[..., None], _away_from_nearest(nb, robot_dist),
                        env.boundary_normal)
        return push + np.where(danger[..., None], _escape(angle, away), 0.0)
    # Many robots (a batch, a big swarm): only the robots in danger, by flat index,
    # with the same arithmetic.
    at = np.flatnonzero(danger)
    pos = nb.pos.reshape(-1, 2)
    away = np.take(env.boundary_normal.reshape(-1, 2), at, axis=0)
    if n > 1:
        first = np.flatnonzero(np.take(robot_first.reshape(-1), at))
        robots = np.take(at, first)
        other = _nearest_rows(nb, robots)
        away[first] = _unit(np.take(pos, robots, axis=0) - np.take(pos, other, axis=0),
                            np.take(robot_dist.reshape(-1), robots))
    # push + 0 is push (push holds no -0), so only the escaping rows change.
    push = np.ascontiguousarray(push)          # a view of it by flat rows, not a copy
    flat = push.reshape(-1, 2)
    flat[at] += _escape(np.take(angle.reshape(-1), at), away)
    return push


def _escape(angle: np.ndarray, away: np.ndarray) -> np.ndarray:
    """Unit directions at ``angle`` (...,), reflected into the half-plane that does not
    close the gap along ``away`` (..., 2): (..., 2)."""
    escape = np.empty(away.shape)
    cos = np.cos(angle, out=escape[..., 0])
    sin = np.sin(angle, out=escape[..., 1])
    closing = cos * away[..., 0] + sin * away[..., 1]
    escape -= (2.0 * np.minimum(closing, 0.0))[..., None] * away
    return escape


# --------------------------------------------------------------------------------------
# Flocking = weighted sum
# --------------------------------------------------------------------------------------
def flocking_velocity(vel: np.ndarray, attractor: np.ndarray, speeds: np.ndarray,
                      nb: Neighbourhood, env: Surroundings, cfg, rng) -> np.ndarray:
    """Desired velocity of every robot, (n, 2), m/s, before the safety check.

    The five behaviours are weighted by ``cfg.weight_*``, summed, limited to unit
    length and scaled by each robot's speed ``speeds`` (n,), m/s, so
    ``|velocity[i]| <= speeds[i]``. Near a wall or obstacle the component into it
    is turned along its boundary, so robots slide round obstacles instead of
    stalling against them; a robot pushed nearly head-on keeps sliding the way its
    last velocity ``vel`` went (:func:`_slide`).
    """
    pos = nb.pos
    total = homing_velocity(pos, attractor)
    if cfg.weight_homing != 1.0:                   # 1 x v is v: skip the multiply
        total *= cfg.weight_homing
    total += cfg.weight_aggregation * aggregation_velocity(nb, cfg.avoidance_distance)
    total += cfg.weight_dispersion * dispersion_velocity(nb, cfg.radius, cfg.avoidance_distance)
    total += cfg.weight_following * following_velocity(nb, vel, cfg.max_speed)
    total += cfg.weight_safe_wandering * safe_wandering_velocity(
        nb, env, cfg.radius, cfg.avoidance_distance, rng)
    total = slide_along_boundary(total, env, cfg.avoidance_distance, vel)
    return _clip_norm(total, 1.0) * speeds[..., None]


def slide_along_boundary(total: np.ndarray, env: Surroundings, avoidance_distance: float,
                         vel: np.ndarray | None = None):
    """Turn the part of ``total`` (n, 2) that points into a near boundary along it.

    ``vel`` (n, 2), each robot's last velocity, keeps a robot sliding the way it
    was going when the drive along the boundary is weak (:func:`_slide`).
    """
    normal = env.boundary_normal
    into = total[..., 0] * normal[..., 0] + total[..., 1] * normal[..., 1]
    near = (env.boundary_dist < avoidance_distance) & (into < 0)
    if not near.any():
        return total
    if near.size < _BY_ROWS:
        return np.where(near[..., None], _slide(total, normal, into, vel), total)
    # Many robots: slide only the rows near a boundary (same arithmetic per row).
    at = np.flatnonzero(near)
    out = np.array(total, order="C")
    rows = out.reshape(-1, 2)
    rows[at] = _slide(np.take(rows, at, axis=0),
                      np.take(normal.reshape(-1, 2), at, axis=0),
                      np.take(into.reshape(-1), at),
                      None if vel is None else np.take(vel.reshape(-1, 2), at, axis=0))
    return out


_WEAK_SLIDE = 0.25      # a drive along the boundary below this share of the total is weak


def _slide(total: np.ndarray, normal: np.ndarray, into: np.ndarray,
           vel: np.ndarray | None = None) -> np.ndarray:
    """``total`` (..., 2) turned along the boundary of unit normal ``normal``, its
    length kept (at most 1); ``into`` = total . normal.

    Where the part of ``total`` along the boundary is weak (under a quarter of its
    length: the robot is pushed nearly head-on into the boundary), a robot whose
    last velocity ``vel`` went the other way along it keeps going that way. Without
    this a robot heading for a point behind an obstacle edge stops for good at the
    foot of the perpendicular from that point, where the two slide directions meet.
    With it the robot swings about that foot, out to where the drive along the edge
    passes a quarter of the total, and gets round when the edge ends within that
    swing (as obstacle O3 of the default scenario does).
    """
    tangent = total - into[..., None] * normal
    tnorm = _norm(tangent)
    size = _norm(total)
    # Head-on there is no tangential part to keep: turn a quarter clockwise.
    default = normal @ _QUARTER_CLOCKWISE          # (ny, -nx)
    direction = np.where((tnorm > 1e-3 * np.maximum(size, 1e-12))[..., None],
                         _unit(tangent, tnorm), default)
    if vel is not None:
        back = (tnorm < _WEAK_SLIDE * size) & (
            vel[..., 0] * direction[..., 0] + vel[..., 1] * direction[..., 1] < 0)
        direction = np.where(back[..., None], -direction, direction)
    return direction * np.minimum(size, 1.0)[..., None]
