"""Differential drive (KINEMATICS = "unicycle", motion.py): robots drive along their
heading on exact arcs, within the turn-rate and acceleration limits, and the default
task still completes; runs repeat, alone and in a batch."""

import math

import numpy as np
import pytest

import config
import flocking_sim as fs
from batch import run_batch
from motion import Drive, arc_velocity, unicycle_command, wrap


def _cfg(**changes):
    return config.load_config(overrides={"kinematics": "unicycle", **changes})


def _states(cfg, seed, steps):
    """The states of the first ``steps`` steps of one run."""
    runner = fs.Runner(cfg, seed=seed, record=False)
    states = [runner.state]
    for _ in range(steps):
        states.append(runner.advance(1))
    return states


def test_arcs_are_exact_on_a_circle():
    # A constant forward speed and turn rate trace a circle of radius v / w; steps of
    # exact arcs land on it whatever the step length.
    v, w, dt = 0.2, 1.3, 0.01
    pos, heading = np.zeros(2), 0.0
    for k in range(1, 501):
        pos = pos + arc_velocity(np.array(heading), np.array(v), np.array(w), dt) * dt
        heading += w * dt
    t = 500 * dt
    radius = v / w
    assert np.allclose(pos, [radius * math.sin(w * t), radius * (1 - math.cos(w * t))],
                       rtol=0, atol=1e-12)
    # Straight ahead without turning.
    step = arc_velocity(np.array([0.5]), np.array([0.2]), np.array([0.0]), dt)
    assert np.allclose(step, [[0.2 * math.cos(0.5), 0.2 * math.sin(0.5)]], atol=1e-15)


def test_the_heading_settles_without_overshoot():
    # A robot at rest asked to drive at right angles turns on the spot first, then
    # sets off; its heading error falls steadily, and past the target by at most one
    # step's braking, alpha dt^2 (the braking curve is exact only at whole steps).
    cfg = _cfg()
    drive = Drive(np.array([0.0]), np.array([0.0]), np.array([0.0]))
    desired = np.array([[0.0, 0.22]])
    errors, forwards = [], []
    for _ in range(300):
        forward, turn = unicycle_command(drive, desired, cfg)
        drive = Drive(wrap(drive.heading + turn * cfg.dt), forward, turn)
        errors.append(float(math.pi / 2 - drive.heading[0]))
        forwards.append(float(forward[0]))
    errors = np.array(errors)
    slack = cfg.max_angular_acceleration * cfg.dt ** 2
    settled = int(np.argmax(np.abs(errors) < slack))
    assert settled > 0
    assert np.all(np.diff(errors[:settled + 1]) < 0)      # steadily closer
    assert np.all(np.abs(errors[settled:]) < slack)       # and there it stays
    assert abs(errors[-1]) < 1e-6
    assert forwards[0] < 1e-15                            # facing 90 degrees off: no drive
    assert forwards[-1] > 0.2


def test_commands_keep_the_limits_on_random_states():
    cfg = _cfg()
    rng = np.random.default_rng(3)
    n = 2000
    drive = Drive(rng.uniform(-math.pi, math.pi, n), rng.uniform(0, 0.22, n),
                  rng.uniform(-2.84, 2.84, n))
    desired = rng.normal(0, 0.15, (n, 2))
    forward, turn = unicycle_command(drive, desired, cfg)
    assert np.all(np.abs(turn) <= cfg.max_turn_rate * (1 + 1e-12))
    assert np.all(np.abs(turn - drive.turn) <= cfg.max_angular_acceleration * cfg.dt + 1e-12)
    assert np.all(np.abs(forward - drive.forward) <= cfg.max_acceleration * cfg.dt + 1e-12)
    assert np.all(np.abs(forward) <= np.maximum(np.hypot(*desired.T), np.abs(drive.forward))
                  + 1e-12)
    # Without the acceleration limit: a robot asked to go where its rear points backs
    # up, one asked ahead drives on.
    facing = np.cos(np.arctan2(desired[:, 1], desired[:, 0]) - drive.heading)
    forward, _ = unicycle_command(drive, desired, _cfg(max_acceleration=0))
    assert np.all(forward[facing < -0.5] < 0)
    assert np.all(forward[facing > 0.5] > 0)


@pytest.mark.parametrize("profile", ["burger", "waffle_pi"])
def test_a_run_moves_along_its_heading_within_the_limits(profile):
    cfg = _cfg(robots=20, robot_profile=profile)
    assert cfg.max_turn_rate == config.PROFILES[profile]["max_turn_rate"]
    states = _states(cfg, seed=4, steps=1500)
    dt = cfg.dt
    cut_steps = 0
    for before, after in zip(states, states[1:]):
        move = after.pos - before.pos
        turned = wrap(after.drive.heading - before.drive.heading)
        mid = before.drive.heading + 0.5 * turned
        along = move[:, 0] * np.cos(mid) + move[:, 1] * np.sin(mid)
        sideways = -move[:, 0] * np.sin(mid) + move[:, 1] * np.cos(mid)
        assert np.all(np.abs(sideways) <= 1e-12)                   # never sideways
        # forwards or backwards as the drive says
        assert np.all(along * np.sign(after.drive.forward) >= -1e-15)
        assert np.all(np.abs(turned) <= cfg.max_turn_rate * dt * (1 + 1e-9))
        assert np.all(np.abs(after.drive.turn - before.drive.turn)
                      <= cfg.max_angular_acceleration * dt + 1e-12)
        assert np.all(np.abs(along) / dt <= cfg.max_speed * (1 + 1e-9))
        speeding_up = np.abs(after.drive.forward) - np.abs(before.drive.forward)
        assert np.all(speeding_up <= cfg.max_acceleration * dt + 1e-12)
        # Only the safety check stops a robot faster than the limit: it halves or
        # cancels a move that would touch a robot, a wall or an obstacle.
        braked = speeding_up < -cfg.max_acceleration * dt - 1e-12
        cut_steps += bool(braked.any())
        assert after.min_separation >= 2 * cfg.radius
        assert after.min_clearance >= 0
    assert cut_steps < 0.2 * len(states)


def test_headings_are_recorded_and_drawn_from_the_trajectory():
    cfg = _cfg(robots=6, max_time=3.0)
    result = fs.run(cfg, seed=2, record=True, record_every=10)
    headings = result.trajectory["headings"]
    assert headings.shape == result.trajectory["positions"].shape[:2]
    assert np.all(np.abs(headings) <= math.pi)
    # Holonomic runs record the direction of the last move.
    cfg = config.load_config(overrides={"robots": 6, "max_time": 3.0})
    traj = fs.run(cfg, seed=2, record=True).trajectory
    vel = traj["velocities"]
    moving = np.hypot(vel[..., 0], vel[..., 1]) > 1e-2
    assert np.allclose(traj["headings"][moving],
                       np.arctan2(vel[..., 1], vel[..., 0])[moving], atol=1e-12)


def test_runs_repeat_alone_and_in_a_batch():
    cfg = _cfg(robots=10, max_time=8.0)
    seeds = [5, 6, 7]
    batch = run_batch(cfg, seeds, record=True)
    for seed, together in zip(seeds, batch):
        alone = fs.run(cfg, seed=seed, record=True)
        again = fs.run(cfg, seed=seed, record=True)
        for key in ("positions", "headings"):
            assert np.array_equal(alone.trajectory[key], again.trajectory[key])
            assert np.array_equal(alone.trajectory[key], together.trajectory[key])


# Seeds with short runs keep the suite quick; docs/realism/REPORT.md has 20 runs at
# each of 5, 20, 50 and 100 robots.
@pytest.mark.parametrize("robots, seed", [(5, 1), (30, 1), (100, 3)])
def test_the_default_task_completes_with_unicycle_robots(robots, seed):
    summary = fs.run(_cfg(robots=robots), seed=seed, record=False).summary
    assert summary["success"], summary
    assert summary["violations"] == 0
    assert summary["min_separation_m"] >= 2 * config.RADIUS


@pytest.mark.parametrize("name, value", [("kinematics", "tank"), ("heading_gain", 0),
                                         ("max_angular_acceleration", -1)])
def test_bad_values_are_errors(name, value):
    with pytest.raises(config.ConfigError, match=name):
        config.load_config(overrides={name: value})


def test_the_metrics_take_a_unicycles_own_turn_rate():
    # A unicycle that backs up reverses its velocity in one step without turning: its
    # turn rate is the drive's, always within the profile's limit.
    import metrics

    cfg = _cfg(robots=20, max_time=30.0)
    recorder = metrics.MetricsRecorder(cfg, every=5)
    fs.run(cfg, seed=3, record=False, on_step=recorder)
    rows = recorder.rows
    assert len(rows) > 100
    assert all(r["turning_within_limit"] == 1.0 for r in rows)
    assert max(r["median_turn_rate_radps"] for r in rows) <= cfg.max_turn_rate
    assert recorder.summary()["transit_turning_within_limit"] == 1.0


def test_the_sweep_varies_the_kinematics(tmp_path):
    from experiments import sweep_analysis, sweep_lib

    base = config.load_config(overrides={"max_time": 5.0})
    vary = [sweep_lib.parse_vary("kinematics=holonomic,unicycle", base)]
    sweep_lib.execute(sweep_lib.make_plan(base, [4], 2, vary), tmp_path / "s", quiet=True)
    rows = sweep_analysis.load(tmp_path / "s")[2]
    by_model = {}
    for r in rows:
        by_model.setdefault(r["kinematics"], []).append(r)
    assert sorted(by_model) == ["holonomic", "unicycle"]
    holonomic, unicycle = ([(r["seed"], r["transit_order"]) for r in sorted(
        by_model[k], key=lambda r: r["run"])] for k in ("holonomic", "unicycle"))
    assert [s for s, _ in holonomic] == [s for s, _ in unicycle]      # the same seeds
    assert [o for _, o in holonomic] != [o for _, o in unicycle]      # other robots
