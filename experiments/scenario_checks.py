"""Which strategy solves which scenario of the library: every strategy on several seeds.

    python experiments/scenario_checks.py                       # the trap scenarios, a table
    python experiments/scenario_checks.py --scenarios maze wall_gap --seeds 1 2 3
    python experiments/scenario_checks.py --docs                # docs/scenarios/REPORT.md

Each run is one seeded run of the scenario file under ``experiments/scenarios/`` with
``--strategy`` set, capped at ``--max-time``. The table gives, per scenario and
strategy, the runs that reached the target, the median time to target, the median
number of robots in the target region at the end, and the safety figures (smallest
clearance to walls and obstacles, breaches). ``--docs`` writes it to
``docs/scenarios/REPORT.md``; nothing under ``docs/`` is written without it.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import warnings
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import cli  # noqa: E402
import flocking_sim as fs  # noqa: E402
import outputs  # noqa: E402
from navigation import STRATEGIES, strategy_names  # noqa: E402
from parameters import ConfigError, load_config  # noqa: E402
from experiments import sweep_lib  # noqa: E402

SCENARIOS = ROOT / "experiments" / "scenarios"
TRAPS = ("concave_trap", "narrow_passage")     # the potential field's hard cases
DOCS_OUT = ROOT / "docs" / "scenarios" / "REPORT.md"


def build_parser() -> argparse.ArgumentParser:
    p = cli.ArgumentParser(prog="scenario_checks.py",
                           description="Run every strategy on library scenarios, several "
                                       "seeds each, and print which solve which.")
    p.add_argument("--scenarios", nargs="+", default=list(TRAPS), metavar="NAME",
                   help="scenario names under experiments/scenarios/ (default: "
                        f"{' '.join(TRAPS)})")
    p.add_argument("--strategies", nargs="+", default=None, metavar="NAME",
                   help="strategies (default: every registered one with a target)")
    p.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5])
    p.add_argument("--max-time", type=float, default=400.0, metavar="SECONDS",
                   help="simulated-time cap per run (default 400)")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="override one config constant in every run (repeatable)")
    p.add_argument("--workers", type=int, default=sweep_lib.cpu_cores())
    p.add_argument("--docs", action="store_true", help=f"write {DOCS_OUT.relative_to(ROOT)}")
    return p


def _run(task) -> dict:
    scenario, strategy, seed, max_time, sets = task
    warnings.simplefilter("ignore")          # stall and route warnings: the table says it
    cfg = load_config(SCENARIOS / f"{scenario}.toml", sets,
                      overrides={"strategy": strategy, "max_time": max_time})
    summary = fs.run(cfg, seed=seed, record=False).summary
    return {"scenario": scenario, "strategy": strategy, "seed": seed,
            "robots": cfg.robots, **summary}


def table(rows: list[dict]) -> str:
    """The markdown table of ``rows`` (one per run), one line per scenario and strategy."""
    lines = ["| scenario | strategy | reached | median time (s) | median robots in region "
             "| min clearance (m) | breaches |", "|---|---|---|---|---|---|---|"]
    groups: dict = {}
    for r in rows:
        groups.setdefault((r["scenario"], r["strategy"]), []).append(r)
    for (scenario, strategy), rs in groups.items():
        times = [r["time_to_target_s"] for r in rs if r["success"]]
        median = f"{statistics.median(times):.1f}" if times else "-"
        region = statistics.median(r["robots_in_target_region"] for r in rs)
        lines.append(f"| {scenario} | {strategy} | {sum(r['success'] for r in rs)} of "
                     f"{len(rs)} | {median} | {region:g} of {rs[0]['robots']} | "
                     f"{min(r['min_clearance_m'] for r in rs):.3f} | "
                     f"{sum(r['violations'] for r in rs)} |")
    return "\n".join(lines) + "\n"


def _main(args) -> int:
    # Strategies with a target to reach (not "none" or "rendezvous": no success to count).
    tasks = [n for n in strategy_names() if STRATEGIES.entry(n).meta.get("task", True)]
    strategies = args.strategies or tasks
    for name in strategies:
        if name not in tasks:
            raise ConfigError(f"--strategies: {name!r} is not a strategy with a target to "
                              f"reach; choose from {', '.join(tasks)}")
    for name in args.scenarios:
        if not (SCENARIOS / f"{name}.toml").is_file():
            raise ConfigError(f"--scenarios: no scenario {name!r} in {SCENARIOS}")
    if args.max_time <= 0 or args.workers < 1 or not args.seeds:
        raise ConfigError("--max-time and --workers must be > 0, --seeds not empty")
    for name in args.scenarios:        # bad --set values: one error before any run
        load_config(SCENARIOS / f"{name}.toml", args.set)
    tasks = [(sc, st, seed, args.max_time, args.set) for sc in args.scenarios
             for st in strategies for seed in args.seeds]
    with ProcessPoolExecutor(args.workers) as pool:
        rows = list(pool.map(_run, tasks))
    text = table(rows)
    command = "python experiments/scenario_checks.py " + " ".join(sys.argv[1:])
    if args.docs:
        report = (f"# Which strategy solves which scenario\n\nMade by `{command.strip()}` "
                  f"(seeds {', '.join(map(str, args.seeds))}, runs capped at "
                  f"{args.max_time:g} s; the scenarios are in `experiments/scenarios/`).\n\n"
                  + text)
        DOCS_OUT.parent.mkdir(parents=True, exist_ok=True)
        outputs.atomic_write(DOCS_OUT, lambda tmp: Path(tmp).write_text(report), "report")
        print(f"wrote {DOCS_OUT.relative_to(ROOT)}")
    sys.stdout.write(text)
    return 0


def main(argv=None) -> int:
    return cli.run_main(_main, build_parser().parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
