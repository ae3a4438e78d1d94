"""Step time of the simulation core against population (median over repeats).

    python benchmarks/bench_step.py               # table + JSON on the last line
    python benchmarks/bench_step.py --robots 100 --steps 2000

Also times a full default run to the target without video. Figures depend on the
machine; benchmarks/README.md records the ones measured here.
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

import config  # noqa: E402
import flocking_sim as fs  # noqa: E402


def time_steps(n: int, steps: int, repeats: int, seed: int = 0) -> dict:
    """Median wall time of one step at ``n`` robots, after 200 warm-up steps."""
    overrides = {"robots": n}
    if n > 60:
        overrides["start_region"] = (0.4, 5.0, 5.4, 9.6)
    cfg = config.load_config(overrides=overrides)
    world = fs.make_world(cfg)
    rng = np.random.default_rng(seed)
    state = fs.init_state(cfg, world, rng)
    for _ in range(200):
        state = fs.step(state, cfg, world, rng)
    per_step = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(steps):
            state = fs.step(state, cfg, world, rng)
        per_step.append((time.perf_counter() - t0) / steps)
    return {"robots": n, "median_ms_per_step": 1e3 * statistics.median(per_step),
            "min_ms_per_step": 1e3 * min(per_step), "steps": steps, "repeats": repeats}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--robots", type=int, nargs="*", default=[5, 10, 20, 30, 50, 100])
    p.add_argument("--steps", type=int, default=1000)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--no-run", action="store_true", help="skip the full default run")
    args = p.parse_args()
    rows = [time_steps(n, args.steps, args.repeats) for n in args.robots]
    print(f"{'robots':>7} {'median ms/step':>15} {'min ms/step':>12}")
    for r in rows:
        print(f"{r['robots']:7d} {r['median_ms_per_step']:15.4f} {r['min_ms_per_step']:12.4f}")
    out = {"machine": platform.machine(), "cpus": os.cpu_count(),
           "python": platform.python_version(), "numpy": np.__version__, "step": rows}
    if not args.no_run:
        t0 = time.perf_counter()
        result = fs.run(config.default_config(), record=False)
        wall = time.perf_counter() - t0
        s = result.summary
        print(f"default run: {s['robots']} robots, success {s['success']}, "
              f"time to target {s['time_to_target_s']:.2f} s simulated, {s['steps']} steps, "
              f"{wall:.2f} s wall")
        out["default_run"] = {"wall_s": wall, "steps": s["steps"], "success": s["success"],
                              "time_to_target_s": s["time_to_target_s"]}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
