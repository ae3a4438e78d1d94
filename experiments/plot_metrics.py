"""Plot a run's flocking metrics over time, from ``flocking_sim.py --save-metrics PATH.csv``.

    python flocking_sim.py --no-video --save-metrics run.csv
    python experiments/plot_metrics.py run.csv --out run_metrics.png

Panels: order (polarisation), cohesion radius, fragments of the sensing graph,
minimum separation and clearance (with their collision limits), and the
centroid's distance to the target.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from cli import ArgumentParser, run_main  # noqa: E402
from outputs import atomic_write, check_png  # noqa: E402
from parameters import ConfigError  # noqa: E402

# The columns the panels draw; centroid_to_target_m is drawn when present.
REQUIRED = ("t_s", "order", "cohesion_radius_m", "fragments", "min_separation_m",
            "min_clearance_m")


def build_parser() -> argparse.ArgumentParser:
    p = ArgumentParser(prog="plot_metrics.py",
                description="Plot flocking metrics over time from a --save-metrics CSV.")
    p.add_argument("csv", metavar="PATH.csv", help="metrics file from flocking_sim.py")
    p.add_argument("--out", metavar="PNG", help="image file (default: PATH.png)")
    p.add_argument("--radius", type=float, default=None,
                   help="robot radius in metres, to draw the collision line (default: "
                        "config RADIUS)")
    p.add_argument("--title", help="figure title")
    return p


def plot_metrics(series: dict, path, radius: float, title: str | None = None) -> None:
    """Draw the metrics time series (dict of column -> array) to ``path``."""
    import render

    plt = render.pyplot("Agg")
    from matplotlib.ticker import MaxNLocator

    t = series["t_s"]
    fig, axes = plt.subplots(5, 1, sharex=True, figsize=(9, 10), dpi=110,
                             constrained_layout=True)
    ax = axes[0]
    ax.plot(t, series["order"], color="#4c72b0")
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("order\n|mean heading|")
    ax = axes[1]
    ax.plot(t, series["cohesion_radius_m"], color="#55a868")
    ax.set_ylabel("cohesion\nradius [m]")
    ax = axes[2]
    ax.step(t, series["fragments"], where="post", color="#8172b2")
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_ylim(0, max(2, float(series["fragments"].max()) + 0.5))
    ax.set_ylabel("fragments")
    ax = axes[3]
    ax.plot(t, series["min_separation_m"], label="min separation (centres)", color="#c44e52")
    ax.plot(t, series["min_clearance_m"], label="min clearance (edge to wall/obstacle)",
            color="#dd8452")
    ax.axhline(2 * radius, color="#c44e52", linestyle=":", linewidth=1,
               label=f"collision: separation < {2 * radius:g} m")
    ax.axhline(0.0, color="#dd8452", linestyle=":", linewidth=1,
               label="collision: clearance < 0")
    ax.set_ylabel("distance [m]")
    # Above the panel, not over the lines (they run along its top as well as its bottom).
    ax.legend(fontsize=7, loc="lower left", bbox_to_anchor=(0.0, 1.0), ncol=2, frameon=False)
    ax = axes[4]
    if "centroid_to_target_m" in series:
        ax.plot(t, series["centroid_to_target_m"], color="#937860")
    ax.set_ylabel("centroid to\ntarget [m]")
    ax.set_xlabel("time [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    fig.suptitle(title or "Flocking metrics over time")
    try:
        atomic_write(path, lambda tmp: fig.savefig(tmp, format="png"), "plot")
    finally:
        plt.close(fig)


def read_series(path) -> dict:
    """The metrics CSV as column -> (T,) float array; ValueError naming ``path`` if a
    column the plot draws is missing or there are no rows."""
    import metrics

    series = metrics.read_csv(path)
    missing = [c for c in REQUIRED if c not in series]
    if missing:
        raise ValueError(f"{path}: missing column {', '.join(missing)} (a metrics CSV from "
                         f"flocking_sim.py --save-metrics has {', '.join(REQUIRED)})")
    if len(series["t_s"]) == 0:
        raise ValueError(f"{path}: no rows")
    return series


def main(argv=None) -> int:
    return run_main(_main, build_parser().parse_args(argv))


def _main(args) -> int:
    from experiments import sweep_lib

    try:
        sweep_lib.check_path_options([("PATH.csv", args.csv), ("--out", args.out)])
        out = args.out or str(Path(args.csv).with_suffix(".png"))
        check_png(out, "plot")
        series = read_series(args.csv)
    except ConfigError:
        raise
    except FileNotFoundError:
        raise ConfigError(f"{args.csv}: no such file") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{args.csv}: not a text file") from None
    except ValueError as exc:   # read_csv's messages name the file
        raise ConfigError(str(exc)) from None
    except OSError as exc:
        raise ConfigError(f"{args.csv}: cannot read: {exc.strerror or exc}") from None
    except csv.Error as exc:
        raise ConfigError(f"{args.csv}: not a CSV file ({exc})") from None
    import config

    radius = config.RADIUS if args.radius is None else args.radius
    if not (radius > 0 and math.isfinite(radius)):
        raise ConfigError(f"--radius: must be > 0, got {radius}")
    plot_metrics(series, out, radius, args.title)
    print(f"wrote {out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
