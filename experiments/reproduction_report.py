"""Write docs/reproduction/: the paper's claims beside a finished sweep's results.

    python experiments/population_sweep.py --out results/paper
    for s in waypoints potential_field dijkstra astar; do
        python experiments/population_sweep.py --strategy $s --runs 10 --out results/$s
    done
    python experiments/reproduction_report.py results/paper \\
        --strategies results/waypoints results/potential_field results/dijkstra results/astar \\
        --notes docs/reproduction/notes.md

Copies summary.csv, boxplot.png and fit.json of the main sweep into the output
folder and writes REPORT.md from them and results.csv (nothing is re-simulated).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import platform
import shutil
import sys
from datetime import datetime
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


def read_csv(path: Path) -> list[dict]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def num(text: str) -> float:
    return float(text) if text not in ("", None) else math.nan


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def wall_time(meta: dict) -> float:
    """Seconds the sweep's sessions ran, added up."""
    total = 0.0
    for session in meta.get("sessions", []):
        try:
            start = datetime.fromisoformat(session["started"])
            end = datetime.fromisoformat(session["finished"])
        except (KeyError, TypeError, ValueError):
            continue
        total += (end - start).total_seconds()
    return total


def strategy_rows(folders) -> tuple[list[int], dict]:
    """{strategy: {population: (median, successes, runs)}} from each folder's summary."""
    table, populations = {}, set()
    for folder in folders:
        folder = Path(folder)
        meta = json.loads((folder / "meta.json").read_text())
        name = meta["config"]["strategy"]
        cells = {}
        for row in read_csv(folder / "summary.csv"):
            n = int(row["population"])
            populations.add(n)
            cells[n] = (num(row["median_s"]), int(row["successes"]), int(row["runs"]))
        table[name] = cells
    return sorted(populations), table


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("sweep", help="folder of the paper's full sweep")
    p.add_argument("--strategies", nargs="*", default=[],
                   help="folders of sweeps with the other strategies")
    p.add_argument("--out", default=str(ROOT / "docs" / "reproduction"))
    p.add_argument("--notes", help="a Markdown file appended under 'Notes'")
    args = p.parse_args(argv)
    sweep, out = Path(args.sweep), Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for name in ("summary.csv", "boxplot.png", "fit.json"):
        shutil.copyfile(sweep / name, out / name)

    meta = json.loads((sweep / "meta.json").read_text())
    fit = json.loads((sweep / "fit.json").read_text())["series"][0]
    results = read_csv(sweep / "results.csv")
    summary = read_csv(sweep / "summary.csv")
    runs = len(results)
    successes = sum(r["success"] in ("1", "True", "true") for r in results)
    violations = sum(int(r["violations"]) for r in results)
    min_sep = min(num(r["min_separation_m"]) for r in results)
    min_clear = min(num(r["min_clearance_m"]) for r in results)
    max_frag = max(int(r["max_fragments"]) for r in results)
    outliers = sum(int(row["outliers"]) for row in summary)
    cfg = meta["config"]
    sessions = meta.get("sessions", [])
    wall = wall_time(meta)
    commit = sessions[-1].get("git_commit", "?") if sessions else "?"
    command = " ".join(sessions[0]["command"]) if sessions else "?"
    executor = sessions[-1].get("executor", "?") if sessions else "?"

    lines = []
    add = lines.append
    add("# Reproduction of the paper's population sweep")
    add("")
    add(f"Made by `python experiments/reproduction_report.py` from `{command}` "
        f"(commit `{commit[:12]}`, {executor}, engine "
        f"{sessions[-1].get('engine', '?') if sessions else '?'}). The paper ran 11 "
        f"populations x 100 runs of its navigation task (Section IV, Fig. 6); so did this "
        f"sweep: {runs} runs, default scenario (`config.py`), strategy `{cfg['strategy']}`, "
        f"a random start per run, master seed {meta['master_seed']}, time cap "
        f"{cfg['max_time']:g} s, completion `{cfg['completion']}` (flock centroid within "
        f"{cfg['target_tolerance']:g} m of the target).")
    add("")
    add("## The paper's claims beside the measured results")
    add("")
    add("| claim (paper) | measured here |")
    add("|---|---|")
    add(f"| 100 % success over 1100 runs | {successes} of {runs} runs reached the target "
        f"({100.0 * successes / runs:.1f} %) |")
    medians = {int(row["population"]): num(row["median_s"]) for row in summary}
    ratios = [num(r["time_to_target_s"]) / medians[int(r["population"])] for r in results]
    worst = max(range(len(results)), key=lambda i: ratios[i])
    add(f"| some runs are long outliers | {outliers} outliers beyond the Tukey whiskers in "
        f"all; the longest relative to its population's median took "
        f"{num(results[worst]['time_to_target_s']):.1f} s at {results[worst]['population']} "
        f"robots, {100 * (ratios[worst] - 1):.0f} % above the median (see the box plot) |")
    add(f"| time depends on population and \"can be represented by a mathematical function\" "
        f"| {fit['chosen']} law chosen by AIC: `{fit['formula']}` s, R^2 = {fit['r2']:.3f} "
        f"over {fit['n_points']} runs |")
    add(f"| (implicit) robots do not collide | {violations} safety violations; smallest "
        f"centre distance {min_sep:.6f} m (contact at {2 * cfg['radius']:.3f} m), smallest "
        f"clearance to walls and obstacles {min_clear:.4f} m |")
    add(f"| the swarm moves as one flock | largest number of fragments of the 3.5 m sensing "
        f"graph in any sampled second of any run: {max_frag} |")
    add(f"| (not in the paper) wall time | {wall / 60:.1f} min on {os.cpu_count()} cores "
        f"({cpu_model()}), Python {meta['versions'].get('python')}, numpy "
        f"{meta['versions'].get('numpy')} |")
    add("")
    add("Other candidate laws (smaller delta AIC is better):")
    add("")
    add("| law | formula | R^2 | delta AIC |")
    add("|---|---|---|---|")
    for name, c in sorted(fit["candidates"].items(), key=lambda kv: kv[1]["delta_aic"]):
        add(f"| {name} | `{c['formula']}` | {c['r2']:.3f} | {c['delta_aic']:.1f} |")
    add("")
    add("## Time to target per population (s)")
    add("")
    add("| robots | runs | reached | median | q1 | q3 | outliers | max | mean order |")
    add("|---|---|---|---|---|---|---|---|---|")
    for row in summary:
        add(f"| {row['population']} | {row['runs']} | {row['successes']} | "
            f"{num(row['median_s']):.1f} | {num(row['q1_s']):.1f} | {num(row['q3_s']):.1f} | "
            f"{row['outliers']} | {num(row['max_s']):.1f} | {num(row['mean_order']):.2f} |")
    add("")
    add("![Box plot of the time to the target against population, with the fitted law]"
        "(boxplot.png)")
    add("")
    if args.strategies:
        populations, table = strategy_rows([sweep] + list(args.strategies))
        runs_each = {name: max(r for _, _, r in cells.values()) for name, cells in table.items()}
        add("## Median time to target by strategy (s)")
        add("")
        add("Each cell: median over the runs of that population (reached / runs where not "
            "all reached). The reactive column is the full sweep above; the others ran "
            + ", ".join(f"{name} {runs_each[name]}" for name in table if name != cfg["strategy"])
            + " runs per population with the same seeds.")
        add("")
        add("| robots | " + " | ".join(table) + " |")
        add("|---|" + "---|" * len(table))
        for n in populations:
            cells = []
            for name in table:
                if n not in table[name]:
                    cells.append("")
                    continue
                median, ok, total = table[name][n]
                text = "-" if math.isnan(median) else f"{median:.1f}"
                if ok != total:
                    text += f" ({ok}/{total})"
                cells.append(text)
            add(f"| {n} | " + " | ".join(cells) + " |")
        add("")
    if args.notes:
        add("## Notes")
        add("")
        add(Path(args.notes).read_text().strip())
        add("")
    (out / "REPORT.md").write_text("\n".join(lines))
    print(f"wrote {out / 'REPORT.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
