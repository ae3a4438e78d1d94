"""The test suite's long checks in full: more seeds, longer runs, bigger swarms.

    python experiments/statistical_checks.py                     # every check
    python experiments/statistical_checks.py --only emergent lone_robot --out checks.md

``python -m pytest`` runs a cheap version of each check below (one to three seeds, the
shortest full runs); this script runs the same checks, the tests' own functions, on
every case listed here and writes a report, by default the repository's
``docs/checks/statistical_checks.md``: one table per check, one row per case, what was
measured and whether the check held. It needs the test extra (``pip install -e
'.[test]'``) and takes some minutes; it exits 1 if a check failed.
"""

from __future__ import annotations

import platform
import shlex
import sys
import traceback
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Callable

ROOT = Path(__file__).resolve().parent.parent
for path in (ROOT, ROOT / "tests"):
    if str(path) not in sys.path:
        sys.path.insert(0, str(path))

import cli  # noqa: E402
import config as config_module  # noqa: E402
from parameters import ConfigError  # noqa: E402
from experiments import sweep_lib  # noqa: E402

DOCS_OUT = ROOT / "docs" / "checks" / "statistical_checks.md"


@dataclass(frozen=True)
class Check:
    """One of the suite's checks run on more cases.

    ``run(case)`` runs the check on one case and returns the row's measured cells
    (an AssertionError, or any exception, is the case failing); ``columns`` name the
    case's cells, then the measured ones.
    """

    name: str
    title: str
    tests: str                  # the suite's tests that run the check
    suite: str                  # what the suite runs of it
    cases: list
    columns: tuple
    run: Callable


def _fmt(value, nested=False) -> str:
    """A table cell: floats to 3 decimals (NaN, None: -), sequences comma-separated
    (nested ones in brackets)."""
    if isinstance(value, float):
        return f"{value:.3f}".rstrip("0").rstrip(".") if value == value else "-"
    if isinstance(value, (list, tuple)):
        text = ", ".join(_fmt(v, nested=True) for v in value)
        return f"[{text}]" if nested else text
    return "-" if value is None else str(value)


# --------------------------------------------------------------------------------------
# The checks
# --------------------------------------------------------------------------------------
def _emergent(seed):
    import conftest
    import test_emergent as t

    cfg, result = conftest.run_quarter_start(30, seed)
    flock = t.measure_flock(cfg, result, seed)
    for test in (t.test_the_flock_reaches_the_target,
                 t.test_the_flock_is_one_group_until_it_reaches_the_target,
                 t.test_the_flock_is_ordered_in_transit, t.test_nothing_collides):
        test(flock)
    times = result.trajectory["t"][flock["samples"]]
    transit = (times >= t.TRANSIT_START) & (times <= flock["arrival"])
    return [flock["arrival"], int(flock["fragments"][times <= flock["arrival"]].max()),
            float(flock["order"][transit].mean())]


def _quarter_start(case):
    import conftest
    import test_sim

    s = test_sim.check_quarter_start_run(*conftest.run_quarter_start(*case))
    return [s["time_to_target_s"], s["min_separation_m"], s["violations"]]


def _random_start(case):
    import test_sim

    s = test_sim.check_random_start_run(*case)
    return [s["time_to_target_s"], s["min_separation_m"], s["violations"]]


def _strategy(case):
    import test_navigation

    strategy, where, seed = case
    overrides = {"robots": 20, "strategy": strategy, "seed": seed}
    cfg = (config_module.load_config(overrides=overrides) if where == "default"
           else test_navigation.scenario(where, **overrides))
    s = test_navigation.check_strategy_run(cfg)
    return [s["time_to_target_s"], s["violations"]]


def _grown_task(case):
    import test_scaled_route

    s = test_scaled_route.assert_grown_task_completes(*case)
    return [s["time_to_target_s"], s["violations"]]


def _batch(case):
    import test_batch

    robots, max_time, seeds = case
    results = test_batch.assert_batch_equals_single_runs(robots, max_time, list(seeds),
                                                         full=max_time == 600.0)
    return [[r.summary["steps"] for r in results]]


def _sampled_callbacks(seeds):
    import test_batch

    return [[r.summary["steps"] for r in test_batch.assert_sampled_callbacks_lose_nothing(
        list(seeds))]]


def _lone_robot(seed):
    import test_random_start

    return [test_random_start.check_lone_robot(seed)["time_to_target_s"]]


CHECKS = [
    Check("emergent", "The default task flocks: one group, ordered, arrives, no collision",
          "tests/test_emergent.py (every test)", "seeds 0 and 3", list(range(8)),
          ("seed", "time to target [s]", "fragments before arrival (max)",
           "mean transit order"), _emergent),
    Check("quarter_start", "From the quarter start: arrival, safety at every step, clockwise",
          "tests/test_sim.py::test_default_scenario_reaches_target_safely_at_every_step",
          "(5, 11) and (30, 0)",
          [(5, 11), (30, 0), (100, 3), (5, 1), (30, 1), (50, 1), (100, 1)],
          ("robots, seed", "time to target [s]", "min separation [m]", "violations"),
          _quarter_start),
    Check("random_start", "From random starts in E: arrival, safety at every step",
          "tests/test_sim.py::test_random_starts_in_e_reach_the_target_safely",
          "(5, 4), (30, 1) and (100, 2)",
          [(5, 4), (30, 1), (100, 2), (5, 0), (30, 0), (50, 0), (100, 0)],
          ("robots, seed", "time to target [s]", "min separation [m]", "violations"),
          _random_start),
    Check("strategies", "Every strategy reaches the target, 20 robots, nothing collides",
          "tests/test_navigation.py::test_each_strategy_reaches_the_target_in_the_default_"
          "scenario, ::test_planners_solve_the_wall_with_a_gap",
          "seed 0: waypoints, potential_field and dijkstra in the default scenario, astar "
          "at the wall with a gap (reactive: the random-start runs of tests/test_sim.py)",
          [(s, "default", seed) for seed in (0, 1, 2)
           for s in ("reactive", "waypoints", "potential_field", "dijkstra", "astar")]
          + [(s, "wall_gap", seed) for seed in (0, 1) for s in ("dijkstra", "astar")],
          ("strategy, scenario, seed", "time to target [s]", "violations"), _strategy),
    Check("grown_task", "The grown default task (config.scaled_overrides) is completed",
          "tests/test_scaled_route.py::test_the_default_strategy_completes_the_grown_task",
          "50 robots", [(50, 200.0), (100, 300.0), (300, 600.0)],
          ("robots, within [s]", "time to target [s]", "violations"), _grown_task),
    Check("batch_full_runs", "A batch gives bitwise the runs of its seeds run one by one",
          "tests/test_batch.py::test_batch_equals_single_runs_bitwise",
          "5 robots, full runs, seeds 14, 16, 34; 12 robots, 15 s, seeds 20-23 (and two "
          "short cases)",
          [(5, 600.0, (1, 2, 3, 4)), (5, 600.0, (14, 16, 34)),
           (12, 15.0, tuple(range(20, 28))), (12, 15.0, tuple(range(28, 36)))],
          ("robots, max time [s], seeds", "steps of each run"), _batch),
    Check("sampled_callbacks", "Callbacks every 25th step lose nothing for a recorder",
          "tests/test_batch.py::test_on_step_every_gives_a_sampling_recorder_the_same_rows",
          "6 robots, full runs, seeds 16, 9, 23", [(1, 2, 3), (16, 9, 23)],
          ("seeds", "steps of each run"), _sampled_callbacks),
    Check("lone_robot", "A lone robot 7 m from every landmark wanders, finds the route, "
          "arrives; without wandering it stays put",
          "tests/test_random_start.py::test_a_lone_robot_far_from_every_landmark_finds_the_"
          "route", "seed 4", list(range(8)), ("seed", "time to target [s]"), _lone_robot),
]
NAMES = [c.name for c in CHECKS]


# --------------------------------------------------------------------------------------
# Running and the report
# --------------------------------------------------------------------------------------
def run_check(check: Check, progress) -> list:
    """``[(case, cells or None, failure or None)]``, one per case."""
    rows = []
    for case in check.cases:
        progress(f"{check.name} {_fmt(case)} ... ")
        try:
            cells, failure = check.run(case), None
        except (KeyboardInterrupt, SystemExit):
            raise
        except BaseException as exc:        # the case failed (pytest.fail's is not an Exception)
            frame = traceback.extract_tb(exc.__traceback__)[-1]
            where = f"{Path(frame.filename).name}:{frame.lineno}"
            message = " ".join(str(exc).split())[:300]
            cells, failure = None, f"{type(exc).__name__} at {where}: {message}".strip()
        progress("ok\n" if failure is None else f"FAILED: {failure}\n")
        rows.append((case, cells, failure))
    return rows


def report(command: str, results: dict) -> str:
    """The Markdown report of ``results`` (check name -> rows of :func:`run_check`)."""
    git = sweep_lib.git_commit()
    commit = (git["commit"] or "unknown")[:12] + (" (uncommitted changes)" if git["dirty"]
                                                  else "")
    versions = ", ".join(f"{name} {metadata.version(name)}" for name in ("numpy", "scipy"))
    cases = sum(len(rows) for rows in results.values())
    failed = sum(f is not None for rows in results.values() for _, _, f in rows)
    lines = [
        "# Statistical checks",
        "",
        f"Made by `{command}` at commit {commit} (Python {platform.python_version()}, "
        f"{versions}).",
        "",
        "The test suite runs a cheap version of each check (the tests named below, on "
        "the cases each section names); this report runs the same test code on every "
        f"case of its tables. {cases - failed} of {cases} cases passed.",
    ]
    for check in CHECKS:
        if check.name not in results:
            continue
        lines += ["", f"## {check.name}: {check.title}", "",
                  f"Tests: `{check.tests}`. The suite runs {check.suite}.", "",
                  "| " + " | ".join(check.columns) + " | result |",
                  "|" + "---|" * (len(check.columns) + 1)]
        for case, cells, failure in results[check.name]:
            shown = [_fmt(c) for c in (cells or [None] * (len(check.columns) - 1))]
            result = "passed" if failure is None else "FAILED: " + failure.replace("|", "/")
            lines.append(f"| {_fmt(case)} | " + " | ".join(shown) + f" | {result} |")
        if check.name == "emergent":
            import test_emergent

            orders = [cells[2] for _, cells, f in results[check.name] if cells]
            if orders:
                lines += ["", f"Lowest mean transit order {min(orders):.3f}; the test's "
                              f"threshold (ORDER_THRESHOLD) is {test_emergent.ORDER_THRESHOLD}."]
    return "\n".join(lines) + "\n"


def build_parser():
    p = cli.ArgumentParser(prog="statistical_checks.py", description=__doc__.splitlines()[0])
    p.add_argument("--only", nargs="+", choices=NAMES, metavar="CHECK",
                   help="run only these checks: " + ", ".join(NAMES))
    p.add_argument("--out", metavar="FILE.md",
                   help=f"the report (default {DOCS_OUT.relative_to(ROOT)})")
    return p


def main(argv=None) -> int:
    """The command line; returns the exit code (2 with one ``error:`` line on bad input)."""
    command = shlex.join(["python", "experiments/statistical_checks.py",
                          *(sys.argv[1:] if argv is None else argv)])
    return cli.run_main(_main, build_parser().parse_args(argv), command)


def _main(args, command) -> int:
    sweep_lib.check_path_options([("--out", args.out)])
    out = Path(args.out) if args.out else DOCS_OUT
    if out.suffix != ".md":
        raise ConfigError(f"--out {out}: expected a .md file")
    if not out.parent.is_dir() and out != DOCS_OUT:
        raise ConfigError(f"--out {out}: folder {out.parent} does not exist")

    def progress(text):
        print(text, end="", file=sys.stderr, flush=True)

    results = {c.name: run_check(c, progress) for c in CHECKS
               if not args.only or c.name in args.only}
    out.parent.mkdir(parents=True, exist_ok=True)
    import outputs

    outputs.atomic_write(out, lambda tmp: Path(tmp).write_text(report(command, results),
                                                                encoding="utf-8"),
                         "report", ConfigError)
    print(f"wrote {out}")
    return 1 if any(f for rows in results.values() for _, _, f in rows) else 0


if __name__ == "__main__":
    sys.exit(main())
