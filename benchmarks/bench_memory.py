"""Peak memory of the simulation step against population, one fresh process per size.

    python benchmarks/bench_memory.py                       # table, JSON on the last line
    python benchmarks/bench_memory.py --robots 100 10000 100000 --steps 5
    python benchmarks/bench_memory.py --quick

Each size runs in its own subprocess (so one size's peak cannot hide another's)
that builds the scenario (bench_step.scenario: the default 10 m arena up to 100
robots, the scaled family above), takes a few warm-up steps and reports:

* ``rss_imports_mib``: resident memory after the imports, before any robot;
* ``peak_rss_mib``: the process's peak resident memory (``getrusage`` ru_maxrss)
  after setup and the timed steps, everything included;
* ``state_mib``: the arrays a State holds (positions, velocities, distances or the
  k-d tree's points, surroundings);
* ``step_peak_mib``: the most memory one step allocates beyond what was already
  held (``tracemalloc`` peak over one step; numpy reports its buffers to it);
* ``ref_step_peak_mib``: the same for the loop reference's step (small sizes).

A dense n x n float64 matrix needs 8 n^2 bytes (80 GB at 100,000 robots); the
``dense_matrix_mib`` column shows it for scale.

One BLAS thread: the script sets OMP_NUM_THREADS=1 and OPENBLAS_NUM_THREADS=1
(unless already set) before importing numpy, for it and its subprocesses.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import resource  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
MIB = 1024.0 * 1024.0


def _rss_mib() -> float:
    """Current resident set size, MiB (Linux /proc; 0 when unavailable)."""
    try:
        with open("/proc/self/statm") as f:
            pages = int(f.read().split()[1])
        return pages * os.sysconf("SC_PAGE_SIZE") / MIB
    except (OSError, ValueError, IndexError):
        return 0.0


def _peak_rss_mib() -> float:
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / 1024.0 if sys.platform != "darwin" else peak / MIB   # KiB on Linux


def _state_bytes(state) -> int:
    total = 0
    for name in ("pos", "vel", "speeds", "pair_dist", "obstacle_vel"):
        value = getattr(state, name)
        if hasattr(value, "nbytes"):
            total += value.nbytes
        elif hasattr(value, "data"):                     # a cKDTree: points and index
            total += value.data.nbytes + getattr(value, "indices", value.data[:0]).nbytes
    env = state.env
    for name in ("walls", "obstacle_dist", "obstacle_normal", "boundary_dist",
                 "boundary_normal"):
        total += getattr(env, name).nbytes
    return total


def child(n: int, steps: int, ref_max: int) -> dict:
    """Run in the subprocess: measure one population."""
    import tracemalloc

    sys.path.insert(0, os.path.dirname(HERE))
    sys.path.insert(0, HERE)
    sys.path.insert(0, os.path.join(os.path.dirname(HERE), "tests"))   # reference.py
    import numpy as np

    import flocking_sim as fs
    import resources

    resources.tune_allocator()     # the figures are of a tuned allocator (resources.py)
    import reference as ref
    from bench_step import scenario

    rss_imports = _rss_mib()
    cfg = scenario(n)
    if cfg is None:
        return {"robots": n, "skipped": "no scaled scenario family (config.scaled_overrides)"}
    t0 = time.perf_counter()
    world = fs.make_world(cfg)
    rng = np.random.default_rng(0)
    state = fs.init_state(cfg, world, rng)
    for _ in range(2):
        state = fs.step(state, cfg, world, rng)
    setup_s = time.perf_counter() - t0
    rss_setup = _rss_mib()

    t0 = time.perf_counter()
    for _ in range(steps):
        state = fs.step(state, cfg, world, rng)
    step_s = (time.perf_counter() - t0) / steps
    peak_rss = _peak_rss_mib()

    tracemalloc.start()
    tracemalloc.reset_peak()
    before, _ = tracemalloc.get_traced_memory()
    nxt = fs.step(state, cfg, world, rng)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    row = {"robots": n, "neighbourhood": "dense" if isinstance(state.pair_dist, np.ndarray)
           else "sparse", "arena_m": [float(v) for v in cfg.arena],
           "rss_imports_mib": rss_imports, "rss_after_setup_mib": rss_setup,
           "peak_rss_mib": peak_rss, "state_mib": _state_bytes(nxt) / MIB,
           "step_peak_mib": (peak - before) / MIB, "setup_s": setup_s,
           "step_ms": 1e3 * step_s, "steps": steps,
           "dense_matrix_mib": 8.0 * n * n / MIB}
    del nxt
    if n <= ref_max:
        tracemalloc.start()
        before, _ = tracemalloc.get_traced_memory()
        ref.step(state, cfg, world, rng)
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        row["ref_step_peak_mib"] = (peak - before) / MIB
    return row


def run_size(n: int, steps: int, ref_max: int, timeout: float) -> dict:
    cmd = [sys.executable, os.path.abspath(__file__), "--child", str(n), "--steps", str(steps),
           "--ref-max", str(ref_max)]
    try:
        out = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout,
                             env=dict(os.environ))
    except subprocess.TimeoutExpired:
        return {"robots": n, "skipped": f"timed out after {timeout:.0f} s"}
    if out.returncode != 0:
        tail = (out.stderr.strip().splitlines() or ["?"])[-1]
        return {"robots": n, "skipped": f"child failed (exit {out.returncode}): {tail}"}
    return json.loads(out.stdout.strip().splitlines()[-1])


def _fmt(v, spec):
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        return format(v, spec)
    return "-".rjust(int(spec.split(".")[0]))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--robots", type=int, nargs="*", default=[5, 30, 100, 1000, 10000, 100000])
    p.add_argument("--steps", type=int, default=5, help="steps after setup in each process")
    p.add_argument("--ref-max", type=int, default=300,
                   help="largest population whose reference step is also traced")
    p.add_argument("--timeout", type=float, default=900.0, help="seconds per size")
    p.add_argument("--quick", action="store_true", help="small sizes only")
    p.add_argument("--json", metavar="PATH", help="also write the JSON here")
    p.add_argument("--child", type=int, help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.child is not None:
        print(json.dumps(child(args.child, args.steps, args.ref_max)))
        return
    if args.quick:
        args.robots, args.steps = [5, 100], 2
    sys.path.insert(0, os.path.dirname(HERE))
    sys.path.insert(0, HERE)
    from bench_step import finite, machine

    info = machine()
    t_start = time.perf_counter()
    rows = [run_size(n, args.steps, args.ref_max, args.timeout) for n in args.robots]
    print(f"{'robots':>7} {'nb':>6} {'imports MiB':>11} {'peak RSS MiB':>12} {'state MiB':>10} "
          f"{'step peak MiB':>13} {'ref step MiB':>12} {'n x n MiB':>11} {'ms/step':>9}")
    for r in rows:
        if "skipped" in r:
            print(f"{r['robots']:7d}  skipped: {r['skipped']}")
            continue
        print(f"{r['robots']:7d} {r['neighbourhood']:>6} {r['rss_imports_mib']:11.1f} "
              f"{r['peak_rss_mib']:12.1f} {r['state_mib']:10.3f} {r['step_peak_mib']:13.3f} "
              f"{_fmt(r.get('ref_step_peak_mib'), '12.3f')} {r['dense_matrix_mib']:11.1f} "
              f"{r['step_ms']:9.2f}")
    out = {"benchmark": "memory", "command": " ".join([os.path.basename(sys.executable)] +
                                                        sys.argv),
           "machine": info, "loadavg_after": list(os.getloadavg()),
           "total_memory_gib": os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30,
           "rows": rows, "wall_s": time.perf_counter() - t_start}
    text = json.dumps(finite(out))
    if args.json:
        with open(args.json, "w") as f:
            f.write(text + "\n")
    print(text)


if __name__ == "__main__":
    main()
