"""Rendering cost per video frame: 100 robots, 800 x 800 px, to MP4 (median ms/frame).

    python benchmarks/bench_render.py                 # table + JSON on the last line
    python benchmarks/bench_render.py --robots 100 --frames 500 --format gif

Replays a synthetic trajectory (a 10 x 10 block of robots drifting along the
default route in the default arena), so only drawing and encoding are timed, not
the simulation. The time of one frame is the wall time between two consecutive
frames: updating the artists, drawing the figure and piping it to the encoder.
Target: at most 40 ms per frame on a 2-core machine.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import numpy as np  # noqa: E402

import config  # noqa: E402
import render  # noqa: E402
from obstacles import ObstacleSet  # noqa: E402

TARGET_MS = 40.0


def synthetic_trajectory(n: int, frames: int, fps: int, speed: float, seed: int = 0) -> dict:
    """A trajectory dict of ``n`` robots moving along the default route, one sample a frame."""
    cfg = config.load_config()
    rng = np.random.default_rng(seed)
    side = int(np.ceil(np.sqrt(n)))
    grid = np.stack(np.meshgrid(np.arange(side), np.arange(side)), -1).reshape(-1, 2)[:n]
    block = (grid - (side - 1) / 2) * 3.2 * cfg.radius               # (n, 2) metres
    path = np.array([(1.5, 8.3)] + list(cfg.route) + [cfg.target], dtype=float)
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    s = np.linspace(0.0, seg.sum(), frames)
    centre = np.column_stack([np.interp(s, np.r_[0, np.cumsum(seg)], path[:, k])
                              for k in range(2)])                     # (T, 2)
    jitter = rng.normal(0.0, 0.02, (frames, n, 2)).cumsum(axis=0) * 0.1
    positions = centre[:, None, :] + block[None] + jitter             # (T, n, 2)
    t = np.arange(frames) * speed / fps
    vertices, sizes = ObstacleSet.from_vertices(cfg.obstacles).vertex_arrays()
    return {"t": t, "positions": positions, "velocities": np.zeros_like(positions),
            "radius": np.array(cfg.radius), "bounds": np.asarray(cfg.arena, dtype=float),
            "obstacle_vertices": vertices, "obstacle_sizes": sizes,
            "target": np.asarray(cfg.target, dtype=float),
            "route": np.asarray(cfg.route, dtype=float), "strategy": np.array(cfg.strategy),
            "target_tolerance": np.array(cfg.target_tolerance), "seed": np.array(seed),
            "success": np.array(False), "time_to_target": np.array(np.nan)}


def bench(n: int, frames: int, fmt: str, size: int, fps: int = 25) -> dict:
    speed = render.DEFAULT_SPEED
    traj = synthetic_trajectory(n, frames, fps, speed)
    stamps = []
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, f"bench.{fmt}")
        wall0 = time.perf_counter()
        written = render.render_replay(traj, out, speed=speed, fps=fps, quiet=True,
                                       size=(size, size),
                                       on_frame=lambda t: stamps.append(time.perf_counter()))
        wall = time.perf_counter() - wall0
        nbytes = os.path.getsize(out)
    per_frame = np.diff(stamps) * 1e3
    return {"robots": n, "frames": written, "format": fmt, "size_px": [size, size],
            "median_ms_per_frame": round(float(statistics.median(per_frame)), 2),
            "p90_ms_per_frame": round(float(np.percentile(per_frame, 90)), 2),
            "wall_s": round(wall, 2), "wall_ms_per_frame": round(wall / written * 1e3, 2),
            "file_bytes": nbytes, "target_ms": TARGET_MS,
            "meets_target": bool(statistics.median(per_frame) <= TARGET_MS)}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--robots", type=int, default=100)
    p.add_argument("--frames", type=int, default=300)
    p.add_argument("--size", type=int, default=800, help="frame width = height [px]")
    p.add_argument("--format", choices=("mp4", "gif"), default="mp4")
    args = p.parse_args(argv)
    row = bench(args.robots, args.frames, args.format, args.size)
    row["machine"] = {"python": platform.python_version(), "cpus": os.cpu_count(),
                      "ffmpeg": render.find_ffmpeg() if args.format == "mp4" else None}
    print(f"{'robots':>6} {'frames':>6} {'format':>6} {'px':>9} {'median ms':>9} "
          f"{'p90 ms':>7} {'wall s':>7} {'target':>7}")
    print(f"{row['robots']:>6} {row['frames']:>6} {row['format']:>6} "
          f"{args.size:>4}x{args.size:<4} {row['median_ms_per_frame']:>9.1f} "
          f"{row['p90_ms_per_frame']:>7.1f} {row['wall_s']:>7.1f} "
          f"{'ok' if row['meets_target'] else 'MISSED':>7}")
    print(json.dumps(row))
    return 0


if __name__ == "__main__":
    sys.exit(main())
