"""The flocking controllers side by side, and each one's classic result reproduced.

    python experiments/compare_controllers.py --out results/controllers
    python experiments/compare_controllers.py --docs --notes docs/controllers/notes.md

Four parts, every run seeded (the same seeds for every controller):

1. **The paper's task.** Every controller of :data:`CONTROLLERS_COMPARED` on the default
   scenario at populations 5, 20, 50 and 100, 20 runs each (``--populations``,
   ``--runs``): success, time to target, smallest separation, order in transit and the
   share of robot-steps whose move the safety backstop halved or cancelled (sweeps in
   ``OUT/sweeps/<controller>/``, resumed when rerun).
2. **The scenario library.** Every controller on each scenario of
   ``experiments/scenarios/`` at its own population, ``--library-runs`` runs each.
3. **Free flocking.** Every controller without a task (``STRATEGY = "none"``) in the
   paper's 10 m arena without obstacles, walled and wrap-around (free space), and in a
   20 m one of each kind: order, fragments, smallest separation and the backstop's
   share, which says whether the controller or the safety check keeps the robots apart
   and off the walls.
4. **Classic results.** Vicsek's order against noise in a periodic box (300 robots,
   density 4 per squared interaction range); Olfati-Saber's Algorithm 1 (no navigation
   term: the flock fragments) against Algorithm 2 (a fixed gamma-agent: one connected
   quasi-lattice, its deviation energy falling), over time.

The report (REPORT.md, summary.csv, library.csv, free_paper_arena.csv,
free_paper_periodic.csv, free.csv, free_periodic.csv, vicsek.csv, olfati_saber.csv, boxplot.png,
vicsek.png, olfati_saber.png) goes to OUT or docs/controllers/, with the reading in
``--notes FILE`` (Markdown) under the tables. The sweeps resume and the classic runs'
results are kept (``OUT/sweeps/classic/``) with the constants they were made with (the
part's own and config.py's), so a rerun only redraws, and runs a part again when its
constants have changed; delete the sweeps folder after changing the code.
"""

from __future__ import annotations

import json
import math
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

import cli  # noqa: E402
import config as config_module  # noqa: E402
import flocking_sim  # noqa: E402
import metrics  # noqa: E402
import outputs  # noqa: E402
from experiments import side_by_side, sweep_lib  # noqa: E402

# (name, label, config overrides): the controllers compared on the task. Pure Vicsek
# has no way to a target; on a task it gets a homing bias (VICSEK_HOMING).
CONTROLLERS_COMPARED = (
    ("paper", "paper (five behaviours)", {"controller": "paper"}),
    ("reynolds", "Reynolds", {"controller": "reynolds"}),
    ("olfati_saber", "Olfati-Saber", {"controller": "olfati_saber"}),
    ("vicsek", "Vicsek + homing", {"controller": "vicsek", "vicsek_homing": 1.0}),
    ("vasarhelyi", "Vasarhelyi", {"controller": "vasarhelyi"}),
)
COLOURS = ("tab:grey", "tab:blue", "tab:green", "tab:orange", "tab:red")
POPULATIONS = (5, 20, 50, 100)
RUNS = 20
LIBRARY_RUNS = 2
LIBRARY_MAX_TIME = 200.0     # [s] a library run taking longer counts as a failure
DOCS_OUT = ROOT / "docs" / "controllers"
DOCS_SWEEPS = ROOT / "results" / "controllers" / "sweeps"
SCENARIOS = ROOT / "experiments" / "scenarios"
TASK_COLUMNS = ("controller", "population", "runs", "successes", "median_s", "q1_s", "q3_s",
                "max_s", "min_separation_m", "median_transit_order", "backstop_share",
                "violations")

# Free flocking: every controller without a task in an arena without obstacles, 30
# robots starting in its middle half. First the paper's 10 m arena, walled and then
# wrap-around (free space proper); then a 20 m one, a quarter of the density, where a
# model without attraction (Vasarhelyi's) no longer gathers its groups. 400 s: time
# for a flock at Vasarhelyi's 0.165 m/s to cross the 20 m box and back, so that groups
# heading apart can meet again in the wrap-around box.
FREE = {"strategy": "none", "obstacles": [], "arena": [0.0, 20.0, 0.0, 20.0],
        "start_region": [5.0, 15.0, 5.0, 15.0], "robots": 30, "max_time": 400.0}
FREE_SEEDS = range(1, 6)
FREE_PERIODIC = {**FREE, "boundary": "periodic"}
FREE_PAPER_ARENA = {**FREE, "arena": [0.0, 10.0, 0.0, 10.0],
                    "start_region": [2.5, 7.5, 2.5, 7.5], "target": [5.0, 5.0]}
FREE_PAPER_PERIODIC = {**FREE_PAPER_ARENA, "boundary": "periodic"}
FREE_COLUMNS = ("controller", "runs", "transit_order", "final_fragments", "min_separation_m",
                "min_clearance_m", "backstop_share", "violations")

# Vicsek in a periodic box: N robots, density 4 per squared interaction range, so the
# box side is sqrt(N / 4) ranges. Vicsek's particles turn at once (no inertia, no turn
# limit), and a step of 0.1 s keeps the runs short (0.022 m a step, under a radius).
VICSEK_ROBOTS = 300
VICSEK_DENSITY = 4.0
VICSEK_NOISES = (0.25, 1.0, 2.0, 3.0, 3.5, 4.0, 4.5, 5.0, 5.5, 2 * math.pi)
VICSEK_SEEDS = range(1, 4)
VICSEK_TIME = 150.0          # [s] per run; order averaged over the second half

# Olfati-Saber from a random start in free space: 100 robots in the middle 15 m of a
# 40 m arena without obstacles, Algorithm 1 (free) and 2 (a gamma-agent at the centre,
# with the bounded pull of the paper's simulations). Fragments and connectivity are
# taken on the paper's proximity net, the pairs within the interaction range r.
OLFATI = {"obstacles": [], "arena": [0.0, 40.0, 0.0, 40.0],
          "start_region": [12.5, 27.5, 12.5, 27.5], "target": [20.0, 20.0], "robots": 100,
          "max_time": 400.0, "controller": "olfati_saber",
          "olfati_saber_gamma_pull": "bounded"}
OLFATI_SEEDS = range(1, 4)
OLFATI_EVERY = 50            # steps between samples of the time series

# What each classic part's kept result was made with (cached() checks it).
VICSEK_SETTINGS = {"robots": VICSEK_ROBOTS, "density": VICSEK_DENSITY,
                   "noises": VICSEK_NOISES, "seeds": list(VICSEK_SEEDS), "time": VICSEK_TIME}
OLFATI_SETTINGS = {"world": OLFATI, "seeds": list(OLFATI_SEEDS), "every": OLFATI_EVERY}


# --------------------------------------------------------------------------------------
# Runs of fixed length, with their metrics (worker processes)
# --------------------------------------------------------------------------------------
def metric_rows(overrides: dict, seed: int, every: int,
                lattice_graph: bool = False) -> tuple[dict, list[dict]]:
    """One run of ``overrides`` from ``seed``: (its summary, its metric rows), with
    fragments and connectivity on the sensing graph, or with ``lattice_graph`` on the
    controller's interaction graph (:func:`metrics.lattice_range`)."""
    cfg = config_module.load_config(overrides=overrides)
    recorder = metrics.MetricsRecorder(
        cfg, every=every, graph_range=metrics.lattice_range(cfg) if lattice_graph else None)
    result = flocking_sim.run(cfg, seed=seed, record=False, on_step=recorder)
    summary = dict(result.summary)
    summary.update(recorder.summary())
    return summary, recorder.rows


def _pool_map(tasks, workers: int):
    """metric_rows over ``tasks`` (its arguments, a tuple each), in order."""
    if workers <= 1:
        return [metric_rows(*t) for t in tasks]
    pool, finished = ProcessPoolExecutor(max_workers=workers), False
    try:
        rows = list(pool.map(metric_rows, *zip(*tasks)))
        finished = True
        return rows
    finally:            # Ctrl-C or kill: the workers stop too, and nothing is leaked
        sweep_lib.stop_pool(pool, kill=not finished)


# --------------------------------------------------------------------------------------
# The parts
# --------------------------------------------------------------------------------------
def library_rows(sweeps: Path, runs: int, workers: int, quiet: bool,
                 simulate: bool = True) -> list[dict]:
    """Every controller on each library scenario at its own population: one row each
    (without ``simulate``, of the runs finished so far)."""
    out = []
    for path in sorted(SCENARIOS.glob("*.toml")):
        for name, label, overrides in CONTROLLERS_COMPARED:
            cfg = config_module.load_config(scenario=str(path), overrides={
                **overrides, "max_time": LIBRARY_MAX_TIME})
            plan = sweep_lib.make_plan(cfg, [cfg.robots], runs)
            folder = sweeps / "library" / path.stem / name
            if simulate:
                sweep_lib.execute(plan, folder, workers=workers, quiet=True,
                                  command=sys.argv)
            rows = side_by_side.finished_rows(folder)
            if not rows:
                continue
            times = [r["time_to_target_s"] for r in rows if r["success"]]
            out.append({"scenario": path.stem, "controller": label, "robots": cfg.robots,
                        "runs": len(rows), "successes": sum(bool(r["success"]) for r in rows),
                        "median_s": float(np.median(times)) if times else math.nan,
                        "min_separation_m": min(r["min_separation_m"] for r in rows),
                        "backstop_share": _share(rows, cfg.robots)})
            if not quiet:
                print(f"library {path.stem} {name}: {out[-1]['successes']} of {runs}",
                      file=sys.stderr)
    return out


def _share(rows, robots: int) -> float:
    """Interventions per robot-step over ``rows`` (results rows or run summaries)."""
    steps = sum(robots * int(r["steps"]) for r in rows)
    return sum(int(r["interventions"]) for r in rows) / steps if steps else math.nan


def free_rows(workers: int, world: dict = FREE) -> list[dict]:
    """Every controller flocking without a task in ``world`` (overrides): one row each
    over FREE_SEEDS."""
    out = []
    for name, label, overrides in CONTROLLERS_COMPARED:
        if name == "vicsek":                            # pure Vicsek: no task to home on
            label, overrides = "Vicsek", {"controller": "vicsek"}
        tasks = [({**world, **overrides}, seed, 100) for seed in FREE_SEEDS]
        runs = [s for s, _ in _pool_map(tasks, workers)]
        out.append({"controller": label, "runs": len(runs),
                    "transit_order": float(np.nanmean([s["transit_order"] for s in runs])),
                    "final_fragments": float(np.mean([s["final_fragments"] for s in runs])),
                    "min_separation_m": min(s["min_separation_m"] for s in runs),
                    "min_clearance_m": min(s["min_clearance_m"] for s in runs),
                    "backstop_share": _share(runs, world["robots"]),
                    "violations": sum(s["violations"] for s in runs)})
    return out


def vicsek_box(robots: int = VICSEK_ROBOTS) -> dict:
    """The overrides of Vicsek's periodic box for ``robots`` at VICSEK_DENSITY."""
    r = config_module.SENSING_RANGE
    side = math.sqrt(robots / VICSEK_DENSITY) * r
    return {"boundary": "periodic", "strategy": "none", "controller": "vicsek",
            "vicsek_homing": 0.0, "obstacles": [], "arena": [0.0, side, 0.0, side],
            "start_region": [0.0, side, 0.0, side], "robots": robots, "max_acceleration": 0.0,
            "max_turn_rate": 0.0, "dt": 0.1, "max_time": VICSEK_TIME}


def vicsek_rows(workers: int) -> list[dict]:
    """Order against noise: mean order over the second half of each run, per noise the
    mean and standard deviation over VICSEK_SEEDS."""
    box = vicsek_box()
    tasks = [({**box, "vicsek_noise": eta}, seed, 50) for eta in VICSEK_NOISES
             for seed in VICSEK_SEEDS]
    results = _pool_map(tasks, workers)
    out = []
    for k, eta in enumerate(VICSEK_NOISES):
        orders = []
        for _, rows in results[k * len(VICSEK_SEEDS):(k + 1) * len(VICSEK_SEEDS)]:
            late = [r["order"] for r in rows if r["t_s"] >= VICSEK_TIME / 2]
            orders.append(float(np.mean(late)))
        out.append({"noise_rad": eta, "runs": len(orders), "order_mean": float(np.mean(orders)),
                    "order_std": float(np.std(orders)),
                    "random_order": 1 / math.sqrt(VICSEK_ROBOTS)})
    return out


def olfati_series(workers: int) -> dict:
    """Algorithm 1 and 2 over time: {algorithm: list of (rows, summary) per seed}."""
    runs = {}
    for algorithm, strategy in ((1, "none"), (2, "rendezvous")):
        tasks = [({**OLFATI, "olfati_saber_algorithm": algorithm, "strategy": strategy},
                  seed, OLFATI_EVERY, True) for seed in OLFATI_SEEDS]
        runs[algorithm] = [(rows, s) for s, rows in _pool_map(tasks, workers)]
    return runs


def cached(path: Path, compute, simulate: bool = True, settings=None):
    """``compute()``'s JSON-able result, kept in ``path`` with the ``settings`` it was
    made with (the part's constants): a rerun (to change the notes, say) reads it
    instead of simulating again, as a finished sweep folder resumes, while a file made
    with other settings is made again, with a warning. Without ``simulate``, None when
    ``path`` holds no result of these settings (the part has not been run). Delete the
    sweeps folder after changing the code."""
    settings = json.loads(json.dumps(settings, default=_plain))    # as read back
    if path.exists():
        kept = json.loads(path.read_text(encoding="utf-8"))
        if isinstance(kept, dict) and kept.get("settings") == settings and "value" in kept:
            return kept["value"]
        if simulate:
            print(f"warning: {path} was made with other settings; running it again",
                  file=sys.stderr)
    if not simulate:
        return None
    text = json.dumps({"settings": settings, "value": compute()}, default=_plain)
    path.parent.mkdir(parents=True, exist_ok=True)
    outputs.atomic_write(path, lambda tmp: Path(tmp).write_text(text, encoding="utf-8"),
                         path.name)
    return json.loads(text)["value"]


def _plain(value):
    """numpy scalars as JSON numbers."""
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"not JSON: {type(value).__name__}")


# --------------------------------------------------------------------------------------
# Pictures
# --------------------------------------------------------------------------------------
def _figure(width: float, height: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=100, facecolor="white")
    FigureCanvasAgg(fig)
    return fig


def plot_vicsek(rows: list[dict], path) -> None:
    fig = _figure(7, 4.6)
    ax = fig.add_subplot(111)
    eta = [r["noise_rad"] for r in rows]
    ax.errorbar(eta, [r["order_mean"] for r in rows], yerr=[r["order_std"] for r in rows],
                marker="o", capsize=3, color="tab:orange",
                label=f"{VICSEK_ROBOTS} robots, {len(VICSEK_SEEDS)} seeds (mean, std)")
    ax.axhline(1 / math.sqrt(VICSEK_ROBOTS), color="grey", linestyle="--",
               label=r"random headings, $1/\sqrt{N}$")
    ax.set_xlabel(r"noise width $\eta$ [rad]")
    ax.set_ylabel("order (polarisation), second half of each run")
    ax.set_ylim(0, 1.05)
    ax.set_title(f"Vicsek: order against noise, periodic box, density "
                 f"{VICSEK_DENSITY:g} per r$^2$")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=9)
    fig.tight_layout()
    fig.savefig(path, format="png")


def plot_olfati(runs: dict, path) -> None:
    fig = _figure(11, 3.8)
    panels = (("deviation_energy", "deviation energy / d$^2$"),
              ("connectivity", "relative connectivity (pairs within r)"),
              ("velocity_mismatch", "velocity mismatch [m$^2$/s$^2$]"))
    colours = {1: "tab:red", 2: "tab:green"}
    for k, (key, label) in enumerate(panels):
        ax = fig.add_subplot(1, 3, k + 1)
        for algorithm, series in runs.items():
            for i, (rows, _) in enumerate(series):
                ax.plot([r["t_s"] for r in rows], [r[key] for r in rows],
                        color=colours[algorithm], alpha=0.8, linewidth=1.2,
                        label=f"Algorithm {algorithm}" if i == 0 else None)
        ax.set_xlabel("t [s]")
        ax.set_title(label, fontsize=10)
        ax.grid(alpha=0.3)
        if key == "velocity_mismatch":
            ax.set_yscale("symlog", linthresh=1e-3)
        if key == "deviation_energy":       # its fall over decades, and 0 on the scale
            ax.set_yscale("symlog", linthresh=1e-4)
        if k == 0:
            ax.legend(fontsize=9)
    fig.suptitle(f"Olfati-Saber from a random start, {OLFATI['robots']} robots, "
                 f"{len(OLFATI_SEEDS)} seeds each", fontsize=11)
    fig.tight_layout()
    fig.savefig(path, format="png")


# --------------------------------------------------------------------------------------
# The report
# --------------------------------------------------------------------------------------
def _csv(rows: list[dict], columns) -> str:
    return sweep_lib.csv_text([columns] + [[sweep_lib.format_cell(r[c]) for c in columns]
                                           for r in rows])


def olfati_rows(runs: dict) -> list[dict]:
    out = []
    for algorithm, series in runs.items():
        finals = [rows[-1] for rows, _ in series]
        out.append({"algorithm": algorithm, "runs": len(series),
                    "final_fragments": float(np.mean([r["fragments"] for r in finals])),
                    "final_connectivity": float(np.mean([r["connectivity"] for r in finals])),
                    "final_deviation_energy": float(np.mean([r["deviation_energy"]
                                                             for r in finals])),
                    "final_velocity_mismatch": float(np.mean([r["velocity_mismatch"]
                                                              for r in finals])),
                    "min_separation_m": min(s["min_separation_m"] for _, s in series),
                    "backstop_share": _share([s for _, s in series], OLFATI["robots"])})
    return out


OLFATI_COLUMNS = ("algorithm", "runs", "final_fragments", "final_connectivity",
                  "final_deviation_energy", "final_velocity_mismatch", "min_separation_m",
                  "backstop_share")
VICSEK_COLUMNS = ("noise_rad", "runs", "order_mean", "order_std", "random_order")
LIBRARY_COLUMNS = ("scenario", "controller", "robots", "runs", "successes", "median_s",
                   "min_separation_m", "backstop_share")


NOT_RUN = ["Not run yet (`--no-simulate` runs nothing): rerun without it."]


def _table(rows: list[dict] | None, columns) -> list[str]:
    """The Markdown table of a part's rows, or a line saying the part has not run."""
    return NOT_RUN if not rows else side_by_side.markdown_table(rows, columns)


def report(parts: dict, populations, runs: int, notes: str | None) -> str:
    lines = ["# Flocking controllers side by side", "",
             "Made by `python experiments/compare_controllers.py --docs`. Every controller "
             "runs on the same robots (TurtleBot3 Burger discs), the same engine and the "
             "same seeds; the safety check (no overlap, no contact, speed limit) applies to "
             "all of them. `backstop_share` is the fraction of robot-steps whose move the "
             "safety check halved or cancelled: near 0, the controller keeps the robots "
             "safe by itself.", "", "Controllers (config overrides on top of config.py):", ""]
    for _, label, overrides in CONTROLLERS_COMPARED:
        text = ", ".join(f"`{k} = {v!r}`" for k, v in overrides.items())
        lines.append(f"- **{label}**: {text}")
    lines += ["", f"## The paper's task (default scenario, {runs} runs per population)", "",
              "![time to target](boxplot.png)", ""]
    lines += _table(parts["task"], TASK_COLUMNS)
    lines += ["", f"## The scenario library ({parts['library_runs']} runs each, at each "
              f"scenario's population, capped at {LIBRARY_MAX_TIME:g} s)", ""]
    lines += _table(parts["library"], LIBRARY_COLUMNS)
    lines += ["", "## Free flocking (no task, no obstacles, "
              f"{FREE['robots']} robots starting in the arena's middle half, "
              f"{FREE['max_time']:g} s, {len(FREE_SEEDS)} seeds; Vicsek without homing)", "",
              "The paper's 10 m arena, walled:", ""]
    lines += _table(parts["free_paper_arena"], FREE_COLUMNS)
    lines += ["", "The same in free space: a wrap-around box of the same size, no walls "
              "(`min_clearance_m` is then inf).", ""]
    lines += _table(parts["free_paper_periodic"], FREE_COLUMNS)
    lines += ["", "A 20 m arena (a quarter of the density), walled:", ""]
    lines += _table(parts["free"], FREE_COLUMNS)
    lines += ["", "The 20 m wrap-around box:", ""]
    lines += _table(parts["free_periodic"], FREE_COLUMNS)
    lines += ["", "## Vicsek: order against noise", ""]
    lines += ["![Vicsek](vicsek.png)", ""] if parts["vicsek"] is not None else []
    lines += _table(parts["vicsek"], VICSEK_COLUMNS)
    lines += ["", "## Olfati-Saber: Algorithm 1 against Algorithm 2", ""]
    lines += ["![Olfati-Saber](olfati_saber.png)", ""] if parts["olfati"] is not None else []
    lines += _table(parts["olfati"], OLFATI_COLUMNS)
    if notes:
        lines += ["", "## Reading", "", notes.strip()]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    p = side_by_side.report_parser("compare_controllers.py", __doc__, DOCS_OUT, POPULATIONS, RUNS)
    p.add_argument("--library-runs", type=int, default=LIBRARY_RUNS)
    args = p.parse_args(argv)
    if args.library_runs < 1:       # before any sweep
        p.error(f"--library-runs: must be >= 1, got {args.library_runs}")
    out, sweeps, notes = side_by_side.report_places(p, args, DOCS_OUT, DOCS_SWEEPS)
    populations = sorted(set(args.populations))
    simulate = not args.no_simulate
    task = side_by_side.run_sweeps(CONTROLLERS_COMPARED, sweeps, populations, args.runs,
                                   args.workers, args.quiet, simulate=simulate)

    # config.py's constants are part of every classic part's settings: a part made
    # before a constant was edited is made again, as a sweep folder of other
    # settings is refused.
    constants = config_module.load_config().to_dict()

    def classic(name, compute, settings):
        return cached(sweeps / "classic" / f"{name}.json", compute, simulate,
                      {**settings, "config": constants})

    def free(world):
        return {"world": world, "seeds": list(FREE_SEEDS), "controllers": CONTROLLERS_COMPARED}

    w = args.workers
    parts = {"task": side_by_side.summary_rows(task, CONTROLLERS_COMPARED, key="controller"),
             "library_runs": args.library_runs,
             "library": library_rows(sweeps, args.library_runs, w, args.quiet, simulate),
             "free_paper_arena": classic("free_paper_arena",
                                         lambda: free_rows(w, FREE_PAPER_ARENA),
                                         free(FREE_PAPER_ARENA)),
             "free_paper_periodic": classic("free_paper_periodic",
                                            lambda: free_rows(w, FREE_PAPER_PERIODIC),
                                            free(FREE_PAPER_PERIODIC)),
             "free": classic("free", lambda: free_rows(w), free(FREE)),
             "free_periodic": classic("free_periodic", lambda: free_rows(w, FREE_PERIODIC),
                                      free(FREE_PERIODIC)),
             "vicsek": classic("vicsek", lambda: vicsek_rows(w), VICSEK_SETTINGS)}
    olfati = classic("olfati_saber", lambda: olfati_series(w), OLFATI_SETTINGS)
    olfati = None if olfati is None else {int(k): v for k, v in olfati.items()}
    parts["olfati"] = None if olfati is None else olfati_rows(olfati)
    out.mkdir(parents=True, exist_ok=True)
    tables = {"summary.csv": (parts["task"], TASK_COLUMNS),
              "library.csv": (parts["library"], LIBRARY_COLUMNS),
              "free_paper_arena.csv": (parts["free_paper_arena"], FREE_COLUMNS),
              "free_paper_periodic.csv": (parts["free_paper_periodic"], FREE_COLUMNS),
              "free.csv": (parts["free"], FREE_COLUMNS),
              "free_periodic.csv": (parts["free_periodic"], FREE_COLUMNS),
              "vicsek.csv": (parts["vicsek"], VICSEK_COLUMNS),
              "olfati_saber.csv": (parts["olfati"], OLFATI_COLUMNS)}
    files = {name: _csv(rows, columns) for name, (rows, columns) in tables.items()
             if rows}                               # a part not run writes no table
    files["REPORT.md"] = report(parts, populations, args.runs, notes)
    for name, content in files.items():
        outputs.atomic_write(out / name, lambda tmp, c=content: Path(tmp).write_text(
            c, encoding="utf-8"), name)
    title = "The default task, controllers side by side (successful runs)"
    outputs.atomic_write(out / "boxplot.png", lambda tmp: side_by_side.plot(
        task, CONTROLLERS_COMPARED, populations, tmp, title, COLOURS), "box plot")
    if parts["vicsek"] is not None:
        outputs.atomic_write(out / "vicsek.png", lambda tmp: plot_vicsek(parts["vicsek"], tmp),
                             "Vicsek plot")
    if olfati is not None:
        outputs.atomic_write(out / "olfati_saber.png", lambda tmp: plot_olfati(olfati, tmp),
                             "Olfati-Saber plot")
    print(f"wrote {out / 'REPORT.md'} and its tables and pictures")
    return 0


if __name__ == "__main__":
    sys.exit(cli.run_main(main, sigterm=True))
