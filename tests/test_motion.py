"""Inertia (motion.py): the velocity follows the desired one under an acceleration
and a turn-rate limit, element by element, and every run keeps the limits."""

import math

import numpy as np
import pytest

import config
import flocking_sim as fs
from motion import AT_REST, inertia


def _cfg(**changes):
    return config.load_config(overrides=changes)


def _heading_change(a, b):
    before = np.arctan2(a[..., 1], a[..., 0])
    after = np.arctan2(b[..., 1], b[..., 0])
    return np.abs(np.mod(after - before + np.pi, 2 * np.pi) - np.pi)


def test_limits_hold_on_random_commands():
    cfg = _cfg()
    rng = np.random.default_rng(4)
    vel = rng.normal(0, 0.15, (500, 2))
    desired = rng.normal(0, 0.15, (500, 2))
    out = inertia(vel, desired, cfg)
    change = np.hypot(*(out - vel).T)
    # The acceleration limit on the change; the turn limit then rotates at constant speed.
    assert np.all(np.hypot(*out.T) <= np.maximum(np.hypot(*vel.T), np.hypot(*desired.T))
                  + 1e-12)
    moving = np.hypot(*vel.T) >= AT_REST
    assert np.all(_heading_change(vel, out)[moving] <= cfg.max_turn_rate * cfg.dt + 1e-12)
    assert np.all(change[~moving] <= cfg.max_acceleration * cfg.dt + 1e-12)
    # A small change asked for is made exactly.
    near = vel + 1e-4
    assert np.array_equal(inertia(vel, near, cfg), near)


def test_no_limits_is_the_papers_robot():
    cfg = _cfg(max_acceleration=0, max_turn_rate=0)
    rng = np.random.default_rng(5)
    vel, desired = rng.normal(0, 0.2, (2, 50, 2))
    assert np.array_equal(inertia(vel, desired, cfg), desired)


def test_a_robot_at_rest_sets_off_in_any_direction_and_a_moving_one_turns_slowly():
    cfg = _cfg(max_acceleration=0)
    vel = np.array([[0.0, 0.0], [0.2, 0.0]])
    desired = np.array([[-0.2, 0.0], [-0.2, 0.0]])          # both asked to go back
    out = inertia(vel, desired, cfg)
    assert np.allclose(out[0], [-0.2, 0.0])
    assert math.isclose(abs(math.atan2(out[1, 1], out[1, 0])), cfg.max_turn_rate * cfg.dt,
                        rel_tol=1e-12)
    assert math.isclose(np.hypot(*out[1]), 0.2, rel_tol=1e-12)


def test_a_batch_is_its_runs_side_by_side():
    cfg = _cfg()
    rng = np.random.default_rng(6)
    vel, desired = rng.normal(0, 0.2, (2, 3, 40, 2))
    batch = inertia(vel, desired, cfg)
    for k in range(3):
        assert np.array_equal(batch[k], inertia(vel[k], desired[k], cfg))


@pytest.mark.parametrize("robots", [5, 40])
def test_every_step_of_a_run_keeps_the_turn_limit(robots):
    cfg = _cfg(robots=robots, seed=3, max_time=20.0)
    traj = fs.run(cfg, record=True).trajectory
    v = traj["velocities"][1:]                  # t = 0 holds the random initial velocity
    before, after = v[:-1], v[1:]
    moving = (np.hypot(before[..., 0], before[..., 1]) >= AT_REST) & (
        np.hypot(after[..., 0], after[..., 1]) >= AT_REST)
    assert moving.mean() > 0.5
    turn = _heading_change(before, after)[moving]
    assert turn.max() <= cfg.max_turn_rate * cfg.dt * (1 + 1e-9)
    # Speeding up is limited; slowing down may be the safety check's emergency stop.
    gain = np.hypot(after[..., 0], after[..., 1]) - np.hypot(before[..., 0], before[..., 1])
    assert gain.max() <= cfg.max_acceleration * cfg.dt * (1 + 1e-9)


def test_the_profile_sets_the_turn_rate():
    assert _cfg(robot_profile="waffle_pi").max_turn_rate == config.PROFILES["waffle_pi"][
        "max_turn_rate"] == 1.82
    assert _cfg().max_turn_rate == 2.84
