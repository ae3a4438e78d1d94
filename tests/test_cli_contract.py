"""The command line's contract beyond bad values: stdout that cannot be written,
contradictory options, ``--help``, runs too big for the machine, a lone robot's
summary; and moving obstacles that stop short of robots."""

from __future__ import annotations

import json
import os
import shlex
import subprocess
import sys

import pytest

import config
import flocking_sim as fs
import resources
from obstacles import ObstacleSet

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
QUICK = ["--no-video", "--max-time", "0.05", "--robots", "3"]


def cli_env(**extra) -> dict:
    env = dict(os.environ, MPLBACKEND="Agg", OPENBLAS_NUM_THREADS="1",
               PYTHONPATH=os.pathsep.join(p for p in (os.environ.get("PYTHONPATH"), ROOT) if p))
    env.pop("PYTHONUNBUFFERED", None)
    env.update(extra)
    return env


def run_cli(args, stdout=subprocess.PIPE, cwd=None, env=None, **kwargs):
    return subprocess.run([sys.executable, "-m", "flocking_sim", *args], stdout=stdout,
                          stderr=subprocess.PIPE, text=True, cwd=cwd, timeout=120,
                          env=env or cli_env(), **kwargs)


def assert_one_error(code: int, stderr: str, *expect) -> str:
    lines = stderr.splitlines()
    assert code == 2, stderr
    assert "Traceback" not in stderr, stderr
    assert len(lines) == 1 and lines[0].startswith("error: "), stderr
    for want in expect:
        assert want in lines[0], lines[0]
    return lines[0]


# --------------------------------------------------------------------------------------
# stdout that cannot be written
# --------------------------------------------------------------------------------------
SUMMARIES = [QUICK + ["--json"], QUICK, ["--strategy", "help"]]


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full")
@pytest.mark.parametrize("unbuffered", ["", "1"])
@pytest.mark.parametrize("args", SUMMARIES, ids=["json", "human", "strategy-help"])
def test_a_full_stdout_is_one_error_line(args, unbuffered, tmp_path):
    with open("/dev/full", "w") as full:
        proc = run_cli(args, stdout=full, cwd=tmp_path,
                       env=cli_env(**({"PYTHONUNBUFFERED": "1"} if unbuffered else {})))
    assert_one_error(proc.returncode, proc.stderr, "stdout", "No space left on device")
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("unbuffered", ["", "1"])
@pytest.mark.parametrize("args", SUMMARIES + [["--help"]],
                         ids=["json", "human", "strategy-help", "help"])
def test_a_closed_pipe_is_a_quiet_exit(args, unbuffered, tmp_path):
    read, write = os.pipe()
    os.close(read)                      # the reader is gone before anything is written
    try:
        proc = run_cli(args, stdout=write, cwd=tmp_path,
                       env=cli_env(**({"PYTHONUNBUFFERED": "1"} if unbuffered else {})))
    finally:
        os.close(write)
    assert proc.stderr == ""
    # 141 = 128 + SIGPIPE, as a Unix tool killed by the signal; argparse itself
    # ignores a failed write of --help, which then exits 0.
    assert proc.returncode == 141 or (args == ["--help"] and proc.returncode == 0)


# --------------------------------------------------------------------------------------
# Contradictory options, refused before anything runs
# --------------------------------------------------------------------------------------
CONTRADICTIONS = [
    (QUICK + ["--output", "v.gif"], ("--output v.gif", "--no-video")),
    (QUICK + ["--speed", "12"], ("--speed 12", "--no-video")),
    (QUICK + ["--fps", "30", "--snapshot", "s.png"], ("--fps 30", "--no-video")),
    (QUICK + ["--quiet"], ("--quiet", "nothing to show or write")),
    (QUICK + ["--record-every", "5"], ("--record-every 5", "--save-trajectory")),
    (["--max-time", "0.05", "--robots", "3", "--output", "v.gif", "--record-every", "5"],
     ("--record-every 5", "--save-trajectory")),
    (QUICK + ["--snapshot-at", "3"], ("--snapshot-at", "--snapshot")),
    (["--replay", "r.npz", "--no-video"], ("--replay", "nothing to do")),
    (["--replay", "r.npz", "--snapshot", "s.png", "--robots", "3"], ("--replay", "--robots")),
    (QUICK + ["--scaled", "--set", "arena=[0, 5, 0, 5]"], ("--set arena", "--scaled")),
]


@pytest.mark.parametrize("args,expect", CONTRADICTIONS, ids=[" ".join(c[1]) for c in CONTRADICTIONS])
def test_contradictory_options_are_one_error(args, expect, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    code = fs.main(args)
    err = capsys.readouterr().err
    assert_one_error(code, err, *expect)
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("args", [
    QUICK + ["--quiet", "--json"],
    QUICK + ["--snapshot", "s.png", "--record-every", "2"],
    QUICK + ["--save-trajectory", "r.npz", "--record-every", "2", "--quiet"],
], ids=["quiet-json", "snapshot-record-every", "trajectory-record-every"])
def test_combinations_that_make_something_are_accepted(args, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert fs.main(args) == 0, capsys.readouterr().err


# --------------------------------------------------------------------------------------
# --help
# --------------------------------------------------------------------------------------
def help_text(capsys) -> str:
    assert fs.main(["--help"]) == 0
    return capsys.readouterr().out


def test_help_shows_defaults_strategies_and_examples(capsys):
    import render
    from navigation import strategy_names

    text = help_text(capsys)
    flat = " ".join(text.split())
    for shown in (f"ROBOTS = {config.ROBOTS}", f"SEED = {config.SEED}",
                  f"MAX_TIME = {config.MAX_TIME:g} s", f"STRATEGY = {config.STRATEGY}",
                  f"RECORD_EVERY = {config.RECORD_EVERY}", "default: flocking.mp4",
                  f"simulated seconds per video second (default: {render.DEFAULT_SPEED:g})",
                  f"video frames per second (default: {render.DEFAULT_FPS})"):
        assert shown in flat, shown
    assert ", ".join(strategy_names()) in flat
    assert "examples" in text


def test_help_examples_are_valid_commands(capsys):
    examples = help_text(capsys).split("examples", 1)[1].splitlines()[1:]
    commands = [shlex.split(line, comments=True) for line in examples if line.strip()]
    assert len(commands) >= 3
    for argv in commands:
        assert argv[0] == "flocking-sim"
        args = fs.build_parser().parse_args(argv[1:])
        fs.check_options(args)
        if args.scenario:
            assert os.path.exists(os.path.join(ROOT, args.scenario)), args.scenario


# --------------------------------------------------------------------------------------
# Runs that cannot fit
# --------------------------------------------------------------------------------------
def test_a_run_too_big_for_any_machine_is_refused_at_once(tmp_path):
    # Flocking metrics of 3,000,000 robots need pdist of 4.5e12 pairs (130 TiB).
    proc = run_cli(["--robots", "3000000", "--scaled", "--no-video", "--save-metrics", "m.csv"],
                   cwd=tmp_path)
    message = assert_one_error(proc.returncode, proc.stderr, "robots=3000000", "memory",
                               "robots fit")
    fits = int(message.rsplit("about ", 1)[1].split()[0])
    assert 0 < fits < 3_000_000
    assert os.listdir(tmp_path) == []


def test_the_estimate_counts_the_recorded_trajectory():
    cfg = config.load_config(overrides=config.scaled_overrides(10_000))
    eight_gib = 8 * 2**30
    fs._check_run_fits(cfg, record=False, metrics=False, available=eight_gib)
    # 60,000 steps of 10,000 robots kept: 38 GB.
    with pytest.raises(config.ConfigError, match=r"robots=10000: needs about .* about \d+ "
                                                 r"robots fit"):
        fs._check_run_fits(cfg, record=True, metrics=False, available=eight_gib)
    thinned = config.load_config(overrides={**config.scaled_overrides(10_000),
                                            "record_every": 100})
    fs._check_run_fits(thinned, record=True, metrics=False, available=eight_gib)


def test_check_run_fits_says_a_population_that_fits():
    cfg = config.load_config(overrides=config.scaled_overrides(10_000))
    have = resources.run_bytes(3_000, True, recorded_steps=1000)
    with pytest.raises(config.ConfigError) as info:
        resources.check_run_fits(cfg, True, recorded_steps=1000, available=have)
    fits = int(str(info.value).rsplit("about ", 1)[1].split()[0])
    assert 2_900 <= fits <= 3_000          # the largest that fits, to two digits
    assert resources.run_bytes(fits, True, recorded_steps=1000) <= have


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="RLIMIT_AS is Linux's")
def test_a_memory_error_during_the_run_is_one_line(tmp_path):
    import resource

    def limit():  # runs in the child only
        resource.setrlimit(resource.RLIMIT_AS, (700 * 2**20, 700 * 2**20))

    # Dense neighbourhoods of 5,000 robots: about 1.2 GB, more than the 700 MB allowed.
    proc = run_cli(["--robots", "5000", "--scaled", "--set", "neighbourhood=dense", "--no-video",
                    "--max-time", "0.02"], cwd=tmp_path, preexec_fn=limit)
    line = assert_one_error(proc.returncode, proc.stderr)
    # On a machine with less than 1.2 GB free the estimate refuses it first.
    assert "out of memory" in line or "needs about" in line, line
    assert os.listdir(tmp_path) == []


# --------------------------------------------------------------------------------------
# A lone robot's summary
# --------------------------------------------------------------------------------------
def test_lone_robot_summary_reads_right(capsys):
    assert fs.main(["--robots", "1", "--no-video", "--max-time", "0.1"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("1 robot, ")
    assert "inf" not in out and "separation" not in out
    assert fs.main(["--robots", "2", "--no-video", "--max-time", "0.1"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("2 robots, ") and "min separation " in out


def test_lone_robot_json_is_strict_json(capsys):
    assert fs.main(["--robots", "1", "--no-video", "--max-time", "0.1", "--json"]) == 0
    out = capsys.readouterr().out

    def no_constants(name):
        raise AssertionError(f"{name} is not JSON")

    summary = json.loads(out, parse_constant=no_constants)
    assert summary["robots"] == 1 and summary["min_separation_m"] is None


# --------------------------------------------------------------------------------------
# Moving obstacles stop short of robots
# --------------------------------------------------------------------------------------
def test_a_moving_obstacle_keeps_a_margin_from_every_robot():
    # A block sweeping left at 0.5 m/s through the start region of 10 robots (the
    # band y = 7.0 .. 8.5 that it sweeps).
    cfg = config.load_config(overrides={
        "robots": 10, "max_time": 20.0, "obstacles": [[6.0, 7.0, 1.0, 1.5]],
        "start_region": [0.3, 5.8, 6.8, 8.7],
        "moving_obstacles": [{"index": 0, "rule": "bounce", "velocity": [-0.5, 0.0]}]})
    gaps = []

    def on_step(state):
        block = ObstacleSet.from_vertices([state.obstacles.polygons[0]])
        gaps.append(float(block.clearance(state.pos).min()) - cfg.radius)

    result = fs.run(cfg, record=False, on_step=on_step)
    margin = fs.MOVING_OBSTACLE_MARGIN * cfg.radius
    assert margin >= 0.5 * cfg.radius
    assert min(gaps) >= margin * (1 - 1e-9), f"came within {min(gaps):.4f} m of a robot"
    assert min(gaps) < 2 * margin          # the block did reach the flock
    assert result.summary["violations"] == 0
