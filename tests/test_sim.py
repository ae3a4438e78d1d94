"""The simulation: determinism, the safety invariant at every step, task completion, files."""

import json
import math
import os
import subprocess
import sys
import tempfile

import numpy as np
import pytest
from scipy.spatial.distance import pdist

import config
import flocking_sim as fs
from obstacles import ObstacleSet, wall_clearance

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
QUARTER = [0.4, 4.4, 6.4, 9.6]      # experiments/scenarios/quarter_start.toml's start region


def assert_safe_everywhere(traj, cfg):
    """Recompute the safety invariant independently at every recorded step."""
    positions, velocities = traj["positions"], traj["velocities"]
    obstacles = ObstacleSet.from_vertices(cfg.obstacles)
    r = cfg.radius
    steps, robots = positions.shape[:2]
    if robots > 1:
        separation = np.array([pdist(pos).min() for pos in positions])
        assert separation.min() >= 2 * r, (
            f"robots overlap at step {np.argmax(separation < 2 * r)}")
    # Walls and obstacles: every recorded position at once, a few thousand steps a call.
    chunk = max(1, 100_000 // robots)
    for k in range(0, steps, chunk):
        pos = positions[k:k + chunk].reshape(-1, 2)
        wall = wall_clearance(pos, cfg.arena).reshape(-1, robots).min(axis=1)
        assert wall.min() >= r, f"robot in a wall at step {k + np.argmax(wall < r)}"
        if len(obstacles):
            # Signed distance (negative inside), so a robot inside an obstacle fails too.
            inside = obstacles.clearance(pos).reshape(-1, robots).min(axis=1)
            assert inside.min() >= r, (
                f"robot in an obstacle at step {k + np.argmax(inside < r)}")
    speeds = np.linalg.norm(velocities, axis=2)
    assert speeds.max() <= cfg.max_speed * (1 + 1e-9)
    assert np.all(np.isfinite(positions)) and np.all(np.isfinite(velocities))


# (robots, seed); experiments/statistical_checks.py runs both tests on more of them.
QUARTER_RUNS = [(5, 11), (30, 0)]
RANDOM_RUNS = [(5, 4), (30, 1), (100, 2)]


@pytest.mark.parametrize("robots, seed", QUARTER_RUNS)
def test_default_scenario_reaches_target_safely_at_every_step(robots, seed, quarter_start_run):
    # From the quarter start (quarter_start.toml), the flock follows the clockwise route.
    check_quarter_start_run(*quarter_start_run(robots, seed))


def check_quarter_start_run(cfg, result):
    """Arrival, safety at every step and the clockwise route; returns the summary."""
    assert cfg.start_region == tuple(QUARTER)
    robots = cfg.robots
    s = result.summary
    assert s["success"], s
    assert s["violations"] == 0
    assert 0 < s["time_to_target_s"] < cfg.max_time
    traj = result.trajectory
    assert traj["positions"].shape == (s["steps"] + 1, robots, 2)
    assert_safe_everywhere(traj, cfg)
    # Task completion means the flock centroid is within the final distance.
    final_centroid = traj["positions"][-1].mean(axis=0)
    assert np.linalg.norm(final_centroid - np.array(cfg.target)) <= cfg.target_tolerance
    # It travelled clockwise: along the top first, then down the right side.
    # It went clockwise: the centroid crossed the middle of the arena (x = 5.5) in the
    # top corridor, and came down past y = 4.5 on the right-hand side, in that order.
    centroid = traj["positions"].mean(axis=1)
    across = np.argmax(centroid[:, 0] > 5.5)
    down = np.argmax(centroid[:, 1] < 4.5)
    assert centroid[across, 0] > 5.5 and centroid[across, 1] > 6.5, centroid[across]
    assert centroid[down, 1] < 4.5 and centroid[down, 0] > 6.0, centroid[down]
    assert across < down
    return s


@pytest.mark.parametrize("robots, seed", RANDOM_RUNS)
def test_random_starts_in_e_reach_the_target_safely(robots, seed):
    """The default: robots start anywhere in the free space, gather and arrive."""
    check_random_start_run(robots, seed)


def check_random_start_run(robots, seed):
    """Arrival and safety at every step from the default start; returns the summary."""
    cfg = config.load_config(overrides={"robots": robots})
    result = fs.run(cfg, seed=seed)
    s = result.summary
    assert s["success"] and s["violations"] == 0, s
    assert_safe_everywhere(result.trajectory, cfg)
    start = result.trajectory["positions"][0]
    # They started spread over the arena, not in one corner.
    assert np.ptp(start[:, 0]) > 5.0 or robots < 10
    return s


def test_same_seed_same_trajectory_bitwise():
    cfg = config.load_config(overrides={"robots": 12, "max_time": 8.0, "speed_mode": "random"})
    a = fs.run(cfg, seed=42).trajectory
    b = fs.run(cfg, seed=42).trajectory
    for key in ("t", "positions", "velocities"):
        assert np.array_equal(a[key], b[key]), key
    c = fs.run(cfg, seed=43).trajectory
    assert not np.array_equal(a["positions"], c["positions"])


def test_safety_holds_when_behaviours_drive_robots_into_each_other_and_walls():
    # Only homing, at full weight: everyone rushes to one point next to a wall and an
    # obstacle corner, so only the safety check keeps the bodies apart. Every robot has
    # stopped by 7.5 s; a longer run repeats that state.
    cfg = config.load_config(overrides={
        "robots": 25, "max_time": 10.0, "target": [5.75, 0.3], "route": [],
        "weight_safe_wandering": 0, "weight_following": 0, "weight_aggregation": 0,
        "weight_dispersion": 0, "weight_homing": 5, "strategy": "waypoints",
        "start_region": [3.0, 8.0, 0.2, 1.6], "obstacles": [[5.9, 0.6, 1.0, 1.0]],
        "completion": "all", "target_region_radius": 0.01})
    result = fs.run(cfg, seed=1)
    assert not result.summary["success"]      # they cannot all stand on one point
    assert result.summary["violations"] == 0
    assert_safe_everywhere(result.trajectory, cfg)
    # They did pack tightly: the check stopped them at contact, not far off, and came
    # to rest there.
    assert result.summary["min_separation_m"] < 2 * cfg.radius + 0.01
    positions = result.trajectory["positions"]
    assert np.array_equal(positions[-100], positions[-1])


def test_lone_robot_and_zero_weights_are_handled():
    cfg = config.load_config(overrides={"robots": 1, "max_time": 5.0})
    s = fs.run(cfg, seed=0).summary
    assert s["violations"] == 0 and math.isinf(s["min_separation_m"])
    still = config.load_config(overrides={
        "robots": 6, "max_time": 2.0, "weight_safe_wandering": 0, "weight_following": 0,
        "weight_aggregation": 0, "weight_dispersion": 0, "weight_homing": 0,
        "weight_wandering": 0})
    traj = fs.run(still, seed=0).trajectory
    # Nothing asks them to move: they brake (inertia) and, once stopped, nobody moves.
    stopped = int(np.ceil(still.max_speed / still.max_acceleration / still.dt)) + 1
    assert np.array_equal(traj["positions"][stopped], traj["positions"][-1])
    assert not np.array_equal(traj["positions"][1], traj["positions"][stopped])
    paper = fs.run(still.replace(max_acceleration=0.0, max_turn_rate=0.0), seed=0).trajectory
    assert np.array_equal(paper["positions"][1], paper["positions"][-1])   # at once


def test_robots_that_do_not_fit_are_an_error():
    cfg = config.load_config(overrides={"robots": 200, "start_region": [0.5, 1.5, 8.5, 9.5]})
    with pytest.raises(fs.SimulationError, match="could only place .* of 200 robots"):
        fs.run(cfg)


def test_initial_positions_are_free_and_inside_the_start_region():
    cfg = config.load_config(overrides={"robots": 100})
    world = fs.make_world(cfg)
    state = fs.init_state(cfg, world, np.random.default_rng(0))
    x0, x1, y0, y1 = cfg.start_region
    assert np.all((state.pos[:, 0] >= x0) & (state.pos[:, 0] <= x1))
    assert np.all((state.pos[:, 1] >= y0) & (state.pos[:, 1] <= y1))
    assert pdist(state.pos).min() >= 2 * cfg.radius
    assert np.all(np.linalg.norm(state.vel, axis=1) <= state.speeds)


def test_arrival_rules():
    cfg = config.load_config(overrides={"target_region_radius": 1.0, "completion_fraction": 0.5})
    target = np.array(cfg.target)
    pos = target + np.array([[0.2, 0.0], [-0.2, 0.0], [0.0, 0.8], [0.0, -3.0]])
    flags = fs.arrival_flags(pos, cfg, target)
    # centroid is (0, -0.55) from the target: just outside 0.5 m
    assert flags == {"centroid": False, "first": True, "fraction": True, "all": False}
    flags = fs.arrival_flags(pos[:3], cfg, target)
    assert flags == {"centroid": True, "first": True, "fraction": True, "all": True}


def test_selectable_completion_rule_ends_the_run_and_all_times_are_recorded():
    cfg = config.load_config(overrides={"robots": 10, "completion": "first"})
    s = fs.run(cfg, seed=2, record=False).summary
    assert s["success"] and s["time_to_target_s"] == s["first_arrival_s"]
    assert math.isnan(s["centroid_arrival_s"]) or s["centroid_arrival_s"] >= s["first_arrival_s"]


def test_reactive_robot_senses_only_landmarks_in_range():
    cfg = config.default_config()
    world = fs.make_world(cfg)
    strategy = world.strategy
    far = np.array([[9.5, 9.5], [2.7, 8.1], [0.5, 0.5]])
    start = strategy.init(far)
    attractor, nav = strategy.attractors(far, start)
    assert start.tolist() == [0, 0, 0]             # the caller's state is not changed
    assert np.isnan(attractor[2]).all()            # nothing within 3.5 m
    # The second robot stands at the first landmark and senses the next one: it moves on.
    assert nav[1] == 1 and np.allclose(attractor[1], cfg.route[1])
    # The first one senses neither landmark 0 nor 1: it takes up the route at the
    # first later landmark it senses, (7.9, 8.4), 1.9 m away (landmark 3 is 2.6 m away).
    points = strategy.points
    assert np.linalg.norm(far[0] - points[:2], axis=1).min() > cfg.sensing_range
    assert nav[0] == 2 and attractor[0].tolist() == [7.9, 8.4]
    # A robot at index 0 next to the target senses the last landmark and the target;
    # it takes the landmark (the first), then moves on to the target it is past.
    near = np.array([[7.6, 3.2]])
    attractor, nav = strategy.attractors(near, strategy.init(near))
    assert nav[0] == len(points) - 2 and attractor[0].tolist() == list(points[-2])
    attractor, nav = strategy.attractors(near, nav)
    assert nav[0] == len(points) - 1 and attractor[0].tolist() == list(points[-1])


def test_trajectory_file_round_trip(tmp_path):
    cfg = config.load_config(overrides={"robots": 4, "max_time": 1.0})
    result = fs.run(cfg, seed=3, record_every=10)
    path = tmp_path / "run.npz"
    fs.save_trajectory(path, result.trajectory)
    with np.load(path, allow_pickle=False) as data:
        assert data["positions"].shape == (11, 4, 2)
        assert data["velocities"].shape == (11, 4, 2)
        assert data["t"][-1] == pytest.approx(1.0)
        assert data["bounds"].tolist() == [0.0, 10.0, 0.0, 10.0]
        assert data["obstacle_sizes"].tolist() == [4, 4, 4]
        assert data["obstacle_vertices"].shape == (12, 2)
        assert float(data["radius"]) == cfg.radius
        assert int(data["seed"]) == 3
    assert fs.load_trajectory(str(path))["positions"].shape == (11, 4, 2)
    assert not [p for p in os.listdir(tmp_path) if "partial" in p]


def run_cli(*args, cwd=None):
    return subprocess.run([sys.executable, os.path.join(ROOT, "flocking_sim.py"), *args],
                          capture_output=True, text=True, cwd=cwd, timeout=300)


def test_cli_json_summary_and_trajectory(tmp_path):
    out = tmp_path / "run.npz"
    proc = run_cli("--no-video", "--json", "--robots", "6", "--seed", "4", "--max-time", "3",
                   "--save-trajectory", str(out), "--record-every", "5")
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.strip().splitlines()
    assert len(lines) == 1
    summary = json.loads(lines[0])
    for key in ("robots", "seed", "strategy", "success", "time_to_target_s", "sim_time_s",
                "steps", "min_separation_m", "min_clearance_m", "violations", "wall_s"):
        assert key in summary
    assert summary["robots"] == 6 and summary["seed"] == 4 and summary["steps"] == 300
    assert summary["success"] is False and summary["time_to_target_s"] is None
    assert summary["violations"] == 0
    assert fs.load_trajectory(str(out))["positions"].shape == (61, 6, 2)


def test_cli_scenario_file_and_set(tmp_path):
    scenario = tmp_path / "s.toml"
    scenario.write_text("robots = 7\nmax_time = 2.0\n")
    proc = run_cli("--no-video", "--json", "--scenario", str(scenario), "--set", "seed=9",
                   "--set", "strategy=waypoints")
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert (summary["robots"], summary["seed"], summary["strategy"]) == (7, 9, "waypoints")


@pytest.mark.parametrize("args, message", [
    (["--set", "robots=abc"], "robots: expected an integer"),
    (["--robots", "0"], "robots: must be > 0"),
    (["--set", "nonsense=1"], "unknown config name 'nonsense'"),
    (["--strategy", "teleport"], "unknown strategy 'teleport'"),
    (["--robots", "ten"], "argument --robots"),
    (["--save-trajectory", "out.txt"], "must end in .npz"),
    (["--save-trajectory", "/nonexistent/dir/run.npz"], "does not exist"),
    (["--scenario", "/nonexistent.toml"], "cannot read scenario file"),
])
def test_cli_bad_input_is_one_line_exit_2(tmp_path, monkeypatch, capsys, args, message):
    # In this process (fs.main is the whole command line); tests/test_errors.py runs
    # each of these inputs as a real command too.
    monkeypatch.chdir(tmp_path)
    code = fs.main(["--no-video", "--max-time", "0.5", *args])
    out, err = capsys.readouterr()
    assert code == 2 and out == ""
    err = err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: "), err
    assert message in err[0]
    assert "Traceback" not in "\n".join(err)
    assert os.listdir(tmp_path) == []


def test_console_script_is_installed_and_runs():
    script = os.path.join(os.path.dirname(sys.executable), "flocking-sim")
    if not os.path.exists(script):
        pytest.skip("package not installed with pip install -e . in this environment")
    proc = subprocess.run([script, "--no-video", "--json", "--robots", "3", "--max-time", "1"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["robots"] == 3


def test_moving_obstacles_move_and_never_overlap_robots_or_each_other():
    from obstacles import polygons_touch, split_vertices

    # 25 s: five jumps, a bounce at 13.5 s and robots passing within a radius of an
    # obstacle at 20-25 s.
    cfg = config.load_config(overrides={
        "robots": 20, "max_time": 25.0,
        "moving_obstacles": [{"index": 0, "rule": "bounce", "velocity": [0.15, -0.1]},
                             {"index": 2, "rule": "jump", "period": 5.0}]})
    result = fs.run(cfg, seed=2)
    traj = result.trajectory
    assert result.summary["violations"] == 0
    frames = traj["obstacle_vertices_t"]
    assert frames.shape == (len(traj["t"]), len(traj["obstacle_vertices"]), 2)
    sizes = traj["obstacle_sizes"]
    first, last = split_vertices(frames[0], sizes), split_vertices(frames[-1], sizes)
    assert not np.allclose(first[0], last[0])            # the bouncing one moved
    assert not np.allclose(first[2], last[2])            # the jumping one jumped
    np.testing.assert_array_equal(first[1], last[1])     # the static one did not
    # Jumps happen only at multiples of the period.
    moved = np.any(np.diff(frames[:, 8:12], axis=0) != 0, axis=(1, 2))
    assert set(np.flatnonzero(moved) + 1) <= {k for k in range(len(frames)) if k % 500 == 0}
    for k in range(0, len(frames), 5):
        polys = split_vertices(frames[k], sizes)
        obstacles = ObstacleSet.from_vertices(polys)
        assert obstacles.clearance(traj["positions"][k]).min() >= cfg.radius, k
        assert not polygons_touch(polys[0], polys[1]) and not polygons_touch(polys[0], polys[2])
        assert not polygons_touch(polys[1], polys[2])


@pytest.mark.parametrize("moving, message", [
    ([{"index": 7, "rule": "jump", "period": 3}], r"moving_obstacles\[0\]: index: no obstacle 7"),
    ([{"index": 0, "rule": "spin"}], r"moving_obstacles\[0\]: rule: expected one of"),
    ([{"index": 0, "rule": "jump", "period": 0}], r"moving_obstacles\[0\]: period"),
    ([{"index": 0, "rule": "bounce"}], r"moving_obstacles\[0\]: velocity"),
    ([{"index": 0, "rule": "bounce", "velocity": [1, 0], "colour": "red"}], "unknown key"),
])
def test_moving_obstacle_config_errors(moving, message):
    with pytest.raises(config.ConfigError, match=message):
        config.load_config(overrides={"moving_obstacles": moving})


def test_allocator_tuning_is_opt_in_and_changes_no_result():
    """Importing the simulator leaves the allocator alone; FLOCKING_MALLOC=tuned makes
    the command line tune it (glibc mallopt); the same run gives the same bits."""
    code = ("import hashlib, sys, flocking_sim as fs, config, resources; "
            "tuned_on_import = resources.allocator_tuned(); "
            "code = fs.main(['--no-video', '--quiet', '--save-trajectory', sys.argv[1], "
            "'--robots', '40', '--max-time', '3']); "
            "import numpy as np; r = np.load(sys.argv[1]); "
            "print(tuned_on_import, resources.allocator_tuned(), code, "
            "hashlib.sha1(r['positions'].tobytes()).hexdigest())")
    outputs = {}
    with tempfile.TemporaryDirectory() as tmp:
        for mode in ("", "tuned"):
            env = {**os.environ, "FLOCKING_MALLOC": mode, "PYTHONPATH": ROOT}
            proc = subprocess.run([sys.executable, "-c", code, os.path.join(tmp, f"r{mode}.npz")],
                                  capture_output=True, text=True, env=env, cwd=ROOT,
                                  timeout=120)
            assert proc.returncode == 0, proc.stderr
            outputs[mode] = proc.stdout.split()
    assert outputs[""][:3] == ["False", "False", "0"]
    assert outputs["tuned"][0] == "False"                   # not on import
    if sys.platform.startswith("linux") and os.path.exists("/lib/x86_64-linux-gnu/libc.so.6"):
        assert outputs["tuned"][1] == "True"
    assert outputs[""][3] == outputs["tuned"][3]


def test_back_off_halves_then_cancels_and_ends():
    bad = np.array([True, False, True])
    scale = fs.back_off(None, bad)
    assert scale.tolist() == [0.5, 1.0, 0.5]
    scale = fs.back_off(scale, np.array([True, False, False]))
    assert scale.tolist() == [0.0, 1.0, 0.5]
    # A cancelled robot counts as safe: nothing left to shorten ends the loop.
    assert fs.back_off(scale, np.array([True, False, False])) is None
    assert fs.back_off(None, np.zeros(3, dtype=bool)) is None


def test_warnings_on_the_command_line_are_one_line(tmp_path):
    """A warning raised during a run (here by a plugin controller) prints as one
    ``warning:`` line, with no source path or code line."""
    plugin = tmp_path / "warns.py"
    plugin.write_text(
        "import warnings\n"
        "from controllers import CONTROLLERS\n"
        "from navigation import StallWarning\n\n"
        "@CONTROLLERS.register('warns', help='warns, then stays put')\n"
        "def warns(sensed, cfg, rng):\n"
        "    warnings.warn('potential_field: robots keep stalling', StallWarning)\n"
        "    return 0.0 * sensed.vel\n")
    proc = subprocess.run([sys.executable, os.path.join(ROOT, "flocking_sim.py"), "--no-video",
                           "--quiet", "--json", "--plugin", str(plugin), "--controller", "warns",
                           "--robots", "3", "--max-time", "0.05"],
                          capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == "warning: potential_field: robots keep stalling\n"
