"""Controllers: what each robot does with what it senses.

A controller is a function ``controller(sensed, cfg, rng) -> array`` registered in
:data:`CONTROLLERS` with a one-line help and its ``output``:

- ``"velocity"``: the desired velocity of every robot, shape like ``sensed.pos``,
  m/s, at most each robot's speed ``sensed.speeds``;
- ``"acceleration"``: m/s^2; the engine integrates it over the step,
  ``v + a dt``, and limits the result to each robot's speed;
- ``"drive"`` (unicycle robots only): the wheels' command, (..., n, 2) of forward
  speed, m/s, and turn rate, rad/s; the engine drives the arc of that command under
  the profile's limits (:func:`drive_limited`) instead of its heading controller.

Either way the engine's safe move then enforces the safety invariant (no overlap,
no contact with walls or obstacles), whatever the controller asks for.

The paper's weighted sum of behaviours is the controller ``paper``, the
default (``CONTROLLER`` in config, ``--controller NAME`` on the command line).
The classic flocking controllers of the field follow it, each with its source and
its parameters as config constants (``REYNOLDS_*``, ``OLFATI_SABER_*``,
``VICSEK_*``, ``VASARHELYI_*``):

- ``reynolds``: boids, separation, alignment, cohesion and migration to the
  attractor, in the steering form desired - current velocity (acceleration);
- ``olfati_saber``: the alpha-lattice of Olfati-Saber 2006, Algorithm 2, with the
  obstacle beta-agents of its Algorithm 3 (acceleration);
- ``vicsek``: constant speed, the mean heading of the robots in range plus noise
  (velocity);
- ``vasarhelyi``: self-propulsion, repulsion, alignment under a braking curve and
  shill agents at walls and obstacles, Vasarhelyi et al. 2018 (velocity).

Each uses only element-wise arithmetic and the neighbourhood's per-pair sums
(``sensed.nb.pairs``), so a run gives bitwise the same numbers alone or in a batch,
on every neighbourhood (dense, k-d tree, LiDAR). Where the attractor is NaN (the
strategy gives a robot none) a controller's navigation term is zero. A plugin
file registers more controllers (:mod:`plugins` shows one).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from behaviors import (WALL_NORMALS, Pairs, Surroundings, flocking, norms, scatter_add,
                       uniform_draws, unit)
from motion import AT_REST
from parameters import ConfigError
from registry import Registry

CONTROLLERS = Registry("controller")


class Sensed(NamedTuple):
    """What every robot senses and knows of itself at one step; a batch of B runs adds
    a leading axis B to every shape.

    Attributes
    ----------
    pos : (n, 2) float, metres, each robot's position
    vel : (n, 2) float, m/s, each robot's velocity (that of its last move)
    speeds : (n,) float, m/s, each robot's cruising speed
    attractor : (n, 2) float, metres, where the navigation strategy sends each robot
        (NaN rows: no attractor)
    nb : the neighbourhood (behaviors.Neighbourhood or SparseNeighbourhood): the
        robots each one senses within sensing range, with pair sums, counts, the
        nearest robot and offsets
    env : behaviors.Surroundings, each robot's distances and normals to walls and
        obstacles
    """

    pos: np.ndarray
    vel: np.ndarray
    speeds: np.ndarray
    attractor: np.ndarray
    nb: object
    env: Surroundings


@CONTROLLERS.register("paper", output="velocity",
                      help="the paper's flocking: its five weighted basic behaviours (safe "
                           "wandering, following, aggregation, dispersion, homing) "
                           "and wandering")
def paper(sensed: Sensed, cfg, rng) -> np.ndarray:
    """The weighted sum of the registered behaviours (:func:`behaviors.flocking`)."""
    return flocking(sensed, cfg, rng)


def desired_velocity(controller, sensed: Sensed, cfg, rng) -> np.ndarray:
    """The velocity each robot asks for, m/s, from ``controller`` (a registry Entry).

    An acceleration controller's output is integrated over one step and limited to
    each robot's speed; a velocity controller's output is used as it is.
    """
    out = controller.obj(sensed, cfg, rng)
    output = controller.meta.get("output", "velocity")
    if output == "velocity":
        return out
    if output == "drive":       # a forward speed and turn rate, limited by the step
        if cfg.kinematics != "unicycle":
            raise ConfigError(f"controller {controller.name!r}: its output is a drive "
                              f"command, which needs kinematics unicycle, not "
                              f"{cfg.kinematics}")
        return out
    return speed_limited(sensed.vel + out * cfg.dt, sensed.speeds)


def drive_limited(drive, command: np.ndarray, cfg):
    """The forward speed (n,) m/s and turn rate (n,) rad/s unicycle robots in
    ``drive`` (motion.Drive) move with when commanded ``command`` (n, 2) (forward
    speed, m/s; turn rate, rad/s): the forward speed within ``cfg.max_speed`` and a
    change of ``max_acceleration x dt`` from the last, the turn rate within
    ``cfg.max_turn_rate`` and a change of ``max_angular_acceleration x dt``, the
    limits of :func:`motion.unicycle_command` (0: no limit)."""
    forward = np.clip(command[..., 0], -cfg.max_speed, cfg.max_speed)
    turn = command[..., 1]
    if cfg.max_turn_rate > 0:
        turn = np.clip(turn, -cfg.max_turn_rate, cfg.max_turn_rate)
    if cfg.max_angular_acceleration > 0:
        step = cfg.max_angular_acceleration * cfg.dt
        turn = np.clip(turn, drive.turn - step, drive.turn + step)
    if cfg.max_acceleration > 0:
        step = cfg.max_acceleration * cfg.dt
        forward = np.clip(forward, drive.forward - step, drive.forward + step)
    return forward, turn


# --------------------------------------------------------------------------------------
# What the classic controllers share
# --------------------------------------------------------------------------------------
def has_attractor(attractor: np.ndarray) -> np.ndarray:
    """Whether each robot has an attractor (its row of ``attractor`` (n, 2) is finite):
    (n,) bool."""
    return np.isfinite(attractor[..., 0]) & np.isfinite(attractor[..., 1])


def towards_attractor(pos: np.ndarray, attractor: np.ndarray) -> np.ndarray:
    """Unit vectors (n, 2) from each robot at ``pos`` (n, 2), metres, to its attractor;
    zero for a robot without one (a NaN row) or standing on it."""
    return unit(np.where(has_attractor(attractor)[..., None], attractor - pos, 0.0))


def pair_sum(pairs: Pairs, at: np.ndarray, terms: np.ndarray) -> np.ndarray:
    """sum_j terms_ij over the pairs at indices ``at`` (K,) int of each robot, for
    ``terms`` (K, 2) given for those pairs, in their order: shaped like ``pos``, in
    the units of ``terms``."""
    rows = math.prod(pairs.shape[:-1])
    return scatter_add(pairs.owner.take(at), terms, rows).reshape(pairs.shape)


def pairs_where(mask: np.ndarray) -> np.ndarray:
    """The indices (K,) int of the pairs where ``mask`` (P,) bool holds, in order."""
    return mask.nonzero()[0]


def speed_limited(vel: np.ndarray, speeds: np.ndarray) -> np.ndarray:
    """Velocities ``vel`` (n, 2), m/s, shortened to each robot's speed ``speeds`` (n,),
    direction kept; those within it come back unchanged (a factor of exactly 1)."""
    size = norms(vel)
    room = np.maximum(size, speeds)
    scale = np.divide(speeds, room, out=np.zeros_like(room), where=room > 0)
    return vel * scale[..., None]


def boundaries(env: Surroundings):
    """Each robot's walls and nearest obstacle point as five boundaries: the distances
    (n, 5), metres from the centre (left, right, bottom, top wall, then the obstacle;
    inf where there is none) and the unit normals (n, 5, 2) pointing from each
    boundary to the robot."""
    dist = np.concatenate([env.walls, env.obstacle_dist[..., None]], axis=-1)
    walls = np.broadcast_to(WALL_NORMALS, env.walls.shape + (2,))
    normal = np.concatenate([walls, env.obstacle_normal[..., None, :]], axis=-2)
    return dist, normal


def sum_boundaries(terms: np.ndarray) -> np.ndarray:
    """The five boundary terms (n, 5, 2) of each robot added in a fixed order: (n, 2)."""
    return (terms[..., 0, :] + terms[..., 1, :] + terms[..., 2, :] + terms[..., 3, :]
            + terms[..., 4, :])


# --------------------------------------------------------------------------------------
# reynolds: boids (Reynolds 1987) in the steering form (Reynolds 1999)
# --------------------------------------------------------------------------------------
@CONTROLLERS.register("reynolds", output="acceleration",
                      help="Reynolds boids (1987): separation, alignment, cohesion and "
                           "migration to the attractor, each steering desired - current "
                           "velocity, limited to REYNOLDS_MAX_STEERING")
def reynolds(sensed: Sensed, cfg, rng) -> np.ndarray:
    """Reynolds's boids as steering: an acceleration (n, 2), m/s^2.

    Each rule k that applies to a robot gives a desired velocity ``desired_k`` at the
    robot's speed, and steers by ``gain_k (desired_k - v)``:

    - separation: away from the robots closer than ``reynolds_separation_radius``
      (centre to centre), each pushing along unit(p_i - p_j) with a weight rising
      from 0 at that radius to 1 at contact (the neighbourhood's ``close_push``);
    - alignment: along the mean velocity of the robots sensed;
    - cohesion: towards their centroid, slowing inside the separation radius (the
      *arrival* of Reynolds 1999, so a robot at the centroid does not overshoot it);
    - migration: towards the navigation attractor; a robot without one cruises,
      steering to its own heading at its speed (boids fly on at their cruising
      speed; without this a lost robot slowed by a wall would crawl);
    - avoidance: away from the walls and the obstacle nearer than the separation
      radius, the steering scaled from 0 there to 1 at contact.

    The sum is limited to ``reynolds_max_steering`` (Reynolds's max_force); the
    engine then integrates it, ``v + a dt``, limited to the robot's speed (his
    max_speed). A rule that does not apply steers by nothing.
    """
    radius = cfg.reynolds_separation_radius
    if radius <= 2.0 * cfg.radius:
        raise ConfigError(f"reynolds_separation_radius: must exceed the robot diameter "
                          f"{2.0 * cfg.radius:g} m, got {radius:g}")
    pos, vel, nb = sensed.pos, sensed.vel, sensed.nb
    speeds = sensed.speeds[..., None]
    count = nb.count[..., None]
    near = count > 0
    many = np.maximum(count, 1.0)

    away = nb.close_push(cfg.radius, radius)
    separating = (norms(away) > 0)[..., None]
    separation = unit(away) * speeds - vel

    alignment = unit(nb.neighbour_sum(vel) / many) * speeds - vel

    centroid = (nb.neighbour_sum(nb.pos) - count * nb.pos) / many
    size = norms(centroid)
    arrival = np.minimum(size / radius, 1.0)[..., None]
    cohesion = unit(centroid, size) * arrival * speeds - vel

    homing = has_attractor(sensed.attractor)[..., None]
    course = np.where(homing, towards_attractor(pos, sensed.attractor), unit(vel))
    migration = course * speeds - vel

    dist, normal = boundaries(sensed.env)
    strength = np.clip((radius - dist) / (radius - cfg.radius), 0.0, 1.0)
    push = sum_boundaries(strength[..., None] * normal)
    urgency = np.max(strength, axis=-1)[..., None]
    avoidance = (unit(push) * speeds - vel) * urgency

    steer = (np.where(separating, cfg.reynolds_separation * separation, 0.0)
             + np.where(near, cfg.reynolds_alignment * alignment
                        + cfg.reynolds_cohesion * cohesion, 0.0)
             + cfg.reynolds_migration * migration
             + cfg.reynolds_avoidance * avoidance)
    limit = cfg.reynolds_max_steering
    return steer * (limit / np.maximum(norms(steer), limit))[..., None]


# --------------------------------------------------------------------------------------
# olfati_saber: Olfati-Saber 2006, Algorithms 2 and 3
# --------------------------------------------------------------------------------------
def sigma_norm(dist: np.ndarray, epsilon: float) -> np.ndarray:
    """The sigma-norm ||z||_sigma = (sqrt(1 + epsilon |z|^2) - 1) / epsilon of vectors
    of length ``dist`` (...,): (...,), differentiable everywhere (paper, eq. 8)."""
    return (np.sqrt(1.0 + epsilon * dist * dist) - 1.0) / epsilon


def sigma_1(z: np.ndarray) -> np.ndarray:
    """sigma_1(z) = z / sqrt(1 + z^2), element-wise (paper, eq. 15)."""
    return z / np.sqrt(1.0 + z * z)


def bump(z: np.ndarray, h: float) -> np.ndarray:
    """The bump function rho_h(z) (paper, eq. 10): 1 on [0, h), falling as
    (1 + cos(pi (z - h) / (1 - h))) / 2 to 0 at 1, and 0 from 1 on (and below 0)."""
    if h >= 1.0:
        return ((z >= 0) & (z < 1.0)).astype(float)
    fall = 0.5 * (1.0 + np.cos(np.pi * (np.clip(z, h, 1.0) - h) / (1.0 - h)))
    return np.where(z < h, 1.0, np.where(z < 1.0, fall, 0.0)) * (z >= 0)


def action(z: np.ndarray, a: float, b: float) -> np.ndarray:
    """The action function phi(z) = ((a + b) sigma_1(z + c) + (a - b)) / 2 with
    c = |a - b| / sqrt(4ab), 0 < a <= b (paper, eq. 15): phi(0) = 0, rising from
    -b (repulsion, the stronger) to a (attraction)."""
    c = abs(a - b) / math.sqrt(4.0 * a * b)
    return 0.5 * ((a + b) * sigma_1(z + c) + (a - b))


def phi_alpha(z: np.ndarray, d_alpha: float, r_alpha: float, h: float, a: float,
              b: float) -> np.ndarray:
    """phi_alpha(z) = rho_h(z / r_alpha) phi(z - d_alpha), for sigma-norms ``z``
    (paper, eq. 16): 0 at the lattice distance d_alpha, negative (repulsive) closer,
    positive (attractive) farther, 0 from the range r_alpha on."""
    return bump(z / r_alpha, h) * action(z - d_alpha, a, b)


def phi_beta(z: np.ndarray, d_beta: float, h: float) -> np.ndarray:
    """phi_beta(z) = rho_h(z / d_beta) (sigma_1(z - d_beta) - 1), for sigma-norms
    ``z`` (paper, eq. 56): repulsive only, 0 from d_beta on."""
    return bump(z / d_beta, h) * (sigma_1(z - d_beta) - 1.0)


PAPER_LATTICE_DISTANCE = 7.0    # d in Olfati-Saber's simulations, in its length unit


def _olfati_saber_checked(cfg) -> None:
    """The relations between the parameters the annotations cannot state."""
    reach = cfg.olfati_saber_range_ratio * cfg.olfati_saber_distance
    if reach > cfg.sensing_range:
        raise ConfigError(f"olfati_saber_range_ratio: the interaction range "
                          f"{cfg.olfati_saber_range_ratio:g} x olfati_saber_distance "
                          f"{cfg.olfati_saber_distance:g} m = {reach:g} m is beyond the "
                          f"sensing range {cfg.sensing_range:g} m")
    if cfg.olfati_saber_a > cfg.olfati_saber_b:
        raise ConfigError(f"olfati_saber_a: must be at most olfati_saber_b "
                          f"({cfg.olfati_saber_b:g}), so that phi(0) = 0; got "
                          f"{cfg.olfati_saber_a:g}")


@CONTROLLERS.register("olfati_saber", output="acceleration",
                      lattice_distance="olfati_saber_distance",
                      lattice_range_ratio="olfati_saber_range_ratio",
                      help="Olfati-Saber (2006) Algorithm 2: alpha-lattice (sigma-norm, "
                           "bump and action functions) with the gamma term towards the "
                           "attractor, and Algorithm 3's obstacle beta-agents; "
                           "OLFATI_SABER_ALGORITHM 1 drops the gamma term")
def olfati_saber(sensed: Sensed, cfg, rng) -> np.ndarray:
    """Olfati-Saber's flocking protocol: an acceleration (n, 2), m/s^2,

        u_i = c1a sum_j phi_alpha(||q_j - q_i||_s) n_ij + c2a sum_j a_ij (p_j - p_i)
            + c1b sum_k phi_beta(||qh_k - q_i||_s) nh_k + c2b sum_k b_k (ph_k - p_i)
            - c1g (q_i - q_r) - c2g (p_i - p_r)

    with n_ij = (q_j - q_i) / sqrt(1 + eps |q_j - q_i|^2), the adjacency a_ij =
    rho_h(||q_j - q_i||_s / r_alpha) over the robots within r = ratio x d, and
    c2 = 2 sqrt(c1) for each term (the paper's Section VIII).

    Units: the paper's, with its length unit ``unit = d / 7`` metres and its time
    unit 1 s. Distances enter the sigma-norms as |q| / unit, so phi_alpha, phi_beta
    and the bump functions keep the paper's shapes (a = b = 5 saturates; epsilon
    |q|^2 reaches the paper's values), and an acceleration of the paper's comes out
    times ``unit`` in m/s^2: the gradient terms are c phi (q_j - q_i) / sqrt(1 +
    eps (|q_j - q_i| / unit)^2), metres times the paper's phi; the velocity terms and
    the linear gamma term are the same in both units.

    Beta-agents (Algorithm 3): each wall, and the nearest point of the nearest
    obstacle, is a hyperplane seen from the robot; its beta-agent stands at the
    foot of the perpendicular, qh = q - dist x normal, and moves with the robot's
    velocity projected on the plane, ph = (I - normal normal^T) p. Only those nearer
    than d' = obstacle_ratio x d act (phi_beta and b_k are 0 beyond), so the paper's
    range r' = 1.2 d' selects nothing more.

    The gamma agent is the navigation attractor q_r, at rest (p_r = 0): the robots
    slow as they reach it and the strategy moves it on. Robots without an attractor,
    and every robot with ``olfati_saber_algorithm`` 1, have no gamma term. With
    ``olfati_saber_gamma_pull`` "bounded" the pull is the paper's simulations'
    -c1g sigma_1(q_i - q_r), sigma_1(z) = z / sqrt(1 + |z|^2) of the offset in the
    paper's units (so at most c1g x unit m/s^2) instead of the linear -c1g (q_i - q_r).
    """
    _olfati_saber_checked(cfg)
    eps = cfg.olfati_saber_epsilon
    d = cfg.olfati_saber_distance
    unit_length = d / PAPER_LATTICE_DISTANCE
    a, b = cfg.olfati_saber_a, cfg.olfati_saber_b
    h_alpha = cfg.olfati_saber_h_alpha
    d_alpha = float(sigma_norm(np.float64(PAPER_LATTICE_DISTANCE), eps))
    r_alpha = float(sigma_norm(np.float64(cfg.olfati_saber_range_ratio
                                          * PAPER_LATTICE_DISTANCE), eps))
    c1a, c1b, c1g = (cfg.olfati_saber_c1_alpha, cfg.olfati_saber_c1_beta,
                     cfg.olfati_saber_c1_gamma)

    # The alpha-lattice: every pair within the interaction range r.
    p = sensed.nb.pairs(sensed.vel)
    at = pairs_where(p.dist < cfg.olfati_saber_range_ratio * d)
    dist = p.dist.take(at) / unit_length
    root = np.sqrt(1.0 + eps * dist * dist)
    z = (root - 1.0) / eps
    gradient = (c1a * phi_alpha(z, d_alpha, r_alpha, h_alpha, a, b) / root)[:, None]
    consensus = ((2.0 * math.sqrt(c1a)) * bump(z / r_alpha, h_alpha))[:, None]
    u = pair_sum(p, at, gradient * p.offset.take(at, axis=0)
                 + consensus * p.rel_vel.take(at, axis=0))

    # Beta-agents at the walls and the nearest obstacle point, nearer than d'.
    d_obstacle = cfg.olfati_saber_obstacle_ratio * d
    d_beta = float(sigma_norm(np.float64(d_obstacle / unit_length), eps))
    dist, normal = boundaries(sensed.env)
    acting = dist < d_obstacle
    dist = np.where(acting, dist, d_obstacle)          # no inf in the arithmetic
    scaled = dist / unit_length
    root = np.sqrt(1.0 + eps * scaled * scaled)
    z = (root - 1.0) / eps
    strength = np.where(acting, phi_beta(z, d_beta, cfg.olfati_saber_h_beta), 0.0)
    adjacency = np.where(acting, bump(z / d_beta, cfg.olfati_saber_h_beta), 0.0)
    towards = -(dist / root)[..., None] * normal       # (qh - q) / sqrt(1 + eps |..|^2)
    vel = sensed.vel[..., None, :]
    along = vel[..., 0] * normal[..., 0] + vel[..., 1] * normal[..., 1]
    projected = -along[..., None] * normal             # ph - p = -(n . p) n
    u = u + (c1b * sum_boundaries(strength[..., None] * towards)
             + (2.0 * math.sqrt(c1b)) * sum_boundaries(adjacency[..., None] * projected))

    # The gamma agent: the attractor, at rest.
    if cfg.olfati_saber_algorithm == 2:
        has = has_attractor(sensed.attractor)[..., None]
        offset = np.where(has, sensed.pos - sensed.attractor, 0.0)
        if cfg.olfati_saber_gamma_pull == "bounded":
            # sigma_1 of the offset in the paper's units, back in metres.
            scaled = offset / unit_length
            offset = unit_length * scaled / np.sqrt(
                1.0 + (scaled * scaled).sum(axis=-1, keepdims=True))
        u = u + np.where(has, -c1g * offset - (2.0 * math.sqrt(c1g)) * sensed.vel, 0.0)
    return u


# --------------------------------------------------------------------------------------
# vicsek: Vicsek et al. 1995
# --------------------------------------------------------------------------------------
@CONTROLLERS.register("vicsek", output="velocity",
                      help="Vicsek (1995): constant speed along the mean heading of the "
                           "robots in range, plus uniform noise of width VICSEK_NOISE; "
                           "VICSEK_HOMING biases it towards the attractor")
def vicsek(sensed: Sensed, cfg, rng) -> np.ndarray:
    """The Vicsek model: a velocity (n, 2), m/s, at each robot's speed, heading

        theta_i = arg( mean of the unit headings of i and the robots it senses
                       + homing x unit(attractor - q_i) ) + eta (u - 1/2)

    with u uniform in [0, 1) and eta = ``vicsek_noise`` radians. A robot's heading
    is the direction of its last move; one at rest (its move was cancelled by the
    safety check, or it has not moved yet) adds no heading to the mean, and a robot
    whose mean is then zero (no moving robot near it, or headings that cancel)
    draws a heading uniformly in [0, 2 pi). Two uniform draws per robot per step,
    whether used or not.
    """
    vel, speeds = sensed.vel, sensed.speeds
    noise = uniform_draws(rng, speeds.shape)
    fresh = uniform_draws(rng, speeds.shape)
    moving = norms(vel) >= AT_REST
    drawn = np.stack([np.cos(2.0 * np.pi * fresh), np.sin(2.0 * np.pi * fresh)], axis=-1)
    own = np.where(moving[..., None], unit(vel), drawn)
    p = sensed.nb.pairs(vel)
    flat = vel.reshape(-1, 2)
    theirs = flat.take(p.owner, axis=0) + p.rel_vel     # v_j = v_i + (v_j - v_i)
    size = norms(theirs)
    heading = np.where((size >= AT_REST)[:, None], unit(theirs, size), 0.0)
    mean = (own + p.sum(heading)) / (sensed.nb.count + 1.0)[..., None]
    if cfg.vicsek_homing > 0:
        mean = mean + cfg.vicsek_homing * towards_attractor(sensed.pos, sensed.attractor)
    theta = np.arctan2(mean[..., 1], mean[..., 0]) + cfg.vicsek_noise * (noise - 0.5)
    return np.stack([np.cos(theta), np.sin(theta)], axis=-1) * speeds[..., None]


# --------------------------------------------------------------------------------------
# vasarhelyi: Vasarhelyi et al. 2018
# --------------------------------------------------------------------------------------
def braking_curve(r: np.ndarray, a: float, p: float) -> np.ndarray:
    """The braking curve D(r, a, p) (Vasarhelyi et al. 2018, eq. 4): the largest
    velocity difference, m/s, an agent can brake away over a distance ``r`` (...,),
    metres, with acceleration ``a`` (m/s^2) and gain ``p`` (1/s): 0 for r <= 0,
    r p while r p < a / p (linear near the stopping point), sqrt(2 a r - a^2 / p^2)
    beyond (constant deceleration); continuous."""
    linear = r * p
    braking = np.sqrt(np.maximum(2.0 * a * r - (a * a) / (p * p), 0.0))
    return np.where(r <= 0, 0.0, np.where(linear < a / p, linear, braking))


@CONTROLLERS.register("vasarhelyi", output="velocity",
                      help="Vasarhelyi et al. (2018): self-propulsion, repulsion, "
                           "alignment under a braking curve and shill agents at walls "
                           "and obstacles, their optimised parameters scaled to a Burger")
def vasarhelyi(sensed: Sensed, cfg, rng) -> np.ndarray:
    """Vasarhelyi's flocking model: a desired velocity (n, 2), m/s,

        v_i = v_flock u_i + sum_j v_rep_ij + sum_j v_frict_ij + sum_s v_shill_is,

    limited to each robot's speed (their v_max; the engine's inertia is their
    velocity relaxation and acceleration limit):

    - self-propulsion ``v_flock u_i``, u_i the robot's heading (its last move's
      direction; none at rest), or, when the navigation strategy gives it an
      attractor, the direction to it (SwarmLab's goal mode of this model);
    - repulsion ``p_rep (r0_rep - r_ij)`` along (q_i - q_j) / r_ij for each robot
      closer than r0_rep (centre to centre);
    - alignment: where |v_j - v_i| exceeds ``v_frictmax = max(v_frict,
      D(r_ij - r0_frict, a_frict, p_frict))``, ``C_frict (|v_j - v_i| - v_frictmax)``
      along (v_j - v_i) / |v_j - v_i|: only velocity differences a braking agent could
      not shed over the distance are damped;
    - shill agents: at each wall and at the nearest obstacle point a virtual agent
      moving away from the boundary at v_shill; where the robot's velocity differs
      from it by more than ``D(gap - r0_shill, a_shill, p_shill)`` (gap: from the
      robot's edge), the robot takes on the excess, as alignment does with C = 1.
    """
    pos, vel = sensed.pos, sensed.vel
    moving = (norms(vel) >= AT_REST)[..., None]
    homing = has_attractor(sensed.attractor)[..., None]
    heading = np.where(moving, unit(vel), 0.0)
    course = np.where(homing, unit(heading + towards_attractor(pos, sensed.attractor)),
                      heading)
    out = cfg.vasarhelyi_v_flock * course

    # Repulsion and alignment, one weight of each per pair (0 where it does not act).
    p = sensed.nb.pairs(vel)
    r0 = cfg.vasarhelyi_r0_rep
    repel = np.where((p.dist < r0) & (p.dist > 0),
                     cfg.vasarhelyi_p_rep * (r0 - p.dist) / np.maximum(p.dist, 1e-300), 0.0)
    diff = norms(p.rel_vel)
    slack = np.maximum(cfg.vasarhelyi_v_frict,
                       braking_curve(p.dist - cfg.vasarhelyi_r0_frict,
                                     cfg.vasarhelyi_a_frict, cfg.vasarhelyi_p_frict))
    align = np.where(diff > slack,
                     cfg.vasarhelyi_c_frict * (diff - slack) / np.maximum(diff, 1e-300), 0.0)
    out = out + p.sum(align[:, None] * p.rel_vel - repel[:, None] * p.offset)

    dist, normal = boundaries(sensed.env)
    gap = dist - cfg.radius
    relative = cfg.vasarhelyi_v_shill * normal - vel[..., None, :]
    size = norms(relative)
    allowed = braking_curve(gap - cfg.vasarhelyi_r0_shill, cfg.vasarhelyi_a_shill,
                            cfg.vasarhelyi_p_shill)
    over = size > allowed
    share = np.where(over, (size - allowed) / np.maximum(size, 1e-300), 0.0)
    out = out + sum_boundaries(share[..., None] * relative)
    return speed_limited(out, sensed.speeds)
