"""The paper's Fig. 5: the same task with 20, 30, 40 and 50 robots, each mid-route.

    python experiments/figure5.py                         # figure5.png, here
    python experiments/figure5.py --seed 3 --out fig5.png
    python experiments/figure5.py --populations 20 50 --at 0.3
    python experiments/figure5.py --docs                  # the README's two pictures

Each panel is one run of the default scenario (config.py) with that population and
the same seed, shown when the run is ``--at`` (default 0.5) of the way to its
time to target (of the time cap if the target is never reached). Panels are drawn
by ``render.Scene``, the code that draws the videos, so they look the same.

``--default-out PATH.png`` also writes one video-sized frame of the default
scenario at the same moment. ``--docs`` regenerates the repository's pictures,
``docs/images/figure5.png`` and ``docs/images/default_scenario.png`` (with
``--no-default``, only the first); nothing under ``docs/`` is written without it.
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

import render  # noqa: E402  (first: it imports matplotlib whatever MPLBACKEND says)
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

import cli  # noqa: E402
import config as config_module  # noqa: E402
import flocking_sim as fs  # noqa: E402
import resources  # noqa: E402
from parameters import ConfigError  # noqa: E402
from experiments import sweep_lib  # noqa: E402

POPULATIONS = (20, 30, 40, 50)   # the paper's four panels
AT = 0.5                         # fraction of the time to target shown
RECORD_EVERY = 10                # keep every 10th step (0.1 s at dt = 0.01 s)
DEFAULT_OUT = "figure5.png"     # in the current folder
DOCS_OUT = ROOT / "docs" / "images" / "figure5.png"
DOCS_SCENARIO_OUT = ROOT / "docs" / "images" / "default_scenario.png"


def build_parser() -> argparse.ArgumentParser:
    p = cli.ArgumentParser(
        prog="figure5.py", description="The paper's Fig. 5: four populations performing "
                                       "the same task, each shown mid-route, as one PNG.")
    p.add_argument("--out", metavar="PATH.png",
                   help=f"figure file (default {DEFAULT_OUT} in the current folder)")
    p.add_argument("--seed", type=int, help="seed of every run (default config SEED)")
    p.add_argument("--populations", type=int, nargs="+", default=list(POPULATIONS),
                   metavar="N", help="robots per panel (default 20 30 40 50)")
    p.add_argument("--at", type=float, default=AT, metavar="FRACTION",
                   help="moment shown, as a fraction of each run's time to target "
                        "(default 0.5)")
    p.add_argument("--default-out", metavar="PATH.png",
                   help="also write one video-sized frame of the default scenario at "
                        "that moment")
    p.add_argument("--docs", action="store_true",
                   help=f"regenerate the repository's pictures: write "
                        f"{DOCS_OUT.relative_to(ROOT)} and "
                        f"{DOCS_SCENARIO_OUT.relative_to(ROOT)}")
    p.add_argument("--no-default", action="store_true",
                   help="with --docs, do not write the default-scenario picture")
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
        scene.draw(float(traj["t"][j]), traj["positions"][j], float(traj["time_to_target"]),
                   finished=False, headings=traj["headings"][j])
    fig.suptitle(f"Default scenario, the same task with {_and([p[0] for p in panels])} "
                 f"robots (seed {seed})", y=1 - 0.18 / fig.get_figheight(), fontsize=13)
    fig.legend(handles=scene.legend_handles, loc="lower center", ncol=len(
        scene.legend_handles), frameon=False, fontsize=10, bbox_to_anchor=(0.5, 0.0))
    render.check_snapshot(path)
    render._atomic_write(path, lambda tmp: fig.savefig(tmp, format="png"))


def _and(items) -> str:
    items = [str(i) for i in items]
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " and " + items[-1]


def output_paths(args) -> tuple[str, str | None]:
    """(figure path, default-scenario picture path or None) from the options."""
    sweep_lib.check_path_options([("--out", args.out), ("--default-out", args.default_out)])
    if args.docs:
        given = [flag for flag, value in (("--out", args.out),
                                           ("--default-out", args.default_out)) if value]
        if given:
            raise ConfigError(f"--docs: writes {DOCS_OUT.relative_to(ROOT)} and "
                              f"{DOCS_SCENARIO_OUT.relative_to(ROOT)}; give "
                              f"{' and '.join(given)} without it")
        return str(DOCS_OUT), None if args.no_default else str(DOCS_SCENARIO_OUT)
    if args.no_default and args.default_out:
        raise ConfigError("--no-default: contradicts --default-out")
    return args.out or DEFAULT_OUT, args.default_out


def preflight(base, populations, seed: int) -> None:
    """Refuse, before simulating any panel, a population that cannot be placed or
    whose recorded run cannot fit in memory."""
    steps = int(base.max_time / base.dt) // RECORD_EVERY + 2
    for n in populations:
        try:
            cfg = base.replace(robots=n)
            resources.check_run_fits(cfg, fs.uses_sparse(cfg), 1, steps)
            fs.place_robots(cfg, fs.make_world(cfg), np.random.default_rng(seed))
        except ConfigError as exc:
            raise ConfigError(f"--populations {n}: {exc}") from None


def main(argv=None) -> int:
    return cli.run_main(_main, build_parser().parse_args(argv), sigterm=True)


def _main(args) -> int:
    if not 0.0 <= args.at <= 1.0:
        raise ConfigError(f"--at: must be a fraction in [0, 1], got {args.at}")
    out, default_out = output_paths(args)
    render.check_snapshot(out)
    if default_out:
        render.check_snapshot(default_out)
    base = config_module.load_config(overrides={} if args.seed is None else {"seed": args.seed})
    seed = base.seed
    preflight(base, args.populations, seed)
    panels, runs = [], {}
    for n in args.populations:
        traj = simulate(base.replace(robots=n), seed, args.quiet)
        runs[n] = traj
        panels.append((n, traj, moment(traj, args.at)))
    draw_figure(panels, out, seed)
    if not args.quiet:
        print(f"wrote {out}", file=sys.stderr)
    if default_out:
        traj = runs.get(base.robots) or simulate(base, seed, args.quiet)
        j = moment(traj, args.at)
        render.render_replay(traj, None, quiet=True, snapshot=default_out,
                             snapshot_at=float(traj["t"][j]))
        if not args.quiet:
            print(f"wrote {default_out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
