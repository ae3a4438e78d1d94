"""The paper's five basic behaviours as pure vectorised functions over all robots.

One :class:`Neighbourhood` is computed per step from ``pdist`` + ``squareform`` and
shared by every behaviour. Each ``*_velocity`` function returns desired-velocity
contributions of shape (n, 2), dimensionless (1 = full speed), which
:func:`flocking_velocity` weights, sums and scales to each robot's speed.

A robot uses only what it senses: the relative positions and velocities of
robots within ``sensing_range``, and the walls and obstacles around it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.distance import pdist, squareform

from obstacles import ObstacleSet, wall_clearance


@dataclass(frozen=True)
class Neighbourhood:
    """Who senses whom in one step.

    Attributes
    ----------
    offsets : (n, n, 2) float, metres; ``offsets[i, j] = pos[j] - pos[i]``
    dist : (n, n) float, metres, centre-to-centre
    neighbours : (n, n) bool, j within sensing range of i (never i itself)
    close : (n, n) bool, j closer than the avoidance distance to i (never i)
    """

    offsets: np.ndarray
    dist: np.ndarray
    neighbours: np.ndarray
    close: np.ndarray


def neighbourhood(pos: np.ndarray, sensing_range: float, avoidance_distance: float) -> Neighbourhood:
    """Pairwise distances and neighbour masks for positions ``pos`` (n, 2), metres."""
    n = len(pos)
    dist = squareform(pdist(pos)) if n > 1 else np.zeros((n, n))
    offsets = pos[None, :, :] - pos[:, None, :]
    not_self = ~np.eye(n, dtype=bool)
    neighbours = (dist <= sensing_range) & not_self
    close = (dist < avoidance_distance) & not_self
    return Neighbourhood(offsets, dist, neighbours, close)


def _unit(vectors: np.ndarray) -> np.ndarray:
    """Row-wise unit vectors; zero rows stay zero."""
    norm = np.linalg.norm(vectors, axis=-1, keepdims=True)
    return np.divide(vectors, norm, out=np.zeros_like(vectors), where=norm > 0)


def _clip_norm(vectors: np.ndarray, limit: float = 1.0) -> np.ndarray:
    norm = np.linalg.norm(vectors, axis=-1, keepdims=True)
    scale = np.divide(limit, norm, out=np.ones_like(norm), where=norm > limit)
    return vectors * scale


# --------------------------------------------------------------------------------------
# The five behaviours
# --------------------------------------------------------------------------------------
def aggregation_velocity(nb: Neighbourhood, avoidance_distance: float) -> np.ndarray:
    """Towards the centroid of the neighbours within sensing range, (n, 2).

    Unit length when the centroid is farther than the avoidance distance, fading
    linearly to zero at it, so aggregation never pushes robots into each other.
    """
    count = nb.neighbours.sum(axis=1, keepdims=True)
    total = np.einsum("ij,ijk->ik", nb.neighbours.astype(float), nb.offsets)
    centroid = np.divide(total, count, out=np.zeros_like(total), where=count > 0)
    gap = np.linalg.norm(centroid, axis=1, keepdims=True)
    strength = np.clip(gap / avoidance_distance, 0.0, 1.0)
    return _unit(centroid) * strength


def dispersion_velocity(nb: Neighbourhood, radius: float, avoidance_distance: float) -> np.ndarray:
    """Away from every robot closer than the avoidance distance, (n, 2).

    Each close robot pushes with strength rising linearly from 0 at the avoidance
    distance to 1 at contact (centre distance 2 x radius); pushes add up.
    """
    span = avoidance_distance - 2.0 * radius
    strength = np.where(nb.close, (avoidance_distance - nb.dist) / span, 0.0)
    away = np.divide(-nb.offsets, nb.dist[..., None], out=np.zeros_like(nb.offsets),
                     where=(nb.dist > 0)[..., None])
    return np.einsum("ij,ijk->ik", strength, away)


def following_velocity(nb: Neighbourhood, vel: np.ndarray, max_speed: float) -> np.ndarray:
    """Mean velocity of the neighbours within sensing range, in units of max speed, (n, 2)."""
    count = nb.neighbours.sum(axis=1, keepdims=True)
    total = nb.neighbours.astype(float) @ vel
    mean = np.divide(total, count, out=np.zeros_like(total), where=count > 0)
    return mean / max_speed


def homing_velocity(pos: np.ndarray, attractor: np.ndarray) -> np.ndarray:
    """Unit vectors from each robot towards its attractor, (n, 2).

    ``attractor`` is (n, 2), metres; a row of NaN means the navigation strategy
    gives that robot no attractor (it senses no landmark), so homing is zero.
    """
    has = np.isfinite(attractor).all(axis=1)
    delta = np.where(has[:, None], attractor - pos, 0.0)
    return _unit(delta)


def obstacle_normals(pos: np.ndarray, obstacles: ObstacleSet, arena):
    """Nearest obstacle or wall for each robot.

    Returns
    -------
    dist : (n,) float, metres from the robot centre to the nearest boundary
    normal : (n, 2) float, unit vector pointing from that boundary to the robot
    """
    xmin, xmax, ymin, ymax = arena
    walls = np.stack([pos[:, 0] - xmin, xmax - pos[:, 0], pos[:, 1] - ymin, ymax - pos[:, 1]],
                     axis=1)
    wall_normals = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
    w = np.argmin(walls, axis=1)
    dist = walls[np.arange(len(pos)), w]
    normal = wall_normals[w]
    if len(obstacles):
        odist, closest = obstacles.nearest(pos)
        onormal = _unit(pos - closest)
        nearer = odist < dist
        dist = np.where(nearer, odist, dist)
        normal = np.where(nearer[:, None], onormal, normal)
    return dist, normal


def safe_wandering_velocity(pos: np.ndarray, nb: Neighbourhood, obstacles: ObstacleSet,
                            arena, radius: float, avoidance_distance: float,
                            rng: np.random.Generator) -> np.ndarray:
    """Keep clear of walls and obstacles; escape in a random safe direction, (n, 2).

    Walls and obstacle boundaries closer than the avoidance distance push the robot
    away (strength 0 at the avoidance distance, 1 at contact). When a possible
    collision is detected (a robot, wall or obstacle within half of the avoidance
    margin), the robot also moves in a random direction that does not close the gap
    to that nearest threat: the paper's rule. One uniform draw per robot per step.
    """
    n = len(pos)
    xmin, xmax, ymin, ymax = arena
    walls = np.stack([pos[:, 0] - xmin, xmax - pos[:, 0], pos[:, 1] - ymin, ymax - pos[:, 1]],
                     axis=1)                                        # (n, 4)
    span = avoidance_distance - radius
    wall_push = np.clip((avoidance_distance - walls) / span, 0.0, None)
    push = np.stack([wall_push[:, 0] - wall_push[:, 1], wall_push[:, 2] - wall_push[:, 3]],
                    axis=1)
    obstacle_gap = np.full(n, np.inf)
    obstacle_normal = np.zeros((n, 2))
    if len(obstacles):
        odist, closest = obstacles.nearest(pos)
        obstacle_normal = _unit(pos - closest)
        strength = np.clip((avoidance_distance - odist) / span, 0.0, None)
        push = push + strength[:, None] * obstacle_normal
        obstacle_gap = odist - radius

    # The nearest threat, measured as the free gap between bodies.
    wall_gap = walls.min(axis=1) - radius
    wall_normal = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])[
        np.argmin(walls, axis=1)]
    if n > 1:
        robot_dist = np.where(np.eye(n, dtype=bool), np.inf, nb.dist)
        j = np.argmin(robot_dist, axis=1)
        robot_gap = robot_dist[np.arange(n), j] - 2.0 * radius
        robot_normal = _unit(-nb.offsets[np.arange(n), j])
    else:
        robot_gap = np.full(n, np.inf)
        robot_normal = np.zeros((n, 2))
    gaps = np.stack([robot_gap, wall_gap, obstacle_gap], axis=1)
    normals = np.stack([robot_normal, wall_normal, obstacle_normal], axis=1)
    k = np.argmin(gaps, axis=1)
    gap = gaps[np.arange(n), k]
    away = normals[np.arange(n), k]

    angle = rng.random(n) * (2.0 * np.pi)
    escape = np.stack([np.cos(angle), np.sin(angle)], axis=1)
    closing = np.einsum("ij,ij->i", escape, away)
    # Reflect directions that would close the gap into the safe half-plane.
    escape = escape - 2.0 * np.minimum(closing, 0.0)[:, None] * away
    danger = gap < 0.5 * (avoidance_distance - 2.0 * radius)
    return push + np.where(danger[:, None], escape, 0.0)


# --------------------------------------------------------------------------------------
# Flocking = weighted sum
# --------------------------------------------------------------------------------------
def flocking_velocity(pos, vel, attractor, speeds, obstacles: ObstacleSet, cfg,
                      rng: np.random.Generator, nb: Neighbourhood | None = None):
    """Desired velocity of every robot, (n, 2), m/s, before the safety check.

    The five behaviours are weighted by ``cfg.weight_*``, summed, limited to unit
    length and scaled by each robot's speed ``speeds`` (n,), m/s. Near a wall or
    obstacle the component into it is turned along its boundary, so robots slide
    round obstacles instead of stalling against them.

    Returns
    -------
    velocity : (n, 2) float, m/s, with ``|velocity[i]| <= speeds[i]``
    nb : the :class:`Neighbourhood` used
    """
    if nb is None:
        nb = neighbourhood(pos, cfg.sensing_range, cfg.avoidance_distance)
    total = cfg.weight_homing * homing_velocity(pos, attractor)
    total += cfg.weight_aggregation * aggregation_velocity(nb, cfg.avoidance_distance)
    total += cfg.weight_dispersion * dispersion_velocity(nb, cfg.radius, cfg.avoidance_distance)
    total += cfg.weight_following * following_velocity(nb, vel, cfg.max_speed)
    total += cfg.weight_safe_wandering * safe_wandering_velocity(
        pos, nb, obstacles, cfg.arena, cfg.radius, cfg.avoidance_distance, rng)

    # Slide along the nearest boundary instead of pushing into it.
    dist, normal = obstacle_normals(pos, obstacles, cfg.arena)
    into = np.einsum("ij,ij->i", total, normal)
    near = (dist < cfg.avoidance_distance) & (into < 0)
    tangent = total - into[:, None] * normal
    tnorm = np.linalg.norm(tangent, axis=1)
    size = np.linalg.norm(total, axis=1)
    # Head-on: no tangential part to keep, so turn a quarter clockwise by convention.
    default = np.stack([normal[:, 1], -normal[:, 0]], axis=1)
    direction = np.where((tnorm > 1e-3 * np.maximum(size, 1e-12))[:, None],
                         _unit(tangent), default)
    slid = direction * np.minimum(size, 1.0)[:, None]
    total = np.where(near[:, None], slid, total)

    return _clip_norm(total, 1.0) * speeds[:, None], nb
