"""The experiment scripts' contract: one ``error:`` line and exit 2 on bad input, nothing
written where it was not asked for, a full disk that leaves a resumable folder, workers
that die with the sweep, sizes refused before they start, no lock left behind.

Sweeps here are tiny (2-5 robots, a near target or a time cap of a fraction of a second).
"""

import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from experiments import (figure5, plot_metrics, plot_sweep, population_sweep,
                         reproduction_report, sweep_lib)

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "experiments" / "population_sweep.py"
QUICK = ["--set", "target=[3.0, 8.0]", "--set", "route=[]",
         "--set", "start_region=[0.4, 2.4, 7.0, 9.0]", "--max-time", "6.5", "--seed", "7"]
# Runs that never end early: the target is never reached, the cap is far.
SLOW = ["--set", "target_tolerance=0.01", "--max-time", "300"]


def one_error(capsys) -> str:
    """The single stderr line, which must start with ``error: ``."""
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: "), err
    return err[0]


def listing(folder) -> dict:
    """Every file under ``folder``: relative name -> bytes."""
    folder = Path(folder)
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


def rows_of(folder):
    """results.csv rows without the wall-clock column."""
    with open(Path(folder) / "results.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    for row in rows:
        row.pop("wall_s")
    return rows


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """A finished 2 populations x 3 runs sweep folder with its plots."""
    out = tmp_path_factory.mktemp("contract") / "sweep"
    argv = ["--populations", "3", "5", "--runs", "3", "--workers", "1", "--out", str(out),
            "--quiet", *QUICK]
    assert population_sweep.main(argv) == 0
    return out


# --------------------------------------------------------------------------------------
# Empty paths are refused, not read as the current folder
# --------------------------------------------------------------------------------------
EMPTY_PATHS = [
    (population_sweep, ["--out", "", "--populations", "2", "--runs", "1", "--workers", "1",
                        "--max-time", "0.05", "--quiet"], "--out: the path is empty"),
    (population_sweep, ["--out", "new", "--scenario", " ", "--populations", "2", "--runs", "1",
                        "--workers", "1", "--quiet"], "--scenario: the path is empty"),
    (population_sweep, ["--out", "new", "--dask", "", "--populations", "2", "--runs", "1",
                        "--workers", "1", "--max-time", "0.05", "--quiet"],
     "--dask: the address is empty"),
    (plot_metrics, [""], "PATH.csv: the path is empty"),
    (plot_metrics, ["m.csv", "--out", ""], "--out: the path is empty"),
    (plot_sweep, [""], "DIR: the path is empty"),
    (plot_sweep, ["sweep", "--out", ""], "--out: the path is empty"),
    (figure5, ["--out", ""], "--out: the path is empty"),
    (figure5, ["--default-out", ""], "--default-out: the path is empty"),
    (reproduction_report, [""], "DIR: the path is empty"),
    (reproduction_report, ["sweep", "--out", ""], "--out: the path is empty"),
    (reproduction_report, ["sweep", "--notes", ""], "--notes: the path is empty"),
]


@pytest.mark.parametrize("module, argv, message", EMPTY_PATHS,
                         ids=[f"{m.__name__.split('.')[-1]}-{i}"
                              for i, (m, _, _) in enumerate(EMPTY_PATHS)])
def test_an_empty_path_is_refused_and_writes_nothing(module, argv, message, finished,
                                                     tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    shutil.copytree(finished, tmp_path / "sweep")
    (tmp_path / "m.csv").write_text("t_s,order\n0.0,1.0\n")
    before = listing(tmp_path)
    assert module.main(argv) == 2
    assert message in one_error(capsys)
    assert listing(tmp_path) == before


# --------------------------------------------------------------------------------------
# Files that lack what the plots need
# --------------------------------------------------------------------------------------
def test_plot_metrics_names_the_missing_columns(tmp_path, capsys):
    path = tmp_path / "m.csv"
    path.write_text("t_s,order,fragments\n0.0,1.0,1\n")
    assert plot_metrics.main([str(path)]) == 2
    line = one_error(capsys)
    assert f"{path}: missing column cohesion_radius_m, min_separation_m, min_clearance_m" in line
    assert not (tmp_path / "m.png").exists()


def test_plot_metrics_draws_a_real_metrics_file(tmp_path):
    import config
    import flocking_sim
    import metrics

    cfg = config.load_config(overrides={"robots": 3, "max_time": 2.0})
    recorder = metrics.MetricsRecorder(cfg, every=50)
    flocking_sim.run(cfg, seed=0, record=False, on_step=recorder)
    recorder.write_csv(tmp_path / "m.csv")
    assert plot_metrics.main([str(tmp_path / "m.csv"), "--out", str(tmp_path / "p.png")]) == 0
    assert (tmp_path / "p.png").stat().st_size > 10_000


def _broken_copy(finished, tmp_path, name, content):
    folder = tmp_path / "broken"
    shutil.copytree(finished, folder)
    (folder / name).write_text(content)
    return folder


@pytest.mark.parametrize("name, content, message", [
    ("results.csv", "population,run,seed\n3,0,1\n",
     "results.csv: not a sweep results file (missing column success, censored"),
    ("meta.json", "[1, 2]\n", "meta.json: not a sweep's meta.json"),
    ("meta.json", '{"settings": {"vary": ["weight_homing"]}, "config": {}}\n',
     "results.csv: missing column weight_homing"),
    ("meta.json", '{"settings": {"vary": "weight_homing"}}\n', "not a sweep's meta.json"),
])
def test_plot_sweep_refuses_a_folder_whose_files_lack_what_it_needs(
        finished, tmp_path, capsys, name, content, message):
    folder = _broken_copy(finished, tmp_path, name, content)
    before = listing(folder)
    assert plot_sweep.main([str(folder), "--quiet"]) == 2
    assert message in one_error(capsys)
    assert listing(folder) == before


def test_plot_sweep_refuses_a_run_without_a_time(finished, tmp_path, capsys):
    text = (finished / "results.csv").read_text().splitlines()
    header = text[0].split(",")
    cells = text[1].split(",")
    cells[header.index("time_to_target_s")] = ""
    folder = _broken_copy(finished, tmp_path, "results.csv",
                          "\n".join([text[0], ",".join(cells)] + text[2:]) + "\n")
    assert plot_sweep.main([str(folder), "--quiet"]) == 2
    assert "results.csv:2: time_to_target_s: not a finite number" in one_error(capsys)


# --------------------------------------------------------------------------------------
# A full disk
# --------------------------------------------------------------------------------------
PAGE = 4096


def _pages(nbytes: int) -> int:
    return -(-nbytes // PAGE)


@pytest.fixture
def small_disk(tmp_path):
    """A 512 KiB tmpfs mounted for the test (root only), unmounted after it."""
    if not sys.platform.startswith("linux") or os.geteuid() != 0 or not shutil.which("mount"):
        pytest.skip("needs root on Linux to mount a tmpfs")
    disk = tmp_path / "disk"
    disk.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=512k", "tmpfs", str(disk)],
                          capture_output=True, text=True)
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.strip()}")
    try:
        yield disk
    finally:
        subprocess.run(["umount", str(disk)], check=True)


def _free_pages(path) -> int:
    st = os.statvfs(path)
    assert st.f_frsize == PAGE
    return st.f_bavail


def _fill(disk, leave_pages: int) -> Path:
    """Write a filler file so that ``leave_pages`` pages of ``disk`` stay free."""
    filler = disk / "filler"
    filler.write_bytes(b"\0" * ((_free_pages(disk) - leave_pages) * PAGE))
    assert _free_pages(disk) == leave_pages
    return filler


@pytest.mark.parametrize("when", ["end", "middle"])
def test_a_full_disk_names_the_file_and_the_same_command_resumes(small_disk, tmp_path, capsys,
                                                                 when):
    # 150 one-line runs: results.csv spans several pages, more than meta.json.
    argv = ["--populations", "2", "3", "4", "--runs", "50", "--workers", "1", "--no-plots",
            "--quiet", "--max-time", "0.2"]
    reference = tmp_path / "reference"
    assert population_sweep.main([*argv, "--out", str(reference)]) == 0
    results = _pages((reference / "results.csv").stat().st_size)
    meta = _pages((reference / "meta.json").stat().st_size)
    assert results > meta + 1
    # The lock and meta.json, then the rows; at the end the sorted copy of results.csv
    # needs `results` more pages, and meta.json `meta` more.
    if when == "end":       # every row fits, the sorted copy does not, meta.json does
        leave = 1 + meta + results + meta + 1
    else:                   # the rows stop fitting half way
        leave = 1 + meta + results // 2
    out = small_disk / "sweep"
    filler = _fill(small_disk, leave)
    capsys.readouterr()
    assert population_sweep.main([*argv, "--out", str(out)]) == 2
    line = one_error(capsys)
    assert f"{out}/results.csv: cannot write: No space left on device" in line
    assert "finished runs are kept" in line and "rerun the same command to resume" in line
    assert "sweep task" not in line
    kept = rows_of(out)
    expected = {tuple(r.values()): r for r in rows_of(reference)}
    assert all(tuple(r.values()) in expected for r in kept)      # whole rows only
    if when == "end":
        assert len(kept) == 150
    else:
        assert 0 < len(kept) < 150
    meta_after = json.loads((out / "meta.json").read_text())   # still valid JSON
    assert meta_after["status"] == ("failed" if when == "end" else "running")
    assert not [p.name for p in out.iterdir() if p.name.startswith(".")]  # no lock, no temp

    filler.unlink()                                             # space again
    assert population_sweep.main([*argv, "--out", str(out)]) == 0
    assert rows_of(out) == rows_of(reference)
    meta_after = json.loads((out / "meta.json").read_text())
    assert meta_after["status"] == "complete"
    assert [s["status"] for s in meta_after["sessions"]] == [
        "failed" if when == "end" else "unfinished", "complete"]
    assert sorted(p.name for p in out.iterdir()) == ["meta.json", "results.csv"]


# --------------------------------------------------------------------------------------
# Workers end with the sweep
# --------------------------------------------------------------------------------------
def _stat(pid):
    """(parent pid, state letter) of a process, or None if it is gone."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            text = fh.read()
    except OSError:
        return None
    fields = text[text.rfind(")") + 2:].split()
    return int(fields[1]), fields[0]


def _cmdline(pid) -> str:
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as fh:
            return fh.read().replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return ""


def _children(pid) -> list:
    out = []
    for name in os.listdir("/proc"):
        if name.isdigit():
            stat = _stat(int(name))
            if stat is not None and stat[0] == pid:
                out.append(int(name))
    return out


def _alive(pid) -> bool:
    stat = _stat(pid)
    return stat is not None and stat[1] != "Z"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("executor", [[], ["--dask", "local"]], ids=["pool", "dask-local"])
def test_workers_exit_when_the_sweep_is_killed(tmp_path, executor):
    if executor:
        pytest.importorskip("distributed")
    cmd = [sys.executable, str(SCRIPT), "--populations", "3", "4", "5", "--runs", "4",
           "--group-size", "1", "--workers", "2", "--out", str(tmp_path / "out"), "--quiet",
           "--no-plots", *SLOW, *executor]
    proc = subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    workers = []
    try:
        deadline = time.monotonic() + 60
        while True:     # two workers and the resource tracker, all busy
            workers = [pid for pid in _children(proc.pid)
                       if "multiprocessing" in _cmdline(pid)]
            if len(workers) >= 3 and (tmp_path / "out" / "meta.json").exists():
                break
            assert proc.poll() is None, "the sweep ended early"
            assert time.monotonic() < deadline, "the workers did not start"
            time.sleep(0.1)
        time.sleep(1.0)
        assert any("resource_tracker" in _cmdline(pid) for pid in workers)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
        deadline = time.monotonic() + 5
        while any(_alive(pid) for pid in workers) and time.monotonic() < deadline:
            time.sleep(0.1)
        left = [_cmdline(pid)[:80] for pid in workers if _alive(pid)]
        assert not left, f"still running after their parent died: {left}"
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        for pid in workers:
            if _alive(pid) and "multiprocessing" in _cmdline(pid):
                os.kill(pid, signal.SIGKILL)


# --------------------------------------------------------------------------------------
# Sizes that cannot fit, and silly worker counts, are refused before anything starts
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("argv, expect", [
    (["--populations", "3", "--runs", "1000000000"],
     ("--runs 1000000000 (1000000000 runs in all): needs about", "runs per population fit")),
    (["--populations", "100000000", "--runs", "1"],
     ("--populations 100000000 (1 run per task): needs about", "robots fit")),
    (["--populations", "3", "--runs", "1", "--workers", "1000"],
     ("--workers 1000: more than 4 per CPU core", "use at most")),
])
def test_what_cannot_fit_is_refused_at_once(tmp_path, capsys, argv, expect):
    out = tmp_path / "big"
    start = time.monotonic()
    assert population_sweep.main(["--out", str(out), "--quiet", "--workers", "1",
                                  *argv]) == 2
    assert time.monotonic() - start < 10
    line = one_error(capsys)
    for text in expect:
        assert text in line
    assert not out.exists()


def _plan(populations=(3, 5), runs=100, group_size=0):
    base = sweep_lib.config_module.load_config()
    return sweep_lib.make_plan(base, populations, runs, group_size=group_size)


def test_the_bookkeeping_estimate_says_how_many_runs_fit():
    import resources

    have = resources.BASE_BYTES + sweep_lib.BOOKKEEPING_BYTES_PER_RUN * 2 * 100 - 1
    with pytest.raises(sweep_lib.ConfigError, match="about 99 runs per population fit"):
        _plan(runs=100).check_memory(workers=0, available=have)
    _plan(runs=99).check_memory(workers=0, available=have)       # what it said fits


def test_the_task_estimate_says_how_many_workers_fit():
    import resources

    plan = _plan(populations=(200,), runs=8, group_size=8)
    book = resources.BASE_BYTES + sweep_lib.BOOKKEEPING_BYTES_PER_RUN * 8
    task = resources.run_bytes(200, False, 8)
    have = book + 3 * task
    with pytest.raises(sweep_lib.ConfigError,
                       match=r"--populations 200 \(8 runs per task x 4 workers\).*"
                             r"at most 3 --workers fit"):
        plan.check_memory(workers=4, available=have)
    plan.check_memory(workers=3, available=have)
    have = book + resources.run_bytes(100, False, 8)
    with pytest.raises(sweep_lib.ConfigError, match="about 100 robots fit"):
        plan.check_memory(workers=1, available=have)
    _plan(populations=(100,), runs=8, group_size=8).check_memory(workers=1, available=have)


# --------------------------------------------------------------------------------------
# The lock file
# --------------------------------------------------------------------------------------
def test_the_lock_is_removed_when_a_sweep_ends_and_a_stale_one_is_taken_over(tmp_path):
    out = tmp_path / "locked"
    argv = ["--populations", "2", "--runs", "2", "--workers", "1", "--no-plots", "--quiet",
            "--max-time", "0.05", "--out", str(out)]
    assert population_sweep.main(argv) == 0
    assert not (out / ".sweep.lock").exists()
    (out / ".sweep.lock").write_text("12345\n")     # left by a sweep killed with SIGKILL
    assert population_sweep.main([*argv[:3], "3", *argv[4:]]) == 0
    assert not (out / ".sweep.lock").exists()
    assert len(rows_of(out)) == 3


def test_the_lock_is_removed_after_an_interrupt(tmp_path):
    out = tmp_path / "interrupted"
    cmd = [sys.executable, str(SCRIPT), "--populations", "3", "--runs", "4", "--group-size",
           "1", "--workers", "1", "--out", str(out), "--quiet", "--no-plots", *SLOW]
    proc = subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    deadline = time.monotonic() + 60
    while not (out / "results.csv").exists():      # the runs have started
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.05)
    assert (out / ".sweep.lock").exists()
    time.sleep(0.3)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert json.loads((out / "meta.json").read_text())["status"] == "interrupted"
    assert not (out / ".sweep.lock").exists()


# --------------------------------------------------------------------------------------
# Nothing is written into docs/ unless asked
# --------------------------------------------------------------------------------------
def _docs():
    return {p: p.read_bytes() for p in (figure5.DOCS_OUT, figure5.DOCS_SCENARIO_OUT)
            if p.exists()} | listing(reproduction_report.DOCS_OUT)


def test_figure5_writes_into_the_current_folder_by_default(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    docs = _docs()
    assert figure5.main(["--populations", "3", "--quiet"]) == 0
    assert sorted(os.listdir(tmp_path)) == ["figure5.png"]
    assert _docs() == docs


@pytest.mark.parametrize("argv, paths", [
    ([], ("figure5.png", None)),
    (["--out", "f.png", "--default-out", "d.png"], ("f.png", "d.png")),
    (["--docs"], (str(figure5.DOCS_OUT), str(figure5.DOCS_SCENARIO_OUT))),
    (["--docs", "--no-default"], (str(figure5.DOCS_OUT), None)),
])
def test_figure5_writes_docs_images_only_with_docs(argv, paths):
    assert figure5.output_paths(figure5.build_parser().parse_args(argv)) == paths


@pytest.mark.parametrize("argv, message", [
    (["--docs", "--out", "f.png"], "--docs: writes docs/images/figure5.png"),
    (["--no-default", "--default-out", "d.png"], "--no-default: contradicts --default-out"),
    (["--populations", "0"], "--populations 0: robots: must be > 0"),
    (["--seed", "-1"], "seed: must be >= 0"),
    (["--populations", "100000000"], "--populations 100000000: robots=100000000: needs about"),
])
def test_figure5_refuses_bad_options_before_simulating(tmp_path, monkeypatch, capsys, argv,
                                                       message):
    monkeypatch.chdir(tmp_path)
    assert figure5.main(["--quiet", *argv]) == 2
    assert message in one_error(capsys)
    assert os.listdir(tmp_path) == []


def test_the_reproduction_report_writes_into_the_current_folder_by_default(
        finished, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    docs = _docs()
    assert reproduction_report.main([str(finished)]) == 0
    assert sorted(os.listdir(tmp_path / "reproduction")) == [
        "REPORT.md", "boxplot.png", "fit.json", "summary.csv"]
    report = (tmp_path / "reproduction" / "REPORT.md").read_text()
    assert "6 runs" in report and "master seed 7" in report
    assert _docs() == docs
    parsed = reproduction_report.build_parser().parse_args(["x", "--docs"])
    assert parsed.docs and parsed.out is None


@pytest.mark.parametrize("argv, message", [
    (["missing"], "missing: no such sweep folder"),
    (["sweep", "--docs", "--out", "r"], "--docs: writes docs/reproduction/"),
    (["sweep", "--notes", "nonotes.md"], "--notes nonotes.md: cannot read"),
    (["sweep", "--strategies", "nosuch"], "--strategies nosuch: no such sweep folder"),
    (["bare"], "bare/summary.csv: missing; draw it with experiments/plot_sweep.py bare"),
    (["nofit"], "nofit/fit.json: no fitted law"),
    (["nocols"], "nocols/summary.csv: missing column q1_s"),
    (["sweep", "--out", "m.csv"], "--out m.csv: exists and is not a folder"),
])
def test_the_reproduction_report_refuses_bad_input_and_writes_nothing(
        finished, tmp_path, monkeypatch, capsys, argv, message):
    monkeypatch.chdir(tmp_path)
    shutil.copytree(finished, "sweep")
    shutil.copytree(finished, "bare")
    (tmp_path / "bare" / "summary.csv").unlink()
    shutil.copytree(finished, "nofit")
    (tmp_path / "nofit" / "fit.json").write_text('{"series": [{"chosen": null}]}\n')
    shutil.copytree(finished, "nocols")
    summary = (tmp_path / "nocols" / "summary.csv").read_text().replace("q1_s", "first")
    (tmp_path / "nocols" / "summary.csv").write_text(summary)
    (tmp_path / "m.csv").write_text("x\n")
    before = listing(tmp_path)
    assert reproduction_report.main(argv) == 2
    assert message in one_error(capsys)
    assert listing(tmp_path) == before


# --------------------------------------------------------------------------------------
# A task that raises is still reported as one
# --------------------------------------------------------------------------------------
def test_a_task_failure_names_the_task():
    base = sweep_lib.config_module.load_config()
    task = sweep_lib.make_plan(base, (4,), 3, group_size=3).tasks()[0]
    failed = sweep_lib.TaskFailed(task, RuntimeError("boom"))
    assert str(failed) == "population 4, runs 0-2: RuntimeError: boom"
    assert not isinstance(failed, sweep_lib.ConfigError)
