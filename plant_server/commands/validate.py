"""plant-server validate: regenerate docs/validation.md, our steady-state statistics against
the thesis's Table 3.2 speed by speed, for the representative and a calibrated parameter set
(what was fitted, the leave-speeds-out check recorded in the set's file, plausibility: roll,
head stroke, eigenmodes), predictions on the cases the fit never saw (Tables 3.1, 3.3, 3.4),
the variance per band with and without each damping element and on the FE catenary,
what made the old std flat (head units at the stagger, no catenary damper), the EN 50367
mean-force check and one figure.

Every run is a thesis scenario (scenarios/thesis/*.toml) with --set overrides, stepped
in-process with the passive controller's zero control: the rows, and so the statistics,
that `plant-server run` of the same scenario records. The document is written only here
(its text: plant_server/validation/doc.py).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from plant_server.calibration.stat_table import TableError
from plant_server.config.errors import ScenarioError
from plant_server.validation.doc import IMG, document, figure
from plant_server.validation.thesis import CASES, DEFAULT_OUT, DEFAULT_PARAMS, SCEN, build, rel

EXIT_OK, EXIT_USAGE = 0, 2


def register(sub) -> None:
    p = sub.add_parser("validate", help="regenerate docs/validation.md (ours vs the thesis's Table 3.2)",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter,
                       epilog="The calibrated set's fitted parameters (pantograph and catenary.* rules), its\n"
                              "leave-speeds-out check and bounds come from its file's [calibration] table (written\n"
                              "by plant-server calibrate); validate runs the rest itself (162 steady runs, 24 of them on the\n"
                              "FE catenaries; ~10 minutes on 2 cores).\n"
                              "examples:\n  plant-server validate\n  plant-server validate --params my-fit.toml "
                              "--out /tmp/validation.md\nexit status: 0 written; 2 bad --params or missing files.")
    p.add_argument("--params", type=Path, default=DEFAULT_PARAMS, metavar="FILE",
                   help="calibrated parameter set (default plant_server/data/thesis-2mass-calibrated.toml)")
    p.add_argument("--out", type=Path, default=DEFAULT_OUT, metavar="MD", help="document (default docs/validation.md)")
    p.add_argument("--workers", type=int, default=2, help="processes (2)")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=main)


def main(args) -> int:
    say = (lambda m: None) if args.quiet else (lambda m: print(f"validate: {m}", file=sys.stderr, flush=True))
    if not args.params.is_file():
        print(f"plant-server validate: --params {args.params}: no such file (make one with plant-server "
              "calibrate)", file=sys.stderr)
        return EXIT_USAGE
    missing = [n for n in CASES.values() if not (SCEN / f"{n}.toml").is_file()]
    if missing:
        print(f"plant-server validate: missing scenarios in {SCEN}: {', '.join(missing)}", file=sys.stderr)
        return EXIT_USAGE
    try:
        say(f"running the thesis cases with {rel(args.params)} and the representative set")
        data = build(args.params, workers=max(1, args.workers))
    except (ValueError, ScenarioError, TableError) as exc:
        print(f"plant-server validate: {exc}", file=sys.stderr)
        return EXIT_USAGE
    cmd = "plant-server validate"
    if args.params.resolve() != DEFAULT_PARAMS:
        cmd += f" --params {rel(args.params)}"
    if args.out.resolve() != DEFAULT_OUT:
        cmd += f" --out {rel(args.out)}"
    args.out.parent.mkdir(parents=True, exist_ok=True)
    figure(data, args.out.parent / IMG)
    args.out.write_text(document(data, cmd), encoding="utf-8")
    say(f"wrote {args.out} and {args.out.parent / IMG}")
    return EXIT_OK
