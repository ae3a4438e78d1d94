"""Step time against population, fast path and loop reference side by side.

    python benchmarks/bench_step.py                        # table, JSON on the last line
    python benchmarks/bench_step.py --robots 5 30 100 --big 10000 100000
    python benchmarks/bench_step.py --quick                # seconds, small sizes only

For each population a chain of states is made with the fast step (after a
warm-up), then, in the same process and alternating block by block, the fast
path and the loop reference (benchmarks/reference.py) are timed on those same
states:

* ``step``: one whole step, ``flocking_sim.step`` against ``reference.step``
  (navigation, behaviours, safety check);
* ``velocity``: the behaviours from positions alone, neighbourhood + surroundings
  + ``behaviors.flocking_velocity`` against ``reference.flocking_velocity``;
* ``loop``: the fast step as a run steps, each step from the one before
  (as many steps as stored states, continuing the chain, once per repeat).

Each figure is the median over repeats of the mean time per state; the speed-up
is the ratio of the two medians from the same run. The same states also check
that both compute the same velocities (``agree``: np.allclose, rtol 1e-9).

Populations up to 100 use the default 10 m scenario (100 robots start in a
larger region, as in the paper's sweep); bigger ones use the scaled scenario
family ``config.scaled_overrides(n)`` (1 robot per square metre of start
region) when it exists, and are skipped with a note otherwise. The reference is
O(n^2) Python: it runs up to ``--ref-max`` robots, fewer states above 100.

One BLAS thread: the script sets OMP_NUM_THREADS=1 and OPENBLAS_NUM_THREADS=1
(unless already set) before importing numpy, so figures are per core.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.join(os.path.dirname(HERE), "tests"))   # reference.py, the loop oracle

import numpy as np  # noqa: E402

import behaviors as b  # noqa: E402
import config  # noqa: E402
import flocking_sim as fs  # noqa: E402
import resources  # noqa: E402

resources.tune_allocator()     # the figures are of a tuned allocator (resources.py)
import reference as ref  # noqa: E402

SMALL_MAX = 100          # populations up to this use the default 10 m arena


def machine() -> dict:
    """Where the figures come from: CPUs, CPU model, versions, load, BLAS threads."""
    model = ""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    model = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    import scipy

    return {"nproc": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
            else os.cpu_count(), "cpus": os.cpu_count(), "cpu_model": model or platform.processor(),
            "machine": platform.machine(), "python": platform.python_version(),
            "numpy": np.__version__, "scipy": scipy.__version__,
            "loadavg": list(os.getloadavg()),
            "blas_threads": {v: os.environ.get(v) for v in ("OMP_NUM_THREADS",
                                                           "OPENBLAS_NUM_THREADS")}}


def scenario(n: int, max_time: float | None = None, neighbourhood: str | None = None):
    """The config for ``n`` robots, or None when no scenario holds them.

    ``neighbourhood`` ("dense", "sparse", "auto") forces the neighbourhood path
    where the config has that setting.
    """
    overrides = {"robots": n}
    if neighbourhood is not None and "neighbourhood" in config.default_config().to_dict():
        overrides["neighbourhood"] = neighbourhood
    if max_time is not None:
        overrides["max_time"] = max_time
    if n <= SMALL_MAX:
        if n > 60:
            overrides["start_region"] = (0.4, 5.0, 5.4, 9.6)
        return config.load_config(overrides=overrides)
    scaled = getattr(config, "scaled_overrides", None)
    if scaled is None:
        return None
    return config.load_config(overrides={**scaled(n), **overrides})


def chain(cfg, warmup: int, count: int, seed: int = 0):
    """``count`` consecutive fast states after ``warmup`` steps, and the generator."""
    world = fs.make_world(cfg)
    rng = np.random.default_rng(seed)
    state = fs.init_state(cfg, world, rng)
    for _ in range(warmup):
        state = fs.step(state, cfg, world, rng)
    states = []
    for _ in range(count):
        states.append(state)
        state = fs.step(state, cfg, world, rng)
    return world, rng, states


def _fast_velocity(s, cfg, world, rng):
    if isinstance(s.pair_dist, np.ndarray) or not hasattr(b, "sparse_neighbourhood"):
        nb = b.neighbourhood(s.pos, cfg.sensing_range, cfg.avoidance_distance)
    else:
        nb = b.sparse_neighbourhood(s.pos, cfg.sensing_range, cfg.avoidance_distance)
    env = b.surroundings(s.pos, s.obstacles, world.arena)
    attractor, _ = world.strategy.attractors(s.pos, s.nav)
    return b.flocking_velocity(s.vel, attractor, s.speeds, nb, env, cfg, rng)


def _ref_velocity(s, cfg, world, rng):
    attractor, _ = world.strategy.attractors(s.pos, s.nav)
    return ref.flocking_velocity(s.pos, s.vel, attractor, s.speeds, s.obstacles, world.arena,
                                 cfg, rng.random(len(s.pos)))


def _block(fn, states, cfg, world, rng) -> float:
    """Mean seconds per state of ``fn`` over ``states``."""
    t0 = time.perf_counter()
    for s in states:
        fn(s, cfg, world, rng)
    return (time.perf_counter() - t0) / len(states)


def _fast_step(s, cfg, world, rng):
    return fs.step(s, cfg, world, rng)


def _loop(state, count: int, cfg, world, rng):
    """Mean seconds per step of ``count`` consecutive steps from ``state``, the way a
    run steps (each state fresh from the last); returns (seconds, final state)."""
    t0 = time.perf_counter()
    for _ in range(count):
        state = fs.step(state, cfg, world, rng)
    return (time.perf_counter() - t0) / count, state


def _ref_step(s, cfg, world, rng):
    return ref.step(s, cfg, world, rng)


def agreement(states, cfg, world) -> dict:
    """Max |difference| between the fast and reference velocities on ``states``."""
    worst, ok = 0.0, True
    for k, s in enumerate(states):
        u = np.random.default_rng(k).random(len(s.pos))
        attractor, _ = world.strategy.attractors(s.pos, s.nav)
        fast = _fast_velocity(s, cfg, world, ref.FixedDraws(u))
        slow = ref.flocking_velocity(s.pos, s.vel, attractor, s.speeds, s.obstacles,
                                     world.arena, cfg, u)
        worst = max(worst, float(np.abs(fast - slow).max()))
        ok &= bool(np.allclose(slow, fast, rtol=1e-9, atol=1e-12))
    return {"agree": ok, "max_abs_diff_m_s": worst, "states_checked": len(states)}


def measure(n: int, steps: int, repeats: int, ref_max: int, ref_states: int,
            warmup: int, neighbourhood: str | None = None) -> dict:
    cfg = scenario(n, neighbourhood=neighbourhood)
    if cfg is None:
        return {"robots": n, "skipped": "no scaled scenario family (config.scaled_overrides) "
                                         "to hold this many robots"}
    big = n > SMALL_MAX
    t0 = time.perf_counter()
    world, rng, states = chain(cfg, warmup if not big else min(warmup, 5), steps)
    setup = time.perf_counter() - t0
    with_ref = n <= ref_max
    # The reference is O(n^2): all states up to 50 robots, then fewer as n grows.
    count = steps if n <= SMALL_MAX // 2 else min(ref_states, max(2, 3000 // n))
    rstates = states[:max(1, min(len(states), count))]
    rrng = np.random.default_rng(1)
    fast_step, fast_vel, ref_step, ref_vel, loop = [], [], [], [], []
    chain_state = fs.step(states[-1], cfg, world, rng)
    for r in range(repeats):
        fast_step.append(_block(_fast_step, states, cfg, world, rng))
        seconds, chain_state = _loop(chain_state, len(states), cfg, world, rng)
        loop.append(seconds)
        fast_vel.append(_block(_fast_velocity, states, cfg, world, rng))
        if with_ref and (r < 3 or n <= SMALL_MAX):
            ref_step.append(_block(_ref_step, rstates, cfg, world, rrng))
            ref_vel.append(_block(_ref_velocity, rstates, cfg, world, rrng))
    row = {"robots": n, "arena_m": [float(v) for v in cfg.arena],
           "neighbourhood": "sparse" if not isinstance(states[0].pair_dist, np.ndarray)
           else "dense",
           "states": len(states), "repeats": repeats, "setup_s": setup,
           "fast_step_ms": 1e3 * statistics.median(fast_step),
           "fast_step_min_ms": 1e3 * min(fast_step),
           "fast_steps_per_s": 1.0 / statistics.median(fast_step),
           "loop_step_ms": 1e3 * statistics.median(loop),
           "loop_step_min_ms": 1e3 * min(loop),
           "fast_velocity_ms": 1e3 * statistics.median(fast_vel)}
    if with_ref:
        row.update({"ref_states": len(rstates), "ref_repeats": len(ref_step),
                    "ref_step_ms": 1e3 * statistics.median(ref_step),
                    "ref_velocity_ms": 1e3 * statistics.median(ref_vel),
                    "speedup_step": statistics.median(ref_step) / statistics.median(fast_step),
                    "speedup_velocity": statistics.median(ref_vel) / statistics.median(fast_vel)})
        row.update(agreement(rstates[:5], cfg, world))
    else:
        row["ref_note"] = f"reference not run above --ref-max {ref_max} robots (O(n^2) Python)"
    return row


def finite(v):
    """``v`` with non-finite floats as None, so the JSON is strict."""
    if isinstance(v, dict):
        return {k: finite(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [finite(x) for x in v]
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def _fmt(v, spec):
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        return format(v, spec)
    return "-".rjust(int(spec.split(".")[0]))


def print_table(rows) -> None:
    head = (f"{'robots':>7} {'nb':>6} {'fast ms/step':>13} {'steps/s':>9} {'loop ms':>8} "
            f"{'ref ms/step':>12} "
            f"{'x step':>8} {'fast ms/vel':>12} {'ref ms/vel':>11} {'x vel':>8} {'agree':>6}")
    print(head)
    for r in rows:
        if "skipped" in r:
            print(f"{r['robots']:7d}  skipped: {r['skipped']}")
            continue
        print(f"{r['robots']:7d} {r['neighbourhood']:>6} {_fmt(r['fast_step_ms'], '13.4f')} "
              f"{_fmt(r['fast_steps_per_s'], '9.1f')} {_fmt(r.get('loop_step_ms'), '8.4f')} "
              f"{_fmt(r.get('ref_step_ms'), '12.3f')} "
              f"{_fmt(r.get('speedup_step'), '8.1f')} {_fmt(r['fast_velocity_ms'], '12.4f')} "
              f"{_fmt(r.get('ref_velocity_ms'), '11.3f')} "
              f"{_fmt(r.get('speedup_velocity'), '8.1f')} "
              f"{str(r.get('agree', '-')):>6}")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--robots", type=int, nargs="*", default=[5, 10, 20, 30, 50, 100, 300, 1000])
    p.add_argument("--big", type=int, nargs="*", default=[10000, 100000],
                   help="big populations (scaled scenario, fast path only); none: --big")
    p.add_argument("--steps", type=int, default=200, help="states per population")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--warmup", type=int, default=200, help="fast steps before the states")
    p.add_argument("--ref-max", type=int, default=1000, help="largest population for the "
                   "reference")
    p.add_argument("--ref-states", type=int, default=10,
                   help="states the reference steps above 50 robots")
    p.add_argument("--neighbourhood", choices=("auto", "dense", "sparse"),
                   help="force the neighbourhood path (default: the config's, auto)")
    p.add_argument("--no-run", action="store_true", help="skip the full default run")
    p.add_argument("--quick", action="store_true",
                   help="small sizes, few steps (checks the script runs; not figures)")
    p.add_argument("--json", metavar="PATH", help="also write the JSON here")
    args = p.parse_args()
    if args.quick:
        args.robots, args.big, args.steps, args.repeats, args.warmup = [5, 30], [], 10, 2, 10
        args.no_run = True
    info = machine()
    t_start = time.perf_counter()
    rows = []
    for n in list(args.robots) + list(args.big):
        # Big swarms get fewer states; their setup is the expensive part.
        steps = args.steps if n <= SMALL_MAX else max(3, min(args.steps, 200_000 // n))
        rows.append(measure(n, steps, args.repeats, args.ref_max, args.ref_states,
                            args.warmup, args.neighbourhood))
        print(f"  measured {n} robots", file=sys.stderr, flush=True)
    print_table(rows)
    out = {"benchmark": "step", "command": " ".join([os.path.basename(sys.executable)] +
                                                      sys.argv),
           "machine": info, "loadavg_after": list(os.getloadavg()), "step": rows}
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
    out["wall_s"] = time.perf_counter() - t_start
    text = json.dumps(finite(out))
    if args.json:
        with open(args.json, "w") as f:
            f.write(text + "\n")
    print(text)


if __name__ == "__main__":
    main()
