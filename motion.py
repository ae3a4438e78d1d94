"""How a robot's motion follows what its controller asks for.

Holonomic robots (the paper's discs, ``KINEMATICS = "holonomic"``) have *inertia*:
each step the velocity a robot moves with goes from its last velocity towards the
desired one by at most ``max_acceleration * dt`` (m/s), and its heading (the
direction of motion) turns by at most ``max_turn_rate * dt`` (rad), keeping its
speed. A robot slower than :data:`AT_REST` has no heading to keep and may start off
in any direction. A limit of 0 switches it off: ``max_acceleration = 0`` and
``max_turn_rate = 0`` give the paper's robots, whose velocity is the desired one at
every step.

Unicycle robots (``KINEMATICS = "unicycle"``, a differential-drive TurtleBot3) have
a heading of their own (:class:`Drive`): a heading controller
(:func:`unicycle_command`) turns the desired velocity into a forward speed and a turn
rate within the profile's limits, and the robot moves on the exact arc of those two
over the step (:func:`arc_velocity`), so always along its heading, never sideways.

Everything is element by element over the robots, so one run, a batch of runs
(B, n, 2) and a big swarm give the same numbers.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

AT_REST = 1e-3      # [m/s] below this a robot has no heading to keep


def inertia(vel: np.ndarray, desired: np.ndarray, cfg) -> np.ndarray:
    """The velocity each robot moves with this step, m/s, shaped like ``vel``.

    ``vel`` is the velocity of the last move, ``desired`` what the controller asks
    for; ``cfg.max_acceleration`` (m/s^2) and ``cfg.max_turn_rate`` (rad/s) limit the
    change over the step ``cfg.dt`` (0: no limit).
    """
    out = desired
    if cfg.max_acceleration > 0:
        change = desired - vel
        size = np.hypot(change[..., 0], change[..., 1])
        cap = cfg.max_acceleration * cfg.dt
        scale = np.divide(cap, size, out=np.ones_like(size), where=size > cap)
        out = vel + change * scale[..., None]
    if cfg.max_turn_rate > 0:
        out = _turn_limited(vel, out, cfg.max_turn_rate * cfg.dt)
    return out


def _turn_limited(vel: np.ndarray, want: np.ndarray, max_turn: float) -> np.ndarray:
    """``want`` turned back towards ``vel``'s heading where it turns by more than
    ``max_turn`` radians, at ``want``'s speed; robots at rest are left as they ask."""
    # Most steps turn well within the limit: when a cosine test finds that every robot
    # does, no angle is needed. Its threshold lies 1 % of the way from cos(max_turn)
    # to 1, far beyond rounding, so a robot it passes turns by less than max_turn.
    dot = vel[..., 0] * want[..., 0] + vel[..., 1] * want[..., 1]
    speed_before = np.hypot(vel[..., 0], vel[..., 1])
    speed = np.hypot(want[..., 0], want[..., 1])
    cos_limit = np.cos(max_turn)
    threshold = cos_limit + 0.01 * (1.0 - cos_limit)
    if max_turn < 3.0 and bool((dot >= threshold * (speed_before * speed)).all()):
        return want
    before = np.arctan2(vel[..., 1], vel[..., 0])
    after = np.arctan2(want[..., 1], want[..., 0])
    turn = np.mod(after - before + np.pi, 2.0 * np.pi) - np.pi     # in [-pi, pi)
    too_far = (np.abs(turn) > max_turn) & (speed_before >= AT_REST)
    if not too_far.any():
        return want
    heading = before + np.clip(turn, -max_turn, max_turn)
    limited = np.stack([np.cos(heading) * speed, np.sin(heading) * speed], axis=-1)
    return np.where(too_far[..., None], limited, want)


# --------------------------------------------------------------------------------------
# Differential drive (KINEMATICS = "unicycle")
# --------------------------------------------------------------------------------------
class Drive(NamedTuple):
    """A unicycle robot's own state: ``heading`` (n,) radians in [-pi, pi), the
    ``forward`` speed (n,) m/s (negative backwards) and ``turn`` rate (n,) rad/s of
    its last move. A batch
    of runs has a leading axis B on each."""

    heading: np.ndarray
    forward: np.ndarray
    turn: np.ndarray


def wrap(angle: np.ndarray) -> np.ndarray:
    """Angles in radians wrapped into [-pi, pi)."""
    return np.mod(angle + np.pi, 2.0 * np.pi) - np.pi


def unicycle_command(drive: Drive, desired: np.ndarray, cfg):
    """The forward speed (n,) m/s and turn rate (n,) rad/s with which each robot
    follows the desired velocity ``desired`` (n, 2), m/s, this step.

    A heading controller: the robot drives with the desired velocity's component
    along its heading and turns its front towards the desired direction, or, when
    that lies behind it, backs up and turns its rear there (a TurtleBot3 drives both
    ways at the same top speed; a robot that could only go forward would turn on the
    spot, and in a tight flock every robot would wait for its neighbours). The turn rate is
    ``cfg.heading_gain`` x the heading error, and no more than lets the robot stop
    turning in time under ``cfg.max_angular_acceleration`` (about sqrt(2 alpha
    |error|): a braking curve, so the heading settles without overshoot); then it is
    limited to
    ``cfg.max_turn_rate`` and to a change of ``max_angular_acceleration x dt`` from
    the last turn rate, and the forward speed to a change of ``max_acceleration x
    dt``. A limit of 0 is no limit. A heading controller rather than a point offset
    (driving a point ahead of the axle holonomically) because the controlled point
    stays the robot's centre, where the paper's robots and the LiDAR are.
    """
    dt = cfg.dt
    speed = np.hypot(desired[..., 0], desired[..., 1])
    moving = speed >= AT_REST
    bearing = np.where(moving, wrap(np.arctan2(desired[..., 1], desired[..., 0])
                                    - drive.heading), 0.0)
    # Facing away from where it should go, a robot backs up and turns its rear there.
    error = np.where(np.abs(bearing) > 0.5 * np.pi, wrap(bearing + np.pi), bearing)
    size = cfg.heading_gain * np.abs(error)
    if cfg.max_angular_acceleration > 0:
        # The fastest turn from which braking by alpha dt a step, this step's turn
        # included, stops within |error|: w = m alpha dt with alpha dt^2 m (m + 1) / 2
        # = |error| (the discrete sqrt(2 alpha |error|)).
        brake = cfg.max_angular_acceleration * dt
        size = np.minimum(size, brake * (np.sqrt(0.25 + 2.0 * np.abs(error) / (brake * dt))
                                         - 0.5))
    if cfg.max_turn_rate > 0:
        size = np.minimum(size, cfg.max_turn_rate)
    turn = np.copysign(size, error)
    if cfg.max_angular_acceleration > 0:
        step = cfg.max_angular_acceleration * dt
        turn = np.clip(turn, drive.turn - step, drive.turn + step)
    forward = speed * np.cos(bearing)              # < 0: backwards
    if cfg.max_acceleration > 0:
        step = cfg.max_acceleration * dt
        forward = np.clip(forward, drive.forward - step, drive.forward + step)
    return forward, turn


def arc_velocity(heading: np.ndarray, forward: np.ndarray, turn: np.ndarray,
                 dt: float) -> np.ndarray:
    """The displacement over ``dt`` of unicycles at ``heading`` driving at ``forward``
    m/s and turning at ``turn`` rad/s, exactly (an arc, not an Euler step), divided
    by ``dt``: (n, 2) m/s. The chord of the arc points along the heading halfway
    through the step and is ``forward x dt x sin(w dt / 2) / (w dt / 2)`` long;
    scaling ``forward`` scales it, so the safety check's halved move is the arc at
    half the speed with the same turn: still no sideways motion."""
    half = 0.5 * turn * dt
    length = forward * np.sinc(half / np.pi)        # np.sinc(x) = sin(pi x) / (pi x)
    mid = heading + half
    return np.stack([length * np.cos(mid), length * np.sin(mid)], axis=-1)


def drive_after(drive: Drive, forward: np.ndarray, turn: np.ndarray, moved: np.ndarray,
                planned: np.ndarray, dt: float) -> Drive:
    """The Drive after a step that commanded ``forward`` and ``turn`` and moved the
    robots by ``moved`` (n, 2) m/s of the ``planned`` arc velocity: the heading turns
    whatever the safety check did (a disc turning on the spot touches nothing), the
    forward speed is what the check let the robot keep (half or none of a move it
    cut)."""
    planned_size = np.hypot(planned[..., 0], planned[..., 1])
    kept = np.divide(np.hypot(moved[..., 0], moved[..., 1]), planned_size,
                     out=np.ones_like(planned_size), where=planned_size > 0)
    return Drive(wrap(drive.heading + turn * dt), forward * np.minimum(kept, 1.0), turn)


def motion_headings(vel: np.ndarray) -> np.ndarray:
    """Headings (T, n), radians in [-pi, pi], of holonomic robots from their recorded
    velocities (T, n, 2): the direction of each robot's last move, kept while it is
    at rest (0 for a robot at rest from the start)."""
    moving = np.hypot(vel[..., 0], vel[..., 1]) >= AT_REST
    angle = np.where(moving, np.arctan2(vel[..., 1], vel[..., 0]), 0.0)
    last = np.maximum.accumulate(np.where(moving, np.arange(len(vel))[:, None], 0), axis=0)
    return np.take_along_axis(angle, last, axis=0)
