"""Configurations compared on the same task: their sweeps summarised and drawn side by side.

Used by experiments/realism.py (robot models) and experiments/compare_controllers.py
(flocking controllers). A *model* is a tuple ``(name, label, overrides)``: the folder
name of its sweep, its label in tables and plots, and its config overrides on top of
config.py. ``rows`` maps each model's name to its results.csv rows
(:func:`experiments.sweep_analysis.load`).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import cli
import config as config_module
from experiments import sweep_analysis, sweep_lib


def report_parser(prog: str, doc: str, docs_out: Path, populations, runs: int):
    """The command line a side-by-side report script shares: --out or --docs, the
    populations and runs of its sweeps, workers, --notes and --quiet."""
    p = cli.ArgumentParser(prog=prog, description=doc.split("\n")[0])
    p.add_argument("--out", type=Path, help="report folder (sweeps in OUT/sweeps)")
    p.add_argument("--docs", action="store_true",
                   help=f"write {docs_out.parent.name}/{docs_out.name}/")
    p.add_argument("--populations", type=int, nargs="+", default=list(populations))
    p.add_argument("--runs", type=int, default=runs)
    p.add_argument("--workers", type=int, default=sweep_lib.cpu_cores())
    p.add_argument("--notes", type=Path, help="Markdown reading placed under the tables")
    p.add_argument("--quiet", action="store_true")
    p.add_argument("--no-simulate", action="store_true",
                   help="report what the sweeps hold so far, running nothing")
    return p


def report_places(p, args, docs_out: Path, docs_sweeps: Path):
    """(report folder, sweeps folder, notes text or None) of parsed ``args``."""
    if (args.out is None) == (not args.docs):
        p.error("give one of --out DIR and --docs")
    out = docs_out if args.docs else args.out
    sweeps = docs_sweeps if args.docs else out / "sweeps"
    notes = args.notes.read_text(encoding="utf-8") if args.notes else None
    return out, sweeps, notes


def run_sweeps(models, sweeps: Path, populations, runs: int, workers: int, quiet: bool,
               base: dict | None = None, simulate: bool = True) -> dict:
    """Each model's sweep rows, by name (a finished folder resumes, running nothing).
    ``base``: overrides every model shares, under the model's own. Without
    ``simulate``, the rows the folders hold so far (none for a missing folder)."""
    rows = {}
    for name, label, overrides in models:
        cfg = config_module.load_config(overrides={**(base or {}), **overrides})
        plan = sweep_lib.make_plan(cfg, populations, runs)
        if not quiet:
            print(f"{label}: {sweeps / name}", file=sys.stderr)
        if simulate:
            sweep_lib.execute(plan, sweeps / name, workers=workers, quiet=quiet,
                              command=sys.argv)
        rows[name] = finished_rows(sweeps / name)
    return rows


def finished_rows(folder: Path) -> list[dict]:
    """The results rows of a sweep folder so far; none if it has none yet."""
    if not (folder / "results.csv").exists():
        return []
    try:
        return sweep_analysis.load(folder)[2]
    except sweep_lib.SweepError:
        return []


def summary_rows(rows: dict, models, key: str = "model") -> list[dict]:
    """One row per model and population: success, time to target, safety, order, and
    ``backstop_share``, the fraction of robot-steps whose move the safety check halved
    or cancelled."""
    out = []
    for name, label, _ in models:
        by_population = {}
        for r in rows[name]:
            by_population.setdefault(int(r["population"]), []).append(r)
        for n, runs in sorted(by_population.items()):
            times = [float(r["time_to_target_s"]) for r in runs if r["success"]]
            box = sweep_analysis.box_stats(times)
            orders = sorted(float(r["transit_order"]) for r in runs
                            if not math.isnan(float(r["transit_order"])))
            robot_steps = sum(n * int(r["steps"]) for r in runs)
            held = sum(int(r.get("interventions", 0)) for r in runs)
            out.append({
                key: label, "population": n, "runs": len(runs),
                "successes": sum(bool(r["success"]) for r in runs),
                "median_s": box["median_s"], "q1_s": box["q1_s"], "q3_s": box["q3_s"],
                "max_s": box["max_s"],
                "min_separation_m": min(float(r["min_separation_m"]) for r in runs),
                "median_transit_order": orders[len(orders) // 2] if orders else math.nan,
                "violations": sum(int(r["violations"]) for r in runs),
                "backstop_share": held / robot_steps if robot_steps else math.nan,
            })
    return out


def plot(rows: dict, models, populations, path: Path, title: str, colours) -> None:
    """Box plots of time to target (successful runs), the models side by side at each
    population."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch

    fig = Figure(figsize=(10, 5.6), dpi=100, facecolor="white")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(111)
    width = 0.8 / len(models)
    if not any(r["success"] for name, _, _ in models for r in rows[name]):
        # No run reached the target (or none has run): say so, not an empty axis.
        ax.set_ylim(0, 1)
        ax.set_yticks([])
        ax.text(0.5, 0.5, "no successful runs", transform=ax.transAxes,
                ha="center", va="center", fontsize=12, color="grey")
    for k, ((name, _, _), colour) in enumerate(zip(models, colours)):
        data = [[float(r["time_to_target_s"]) for r in rows[name]
                 if int(r["population"]) == n and r["success"]] for n in populations]
        where = [i + (k - (len(models) - 1) / 2) * width for i in range(len(populations))]
        parts = ax.boxplot([d if d else [math.nan] for d in data], positions=where,
                           widths=width * 0.85, patch_artist=True, manage_ticks=False,
                           flierprops={"markersize": 3, "markeredgecolor": colour})
        for box in parts["boxes"]:
            box.set_facecolor(colour)
            box.set_alpha(0.75)
        for median in parts["medians"]:
            median.set_color("black")
    ax.set_xticks(range(len(populations)), [str(n) for n in populations])
    ax.set_xlabel("robots")
    ax.set_ylabel("time to target [s]")
    ax.set_title(title)
    ax.grid(axis="y", alpha=0.3)
    ax.legend(handles=[Patch(facecolor=c, alpha=0.75, label=label)
                       for (_, label, _), c in zip(models, colours)],
              loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=min(len(models), 5),
              fontsize=9, frameon=False)
    fig.tight_layout()
    fig.savefig(path, format="png")


def cell(value) -> str:
    """A table cell: three significant figures below 10, one decimal above, '-' for NaN."""
    if isinstance(value, float):
        return "-" if math.isnan(value) else f"{value:.3g}" if abs(value) < 10 else f"{value:.1f}"
    return str(value)


def markdown_table(summary: list[dict], columns) -> list[str]:
    """The summary rows as Markdown table lines."""
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    return lines + ["| " + " | ".join(cell(row[c]) for c in columns) + " |" for row in summary]
