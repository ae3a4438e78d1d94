"""A reproduction report: the paper's claims beside a finished sweep's results.

    python experiments/population_sweep.py --out results/paper
    for s in waypoints potential_field dijkstra astar; do
        python experiments/population_sweep.py --strategy $s --runs 10 --out results/$s
    done
    python experiments/reproduction_report.py results/paper \\
        --strategies results/waypoints results/potential_field results/dijkstra results/astar \\
        --notes docs/reproduction/notes.md --docs

Copies summary.csv, boxplot.png and fit.json of the main sweep into the output
folder and writes REPORT.md from them and results.csv (nothing is re-simulated).
The output folder is ``reproduction/`` in the current folder, or ``--out DIR``;
``--docs`` writes the repository's committed report, ``docs/reproduction/``.
Every input is read and checked before anything is written.
"""

from __future__ import annotations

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

import cli  # noqa: E402
import outputs  # noqa: E402
from parameters import ConfigError  # noqa: E402
from experiments import sweep_analysis, sweep_lib  # noqa: E402
from experiments.sweep_lib import SweepError  # noqa: E402

DEFAULT_OUT = "reproduction"            # in the current folder
DOCS_OUT = ROOT / "docs" / "reproduction"
COPIED = ("summary.csv", "boxplot.png", "fit.json")
SUMMARY_COLUMNS = ("population", "runs", "successes", "median_s", "q1_s", "q3_s", "outliers",
                   "max_s", "mean_order", "median_in_target_region",
                   "min_turning_within_limit")
CONFIG_KEYS = ("strategy", "max_time", "completion", "target_tolerance", "radius")


def _unreadable(what, exc) -> SweepError:
    return SweepError(f"{what}: cannot read: {getattr(exc, 'strerror', None) or exc}")


def read_csv(path: Path, columns=()) -> list[dict]:
    """Rows of a CSV file as dicts of text; SweepError naming the file if it cannot be
    read or lacks one of ``columns``."""
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            reader = csv.DictReader(fh)
            rows = list(reader)
            header = reader.fieldnames or []
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise _unreadable(path, exc) from None
    missing = [c for c in columns if c not in header]
    if missing:
        raise SweepError(f"{path}: missing column {', '.join(missing)}")
    return rows


def read_json(path: Path):
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise _unreadable(path, exc) from None
    except ValueError as exc:
        raise SweepError(f"{path}: not valid JSON ({exc})") from None


def num(text: str) -> float:
    return float(text) if text not in ("", None) else math.nan


def summary_rows(folder: Path, columns=SUMMARY_COLUMNS) -> list[dict]:
    """summary.csv of a sweep folder, its numbers checked; SweepError if malformed."""
    path = folder / "summary.csv"
    rows = read_csv(path, columns)
    if not rows:
        raise SweepError(f"{path}: no populations")
    for line_no, row in enumerate(rows, start=2):
        for name in columns:
            try:
                (int if name in ("population", "runs", "successes", "outliers") else num)(
                    row[name])
            except (TypeError, ValueError):
                raise SweepError(f"{path}:{line_no}: {name}: not a number: "
                                 f"{row[name]!r}") from None
    return rows


def load_finished(folder: Path) -> tuple[dict, list[dict]]:
    """(meta, results rows) of a sweep folder that holds at least one finished run."""
    meta, _, results = sweep_analysis.load(folder)
    if not results:
        raise SweepError(f"{folder / 'results.csv'}: no finished runs")
    return meta, results


def sweep_strategy(folder: Path) -> str:
    meta = read_json(folder / "meta.json")
    try:
        return str(meta["config"]["strategy"])
    except (KeyError, TypeError):
        raise SweepError(f"{folder / 'meta.json'}: no config.strategy") from None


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
    for folder in map(Path, folders):
        if not folder.is_dir():
            raise SweepError(f"--strategies {folder}: no such sweep folder")
        name = sweep_strategy(folder)
        rows = summary_rows(folder, ("population", "median_s", "successes", "runs"))
        table[name] = {int(r["population"]): (num(r["median_s"]), int(r["successes"]),
                                              int(r["runs"])) for r in rows}
        populations.update(table[name])
    return sorted(populations), table


def build_parser():
    p = cli.ArgumentParser(prog="reproduction_report.py", description=__doc__.splitlines()[0])
    p.add_argument("sweep", metavar="DIR", help="folder of the paper's full sweep")
    p.add_argument("--strategies", nargs="*", default=[], metavar="DIR",
                   help="folders of sweeps with the other strategies")
    p.add_argument("--second", metavar="DIR",
                   help="a second full sweep of the same task from another start (its "
                        "table follows the first's)")
    p.add_argument("--out", metavar="DIR",
                   help=f"output folder (default {DEFAULT_OUT}/ in the current folder)")
    p.add_argument("--docs", action="store_true",
                   help=f"write the repository's report, {DOCS_OUT.relative_to(ROOT)}/")
    p.add_argument("--notes", metavar="FILE.md", help="a Markdown file appended under 'Notes'")
    return p


def main(argv=None) -> int:
    """The command line; returns the exit code (2 with one ``error:`` line on bad input)."""
    return cli.run_main(_main, build_parser().parse_args(argv))


def _main(args) -> int:
    sweep_lib.check_path_options([("DIR", args.sweep), ("--out", args.out),
                                  ("--notes", args.notes), ("--second", args.second)]
                                 + [("--strategies", d) for d in args.strategies])
    if args.docs and args.out:
        raise ConfigError(f"--docs: writes {DOCS_OUT.relative_to(ROOT)}/; give --out "
                          f"without it")
    out = DOCS_OUT if args.docs else Path(args.out or DEFAULT_OUT)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out}: exists and is not a folder")
    text = report(Path(args.sweep), args.strategies, args.notes,
                  Path(args.second) if args.second else None)
    write(Path(args.sweep), out, text)
    print(f"wrote {out / 'REPORT.md'}")
    return 0


def write(sweep: Path, out: Path, text: str) -> None:
    """Copy the sweep's summary, plot and fit into ``out`` and write REPORT.md there,
    each through a temporary file."""
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"--out {out}: cannot create folder: {exc.strerror or exc}") \
            from None
    for name in COPIED:
        outputs.atomic_write(out / name,
                             lambda tmp, src=sweep / name: shutil.copyfile(src, tmp),
                             "copy", SweepError)
    outputs.atomic_write(out / "REPORT.md",
                         lambda tmp: Path(tmp).write_text(text, encoding="utf-8"),
                         "report", SweepError)


def population_table(summary) -> str:
    """The per-population table of a sweep's summary rows, as Markdown."""
    return "\n".join([
        "| robots | runs | reached | median | q1 | q3 | outliers | max | mean order "
        "| robots in the target region (median) | robot-steps turning within 2.84 rad/s "
        "(worst run) |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ] + [f"| {row['population']} | {row['runs']} | {row['successes']} | "
         f"{num(row['median_s']):.1f} | {num(row['q1_s']):.1f} | {num(row['q3_s']):.1f} | "
         f"{row['outliers']} | {num(row['max_s']):.1f} | {num(row['mean_order']):.2f} | "
         f"{num(row['median_in_target_region']):.0f} | "
         f"{100 * num(row['min_turning_within_limit']):.2f} % |" for row in summary])


def strategy_cell(cell) -> str:
    """A strategy table's cell: the median, with (reached/runs) where not all reached;
    empty for ``None`` (a population that strategy did not run)."""
    if cell is None:
        return ""
    median, ok, total = cell
    return ("-" if math.isnan(median) else f"{median:.1f}") + (
        f" ({ok}/{total})" if ok != total else "")


def report(sweep: Path, strategies, notes, second: Path | None = None) -> str:
    """REPORT.md's text from the sweep folder (and the strategy folders, the notes, a
    second sweep)."""
    meta, results = load_finished(sweep)
    for name in COPIED:
        if not (sweep / name).is_file():
            raise SweepError(f"{sweep / name}: missing; draw it with "
                             f"experiments/plot_sweep.py {sweep}")
    cfg = meta.get("config", {})
    lacking = [k for k in CONFIG_KEYS if k not in cfg] + (
        [] if "master_seed" in meta else ["master_seed"])
    if lacking:
        raise SweepError(f"{sweep / 'meta.json'}: missing {', '.join(lacking)}")
    fit = read_json(sweep / "fit.json")
    series = fit.get("series") if isinstance(fit, dict) else None
    fit = series[0] if isinstance(series, list) and series else None
    try:
        if not fit["chosen"] or not {"formula", "r2", "n_points"} <= set(fit):
            raise KeyError("chosen")
        candidates = sorted(fit["candidates"].items(), key=lambda kv: kv[1]["delta_aic"])
    except (KeyError, TypeError, AttributeError):
        raise SweepError(f"{sweep / 'fit.json'}: no fitted law (a sweep of at least two "
                         f"populations fits one)") from None
    summary = summary_rows(sweep)
    second_summary = None
    if second is not None:
        second_start = load_finished(second)[0].get("config", {}).get("start_region")
        second_summary = summary_rows(second)
    notes_text = None
    if notes:
        try:
            notes_text = Path(notes).read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise _unreadable(f"--notes {notes}", exc) from None
    runs = len(results)
    successes = sum(bool(r["success"]) for r in results)
    violations = sum(int(r["violations"]) for r in results)
    min_sep = min(r["min_separation_m"] for r in results)
    min_clear = min(r["min_clearance_m"] for r in results)
    max_frag = max(int(r["max_fragments"]) for r in results)
    outliers = sum(int(row["outliers"]) for row in summary)
    sessions = [s for s in meta.get("sessions", []) if isinstance(s, dict)]
    first, last = (sessions[0], sessions[-1]) if sessions else ({}, {})
    wall = wall_time(meta)
    commit = last.get("git_commit") or "?"
    command = " ".join(first.get("command") or ["?"])
    versions = meta.get("versions") if isinstance(meta.get("versions"), dict) else {}
    medians = {int(row["population"]): num(row["median_s"]) for row in summary}
    absent = sorted({int(r["population"]) for r in results} - set(medians))
    if absent:
        raise SweepError(f"{sweep / 'summary.csv'}: no row for population "
                         f"{', '.join(map(str, absent))}; redraw it with "
                         f"experiments/plot_sweep.py {sweep}")

    ratios = [r["time_to_target_s"] / medians[int(r["population"])] for r in results]
    worst = max(range(len(results)), key=lambda i: ratios[i])
    blocks = [  # Markdown paragraphs, tables and headings, a blank line between two
        "# Reproduction of the paper's population sweep",
        f"Made by `python experiments/reproduction_report.py` from `{command}` "
        f"(commit `{commit[:12]}`, {last.get('executor', '?')}, engine "
        f"{last.get('engine', '?')}). The paper ran 11 "
        f"populations x 100 runs of its navigation task (Section IV, Fig. 6); so did this "
        f"sweep: {runs} runs, default scenario (`config.py`), strategy `{cfg['strategy']}`, "
        f"a random start per run anywhere in the free space of {cfg.get('start_region')}, "
        f"master seed {meta['master_seed']}, time cap "
        f"{cfg['max_time']:g} s, completion `{cfg['completion']}` (flock centroid within "
        f"{cfg['target_tolerance']:g} m of the target).",
        "## The paper's claims beside the measured results",
        "\n".join([
            "| claim (paper) | measured here |",
            "|---|---|",
            f"| 100 % success over 1100 runs | {successes} of {runs} runs reached the target "
            f"({100.0 * successes / runs:.1f} %) |",
            f"| some runs are long outliers | {outliers} outliers beyond the Tukey whiskers "
            f"in all; the longest relative to its population's median took "
            f"{results[worst]['time_to_target_s']:.1f} s at {results[worst]['population']} "
            f"robots, {100 * (ratios[worst] - 1):.0f} % above the median (see the box plot) |",
            f"| time depends on population and \"can be represented by a mathematical "
            f"function\" | {fit['chosen']} law chosen by AIC: `{fit['formula']}` s, R^2 = "
            f"{fit['r2']:.3f} over {fit['n_points']} runs |",
            f"| (implicit) robots do not collide | {violations} safety violations; smallest "
            f"centre distance {min_sep:.6f} m (contact at {2 * cfg['radius']:.3f} m), "
            f"smallest clearance to walls and obstacles {min_clear:.4f} m |",
            f"| the swarm moves as one flock | largest number of fragments of the 3.5 m "
            f"sensing graph in any sampled second of any run: {max_frag} |",
            f"| (not in the paper) wall time | {wall / 60:.1f} min on {os.cpu_count()} cores "
            f"({cpu_model()}), Python {versions.get('python')}, numpy "
            f"{versions.get('numpy')} |",
        ]),
        "Other candidate laws (smaller delta AIC is better):",
        "\n".join(["| law | formula | R^2 | delta AIC |", "|---|---|---|---|"]
                  + [f"| {name} | `{c['formula']}` | {c['r2']:.3f} | {c['delta_aic']:.1f} |"
                     for name, c in candidates]),
        "## Time to target per population (s)",
        population_table(summary),
        "![Box plot of the time to the target against population, with the fitted law]"
        "(boxplot.png)",
    ]
    if second_summary is not None:
        total = sum(int(r["runs"]) for r in second_summary)
        reached = sum(int(r["successes"]) for r in second_summary)
        blocks += [
            "## The same task from another start (s)",
            f"A second sweep, `{second}`: the same populations, runs and seeds, robots "
            f"starting in {second_start}. {reached} of {total} runs reached the target.",
            population_table(second_summary),
        ]
    if strategies:
        populations, table = strategy_rows([sweep] + list(strategies))
        runs_each = {name: max(r for _, _, r in cells.values()) for name, cells in table.items()}
        blocks += [
            "## Median time to target by strategy (s)",
            "Each cell: median over the runs of that population (reached / runs where not "
            "all reached). The reactive column is the full sweep above; the others ran "
            + ", ".join(f"{name} {runs_each[name]}" for name in table if name != cfg["strategy"])
            + " runs per population with the same seeds.",
            "\n".join(["| robots | " + " | ".join(table) + " |", "|---|" + "---|" * len(table)]
                      + [f"| {n} | " + " | ".join(strategy_cell(table[name].get(n))
                                                  for name in table) + " |"
                         for n in populations]),
        ]
    if notes_text is not None:
        blocks += ["## Notes", notes_text.strip()]
    return "\n\n".join(blocks) + "\n"


if __name__ == "__main__":
    sys.exit(main())
