"""Sweep engine: plan, per-run seeds, the unit of work, the results folder, executors.

A sweep is a :class:`Plan` (a base config, population sizes, runs per population and
optional ``--vary`` values of other config constants). It expands into :class:`Task`
objects, each a group of runs of one (vary values, population) cell, executed by
:func:`run_group`, the one place that simulates.

Run ``r`` of population ``n`` is seeded from ``numpy.random.SeedSequence(master_seed,
spawn_key=(n, r))`` alone, so results do not depend on the worker count, the order of
completion, the engine or on resuming, and every ``--vary`` value starts from the same
positions (common random numbers).

``results.csv`` gets one line per finished run, appended and fsynced as it arrives;
``meta.json`` holds the settings fingerprint, the full config and the sessions.
Rerunning the same command skips finished runs; a folder made with other settings is
refused; once every planned run is done, ``results.csv`` is rewritten atomically in key
order. An ``flock`` on ``.sweep.lock`` refuses a second sweep into the same folder. A
file that cannot be written (a full disk) ends the sweep with an :class:`OutputError`
naming it; the rows already written stay whole and the same command resumes.

Executors: in-process (``workers == 1``), a ``spawn`` process pool (one BLAS thread per
worker, restarted if a worker dies) or a Dask cluster (:class:`DaskCluster`) with task
retries. :meth:`Plan.check_memory` first refuses a sweep that cannot fit in memory.
"""

from __future__ import annotations

import contextlib
import csv
import ctypes
import functools
import io
import itertools
import json
import math
import os
import platform
import signal
import subprocess
import sys
import time
import warnings
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:  # the simulator's modules live at the repository root
    sys.path.insert(0, str(ROOT))

import cli  # noqa: E402
import config as config_module  # noqa: E402
import flocking_sim  # noqa: E402
import metrics  # noqa: E402
import resources  # noqa: E402
from parameters import Config, ConfigError  # noqa: E402

FORMAT = "flocking-sweep-1"
PAPER_POPULATIONS = (5, 10, 20, 30, 40, 50, 60, 70, 80, 90, 100)
PAPER_RUNS = 100
DEFAULT_GROUP_SIZE = 0      # runs per task (0 = auto_group_size); batched, written per group
METRICS_EVERY = 100         # record flocking metrics every 100 steps (1 s at dt 0.01)
BOOKKEEPING_BYTES_PER_RUN = 2048    # [bytes] per planned run in the sweep's own process (its
                                    # key, task entry, seed and typed row), with a margin
WORKERS_PER_CORE = 4        # --workers above this many per CPU core is refused
SEEDING = ("numpy.random.SeedSequence(master_seed, spawn_key=(population, run))"
           ".generate_state(1, uint64) >> 1; the same for every --vary value")
KEY_COLUMNS = ("population", "run")
RESULT_COLUMNS = (
    "seed", "success", "censored", "time_to_target_s", "first_arrival_s",
    "centroid_arrival_s", "fraction_arrival_s", "all_arrived_s", "robots_in_target_region",
    "sim_time_s", "steps", "min_separation_m", "min_clearance_m", "violations",
    "interventions", "mean_order", "final_order", "transit_order",
    "transit_turning_within_limit", "max_fragments", "final_fragments", "max_cohesion_radius_m", "min_connectivity", "final_connectivity",
    "final_algebraic_connectivity", "final_deviation_energy", "final_velocity_mismatch",
    "wall_s",
)
FLOCK_COLUMNS = ("mean_order", "final_order", "transit_order", "transit_turning_within_limit",
                 "max_fragments", "final_fragments", "max_cohesion_radius_m",
                 "min_connectivity", "final_connectivity", "final_algebraic_connectivity",
                 "final_deviation_energy",
                 "final_velocity_mismatch")   # from the metrics recorder, not the run summary
INT_COLUMNS = {"population", "run", "seed", "steps", "violations", "interventions",
               "max_fragments", "final_fragments", "robots_in_target_region"}
BOOL_COLUMNS = {"success", "censored"}
# Variables that must stay at one thread in each worker process.
ONE_THREAD_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
                  "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS")


# Pair-matrix entries per batch that auto_group_size aims at: a batch steps until its
# longest run ends, and in that tail few runs share the cost of a step, so bigger
# batches are faster, until their (B, n, n) matrices outgrow the caches.
GROUP_PAIR_ENTRIES = 500_000


def auto_group_size(population: int) -> int:
    """Runs per task when --group-size is 0: about ``GROUP_PAIR_ENTRIES`` pair entries
    per batch (100 runs up to 70 robots, 50 at 100), at most 100 runs, at least 4."""
    return max(4, min(100, GROUP_PAIR_ENTRIES // max(1, population) ** 2))


def even_groups(runs: list, size: int) -> list:
    """``runs`` cut into the fewest groups of at most ``size``, as equal as can be
    (100 runs at size 33 give 25 + 25 + 25 + 25, not 33 + 33 + 33 + 1: a lone last
    run would step at single-run speed).

    Examples
    --------
    >>> [len(g) for g in even_groups(list(range(100)), 33)]
    [25, 25, 25, 25]
    >>> [len(g) for g in even_groups(list(range(7)), 3)]
    [3, 2, 2]
    """
    count = -(-len(runs) // size)
    base, extra = divmod(len(runs), max(count, 1))    # the first ``extra`` get one more
    starts = [k * base + min(k, extra) for k in range(count + 1)]
    return [runs[a:b] for a, b in zip(starts, starts[1:])]


class SweepError(ConfigError):
    """A sweep cannot start or go on as asked; the message says why (CLI: exit 2)."""


class OutputError(SweepError):
    """A file of the results folder could not be written (a full disk, a read-only
    folder); the message names the file and the OS error."""


class TaskFailed(Exception):
    """A task raised: a bug in a run, not bad input. ``task`` is the :class:`Task`,
    ``__cause__`` the exception it raised."""

    def __init__(self, task: "Task", exc: BaseException):
        runs = task.runs
        span = f"run {runs[0]}" if len(runs) == 1 else f"runs {runs[0]}-{runs[-1]}"
        super().__init__(f"population {task.population}, {span}: "
                         f"{type(exc).__name__}: {exc}")
        self.task = task


def cpu_cores() -> int:
    """CPU cores this process may run on (its affinity mask where the OS has one)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not on Linux
        return max(1, os.cpu_count() or 1)


def check_path_options(options) -> None:
    """Raise SweepError for an empty path among ``options``, (name, value) pairs
    (None: not given). An empty path is refused, not read as the current folder."""
    for name, value in options:
        if value is not None and not str(value).strip():
            raise SweepError(f"{name}: the path is empty")


# --------------------------------------------------------------------------------------
# Seeds and values
# --------------------------------------------------------------------------------------
def run_seed(master_seed: int, population: int, run: int) -> int:
    """The seed of run ``run`` of population ``population``: a 63-bit integer.

    Examples
    --------
    >>> run_seed(0, 5, 0) == run_seed(0, 5, 0) != run_seed(0, 5, 1)
    True
    """
    seq = np.random.SeedSequence(int(master_seed), spawn_key=(int(population), int(run)))
    return int(seq.generate_state(1, dtype=np.uint64)[0] >> np.uint64(1))


def value_text(value) -> str:
    """Canonical text of a config value, as written in the CSV key columns."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return json.dumps(config_module._plain(tuple(value)))
    return str(value)


def split_values(text: str) -> list[str]:
    """Split ``v1,v2,...`` at commas outside brackets and quotes: ``[1,2],[3,4]`` -> 2."""
    items, depth, quote, start = [], 0, None, 0
    for i, ch in enumerate(text):
        if quote:
            if ch == quote:
                quote = None
        elif ch in "\"'":
            quote = ch
        elif ch in "[{(":
            depth += 1
        elif ch in "]})":
            depth -= 1
        elif ch == "," and depth == 0:
            items.append(text[start:i])
            start = i + 1
    items.append(text[start:])
    return [item.strip() for item in items]


def parse_vary(assignment: str, base: Config) -> tuple[str, tuple]:
    """Parse ``--vary NAME=v1,v2,...`` into ``(field name, coerced values)``.

    Each value is read as for ``--set`` and checked by building the config with it.
    """
    if "=" not in assignment:
        raise SweepError(f"--vary {assignment}: expected NAME=v1,v2,...")
    raw_name, text = assignment.split("=", 1)
    name = raw_name.strip().lower().replace("-", "_")
    if name in ("robots", "population"):
        raise SweepError(f"--vary {raw_name}: population is swept by --populations")
    if name == "seed":
        raise SweepError("--vary seed: every run already has its own seed; set the master "
                         "seed with --seed")
    values = []
    for item in split_values(text):
        if not item:
            raise SweepError(f"--vary {assignment}: empty value")
        key, value = config_module.parse_set(f"{raw_name}={item}")
        try:
            cfg = base.replace(**{key: value})
        except ConfigError as exc:
            raise SweepError(f"--vary {raw_name}: {exc}") from None
        values.append(getattr(cfg, name) if hasattr(cfg, name) else cfg.extras[name])
    if len({value_text(v) for v in values}) != len(values):
        raise SweepError(f"--vary {raw_name}: repeated value in {text}")
    return name, tuple(values)


# --------------------------------------------------------------------------------------
# The plan and its tasks
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Task:
    """A group of runs of one cell (vary values, population): the unit of work."""

    group: tuple            # (column name, value text) pairs, the --vary values
    cfg: Config             # with the group's values applied (run_group sets robots)
    population: int
    runs: tuple             # run indices
    seeds: tuple            # one seed per run


@dataclass(frozen=True)
class Plan:
    """What a sweep runs."""

    base: Config            # scenario, --set values, strategy, time cap, master seed
    populations: tuple
    runs: int               # runs per cell
    vary: tuple = ()        # (name, values) pairs
    group_size: int = DEFAULT_GROUP_SIZE    # runs per task

    @property
    def vary_names(self) -> tuple:
        return tuple(name for name, _ in self.vary)

    @property
    def columns(self) -> tuple:
        return self.vary_names + KEY_COLUMNS + RESULT_COLUMNS

    def groups(self) -> list[dict]:
        """Every combination of ``--vary`` values, as {name: value} (one empty dict if none)."""
        names = self.vary_names
        return [dict(zip(names, combo))
                for combo in itertools.product(*(values for _, values in self.vary))]

    def group_config(self, group: dict) -> Config:
        return self.base.replace(**group) if group else self.base

    def keys(self) -> list[tuple]:
        """Every planned run's key: (vary value texts..., population, run)."""
        return [tuple(value_text(v) for v in group.values()) + (n, r)
                for group in self.groups() for n in self.populations for r in range(self.runs)]

    def tasks(self, done=frozenset()) -> list[Task]:
        """Tasks for the runs whose keys are not in ``done``, largest populations first."""
        out = []
        for group in self.groups():
            cfg = self.group_config(group)
            labels = tuple((name, value_text(v)) for name, v in group.items())
            texts = tuple(text for _, text in labels)
            for n in self.populations:
                todo = [r for r in range(self.runs) if texts + (n, r) not in done]
                if self.group_size:
                    groups = [todo[i:i + self.group_size]
                              for i in range(0, len(todo), self.group_size)]
                else:
                    groups = even_groups(todo, auto_group_size(n))
                for runs in groups:
                    seeds = tuple(run_seed(self.base.seed, n, r) for r in runs)
                    out.append(Task(labels, cfg, n, tuple(runs), seeds))
        # Longest first keeps the tail of the sweep short; results do not depend on it.
        out.sort(key=lambda t: -t.population)
        return out

    def settings(self) -> dict:
        """Everything that decides a run's result; its hash is the folder's fingerprint.

        Populations, run counts and vary values only choose *which* runs exist,
        so a folder can be extended with more of them.
        """
        cfg = self.base.to_dict()
        for name in ("robots",) + self.vary_names:
            cfg.pop(name, None)
        return {"format": FORMAT, "config": cfg,
                "extras": json.loads(json.dumps(dict(self.base.extras), default=str)),
                "vary": list(self.vary_names), "metrics_every": METRICS_EVERY,
                "seeding": SEEDING}

    def fingerprint(self) -> str:
        import hashlib

        blob = json.dumps(self.settings(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(blob.encode()).hexdigest()

    def check_memory(self, workers: int = 1, available: int | None = None) -> None:
        """Refuse, before anything starts, a sweep that cannot fit in ``available``
        bytes (default ``resources.available_memory()``): this process holds
        ``BOOKKEEPING_BYTES_PER_RUN`` per planned run, and each of ``workers`` (0: a
        remote Dask cluster, only the bookkeeping is checked) steps one task,
        ``resources.run_bytes(population, sparse, runs in the task)``. Raises
        ConfigError naming the option and what would fit."""
        have = resources.available_memory() if available is None else available
        cells = math.prod(len(values) for _, values in self.vary) * len(self.populations)
        planned = cells * self.runs
        book = resources.BASE_BYTES + BOOKKEEPING_BYTES_PER_RUN * planned
        runs_fit = max(0, (have - resources.BASE_BYTES) // (BOOKKEEPING_BYTES_PER_RUN * cells))
        resources.check_fits(book, f"--runs {self.runs} ({planned} runs in all)",
                             f"about {runs_fit} runs per population fit", have)
        if workers < 1:
            return
        for group in self.groups():
            cfg = self.group_config(group)
            for n in self.populations:
                cell = cfg.replace(robots=n)
                sparse = flocking_sim.uses_sparse(cell)
                batch = (min(self.runs, self.group_size or auto_group_size(n))
                         if self.group_size != 1 and batch_engine(cell) else 1)
                task = resources.run_bytes(n, sparse, batch)
                if book + workers * task <= have:
                    continue
                if workers > 1 and book + task <= have:
                    hint = f"at most {(have - book) // task} --workers fit"
                else:
                    fits = n
                    while fits > 1 and book + workers * resources.run_bytes(
                            fits, sparse, batch) > have:
                        fits //= 2
                    hint = f"about {fits} robots fit"
                per = (f"{batch} run{'s' if batch > 1 else ''} per task"
                       + (f" x {workers} workers" if workers > 1 else ""))
                resources.check_fits(book + workers * task, f"--populations {n} ({per})",
                                     hint, have)

    def preflight(self) -> None:
        """Build every cell's world and place its first run's robots: fail fast, exit 2."""
        for group in self.groups():
            label = ", ".join(f"{k}={value_text(v)}" for k, v in group.items())
            try:
                cfg = self.group_config(group)
                flocking_sim.make_world(cfg)
            except ConfigError as exc:
                raise SweepError(f"{label}: {exc}" if label else str(exc)) from None
            for n in self.populations:
                where = ", ".join(([label] if label else []) + [f"population {n}"])
                try:
                    cell = cfg.replace(robots=n)
                    world = flocking_sim.make_world(cell)
                    rng = np.random.default_rng(run_seed(self.base.seed, n, 0))
                    flocking_sim.place_robots(cell, world, rng)
                except ConfigError as exc:
                    raise SweepError(f"{where}: {exc}") from None


def make_plan(base: Config, populations=PAPER_POPULATIONS, runs: int = PAPER_RUNS,
              vary=(), group_size: int = DEFAULT_GROUP_SIZE) -> Plan:
    """Check the sweep's shape and build its :class:`Plan`."""
    for n in populations:
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise SweepError(f"--populations: each population must be an integer >= 1, "
                             f"got {n!r}")
    pops = sorted({int(n) for n in populations})
    if not pops:
        raise SweepError("--populations: give at least one population size")
    if runs < 1:
        raise SweepError(f"--runs: must be >= 1, got {runs}")
    if group_size < 0:
        raise SweepError(f"--group-size: must be >= 0 (0 = auto), got {group_size}")
    names = [name for name, _ in vary]
    if len(set(names)) != len(names):
        raise SweepError(f"--vary: a name is given twice ({', '.join(names)})")
    return Plan(base, tuple(pops), int(runs), tuple(vary), int(group_size))


# --------------------------------------------------------------------------------------
# The unit of work
# --------------------------------------------------------------------------------------
def batch_engine(cfg: Config):
    """The batched engine's ``run_batch`` if it can run ``cfg``, else None."""
    import batch

    return batch.run_batch if batch.batch_supported(cfg) else None


def engine_name(cfg: Config, group_size: int) -> str:
    return ("batched (batch.run_batch)" if group_size != 1 and batch_engine(cfg) is not None
            else "single runs (flocking_sim.run)")


def run_group(cfg: Config, population: int, run_indices, seeds) -> list[dict]:
    """Simulate runs ``run_indices`` (with ``seeds``, one each) of ``cfg`` with
    ``population`` robots; one row per run, keyed by ``KEY_COLUMNS + RESULT_COLUMNS``.

    More than one run go to the batched engine when it supports the scenario, else
    one by one through ``flocking_sim.run``: the same rows for the same seeds, but
    for ``wall_s`` (in a batch, the batch's wall time shared out over its runs).
    """
    cfg = cfg.replace(robots=int(population))
    seeds = [int(s) for s in seeds]
    recorders = [metrics.MetricsRecorder(cfg, every=METRICS_EVERY) for _ in seeds]
    run_batch = batch_engine(cfg) if len(seeds) > 1 else None
    if run_batch is not None:
        # The recorders sample every METRICS_EVERY steps and keep the last state: the
        # batch need not call them in between.
        results = run_batch(cfg, seeds, record=False, on_step=recorders,
                            on_step_every=METRICS_EVERY)
    else:
        results = [flocking_sim.run(cfg, seed=seed, record=False, on_step=recorder)
                   for seed, recorder in zip(seeds, recorders)]
    return [result_row(population, run, seed, result.summary, recorder.summary())
            for run, seed, result, recorder in zip(run_indices, seeds, results, recorders)]


def result_row(population, run, seed, summary: dict, flock: dict) -> dict:
    """One results.csv row from a run summary and its metrics summary.

    A run that hits the time cap is a failure whose time is censored: its
    ``time_to_target_s`` is the cap (the time it ran) and ``censored`` is true. A run
    without a task (strategy "none") has no success (an empty cell), is not censored
    and has no time to target.
    """
    success = summary["success"]
    if success is None:
        time_to_target = math.nan
    else:
        time_to_target = summary["time_to_target_s"] if success else summary["sim_time_s"]
    row = {"population": int(population), "run": int(run), "seed": int(seed),
           "success": success, "censored": success is False,
           "time_to_target_s": time_to_target}
    for name in RESULT_COLUMNS:
        if name not in row:
            row[name] = (flock if name in FLOCK_COLUMNS else summary)[name]
    return row


@functools.cache
def _limit_blas_threads() -> None:
    """One BLAS/OpenMP thread in this process (threadpoolctl if installed)."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # the environment variables set before spawning still apply
        return
    threadpool_limits(1)


_PARENT_PID = None      # the sweep's process, in a pool worker (set by _init_pool_worker)
PR_SET_PDEATHSIG = 1    # prctl option: the signal this process gets when its parent dies


def _init_pool_worker(parent_pid: int | None = None) -> None:
    """Set up a pool worker: it ends when the sweep's process ``parent_pid`` (default:
    its parent now) dies, leaves Ctrl-C to it, steps with one BLAS thread and prints
    warnings as one line, as on the command line.

    On Linux the kernel sends SIGKILL at the parent's death (``prctl
    PR_SET_PDEATHSIG``); elsewhere :func:`run_task` checks the parent between
    tasks. A worker holds nothing to clean up: its results go to the parent.
    """
    global _PARENT_PID
    _PARENT_PID = os.getppid() if parent_pid is None else parent_pid
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL),
                                                    0, 0, 0)
    if os.getppid() != _PARENT_PID:     # the parent died before the signal was set
        os._exit(1)
    signal.signal(signal.SIGINT, signal.SIG_IGN)    # Ctrl-C reaches the process group
    _limit_blas_threads()
    warnings.showwarning = cli.show_warning


def run_task(task: Task) -> list[dict]:
    """Execute one task in any process: its rows, with the group's vary columns."""
    if _PARENT_PID is not None and os.getppid() != _PARENT_PID:
        os._exit(1)                     # orphaned: nobody will read the rows
    _limit_blas_threads()
    return [{**dict(task.group), **row}
            for row in run_group(task.cfg, task.population, task.runs, task.seeds)]


# --------------------------------------------------------------------------------------
# CSV cells
# --------------------------------------------------------------------------------------
def format_cell(value) -> str:
    """CSV text of a value: bools 1/0, floats round-trip exact, NaN and None empty."""
    if value is None:
        return ""
    if isinstance(value, (bool, np.bool_)):
        return "1" if value else "0"
    if isinstance(value, (float, np.floating)):
        value = float(value)
        return "" if math.isnan(value) else repr(value)
    return str(value)


def csv_text(lines) -> str:
    """CSV text of ``lines`` (each a sequence of cells), every line ending in "\\n"."""
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerows(lines)
    return buf.getvalue()


def parse_cell(name: str, text: str):
    """Inverse of :func:`format_cell` for a results.csv column."""
    if name in BOOL_COLUMNS:
        return None if text == "" else text == "1"
    if name in INT_COLUMNS:
        return int(text)
    if name in RESULT_COLUMNS:
        return float(text) if text != "" else math.nan
    return text  # vary columns stay as canonical text


def read_results(path, expect_columns=None) -> tuple[list[str], list[dict]]:
    """Read results.csv: (header, rows with typed values). Raises SweepError if malformed."""
    path = Path(path)
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            records = list(csv.reader(fh))
    except UnicodeDecodeError:
        raise SweepError(f"{path}: not a text file") from None
    except csv.Error as exc:
        raise SweepError(f"{path}: not a CSV file ({exc})") from None
    except OSError as exc:
        raise SweepError(f"{path}: cannot read: {exc.strerror or exc}") from None
    if not records:
        return list(expect_columns or ()), []
    header = records[0]
    missing = [c for c in KEY_COLUMNS + RESULT_COLUMNS if c not in header]
    if missing:
        raise SweepError(f"{path}: not a sweep results file (missing column "
                         f"{', '.join(missing)})")
    if expect_columns is not None and tuple(header) != tuple(expect_columns):
        raise SweepError(f"{path}: columns differ from this sweep's ({', '.join(header)})")
    rows = []
    for line_no, record in enumerate(records[1:], start=2):
        if not record:
            continue
        if len(record) != len(header):
            raise SweepError(f"{path}:{line_no}: expected {len(header)} values, got "
                             f"{len(record)}")
        row = {}
        for name, text in zip(header, record):
            try:
                row[name] = parse_cell(name, text)
            except ValueError:
                raise SweepError(f"{path}:{line_no}: {name}: not a number: {text!r}") from None
        # A sweep writes a time for every run with a task (success true or false).
        if row["success"] is not None and not math.isfinite(row["time_to_target_s"]):
            raise SweepError(f"{path}:{line_no}: time_to_target_s: not a finite number")
        rows.append(row)
    return header, rows


def row_key(row: dict, vary_names) -> tuple:
    return tuple(str(row[name]) for name in vary_names) + (int(row["population"]),
                                                            int(row["run"]))


def _sort_key(key: tuple) -> tuple:
    def part(v):
        if isinstance(v, int):
            return (0, v, "")
        try:
            return (0, float(v), "")
        except ValueError:
            return (1, 0.0, v)
    return tuple(part(v) for v in key)


# --------------------------------------------------------------------------------------
# The results folder
# --------------------------------------------------------------------------------------
def _now() -> str:
    return datetime.now(timezone.utc).astimezone().isoformat(timespec="seconds")


def git_commit(root: Path = ROOT) -> dict:
    """The project's commit and whether tracked files have uncommitted changes."""
    def git(*args):
        out = subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True,
                             timeout=10)
        return out.stdout.strip() if out.returncode == 0 else None
    try:
        commit = git("rev-parse", "HEAD")
        dirty = git("status", "--porcelain", "--untracked-files=no")
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "dirty": None}
    return {"commit": commit, "dirty": None if dirty is None else bool(dirty)}


def package_versions(extra=()) -> dict:
    from importlib import metadata

    out = {"python": platform.python_version(), "platform": platform.platform()}
    for name in ("numpy", "scipy", "matplotlib", "tqdm", "threadpoolctl") + tuple(extra):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def _atomic_write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file and a rename: ``path`` is
    either its old or its new content. Raises OutputError naming ``path``."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.partial-{os.getpid()}")
    try:
        with open(tmp, "w", newline="", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        raise OutputError(f"{path}: cannot write: {exc.strerror or exc}") from None
    finally:
        with contextlib.suppress(OSError):
            tmp.unlink()


def _flatten(d, prefix=""):
    """Nested dicts as one, their keys joined by dots: {"a": {"b": 1}} -> {"a.b": 1}."""
    out = {}
    for k, v in d.items():
        out.update(_flatten(v, f"{prefix}{k}.") if isinstance(v, dict) else {prefix + k: v})
    return out


def _differences(old: dict, new: dict, limit: int = 3) -> str:
    a, b = _flatten(old), _flatten(new)
    diffs = []
    for key in sorted(set(a) | set(b)):
        was, now = a.get(key, "<unset>"), b.get(key, "<unset>")
        if was != now:
            diffs.append(f"{key.removeprefix('config.')} {json.dumps(was)} -> {json.dumps(now)}")
    more = f" and {len(diffs) - limit} more" if len(diffs) > limit else ""
    return "; ".join(diffs[:limit]) + more


class ResultsFolder:
    """The output folder of one sweep: results.csv, meta.json, a lock.

    Use as ``folder.open(...)``, then ``folder.append(rows)`` per finished task,
    then ``folder.close(status)``. A session's status in meta.json is
    ``running``, then ``complete``, ``partial``, ``interrupted`` or ``failed``; a
    session found ``running`` by the next open (it was killed, or could not
    record its end) becomes ``unfinished``.
    """

    RESULTS = "results.csv"
    META = "meta.json"
    LOCK = ".sweep.lock"

    def __init__(self, path, plan: Plan):
        self.path = Path(path)
        self.plan = plan
        self.results_path = self.path / self.RESULTS
        self.meta_path = self.path / self.META
        self.meta: dict = {}
        self.done: set = set()
        self._fd = None     # results.csv, opened for appending
        self._lock = None
        self._session: dict = {}

    # -- opening ---------------------------------------------------------------------
    def check(self, meta: bool = True) -> None:
        """Refuse a folder this plan must not write to (with ``meta``, also one whose
        meta.json or files do not fit the plan); reads only, creates nothing."""
        if self.path.exists() and not self.path.is_dir():
            raise SweepError(f"--out {self.path}: exists and is not a folder")
        if meta and self.path.is_dir():
            self._check_meta()

    def open(self, command=None, executor: str = "", extra_versions=()) -> None:
        """Create or resume the folder; ``done`` then holds the keys of finished runs."""
        self.check(meta=False)
        try:
            self.path.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise SweepError(f"--out {self.path}: cannot create folder: "
                             f"{exc.strerror or exc}") from None
        try:
            self._acquire_lock()
            try:
                self._check_meta()
                self.done = self._recover_results()
                self._start_session(command, executor, extra_versions)
                self._fd = os.open(self.results_path, os.O_WRONLY | os.O_APPEND | os.O_CREAT,
                                   0o644)
                if os.fstat(self._fd).st_size == 0:     # new (or empty): write the header
                    self._write_line(self.plan.columns)
            except BaseException:
                self._close_results()
                self._release_lock()
                raise
        except OSError as exc:
            raise OutputError(f"{exc.filename or self.path}: cannot write: "
                              f"{exc.strerror or exc}") from None

    def _acquire_lock(self) -> None:
        try:
            import fcntl
        except ImportError:  # pragma: no cover - no advisory locks on this platform
            return
        path = self.path / self.LOCK
        while True:
            fh = open(path, "a+")
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                fh.close()
                raise SweepError(f"--out {self.path}: another sweep is writing to this "
                                 f"folder right now") from None
            # A sweep that ended between our open and flock has removed the file we
            # locked; only the lock on the file under the name counts.
            try:
                if os.path.samestat(os.fstat(fh.fileno()), os.stat(path)):
                    break
            except FileNotFoundError:
                pass
            fh.close()
        with contextlib.suppress(OSError):      # the pid is for people, not for the lock
            fh.seek(0)
            fh.truncate()
            fh.write(f"{os.getpid()}\n")
            fh.flush()
        self._lock = fh

    def _release_lock(self) -> None:
        if self._lock is not None:
            # Removed while still locked, so no other sweep can hold a lock on it.
            with contextlib.suppress(OSError):
                os.unlink(self.path / self.LOCK)
            self._lock.close()  # closing the file releases the flock
            self._lock = None

    def _close_results(self) -> None:
        if self._fd is not None:
            with contextlib.suppress(OSError):  # every line was fsynced as written
                os.close(self._fd)
            self._fd = None

    def _check_meta(self) -> None:
        fingerprint = self.plan.fingerprint()
        if self.meta_path.exists():
            try:
                meta = json.loads(self.meta_path.read_text(encoding="utf-8"))
            except (OSError, ValueError) as exc:
                raise SweepError(f"{self.meta_path}: unreadable ({exc}); not resuming") from None
            if not isinstance(meta, dict):
                raise SweepError(f"{self.meta_path}: not a {FORMAT} folder (not a JSON "
                                 f"object)")
            if meta.get("format") != FORMAT:
                raise SweepError(f"{self.meta_path}: not a {FORMAT} folder "
                                 f"(format {meta.get('format')!r})")
            if meta.get("fingerprint") != fingerprint:
                diff = _differences(meta.get("settings", {}), self.plan.settings())
                raise SweepError(f"--out {self.path}: made with different settings ({diff}); "
                                 f"use another --out or remove the folder")
            self.meta = meta
            return
        foreign = sorted(p.name for p in self.path.iterdir()
                         if p.name not in {self.LOCK} and not p.name.startswith("."))
        if foreign:
            raise SweepError(f"--out {self.path}: folder is not empty and has no meta.json "
                             f"(found {', '.join(foreign[:3])}); use a new folder")
        self.meta = {}

    def _recover_results(self) -> set:
        """Drop a torn last line left by a crash, then read the finished keys."""
        path = self.results_path
        if not path.exists():
            return set()
        with open(path, "rb+") as fh:
            data = fh.read()
            if data and not data.endswith(b"\n"):
                fh.truncate(data.rfind(b"\n") + 1)  # a torn line is a run in flight
        _, rows = read_results(path, expect_columns=self.plan.columns)
        return {row_key(row, self.plan.vary_names) for row in rows}

    def _start_session(self, command, executor, extra_versions) -> None:
        plan = self.plan
        meta = self.meta or {
            "format": FORMAT, "fingerprint": plan.fingerprint(), "settings": plan.settings(),
            "config": plan.base.to_dict(), "master_seed": plan.base.seed, "seeding": SEEDING,
            "started": _now(), "sessions": [],
        }
        meta["plan"] = {
            "populations": list(plan.populations), "runs": plan.runs,
            "vary": {name: [value_text(v) for v in values] for name, values in plan.vary},
            "group_size": plan.group_size, "planned_runs": len(plan.keys()),
        }
        meta["git"] = git_commit()
        meta["versions"] = package_versions(extra_versions)
        for session in meta["sessions"]:
            # This process holds the lock, so a session still "running" ended without
            # recording it (killed, or its last write failed).
            if session.get("status") == "running":
                session["status"] = "unfinished"
        self._session = {
            "started": _now(), "finished": None, "status": "running",
            "command": list(command) if command is not None else None,
            "executor": executor,
            "engine": engine_name(plan.base.replace(robots=max(plan.populations)),
                                  plan.group_size),
            "git_commit": meta["git"]["commit"],
            "runs_done_before": len(self.done), "runs_finished": 0,
        }
        meta["sessions"].append(self._session)
        meta.update(status="running", finished=None)
        self.meta = meta
        self._write_meta()

    def _write_meta(self) -> None:
        _atomic_write_text(self.meta_path, json.dumps(self.meta, indent=2) + "\n")

    # -- writing ---------------------------------------------------------------------
    def _write_line(self, cells) -> None:
        """Append one CSV line and fsync it. If the write fails (a full disk), the
        part of the line that reached the file is cut off again, so the file keeps
        whole lines only, and OutputError names the file."""
        data = memoryview(csv_text([cells]).encode("utf-8"))
        start = os.fstat(self._fd).st_size
        try:
            while data:     # one write per line (a crash tears at most one) unless short
                data = data[os.write(self._fd, data):]
            os.fsync(self._fd)
        except OSError as exc:
            with contextlib.suppress(OSError):
                os.ftruncate(self._fd, start)
            raise OutputError(f"{self.results_path}: cannot write: "
                              f"{exc.strerror or exc}") from None

    def append(self, rows) -> None:
        """Append finished rows, skipping keys already present."""
        for row in rows:
            key = row_key(row, self.plan.vary_names)
            if key not in self.done:
                self._write_line([format_cell(row[c]) for c in self.plan.columns])
                self.done.add(key)
                self._session["runs_finished"] += 1

    @property
    def runs_finished(self) -> int:
        """Runs appended by this session."""
        return self._session.get("runs_finished", 0)

    def complete(self) -> bool:
        return set(self.plan.keys()) <= self.done

    def close(self, status: str) -> None:
        """Close results.csv, sort it if the plan is complete, record the session's
        end in meta.json, remove the lock.

        Raises OutputError if results.csv cannot be sorted or meta.json written
        (a full disk). results.csv then still holds every finished row, unsorted,
        and meta.json records the session as ``failed`` or, if it could not be
        written either, still ``running`` (the next open makes it ``unfinished``):
        the same command resumes.
        """
        self._close_results()
        errors = []
        try:
            if status == "complete":
                try:
                    self._rewrite_sorted()
                except OutputError as exc:
                    errors.append(exc)
                    status = "failed"
            self._session.update(finished=_now(), status=status)
            if errors:
                self._session["error"] = str(errors[0])
            self.meta.update(status=status, finished=self._session["finished"])
            try:
                self._write_meta()
            except OutputError as exc:
                errors.append(exc)
        finally:
            self._release_lock()
        if len(errors) == 2:
            raise OutputError(f"{errors[0]} (and {self.meta_path.name} not updated)")
        if errors:
            raise errors[0]

    def _rewrite_sorted(self) -> None:
        header, rows = read_results(self.results_path, expect_columns=self.plan.columns)
        # Reversed, so that the first row of a repeated key is the one kept.
        unique = {row_key(row, self.plan.vary_names): row for row in reversed(rows)}
        lines = [[format_cell(unique[key][c]) for c in header]
                 for key in sorted(unique, key=_sort_key)]
        _atomic_write_text(self.results_path, csv_text([header] + lines))


# --------------------------------------------------------------------------------------
# Executors: each yields (task, get) as tasks finish; get() returns the task's rows or
# raises what the task raised (the serial one is a generator in execute)
# --------------------------------------------------------------------------------------
@contextlib.contextmanager
def one_blas_thread_env():
    """Processes started inside this block get one BLAS/OpenMP thread."""
    saved = {name: os.environ.get(name) for name in ONE_THREAD_ENV}
    os.environ.update({name: "1" for name in ONE_THREAD_ENV})
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


def stop_pool(executor, kill: bool) -> None:
    """Shut a process pool down: waiting for its tasks, or (``kill``, after an error or
    an interrupt) cancelling those not started and terminating its workers."""
    if not kill:
        executor.shutdown(wait=True)
        return
    processes = list(getattr(executor, "_processes", {}).values())
    executor.shutdown(wait=False, cancel_futures=True)
    for proc in processes:  # runs in flight are lost anyway; do not wait for them
        if proc.is_alive():
            proc.terminate()
    for proc in processes:
        proc.join(timeout=5)


def pool_results(tasks, workers: int, retries: int = 2, task_fn=run_task):
    """Run the tasks on a local process pool; restart it if a worker process dies.

    Each task runs through ``task_fn`` (Task -> rows), which must be picklable: a
    module-level function or a ``functools.partial`` of one. A pool whose worker
    dies fails every task in flight; those tasks go to a new pool, at most
    ``retries`` times per sweep.
    """
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    pending = {id(t): t for t in tasks}
    restarts = 0
    context = multiprocessing.get_context("spawn")  # fresh interpreters read the env below
    with one_blas_thread_env():
        while pending:
            executor = ProcessPoolExecutor(max_workers=min(workers, len(pending)),
                                           mp_context=context,
                                           initializer=_init_pool_worker,
                                           initargs=(os.getpid(),))
            kill = True
            try:
                futures = {executor.submit(task_fn, t): t for t in pending.values()}
                broken = None
                for fut in as_completed(futures):
                    error = fut.exception()
                    if isinstance(error, BrokenProcessPool):
                        broken = broken or error
                    elif broken is None or error is None:   # after a crash, failures retry
                        del pending[id(futures[fut])]
                        yield futures[fut], fut.result
                if broken is not None:
                    restarts += 1
                    if restarts > retries:
                        raise SweepError(f"worker processes died {restarts} times "
                                         f"(last: {broken}); finished runs are kept, rerun "
                                         f"the same command to resume") from None
                else:
                    kill = False
            finally:
                stop_pool(executor, kill)


@contextlib.contextmanager
def _sigint_ignored():
    """Ignore SIGINT inside the block (main thread only), then restore the handler."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def require_dask() -> None:
    """Raise a SweepError saying how to install Dask if it is missing."""
    try:
        import distributed  # noqa: F401
    except ImportError:
        raise SweepError("--dask needs Dask distributed, an optional extra: "
                         "pip install -e '.[dask]'") from None


class DaskCluster:
    """A connection to a Dask cluster (``local`` starts a LocalCluster); close() ends it.

    Workers of a remote cluster must be able to import this repository's modules
    (run them with the repository on ``PYTHONPATH``, or install it with pip).
    """

    def __init__(self, address: str, workers: int):
        require_dask()
        import logging

        from distributed import Client, LocalCluster

        self.client = self.cluster = None
        with one_blas_thread_env():
            try:
                if address == "local":
                    # Worker processes started while SIGINT is ignored keep ignoring
                    # it: Ctrl-C reaches the whole process group, and only this
                    # process should act on it (by closing the cluster).
                    with _sigint_ignored():
                        self.cluster = LocalCluster(n_workers=workers, threads_per_worker=1,
                                                    processes=True, dashboard_address=None,
                                                    silence_logs=logging.ERROR)
                    self.client = Client(self.cluster)
                else:
                    self.client = Client(address, timeout="10s")
            except (OSError, TimeoutError, ValueError) as exc:
                self.close()
                raise SweepError(f"--dask {address}: cannot reach the scheduler "
                                 f"({exc})") from None

    def results(self, tasks, retries: int = 2, task_fn=run_task):
        """Submit every task to ``task_fn`` (retried ``retries`` times on failure);
        yield as they finish."""
        from distributed import as_completed

        futures = {}
        try:
            for task in tasks:
                key = f"flocking-run-{task.population}-{task.runs[0]}-{id(task):x}"
                futures[self.client.submit(task_fn, task, key=key, retries=retries,
                                           pure=False)] = task
            for fut in as_completed(futures):
                yield futures[fut], fut.result
        finally:
            with contextlib.suppress(Exception):
                self.client.cancel(list(futures))

    def close(self) -> None:
        for part in (self.client, self.cluster):
            if part is not None:
                with contextlib.suppress(Exception):
                    part.close()
        self.client = self.cluster = None


# --------------------------------------------------------------------------------------
# A whole sweep
# --------------------------------------------------------------------------------------
@dataclass
class Outcome:
    """What one invocation did."""

    status: str                 # "complete", "interrupted" (Ctrl-C) or "partial"
    planned: int                # runs in the plan
    done_before: int            # planned runs already in the folder
    finished: int               # runs finished by this invocation
    wall_s: float
    executor: str


def execute(plan: Plan, out, workers: int = 1, dask: str | None = None,
            quiet: bool = False, retries: int = 2, command=None,
            task_fn=run_task) -> Outcome:
    """Run the plan's unfinished runs into folder ``out``; resumable and crash-safe.

    Parameters
    ----------
    workers : int, processes (1 = in this process); with ``dask="local"``, workers
    dask : None, ``"local"`` or a scheduler address such as ``tcp://host:8786``
    retries : int, retries of failed tasks (Dask) or pool restarts (local)
    command : list of str, recorded in meta.json
    task_fn : what runs each task (Task -> rows, default :func:`run_task`); with a
        pool or Dask it must be picklable (see :func:`pool_results`)

    Returns an Outcome; a Ctrl-C ends with status ``"interrupted"`` after keeping
    every finished run. Raises SweepError (a ConfigError) for a sweep that cannot
    start as asked; OutputError when a file of the folder cannot be written, saying
    that the finished runs are kept; TaskFailed when a task raised.
    """
    check_path_options([("--out", out)])
    if dask is not None and not dask.strip():
        raise SweepError("--dask: the address is empty (a scheduler address or 'local')")
    if workers < 1:
        raise SweepError(f"--workers: must be >= 1, got {workers}")
    local = not dask or dask == "local"
    cores = cpu_cores()
    if local and workers > WORKERS_PER_CORE * cores:
        raise SweepError(f"--workers {workers}: more than {WORKERS_PER_CORE} per CPU core "
                         f"({cores} here); use at most {WORKERS_PER_CORE * cores}")
    if retries < 0:
        raise SweepError(f"--retries: must be >= 0, got {retries}")
    plan.check_memory(workers if local else 0)
    if dask:
        require_dask()
        executor = f"dask {dask}" + (f" ({workers} workers)" if dask == "local" else "")
    elif workers > 1:
        executor = f"process pool ({workers} workers)"
    else:
        executor = "in-process"
    plan.preflight()
    folder = ResultsFolder(out, plan)
    folder.check()                          # refuse a wrong folder before starting anything
    with contextlib.ExitStack() as stack:     # closes the cluster and the progress bar
        cluster = DaskCluster(dask, workers) if dask else None
        if cluster is not None:
            stack.callback(cluster.close)
        folder.open(command, executor, ("dask", "distributed") if dask else ())
        t0 = time.perf_counter()
        status, failure = "failed", None
        planned, done_before, successes = [], 0, 0
        try:        # from here on, every way out closes the folder
            planned = plan.keys()
            done_before = sum(key in folder.done for key in planned)
            tasks = plan.tasks(folder.done)
            from tqdm import tqdm

            bar = stack.enter_context(tqdm(
                total=len(planned), initial=done_before, unit="run", file=sys.stderr,
                disable=quiet, dynamic_ncols=True, smoothing=0.1, desc="sweep"))
            if cluster is not None and tasks:
                results = cluster.results(tasks, retries, task_fn)
            elif workers > 1 and len(tasks) > 1:
                results = pool_results(tasks, workers, retries, task_fn)
            else:
                results = ((task, functools.partial(task_fn, task)) for task in tasks)
            with contextlib.closing(results):
                for task, get in results:
                    try:
                        rows = get()
                    except Exception as exc:
                        raise TaskFailed(task, exc) from exc
                    folder.append(rows)
                    successes += sum(bool(r["success"]) for r in rows)
                    bar.set_postfix_str(f"n={task.population}, reached {successes}/"
                                        f"{folder.runs_finished}", refresh=False)
                    bar.update(len(rows))
            status = "complete" if folder.complete() else "partial"
        except KeyboardInterrupt:
            status = "interrupted"
        except BaseException as exc:
            failure = exc
        try:
            folder.close(status)
        except OutputError as exc:
            failure = failure or exc    # the first failure is the one to report
    if isinstance(failure, OutputError):
        raise OutputError(f"{failure}; the {len(folder.done)} finished runs are kept in "
                          f"{folder.results_path}, rerun the same command to resume") from None
    if failure is not None:
        raise failure
    return Outcome(status, len(planned), done_before, folder.runs_finished,
                   time.perf_counter() - t0, executor)
