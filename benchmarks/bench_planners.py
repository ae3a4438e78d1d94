"""Global planners: search time and nodes expanded, Dijkstra against A*.

    python benchmarks/bench_planners.py                  # table, then JSON on the last line
    python benchmarks/bench_planners.py --repeats 9 --json results/planners.json

For each scenario (config.py's default and the scenario library) it builds the
occupancy grid once, then times the shared heapq search with and without the
octile heuristic (median over repeats), and reports nodes expanded, path cost,
waypoints after line-of-sight pruning and the time to build the whole strategy
(grid, search, pruning and the per-waypoint visibility maps). It also sweeps the
grid resolution on the default scenario. Figures depend on the machine.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

import numpy as np  # noqa: E402

import config  # noqa: E402
import navigation as nv  # noqa: E402
from obstacles import ObstacleSet  # noqa: E402

SCENARIOS = ("paper_default", "corridor", "cluttered", "wall_gap", "maze")


def _median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def bench_config(name: str, cfg, repeats: int) -> list[dict]:
    """Rows for Dijkstra and A* on one configuration."""
    obstacles = ObstacleSet.from_vertices(cfg.obstacles)
    inflation = cfg.radius + cfg.planner_margin
    t0 = time.perf_counter()
    grid = nv.occupancy_grid(obstacles, cfg.arena, cfg.grid_resolution, inflation)
    grid_s = time.perf_counter() - t0
    plan = nv.plan_route(cfg, obstacles, "astar")           # start and goal cells, checked
    start = tuple(plan.cells[0])
    goal = tuple(plan.cells[-1])
    rows = []
    for algorithm, heuristic in nv.HEURISTICS.items():
        result = nv.grid_search(grid.free, start, goal, grid.resolution, heuristic)
        search_s = _median_time(
            lambda: nv.grid_search(grid.free, start, goal, grid.resolution, heuristic), repeats)
        t0 = time.perf_counter()
        full = nv.PlannedRouteStrategy.from_plan(nv.plan_route(cfg, obstacles, algorithm),
                                                  cfg.sensing_range, cfg.radius)
        strategy_s = time.perf_counter() - t0
        rows.append({
            "scenario": name, "algorithm": algorithm, "resolution_m": cfg.grid_resolution,
            "grid": list(grid.shape), "free_cells": int(grid.free.sum()),
            "expanded": result.expanded, "cost_m": round(result.cost, 6),
            "path_cells": len(result.cells), "waypoints": len(full.points),
            "search_ms": round(1e3 * search_s, 3), "grid_ms": round(1e3 * grid_s, 3),
            "strategy_ms": round(1e3 * strategy_s, 1),
        })
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5, help="timed searches per row")
    parser.add_argument("--json", metavar="PATH", help="also write the JSON to this file")
    args = parser.parse_args(argv)

    rows = []
    for name in SCENARIOS:
        path = os.path.join(ROOT, "experiments", "scenarios", f"{name}.toml")
        rows += bench_config(name, config.load_config(path), args.repeats)
    default = config.load_config()
    for resolution in (0.2, 0.05):
        rows += bench_config("paper_default", default.replace(grid_resolution=resolution),
                             args.repeats)

    header = (f"{'scenario':14s} {'algorithm':9s} {'res m':>5s} {'grid':>9s} {'expanded':>8s} "
              f"{'cost m':>8s} {'wpts':>4s} {'search ms':>9s} {'strategy ms':>11s}")
    print(header)
    print("-" * len(header))
    for r in rows:
        grid = f"{r['grid'][0]}x{r['grid'][1]}"
        print(f"{r['scenario']:14s} {r['algorithm']:9s} {r['resolution_m']:5.2f} {grid:>9s} "
              f"{r['expanded']:8d} {r['cost_m']:8.3f} {r['waypoints']:4d} "
              f"{r['search_ms']:9.2f} {r['strategy_ms']:11.1f}")
    ratios = {}
    for r in rows:
        if r["algorithm"] == "astar":
            d = next(x for x in rows if x["algorithm"] == "dijkstra"
                     and x["scenario"] == r["scenario"] and x["resolution_m"] == r["resolution_m"])
            key = f"{r['scenario']}@{r['resolution_m']:g}"
            ratios[key] = round(r["expanded"] / d["expanded"], 4)
            assert abs(r["cost_m"] - d["cost_m"]) < 1e-6, key      # same cost, always
    out = {"benchmark": "planners", "python": platform.python_version(),
           "numpy": np.__version__, "machine": platform.machine(), "repeats": args.repeats,
           "astar_over_dijkstra_expanded": ratios, "rows": rows}
    text = json.dumps(out)
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            fh.write(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
