"""Time a population sweep end to end; print a table and one JSON line.

    python benchmarks/bench_sweep.py                          # 5, 30, 100 robots x 4 runs
    python benchmarks/bench_sweep.py --populations 5 50 100 --runs 10 --workers 2
    python benchmarks/bench_sweep.py --quick                  # seconds: a near target

It runs the real sweep code (experiments/population_sweep.py's engine) into a
temporary folder (or --out), then reports wall time, runs per second,
simulated steps per second, the parallel speed-up actually achieved, and a
projection of the paper's full sweep (populations 5, 10, 20, ..., 100 x 100 runs)
from the measured mean wall time per run, interpolated over population.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

import config as config_module  # noqa: E402
from parameters import ConfigError  # noqa: E402
from experiments import population_sweep, sweep_lib  # noqa: E402

QUICK_SETS = ["target=[4.4, 8.0]", "route=[]"]


def build_parser():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--populations", type=int, nargs="+", default=[5, 30, 100])
    p.add_argument("--runs", type=int, default=4)
    p.add_argument("--workers", type=int, default=population_sweep.default_workers())
    p.add_argument("--max-time", type=float, help="simulated-time cap per run")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="NAME=VALUE")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--dask", metavar="ADDRESS", help="run on Dask ('local' or an address)")
    p.add_argument("--group-size", type=int, default=sweep_lib.DEFAULT_GROUP_SIZE,
                   help="runs per task (batched engine); 1 = one run at a time")
    p.add_argument("--quick", action="store_true",
                   help="near target and 20 s cap: a smoke test of the machinery, not the paper")
    p.add_argument("--out", help="keep the sweep folder here (default: a temporary folder)")
    p.add_argument("--progress", action="store_true", help="show the progress bar")
    return p


def projection(rows, elapsed: float) -> dict:
    """Project the paper's 1100-run sweep from measured per-run wall times."""
    pops = sorted({r["population"] for r in rows})
    mean_wall = [float(np.mean([r["wall_s"] for r in rows if r["population"] == n]))
                 for n in pops]
    busy = float(sum(r["wall_s"] for r in rows))
    speedup = busy / elapsed if elapsed > 0 else float("nan")
    paper = np.array(sweep_lib.PAPER_POPULATIONS, dtype=float)
    if len(pops) >= 2:
        per_run = np.interp(paper, pops, mean_wall)  # flat beyond the measured range
        covered = pops[0] <= paper[0] and pops[-1] >= paper[-1]
    else:
        per_run = np.full(len(paper), mean_wall[0])
        covered = False
    cpu_s = float(per_run.sum() * sweep_lib.PAPER_RUNS)
    return {"paper_sweep_cpu_s": cpu_s,
            "paper_sweep_wall_s": cpu_s / speedup if speedup > 0 else float("nan"),
            "measured_speedup": speedup,
            "projection_covers_5_to_100": bool(covered),
            "mean_wall_per_run_s": dict(zip(map(str, pops), mean_wall))}


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    sets = list(args.sets)
    overrides = {"seed": args.seed}
    if args.quick:
        sets = QUICK_SETS + sets
        overrides["max_time"] = 20.0
    if args.max_time is not None:
        overrides["max_time"] = args.max_time
    try:
        base = config_module.load_config(None, sets, overrides)
        plan = sweep_lib.make_plan(base, args.populations, args.runs, (), args.group_size)
        with tempfile.TemporaryDirectory(prefix="bench_sweep_") as tmp:
            out = Path(args.out) if args.out else Path(tmp) / "sweep"
            t0 = time.perf_counter()
            outcome = sweep_lib.execute(plan, out, workers=args.workers, dask=args.dask,
                                        quiet=not args.progress, command=sys.argv)
            elapsed = time.perf_counter() - t0
            _, rows = sweep_lib.read_results(out / "results.csv")
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if outcome.status != "complete":
        print(f"error: sweep {outcome.status}", file=sys.stderr)
        return 130
    steps = sum(r["steps"] for r in rows)
    report = {
        "benchmark": "sweep",
        "populations": list(plan.populations), "runs_per_population": plan.runs,
        "runs": len(rows), "new_runs": outcome.finished, "workers": args.workers,
        "executor": outcome.executor, "group_size": plan.group_size,
        "engine": sweep_lib.engine_name(base, plan.group_size),
        "max_time_s": base.max_time, "quick": args.quick,
        "wall_s": elapsed, "runs_per_s": outcome.finished / elapsed if elapsed else None,
        "sim_steps": steps, "steps_per_s": steps / elapsed if elapsed else None,
        "successes": sum(r["success"] for r in rows),
        "cpu_count": os.cpu_count(), "python": platform.python_version(),
        "numpy": np.__version__,
    }
    report.update(projection(rows, elapsed))
    # Only the paper's own scenario and time cap project the paper's sweep.
    report["projection_valid"] = not (args.quick or args.sets or args.max_time)
    print(f"{'population':>10} {'runs':>5} {'reached':>7} {'mean sim s':>10} "
          f"{'mean wall s':>11} {'ms/step':>8}")
    for n in plan.populations:
        sel = [r for r in rows if r["population"] == n]
        sim = np.mean([r["sim_time_s"] for r in sel])
        wall = np.mean([r["wall_s"] for r in sel])
        ms_step = 1000 * sum(r["wall_s"] for r in sel) / max(1, sum(r["steps"] for r in sel))
        print(f"{n:>10} {len(sel):>5} {sum(r['success'] for r in sel):>7} {sim:>10.1f} "
              f"{wall:>11.2f} {ms_step:>8.3f}")
    print(f"total: {len(rows)} runs in {elapsed:.1f} s wall ({report['runs_per_s']:.3f} runs/s, "
          f"{report['steps_per_s']:.0f} steps/s, speed-up {report['measured_speedup']:.2f} "
          f"on {args.workers} workers)")
    if report["projection_valid"]:
        cover = ("" if report["projection_covers_5_to_100"]
                 else " (extrapolated: flat outside the measured populations)")
        print(f"projected paper sweep (1100 runs): {report['paper_sweep_wall_s'] / 60:.1f} "
              f"min wall{cover}")
    else:
        print("projected paper sweep: not shown (--quick, --set or --max-time change the "
              "scenario)")
    print(json.dumps(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
