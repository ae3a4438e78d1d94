"""The paper's Fig. 5: the same task with 20, 30, 40 and 50 robots, each mid-route.

    python experiments/figure5.py                         # docs/images/figure5.png
    python experiments/figure5.py --seed 3 --out fig5.png --no-default
    python experiments/figure5.py --populations 20 50 --at 0.3

Each panel is one run of the default scenario (config.py) with that population and
the same seed, shown when the run is ``--at`` (default 0.5) of the way to its
time to target (of the time cap if the target is never reached). Panels are drawn
by ``render.Scene``, the code that draws the videos, so they look the same.

The script also writes ``docs/images/default_scenario.png`` (``--default-out``): one
video-sized frame of the default scenario at the same moment, for the README.
"""

from __future__ import annotations

import argparse
import math
import string
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

import config as config_module  # noqa: E402
import flocking_sim as fs  # noqa: E402
import render  # noqa: E402
from config import ConfigError  # noqa: E402

POPULATIONS = (20, 30, 40, 50)   # the paper's four panels
AT = 0.5                         # fraction of the time to target shown
RECORD_EVERY = 10                # keep every 10th step (0.1 s at dt = 0.01 s)
DEFAULT_OUT = ROOT / "docs" / "images" / "figure5.png"
DEFAULT_SCENARIO_OUT = ROOT / "docs" / "images" / "default_scenario.png"


def build_parser() -> argparse.ArgumentParser:
    p = config_module.ArgumentParser(
        prog="figure5.py", description="The paper's Fig. 5: four populations performing "
                                       "the same task, each shown mid-route, as one PNG.")
    p.add_argument("--out", default=str(DEFAULT_OUT), metavar="PATH.png",
                   help=f"figure file (default {DEFAULT_OUT.relative_to(ROOT)})")
    p.add_argument("--seed", type=int, help="seed of every run (default config SEED)")
    p.add_argument("--populations", type=int, nargs="+", default=list(POPULATIONS),
                   metavar="N", help="robots per panel (default 20 30 40 50)")
    p.add_argument("--at", type=float, default=AT, metavar="FRACTION",
                   help="moment shown, as a fraction of each run's time to target "
                        "(default 0.5)")
    p.add_argument("--default-out", default=str(DEFAULT_SCENARIO_OUT), metavar="PATH.png",
                   help="also write one frame of the default scenario at that moment "
                        f"(default {DEFAULT_SCENARIO_OUT.relative_to(ROOT)})")
    p.add_argument("--no-default", action="store_true",
                   help="do not write the default-scenario picture")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    return p


def simulate(cfg, seed: int, quiet: bool) -> dict:
    """One recorded run to the end; its trajectory dict."""
    wall = time.perf_counter()
    result = fs.run(cfg, seed=seed, record=True, record_every=RECORD_EVERY)
    if not quiet:
        s = result.summary
        status = (f"target at {s['time_to_target_s']:.1f} s" if s["success"]
                  else f"target not reached in {s['sim_time_s']:.0f} s")
        print(f"{cfg.robots:3d} robots: {status} ({time.perf_counter() - wall:.0f} s wall)",
              file=sys.stderr)
    return result.trajectory


def moment(traj: dict, at: float) -> int:
    """Index of the recorded sample ``at`` of the way to the target (or the end)."""
    t = np.asarray(traj["t"])
    arrival = float(traj["time_to_target"])
    end = arrival if math.isfinite(arrival) else t[-1]
    return int(np.argmin(np.abs(t - at * end)))


def draw_figure(panels, path: str, seed: int) -> None:
    """Panels (population, trajectory, sample index) in a 2-column grid, one PNG."""
    rows = math.ceil(len(panels) / 2)
    cols = 2 if len(panels) > 1 else 1
    fig = Figure(figsize=(6.2 * cols, 6.3 * rows + 0.9), dpi=100, facecolor="white")
    FigureCanvasAgg(fig)
    top, bottom = 1 - 0.55 / fig.get_figheight(), 0.55 / fig.get_figheight()
    grid = fig.add_gridspec(rows, cols, left=0.07, right=0.98, top=top - 0.055 / rows,
                            bottom=bottom + 0.035 / rows, hspace=0.28, wspace=0.18)
    scene = None
    for k, (n, traj, j) in enumerate(panels):
        ax = fig.add_subplot(grid[k // cols, k % cols])
        scene = render.Scene(ax, render.Background.from_trajectory(traj), fontsize=10,
                             legend=False, title=f"({string.ascii_lowercase[k]})")
        scene.init()
        scene.draw(float(traj["t"][j]), traj["positions"][j],
                   float(traj["time_to_target"]), finished=False)
    fig.suptitle(f"Default scenario, the same task with {_and([p[0] for p in panels])} "
                 f"robots (seed {seed})", y=1 - 0.18 / fig.get_figheight(), fontsize=13)
    fig.legend(handles=scene.legend_handles, loc="lower center", ncol=len(
        scene.legend_handles), frameon=False, fontsize=10, bbox_to_anchor=(0.5, 0.0))
    render.check_snapshot(path)
    render._atomic_write(path, lambda tmp: fig.savefig(tmp, format="png"))


def _and(items) -> str:
    items = [str(i) for i in items]
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " and " + items[-1]


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if not 0.0 <= args.at <= 1.0:
            raise ConfigError(f"--at: must be a fraction in [0, 1], got {args.at}")
        render.check_snapshot(args.out)
        if not args.no_default:
            render.check_snapshot(args.default_out)
        base = config_module.load_config()
        seed = base.seed if args.seed is None else args.seed
        panels, runs = [], {}
        for n in args.populations:
            traj = simulate(base.replace(robots=n), seed, args.quiet)
            runs[n] = traj
            panels.append((n, traj, moment(traj, args.at)))
        draw_figure(panels, args.out, seed)
        if not args.quiet:
            print(f"wrote {args.out}", file=sys.stderr)
        if not args.no_default:
            traj = runs.get(base.robots) or simulate(base, seed, args.quiet)
            j = moment(traj, args.at)
            render.render_replay(traj, None, quiet=True, snapshot=args.default_out,
                                 snapshot_at=float(traj["t"][j]))
            if not args.quiet:
                print(f"wrote {args.default_out}", file=sys.stderr)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
