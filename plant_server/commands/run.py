"""plant-server run SCENARIO: the plant here, the scenario's controllers started as separate
processes (or threads, or called inline), lockstep, the results folder. Also what `serve`
shares with it: the scenario arguments and running one scenario to its exit status."""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from plant_server.commands.console import print_summary, say_plots

EXIT_OK, EXIT_FAILED = 0, 1


def register(sub) -> None:
    run = sub.add_parser("run", help="run a scenario: plant + its controller as a separate process",
                         description="Run the scenario: start the plant, start the scenario's controller "
                         "as a separate OS process that connects over TCP (or a thread with --transport "
                         "memory), step in lockstep, write the results folder.")
    run.epilog = ("examples:\n  plant-server run scenarios/quickstart.toml\n"
                  "  plant-server run scenarios/pd.toml --set plant.speed=300 --out results/pd300\n"
                  "  plant-server run scenarios/quickstart.toml --transport memory   # one process, reference trace")
    run.formatter_class = argparse.RawDescriptionHelpFormatter
    add_scenario_args(run)
    run.add_argument("--transport", choices=("tcp", "zenoh", "memory", "inline", "raw"),
                     help="override transport.kind (raw: raw doubles for Simulink's TCP/IP blocks on a free "
                          "loopback port; the run waits for that peer)")
    run.set_defaults(func=main)


def add_scenario_args(p: argparse.ArgumentParser) -> None:
    """The arguments of a command that runs one scenario (run, serve)."""
    p.add_argument("scenario", metavar="SCENARIO", help="a scenario file (TOML)")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario key, e.g. plant.speed=300; repeatable")
    p.add_argument("--out", type=Path, metavar="DIR", help="results folder (default: the scenario's output.dir)")
    p.add_argument("--pin", metavar="auto|none|N",
                   help="pin plant and controllers to one CPU: auto (the default for local runs: the least "
                        "busy CPU), none, or the CPU number N (overrides transport.pin)")
    p.add_argument("--no-pin", action="store_true", help="the same as --pin none")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--quiet", action="store_true", help="no progress bar, no summary")
    p.add_argument("--realtime", nargs="?", const=1.0, type=float, metavar="FACTOR",
                   help="pace the steps to the wall clock (hardware in the loop): step k starts at "
                        "t0 + k*dt/FACTOR; FACTOR 1 (the default) is real time, 2 twice as fast; sets "
                        "run.realtime (run.overrun = warn | abort says what a late step does)")
    p.add_argument("--zenoh-config", type=Path, metavar="FILE",
                   help="a Zenoh JSON5 config (routers, other hosts, TLS, user/password) for zenoh:// "
                        "endpoints; the controllers the run starts use it too")


def main(args) -> int:
    return run_one(args, serve=False)


def run_one(args, serve: bool) -> int:
    """Run args.scenario (serve: wait for controllers at args.endpoint instead of starting
    them); print the summary, or what failed and where the partial results are."""
    from plant_server.config.scenario import load_scenario
    from plant_server.launch import run_scenario
    from plant_server.progress import ProgressBar
    if args.zenoh_config is not None:  # read by the zenoh transport here and in spawned controllers
        os.environ["PANTOCOSIM_ZENOH_CONFIG"] = str(args.zenoh_config.resolve())
    sets = args.sets + ([f"run.realtime={args.realtime!r}"] if args.realtime is not None else [])
    sc = load_scenario(args.scenario, sets)
    for note in sc.notes:
        print(f"plant-server: note: {note}", file=sys.stderr)
    bar = None if args.quiet else ProgressBar(sc.n_steps, label=sc.name)
    res = run_scenario(sc, out_dir=args.out, transport=getattr(args, "transport", None),
                       pin="none" if args.no_pin else args.pin, progress=bar, plots=False if args.no_plots else None,
                       endpoint=getattr(args, "endpoint", None), spawn_controller=not serve,
                       by="plant-server serve" if serve else "plant-server run")
    if res.exit_status is not None:
        print(f"plant-server: {res.error}; results so far in {res.out_dir}/ (last complete step "
              f"{res.summary.get('last_complete_step')})", file=sys.stderr)
        say_plots(res)
        return res.exit_status
    if not res.ok:
        print(f"plant-server: run failed: {res.error}", file=sys.stderr)
        if res.summary.get("last_complete_step") is not None:
            print(f"plant-server: partial results in {res.out_dir}/ (last complete step "
                  f"{res.summary.get('last_complete_step')})", file=sys.stderr)
            say_plots(res)
        return EXIT_FAILED
    if not args.quiet:
        print_summary(res, sc.name)
    return EXIT_OK
