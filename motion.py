"""How a robot's velocity follows what its controller asks for: inertia.

A real robot cannot change its velocity at once. Each step, the velocity a robot
moves with goes from its last velocity towards the desired one by at most
``max_acceleration * dt`` (m/s), and its heading (the direction of motion) turns by
at most ``max_turn_rate * dt`` (rad), keeping its speed. A robot slower than
:data:`AT_REST` has no heading to keep and may start off in any direction (the
holonomic disc of the paper; issue 17's unicycle turns in place instead).

A limit of 0 switches it off: ``max_acceleration = 0`` and ``max_turn_rate = 0`` give
the paper's robots, whose velocity is the desired one at every step.

Everything is element by element over the last axis (x, y), so one run, a batch of
runs (B, n, 2) and a big swarm give the same numbers.
"""

from __future__ import annotations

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
