"""plant-server export DIR --format mat|npz [--out FILE]: a results folder as one MATLAB or
numpy file (plant_server/results/export.py says what it holds)."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

EXIT_OK, EXIT_USAGE = 0, 2


def register(sub) -> None:
    p = sub.add_parser("export", help="write a results folder as a .mat (MATLAB) or .npz (numpy) file",
                       description="Every trace column as a variable named after the column without its "
                       "unit (contact_force, z_head, u_force, ...), with units, summary and scenario as "
                       "metadata (summary and scenario as JSON text: jsondecode in MATLAB).",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       epilog="examples:\n  plant-server export results/quickstart --format mat\n"
                              "  plant-server export results/quickstart --format npz --out quick.npz\n"
                              "MATLAB: load('results/quickstart/trace.mat'); plot(x, contact_force); "
                              "s = jsondecode(summary);")
    p.add_argument("dir", type=Path, metavar="DIR", help="a results folder (a crashed run's too)")
    p.add_argument("--format", required=True, choices=("mat", "npz"))
    p.add_argument("--out", type=Path, metavar="FILE", help="the file to write (default DIR/trace.mat or .npz)")
    p.set_defaults(func=main)


def main(args) -> int:
    from plant_server.results.export import export_results
    try:
        path = export_results(args.dir, args.format, args.out)
    except (FileNotFoundError, ValueError) as e:
        print(f"plant-server export: {e}", file=sys.stderr)
        return EXIT_USAGE
    print(f"plant-server export: {path}")
    return EXIT_OK
