"""Run-steps per second: batched replicates against one run at a time.

    python benchmarks/bench_batch.py                      # table + JSON on the last line
    python benchmarks/bench_batch.py --robots 5 20 100 --batch 64

For each population, B replicates are stepped together (batch.BatchRunner) and,
for comparison, one at a time (flocking_sim.step), from the same states, over the
same number of steps; the figure is wall time per run-step (median of repeats).
Set one BLAS thread (OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1) to measure per core.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import numpy as np  # noqa: E402

import batch  # noqa: E402
import config  # noqa: E402
import flocking_sim as fs  # noqa: E402


def scenario(n: int):
    overrides = {"robots": n, "max_time": 1e6}
    if n > 60:
        overrides["start_region"] = (0.4, 5.0, 5.4, 9.6)
    return config.load_config(overrides=overrides)


def per_run_step_batched(cfg, B: int, steps: int, repeats: int) -> list:
    out = []
    for r in range(repeats):
        runner = batch.BatchRunner(cfg, seeds=range(1000 * r, 1000 * r + B))
        for _ in range(20):
            runner.step()
        t0 = time.perf_counter()
        for _ in range(steps):
            runner.step()
        out.append((time.perf_counter() - t0) / (steps * B))
    return out


def per_run_step_single(cfg, steps: int, repeats: int) -> list:
    out = []
    world = fs.make_world(cfg)
    for r in range(repeats):
        rng = np.random.default_rng(r)
        state = fs.init_state(cfg, world, rng)
        for _ in range(20):
            state = fs.step(state, cfg, world, rng)
        t0 = time.perf_counter()
        for _ in range(steps):
            state = fs.step(state, cfg, world, rng)
        out.append((time.perf_counter() - t0) / steps)
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--robots", type=int, nargs="*", default=[5, 10, 20, 50, 100])
    p.add_argument("--batch", type=int, default=64, help="replicates per batch")
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--repeats", type=int, default=5)
    args = p.parse_args()
    rows = []
    for n in args.robots:
        cfg = scenario(n)
        B = args.batch if n <= 50 else max(4, args.batch // 4)
        b = per_run_step_batched(cfg, B, args.steps, args.repeats)
        s = per_run_step_single(cfg, args.steps * 2, args.repeats)
        rows.append({"robots": n, "batch": B,
                     "batched_us_per_run_step": 1e6 * statistics.median(b),
                     "single_us_per_run_step": 1e6 * statistics.median(s),
                     "speedup": statistics.median(s) / statistics.median(b)})
    print(f"{'robots':>7} {'batch':>6} {'batched us/run-step':>20} {'single us/step':>15} "
          f"{'speed-up':>9}")
    for r in rows:
        print(f"{r['robots']:7d} {r['batch']:6d} {r['batched_us_per_run_step']:20.1f} "
              f"{r['single_us_per_run_step']:15.1f} {r['speedup']:9.2f}")
    print(json.dumps({"machine": platform.machine(), "cpus": os.cpu_count(),
                      "python": platform.python_version(), "numpy": np.__version__,
                      "rows": rows}))


if __name__ == "__main__":
    main()
