"""Population sweeps: files and columns, seeds, resume after a kill, workers, refusals, fits.

Runs are kept short with a scenario override: the flock starts next to a near
target, so each run takes a few hundred steps, and a tight time cap makes some
runs fail (censored), which the files must show.
"""

import csv
import functools
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from experiments import population_sweep, sweep_analysis, sweep_lib

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "experiments" / "population_sweep.py"
QUICK = ["--set", "target=[3.0, 8.0]", "--set", "route=[]",
         "--set", "start_region=[0.4, 2.4, 7.0, 9.0]", "--max-time", "6.5", "--seed", "7"]
REQUIRED = ("population", "run", "seed", "success", "time_to_target_s", "first_arrival_s",
            "all_arrived_s", "sim_time_s", "steps", "min_separation_m", "min_clearance_m",
            "violations", "mean_order", "final_order", "max_fragments", "wall_s",
            "robots_in_target_region", "transit_order", "transit_turning_within_limit")


def sweep(out, *extra, populations=("3", "5"), runs="3", workers="1"):
    argv = ["--populations", *populations, "--runs", runs, "--workers", workers,
            "--out", str(out), "--quiet", *QUICK, *extra]
    return population_sweep.main(argv)


def rows_of(folder):
    """results.csv rows without the wall-clock column, keyed by (population, run)."""
    with open(Path(folder) / "results.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    for row in rows:
        row.pop("wall_s")
    return rows


def keyed(rows, *names):
    return {tuple(r[n] for n in names) + (int(r["population"]), int(r["run"])): r for r in rows}


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted 2 populations x 3 runs sweep, in this process."""
    out = tmp_path_factory.mktemp("sweep") / "reference"
    assert sweep(out, populations=("3", "5"), runs="3") == 0
    return out


@pytest.fixture(scope="module")
def reference5(tmp_path_factory):
    """An uninterrupted 2 populations x 5 runs sweep, in this process."""
    out = tmp_path_factory.mktemp("sweep") / "reference5"
    assert sweep(out, populations=("3", "5"), runs="5") == 0
    return out


# --------------------------------------------------------------------------------------
# End to end
# --------------------------------------------------------------------------------------
def test_small_sweep_writes_every_file_with_its_columns(reference):
    names = sorted(os.listdir(reference))
    for name in ("results.csv", "summary.csv", "boxplot.png", "fit.json", "meta.json"):
        assert name in names
    assert not [n for n in names if "partial" in n]          # no temporary files left

    with open(reference / "results.csv", newline="") as fh:
        reader = csv.DictReader(fh)
        rows = list(reader)
    assert set(REQUIRED) <= set(reader.fieldnames)
    assert [(int(r["population"]), int(r["run"])) for r in rows] == \
        [(3, 0), (3, 1), (3, 2), (5, 0), (5, 1), (5, 2)]     # sorted once complete
    for r in rows:
        assert int(r["seed"]) == sweep_lib.run_seed(7, int(r["population"]), int(r["run"]))
        assert r["success"] in ("0", "1") and r["censored"] == str(1 - int(r["success"]))
        if r["success"] == "1":
            assert float(r["time_to_target_s"]) <= 6.5
        else:  # censored: the time recorded is the cap
            assert float(r["time_to_target_s"]) == pytest.approx(6.5)
        assert int(r["violations"]) == 0
        assert 0.0 <= float(r["mean_order"]) <= 1.0
        assert int(r["max_fragments"]) >= 1

    with open(reference / "summary.csv", newline="") as fh:
        summary = list(csv.DictReader(fh))
    assert [int(s["population"]) for s in summary] == [3, 5]
    for s in summary:
        pop_rows = [r for r in rows if r["population"] == s["population"]]
        assert int(s["runs"]) == 3
        assert int(s["successes"]) == sum(r["success"] == "1" for r in pop_rows)
        assert int(s["censored"]) == 3 - int(s["successes"])
        times = [float(r["time_to_target_s"]) for r in pop_rows if r["success"] == "1"]
        if times:
            assert float(s["median_s"]) == pytest.approx(np.median(times), rel=1e-5)
        for col in ("q1_s", "q3_s", "iqr_s", "whisker_low_s", "whisker_high_s", "outliers",
                    "mean_s", "std_s", "success_rate"):
            assert col in s

    fit = json.loads((reference / "fit.json").read_text())
    assert fit["x"] == "population" and len(fit["series"]) == 1
    assert "candidates" in fit["series"][0]

    meta = json.loads((reference / "meta.json").read_text())
    assert meta["status"] == "complete" and meta["master_seed"] == 7
    assert meta["config"]["max_time"] == 6.5 and meta["config"]["target"] == [3.0, 8.0]
    assert meta["plan"]["populations"] == [3, 5] and meta["plan"]["runs"] == 3
    assert meta["versions"]["numpy"] == np.__version__
    assert "commit" in meta["git"] and meta["started"] and meta["finished"]
    assert (reference / "boxplot.png").stat().st_size > 20_000


def test_rerunning_a_finished_sweep_runs_nothing_and_extending_adds_only_new_runs(
        reference, tmp_path):
    import shutil

    out = tmp_path / "extend"
    shutil.copytree(reference, out)
    before = rows_of(out)
    assert sweep(out, runs="3") == 0
    assert rows_of(out) == before                             # nothing rerun, nothing doubled
    assert sweep(out, runs="4") == 0
    after = keyed(rows_of(out))
    assert len(after) == 8 and len(rows_of(out)) == 8
    for key, row in keyed(before).items():
        assert after[key] == row
    meta = json.loads((out / "meta.json").read_text())
    assert [s["runs_finished"] for s in meta["sessions"]] == [6, 0, 2]


def test_one_and_two_workers_give_the_same_rows(reference, tmp_path):
    out = tmp_path / "two"
    assert sweep(out, workers="2") == 0
    assert rows_of(out) == rows_of(reference)


def test_batched_and_one_by_one_runs_give_the_same_rows(reference, tmp_path):
    # The reference ran each population's 3 runs as one batch (default group size).
    meta = json.loads((reference / "meta.json").read_text())
    assert meta["sessions"][0]["engine"].startswith("batched")
    out = tmp_path / "single"
    assert sweep(out, "--group-size", "1") == 0
    meta = json.loads((out / "meta.json").read_text())
    assert meta["sessions"][0]["engine"].startswith("single")
    assert rows_of(out) == rows_of(reference)


def test_seeds_depend_only_on_master_population_and_run():
    seeds = {(n, r): sweep_lib.run_seed(1, n, r) for n in (5, 10) for r in range(50)}
    assert len(set(seeds.values())) == len(seeds)
    assert sweep_lib.run_seed(1, 5, 3) == seeds[(5, 3)]
    assert sweep_lib.run_seed(2, 5, 3) != seeds[(5, 3)]
    base = sweep_lib.config_module.load_config(overrides={"seed": 1})
    small = sweep_lib.make_plan(base, (5,), 4)
    large = sweep_lib.make_plan(base, (10, 5), 50, group_size=7)
    tasks = {(t.population, r): s for t in large.tasks() for r, s in zip(t.runs, t.seeds)}
    for t in small.tasks():
        for r, s in zip(t.runs, t.seeds):
            assert tasks[(5, r)] == s == seeds[(5, r)]


def test_vary_sweeps_a_config_constant_with_common_seeds(tmp_path):
    out = tmp_path / "vary"
    assert sweep(out, "--vary", "weight_homing=0.5,2", populations=("3",), runs="2") == 0
    rows = rows_of(out)
    assert [r["weight_homing"] for r in rows] == ["0.5", "0.5", "2.0", "2.0"]
    assert rows[0]["seed"] == rows[2]["seed"] and rows[1]["seed"] == rows[3]["seed"]
    fit = json.loads((out / "fit.json").read_text())
    assert fit["x"] == "weight_homing"
    summary = list(csv.DictReader(open(out / "summary.csv")))
    assert [s["weight_homing"] for s in summary] == ["0.5", "2.0"]
    assert (out / "boxplot.png").exists()


# --------------------------------------------------------------------------------------
# Crashes, interrupts and refusals
# --------------------------------------------------------------------------------------
def _start(out, *extra, runs="5", workers="1"):
    # One run per task, so rows arrive one by one and the kill lands mid-sweep.
    cmd = [sys.executable, str(SCRIPT), "--populations", "3", "5", "--runs", runs,
           "--workers", workers, "--group-size", "1", "--out", str(out), "--quiet", *QUICK,
           *extra]
    return subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)


def _data_lines(out):
    path = Path(out) / "results.csv"
    if not path.exists():
        return 0
    return max(0, path.read_text().count("\n") - 1)


def _wait_for_rows(proc, out, count, timeout=60.0):
    deadline = time.monotonic() + timeout
    while _data_lines(out) < count:
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "sweep produced no rows in time"
        time.sleep(0.02)


def test_resume_after_the_process_is_killed_mid_sweep(tmp_path, reference5):
    out = tmp_path / "killed"
    proc = _start(out, runs="5")
    _wait_for_rows(proc, out, 2)
    os.killpg(proc.pid, signal.SIGKILL)                     # a crash: no clean-up at all
    proc.wait(timeout=10)
    kept = rows_of(out)
    assert 2 <= len(kept) < 10, "the sweep should have been killed part way"
    # A crash can also tear the line being written; resuming must drop it.
    with open(out / "results.csv", "a") as fh:
        fh.write("5,4,123,1,0,9.")

    proc = _start(out, runs="5")
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    final = rows_of(out)
    keys = [(int(r["population"]), int(r["run"])) for r in final]
    assert len(keys) == len(set(keys)) == 10                 # none lost, none doubled
    for row in kept:                                         # finished rows kept as they were
        assert row in final

    assert final == rows_of(reference5)                      # same as an uninterrupted sweep


def _faulty_task(task, kind, marker):
    """``sweep_lib.run_task``, except that the task holding population 5's run 2 fails
    once (``exit``: its worker process dies; ``raise``: it raises). ``marker`` is a file
    created when the fault fires, so a restarted pool or a rerun runs the task normally."""
    if task.population == 5 and 2 in task.runs:
        try:
            os.close(os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY))
        except FileExistsError:
            pass
        else:
            if kind == "exit":
                os._exit(3)
            raise RuntimeError("injected fault in the task of population 5, run 2")
    return sweep_lib.run_task(task)


def _sweep_with_fault(out, kind, marker, workers=2):
    """The sweep of ``sweep(out, runs="5")``, one run per task on ``workers`` processes,
    its tasks run by :func:`_faulty_task` (the ``task_fn`` seam of ``execute``)."""
    args = population_sweep.build_parser().parse_args(
        ["--populations", "3", "5", "--runs", "5", "--group-size", "1", "--out", str(out),
         "--quiet", *QUICK])
    plan = population_sweep.plan_from_args(args)
    task_fn = functools.partial(_faulty_task, kind=kind, marker=str(marker))
    return sweep_lib.execute(plan, out, workers=workers, quiet=True, task_fn=task_fn)


def test_a_worker_dying_mid_sweep_loses_and_doubles_nothing(tmp_path, reference5):
    out, marker = tmp_path / "died", tmp_path / "fired"
    outcome = _sweep_with_fault(out, "exit", marker)
    assert marker.exists(), "the fault never fired"
    assert outcome.status == "complete"                 # the pool was restarted
    final = rows_of(out)
    keys = [(int(r["population"]), int(r["run"])) for r in final]
    assert len(keys) == len(set(keys)) == 10
    assert final == rows_of(reference5)


@pytest.mark.parametrize("workers", [1, 2], ids=["in-process", "pool"])
def test_a_task_raising_stops_the_sweep_and_a_rerun_completes_it(tmp_path, workers,
                                                                   reference5):
    out, marker = tmp_path / "raised", tmp_path / "fired"
    with pytest.raises(sweep_lib.TaskFailed) as failed:
        _sweep_with_fault(out, "raise", marker, workers)
    assert marker.exists(), "the fault never fired"
    assert str(failed.value) == ("population 5, run 2: RuntimeError: injected fault in the "
                                 "task of population 5, run 2")
    assert json.loads((out / "meta.json").read_text())["status"] == "failed"
    kept = rows_of(out)
    assert len(kept) < 10
    assert (5, 2) not in {(int(r["population"]), int(r["run"])) for r in kept}
    rerun = _sweep_with_fault(out, "raise", marker, workers)   # the marker exists: no fault
    assert rerun.status == "complete" and rerun.finished == 10 - len(kept)
    final = rows_of(out)
    for row in kept:
        assert row in final
    assert final == rows_of(reference5)


def test_ctrl_c_stops_cleanly_and_keeps_finished_runs(tmp_path):
    out = tmp_path / "interrupted"
    proc = _start(out, runs="5", workers="2")
    _wait_for_rows(proc, out, 1)
    os.killpg(proc.pid, signal.SIGINT)                      # Ctrl-C reaches the whole group
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130
    assert "Traceback" not in err and "rerun the same command to resume" in err
    meta = json.loads((out / "meta.json").read_text())
    assert meta["status"] == "interrupted"
    rows = rows_of(out)
    assert len(rows) >= 1
    assert len({(r["population"], r["run"]) for r in rows}) == len(rows)


def test_kill_stops_cleanly_and_keeps_finished_runs(tmp_path):
    out = tmp_path / "terminated"
    proc = _start(out, runs="5", workers="2")
    _wait_for_rows(proc, out, 1)
    proc.send_signal(signal.SIGTERM)                        # `kill PID`: the main process only
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130
    assert "Traceback" not in err and "rerun the same command to resume" in err
    assert json.loads((out / "meta.json").read_text())["status"] == "interrupted"
    rows = rows_of(out)
    assert len(rows) >= 1
    assert len({(r["population"], r["run"]) for r in rows}) == len(rows)


def test_a_resume_with_fewer_runs_says_the_report_covers_the_whole_folder(reference, tmp_path,
                                                                          capsys):
    import shutil

    out = tmp_path / "fewer"
    shutil.copytree(reference, out)
    argv = ["--populations", "3", "5", "--runs", "2", "--workers", "1", "--out", str(out),
            *QUICK]
    assert population_sweep.main(argv) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith(f"{out}: 4 of 4 runs done (0 this time")
    reached = next(line for line in lines if line.startswith("reached the target in"))
    assert "of 6 runs (all the folder holds: 6, of which 4 were asked for)" in reached


def test_a_folder_made_with_different_settings_is_refused(reference, tmp_path, capsys):
    import shutil

    out = tmp_path / "other"
    shutil.copytree(reference, out)
    before = (out / "results.csv").read_text()
    code = population_sweep.main(["--populations", "3", "5", "--runs", "3", "--workers", "1",
                                  "--out", str(out), "--quiet", *QUICK[:-4],
                                  "--max-time", "5.0", "--seed", "7"])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:")
    assert "different settings" in err[0] and "max_time 6.5 -> 5.0" in err[0]
    assert (out / "results.csv").read_text() == before


def test_a_folder_in_use_by_another_sweep_is_refused(reference, tmp_path, capsys):
    import fcntl
    import shutil

    out = tmp_path / "busy"
    shutil.copytree(reference, out)
    with open(out / ".sweep.lock", "a+") as held:            # another sweep holds the lock
        fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)
        assert sweep(out, runs="4") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "another sweep" in err[0]
    assert len(rows_of(out)) == 6


def test_a_folder_that_is_not_a_sweep_is_refused(tmp_path, capsys):
    out = tmp_path / "notes"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    assert sweep(out) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "has no meta.json" in err[0]


@pytest.mark.parametrize("argv, message", [
    (["--populations", "3", "--vary", "robots=3,4"], "--populations"),
    (["--populations", "3", "--vary", "no_such_constant=1,2"], "unknown config name"),
    (["--populations", "0"], "population"),
    (["--populations", "40", "--set", "start_region=[0.4, 1.4, 8.0, 9.0]"],
     "could only place"),                                  # does not fit the start region
    (["--populations", "3", "--set", "dt=1.0"], "dt"),
])
def test_bad_sweeps_fail_with_one_line_and_touch_no_folder(tmp_path, capsys, argv, message):
    out = tmp_path / "bad"
    code = population_sweep.main(["--runs", "1", "--workers", "1", "--out", str(out),
                                  "--quiet", *argv])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:") and message in err[0]
    assert not out.exists()


def test_split_values_keeps_lists_together():
    assert sweep_lib.split_values("[1, 2],[3,4], 5") == ["[1, 2]", "[3,4]", "5"]
    assert sweep_lib.split_values("'a,b',c") == ["'a,b'", "c"]


def test_plot_sweep_redraws_from_the_folder(reference, tmp_path):
    from experiments import plot_sweep

    png = tmp_path / "again.png"
    assert plot_sweep.main([str(reference), "--out", str(png), "--quiet"]) == 0
    assert png.stat().st_size > 20_000
    assert plot_sweep.main([str(tmp_path / "missing"), "--quiet"]) == 2


# --------------------------------------------------------------------------------------
# Statistics and fits
# --------------------------------------------------------------------------------------
def test_box_stats_agree_with_matplotlib():
    from matplotlib.cbook import boxplot_stats

    values = np.array([3.0, 4.1, 4.4, 4.9, 5.0, 5.2, 5.5, 6.1, 12.0, 0.5])
    mine = sweep_analysis.box_stats(values)
    ref = boxplot_stats(values, whis=1.5)[0]
    assert mine["median_s"] == pytest.approx(ref["med"])
    assert mine["q1_s"] == pytest.approx(ref["q1"])
    assert mine["q3_s"] == pytest.approx(ref["q3"])
    assert mine["whisker_low_s"] == pytest.approx(ref["whislo"])
    assert mine["whisker_high_s"] == pytest.approx(ref["whishi"])
    assert sorted(mine["fliers"]) == sorted(ref["fliers"])
    assert mine["outliers"] == 2


def _synthetic(law, params, noise, seed=0):
    rng = np.random.default_rng(seed)
    n = np.repeat(np.array(sweep_lib.PAPER_POPULATIONS, dtype=float), 30)
    t = sweep_analysis.LAWS[law](n, *params) + rng.normal(0.0, noise, len(n))
    return n, t


def test_fit_recovers_a_power_law_and_chooses_it():
    n, t = _synthetic("power", (4.0, 0.6, 30.0), noise=0.5)
    fit = sweep_analysis.fit_laws(n, t)
    assert fit["chosen"] == "power"
    p = fit["params"]
    assert p["a"] == pytest.approx(4.0, rel=0.1)
    assert p["b"] == pytest.approx(0.6, abs=0.03)
    assert p["c"] == pytest.approx(30.0, abs=2.0)
    assert fit["r2"] > 0.99
    assert set(fit["candidates"]) == {"linear", "power", "logarithmic", "quadratic"}
    assert fit["candidates"]["power"]["delta_aic"] == 0.0


@pytest.mark.parametrize("law, params", [
    ("linear", (1.5, 40.0)),
    ("logarithmic", (25.0, 10.0)),
    ("quadratic", (0.02, -0.5, 60.0)),
])
def test_each_law_recovers_its_parameters(law, params):
    n, t = _synthetic(law, params, noise=0.2, seed=1)
    result = sweep_analysis.fit_law(sweep_analysis.LAWS[law], n, t)
    for name, true in zip(sweep_analysis.LAWS[law].params, params):
        assert result["params"][name] == pytest.approx(true, rel=0.05, abs=0.05)


def test_logarithmic_data_chooses_the_logarithmic_law():
    n, t = _synthetic("logarithmic", (25.0, 10.0), noise=1.0, seed=2)
    assert sweep_analysis.fit_laws(n, t)["chosen"] == "logarithmic"


def test_fit_needs_enough_distinct_populations():
    fit = sweep_analysis.fit_laws(np.array([5.0, 5.0, 5.0]), np.array([1.0, 2.0, 3.0]))
    assert fit["chosen"] is None
    two = sweep_analysis.fit_laws(np.array([5.0, 5, 10, 10]), np.array([1.0, 2, 3, 4]))
    assert set(two["candidates"]) == {"linear", "logarithmic"}


def test_formula_text():
    assert sweep_analysis.formula("power", {"a": 2.0, "b": 0.5, "c": -3.0}) == \
        "t = 2*n^0.5 - 3"
    assert sweep_analysis.formula("linear", {"a": 1.25, "b": 4.0}) == "t = 1.25*n + 4"


# --------------------------------------------------------------------------------------
# Dask (optional extra)
# --------------------------------------------------------------------------------------
def test_dask_local_cluster_gives_the_same_rows(reference, tmp_path):
    pytest.importorskip("distributed")
    out = tmp_path / "dask"
    assert sweep(out, "--dask", "local", workers="2") == 0
    assert rows_of(out) == rows_of(reference)
    meta = json.loads((out / "meta.json").read_text())
    assert meta["sessions"][-1]["executor"].startswith("dask local")


def test_dask_missing_is_a_clear_error(tmp_path):
    """Without Dask distributed (a ``distributed`` on PYTHONPATH that fails to import
    stands for a missing one), ``--dask local`` is one error line and makes no folder."""
    fake = tmp_path / "site" / "distributed"
    fake.mkdir(parents=True)
    (fake / "__init__.py").write_text("raise ImportError('No module named distributed')\n")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(fake.parent)] + [p for p in [os.environ.get("PYTHONPATH")] if p]))
    cmd = [sys.executable, str(SCRIPT), "--dask", "local", "--populations", "3", "--runs",
           "1", "--workers", "1", "--out", str(tmp_path / "d"), "--quiet", *QUICK]
    proc = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, env=env,
                          timeout=120)
    assert proc.returncode == 2
    err = proc.stderr.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "pip install -e '.[dask]'" in err[0]
    assert not (tmp_path / "d").exists()


def test_auto_groups_are_even_and_cover_every_run_once():
    base = sweep_lib.config_module.load_config()
    plan = sweep_lib.make_plan(base, (5, 60, 100), 100)
    for n in (5, 60, 100):
        sizes = [len(t.runs) for t in plan.tasks() if t.population == n]
        assert sum(sizes) == 100 and max(sizes) - min(sizes) <= 1
        assert max(sizes) <= sweep_lib.auto_group_size(n)
    runs = sorted((t.population, r) for t in plan.tasks() for r in t.runs)
    assert runs == sorted((n, r) for n in (5, 60, 100) for r in range(100))
    assert [len(g) for g in sweep_lib.even_groups(list(range(7)), 3)] == [3, 2, 2]
    assert sweep_lib.even_groups([], 5) == []


def test_pool_workers_print_warnings_as_one_line():
    code = ("from experiments import sweep_lib; sweep_lib._init_pool_worker(); "
            "import warnings; warnings.warn('potential_field: robots keep stalling')")
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0
    assert done.stderr == "warning: potential_field: robots keep stalling\n"
