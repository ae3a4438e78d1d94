"""Would compiled kernels meet issue 6's last targets with the same bits? A probe.

    pip install numba                       # not a dependency of the project
    python benchmarks/probe_compiled.py     # table + JSON on the last line
    python benchmarks/probe_compiled.py --robots 100 --batch 20 --samples 5

Not part of the engine: nothing in the project imports numba. On the states of a
batch of runs (batch.BatchRunner, the sweep's group size) it times two blocks of
the batched step as numpy does them and as a numba kernel does them, and checks
that both give the same bits:

- ``pairwise``: squared distances, the neighbour matrix and counts, each robot's
  nearest robot and its distance, and the close pairs (flat indices), the numpy way
  being ``batch._squares_and_nearest`` and the two masks. The BLAS products that
  use them (neighbour sums) would stay numpy; their time is given apart.
- ``surroundings``: walls, nearest obstacle edge, normals (``behaviors.surroundings``).

Element-wise IEEE arithmetic (+, -, *, /, sqrt, comparisons) is correctly rounded in
both, and numba does not fuse multiply-adds unless asked (no fastmath), so a
kernel doing the same operations in the same order gives the same bits; the sums
whose order numpy and BLAS fix (matrix products, ``sum``) are the part that has to
stay numpy. ``full step`` is one ``BatchRunner.step`` for scale.

Figures are microseconds per batch step (all B runs), min over 5 repeats of 100
calls at each of ``--samples`` states 400 steps apart.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import timeit  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))
sys.path.insert(0, HERE)

import numpy as np  # noqa: E402

try:
    import numba  # noqa: E402
except ImportError:
    numba = None

import batch  # noqa: E402
import behaviors as bh  # noqa: E402
from experiments.sweep_lib import auto_group_size  # noqa: E402
from bench_batch import scenario  # noqa: E402
from bench_step import finite, machine  # noqa: E402

# Relative margin above which a square cannot have the nearest square's root:
# sqrt(s) == d needs s <= best * (1 + 2^-51) (about); 1e-15 is twice that.
TIE_MARGIN = 1e-15


def _kernels():
    njit = numba.njit(cache=False)

    @njit
    def pairwise(pos, thr, thr2, neighbours, count, nearest, ndist, close_idx):
        B, n = pos.shape[0], pos.shape[1]
        nclose = 0
        xs = np.empty(n)
        ys = np.empty(n)
        row = np.empty(n)
        for b in range(B):
            for j in range(n):
                xs[j] = pos[b, j, 0]
                ys[j] = pos[b, j, 1]
            for i in range(n):
                xi = xs[i]
                yi = ys[i]
                for j in range(n):
                    dx = xi - xs[j]
                    dy = yi - ys[j]
                    row[j] = dx * dx + dy * dy
                row[i] = np.inf
                c = 0
                nrow = neighbours[b, i]
                for j in range(n):
                    inside = row[j] <= thr
                    nrow[j] = 1.0 if inside else 0.0
                    c += inside
                best = row[0]
                bj = 0
                for j in range(1, n):
                    if row[j] < best:
                        best = row[j]
                        bj = j
                for j in range(n):
                    if row[j] <= thr2:
                        close_idx[nclose] = (b * n + i) * n + j
                        nclose += 1
                d = np.sqrt(best)
                # argmin over distances takes the first of equal roots
                limit = best * (1.0 + TIE_MARGIN)
                for j in range(bj):
                    if row[j] <= limit and np.sqrt(row[j]) == d:
                        bj = j
                        break
                count[b, i] = c
                nearest[b, i] = bj
                ndist[b, i] = d
        return nclose

    @njit
    def surroundings(pos, arena, ax, ay, dx, dy, inv, sa, delta,
                     walls, odist, onormal, bdist, bnormal):
        xmin, xmax, ymin, ymax = arena[0], arena[1], arena[2], arena[3]
        for p in range(pos.shape[0]):
            x = pos[p, 0]
            y = pos[p, 1]
            w = (x * 1.0 + (-xmin), x * -1.0 + xmax, y * 1.0 + (-ymin), y * -1.0 + ymax)
            k = 0
            m = w[0]
            for q in range(1, 4):
                walls[p, q] = w[q]
                if w[q] < m:
                    k = q
                    m = w[q]
            walls[p, 0] = w[0]
            best = np.inf
            be = 0
            bt = 0.0
            for e in range(ax.shape[0]):
                rx = x - ax[e]
                ry = y - ay[e]
                t = min(max((rx * dx[e] + ry * dy[e]) * inv[e], 0.0), 1.0)
                ex = rx - t * dx[e]
                ey = ry - t * dy[e]
                d2 = ex * ex + ey * ey
                if d2 < best:
                    best = d2
                    be = e
                    bt = t
            vx = x - (sa[be, 0] + bt * delta[be, 0])
            vy = y - (sa[be, 1] + bt * delta[be, 1])
            norm = max(np.sqrt(vx * vx + vy * vy), 1e-300)
            od = np.sqrt(best)
            odist[p] = od
            onormal[p, 0] = vx / norm
            onormal[p, 1] = vy / norm
            if od < m:
                bdist[p] = od
                bnormal[p, 0] = vx / norm
                bnormal[p, 1] = vy / norm
            else:
                bdist[p] = m
                bnormal[p, 0] = (1.0, -1.0, 0.0, 0.0)[k]
                bnormal[p, 1] = (0.0, 0.0, 1.0, -1.0)[k]

    return pairwise, surroundings


def pairwise_numpy(pos, cfg, bufs):
    B = len(pos)
    squares, neighbours, close = (b[:B] for b in bufs)
    squares, nearest, ndist = batch._squares_and_nearest(pos, squares, neighbours)
    np.less_equal(squares, bh.square_threshold(cfg.sensing_range), out=neighbours)
    np.less_equal(squares, bh.square_threshold(cfg.avoidance_distance, True), out=close)
    return neighbours, bh.row_counts(neighbours), nearest, ndist, np.flatnonzero(close)


def pairwise_compiled(kernel, pos, cfg, bufs):
    B, n = pos.shape[:2]
    neighbours, close_idx = bufs[0][:B], bufs[1]
    count, ndist = np.empty((B, n)), np.empty((B, n))
    nearest = np.empty((B, n), dtype=np.int64)
    k = kernel(pos, bh.square_threshold(cfg.sensing_range),
               bh.square_threshold(cfg.avoidance_distance, True), neighbours, count,
               nearest, ndist, close_idx)
    return neighbours, count, nearest, ndist, close_idx[:k]


def surroundings_compiled(kernel, pos, world):
    shape = pos.shape[:-1]
    flat = np.ascontiguousarray(pos).reshape(-1, 2)
    N = len(flat)
    out = (np.empty((N, 4)), np.empty(N), np.empty((N, 2)), np.empty(N), np.empty((N, 2)))
    ob = world.obstacles
    kernel(flat, np.asarray(world.arena, dtype=float), *ob._edges, ob.seg_a, ob._delta, *out)
    walls, odist, onormal, bdist, bnormal = out
    return bh.Surroundings(walls.reshape(shape + (4,)), odist.reshape(shape),
                           onormal.reshape(shape + (2,)), bdist.reshape(shape),
                           bnormal.reshape(shape + (2,)))


def _same(a, b) -> bool:
    return all(np.array_equal(x, y) and np.array_equal(np.signbit(x), np.signbit(y))
               for x, y in zip(a, b))


def _time(f) -> float:
    return min(timeit.repeat(f, number=100, repeat=5)) / 100 * 1e6


FIELDS = ("walls", "obstacle_dist", "obstacle_normal", "boundary_dist", "boundary_normal")


def probe(n: int, B: int, samples: int) -> dict:
    cfg = scenario(n)
    pair_kernel, surr_kernel = _kernels()
    runner = batch.BatchRunner(cfg, seeds=range(B))
    bufs_np = (np.empty((B, n, n)), np.empty((B, n, n)), np.empty((B, n, n), dtype=bool))
    bufs_nb = (np.empty((B, n, n)), np.empty(B * n * n, dtype=np.int64))
    world = runner.world
    rows = []
    for _ in range(samples):
        for _ in range(400):
            runner.step()
        pos, vel = runner.state.pos.copy(), runner.state.vel.copy()
        a = pairwise_numpy(pos, cfg, bufs_np)
        b = pairwise_compiled(pair_kernel, pos, cfg, bufs_nb)
        same_pairs = _same(a, b)
        sa = bh.surroundings(pos, world.obstacles, world.arena)
        sb = surroundings_compiled(surr_kernel, pos, world)
        same_surr = _same([getattr(sa, f) for f in FIELDS], [getattr(sb, f) for f in FIELDS])
        neighbours = a[0]
        t0 = time.perf_counter()
        for _ in range(20):
            runner.step()
        full = (time.perf_counter() - t0) / 20 * 1e6
        rows.append({
            "steps": runner.state.steps, "runs": len(pos),
            "pairwise_numpy_us": _time(lambda: pairwise_numpy(pos, cfg, bufs_np)),
            "pairwise_compiled_us": _time(lambda: pairwise_compiled(pair_kernel, pos, cfg,
                                                                     bufs_nb)),
            "neighbour_sums_blas_us": _time(lambda: (neighbours @ pos, neighbours @ vel)),
            "surroundings_numpy_us": _time(lambda: bh.surroundings(pos, world.obstacles,
                                                                   world.arena)),
            "surroundings_compiled_us": _time(lambda: surroundings_compiled(surr_kernel, pos,
                                                                            world)),
            "full_step_us": full,
            "pairwise_same_bits": same_pairs, "surroundings_same_bits": same_surr})
    # Many random points over the whole arena, corners and edges included.
    pts = np.random.default_rng(1).uniform(world.arena[0], world.arena[1], (100_000, 2))
    sa = bh.surroundings(pts, world.obstacles, world.arena)
    sb = surroundings_compiled(surr_kernel, pts, world)
    return {"robots": n, "batch": B, "samples": rows,
            "surroundings_same_bits_100k_random":
                _same([getattr(sa, f) for f in FIELDS], [getattr(sb, f) for f in FIELDS])}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--robots", type=int, default=100)
    p.add_argument("--batch", type=int, default=0,
                   help="runs per batch (default 0: the sweep's group size)")
    p.add_argument("--samples", type=int, default=5)
    args = p.parse_args()
    if numba is None:
        print("probe_compiled: needs numba (pip install numba); the project does not",
              file=sys.stderr)
        return 2
    if args.robots < 2 or args.samples < 1 or args.batch < 0:
        print("probe_compiled: --robots must be >= 2, --samples >= 1, --batch >= 0",
              file=sys.stderr)
        return 2
    B = args.batch or auto_group_size(args.robots)
    info = machine()
    t_start = time.perf_counter()
    result = probe(args.robots, B, args.samples)
    keys = ("pairwise_numpy_us", "pairwise_compiled_us", "neighbour_sums_blas_us",
            "surroundings_numpy_us", "surroundings_compiled_us", "full_step_us")
    print(f"{args.robots} robots, {B} runs; us per batch step, by state (400 steps apart)")
    print(f"{'steps':>6} " + " ".join(f"{k[:-3]:>22}" for k in keys) + "  same bits")
    for r in result["samples"]:
        print(f"{r['steps']:6d} " + " ".join(f"{r[k]:22.1f}" for k in keys)
              + f"  {r['pairwise_same_bits'] and r['surroundings_same_bits']}")
    med = {k: statistics.median(r[k] for r in result["samples"]) for k in keys}
    print("median " + " ".join(f"{med[k]:22.1f}" for k in keys))
    print("surroundings on 100,000 random points, same bits:",
          result["surroundings_same_bits_100k_random"])
    out = {"benchmark": "probe_compiled", "command": " ".join(
        [os.path.basename(sys.executable)] + sys.argv), "machine": info,
        "numba": numba.__version__, "medians_us": med, **result,
        "loadavg_after": list(os.getloadavg()), "wall_s": time.perf_counter() - t_start}
    print(json.dumps(finite(out)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
