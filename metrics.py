"""Flocking quality metrics from positions and velocities, vectorised over all robots.

Every metric is a pure function of one instant of the swarm:

=======================  ===============================================================
order                    polarisation, ``|sum of unit velocities| / n`` over moving
                         robots; 1 = all heading the same way, about 0 = headings cancel
cohesion radius          largest distance of a robot from the flock centroid, metres
                         (:func:`centroid`: in a periodic box the circular mean per axis)
fragments                connected components of the sensing graph (edge when two robots
                         are within ``sensing_range``); 1 = one flock
connectivity             Olfati-Saber's relative connectivity, rank(L) / (n - 1) of the
                         sensing graph's Laplacian L; 1 = connected
algebraic connectivity   lambda_2 of L (Fiedler); 0 = disconnected
min separation           smallest centre-to-centre distance, metres (collision < 2 x radius)
clearance                smallest gap between a robot's edge and a wall or obstacle,
                         metres (collision < 0)
deviation energy         Olfati-Saber's deviation energy from a lattice of spacing ``d``
                         over the sensing graph's edges, divided by ``d^2``; 0 = every
                         neighbour exactly ``d`` away
lattice deviation        mean ``(d_ij - d)^2`` over neighbour pairs, square metres
velocity mismatch        Olfati-Saber's K(v), the kinetic energy of the velocities
                         relative to their mean (unit masses), m^2/s^2; 0 = all equal
turn rate                how fast each moving robot's heading turned over one step, rad/s
                         (:func:`turn_rates`); a TurtleBot3 Burger turns at most 2.84 rad/s
=======================  ===============================================================

Every metric over pairs of robots takes ``period``: None for an arena with walls,
or the box size ``(Lx, Ly)`` in metres of a wrap-around (periodic) arena, where a
pair's offset is its minimum image, ``dx - Lx round(dx / Lx)`` per axis.

:class:`MetricsRecorder` is an ``on_step`` callable for :func:`flocking_sim.run`: it
keeps the metrics every few steps and writes them as CSV. This module reads only
positions, velocities, the static geometry and (for the lattice spacing a controller
declares) the controller registry; it never imports the simulator.

Example
-------
>>> import numpy as np
>>> order(np.array([[0.2, 0.0], [0.1, 0.0]]))
1.0
>>> fragments(np.array([[0.0, 0.0], [1.0, 0.0], [20.0, 0.0]]), sensing_range=3.5)
2
"""

from __future__ import annotations

import csv
import functools
import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.sparse.linalg
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial.distance import pdist

from config import PROFILES
from motion import AT_REST
from obstacles import ObstacleSet, clearance_at
from outputs import atomic_write
from parameters import ConfigError

# A robot slower than this has no heading: its (cancelled or zero) move says
# nothing about alignment, so it is left out of the order parameter.
STOPPED_SPEED = 1e-9    # [m/s]

# Columns of a metrics time series, in file order.
COLUMNS = ("t_s", "step", "order", "cohesion_radius_m", "fragments", "min_separation_m",
           "min_clearance_m", "mean_speed_mps", "moving_fraction", "centroid_x_m",
           "centroid_y_m", "centroid_to_target_m", "median_turn_rate_radps",
           "turning_within_limit", "connectivity", "algebraic_connectivity",
           "deviation_energy", "velocity_mismatch")
# Swarms up to this size take lambda_2 from a dense n x n eigensolver; larger ones
# from the sparse Laplacian (an n x n matrix of 8,000 robots would be 0.5 GB).
DENSE_EIGEN_ROBOTS = 400
# The shift of the sparse eigensolver, below the Laplacian's eigenvalue 0 so that
# L + shift I can be factorised.
EIGEN_SHIFT = 1e-3
# The turn rate a TurtleBot3 Burger can reach (ROBOTIS specification), rad/s: the
# yardstick of ``turning_within_limit``.
TURN_LIMIT = PROFILES["burger"]["max_turn_rate"]
# Speeds below this (m/s) have no heading to turn.
TURNING_SPEED = AT_REST


# --------------------------------------------------------------------------------------
# One-instant metrics
# --------------------------------------------------------------------------------------
def order(vel: np.ndarray) -> float:
    """Polarisation of velocities ``vel`` (n, 2), m/s: ``|sum of unit velocities| / m``
    over the ``m`` robots faster than :data:`STOPPED_SPEED`, in [0, 1]; NaN when no
    robot moves, since stopped robots have no heading."""
    vel = np.asarray(vel, dtype=float).reshape(-1, 2)
    speed = np.hypot(vel[:, 0], vel[:, 1])
    moving = speed > STOPPED_SPEED
    m = int(moving.sum())
    if m == 0:
        return math.nan
    unit = vel[moving] / speed[moving, None]
    value = float(np.hypot(*unit.sum(axis=0))) / m
    return min(value, 1.0)  # rounding can push a perfectly aligned flock past 1


def _wrap(offsets: np.ndarray, length) -> np.ndarray:
    """The minimum image of ``offsets`` (metres) along axes of period ``length`` m."""
    return offsets - length * np.round(offsets / length)


def minimum_image(offsets: np.ndarray, period=None) -> np.ndarray:
    """Offsets (..., 2), metres, as their shortest images in a periodic box of size
    ``period`` (Lx, Ly), metres: ``dx - Lx round(dx / Lx)`` per axis, each in
    [-L/2, L/2]. ``period`` None (walls) returns ``offsets`` as they are."""
    offsets = np.asarray(offsets, dtype=float)
    if period is None:
        return offsets
    return _wrap(offsets, np.asarray(period, dtype=float))


def centroid(pos: np.ndarray, period=None) -> np.ndarray:
    """Centre of the flock ``pos`` (n, 2), metres: (2,), NaN for no robots.

    With walls, the mean position. In a periodic box of size ``period`` (Lx, Ly) a
    mean of coordinates depends on where the box is cut (robots at x = 0.1 and 9.9
    of a 10 m box are 0.2 m apart, but their mean is 5), so each axis takes the
    circular mean instead: x maps to the angle 2 pi x / Lx, the centre is the
    direction of the mean unit vector mapped back, in [0, Lx). It is the mean
    position of a flock spanning less than half the box, up to the wrap; for robots
    spread evenly round the box (mean vector 0) it is arbitrary, 0.
    """
    pos = np.asarray(pos, dtype=float).reshape(-1, 2)
    if len(pos) == 0:
        return np.full(2, math.nan)
    if period is None:
        return pos.mean(axis=0)
    box = np.asarray(period, dtype=float)
    angle = pos * (2.0 * np.pi / box)
    mean = np.arctan2(np.sin(angle).mean(axis=0), np.cos(angle).mean(axis=0))
    return np.mod(mean * box / (2.0 * np.pi), box)


def cohesion_radius(pos: np.ndarray, period=None) -> float:
    """Largest distance of a robot from the :func:`centroid` of ``pos`` (n, 2),
    metres (0 for one robot, NaN for none); in a periodic box of size ``period``
    (Lx, Ly) the distances are minimum images from the circular-mean centre."""
    pos = np.asarray(pos, dtype=float).reshape(-1, 2)
    if len(pos) == 0:
        return math.nan
    off = minimum_image(pos - centroid(pos, period), period)
    return float(np.hypot(off[:, 0], off[:, 1]).max())


@functools.lru_cache(maxsize=64)
def _pairs(n: int):
    """Row and column of each entry of a condensed distance vector, int32 (cached)."""
    i, j = np.triu_indices(n, 1)
    return i.astype(np.int32), j.astype(np.int32)


def pair_distances(pos: np.ndarray, period=None) -> np.ndarray:
    """Condensed distances of every pair of robots ``pos`` (n, 2), metres:
    (n (n - 1) / 2,), in ``scipy.spatial.distance.pdist`` order. With walls
    (``period`` None) ``pdist(pos)``; in a periodic box of size ``period`` (Lx, Ly)
    the minimum-image distances."""
    pos = np.asarray(pos, dtype=float).reshape(-1, 2)
    if period is None:
        return pdist(pos)
    rows, cols = _pairs(len(pos))
    # One axis at a time: a few arrays of 8 bytes per pair alive, as pdist's own.
    dx = _wrap(pos[rows, 0] - pos[cols, 0], float(period[0]))
    dy = _wrap(pos[rows, 1] - pos[cols, 1], float(period[1]))
    return np.hypot(dx, dy, out=dx)


def _edges(n: int, dist: np.ndarray, sensing_range: float):
    """Row and column (int32, row < column) of each edge of the sensing graph of n
    robots with condensed distances ``dist``: a pair ``sensing_range`` m apart or
    closer."""
    rows, cols = _pairs(n)
    linked = dist <= sensing_range
    return rows[linked], cols[linked]


def _component_count(n: int, rows: np.ndarray, cols: np.ndarray) -> int:
    """Connected components of the graph of n nodes with edges ``rows``-``cols``."""
    # Upper-triangle CSR built directly (rows are already sorted): far cheaper
    # than a COO round trip, which matters when a recorder calls this often.
    indptr = np.zeros(n + 1, dtype=np.int32)
    np.cumsum(np.bincount(rows, minlength=n), out=indptr[1:])
    graph = csr_matrix((np.ones(len(cols)), cols, indptr), shape=(n, n))
    count, _ = connected_components(graph, directed=False)
    return int(count)


def _distances(pos: np.ndarray, dist, period) -> tuple[np.ndarray, np.ndarray | None]:
    """``pos`` as (n, 2) floats and its condensed distances: ``dist`` when the
    caller has them, else :func:`pair_distances` (None for fewer than two robots)."""
    pos = np.asarray(pos, dtype=float).reshape(-1, 2)
    if dist is None and len(pos) > 1:
        dist = pair_distances(pos, period)
    return pos, dist


def fragments(pos: np.ndarray, sensing_range: float, dist: np.ndarray | None = None,
              period=None) -> int:
    """Number of connected components of the sensing graph of ``pos`` (n, 2), metres:
    robots ``sensing_range`` metres apart or closer sense each other. ``dist`` may
    pass the condensed distances ``pair_distances(pos, period)``, (n (n - 1) / 2,),
    when computed; ``period`` as for :func:`pair_distances`."""
    pos, dist = _distances(pos, dist, period)
    n = len(pos)
    if n < 2:
        return n
    return _component_count(n, *_edges(n, dist, sensing_range))


def connectivity(pos: np.ndarray, sensing_range: float, dist: np.ndarray | None = None,
                 period=None) -> float:
    """Relative connectivity of the sensing graph of ``pos`` (n, 2), metres, in [0, 1].

    ``C = rank(L) / (n - 1)`` with L the Laplacian of the graph whose edges join
    robots ``sensing_range`` m apart or closer (Olfati-Saber 2006, "Flocking for
    multi-agent dynamic systems: algorithms and theory", IEEE TAC 51(3), p. 418,
    the relative connectivity plotted for each of his simulations; SwarmLab's
    ``union`` metric, ``compute_swarm_performance.m``, is the same number). The rank
    of a graph Laplacian is n minus its number of connected components, so
    ``C = (n - fragments) / (n - 1)``, exactly, with no numerical rank: 1 for a
    connected swarm, (n - 2) / (n - 1) for two flocks, 0 when no robot senses
    another. One robot is a connected swarm: 1; no robots: NaN. (The paper's
    proximity net has ``d_ij < r``; here ``<=``, as :func:`fragments`.)
    ``dist`` and ``period`` as for :func:`fragments`.
    """
    pos, dist = _distances(pos, dist, period)
    n = len(pos)
    if n == 0:
        return math.nan
    if n == 1:
        return 1.0
    return (n - fragments(pos, sensing_range, dist)) / (n - 1)


def algebraic_connectivity(pos: np.ndarray, sensing_range: float,
                           dist: np.ndarray | None = None, period=None) -> float:
    """Algebraic connectivity lambda_2 of the sensing graph of ``pos`` (n, 2), metres.

    lambda_2 is the second smallest eigenvalue of the Laplacian ``L = D - A``, A the
    unweighted 0/1 adjacency (robots ``sensing_range`` m apart or closer) and D its
    degrees (Fiedler 1973, "Algebraic connectivity of graphs"; the swarm metric of
    SwarmLab's ``compute_swarm_performance.m``, which divides it by n; here it is
    not divided). It is 0 exactly when the graph is disconnected (returned as 0.0
    without an eigenvalue problem) and grows with how well connected it is: 2 (1 -
    cos(pi / n)) for a chain of n robots, n for all robots in range of each other.
    NaN for fewer than two robots (L has one eigenvalue). ``dist`` and ``period``
    as for :func:`fragments`.
    """
    pos, dist = _distances(pos, dist, period)
    n = len(pos)
    if n < 2:
        return math.nan
    rows, cols = _edges(n, dist, sensing_range)
    if _component_count(n, rows, cols) > 1:
        return 0.0
    return _fiedler_value(n, rows, cols)


def _fiedler_value(n: int, rows: np.ndarray, cols: np.ndarray) -> float:
    """lambda_2 of the Laplacian of a connected graph of n >= 2 nodes, edges
    ``rows``-``cols``: a dense symmetric eigensolver up to DENSE_EIGEN_ROBOTS nodes
    (a few ms at 400), else the two eigenvalues nearest a small negative shift of
    the sparse Laplacian (shift-invert Lanczos), which needs no n x n matrix: the
    metrics of a swarm of thousands stay within the memory of its distances."""
    degree = (np.bincount(rows, minlength=n) + np.bincount(cols, minlength=n)).astype(float)
    if n <= DENSE_EIGEN_ROBOTS:
        laplacian = np.diag(degree)
        laplacian[rows, cols] = -1.0
        laplacian[cols, rows] = -1.0
        value = scipy.linalg.eigvalsh(laplacian)[1]
    else:
        index = np.concatenate([rows, cols, np.arange(n)])
        other = np.concatenate([cols, rows, np.arange(n)])
        weight = np.concatenate([-np.ones(2 * len(rows)), degree])
        laplacian = csr_matrix((weight, (index, other)), shape=(n, n))
        # Eigenvalues nearest the shift: 0 (the constant vector) and lambda_2.
        values = scipy.sparse.linalg.eigsh(laplacian, k=2, sigma=-EIGEN_SHIFT,
                                           which="LM", return_eigenvectors=False)
        value = np.sort(values)[1]
    return max(float(value), 0.0)   # rounding can leave a tiny negative


def min_separation(pos: np.ndarray, dist: np.ndarray | None = None, period=None) -> float:
    """Smallest centre-to-centre distance of ``pos`` (n, 2), metres (inf for fewer
    than two robots); ``dist`` and ``period`` as for :func:`fragments`."""
    pos, dist = _distances(pos, dist, period)
    if len(pos) < 2:
        return math.inf
    return float(dist.min())


def velocity_mismatch(vel: np.ndarray) -> float:
    """Olfati-Saber's velocity mismatch K(v) of velocities ``vel`` (n, 2), m/s:
    ``K = 1/2 sum_i |v_i - v_mean|^2``, m^2/s^2 (NaN for no robots).

    The kinetic energy, for unit masses, of the robots' motion relative to the
    flock's mean velocity: the velocity mismatch function of Olfati-Saber 2006
    (IEEE TAC 51(3)), the kinetic part of the Hamiltonian H = V(q) + K(v) whose
    decrease his stability analysis uses to show that the velocities of a flock
    come to one, and the velocity mismatch his simulations plot against time. 0
    when all robots move with one velocity; half the sum, as the paper's, so it
    grows with n: divide by n for a mean per robot.
    """
    vel = np.asarray(vel, dtype=float).reshape(-1, 2)
    if len(vel) == 0:
        return math.nan
    relative = vel - vel.mean(axis=0)
    return 0.5 * float(np.sum(relative * relative))


def _edge_deviations(pos, spacing, sensing_range, dist, period) -> np.ndarray:
    """``(d_ij - spacing)^2`` (m^2) of each edge of the sensing graph, one per pair."""
    pos, dist = _distances(pos, dist, period)
    if len(pos) < 2:
        return np.empty(0)
    near = dist[dist <= sensing_range]
    return (near - spacing) ** 2


def deviation_energy(pos: np.ndarray, spacing: float, sensing_range: float,
                     dist: np.ndarray | None = None, period=None) -> float:
    """Olfati-Saber's deviation energy of ``pos`` (n, 2), metres, from a lattice of
    spacing ``spacing`` m, normalised by ``spacing^2``: dimensionless, >= 0.

    Olfati-Saber 2006 (IEEE TAC 51(3)), Eq. (7), with the pair potential
    psi(z) = z^2::

        E(q) = 1 / (|E(q)| + 1)  sum_i sum_{j in N_i} (|q_j - q_i| - d)^2

    over the proximity net, whose edge set E(q) holds the ordered pairs (i, j),
    i != j, within range (so each pair counts twice, in the sum and in |E|; the
    + 1 keeps E defined with no edges, when it is 0). His simulations plot the
    normalised ``E(q) / d^2``, returned here. It is 0 for an alpha-lattice, every
    neighbour exactly ``d`` away (an equilateral triangle of side d; a hexagonal
    patch whose second neighbours, sqrt(3) d away, are out of range), and about
    the mean ``((d_ij - d) / d)^2`` over neighbour pairs for a large flock. The
    same reading of Eq. (7) is in OptFlock's ``agentcoord_OS.m`` (Montanari et
    al.). Edges: ``d_ij <= sensing_range`` (the paper: <), as :func:`fragments`;
    ``dist`` and ``period`` as there.
    """
    if not spacing > 0:
        raise ValueError(f"spacing: must be > 0 metres, got {spacing}")
    pos = np.asarray(pos, dtype=float).reshape(-1, 2)
    if len(pos) == 0:
        return math.nan
    squares = _edge_deviations(pos, spacing, sensing_range, dist, period)
    ordered_pairs = 2 * len(squares)
    return 2.0 * float(squares.sum()) / (ordered_pairs + 1) / spacing ** 2


def lattice_deviation(pos: np.ndarray, spacing: float, sensing_range: float,
                      dist: np.ndarray | None = None, period=None) -> float:
    """Mean squared deviation ``(d_ij - spacing)^2`` over neighbour pairs, square metres
    (NaN when no two robots are within ``sensing_range``): the plain mean of the
    terms of :func:`deviation_energy`, in metres and with no + 1. ``dist`` and
    ``period`` as for :func:`fragments`."""
    squares = _edge_deviations(pos, spacing, sensing_range, dist, period)
    return float(squares.mean()) if len(squares) else math.nan


def lattice_spacing(cfg, registry=None) -> float:
    """The lattice spacing d (metres) of :func:`deviation_energy` for config ``cfg``.

    A controller with a lattice of its own names the config attribute holding its
    distance in its registry metadata, ``lattice_distance="<attribute>"``; for
    every other controller (the paper's among them) it is the distance the robots
    keep apart, ``cfg.avoidance_distance``. ``registry`` is the controller registry
    (default :data:`controllers.CONTROLLERS`).
    """
    d = _controller_setting(cfg, "lattice_distance", registry)
    return float(cfg.avoidance_distance) if d is None else d


def lattice_range(cfg, registry=None) -> float:
    """The range (metres) of the proximity graph :func:`deviation_energy` sums over:
    a lattice controller's interaction range, named in its registry metadata as
    ``lattice_range_ratio="<attribute>"`` (times its lattice distance: Olfati-Saber's
    r = kappa d), else the sensing range."""
    ratio = _controller_setting(cfg, "lattice_range_ratio", registry)
    return float(cfg.sensing_range) if ratio is None else ratio * lattice_spacing(cfg, registry)


def _controller_setting(cfg, key: str, registry) -> float | None:
    """The config value that ``cfg``'s controller names in its registry metadata
    ``key``, or None when it names none."""
    if registry is None:
        # Imported here: the metrics of a saved run need no controllers or behaviours.
        from controllers import CONTROLLERS as registry
    name = registry.entry(cfg.controller).meta.get(key)
    if name is None:
        return None
    if not hasattr(cfg, name):
        raise ConfigError(f"controller {cfg.controller!r}: {key} names {name!r}, which is "
                          f"not a config setting")
    return float(getattr(cfg, name))


@dataclass(frozen=True)
class Geometry:
    """The static geometry that clearance needs: arena and obstacles.

    Attributes
    ----------
    arena : (xmin, xmax, ymin, ymax), metres
    obstacles : ObstacleSet
    """

    arena: tuple
    obstacles: ObstacleSet

    @classmethod
    def from_config(cls, cfg) -> "Geometry":
        return cls(tuple(cfg.arena), ObstacleSet.from_vertices(cfg.obstacles))


def clearance(pos: np.ndarray, geometry, radius: float, period=None) -> float:
    """Smallest gap between the edge of a robot at ``pos`` (n, 2), metres, of body
    ``radius`` m and a wall or obstacle of ``geometry`` (anything with ``.arena`` and
    ``.obstacles``: a :class:`Geometry` or the simulator's ``World``), metres:
    negative when a robot overlaps one, inf for no robots. A periodic arena
    (``period`` not None) has no walls: obstacles only (inf with none)."""
    pos = np.asarray(pos, dtype=float).reshape(-1, 2)
    if len(pos) == 0:
        return math.inf
    if period is not None:
        if len(geometry.obstacles) == 0:
            return math.inf
        return float(geometry.obstacles.clearance(pos).min()) - radius
    return float(clearance_at(pos, geometry.obstacles, geometry.arena).min()) - radius


def turn_rates(before: np.ndarray, after: np.ndarray, dt: float) -> np.ndarray:
    """|heading change| / ``dt`` of each robot moving (at least TURNING_SPEED m/s) in
    both velocities ``before`` and ``after`` (n, 2), m/s, one step ``dt`` s apart:
    (m,) rad/s, for the m robots moving in both."""
    moving = ((np.hypot(before[:, 0], before[:, 1]) >= TURNING_SPEED)
              & (np.hypot(after[:, 0], after[:, 1]) >= TURNING_SPEED))
    a = np.arctan2(before[moving, 1], before[moving, 0])
    b = np.arctan2(after[moving, 1], after[moving, 0])
    return np.abs(np.mod(b - a + np.pi, 2.0 * np.pi) - np.pi) / dt


def flock_metrics(pos: np.ndarray, vel: np.ndarray, sensing_range: float,
                  geometry=None, radius: float = 0.0, target=None,
                  min_clearance: float | None = None, spacing: float | None = None,
                  period=None, lattice_range: float | None = None) -> dict:
    """Every metric of one instant, sharing one set of pair distances and one
    sensing graph.

    Parameters
    ----------
    pos : (n, 2) float, metres
    vel : (n, 2) float, m/s
    sensing_range : float, metres
    geometry : optional, anything with ``.arena`` and ``.obstacles``; without it
        clearance is NaN
    radius : float, metres, robot body radius (for clearance)
    target : (2,) float, metres, optional; without it ``centroid_to_target_m`` is NaN
    min_clearance : float, metres, optional; the clearance if the caller knows it
    spacing : float, metres, optional: the lattice spacing of
        ``deviation_energy`` (:func:`lattice_spacing`); without it that is NaN
    period : (Lx, Ly), metres, or None: the box of a periodic arena (pairs,
        centroid and the distance to the target are then minimum images, and
        clearance is to obstacles only)
    lattice_range : float, metres, optional: the range of the graph
        ``deviation_energy`` sums over (:func:`lattice_range`; default
        ``sensing_range``)

    Returns a dict with the keys of :data:`COLUMNS` except ``t_s``, ``step`` and the
    turn rates.
    """
    pos = np.asarray(pos, dtype=float).reshape(-1, 2)
    vel = np.asarray(vel, dtype=float).reshape(-1, 2)
    n = len(pos)
    dist = pair_distances(pos, period) if n > 1 else None
    speed = np.hypot(vel[:, 0], vel[:, 1])
    centre = centroid(pos, period)
    if min_clearance is None:
        min_clearance = (clearance(pos, geometry, radius, period) if geometry is not None
                         else math.nan)
    to_target = (float(np.hypot(*minimum_image(centre - np.asarray(target, dtype=float),
                                               period)))
                 if target is not None else math.nan)
    if n > 1:
        rows, cols = _edges(n, dist, sensing_range)
        count = _component_count(n, rows, cols)
        algebraic = 0.0 if count > 1 else _fiedler_value(n, rows, cols)
    else:
        count, algebraic = n, math.nan
    return {
        "order": order(vel),
        "cohesion_radius_m": cohesion_radius(pos, period),
        "fragments": count,
        "connectivity": (n - count) / (n - 1) if n > 1 else (1.0 if n else math.nan),
        "algebraic_connectivity": algebraic,
        "min_separation_m": min_separation(pos, dist),
        "min_clearance_m": float(min_clearance),
        "deviation_energy": (deviation_energy(pos, spacing, sensing_range if lattice_range
                                              is None else lattice_range, dist)
                             if spacing is not None else math.nan),
        "velocity_mismatch": velocity_mismatch(vel),
        "mean_speed_mps": float(speed.mean()) if len(speed) else math.nan,
        "moving_fraction": float((speed > STOPPED_SPEED).mean()) if len(speed) else math.nan,
        "centroid_x_m": float(centre[0]),
        "centroid_y_m": float(centre[1]),
        "centroid_to_target_m": to_target,
    }


# --------------------------------------------------------------------------------------
# Time series during a run
# --------------------------------------------------------------------------------------
class MetricsRecorder:
    """An ``on_step`` callable that keeps the flocking metrics over a run.

    The first state it sees and then every ``every``-th step are recorded; the
    last state seen is added when the rows are read, so the series always ends
    at the end of the run.

    Parameters
    ----------
    cfg : Config
        Supplies sensing range, radius, arena, obstacles, target, the controller
        (for the lattice spacing, :func:`lattice_spacing`) and the boundary.
    every : int
        Record every ``every``-th simulation step (default 10, i.e. 0.1 s at dt 0.01).
    graph_range : float, metres, optional
        The range of the graph that ``fragments``, ``connectivity`` and
        ``algebraic_connectivity`` are taken on (default the sensing range; a lattice
        controller's own is :func:`lattice_range`, Olfati-Saber's proximity net).

    Attributes
    ----------
    spacing : float, metres, the lattice spacing of the deviation energy
    period : (Lx, Ly), metres, the arena's width and height when its boundary is
        periodic (``cfg.boundary == "periodic"``), else None (walls); the pairwise
        metrics take it

    Examples
    --------
    >>> recorder = MetricsRecorder(cfg)                      # doctest: +SKIP
    >>> result = flocking_sim.run(cfg, on_step=recorder)     # doctest: +SKIP
    >>> recorder.write_csv("metrics.csv")                    # doctest: +SKIP
    >>> recorder.summary()["mean_order"]                     # doctest: +SKIP
    """

    def __init__(self, cfg, every: int = 10, graph_range: float | None = None):
        every = int(every)
        if every < 1:
            raise ValueError(f"every: must be >= 1, got {every}")
        self.every = every
        self.graph_range = float(cfg.sensing_range if graph_range is None else graph_range)
        self.radius = float(cfg.radius)
        self.target = np.asarray(cfg.target, dtype=float)
        self.geometry = Geometry.from_config(cfg)
        self.dt = float(cfg.dt)
        self.spacing = lattice_spacing(cfg)
        self.lattice_range = lattice_range(cfg)
        xmin, xmax, ymin, ymax = (float(v) for v in cfg.arena)
        self.period = ((xmax - xmin, ymax - ymin)
                       if getattr(cfg, "boundary", "walls") == "periodic" else None)
        self._rows: list[dict] = []
        self._last = None   # (t, steps, pos, vel, clearance, previous vel, turn rates) now
        self._last_recorded = None  # steps of the latest recorded row

    def __call__(self, state) -> None:
        # The simulator's state already carries its clearance and the velocity before
        # (for turn rates over one step); reuse them when present.
        drive = getattr(state, "drive", None)
        self._last = (state.t, state.steps, state.pos, state.vel,
                      getattr(state, "min_clearance", None),
                      getattr(state, "previous_vel", None),
                      None if drive is None else drive.turn)
        if self._last_recorded is None or state.steps % self.every == 0:
            self._record(*self._last)

    def _record(self, t, steps, pos, vel, min_clearance=None, previous_vel=None,
                turns=None) -> None:
        row = {"t_s": float(t), "step": int(steps)}
        row.update(flock_metrics(pos, vel, self.graph_range, self.geometry, self.radius,
                                 self.target, min_clearance, self.spacing, self.period,
                                 self.lattice_range))
        if turns is not None:       # unicycle robots: their own turn rates (rad/s)
            rates = np.abs(np.asarray(turns, dtype=float).reshape(-1))
        elif previous_vel is not None:
            rates = turn_rates(np.asarray(previous_vel).reshape(-1, 2),
                               np.asarray(vel).reshape(-1, 2), self.dt)
        else:
            rates = np.empty(0)
        row["median_turn_rate_radps"] = float(np.median(rates)) if len(rates) else math.nan
        # A robot turning at the limit turns at it up to rounding: 1e-9 relative slack.
        row["turning_within_limit"] = (float(np.mean(rates <= TURN_LIMIT * (1 + 1e-9)))
                                       if len(rates) else math.nan)
        self._rows.append(row)
        self._last_recorded = steps

    @property
    def rows(self) -> list[dict]:
        """Recorded rows (dicts keyed by :data:`COLUMNS`), ending at the last state seen."""
        if self._last is not None and self._last[1] != self._last_recorded:
            self._record(*self._last)
        return self._rows

    def summary(self) -> dict:
        """Run-level figures from the series.

        ``mean_order`` averages the order after the start (the random initial
        headings are left out) up to the end of the run: the flock in transit.
        ``final_order`` is the order at the end. Fragments, cohesion, separation
        and clearance extremes are over the recorded samples only (the run
        summary has exact per-step separation and clearance). ``transit_order``,
        ``transit_median_turn_rate_radps`` and ``transit_turning_within_limit`` are
        means over the samples of the last 70 % of the run, the flock in transit.
        ``final_connectivity``, ``final_algebraic_connectivity``,
        ``final_deviation_energy`` and ``final_velocity_mismatch`` are those metrics
        at the end; ``min_connectivity`` is the least connected sample (1: the
        sensing graph stayed connected at every sample).
        """
        rows = self.rows
        if not rows:
            nan = math.nan
            return {"mean_order": nan, "final_order": nan, "max_fragments": 0,
                    "final_fragments": 0, "mean_cohesion_radius_m": nan,
                    "max_cohesion_radius_m": nan, "transit_order": nan,
                    "transit_median_turn_rate_radps": nan,
                    "transit_turning_within_limit": nan, "final_connectivity": nan,
                    "min_connectivity": nan, "final_algebraic_connectivity": nan,
                    "final_deviation_energy": nan, "final_velocity_mismatch": nan,
                    "samples": 0}
        orders = np.array([r["order"] for r in rows], dtype=float)
        transit = orders[1:] if len(orders) > 1 else orders
        cohesion = np.array([r["cohesion_radius_m"] for r in rows], dtype=float)
        frags = [r["fragments"] for r in rows]
        late = [r for r in rows if r["t_s"] >= 0.3 * rows[-1]["t_s"]]

        connected = np.array([r["connectivity"] for r in rows], dtype=float)

        def late_mean(key):
            return _nanmean(np.array([r[key] for r in late], dtype=float))

        return {
            "mean_order": _nanmean(transit),
            "final_order": float(orders[-1]),
            "max_fragments": int(max(frags)),
            "final_fragments": int(frags[-1]),
            "mean_cohesion_radius_m": _nanmean(cohesion),
            "max_cohesion_radius_m": float(np.nanmax(cohesion)) if np.isfinite(cohesion).any()
            else math.nan,
            "transit_order": late_mean("order"),
            "transit_median_turn_rate_radps": late_mean("median_turn_rate_radps"),
            "transit_turning_within_limit": late_mean("turning_within_limit"),
            "final_connectivity": float(rows[-1]["connectivity"]),
            "min_connectivity": float(np.nanmin(connected)) if np.isfinite(connected).any()
            else math.nan,
            "final_algebraic_connectivity": float(rows[-1]["algebraic_connectivity"]),
            "final_deviation_energy": float(rows[-1]["deviation_energy"]),
            "final_velocity_mismatch": float(rows[-1]["velocity_mismatch"]),
            "samples": len(rows),
        }

    def write_csv(self, path) -> None:
        """Write the series as CSV (header :data:`COLUMNS`), atomically: no half file."""
        rows = self.rows

        def write(tmp):
            with open(tmp, "w", newline="") as fh:
                writer = csv.writer(fh)
                writer.writerow(COLUMNS)
                for row in rows:
                    writer.writerow([_cell(row.get(c, math.nan)) for c in COLUMNS])

        atomic_write(path, write, "metrics")


def _nanmean(values: np.ndarray) -> float:
    finite = values[np.isfinite(values)]
    return float(finite.mean()) if len(finite) else math.nan


def _cell(value) -> str:
    if isinstance(value, float):
        return "" if math.isnan(value) else repr(value)
    return str(value)


def read_csv(path) -> dict:
    """Read a metrics CSV written by :meth:`MetricsRecorder.write_csv`.

    Returns
    -------
    dict of column name -> (T,) float array (empty cells are NaN)
    """
    with open(path, newline="") as fh:
        reader = csv.reader(fh)
        try:
            header = next(reader)
        except StopIteration:
            raise ValueError(f"{path}: empty file, expected a metrics CSV") from None
        missing = [c for c in ("t_s", "order") if c not in header]
        if missing:
            raise ValueError(f"{path}: not a metrics CSV (missing column "
                             f"{', '.join(missing)})")
        columns = {name: [] for name in header}
        for line_no, record in enumerate(reader, start=2):
            if len(record) != len(header):
                raise ValueError(f"{path}:{line_no}: expected {len(header)} values, "
                                 f"got {len(record)}")
            for name, text in zip(header, record):
                try:
                    columns[name].append(float(text) if text != "" else math.nan)
                except ValueError:
                    raise ValueError(f"{path}:{line_no}: {name}: not a number: "
                                     f"{text!r}") from None
    return {name: np.asarray(values, dtype=float) for name, values in columns.items()}
