"""Redraw a sweep folder's summary.csv, fit.json and boxplot.png without simulating.

    python experiments/plot_sweep.py results/quick
    python experiments/plot_sweep.py results/quick --out fig6.png --title "Fig. 6 analogue"

Works on a finished or a partial folder (for example one that was interrupted).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from cli import ArgumentParser, run_main  # noqa: E402


def build_parser() -> argparse.ArgumentParser:
    p = ArgumentParser(prog="plot_sweep.py",
                description="Redraw summary.csv, fit.json and boxplot.png of a sweep folder "
                            "from its results.csv and meta.json.")
    p.add_argument("folder", metavar="DIR", help="a folder written by population_sweep.py")
    p.add_argument("--out", metavar="PNG", help="box plot file (default DIR/boxplot.png)")
    p.add_argument("--title", help="first line of the plot title")
    p.add_argument("--quiet", action="store_true", help="print nothing")
    return p


def main(argv=None) -> int:
    return run_main(_main, build_parser().parse_args(argv))


def _main(args) -> int:
    import render
    from experiments import sweep_analysis, sweep_lib

    render.pyplot("Agg")
    sweep_lib.check_path_options([("DIR", args.folder), ("--out", args.out)])
    report = sweep_analysis.analyse(args.folder, png=args.out, title=args.title)
    if not args.quiet:
        print(f"{args.folder}: {report['successes']} of {report['runs']} runs reached the "
              f"target")
        for line in report["fit_lines"]:
            print(line)
        print("wrote " + ", ".join(f for f in report["files"]
                                   if not f.endswith(("results.csv", "meta.json"))))
    return 0


if __name__ == "__main__":
    sys.exit(main())
