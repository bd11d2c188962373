"""plant-server report DIR: summary.json and the plots again, from a results folder's trace
(a crashed run's too) and run.json."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from plant_server.commands.console import print_statistics

EXIT_OK, EXIT_USAGE = 0, 2


def register(sub) -> None:
    rep = sub.add_parser("report", help="rebuild summary.json and plots from a results folder",
                         description="Read DIR/trace.csv (also a partial one from a crashed run) and "
                         "DIR/run.json; write DIR/summary.json statistics and DIR/plots/*.png.")
    rep.epilog = "example:\n  plant-server report results/quickstart"
    rep.formatter_class = argparse.RawDescriptionHelpFormatter
    rep.add_argument("dir", type=Path, metavar="DIR")
    rep.add_argument("--no-plots", action="store_true")
    rep.set_defaults(func=main)


def main(args) -> int:
    from plant_server.results.report import build_report
    if not (args.dir / "trace.csv").is_file():
        print(f"plant-server report: {args.dir} has no trace.csv; give a results folder", file=sys.stderr)
        return EXIT_USAGE
    s = build_report(args.dir, plots=not args.no_plots)
    print(f"{args.dir}: {s.get('last_complete_step')} last complete step, complete={s.get('complete')}")
    print_statistics(s)
    return EXIT_OK
