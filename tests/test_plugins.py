"""Plugins: the three worked examples of docs/extending.md, run the way a user runs them.

Each example is one file under examples/plugins/ that registers a behaviour, a
navigation strategy or a controller. The tests run them through the command line
(and a small batched sweep), check that they do what they say, and check that a
broken plugin is one error line naming the file and the line.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

import config
import flocking_sim as fs

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
EXAMPLES = os.path.join(ROOT, "examples", "plugins")
BOIDS = os.path.join(EXAMPLES, "boids.py")
CENTRING = os.path.join(EXAMPLES, "centring.py")
STRAIGHT = os.path.join(EXAMPLES, "straight_to_target.py")


def cli(*args, cwd=ROOT):
    env = {**os.environ, "MPLBACKEND": "Agg"}
    return subprocess.run([sys.executable, os.path.join(ROOT, "flocking_sim.py"), *args],
                          capture_output=True, text=True, cwd=cwd, env=env, timeout=300)


def summary(*args) -> dict:
    proc = cli("--no-video", "--json", *args)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def test_boids_controller_reaches_the_target_safely():
    # From the quarter start: boids have no rule for a robot with nothing in sight.
    s = summary("--plugin", BOIDS, "--controller", "boids", "--robots", "10", "--seed", "1",
                "--scenario", os.path.join(ROOT, "experiments", "scenarios",
                                           "quarter_start.toml"))
    assert s["success"] and s["violations"] == 0
    assert s["min_separation_m"] >= 2 * config.RADIUS


def test_controller_help_lists_plugin_controllers():
    proc = cli("--plugin", BOIDS, "--controller", "help")
    assert proc.returncode == 0, proc.stderr
    names = [line.split()[0] for line in proc.stdout.splitlines()]
    assert names[0] == "paper" and names[-1] == "boids"     # built-ins, then the plugin's


def test_a_sixth_behaviour_adds_to_the_weighted_sum_with_its_own_weight():
    """Only centring weighted: robots move towards the arena's centre; weight 0: they stay."""
    base = {"robots": 4, "max_time": 5.0, "obstacles": [],    # the centre is free
            "weight_homing": 0.0, "weight_aggregation": 0.0, "weight_dispersion": 0.0,
            "weight_following": 0.0, "weight_safe_wandering": 0.0, "weight_wandering": 0.0}
    pulled = config.load_config(overrides={**base, "weight_centring": 1.0}, plugins=[CENTRING])
    still = config.load_config(overrides={**base, "weight_centring": 0.0}, plugins=[CENTRING])
    centre = np.array([5.0, 5.0])
    moved = fs.run(pulled, seed=2).trajectory["positions"]
    kept = fs.run(still, seed=2).trajectory["positions"]
    before = np.linalg.norm(moved[0] - centre, axis=1)
    after = np.linalg.norm(moved[-1] - centre, axis=1)
    assert (after < before - 0.5).all()                     # 5 s at 0.22 m/s: ~1.1 m closer
    assert np.allclose(kept[-1], kept[0], atol=0.05)        # only the initial velocity decays


def test_a_plugin_behaviour_leaves_runs_of_configs_without_it_unchanged():
    """In one process, a config that does not name the plugin runs as if it were never
    loaded (a sweep's worker may hold plugins of other configs)."""
    plain = config.load_config(overrides={"robots": 5, "max_time": 2.0})
    before = fs.run(plain, seed=3).trajectory["positions"]
    with_it = config.load_config(overrides={"robots": 5, "max_time": 2.0,
                                            "weight_centring": 1.0}, plugins=[CENTRING])
    pulled = fs.run(with_it, seed=3).trajectory["positions"]
    after = fs.run(plain, seed=3).trajectory["positions"]
    assert np.array_equal(before, after)
    assert not np.array_equal(before, pulled)


def test_a_plugin_behaviour_weight_is_a_parameter_with_checks():
    with pytest.raises(config.ConfigError, match="weight_centring: must be >= 0"):
        config.load_config(overrides={"weight_centring": -1}, plugins=[CENTRING])
    cfg = config.load_config(sets=["weight_centring=0.4"], plugins=[CENTRING])
    assert cfg.extras["weight_centring"] == 0.4


def test_a_new_strategy_by_name_and_in_a_batched_sweep(tmp_path):
    s = summary("--plugin", STRAIGHT, "--strategy", "straight", "--robots", "5",
                "--scenario", os.path.join(ROOT, "experiments", "scenarios", "corridor.toml"),
                "--max-time", "5")
    assert s["strategy"] == "straight"
    out = tmp_path / "sweep"
    proc = subprocess.run([sys.executable, os.path.join(ROOT, "experiments", "population_sweep.py"),
                           "--plugin", STRAIGHT, "--strategy", "straight", "--populations", "3",
                           "--runs", "2", "--max-time", "2", "--workers", "2", "--no-plots",
                           "--quiet", "--out", str(out)],
                          capture_output=True, text=True, cwd=tmp_path, timeout=300,
                          env={**os.environ, "MPLBACKEND": "Agg"})
    assert proc.returncode == 0, proc.stderr              # the pool's workers load the plugin
    rows = (out / "results.csv").read_text().splitlines()
    assert len(rows) == 3


def test_a_plugin_controller_in_a_sweep_over_populations_on_a_pool(tmp_path):
    """Each worker gets the config pickled and changes its population before it builds
    a world: the plugin's controller must be known there too."""
    out = tmp_path / "sweep"
    proc = subprocess.run([sys.executable, os.path.join(ROOT, "experiments", "population_sweep.py"),
                           "--plugin", BOIDS, "--controller", "boids", "--populations", "3", "4",
                           "--runs", "2", "--max-time", "2", "--workers", "2", "--no-plots",
                           "--quiet", "--out", str(out)],
                          capture_output=True, text=True, cwd=tmp_path, timeout=300,
                          env={**os.environ, "MPLBACKEND": "Agg"})
    assert proc.returncode == 0, proc.stderr
    rows = (out / "results.csv").read_text().splitlines()
    assert len(rows) == 5


def test_a_scenario_names_its_plugins_relative_to_itself(tmp_path):
    folder = tmp_path / "lab"
    folder.mkdir()
    (folder / "rules.py").write_text(open(BOIDS).read().replace('"boids"', '"lab_boids"'))
    (folder / "s.toml").write_text('plugins = ["rules.py"]\ncontroller = "lab_boids"\n'
                                   'robots = 3\n')
    cfg = config.load_config(str(folder / "s.toml"))
    assert cfg.controller == "lab_boids"
    assert cfg.plugins == (os.path.realpath(folder / "rules.py"),)


def test_a_plugin_gives_bitwise_the_same_run_alone_and_in_a_batch():
    import batch

    cfg = config.load_config(overrides={"robots": 6, "max_time": 3.0, "controller": "boids"},
                             plugins=[BOIDS])
    alone = fs.run(cfg, seed=4).trajectory["positions"]
    together = batch.run_batch(cfg, [3, 4], record=True)[1].trajectory["positions"]
    assert np.array_equal(alone, together)


@pytest.mark.parametrize("body, line, what", [
    ("import numpy as np\n\nx = 1 +\n", 3, "syntax error"),
    ("import numpy as np\n\n\nraise RuntimeError('no luck')\n", 4, "RuntimeError: no luck"),
    ("from controllers import CONTROLLERS\n\n@CONTROLLERS.register('paper', help='x')\n"
     "def paper(s, c, r):\n    return s.vel\n", 3, "registered already"),
])
def test_a_broken_plugin_is_one_error_line_naming_file_and_line(tmp_path, body, line, what):
    path = tmp_path / "broken.py"
    path.write_text(body)
    proc = cli("--plugin", str(path), "--no-video", "--max-time", "0.05", cwd=tmp_path)
    assert proc.returncode == 2
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr
    assert lines[0].startswith(f"error: {os.path.realpath(path)}:{line}: ")
    assert what in lines[0]
    assert os.listdir(tmp_path) == ["broken.py"]


def test_a_missing_plugin_is_one_error_line(tmp_path):
    proc = cli("--plugin", "nosuch.py", "--no-video", "--max-time", "0.05", cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stderr.splitlines() == [f"error: {os.path.realpath(tmp_path / 'nosuch.py')}: "
                                        f"no such plugin file"]
