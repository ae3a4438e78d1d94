"""Navigation strategies: where each robot wants to go.

A strategy turns positions into one attractor per robot, which the homing
behaviour steers towards, so the five behaviours and their weights stay the same
whichever strategy runs. The interface::

    strategy = make_strategy(cfg, world)
    nav = strategy.init(pos)                     # per-robot navigation state
    attractor, nav = strategy.attractors(pos, nav)

``attractor`` is (n, 2), metres; a NaN row means "no attractor": that robot
senses nothing to home on and keeps moving by following its neighbours.
``attractors`` is called once per simulation step (``cfg.dt``) and is a pure
function of its arguments: all per-robot memory lives in ``nav``, whose first
axis (or every field's first axis) is the robot.

Strategies
----------
``waypoints``, ``reactive``
    Follow the route (:class:`RouteStrategy`): coordinates known to every robot, or
    the paper's intensity landmarks, sensed only where bright enough.
``potential_field``
    Attraction to the target, repulsion from obstacles and walls, escapes from
    local minima (:class:`PotentialFieldStrategy`).
``dijkstra``, ``astar``
    One global plan on an inflated occupancy grid, computed when the strategy is
    built (:func:`plan_route`), followed from waypoint to visible waypoint
    (:class:`PlannedRouteStrategy`).

Run ``python navigation.py --help`` for a demo that plans a scenario, prints the
plan and optionally draws it.
"""

from __future__ import annotations

import functools
import heapq
import math
import warnings
from dataclasses import dataclass, fields
from typing import ClassVar

import numpy as np

from parameters import ConfigError, naming_sources, suggest
from registry import Registry
from obstacles import ObstacleSet, clearance_at, point_segment_distance, wall_clearance


class NavigationError(ConfigError):
    """A strategy cannot be built for this scenario (unknown name, unreachable target)."""


class StallWarning(RuntimeWarning):
    """Robots following the potential field keep stalling: a local minimum they cannot leave."""


class RouteWarning(UserWarning):
    """A leg of the reactive route is longer than the sensing range: a robot at one
    landmark cannot sense the next."""


# --------------------------------------------------------------------------------------
# Route following: explicit waypoints and reactive landmarks
# --------------------------------------------------------------------------------------
# Robots x route points up to which a lost robot's next landmark is looked up by testing
# every point; above it, a k-d tree of the points gives the candidates first.
SMALL_LOOKUP = 4096


@dataclass(frozen=True)
class RouteStrategy:
    """Follow an ordered list of landmarks ending at the target, one index per robot.

    Landmark j shines with intensity ``strengths[j] / d**2`` at distance d metres (an
    inverse-square law), and a robot senses it, with its bearing, when that intensity
    is at least ``threshold``. Robot i heads for landmark ``nav[i]`` and moves on to the
    next one when it senses the next one and either

    * the current one is brighter than it is at ``reach`` metres (the robot is there),
    * the next one is brighter than the current one, or
    * the next one is brighter than it shines at the current landmark (the robot is
      past the current one, though perhaps off to the side of it).

    A robot that senses neither heads for the first later landmark it senses; with
    ``recovery`` "any", sensing no later one, for the latest landmark it senses (a
    robot carried off the route past its landmarks takes the route up again there).
    It has no attractor (NaN) when it senses none of these. Only intensities enter
    these choices; the attractor is the chosen landmark's position, of which homing
    uses the bearing.

    With ``noise`` > 0 each reading is multiplied by ``1 + noise * z``, z a standard
    normal (cut at 4) drawn from a hash of the robot's position and the landmark: a
    fresh draw wherever a robot moves, the same on every rerun, and no generator state
    (a run alone and in a batch stay equal).

    ``waypoints`` is the same rule with ``threshold`` 0 and no noise: every point is
    sensed from everywhere, and brighter means nearer.

    Attributes
    ----------
    points : (m, 2) float, metres; the last one is the target
    strengths : (m,) float, intensity at 1 m
    reach : float, metres
    threshold : float, the weakest intensity sensed
    noise : float, relative standard deviation of a reading
    recovery : "later" (only later landmarks) or "any"
    """

    name: str
    points: np.ndarray
    strengths: np.ndarray
    reach: float
    threshold: float = 0.0
    noise: float = 0.0
    recovery: str = "later"
    robots_independent: ClassVar[bool] = True

    @functools.cached_property
    def at_reach(self) -> np.ndarray:
        """Each landmark's intensity at ``reach`` metres, (m,)."""
        return self.strengths / self.reach ** 2

    @functools.cached_property
    def at_previous(self) -> np.ndarray:
        """Each landmark's intensity at the landmark before it, (m,) (inf for the first)."""
        gap = np.sum(np.diff(self.points, axis=0) ** 2, axis=1)
        with np.errstate(divide="ignore"):
            return np.append(np.inf, self.strengths[1:] / gap)

    @functools.cached_property
    def sensing_range(self) -> float:
        """Farthest any landmark can be sensed, metres (inf for waypoints)."""
        if self.threshold <= 0:
            return math.inf
        return math.sqrt(self.strengths.max() * (1.0 + 4.0 * self.noise) / self.threshold)

    def readings(self, pos: np.ndarray, index: np.ndarray) -> np.ndarray:
        """The intensity robots at ``pos`` (k, 2) sense of landmarks ``index`` (k,) or
        (k, c): same shape as ``index``."""
        delta = pos.reshape(pos.shape[:1] + (1,) * (index.ndim - 1) + (2,)) - np.take(
            self.points, index, axis=0)
        delta *= delta
        with np.errstate(divide="ignore"):
            intensity = np.take(self.strengths, index) / (delta[..., 0] + delta[..., 1])
        if self.noise > 0:
            intensity *= np.maximum(1.0 + self.noise * _position_normal(pos, index), 0.0)
        return intensity

    def init(self, pos: np.ndarray) -> np.ndarray:
        """Every robot starts heading for the first route point: (n,) int."""
        return np.zeros(len(pos), dtype=np.int64)

    def attractors(self, pos: np.ndarray, nav: np.ndarray):
        last = len(self.points) - 1
        cur = nav
        nxt = np.minimum(cur + 1, last)
        # Only the current and the next landmark matter to each robot.
        i_cur = self.readings(pos, cur)
        i_nxt = self.readings(pos, nxt)
        sensed_nxt = i_nxt >= self.threshold
        passed = sensed_nxt & ((i_cur > np.take(self.at_reach, cur)) | (i_nxt > i_cur)
                               | (i_nxt > np.take(self.at_previous, nxt)))
        moved = (cur < last) & passed
        nav = np.where(moved, nxt, cur)
        attractor = np.take(self.points, nav, axis=0)
        sensed = np.where(moved, sensed_nxt, i_cur >= self.threshold)
        lost = ~sensed if self.recovery == "any" else ~sensed & (nav < last)
        if lost.any():
            rows = np.flatnonzero(lost)
            first = self._sensed_after(pos[rows], nav[rows])
            behind = first > last
            if self.recovery == "any" and behind.any():     # the latest one sensed
                first[behind] = self._sensed_after(pos[rows[behind]], nav[rows[behind]],
                                                   latest=True)
            rows, first = rows[first <= last], first[first <= last]
            nav[rows] = first
            attractor[rows] = np.take(self.points, first, axis=0)
            sensed[rows] = True
        attractor[~sensed] = np.nan
        return attractor, nav

    def _sensed_after(self, pos: np.ndarray, after: np.ndarray, latest: bool = False,
                      direct: bool | None = None) -> np.ndarray:
        """For robots at ``pos`` (k, 2): the lowest route index above ``after`` (k,) whose
        landmark each senses (as in :meth:`attractors`), or with ``latest`` the highest
        index of any landmark it senses, ``after`` ignored; the number of landmarks where
        a robot senses none: (k,) int.

        ``direct`` (default: for at most SMALL_LOOKUP robots x landmarks) reads every
        landmark. Otherwise only robots in cells near the route are looked at (a big
        swarm is mostly far from every landmark); a k-d tree of the landmarks gives
        their candidates within :attr:`sensing_range`, which are then read as
        everywhere else here: the same answer.
        """
        m = len(self.points)
        if direct is None:
            direct = len(pos) * m <= SMALL_LOOKUP
        if direct:
            index = np.broadcast_to(np.arange(m), (len(pos), m))
            ok = self.readings(pos, index) >= self.threshold
            if not latest:
                ok &= index > after[:, None]
            return _lowest_or_highest(ok, index, m, latest)
        tree, most, origin, near = self._route_lookup
        first = np.full(len(pos), m)
        cell = np.floor((pos - origin) / self.sensing_range)
        rows = np.flatnonzero(((cell >= 0) & (cell < near.shape)).all(axis=1))
        cell = cell[rows].astype(int)
        rows = rows[near[cell[:, 0], cell[:, 1]]]
        bound = self.sensing_range * (1 + 1e-9) + 1e-12         # candidates, not the test
        _, index = tree.query(pos[rows], k=most, distance_upper_bound=bound)
        index = index.reshape(len(rows), most)
        ok = index < m
        if not latest:
            ok &= index > after[rows, None]
        index = np.minimum(index, m - 1)
        ok &= self.readings(pos[rows], index) >= self.threshold
        first[rows] = _lowest_or_highest(ok, index, m, latest)
        return first

    @functools.cached_property
    def _route_lookup(self):
        """(k-d tree of the landmarks, most landmarks one robot can sense, grid origin,
        cells near the route), built on first use (only reactive robots that lose the
        route need it)."""
        from scipy.spatial import cKDTree

        side = self.sensing_range
        tree = cKDTree(self.points)
        # Landmarks a robot senses are at most 2 x range apart: so at most as many as
        # any landmark has within 2 x range (a little more, for rounding).
        most = int(np.max(tree.query_ball_point(self.points, 2.0 * side * (1 + 1e-8),
                                                return_length=True)))
        # Cells of side sensing_range that some landmark's sensing disc touches (its
        # bounding square is 2 cells wide; one cell more for rounding).
        origin = self.points.min(axis=0) - 2.0 * side
        shape = np.floor((self.points.max(axis=0) + 2.0 * side - origin) / side)
        near = np.zeros(tuple(shape.astype(int) + 1), dtype=bool)
        low = np.floor((self.points - side * (1 + 1e-9) - 1e-12 - origin) / side)
        for i0, j0 in low.astype(int):
            near[i0:i0 + 4, j0:j0 + 4] = True
        return tree, min(max(most, 1), len(self.points)), origin, near


def _lowest_or_highest(ok: np.ndarray, index: np.ndarray, none: int, highest: bool) -> np.ndarray:
    """Per row of ``index`` (k, c): its lowest (or ``highest``) entry where ``ok``,
    else ``none``: (k,) int."""
    if not highest:
        return np.where(ok, index, none).min(axis=1)
    top = np.where(ok, index, -1).max(axis=1)
    return np.where(top < 0, none, top)


def _position_normal(pos: np.ndarray, index: np.ndarray) -> np.ndarray:
    """Standard normal draws, cut at +-4, one per robot at ``pos`` (k, 2) and landmark
    ``index`` (k,) or (k, c): a hash of the position's bits and the index (SplitMix64,
    then Box-Muller), so the same place and landmark always give the same draw."""
    bits = np.ascontiguousarray(pos, dtype=np.float64).view(np.uint64).reshape(-1, 2)
    bits = bits.reshape(pos.shape[:1] + (1,) * (index.ndim - 1) + (2,))
    with np.errstate(over="ignore"):
        key = (bits[..., 0] ^ (bits[..., 1] * _U64(0x9E3779B97F4A7C15))
               ^ (index.astype(np.uint64) * _U64(0xD1B54A32D192ED03)))
    key, u1 = _splitmix64(key)
    _, u2 = _splitmix64(key)
    z = np.sqrt(-2.0 * np.log1p(-u1)) * np.cos(2.0 * math.pi * u2)
    return np.clip(z, -4.0, 4.0)


def _distance(pos: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Row-wise distance between (..., 2) arrays (broadcast), as pdist computes it."""
    delta = pos - points
    delta *= delta
    return np.sqrt(delta[..., 0] + delta[..., 1])


# --------------------------------------------------------------------------------------
# Occupancy grid
# --------------------------------------------------------------------------------------
_SQRT2 = math.sqrt(2.0)
_MAX_CELLS = 4_000_000           # a finer grid than this is a configuration mistake


@dataclass(frozen=True)
class OccupancyGrid:
    """The arena cut into square cells, each free or blocked.

    Cell ``(row, col)`` has its centre at ``origin + ((col + 0.5) * resolution,
    (row + 0.5) * resolution)``; rows grow with y.

    Attributes
    ----------
    clearance : (rows, cols) float, metres from each cell centre to the nearest
        obstacle boundary or wall (negative inside an obstacle)
    free : (rows, cols) bool, ``clearance >= inflation``
    origin : (2,) float, metres, the lower-left corner of the arena
    resolution : float, metres, the cell side
    inflation : float, metres, robot radius plus planner margin
    """

    clearance: np.ndarray
    free: np.ndarray
    origin: np.ndarray
    resolution: float
    inflation: float

    @property
    def shape(self) -> tuple:
        return self.free.shape

    @property
    def path_clearance(self) -> float:
        """Clearance kept by every segment joining two 8-neighbouring free cells, metres.

        Any point of such a segment lies within ``resolution / sqrt(2)`` of one of
        its ends, and clearance changes at most as fast as position.
        """
        return self.inflation - self.resolution / _SQRT2

    def cells(self, points: np.ndarray) -> np.ndarray:
        """Grid cell ``(row, col)`` of each point, (k, 2) int, clipped into the grid."""
        rows, cols = self.free.shape
        idx = np.floor((np.asarray(points, dtype=float) - self.origin) / self.resolution)
        idx = idx.astype(np.int64)
        return np.column_stack([np.clip(idx[:, 1], 0, rows - 1), np.clip(idx[:, 0], 0, cols - 1)])

    def centres(self, cells: np.ndarray) -> np.ndarray:
        """Centres of cells ``(row, col)``, (k, 2) float, metres."""
        cells = np.asarray(cells).reshape(-1, 2)
        return self.origin + (cells[:, ::-1] + 0.5) * self.resolution


def occupancy_grid(obstacles: ObstacleSet, arena, resolution: float,
                   inflation: float) -> OccupancyGrid:
    """Occupancy grid of the arena with obstacles and walls inflated by ``inflation``.

    Parameters
    ----------
    obstacles : ObstacleSet
    arena : (xmin, xmax, ymin, ymax), metres
    resolution : float, metres, cell side
    inflation : float, metres; a cell is free when its centre is at least this far
        from every obstacle and wall

    Examples
    --------
    >>> g = occupancy_grid(ObstacleSet.from_vertices([]), (0, 1, 0, 1), 0.25, 0.2)
    >>> g.free.astype(int)
    array([[0, 0, 0, 0],
           [0, 1, 1, 0],
           [0, 1, 1, 0],
           [0, 0, 0, 0]])
    """
    xmin, xmax, ymin, ymax = arena
    # Cell counts as floats first: a tiny resolution makes them too big for an int.
    width, height = (xmax - xmin) / resolution, (ymax - ymin) / resolution
    if max(width, 1.0) * max(height, 1.0) > _MAX_CELLS:
        raise NavigationError(f"grid_resolution: {resolution:g} m makes a {height:.3g} x "
                              f"{width:.3g} grid, more than {_MAX_CELLS} cells; use a coarser "
                              f"resolution")
    cols = max(1, int(math.ceil(width - 1e-9)))
    rows = max(1, int(math.ceil(height - 1e-9)))
    xs = xmin + (np.arange(cols) + 0.5) * resolution
    ys = ymin + (np.arange(rows) + 0.5) * resolution
    gx, gy = np.meshgrid(xs, ys)
    pts = np.column_stack([gx.ravel(), gy.ravel()])
    clear = np.empty(len(pts))
    for s in range(0, len(pts), 8192):        # bounded (chunk, edges) temporaries
        clear[s:s + 8192] = clearance_at(pts[s:s + 8192], obstacles, arena)
    clear = clear.reshape(rows, cols)
    return OccupancyGrid(_frozen(clear), _frozen(clear >= inflation),
                         _frozen(np.array([xmin, ymin], dtype=float)), float(resolution),
                         float(inflation))


def _frozen(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


# --------------------------------------------------------------------------------------
# One search for Dijkstra and A*
# --------------------------------------------------------------------------------------
# 8-connected moves (drow, dcol, length in cells).
_MOVES = ((1, 0, 1.0), (-1, 0, 1.0), (0, 1, 1.0), (0, -1, 1.0),
          (1, 1, _SQRT2), (1, -1, _SQRT2), (-1, 1, _SQRT2), (-1, -1, _SQRT2))
HEURISTICS = {"dijkstra": None, "astar": "octile"}


@dataclass(frozen=True)
class SearchResult:
    """Outcome of :func:`grid_search`.

    Attributes
    ----------
    cells : (k, 2) int, the path's cells ``(row, col)`` from start to goal; (0, 2) if none
    cost : float, path length in metres (inf when the goal is unreachable)
    expanded : int, nodes taken off the priority queue and expanded
    """

    cells: np.ndarray
    cost: float
    expanded: int

    @property
    def found(self) -> bool:
        return len(self.cells) > 0


def octile(dr, dc):
    """Length in cells of the shortest 8-connected move sequence over (dr, dc) free cells
    (ints or int arrays, broadcast)."""
    dr, dc = np.abs(dr), np.abs(dc)
    return (dr + dc) + (_SQRT2 - 2.0) * np.minimum(dr, dc)


def grid_search(free: np.ndarray, start, goal, resolution: float = 1.0,
                heuristic: str | None = None) -> SearchResult:
    """Shortest 8-connected path on a boolean grid: Dijkstra, or A* with a heuristic.

    One heapq best-first search (:func:`_best_first`). With ``heuristic=None`` it
    is Dijkstra's algorithm; with ``"octile"`` it is A*: the octile distance never
    overestimates the remaining cost and is consistent, so both return paths of
    the same (optimal) cost and A* expands no more nodes. Diagonal moves may not
    cut a blocked corner: both orthogonal neighbours must be free.

    Parameters
    ----------
    free : (rows, cols) bool
    start, goal : (row, col) int, free cells
    resolution : float, metres per cell (scales the cost)
    heuristic : None or "octile"

    Returns
    -------
    SearchResult
    """
    if heuristic not in (None, "octile"):
        raise ValueError(f"heuristic: expected None or 'octile', got {heuristic!r}")
    rows, cols = free.shape
    sr, sc = int(start[0]), int(start[1])
    gr, gc = int(goal[0]), int(goal[1])
    for name, (r, c) in (("start", (sr, sc)), ("goal", (gr, gc))):
        if not (0 <= r < rows and 0 <= c < cols) or not free[r, c]:
            raise ValueError(f"{name} cell {(r, c)} is not a free cell of the grid")
    h = None
    if heuristic == "octile":
        h = (resolution * octile((np.arange(rows) - gr)[:, None],
                                 np.arange(cols) - gc)).ravel().tolist()
    s, t = sr * cols + sc, gr * cols + gc
    g, parent, expanded = _best_first(free, s, t, resolution, h)
    if math.isinf(g[t]):
        return SearchResult(np.zeros((0, 2), dtype=np.int64), math.inf, expanded)
    path = [t]
    while path[-1] != s:
        path.append(parent[path[-1]])
    path.reverse()
    cells = np.array([divmod(v, cols) for v in path], dtype=np.int64)
    return SearchResult(cells, g[t], expanded)


def _best_first(free: np.ndarray, s: int, t: int | None, resolution: float, h=None,
                weight=None):
    """The one heapq search behind Dijkstra, A* and the cost-to-go field.

    Parameters
    ----------
    free : (rows, cols) bool
    s, t : flat start and goal cells; ``t=None`` expands every reachable cell
    h : list of float per flat cell (A*'s heuristic) or None (Dijkstra)
    weight : list of float >= 1 per flat cell, the cost factor of entering it, or None

    Returns
    -------
    g : list of float, cost from ``s`` (inf where not reached)
    parent : list of int, the cell each was reached from (-1 for none)
    expanded : int, nodes taken off the queue and expanded
    """
    rows, cols = free.shape
    ok = free.ravel().tolist()                  # plain lists: fast scalar access
    size = rows * cols
    g = [math.inf] * size
    parent = [-1] * size
    closed = bytearray(size)
    g[s] = 0.0
    # Entries (f, -g, node): among equal f, prefer the deeper node (fewer expansions).
    # A*'s f is rounded to 1e-9 m so that equally long paths tie exactly despite
    # floating-point sums; that can change the returned cost by < 1e-9 m only.
    heap = [(h[s] if h is not None else 0.0, -0.0, s)]
    expanded = 0
    while heap:
        _, _, u = heapq.heappop(heap)
        if closed[u]:
            continue                            # a stale entry: u was reached cheaper
        closed[u] = 1
        expanded += 1
        if u == t:
            break
        r, c = divmod(u, cols)
        gu = g[u]
        for dr, dc, length in _MOVES:
            rr, cc = r + dr, c + dc
            if rr < 0 or rr >= rows or cc < 0 or cc >= cols:
                continue
            v = rr * cols + cc
            if closed[v] or not ok[v]:
                continue
            if dr and dc and not (ok[r * cols + cc] and ok[rr * cols + c]):
                continue
            step = length * resolution
            gv = gu + (step if weight is None else step * weight[v])
            if gv < g[v]:
                g[v] = gv
                parent[v] = u
                f = round(gv + h[v], 9) if h is not None else gv
                heapq.heappush(heap, (f, -gv, v))
    return g, parent, expanded


@dataclass(frozen=True)
class FlowField:
    """Where to head from every grid cell to reach the target: a cost-to-go field.

    Built by :func:`flow_field` (the same search, run from the target over every
    cell a robot can occupy). Robots that lose sight of their waypoint use it.

    Attributes
    ----------
    cost : (rows, cols) float, metres (weighted), inf where the target is unreachable
    ahead : (rows * cols,) int, flat index of the cell about ``lookahead`` metres
        (:func:`flow_field`) further along the shortest path to the target, -1 where
        there is none
    """

    cost: np.ndarray
    ahead: np.ndarray


def flow_field(grid: OccupancyGrid, goal, radius: float, lookahead: float = 0.5,
               band_cost: float = 5.0) -> FlowField:
    """Cost-to-go from every cell to ``goal`` (row, col), with a look-ahead cell per cell.

    Cells where a robot fits (centre clearance >= ``radius``) are passable; cells
    inside the inflated obstacles cost ``band_cost`` times as much to enter, so
    paths leave the inflation band quickly. A cell a robot cannot occupy but may
    overlap (clearance in [0, radius)) takes the look-ahead of its best neighbour.
    """
    rows, cols = grid.shape
    passable = grid.clearance >= radius
    goal = (int(goal[0]), int(goal[1]))
    weight = np.where(grid.free, 1.0, band_cost).ravel().tolist()
    g, parent, _ = _best_first(passable, goal[0] * cols + goal[1], None, grid.resolution,
                               None, weight)
    cost = np.asarray(g).reshape(rows, cols)
    step = np.asarray(parent, dtype=np.int64)
    step[goal[0] * cols + goal[1]] = goal[0] * cols + goal[1]
    # Cells next to the passable ones: head where their cheapest neighbour heads.
    padded = np.pad(cost, 1, constant_values=np.inf)
    best = np.full((rows, cols), np.inf)
    best_index = np.full((rows, cols), -1, dtype=np.int64)
    rr, cc = np.indices((rows, cols))
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            if dr == 0 and dc == 0:
                continue
            neighbour = padded[1 + dr:1 + dr + rows, 1 + dc:1 + dc + cols]
            better = neighbour < best
            best = np.where(better, neighbour, best)
            index = np.clip(rr + dr, 0, rows - 1) * cols + np.clip(cc + dc, 0, cols - 1)
            best_index = np.where(better, index, best_index)
    edge = ((grid.clearance >= 0.0) & ~passable & np.isfinite(best)).ravel()
    step[edge] = best_index.ravel()[edge]
    # Jump ``lookahead`` along the path; -1 (no path) stays -1 via the sentinel.
    step = np.append(step, -1)
    ahead = step[:-1].copy()
    for _ in range(max(1, int(math.ceil(lookahead / grid.resolution))) - 1):
        ahead = step[ahead]
    return FlowField(_frozen(cost), _frozen(ahead))


# --------------------------------------------------------------------------------------
# Planning a route for the flock
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Plan:
    """A global plan from the start region to the target.

    Attributes
    ----------
    algorithm : "dijkstra" or "astar"
    grid : OccupancyGrid
    start : (2,) float, metres, where the plan starts (start-region centre or the
        free cell nearest to it)
    target : (2,) float, metres
    cells : (k, 2) int, the grid path
    path : (k, 2) float, metres, the grid path through cell centres, with the exact
        start and target at its ends
    waypoints : (m, 2) float, metres, ``path`` pruned by line of sight; first the
        start, last the target
    cost : float, metres, length of the grid path (equal for both algorithms)
    expanded : int, nodes the search expanded
    """

    algorithm: str
    grid: OccupancyGrid
    start: np.ndarray
    target: np.ndarray
    cells: np.ndarray
    path: np.ndarray
    waypoints: np.ndarray
    cost: float
    expanded: int


def _describe(point) -> str:
    return f"({point[0]:g}, {point[1]:g})"


def _blocker(point: np.ndarray, obstacles: ObstacleSet, arena) -> str:
    """Name of the obstacle (``obstacles[i]``) or ``the arena wall`` nearest to a point."""
    wall = float(wall_clearance(point[None, :], arena)[0])
    if len(obstacles):
        for i, poly in enumerate(obstacles.polygons):
            if ObstacleSet.from_vertices([poly]).contains(point[None, :])[0]:
                return f"obstacles[{i}]"
        dist, _ = point_segment_distance(point[None, :], obstacles.seg_a, obstacles.seg_b)
        if dist.min() < wall:
            return f"obstacles[{int(obstacles.seg_owner[np.argmin(dist[0])])}]"
    return "the arena wall"


def _goal_cell(grid: OccupancyGrid, point: np.ndarray):
    """The free cell holding ``point``, or the free cell nearest to it within two cells."""
    cell = grid.cells(point[None, :])[0]
    if grid.free[cell[0], cell[1]]:
        return cell
    rows, cols = grid.shape
    r0, r1 = max(cell[0] - 2, 0), min(cell[0] + 3, rows)
    c0, c1 = max(cell[1] - 2, 0), min(cell[1] + 3, cols)
    rr, cc = np.nonzero(grid.free[r0:r1, c0:c1])
    if len(rr) == 0:
        return None
    cand = np.column_stack([rr + r0, cc + c0])
    d = np.linalg.norm(grid.centres(cand) - point, axis=1)
    return cand[np.argmin(d)]


def _start_point(grid: OccupancyGrid, start_region, obstacles: ObstacleSet, arena):
    """Plan start: the start-region centre if free, else the nearest free cell inside it."""
    sx0, sx1, sy0, sy1 = start_region
    centre = np.array([(sx0 + sx1) / 2.0, (sy0 + sy1) / 2.0])
    if clearance_at(centre[None, :], obstacles, arena)[0] >= grid.inflation:
        cell = _goal_cell(grid, centre)
        if cell is not None:
            return centre, cell
    rr, cc = np.nonzero(grid.free)
    cand = np.column_stack([rr, cc])
    pts = grid.centres(cand)
    inside = ((pts[:, 0] >= sx0) & (pts[:, 0] <= sx1) & (pts[:, 1] >= sy0) & (pts[:, 1] <= sy1))
    if not inside.any():
        raise NavigationError(
            f"start_region: {tuple(start_region)} has no free grid cell: "
            f"{_blocker(centre, obstacles, arena)} and the walls, inflated by "
            f"{grid.inflation:g} m (radius + planner_margin), cover it at grid resolution "
            f"{grid.resolution:g} m")
    cand, pts = cand[inside], pts[inside]
    k = int(np.argmin(np.linalg.norm(pts - centre, axis=1)))
    return pts[k], cand[k]


def segments_clear(a: np.ndarray, b: np.ndarray, obstacles: ObstacleSet, arena,
                   threshold: float, spacing: float) -> np.ndarray:
    """Whether the straight segments a -> b[j] keep ``threshold`` clearance, (m,) bool.

    Sampled every ``spacing`` metres or closer; clearance counts obstacles and walls.

    Parameters
    ----------
    a : (2,) float, metres
    b : (m, 2) float, metres
    """
    b = np.asarray(b, dtype=float).reshape(-1, 2)
    length = np.linalg.norm(b - a, axis=1)
    samples = int(math.ceil(length.max(initial=0.0) / spacing)) + 1
    t = np.linspace(0.0, 1.0, max(samples, 2))
    pts = a + t[None, :, None] * (b - a)[:, None, :]                    # (m, S, 2)
    clear = clearance_at(pts.reshape(-1, 2), obstacles, arena).reshape(len(b), -1)
    return np.all(clear >= threshold, axis=1)


def prune_path(grid: OccupancyGrid, cells: np.ndarray, a: np.ndarray, b: np.ndarray,
               obstacles: ObstacleSet, arena, threshold: float):
    """The grid path ``cells`` (k, 2) through cell centres, but from exactly ``a`` to
    exactly ``b``, and only the points of it needed to stay in line of sight:
    (path (k, 2), pruned (m, 2)), metres, m <= k, with the same first and last points.

    Greedy string pulling: from each kept point jump to the farthest later point
    whose straight segment keeps ``threshold`` clearance, sampled every quarter cell
    (the next point when none does).
    """
    path = grid.centres(cells)
    path[0], path[-1] = a, b
    keep = [0]
    i, last = 0, len(path) - 1
    while i < last:
        cand = np.arange(last, i, -1)                                   # far to near
        ok = segments_clear(path[i], path[cand], obstacles, arena, threshold,
                            grid.resolution / 4)
        i = int(cand[np.argmax(ok)]) if ok.any() else i + 1
        keep.append(i)
    return path, path[keep]


def plan_route(cfg, obstacles: ObstacleSet | None = None, algorithm: str = "astar") -> Plan:
    """Plan from the start region to ``cfg.target`` with Dijkstra or A*.

    Raises :class:`NavigationError` when the target or the whole start region lies
    inside the inflated obstacles, or when no path joins them.

    Parameters
    ----------
    cfg : Config (arena, start_region, target, radius, planner_margin, grid_resolution)
    obstacles : ObstacleSet, default built from ``cfg.obstacles``
    algorithm : "dijkstra" or "astar"
    """
    if algorithm not in HEURISTICS:
        raise NavigationError(f"strategy: {algorithm!r} is not a planner"
                              f"{suggest(algorithm, HEURISTICS)}; choose one of "
                              f"{', '.join(HEURISTICS)}")
    if obstacles is None:
        obstacles = ObstacleSet.from_vertices(cfg.obstacles)
    arena = cfg.arena
    inflation = cfg.radius + cfg.planner_margin
    grid = occupancy_grid(obstacles, arena, cfg.grid_resolution, inflation)
    target = np.asarray(cfg.target, dtype=float)
    why = (f"inflated by {inflation:g} m (radius {cfg.radius:g} + planner_margin "
           f"{cfg.planner_margin:g})")
    if clearance_at(target[None, :], obstacles, arena)[0] < inflation:
        raise NavigationError(f"target: {_describe(target)} lies inside "
                              f"{_blocker(target, obstacles, arena)} {why}; move the target "
                              f"or lower planner_margin")
    goal = _goal_cell(grid, target)
    if goal is None:
        # The target itself is clear, but no cell centre within two cells of it is.
        raise NavigationError(f"target: {_describe(target)} has no free cell of the "
                              f"{grid.resolution:g} m grid within two cells (cell centres "
                              f"need a clearance of {inflation:g} m); lower grid_resolution")
    start, start_cell = _start_point(grid, cfg.start_region, obstacles, arena)
    result = grid_search(grid.free, start_cell, goal, grid.resolution, HEURISTICS[algorithm])
    if not result.found:
        raise NavigationError(f"target: {_describe(target)} is unreachable from the start "
                              f"{_describe(start)}: the obstacles {why} leave no 8-connected "
                              f"path on the {grid.resolution:g} m grid")
    path, waypoints = prune_path(grid, result.cells, start, target, obstacles, arena,
                                 grid.path_clearance)
    return Plan(algorithm, grid, start, target, result.cells, _frozen(path),
                _frozen(waypoints), result.cost, result.expanded)


def subdivide(points: np.ndarray, max_gap: float) -> np.ndarray:
    """``points`` (m, 2) with evenly spaced points added so no two are over ``max_gap`` apart."""
    out = [points[:1]]
    for a, b in zip(points[:-1], points[1:]):
        pieces = max(1, int(math.ceil(np.linalg.norm(b - a) / max_gap - 1e-9)))
        out.append(a + np.arange(1, pieces + 1)[:, None] / pieces * (b - a))
    return np.concatenate(out)


def uncovered(points: np.ndarray, region, reach: float, step: float = 0.25) -> np.ndarray:
    """Points of a grid over ``region`` (xmin, xmax, ymin, ymax) farther than ``reach``
    from every one of ``points`` (m, 2): (k, 2) metres, sampled every ``step`` metres."""
    x0, x1, y0, y1 = region
    gx, gy = np.meshgrid(np.linspace(x0, x1, max(2, int(math.ceil((x1 - x0) / step)) + 1)),
                         np.linspace(y0, y1, max(2, int(math.ceil((y1 - y0) / step)) + 1)))
    from scipy.spatial import cKDTree

    grid = np.column_stack([gx.ravel(), gy.ravel()])
    dist, _ = cKDTree(np.asarray(points, dtype=float).reshape(-1, 2)).query(grid)
    return grid[dist > reach]


def sweep(region, toward, reach: float, max_gap: float) -> np.ndarray:
    """Rows of points across ``region`` (xmin, xmax, ymin, ymax), visited back and forth
    (a boustrophedon) and ending at the row end nearest to ``toward`` (2,), so that every
    point of the region is within ``reach`` of one of them when they are
    :func:`subdivide`-d to ``max_gap``: (m, 2) metres, the rows' ends, in order.

    Rows are parallel to x, at most ``2 sqrt(reach^2 - (max_gap / 2)^2)`` apart.
    """
    x0, x1, y0, y1 = region
    apart = 2.0 * math.sqrt(reach ** 2 - (max_gap / 2.0) ** 2)
    rows = max(1, int(math.ceil((y1 - y0) / apart)))
    ys = y0 + (np.arange(rows) + 0.5) * (y1 - y0) / rows
    ys = ys[np.argsort(-np.abs(ys - toward[1]), kind="stable")]       # nearest row last
    # The last row runs towards ``toward``; the others alternate before it.
    last_right = abs(x1 - toward[0]) <= abs(x0 - toward[0])
    out = []
    for j, y in enumerate(ys):
        right = last_right == ((rows - 1 - j) % 2 == 0)
        out += [(x0, y), (x1, y)] if right else [(x1, y), (x0, y)]
    return np.array(out)


def clear_route(points, obstacles: ObstacleSet, arena, clearance: float, max_gap: float,
                resolution: float) -> np.ndarray:
    """The route through ``points`` with a clear line along every leg, subdivided.

    A straight leg keeps ``clearance`` from every obstacle and wall, or else it is
    replaced by the shortest path between its ends on a grid of cells of side
    ``resolution`` that are at least ``clearance + resolution / sqrt(2)`` from every
    obstacle and wall, pruned by line of sight (so each of its segments keeps
    ``clearance``); a point other than the last (the target) that lacks ``clearance``
    first moves to the nearest such cell. Finally consecutive points are brought to at
    most ``max_gap`` apart (:func:`subdivide`): subdividing a leg that crosses an
    obstacle would only add points inside it or behind its long edges.

    Parameters
    ----------
    points : (m, 2) float, metres; the last one is kept where it is
    obstacles : ObstacleSet
    arena : (xmin, xmax, ymin, ymax), metres
    clearance, max_gap, resolution : float, metres

    Returns
    -------
    (k, 2) float, metres, k >= m, starting with (the moved) ``points[0]`` and ending
    with ``points[-1]``.

    Raises
    ------
    NavigationError
        A point has no free cell within two cells, or a leg has no path on the grid.
    """
    points = np.array(points, dtype=float).reshape(-1, 2)
    grid = occupancy_grid(obstacles, arena, resolution, clearance + resolution / _SQRT2)

    def cell(i):
        found = _goal_cell(grid, points[i])
        if found is None:
            raise NavigationError(f"route[{i}]: {_describe(points[i])} has no cell of the "
                                  f"{resolution:g} m grid {clearance:g} m clear of "
                                  f"{_blocker(points[i], obstacles, arena)} within two cells")
        return found

    clear = clearance_at(points[:-1], obstacles, arena)
    for i in np.flatnonzero(clear < clearance):
        points[i] = grid.centres(cell(i))[0]
    out = [points[:1]]
    for i in range(len(points) - 1):
        a, b = points[i], points[i + 1]
        if segments_clear(a, b[None, :], obstacles, arena, clearance, resolution / 4.0)[0]:
            out.append(b[None, :])
            continue
        result = grid_search(grid.free, cell(i), cell(i + 1), resolution, "octile")
        if not result.found:
            raise NavigationError(f"route[{i + 1}]: {_describe(b)} is unreachable from "
                                  f"{_describe(a)} keeping {clearance:g} m from the obstacles "
                                  f"and walls on the {resolution:g} m grid")
        out.append(prune_path(grid, result.cells, a, b, obstacles, arena, clearance)[1][1:])
    return subdivide(np.concatenate(out), max_gap)


@dataclass(frozen=True)
class VisibilityMaps:
    """Which grid cells see each of m points, one square window per point.

    Attributes
    ----------
    data : (total,) bool, every window flattened, one after the other
    offset, row0, col0, height, width : (m,) int, where each window starts and its shape
    """

    data: np.ndarray
    offset: np.ndarray
    row0: np.ndarray
    col0: np.ndarray
    height: np.ndarray
    width: np.ndarray

    def sees(self, k: np.ndarray, cells: np.ndarray) -> np.ndarray:
        """Whether cell ``cells[i]`` (row, col) sees point ``k[i]``, (n,) bool."""
        r = cells[:, 0] - self.row0[k]
        c = cells[:, 1] - self.col0[k]
        inside = (r >= 0) & (r < self.height[k]) & (c >= 0) & (c < self.width[k])
        index = self.offset[k] + np.where(inside, r * self.width[k] + c, 0)
        return inside & self.data[index]


def visibility_maps(grid: OccupancyGrid, points: np.ndarray, look: float) -> VisibilityMaps:
    """Which cells see each point within ``look`` metres.

    A cell sees a point when the point is at most ``look`` from the cell centre and
    the straight segment between them keeps the grid's path clearance (looked up
    cell by cell, at least every cell; blocked bands are wider than that), ignoring
    the first cell of the segment: a robot pushed close to an obstacle still sees
    past it. Cells no robot can occupy see nothing. The work per point is bounded
    by ``look``, not by the arena size.
    """
    rows, cols = grid.shape
    res = grid.resolution
    spacing = res if grid.path_clearance >= res else res / 2     # [m] between samples
    flat = grid.clearance.ravel()
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    span = int(math.ceil(look / res)) + 1
    data, meta = [], []
    total = 0
    for p in points:
        r, c = grid.cells(p[None, :])[0]
        r0, r1 = max(r - span, 0), min(r + span + 1, rows)
        c0, c1 = max(c - span, 0), min(c + span + 1, cols)
        rr, cc = np.meshgrid(np.arange(r0, r1), np.arange(c0, c1), indexing="ij")
        cells = np.column_stack([rr.ravel(), cc.ravel()])
        centres = grid.centres(cells)
        delta = p - centres
        length = np.linalg.norm(delta, axis=1)
        window = np.zeros(len(cells), dtype=bool)
        cand = (length <= look) & (flat[cells[:, 0] * cols + cells[:, 1]] >= 0.0)
        if cand.any():
            d, ln = delta[cand], length[cand, None]
            unit = np.divide(d, ln, out=np.zeros_like(d), where=ln > 0)
            t = np.arange(1, int(math.ceil(ln.max() / spacing)) + 2) * spacing   # [m]
            along = np.minimum(t[None, :], ln)                                    # (C, S)
            samples = centres[cand][:, None, :] + along[..., None] * unit[:, None, :]
            idx = grid.cells(samples.reshape(-1, 2))
            clear = flat[idx[:, 0] * cols + idx[:, 1]].reshape(len(d), -1)
            skip = along <= res                                                   # first cell
            window[cand] = np.all((clear >= grid.path_clearance) | skip, axis=1)
        data.append(window)
        meta.append((total, r0, c0, r1 - r0, c1 - c0))
        total += len(window)
    meta = np.array(meta, dtype=np.int64).reshape(-1, 5)
    return VisibilityMaps(_frozen(np.concatenate(data) if data else np.zeros(0, dtype=bool)),
                          *(_frozen(meta[:, j].copy()) for j in range(5)))


@dataclass(frozen=True)
class PlannedRouteStrategy:
    """Follow the waypoints of a global plan, one route index per robot.

    Like :class:`RouteStrategy`, ``nav[i]`` is the index of the waypoint robot i
    heads for, but a robot moves on as soon as it sees the next waypoint: within
    ``look`` metres (its sensing range) and in line of sight keeping the plan's
    clearance, looked up in precomputed visibility maps, so a step costs O(n).
    Moving on by distance alone would cut the corners the planner went round.
    The plan's waypoints are subdivided so that consecutive ones are at most
    ``look`` apart: a robot at one waypoint always sees the next.

    A robot that does not see its current waypoint (pushed round a corner by the
    flock, left behind, or starting far away) heads half a metre along the
    shortest path from its own cell instead (the :class:`FlowField`), so it
    never presses head-on against an obstacle between it and its waypoint.

    Attributes
    ----------
    plan : Plan
    points : (m, 2) float, metres, the subdivided waypoints; the last one is the target
    visible : VisibilityMaps, cells that see each point
    flow : FlowField, towards the target from every cell
    """

    name: str
    plan: Plan
    points: np.ndarray
    visible: VisibilityMaps
    flow: FlowField
    robots_independent: ClassVar[bool] = True

    @classmethod
    def from_plan(cls, plan: Plan, look: float, radius: float) -> "PlannedRouteStrategy":
        points = _frozen(subdivide(plan.waypoints, look))
        return cls(plan.algorithm, plan, points, visibility_maps(plan.grid, points, look),
                   flow_field(plan.grid, plan.cells[-1], radius))

    init = RouteStrategy.init       # every robot starts heading for the plan's start

    def attractors(self, pos: np.ndarray, nav: np.ndarray):
        grid = self.plan.grid
        last = len(self.points) - 1
        cell = grid.cells(pos)
        nxt = np.minimum(nav + 1, last)
        nav = np.where((nav < last) & self.visible.sees(nxt, cell), nxt, nav)
        attractor = np.take(self.points, nav, axis=0).copy()
        ahead = self.flow.ahead[cell[:, 0] * grid.shape[1] + cell[:, 1]]
        lost = ~self.visible.sees(nav, cell) & (ahead >= 0)
        if lost.any():
            attractor[lost] = grid.centres(np.column_stack(np.divmod(ahead[lost],
                                                                      grid.shape[1])))
        return attractor, nav


# --------------------------------------------------------------------------------------
# Potential field
# --------------------------------------------------------------------------------------
_U64 = np.uint64


def _splitmix64(state: np.ndarray):
    """One SplitMix64 draw per element: (new state, uniform floats in [0, 1))."""
    with np.errstate(over="ignore"):
        state = state + _U64(0x9E3779B97F4A7C15)
        z = state
        z = (z ^ (z >> _U64(30))) * _U64(0xBF58476D1CE4E5B9)
        z = (z ^ (z >> _U64(27))) * _U64(0x94D049BB133111EB)
        z = z ^ (z >> _U64(31))
    return state, (z >> _U64(11)).astype(np.float64) * (1.0 / 2.0 ** 53)


@dataclass(frozen=True)
class FieldState:
    """Per-robot memory of the potential field; every field's first axis is the robot.

    Attributes
    ----------
    best : (n,) float, metres, least way still to go to the target in this attempt
    since : (n,) float, seconds since ``best`` last improved
    follow_left : (n,) float, seconds of boundary following left; 0 while following
        the field
    hit : (n,) float, metres of way still to go where the boundary following began
    escapes : (n,) int, boundary followings so far (a run never stalls silently: this
        counts them)
    """

    best: np.ndarray
    since: np.ndarray
    follow_left: np.ndarray
    hit: np.ndarray
    escapes: np.ndarray

    def __len__(self) -> int:
        return len(self.best)

    def __getitem__(self, index) -> "FieldState":
        """The state of some robots (an index, slice, mask or permutation)."""
        return FieldState(**{f.name: getattr(self, f.name)[index] for f in fields(self)})


@dataclass(frozen=True)
class PotentialFieldStrategy:
    """Attraction to the target plus repulsion from obstacles and walls nearby; robots
    caught in a local minimum follow the boundary out of it.

    The force on a robot at ``pos`` is the unit vector to the target plus, for
    each obstacle and wall closer than ``influence`` (centre to boundary distance
    ``d``), ``gain * (influence / d - 1)`` along the outward normal: zero at the
    edge of the influence zone, one at half of it, unbounded at contact. The
    attractor is one metre (or the target distance) along the force.

    A robot that gets no ``progress`` closer to the target for ``stall_time`` is
    stuck in a local minimum (a cup open towards it, a wall straight across). It
    then follows the nearest boundary with that boundary on its left, ``follow``
    metres off it, as the Bug algorithms do (Lumelsky and Stepanov 1987): round
    convex corners and out of concave ones. It leaves the boundary once it is
    ``progress`` closer to the target than where it began and the straight way to
    the target is clear for a metre, or when its time runs out
    (``(1 + escapes) x 6 x stall_time``), and follows the field again. One hand for
    every robot keeps a flock that stalls together going the same way round.

    A robot never counts as stalled while it waits its turn: within ``jam radius`` of
    the target (where a packed flock of n must wait), or with another robot closer
    than ``jam_spacing`` ahead of it (within 60 degrees of the field's heading, where
    the field is at least a quarter of the attraction: a queue at a narrow passage). Stalls are counted per robot in :class:`FieldState` and a
    :class:`StallWarning` is issued when one robot has stalled ``warn_after`` times,
    so a run never hangs in a minimum silently. No random draws: ``attractors`` is a
    pure function of positions and state.
    """

    target: np.ndarray              # (2,) metres
    obstacles: ObstacleSet
    arena: tuple                    # (xmin, xmax, ymin, ymax) metres
    way: "Wayfinder | None"         # the way round obstacles (None: straight at the target)
    influence: float                # [m] obstacles and walls repel within this distance
    gain: float                     # repulsion relative to the unit attraction
    stall_time: float               # [s] no progress for this long = stalled
    dt: float                       # [s] time between calls of ``attractors``
    progress: float                 # [m] getting this much closer counts as progress
    clearance: float                # [m] a clear way keeps this clearance (radius + margin)
    follow: float                   # [m] boundary following keeps this far off the boundary
    jam_spacing: float              # [m] spacing of a packed flock (avoidance distance)
    target_region_radius: float     # [m]
    warn_after: int = 3             # escapes of one robot before a StallWarning
    name: str = "potential_field"
    # The jam radius depends on the population, so replicates must not be stacked.
    robots_independent: ClassVar[bool] = False

    @classmethod
    def from_config(cls, cfg, obstacles: ObstacleSet) -> "PotentialFieldStrategy":
        return cls(np.asarray(cfg.target, dtype=float), obstacles, tuple(cfg.arena),
                   _wayfinder(cfg, obstacles), cfg.pf_influence, cfg.pf_repulsion_gain, cfg.pf_stall_time, cfg.dt,
                   cfg.radius, cfg.radius + cfg.planner_margin,
                   max(0.5 * cfg.pf_influence, cfg.avoidance_distance), cfg.avoidance_distance,
                   cfg.target_region_radius)

    def init(self, pos: np.ndarray) -> FieldState:
        """Fresh per-robot state: every robot follows the field."""
        n = len(pos)
        dist = np.linalg.norm(self.target - pos, axis=1)
        return FieldState(dist, np.zeros(n), np.zeros(n), dist.copy(),
                          np.zeros(n, dtype=np.int64))

    def _boundaries(self, pos: np.ndarray):
        """Distances (n, B) to every wall and obstacle, and outward unit normals (n, B, 2)."""
        n = len(pos)
        xmin, xmax, ymin, ymax = self.arena
        dist = [pos[:, 0] - xmin, xmax - pos[:, 0], pos[:, 1] - ymin, ymax - pos[:, 1]]
        normal = [np.broadcast_to(v, (n, 2)) for v in
                  ((1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0))]
        obs = self.obstacles
        if len(obs):
            d, closest = point_segment_distance(pos, obs.seg_a, obs.seg_b)     # (n, E)
            rows = np.arange(n)
            start = 0
            for poly in obs.polygons:        # one nearest point per obstacle, not per edge
                stop = start + len(poly)
                k = start + np.argmin(d[:, start:stop], axis=1)
                dk = d[rows, k]
                away = pos - closest[rows, k]
                dist.append(dk)
                normal.append(np.divide(away, dk[:, None], out=np.zeros_like(away),
                                        where=dk[:, None] > 0))
                start = stop
        return np.stack(dist, axis=1), np.stack(normal, axis=1)

    def force(self, pos: np.ndarray, boundaries=None, cell=None):
        """The field at each robot; ``boundaries`` (:meth:`_boundaries`) and ``cell``
        (the robots' grid cells) may pass what the caller has computed.

        Returns
        -------
        force : (n, 2) float, attraction (unit length) plus repulsion
        repelled : (n,) bool, some obstacle or wall is within the influence distance
        """
        to_target = self.target - pos
        if self.way is not None:
            to_target = self.way.towards(pos, to_target, cell)
        d_target = np.linalg.norm(to_target, axis=1, keepdims=True)
        attraction = np.divide(to_target, d_target, out=np.zeros_like(to_target),
                               where=d_target > 0)
        dist, normal = self._boundaries(pos) if boundaries is None else boundaries
        within = dist < self.influence
        strength = np.where(within, self.gain * (self.influence / np.maximum(dist, 1e-9) - 1.0),
                            0.0)
        repulsion = np.einsum("nb,nbk->nk", strength, normal)
        return attraction + repulsion, within.any(axis=1)

    def _along_boundary(self, pos: np.ndarray, dist: np.ndarray,
                        normal: np.ndarray) -> np.ndarray:
        """Where a robot following the nearest boundary (on its left, ``follow``
        metres off) at ``pos`` (k, 2) heads, given its boundaries' distances and
        normals (:meth:`_boundaries`): a point one metre on, (k, 2)."""
        rows = np.arange(len(pos))
        nearest = np.argmin(dist, axis=1)
        d, nrm = dist[rows, nearest], normal[rows, nearest]
        tangent = np.stack([-nrm[:, 1], nrm[:, 0]], axis=1)      # normal turned left
        # Steer back towards the follow distance: off the boundary when nearer.
        towards = np.clip((d - self.follow) / self.follow, -1.0, 1.0)
        direction = tangent - towards[:, None] * nrm
        direction /= np.linalg.norm(direction, axis=1, keepdims=True)
        return pos + direction

    def _clear_way(self, pos: np.ndarray, d_target: np.ndarray) -> np.ndarray:
        """Whether the straight way from ``pos`` (k, 2) to the target keeps the
        clearance for a metre (or to the target): (k,) bool."""
        to = self.target - pos
        length = np.minimum(d_target, 1.0)
        step = np.divide(to, d_target[:, None], out=np.zeros_like(to),
                         where=d_target[:, None] > 0) * length[:, None]
        t = np.linspace(0.0, 1.0, 9)[1:]
        ray = pos[:, None, :] + t[None, :, None] * step[:, None, :]
        clear = clearance_at(ray.reshape(-1, 2), self.obstacles, self.arena)
        return (clear.reshape(len(pos), -1) >= self.clearance).all(axis=1)

    def _queued(self, pos: np.ndarray, rows: np.ndarray, heading: np.ndarray) -> np.ndarray:
        """Whether robots ``rows`` have another robot closer than ``jam_spacing`` within
        60 degrees of their ``heading`` (k, 2), unit: (k,) bool."""
        offset = pos[None, :, :] - pos[rows, None, :]                   # (k, n, 2)
        dist = np.linalg.norm(offset, axis=2)
        ahead = np.einsum("knc,kc->kn", offset, heading) > 0.5 * dist
        return ((dist < self.jam_spacing) & (dist > 0) & ahead).any(axis=1)

    def attractors(self, pos: np.ndarray, nav: FieldState):
        n = len(pos)
        boundaries = self._boundaries(pos)
        cell = None if self.way is None else self.way.grid.cells(pos)
        force, repelled = self.force(pos, boundaries, cell)
        d_target = np.linalg.norm(self.target - pos, axis=1)
        size = np.linalg.norm(force, axis=1, keepdims=True)
        heading = np.divide(force, size, out=np.zeros_like(force), where=size > 1e-9)
        along_field = pos + heading * np.minimum(d_target, 1.0)[:, None]
        field_goal = np.where((repelled & (size[:, 0] > 1e-9))[:, None], along_field,
                              self.target)

        # Progress bookkeeping while following the field, in the way still to go.
        to_go = d_target if self.way is None else self.way.to_go(cell, d_target)
        improved = to_go < nav.best - self.progress
        best = np.where(improved, to_go, nav.best)
        since = np.where(improved, 0.0, nav.since + self.dt)
        jam_radius = max(self.target_region_radius, 0.6 * self.jam_spacing * math.sqrt(n))
        since = np.where(d_target <= jam_radius, 0.0, since)

        # Boundary following under way ends when it has got the robot past the minimum.
        following = nav.follow_left > 0
        left = np.where(following, nav.follow_left - self.dt, 0.0)
        done = following & (to_go < nav.hit - self.progress)
        if done.any():
            rows = np.flatnonzero(done)
            done[rows] = self._clear_way(pos[rows], d_target[rows])
        left = np.where(done, 0.0, left)
        ended = following & (left <= 0)
        best = np.where(following, to_go, best)           # a fresh attempt afterwards
        since = np.where(following | ended, 0.0, since)

        stalled = ~following & (since >= self.stall_time)
        hit, escapes = nav.hit, nav.escapes
        if stalled.any():
            rows = np.flatnonzero(stalled)
            # Near a minimum the field is weak and its heading says nothing.
            waiting = (size[rows, 0] >= 0.25) & self._queued(pos, rows, heading[rows])
            since[rows[waiting]] = 0.0
            stalled[rows[waiting]] = False
        if stalled.any():
            left = np.where(stalled, (1.0 + escapes) * 6.0 * self.stall_time, left)
            hit = np.where(stalled, to_go, hit)
            since = np.where(stalled, 0.0, since)
            escapes = escapes + stalled
            if (escapes[stalled] == self.warn_after).any():
                # Constant text, so the warnings filter shows it once, not per robot.
                warnings.warn(f"potential_field: robots keep stalling (one has escaped "
                              f"{self.warn_after} times); the field may have a local minimum "
                              f"that boundary following cannot leave", StallWarning,
                              stacklevel=2)
        attractor = field_goal
        along = left > 0
        if along.any():
            attractor = field_goal.copy()
            attractor[along] = self._along_boundary(pos[along], boundaries[0][along],
                                                    boundaries[1][along])
        return attractor, FieldState(best, since, left, hit, escapes)


@dataclass(frozen=True)
class Wayfinder:
    """The potential field's attraction round obstacles: a navigation function.

    A robot whose grid cell sees the target (:func:`visibility_maps`) is pulled
    straight at it, as in the classic field; one that does not is pulled towards
    the cell half a metre along the shortest grid path to the target (the
    :class:`FlowField`, the wavefront navigation function NF1 of Latombe 1991,
    which has no local minimum). So a cup open towards the flock or a wall
    straight across no longer traps the field; only the repulsion can still make
    minima (a jam at a narrow passage), which boundary following handles.

    Attributes
    ----------
    grid : OccupancyGrid
    flow : FlowField, towards the target from every cell
    sight : VisibilityMaps, the cells that see the target
    """

    grid: OccupancyGrid
    flow: FlowField
    sight: VisibilityMaps

    def to_go(self, cell: np.ndarray, d_target: np.ndarray) -> np.ndarray:
        """The way from grid cells ``cell`` (n, 2) to the target along the grid's
        shortest path, (n,) metres (``d_target``, the straight distance, where there is
        no path)."""
        cost = self.flow.cost[cell[:, 0], cell[:, 1]]
        return np.where(np.isfinite(cost), cost, d_target)

    def towards(self, pos: np.ndarray, to_target: np.ndarray, cell=None) -> np.ndarray:
        """Where robots at ``pos`` (n, 2) are pulled: ``to_target`` (n, 2) where they see
        the target, else the offset to their cell's flow point: (n, 2), metres.
        ``cell`` may pass their grid cells."""
        if cell is None:
            cell = self.grid.cells(pos)
        blind = ~self.sight.sees(np.zeros(len(pos), dtype=np.int64), cell)
        ahead = self.flow.ahead[cell[:, 0] * self.grid.shape[1] + cell[:, 1]]
        turn = blind & (ahead >= 0)
        if not turn.any():
            return to_target
        out = to_target.copy()
        cols = self.grid.shape[1]
        out[turn] = self.grid.centres(np.column_stack(np.divmod(ahead[turn], cols))) - pos[turn]
        return out


_WAYFINDERS: dict = {}      # memo of immutable wayfinders; sweeps rebuild worlds


def _geometry_key(cfg, obstacles: ObstacleSet) -> tuple:
    """What a plan or a navigation function of ``cfg`` depends on."""
    return (tuple(cfg.arena), tuple(cfg.start_region), tuple(cfg.target), float(cfg.radius),
            float(cfg.planner_margin), float(cfg.grid_resolution), float(cfg.sensing_range),
            tuple(p.shape[0] for p in obstacles.polygons),
            b"".join(np.ascontiguousarray(p, dtype=float).tobytes() for p in obstacles.polygons))


def _memo(cache: dict, key, build):
    value = cache.get(key)
    if value is None:
        value = build()
        if len(cache) >= 16:
            cache.pop(next(iter(cache)))
        cache[key] = value
    return value


def _wayfinder(cfg, obstacles: ObstacleSet) -> Wayfinder | None:
    """The potential field's :class:`Wayfinder` for ``cfg``, or None without obstacles
    (every cell sees the target) or when the target has no free cell near it."""
    if not len(obstacles):
        return None

    def build():
        grid = occupancy_grid(obstacles, cfg.arena, cfg.grid_resolution,
                              cfg.radius + cfg.planner_margin)
        goal = _goal_cell(grid, np.asarray(cfg.target, dtype=float))
        if goal is None:
            return False
        xmin, xmax, ymin, ymax = cfg.arena
        return Wayfinder(grid, flow_field(grid, goal, cfg.radius),
                         visibility_maps(grid, np.asarray(cfg.target, dtype=float)[None, :],
                                         math.hypot(xmax - xmin, ymax - ymin)))

    return _memo(_WAYFINDERS, _geometry_key(cfg, obstacles), build) or None


# --------------------------------------------------------------------------------------
# Choosing a strategy
# --------------------------------------------------------------------------------------
STRATEGIES = Registry("strategy")
"""Navigation strategies by name: a factory ``make(cfg, obstacles) -> strategy`` with a
one-line help and metadata: ``robots_independent`` (each robot's attractor depends
on that robot alone, so the batched engine may stack replicates into one call),
``global_coordinates`` (it steers by the robot's own position in the arena, so
``ODOMETRY_NOISE`` perturbs it; a strategy that leaves it out does), ``task``
(default true; false: there is no target to reach, so a run lasts ``MAX_TIME`` and
has no success) and ``reads`` (the config keys it uses). A strategy object has ``init(pos) -> nav`` and
``attractors(pos, nav) -> (attractor (n, 2) metres, NaN rows for none; nav)``."""


def print_strategy_help() -> None:
    """What ``--strategy help`` prints: one line per strategy."""
    print(STRATEGIES.help_text())


def strategy_names():
    return STRATEGIES.names()


@STRATEGIES.register("waypoints", robots_independent=True, global_coordinates=True,
                     reads=("route", "target", "waypoint_reach"),
                     help="explicit route coordinates known to every robot")
@STRATEGIES.register("reactive", robots_independent=True, global_coordinates=False,
                     reads=("route", "target", "waypoint_reach", "landmark_strengths",
                            "landmark_threshold", "landmark_noise", "landmark_recovery"),
                     help="intensity landmarks along the route (inverse square, sensed above "
                          "landmark_threshold) (paper)")
def _route_strategy(cfg, obstacles: ObstacleSet) -> RouteStrategy:
    points = check_route(cfg, obstacles)
    if cfg.strategy == "waypoints":
        return RouteStrategy(cfg.strategy, points, np.ones(len(points)), cfg.waypoint_reach)
    return RouteStrategy(cfg.strategy, points, landmark_strengths(cfg), cfg.waypoint_reach,
                         cfg.landmark_threshold, cfg.landmark_noise, cfg.landmark_recovery)


def landmark_strengths(cfg) -> np.ndarray:
    """Each landmark's strength, ROUTE's order then the target: (m,) (all 1 by default)."""
    m = len(cfg.route) + 1
    return np.array(cfg.landmark_strengths, dtype=float) if cfg.landmark_strengths else np.ones(m)


@STRATEGIES.register("potential_field", robots_independent=False, global_coordinates=True,
                     reads=("target", "pf_repulsion_gain", "pf_influence", "pf_stall_time",
                            "grid_resolution", "planner_margin"),
                     help="attraction along the shortest way to the target, repulsion from "
                          "obstacles and walls within pf_influence; robots stalled for "
                          "pf_stall_time follow the boundary")
def _potential_field(cfg, obstacles: ObstacleSet) -> PotentialFieldStrategy:
    return PotentialFieldStrategy.from_config(cfg, obstacles)


_PLANNED: dict = {}        # memo of immutable planned strategies; sweeps rebuild worlds


@STRATEGIES.register("astar", robots_independent=True, global_coordinates=True,
                     reads=("target", "start_region", "grid_resolution", "planner_margin"),
                     help="the same plan as dijkstra, found with the octile heuristic (fewer "
                          "nodes expanded, same path cost)")
@STRATEGIES.register("dijkstra", robots_independent=True, global_coordinates=True,
                     reads=("target", "start_region", "grid_resolution", "planner_margin"),
                     help="global plan on an occupancy grid (obstacles inflated by radius + "
                          "planner_margin), pruned to waypoints by line of sight")
def _planned_strategy(cfg, obstacles: ObstacleSet) -> PlannedRouteStrategy:
    """The plan of ``cfg.strategy`` (dijkstra or astar), built once per geometry."""
    return _memo(_PLANNED, (cfg.strategy,) + _geometry_key(cfg, obstacles),
                 lambda: PlannedRouteStrategy.from_plan(plan_route(cfg, obstacles, cfg.strategy),
                                                        cfg.sensing_range, cfg.radius))


class NoTask:
    """No navigation task (free flocking): no robot has an attractor, ever."""

    name = "none"

    def init(self, pos: np.ndarray) -> np.ndarray:
        return np.zeros(len(pos), dtype=np.int64)      # a per-robot state, never used

    def attractors(self, pos: np.ndarray, nav):
        return np.full(pos.shape, np.nan), nav


class Rendezvous(NoTask):
    """Every robot drawn to one fixed point, with no task to complete."""

    name = "rendezvous"

    def __init__(self, point):
        self.point = np.asarray(point, dtype=float)

    def attractors(self, pos: np.ndarray, nav):
        return np.broadcast_to(self.point, pos.shape).copy(), nav


@STRATEGIES.register("none", robots_independent=True, global_coordinates=False, task=False,
                     reads=(), help="no navigation task (free flocking): no attractor; a run "
                                    "lasts MAX_TIME and its success is null")
def _no_task(cfg, obstacles: ObstacleSet) -> NoTask:
    return NoTask()


@STRATEGIES.register("rendezvous", robots_independent=True, global_coordinates=True,
                     task=False, reads=("target",),
                     help="every robot drawn to TARGET with no task (a run lasts MAX_TIME): "
                          "the fixed gamma-agent of Olfati-Saber's Algorithm 2")
def _rendezvous(cfg, obstacles: ObstacleSet) -> Rendezvous:
    return Rendezvous(cfg.target)


def check_route(cfg, obstacles: ObstacleSet) -> np.ndarray:
    """The route's points, the target last, (m, 2) metres; refuse a route a robot cannot
    follow, and warn where the reactive one is too sparse.

    Raises :class:`NavigationError` naming the first route point closer than the robot
    radius to an obstacle or wall (inside one included): no robot can stand there, so
    none reaches it and the run goes on to the time cap. For ``reactive``, a
    :class:`RouteWarning` names the first leg (the target counts as the route's last
    point) at whose start the next landmark is too faint to sense.
    """
    points = np.array(list(cfg.route) + [cfg.target], dtype=float).reshape(-1, 2)
    clear = clearance_at(points[:-1], obstacles, cfg.arena)
    for i in np.flatnonzero(clear < cfg.radius)[:1]:
        where = "lies inside" if clear[i] < 0 else f"is {clear[i]:.3g} m from"
        raise NavigationError(f"route[{i}]: {_describe(points[i])} {where} "
                              f"{_blocker(points[i], obstacles, cfg.arena)}, closer than the "
                              f"robot radius {cfg.radius:g} m: no robot can reach it; move the "
                              f"point")
    if cfg.strategy == "reactive":
        # The intensity of landmark j + 1 at landmark j (no noise).
        gaps = np.sum(np.diff(points, axis=0) ** 2, axis=1)
        seen = landmark_strengths(cfg)[1:] / np.maximum(gaps, 1e-300)
        for i in np.flatnonzero(seen < cfg.landmark_threshold)[:1]:
            end = f"route[{i + 1}]" if i + 1 < len(cfg.route) else "the target"
            warnings.warn(f"route[{i}] -> {end}: {math.sqrt(gaps[i]):.3g} m, the next "
                          f"landmark's intensity there {seen[i]:.3g} is below "
                          f"landmark_threshold {cfg.landmark_threshold:g}: a reactive robot at "
                          f"the landmark cannot sense the next one; add a point between them",
                          RouteWarning, stacklevel=2)
    return points


def make_strategy(cfg, world=None):
    """Build the strategy named by ``cfg.strategy`` for this scenario.

    Parameters
    ----------
    cfg : Config
    world : flocking_sim.World or None; only its ``obstacles`` are used (built
        from ``cfg.obstacles`` when None)

    Raises
    ------
    NavigationError
        Unknown name; for the route strategies a route point a robot cannot stand on
        (:func:`check_route`); for the planners, a target or start region inside the
        inflated obstacles, or an unreachable target. The message starts with where
        the value at fault was set (:func:`config.naming_sources`).
    """
    with naming_sources(cfg):
        if cfg.strategy not in STRATEGIES:
            raise NavigationError(f"strategy: unknown strategy {cfg.strategy!r}"
                                  f"{suggest(cfg.strategy, strategy_names())}; choose one of "
                                  f"{', '.join(strategy_names())}")
        obstacles = getattr(world, "obstacles", None)
        if obstacles is None:
            obstacles = ObstacleSet.from_vertices(cfg.obstacles)
        return STRATEGIES.get(cfg.strategy)(cfg, obstacles)


# --------------------------------------------------------------------------------------
# Demo: plan a scenario, print the plan, optionally draw it
# --------------------------------------------------------------------------------------
def plot_scenario(cfg, path, plan: Plan | None = None, title: str | None = None) -> None:
    """Draw a scenario (and a plan) to an image file: obstacles blue, walls black."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    from obstacles import make_patches

    xmin, xmax, ymin, ymax = cfg.arena
    fig, ax = plt.subplots(figsize=(4.0, 4.0 * (ymax - ymin) / (xmax - xmin) + 0.6), dpi=110)
    if plan is not None:
        blocked = np.ma.masked_where(plan.grid.free, np.ones(plan.grid.shape))
        ax.imshow(blocked, origin="lower", extent=(xmin, xmax, ymin, ymax), cmap="Greys",
                  vmin=0, vmax=4, interpolation="nearest")
    for patch in make_patches(cfg.obstacles):
        ax.add_patch(patch)
    sx0, sx1, sy0, sy1 = cfg.start_region
    ax.add_patch(Rectangle((sx0, sy0), sx1 - sx0, sy1 - sy0, fill=False, edgecolor="red",
                           linestyle="--", linewidth=1, label="start region"))
    route = np.array(list(cfg.route) + [cfg.target]).reshape(-1, 2)
    ax.plot(route[:, 0], route[:, 1], ":o", color="0.4", markersize=3, linewidth=1,
            label="route (waypoints, reactive)")
    if plan is not None:
        ax.plot(plan.waypoints[:, 0], plan.waypoints[:, 1], "-o", color="darkorange",
                markersize=3, linewidth=1.5, label=f"{plan.algorithm} plan (grey: inflated)")
    ax.plot(*cfg.target, marker="*", color="green", markersize=12, linestyle="none",
            label="target")
    ax.add_patch(Rectangle((xmin, ymin), xmax - xmin, ymax - ymin, fill=False,
                           edgecolor="black", linewidth=2))
    ax.set_xlim(xmin - 0.1, xmax + 0.1)
    ax.set_ylim(ymin - 0.1, ymax + 0.1)
    ax.set_aspect("equal")
    ax.tick_params(labelsize=7)
    ax.set_xlabel("x [m]", fontsize=7)
    ax.set_ylabel("y [m]", fontsize=7)
    ax.grid(True, linewidth=0.3)
    if title:
        ax.set_title(title, fontsize=9)
    fig.tight_layout(rect=(0, 0.1, 1, 1))
    fig.legend(*ax.get_legend_handles_labels(), loc="lower center", ncol=2, fontsize=7,
               frameon=False)
    fig.savefig(path)
    plt.close(fig)


def _demo(argv=None) -> int:
    import argparse
    import json
    import sys
    import time

    import config

    parser = argparse.ArgumentParser(prog="navigation.py",
                                     description="Plan a scenario with Dijkstra or A* and "
                                                 "print (and draw) the plan.")
    parser.add_argument("--scenario", metavar="FILE", help="TOML scenario file")
    parser.add_argument("--set", dest="sets", action="append", default=[],
                        metavar="NAME=VALUE", help="override a config constant")
    parser.add_argument("--algorithm", choices=tuple(HEURISTICS), default="astar")
    parser.add_argument("--plot", metavar="PATH.png", help="draw the scenario and the plan")
    parser.add_argument("--title", help="title of the drawing")
    args = parser.parse_args(argv)
    try:
        cfg = config.load_config(args.scenario, args.sets)
        t0 = time.perf_counter()
        with naming_sources(cfg):
            plan = plan_route(cfg, algorithm=args.algorithm)
        wall = time.perf_counter() - t0
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps({
        "algorithm": plan.algorithm, "grid": list(plan.grid.shape),
        "free_cells": int(plan.grid.free.sum()), "expanded": plan.expanded,
        "cost_m": round(plan.cost, 4), "grid_path_cells": len(plan.cells),
        "waypoints": np.round(plan.waypoints, 3).tolist(), "plan_s": round(wall, 4)}))
    if args.plot:
        plot_scenario(cfg, args.plot, plan, args.title)
    return 0


if __name__ == "__main__":
    raise SystemExit(_demo())
