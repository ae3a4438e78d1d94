"""Arena and obstacle geometry: polygons, distances, containment, validation, patches.

Every obstacle is a simple closed polygon, shape (k, 2), metres, k >= 3 (a
rectangle is a 4-vertex polygon). Distances are computed for all robots against
all obstacle edges at once, as (n, E) arrays.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from config import ConfigError


class ObstacleError(ConfigError):
    """An obstacle is malformed or badly placed; the message names which one."""


# --------------------------------------------------------------------------------------
# Segment and polygon primitives
# --------------------------------------------------------------------------------------
def _cross(ax, ay, bx, by):
    return ax * by - ay * bx


def _orient(p, q, r):
    """Sign of the turn p -> q -> r: +1 left, -1 right, 0 collinear."""
    v = _cross(q[0] - p[0], q[1] - p[1], r[0] - p[0], r[1] - p[1])
    return int(v > 1e-12) - int(v < -1e-12)


def _on_segment(p, q, r):
    """r lies on segment pq, given the three are collinear."""
    return (min(p[0], q[0]) - 1e-12 <= r[0] <= max(p[0], q[0]) + 1e-12
            and min(p[1], q[1]) - 1e-12 <= r[1] <= max(p[1], q[1]) + 1e-12)


def segments_intersect(p1, p2, q1, q2) -> bool:
    """Closed segments p1p2 and q1q2 share at least one point."""
    o1, o2 = _orient(p1, p2, q1), _orient(p1, p2, q2)
    o3, o4 = _orient(q1, q2, p1), _orient(q1, q2, p2)
    if o1 != o2 and o3 != o4:
        return True
    return ((o1 == 0 and _on_segment(p1, p2, q1)) or (o2 == 0 and _on_segment(p1, p2, q2))
            or (o3 == 0 and _on_segment(q1, q2, p1)) or (o4 == 0 and _on_segment(q1, q2, p2)))


def polygon_area(vertices) -> float:
    """Signed area (positive when counter-clockwise), square metres."""
    v = np.asarray(vertices, dtype=float)
    x, y = v[:, 0], v[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def is_simple(vertices) -> bool:
    """No two non-adjacent edges of the closed polygon touch, and no edge is degenerate."""
    v = [tuple(p) for p in np.asarray(vertices, dtype=float)]
    k = len(v)
    edges = [(v[i], v[(i + 1) % k]) for i in range(k)]
    for a, b in edges:
        if a == b:
            return False
    for i in range(k):
        for j in range(i + 1, k):
            if j == i + 1 or (i == 0 and j == k - 1):
                continue  # adjacent edges share a vertex by construction
            if segments_intersect(*edges[i], *edges[j]):
                return False
    # Adjacent edges that fold back onto each other overlap along a stretch.
    for i in range(k):
        a, b, c = v[i - 1], v[i], v[(i + 1) % k]
        if _orient(a, b, c) == 0:
            d1 = np.subtract(b, a)
            d2 = np.subtract(c, b)
            if np.dot(d1, d2) < 0:
                return False
    return True


def points_in_polygon(points: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """Even-odd containment of points, shape (n, 2), in one polygon (k, 2): (n,) bool."""
    px, py = points[:, 0:1], points[:, 1:2]
    a = vertices
    b = np.roll(vertices, -1, axis=0)
    ax, ay, bx, by = a[:, 0], a[:, 1], b[:, 0], b[:, 1]
    straddles = (ay > py) != (by > py)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_cross = ax + (py - ay) * (bx - ax) / (by - ay)
    hits = straddles & (px < x_cross)
    return (np.count_nonzero(hits, axis=1) % 2) == 1


def point_segment_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray):
    """Distances from points to segments.

    Parameters
    ----------
    points : (n, 2) float, metres
    a, b : (E, 2) float, metres, segment ends

    Returns
    -------
    dist : (n, E) float, metres
    closest : (n, E, 2) float, the closest point on each segment
    """
    dist, cx, cy = _segment_distance_xy(points, a[:, 0], a[:, 1], b[:, 0] - a[:, 0],
                                        b[:, 1] - a[:, 1])
    return dist, np.stack([cx, cy], axis=-1)


def _segment_distance_xy(points, ax, ay, dx, dy):
    """Core of :func:`point_segment_distance` on coordinate columns, (n, E) arrays."""
    px, py = points[:, 0:1], points[:, 1:2]
    length2 = dx * dx + dy * dy
    inv = np.divide(1.0, length2, out=np.zeros_like(length2), where=length2 > 0)
    t = ((px - ax) * dx + (py - ay) * dy) * inv
    np.clip(t, 0.0, 1.0, out=t)
    cx = ax + t * dx
    cy = ay + t * dy
    ex = px - cx
    ey = py - cy
    return np.sqrt(ex * ex + ey * ey), cx, cy


# --------------------------------------------------------------------------------------
# The obstacle set
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ObstacleSet:
    """All obstacles of a world with their edges flattened for vectorised queries.

    Attributes
    ----------
    polygons : tuple of (k_i, 2) float arrays, metres
    seg_a, seg_b : (E, 2) float, edge ends
    seg_owner : (E,) int, which polygon each edge belongs to
    """

    polygons: tuple
    seg_a: np.ndarray
    seg_b: np.ndarray
    seg_owner: np.ndarray

    def __post_init__(self):
        # Edge columns cached for the per-step distance query.
        d = self.seg_b - self.seg_a
        length2 = d[:, 0] ** 2 + d[:, 1] ** 2
        inv = np.divide(1.0, length2, out=np.zeros_like(length2), where=length2 > 0)
        object.__setattr__(self, "_edges", (self.seg_a[:, 0].copy(), self.seg_a[:, 1].copy(),
                                            d[:, 0].copy(), d[:, 1].copy(), inv))

    @classmethod
    def from_vertices(cls, obstacles) -> "ObstacleSet":
        polys = tuple(np.asarray(p, dtype=float).reshape(-1, 2) for p in obstacles)
        if polys:
            seg_a = np.concatenate(polys)
            seg_b = np.concatenate([np.roll(p, -1, axis=0) for p in polys])
            owner = np.concatenate([np.full(len(p), i) for i, p in enumerate(polys)])
        else:
            seg_a = seg_b = np.zeros((0, 2))
            owner = np.zeros(0, dtype=int)
        return cls(polys, seg_a, seg_b, owner)

    def __len__(self) -> int:
        return len(self.polygons)

    def contains(self, points: np.ndarray) -> np.ndarray:
        """(n,) bool: the point lies inside some obstacle."""
        inside = np.zeros(len(points), dtype=bool)
        for poly in self.polygons:
            inside |= points_in_polygon(points, poly)
        return inside

    def nearest(self, points: np.ndarray):
        """Distance from each point to the nearest obstacle boundary and that point.

        Returns
        -------
        dist : (n,) float, metres (np.inf when there are no obstacles)
        closest : (n, 2) float, metres
        """
        n = len(points)
        if len(self.seg_a) == 0:
            return np.full(n, np.inf), np.zeros((n, 2))
        ax, ay, dx, dy, inv = self._edges
        px, py = points[:, 0:1], points[:, 1:2]
        rx, ry = px - ax, py - ay                                # (n, E)
        t = (rx * dx + ry * dy) * inv
        np.clip(t, 0.0, 1.0, out=t)
        ex, ey = rx - t * dx, ry - t * dy
        d2 = ex * ex + ey * ey
        idx = np.argmin(d2, axis=1)
        rows = np.arange(n)
        tk = t[rows, idx]
        closest = np.column_stack([ax[idx] + tk * dx[idx], ay[idx] + tk * dy[idx]])
        return np.sqrt(d2[rows, idx]), closest

    def clearance(self, points: np.ndarray) -> np.ndarray:
        """Signed distance to the nearest obstacle: negative inside one. (n,) float."""
        dist, _ = self.nearest(points)
        if len(self.polygons) == 0:
            return dist
        return np.where(self.contains(points), -dist, dist)

    def vertex_arrays(self):
        """``(vertices (V, 2), sizes (k,))`` as stored in trajectory files."""
        if not self.polygons:
            return np.zeros((0, 2)), np.zeros(0, dtype=np.int64)
        return (np.concatenate(self.polygons),
                np.array([len(p) for p in self.polygons], dtype=np.int64))


def wall_clearance(points: np.ndarray, arena) -> np.ndarray:
    """Distance from each point to the nearest arena wall, (n,) float (negative outside)."""
    xmin, xmax, ymin, ymax = arena
    x, y = points[:, 0], points[:, 1]
    return np.minimum(np.minimum(x - xmin, xmax - x), np.minimum(y - ymin, ymax - y))


def split_vertices(vertices: np.ndarray, sizes: np.ndarray) -> list:
    """Inverse of :meth:`ObstacleSet.vertex_arrays`: a list of (k_i, 2) arrays."""
    ends = np.cumsum(sizes)
    return [vertices[e - s:e] for s, e in zip(sizes, ends)]


# --------------------------------------------------------------------------------------
# Validation
# --------------------------------------------------------------------------------------
def validate_obstacles(obstacles, arena, start_region=None, target=None, radius=0.0,
                       label="obstacles") -> None:
    """Raise :class:`ObstacleError` naming the first obstacle that is wrong.

    Checks: at least 3 vertices, non-zero area, simple (not self-intersecting),
    inside the arena, disjoint from every other obstacle, not covering the whole
    start region, not covering the target.
    """
    xmin, xmax, ymin, ymax = arena
    polys = []
    for i, ob in enumerate(obstacles):
        where = f"{label}[{i}]"
        v = np.asarray(ob, dtype=float)
        if v.ndim != 2 or v.shape[1] != 2 or len(v) < 3:
            raise ObstacleError(f"{where}: a polygon needs at least 3 vertices, "
                                f"got {len(v) if v.ndim == 2 else 0}")
        if not np.all(np.isfinite(v)):
            raise ObstacleError(f"{where}: vertices must be finite numbers")
        if np.linalg.matrix_rank(v - v.mean(axis=0), tol=1e-9) < 2:
            raise ObstacleError(f"{where}: polygon is degenerate (its vertices are collinear)")
        if not is_simple(v):
            raise ObstacleError(f"{where}: polygon is self-intersecting")
        if abs(polygon_area(v)) < 1e-9:
            raise ObstacleError(f"{where}: polygon is degenerate (zero area)")
        if (v[:, 0].min() < xmin or v[:, 0].max() > xmax
                or v[:, 1].min() < ymin or v[:, 1].max() > ymax):
            raise ObstacleError(f"{where}: polygon lies (partly) outside the arena "
                                f"{tuple(arena)}")
        polys.append(v)
    for i in range(len(polys)):
        for j in range(i + 1, len(polys)):
            if _polygons_touch(polys[i], polys[j]):
                raise ObstacleError(f"{label}[{j}]: overlaps or touches {label}[{i}] "
                                    f"(obstacles must be disjoint)")
    obs = ObstacleSet.from_vertices(polys)
    if target is not None and len(polys):
        t = np.asarray([target], dtype=float)
        clear = obs.clearance(t)[0]
        if clear < radius:
            which = _which_contains(polys, t[0]) if clear < 0 else _nearest_index(obs, t)
            raise ObstacleError(f"{label}[{which}]: covers the target {tuple(target)} "
                                f"(a robot of radius {radius:g} m cannot stand there)")
    if start_region is not None and len(polys):
        sx0, sx1, sy0, sy1 = start_region
        gx, gy = np.meshgrid(np.linspace(sx0, sx1, 41), np.linspace(sy0, sy1, 41))
        grid = np.column_stack([gx.ravel(), gy.ravel()])
        if np.all(obs.clearance(grid) < radius):
            raise ObstacleError(f"{label}: the obstacles cover the whole start region "
                                f"{tuple(start_region)}")


def _polygons_touch(p, q) -> bool:
    for i in range(len(p)):
        a, b = p[i], p[(i + 1) % len(p)]
        for j in range(len(q)):
            if segments_intersect(a, b, q[j], q[(j + 1) % len(q)]):
                return True
    return bool(points_in_polygon(p[:1], q)[0] or points_in_polygon(q[:1], p)[0])


def _which_contains(polys, point) -> int:
    for i, p in enumerate(polys):
        if points_in_polygon(point[None, :], p)[0]:
            return i
    return 0


def _nearest_index(obs: ObstacleSet, pts) -> int:
    dist, _ = point_segment_distance(pts, obs.seg_a, obs.seg_b)
    return int(obs.seg_owner[np.argmin(dist[0])])


# --------------------------------------------------------------------------------------
# Drawing
# --------------------------------------------------------------------------------------
def make_patches(polygons, color="blue", **kwargs):
    """One ``matplotlib.patches.Polygon`` per obstacle, blue as in the paper."""
    from matplotlib.patches import Polygon

    kwargs.setdefault("alpha", 0.85)
    return [Polygon(np.asarray(p), closed=True, facecolor=color, edgecolor=color, **kwargs)
            for p in polygons]
