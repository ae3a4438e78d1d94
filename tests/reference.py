"""A straightforward reference of the flocking behaviours and of one step.

Written the obvious way: a Python loop over robots and, inside it, over the other
robots (plain floats and ``math``), over the arena walls and over every obstacle
edge. It computes the same desired velocity as :func:`behaviors.flocking_velocity`
and the same step as :func:`flocking_sim.step`, and serves two purposes:

* a check: ``tests/test_reference.py`` compares it with the fast (vectorised,
  batched, and where present sparse) paths on many random states;
* a yardstick: the benchmarks time it side by side with the fast path on the same
  states, so every speed-up is quoted as a ratio measured in one process.

The rules, per robot i (units: metres, seconds, m/s; behaviours dimensionless):

* neighbours: every other robot j at centre distance d_ij <= sensing range;
  "close": d_ij < avoidance distance; nearest: the other robot of smallest d_ij
  (ties: the lowest index);
* homing: unit vector towards the attractor (zero when the attractor row is NaN);
* aggregation: towards the neighbours' centroid, unit length beyond the avoidance
  distance, fading linearly to zero at it;
* dispersion: each close robot (d > 0) pushes i away with strength rising linearly
  from 0 at the avoidance distance to 1 at contact (d = 2 radius); pushes add up;
* following: mean velocity of the neighbours, in units of max speed;
* safe wandering: walls and obstacle boundaries closer than the avoidance
  distance push away (0 at the avoidance distance, 1 at contact); when the nearest
  threat (robot gap d - 2r, or boundary gap b - r) is under half the avoidance
  margin, add a random unit direction (angle 2 pi u, one uniform draw u per robot
  per step) reflected so it does not close that gap;
* wandering: a robot with no attractor heads where it last moved, turned by
  wander_drift x dt x (2 w - 1) (one more draw w per robot per step); at rest
  (speed < 1e-3 m/s), at angle 2 pi w. A behaviour of weight 0 draws nothing;
* weighted sum; the part pointing into a boundary nearer than the avoidance
  distance is turned along it (a quarter turn clockwise head on; where the part along
  it is under a quarter of the total, a robot whose velocity went the other way along
  it keeps that way); limited to unit length, scaled by the robot's speed.

Distances are computed as sqrt(dx * dx + dy * dy), the formula ``pdist`` uses,
and "nearest" picks the first of equals (as ``argmin``), so the threshold tests
(sensed, close, danger, near a boundary) decide exactly as the fast path does;
everything else agrees to rounding (rtol 1e-9).

Then inertia (:func:`inertia`): the velocity moves towards the desired one by at
most max_acceleration x dt and its heading turns by at most max_turn_rate x dt.

Random numbers: the fast path draws ``rng.random(n)`` once per step inside
safe wandering, then once more in wandering. Give the reference the same draws ``u`` (e.g. from a
:func:`clone_rng` copy of the generator), or give the fast path fixed draws with
:class:`FixedDraws`.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import numpy as np

_TWO_PI = 2.0 * math.pi


# --------------------------------------------------------------------------------------
# Random draws shared with the fast path
# --------------------------------------------------------------------------------------
def clone_rng(rng: np.random.Generator) -> np.random.Generator:
    """An independent generator in the same state: it will draw the same numbers."""
    return copy.deepcopy(rng)


def draws(rng: np.random.Generator, n: int, cfg):
    """The draws one fast step takes from ``rng``: (u, w), safe wandering's and
    wandering's, each drawn only when its behaviour's weight is not 0 (else zeros)."""
    u = rng.random(n) if cfg.weight_safe_wandering else np.zeros(n)
    return u, (rng.random(n) if cfg.weight_wandering else np.zeros(n))


class FixedDraws(np.random.Generator):
    """A Generator whose ``random(shape)`` calls return the given draws in turn (call k
    gets ``draws[k % len(draws)]``, reshaped): one array for every call, or safe
    wandering's and wandering's of one step.

    ``behaviors`` dispatches on ``isinstance(rng, np.random.Generator)``, so this
    passes for one run's generator; every other method is an ordinary PCG64.
    """

    def __init__(self, *draws):
        super().__init__(np.random.PCG64(0))
        self._draws = [np.asarray(u, dtype=float) for u in draws]
        self._calls = 0

    def random(self, size=None, dtype=np.float64, out=None):  # noqa: D102
        if size is None:
            raise TypeError("FixedDraws.random needs a shape")
        u = self._draws[self._calls % len(self._draws)]
        self._calls += 1
        return u.reshape(size).copy()


# --------------------------------------------------------------------------------------
# Geometry, one robot at a time
# --------------------------------------------------------------------------------------
def _polygons(obstacles):
    """Obstacle polygons as lists of (x, y) float tuples, from an ObstacleSet or vertices."""
    if obstacles is None:
        return []
    polys = getattr(obstacles, "polygons", obstacles)
    return [[(float(x), float(y)) for x, y in np.asarray(p, dtype=float).reshape(-1, 2)]
            for p in polys]


def _edges(polygons):
    """Every edge (ax, ay, bx, by), polygon by polygon, vertex k to vertex k + 1."""
    out = []
    for poly in polygons:
        k = len(poly)
        for e in range(k):
            (ax, ay), (bx, by) = poly[e], poly[(e + 1) % k]
            out.append((ax, ay, bx, by))
    return out


def nearest_obstacle_point(px: float, py: float, edges):
    """Distance from (px, py) to the nearest obstacle edge and that point.

    Returns ``(inf, None)`` without obstacles. Ties go to the first edge.
    """
    best, bx_, by_ = math.inf, 0.0, 0.0
    for ax, ay, bx, by in edges:
        dx, dy = bx - ax, by - ay
        length2 = dx * dx + dy * dy
        t = ((px - ax) * dx + (py - ay) * dy) / length2 if length2 > 0 else 0.0
        t = min(max(t, 0.0), 1.0)
        cx, cy = ax + t * dx, ay + t * dy
        d = math.sqrt((px - cx) * (px - cx) + (py - cy) * (py - cy))
        if d < best:
            best, bx_, by_ = d, cx, cy
    if best == math.inf:
        return math.inf, None
    return best, (bx_, by_)


_WALL_NORMALS = ((1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0))


def _unit(x: float, y: float):
    n = math.sqrt(x * x + y * y)
    return (x / n, y / n) if n > 0 else (0.0, 0.0)


@dataclass
class Sensed:
    """What one robot senses of the walls and obstacles (see behaviors.Surroundings)."""

    walls: tuple                 # distances to the left, right, bottom, top wall
    obstacle_dist: float         # to the nearest obstacle boundary (inf without obstacles)
    obstacle_normal: tuple       # unit, from that boundary point to the robot
    boundary_dist: float         # to the nearest wall or obstacle
    boundary_normal: tuple       # unit, pointing away from it


def sense(px: float, py: float, edges, arena) -> Sensed:
    """Walls and obstacles around one robot at (px, py)."""
    xmin, xmax, ymin, ymax = arena
    walls = (px - xmin, xmax - px, py - ymin, ymax - py)
    w = 0
    for k in range(1, 4):
        if walls[k] < walls[w]:
            w = k
    bdist, bnormal = walls[w], _WALL_NORMALS[w]
    odist, closest = nearest_obstacle_point(px, py, edges)
    onormal = (0.0, 0.0)
    if closest is not None:
        onormal = _unit(px - closest[0], py - closest[1])
        if odist < bdist:
            bdist, bnormal = odist, onormal
    return Sensed(walls, odist, onormal, bdist, bnormal)


# --------------------------------------------------------------------------------------
# The behaviours, one robot at a time
# --------------------------------------------------------------------------------------
def robot_velocity(i: int, P, V, attractor_i, speed: float, sensed: Sensed, u: float, cfg,
                   w: float = 0.0):
    """Desired velocity (vx, vy) in m/s of robot ``i`` given all positions ``P`` and
    velocities ``V`` (lists of (x, y)), its attractor (x, y) or NaNs, its speed, what it
    senses and its uniform draws ``u`` (safe wandering) and ``w`` (wandering)."""
    R, A, r = cfg.sensing_range, cfg.avoidance_distance, cfg.radius
    px, py = P[i]
    n = len(P)

    # One pass over the other robots: neighbours, close robots, the nearest one.
    count = 0
    sum_dx = sum_dy = 0.0
    sum_vx = sum_vy = 0.0
    disp_x = disp_y = 0.0
    span_robots = A - 2.0 * r
    nearest_d, nearest_dx, nearest_dy = math.inf, 0.0, 0.0
    for j in range(n):
        if j == i:
            continue
        qx, qy = P[j]
        dx, dy = qx - px, qy - py
        d = math.sqrt(dx * dx + dy * dy)
        if d < nearest_d:
            nearest_d, nearest_dx, nearest_dy = d, dx, dy
        if d <= R:
            count += 1
            sum_dx += dx
            sum_dy += dy
            sum_vx += V[j][0]
            sum_vy += V[j][1]
        if 0.0 < d < A:
            strength = (A - d) / span_robots
            disp_x -= strength * dx / d
            disp_y -= strength * dy / d

    # Homing.
    ax, ay = attractor_i
    if math.isfinite(ax) and math.isfinite(ay):
        home = _unit(ax - px, ay - py)
    else:
        home = (0.0, 0.0)

    # Aggregation and following.
    agg = (0.0, 0.0)
    follow = (0.0, 0.0)
    if count:
        cx, cy = sum_dx / count, sum_dy / count
        strength = min(max(math.sqrt(cx * cx + cy * cy) / A, 0.0), 1.0)
        ux, uy = _unit(cx, cy)
        agg = (ux * strength, uy * strength)
        follow = (sum_vx / count / cfg.max_speed, sum_vy / count / cfg.max_speed)

    # Safe wandering: pushes from walls and obstacles, random escape near a threat.
    span = A - r
    wl, wr, wb, wt = (max((A - w) / span, 0.0) for w in sensed.walls)
    safe_x, safe_y = wl - wr, wb - wt
    if sensed.obstacle_dist < math.inf:
        s = max((A - sensed.obstacle_dist) / span, 0.0)
        safe_x += s * sensed.obstacle_normal[0]
        safe_y += s * sensed.obstacle_normal[1]
    boundary_gap = sensed.boundary_dist - r
    robot_gap = nearest_d - 2.0 * r if n > 1 else math.inf
    if robot_gap < boundary_gap:
        gap, away = robot_gap, _unit(-nearest_dx, -nearest_dy)
    else:
        gap, away = boundary_gap, sensed.boundary_normal
    if gap < 0.5 * (A - 2.0 * r):
        angle = u * _TWO_PI
        ex, ey = math.cos(angle), math.sin(angle)
        closing = ex * away[0] + ey * away[1]
        if closing < 0.0:
            ex -= 2.0 * closing * away[0]
            ey -= 2.0 * closing * away[1]
        safe_x += ex
        safe_y += ey

    # Wandering: a robot with no attractor keeps its heading, drifting at random.
    wander = (0.0, 0.0)
    if not (math.isfinite(ax) and math.isfinite(ay)):
        vx, vy = V[i]
        if math.sqrt(vx * vx + vy * vy) >= 1e-3:
            heading = math.atan2(vy, vx) + cfg.wander_drift * cfg.dt * (2.0 * w - 1.0)
        else:
            heading = _TWO_PI * w
        wander = (math.cos(heading), math.sin(heading))

    # Weighted sum.
    tx = (cfg.weight_homing * home[0] + cfg.weight_aggregation * agg[0]
          + cfg.weight_dispersion * disp_x + cfg.weight_following * follow[0]
          + cfg.weight_safe_wandering * safe_x + cfg.weight_wandering * wander[0])
    ty = (cfg.weight_homing * home[1] + cfg.weight_aggregation * agg[1]
          + cfg.weight_dispersion * disp_y + cfg.weight_following * follow[1]
          + cfg.weight_safe_wandering * safe_y + cfg.weight_wandering * wander[1])

    # Slide along a near boundary instead of pushing into it.
    nx, ny = sensed.boundary_normal
    into = tx * nx + ty * ny
    if sensed.boundary_dist < A and into < 0.0:
        gx, gy = tx - into * nx, ty - into * ny
        tangential = math.sqrt(gx * gx + gy * gy)
        size = math.sqrt(tx * tx + ty * ty)
        if tangential > 1e-3 * max(size, 1e-12):
            dx, dy = gx / tangential, gy / tangential
        else:
            dx, dy = ny, -nx
        # A weak drive along the boundary does not turn back a robot already sliding.
        vx, vy = V[i]
        if tangential < 0.25 * size and vx * dx + vy * dy < 0.0:
            dx, dy = -dx, -dy
        keep = min(size, 1.0)
        tx, ty = dx * keep, dy * keep

    # Limit to unit length, scale to the robot's speed.
    size = math.sqrt(tx * tx + ty * ty)
    if size > 1.0:
        tx, ty = tx / size, ty / size
    return tx * speed, ty * speed


def flocking_velocity(pos, vel, attractor, speeds, obstacles, arena, cfg, u,
                      w=None) -> np.ndarray:
    """Desired velocity of every robot, (n, 2) m/s: the reference of
    :func:`behaviors.flocking_velocity`.

    Parameters
    ----------
    pos, vel, attractor : (n, 2) arrays (attractor rows of NaN: no attractor)
    speeds : (n,) m/s
    obstacles : ObstacleSet, a list of (k, 2) vertex arrays, or None
    arena : (xmin, xmax, ymin, ymax)
    cfg : Config (radius, max_speed, sensing_range, avoidance_distance, weight_*)
    u : (n,) uniform draws in [0, 1), the ones the fast path's ``rng.random(n)`` gives
    w : (n,) the next n draws, wandering's (drawn only when its weight is not 0)
    """
    P = [tuple(p) for p in np.asarray(pos, dtype=float).tolist()]
    V = [tuple(v) for v in np.asarray(vel, dtype=float).tolist()]
    att = np.asarray(attractor, dtype=float).tolist()
    speeds = np.asarray(speeds, dtype=float).tolist()
    u = np.asarray(u, dtype=float).reshape(-1).tolist()
    w = [0.0] * len(u) if w is None else np.asarray(w, dtype=float).reshape(-1).tolist()
    edges = _edges(_polygons(obstacles))
    out = np.empty((len(P), 2))
    for i, (px, py) in enumerate(P):
        sensed = sense(px, py, edges, arena)
        out[i] = robot_velocity(i, P, V, att[i], speeds[i], sensed, u[i], cfg, w[i])
    return out


def inertia(vel, desired, cfg) -> np.ndarray:
    """Reference of :func:`motion.inertia`, one robot at a time."""
    out = np.empty((len(vel), 2))
    for i, ((vx, vy), (tx, ty)) in enumerate(zip(np.asarray(vel).tolist(),
                                                 np.asarray(desired).tolist())):
        if cfg.max_acceleration > 0:
            cx, cy = tx - vx, ty - vy
            size = math.hypot(cx, cy)
            cap = cfg.max_acceleration * cfg.dt
            if size > cap:
                tx, ty = vx + cx * (cap / size), vy + cy * (cap / size)
        if cfg.max_turn_rate > 0 and math.hypot(vx, vy) >= 1e-3:
            before = math.atan2(vy, vx)
            turn = (math.atan2(ty, tx) - before + math.pi) % _TWO_PI - math.pi
            limit = cfg.max_turn_rate * cfg.dt
            if abs(turn) > limit:
                heading = before + max(-limit, min(limit, turn))
                speed = math.hypot(tx, ty)
                tx, ty = math.cos(heading) * speed, math.sin(heading) * speed
        out[i] = tx, ty
    return out


# --------------------------------------------------------------------------------------
# The safety check and one step
# --------------------------------------------------------------------------------------
def boundary_distance(px: float, py: float, edges, arena) -> float:
    """Distance from (px, py) to the nearest wall or (unsigned) obstacle boundary."""
    xmin, xmax, ymin, ymax = arena
    d = min(px - xmin, xmax - px, py - ymin, ymax - py)
    return min(d, nearest_obstacle_point(px, py, edges)[0])


def safe_move(pos, vel, dt: float, obstacles, arena, radius: float):
    """Reference of :func:`flocking_sim.safe_move`: returns (new (n, 2), scale (n,)).

    Every robot tries its whole move; a robot whose new centre is within ``radius``
    of a wall or obstacle boundary, or within 2 x radius of another robot's new
    centre, has its move halved, then cancelled; repeat until nobody is unsafe.
    """
    P = np.asarray(pos, dtype=float).tolist()
    M = (np.asarray(vel, dtype=float) * dt).tolist()
    edges = _edges(_polygons(obstacles))
    n = len(P)
    diameter = 2.0 * radius
    scale = [1.0] * n
    while True:
        new = [(P[i][0] + scale[i] * M[i][0], P[i][1] + scale[i] * M[i][1])
               for i in range(n)]
        bad = [boundary_distance(x, y, edges, arena) < radius for x, y in new]
        for i in range(n):
            xi, yi = new[i]
            for j in range(i + 1, n):
                dx, dy = xi - new[j][0], yi - new[j][1]
                if math.sqrt(dx * dx + dy * dy) < diameter:
                    bad[i] = bad[j] = True
        changed = False
        for i in range(n):
            if bad[i] and scale[i] > 0.0:
                scale[i] = 0.5 if scale[i] == 1.0 else 0.0
                changed = True
        if not changed:
            return np.array(new, dtype=float).reshape(n, 2), np.array(scale)


@dataclass(frozen=True)
class RefState:
    """What the reference step needs and returns (a subset of flocking_sim.State)."""

    t: float
    steps: int
    pos: np.ndarray
    vel: np.ndarray
    nav: object
    speeds: np.ndarray
    obstacles: object
    obstacle_vel: np.ndarray


def ref_state(state) -> RefState:
    """The reference's view of a :class:`flocking_sim.State` (arrays copied)."""
    return RefState(state.t, state.steps, state.pos.copy(), state.vel.copy(),
                    copy.deepcopy(state.nav), state.speeds.copy(), state.obstacles,
                    state.obstacle_vel.copy())


def step(state, cfg, world, rng: np.random.Generator) -> RefState:
    """Reference of :func:`flocking_sim.step`, drawing from ``rng`` in the same order.

    Attractors come from the world's navigation strategy (shared code, not part of
    the reference); moving obstacles, when configured, move by
    :func:`flocking_sim.move_obstacles` (shared code) before the robots, as in the
    fast step. Everything else is the loops above.
    """
    obstacles, obstacle_vel = state.obstacles, state.obstacle_vel
    if cfg.moving_obstacles:
        import flocking_sim

        obstacles, obstacle_vel = flocking_sim.move_obstacles(state, cfg, world, rng)
    attractor, nav = world.strategy.attractors(state.pos, state.nav)
    u, w = draws(rng, len(state.pos), cfg)
    desired = flocking_velocity(state.pos, state.vel, attractor, state.speeds,
                                state.obstacles, world.arena, cfg, u, w)
    desired = inertia(state.vel, desired, cfg)
    new, _ = safe_move(state.pos, desired, cfg.dt, obstacles, world.arena, cfg.radius)
    vel = (new - state.pos) / cfg.dt
    steps = state.steps + 1
    return RefState(steps * cfg.dt, steps, new, vel, nav, state.speeds, obstacles,
                    obstacle_vel)
