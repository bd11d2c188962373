"""plant-server replay: re-run a scenario and check its [expect] table (the CI job), or
re-feed a wire recording to a fresh controller or to the plant and find where they part.
"""
from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
from pathlib import Path

from plant_server.config import expect
from plant_server.config.errors import ScenarioError
from plant_server.replay import against_controller, against_plant
from plant_server.results.wire_recording import read_recording

EXIT_OK, EXIT_DIVERGED, EXIT_USAGE = 0, 1, 2


def register(sub) -> None:
    p = sub.add_parser(
        "replay", help="re-run a scenario and check its [expect], or replay a recording",
        description="With SCENARIO: run it (controllers as separate processes, scheduled swaps "
        "included) and check its [expect] table. With --recording: feed the recorded STATEs to a "
        "fresh controller process (--against controller NAME) or the recorded CONTROLs to the plant "
        "(--against plant) and report the first divergence.",
        epilog="examples:\n  plant-server replay scenarios/ci/passive.toml\n"
               "  plant-server replay --recording results/pd/recording.msgpack --against controller pd\n"
               "  plant-server replay --recording results/pd/recording.msgpack --against controller pd "
               "--set kp=2100\n  plant-server replay --recording results/pd/recording.msgpack --against plant\n"
               "exit status: 0 everything holds / no divergence; 1 an expectation failed or the replay "
               "diverged (a table says where); 2 a broken scenario or recording.",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("scenario", nargs="?", metavar="SCENARIO")
    p.add_argument("--recording", type=Path, metavar="FILE")
    p.add_argument("--against", nargs="+", metavar=("controller|plant", "NAME"),
                   help="'controller NAME' or 'plant'")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help="scenario key (with SCENARIO) or controller parameter (--against controller)")
    p.add_argument("--out", type=Path, metavar="DIR",
                   help="with SCENARIO: the run's results folder, kept (default: a temporary folder, removed "
                        "after the check unless --keep)")
    p.add_argument("--keep", action="store_true",
                   help="with SCENARIO: keep the temporary results folder and print where it is")
    p.add_argument("--rtol", type=float, default=0.0, help="relative tolerance of the comparison (default: exact)")
    p.add_argument("--atol", type=float, default=0.0, help="absolute tolerance of the comparison (default: exact)")
    p.set_defaults(func=main)


def main(args) -> int:
    try:
        if args.recording is None:
            if not args.scenario:
                print("plant-server replay: give SCENARIO, or --recording FILE --against …", file=sys.stderr)
                return EXIT_USAGE
            return replay_scenario(args)
        rec = read_recording(args.recording)
        kind = (args.against or ["controller"])[0]
        if kind == "plant":
            result = against_plant(rec, rtol=args.rtol, atol=args.atol)
        elif kind == "controller":
            spec = args.against[1] if len(args.against) > 1 else None
            result = against_controller(rec, spec, args.sets, rtol=args.rtol, atol=args.atol)
        else:
            print(f"plant-server replay: --against {kind!r}: use 'controller NAME' or 'plant'", file=sys.stderr)
            return EXIT_USAGE
    except (ScenarioError, ValueError, FileNotFoundError) as e:
        print(f"plant-server replay: {e}", file=sys.stderr)
        return EXIT_USAGE
    print(result.report())
    return EXIT_OK if result.first is None else EXIT_DIVERGED


def replay_scenario(args) -> int:
    from plant_server.config.scenario import load_scenario
    from plant_server.launch import run_scenario
    sc = load_scenario(args.scenario, args.sets)
    if not sc.expect:
        print(f"plant-server replay: {sc.source} has no [expect] table: nothing to check", file=sys.stderr)
        return EXIT_USAGE
    temporary = args.out is None
    out = args.out or Path(tempfile.mkdtemp(prefix=f"replay-{sc.name}-"))
    try:
        res = run_scenario(sc, out_dir=out, plots=False, by="plant-server replay")
        if not res.ok:
            print(f"plant-server replay: {sc.name}: the run failed: {res.error}", file=sys.stderr)
            return EXIT_DIVERGED
        checks = expect.check(res.summary, sc.expect)
        failed = [c for c in checks if not c.ok]
        print(expect.table(checks))
        print(f"{sc.name}: {len(checks) - len(failed)}/{len(checks)} expectations hold")
        return EXIT_DIVERGED if failed else EXIT_OK
    finally:
        _settle_results(out, temporary, getattr(args, "keep", False))


def _settle_results(out: Path, temporary: bool, keep: bool) -> None:
    """A temporary run's folder goes unless --keep (then, and with --out, it says where it is)."""
    if temporary and not keep:
        shutil.rmtree(out, ignore_errors=True)
    else:
        print(f"plant-server replay: the run's results are in {out}/", file=sys.stderr)
