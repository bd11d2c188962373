"""plant-server: run, serve and report pantograph-catenary co-simulations."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from protocol import errors as E
from protocol.about import version_line
from protocol.pipes import quiet_when_stdout_closes

from .config.errors import ScenarioError

EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2

# Subcommands that live in their own module: `register(subparsers)` adds the parser and
# sets `func=main`; `main(args) -> exit code`. A module not written yet is simply absent.
# Only the module of the command asked for is imported (calibrate and validate pull in
# scipy.optimize: ~1.5 s that `plant-server run` should not pay); all of them for --help.
PLUGGED_COMMANDS = {"swap": "plant_server.swap_cmd", "replay": "plant_server.replay",
                    "calibrate": "plant_server.calibration.command", "study": "plant_server.studies.command",
                    "validate": "plant_server.validation.thesis", "export": "plant_server.export_cmd",
                    "describe": "plant_server.describe_cmd", "watch": "plant_server.watch.command"}
CORE_COMMANDS = ("run", "serve", "report")


class _Absent:
    @staticmethod
    def register(sub) -> None:
        pass


def _plug(name: str):
    import importlib
    try:
        return importlib.import_module(name)
    except ModuleNotFoundError as e:
        if e.name == name:
            return _Absent
        raise

EPILOG = """\
examples:
  plant-server run scenarios/quickstart.toml                 plant + controller, two processes over TCP
  plant-server run scenarios/quickstart.toml --transport inline   one process, the fastest (same trace)
  plant-server run scenarios/pd.toml --set plant.speed=300 --set controller.params.kp=1500
  plant-server serve scenarios/quickstart.toml --endpoint tcp://127.0.0.1:7447
      then, in another terminal or on another host:
  controller-client pd --endpoint tcp://127.0.0.1:7447
  plant-server report results/quickstart                     statistics + plots, also of a crashed run
  plant-server export results/quickstart --format mat        the trace etc. as one MATLAB file

--set KEY=VALUE overrides a scenario key by its dotted path; VALUE is read as a TOML value,
else as a plain string (e.g. --set plant.catenary="SYT 7.0/9.8").
exit status: 0 success; 1 the run failed (controller lost, protocol error); 2 bad scenario,
bad usage or configuration (every problem is listed with its key path), or a results folder
another run is using (one run per folder: the message names that run's pid and command).
"""


def _add_scenario_args(p: argparse.ArgumentParser) -> None:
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


def _plugged_for(argv: list[str] | None) -> list[str]:
    """The plugged modules the command line needs: its command's, none for a core command,
    all when there is no command yet (top-level --help, a typo: list every command)."""
    words = [a for a in (sys.argv[1:] if argv is None else argv) if not a.startswith("-")]
    if words and words[0] in CORE_COMMANDS:
        return []
    if words and words[0] in PLUGGED_COMMANDS:
        return [PLUGGED_COMMANDS[words[0]]]
    return list(PLUGGED_COMMANDS.values())


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    """The parser for `argv` (default sys.argv[1:]): only the subcommands it can need."""
    p = argparse.ArgumentParser(prog="plant-server", description=__doc__, epilog=EPILOG,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--version", action="version", version=version_line("plant-server"))
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    run = sub.add_parser("run", help="run a scenario: plant + its controller as a separate process",
                         description="Run the scenario: start the plant, start the scenario's controller "
                         "as a separate OS process that connects over TCP (or a thread with --transport "
                         "memory), step in lockstep, write the results folder.")
    run.epilog = ("examples:\n  plant-server run scenarios/quickstart.toml\n"
                  "  plant-server run scenarios/pd.toml --set plant.speed=300 --out results/pd300\n"
                  "  plant-server run scenarios/quickstart.toml --transport memory   # one process, reference trace")
    run.formatter_class = argparse.RawDescriptionHelpFormatter
    _add_scenario_args(run)
    run.add_argument("--transport", choices=("tcp", "zenoh", "memory", "inline", "raw"),
                     help="override transport.kind (raw: raw doubles for Simulink's TCP/IP blocks on a free "
                          "loopback port; the run waits for that peer)")

    serve = sub.add_parser("serve", help="serve a scenario's plant and wait for a controller to connect",
                           description="Listen on ENDPOINT and run the scenario with the controller that "
                           "connects (controller-client NAME --endpoint ENDPOINT, from any terminal or host).")
    serve.epilog = ("example:\n  plant-server serve scenarios/pd.toml --endpoint tcp://127.0.0.1:7447\n"
                    "  controller-client pd --endpoint tcp://127.0.0.1:7447     # in another terminal")
    serve.formatter_class = argparse.RawDescriptionHelpFormatter
    _add_scenario_args(serve)
    serve.add_argument("--endpoint", required=True, metavar="ENDPOINT",
                       help="tcp://HOST:PORT, zenoh://HOST:PORT or raw+tcp://HOST:PORT (raw doubles for "
                            "Simulink's TCP/IP blocks; plant-server describe); port 0 picks a free one; a "
                            "non-loopback HOST needs a token (raw: transport.raw.allow)")

    for module in _plugged_for(argv):  # each module adds its own subcommand (register) and runs it (main)
        _plug(module).register(sub)

    rep = sub.add_parser("report", help="rebuild summary.json and plots from a results folder",
                         description="Read DIR/trace.csv (also a partial one from a crashed run) and "
                         "DIR/run.json; write DIR/summary.json statistics and DIR/plots/*.png.")
    rep.epilog = "example:\n  plant-server report results/quickstart"
    rep.formatter_class = argparse.RawDescriptionHelpFormatter
    rep.add_argument("dir", type=Path, metavar="DIR")
    rep.add_argument("--no-plots", action="store_true")
    return p


def _statistics_lines(s: dict) -> list[str]:
    """The contact force's statistics, the uplift at the support (FE plant) and, for the EN 50318
    reference case, each quantity against its range."""
    cf = s.get("contact_force") or {}
    lines = []
    if cf:
        lines.append("contact force: mean {mean:.1f} N  std {std:.1f} N  max {max:.1f} N  min {min:.1f} N  "
                     "stat_max {stat_max:.1f} N  stat_min {stat_min:.1f} N  loss {loss_pct:.2f} %".format(
                         **{k: (v if v is not None else float('nan'))
                            for k, v in cf.items() if isinstance(v, (int, float, type(None)))}))
    up = (s.get("catenary") or {}).get("uplift_at_support_mm")
    if up is not None:
        lines.append(f"uplift of the contact wire at the support: max {up:.1f} mm "
                     f"(support at x = {s['catenary'].get('support_x_m') or 0.0:g} m)")
    if s.get("en50318"):
        from .analysis.en50318 import check_lines
        lines += check_lines(s["en50318"])
    return lines


def _print_summary(res, label: str) -> None:
    s = res.summary
    rate = f"{s['steps_per_s']:,.0f} steps/s" if s.get("steps_per_s") else "-"
    wall = f"{s['wall_s']:.2f} s" if s.get("wall_s") is not None else "-"
    print(f"{label}: {s.get('steps')} steps over {s.get('transport')} in {wall} ({rate})")
    if rt := s.get("realtime"):
        lat = rt["lateness_us"]
        print(f"real time x{rt['factor']:g}: steps started late by p50 {_num(lat['p50'])} µs, p99 {_num(lat['p99'])} µs, "
              f"max {_num(lat['max'])} µs; {rt['overruns']} overrun(s)")
    for line in _statistics_lines(s):
        print(line)
    if validity := s.get("validity"):
        print(f"warning: {validity['warning']}", file=sys.stderr)
    _print_segments(s)
    for p in s.get("periods") or []:  # a speed-profile run: statistics per steady-speed period
        print(f"  steady {p.get('speed_kmh', 0):5.0f} km/h, t {p.get('t_start', 0):6.1f}–{p.get('t_end', 0):6.1f} s: "
              f"mean {p.get('mean') or float('nan'):.1f} N  std {p.get('std') or float('nan'):.1f} N")
    from plant_server.results.format import RESULT_FILES
    files = [f for f in RESULT_FILES if (Path(res.out_dir) / f).exists()] + (["plots/"] if s.get("plots") else [])
    print(f"results: {res.out_dir}/  ({', '.join(files)})")


def _num(v, fmt: str = ".1f") -> str:
    return format(v, fmt) if isinstance(v, (int, float)) else "-"


def _print_segments(s: dict) -> None:
    """Per controller segment (when the run swapped) and per shadow: their statistics."""
    segments = s.get("segments") or []
    if len(segments) > 1:
        print("per controller (contact force over the part of the evaluation window each covers):")
        for g in segments:
            w, cf = g.get("window") or {}, g.get("contact_force") or {}
            spans = f", {w['spans']:.2f} spans" if isinstance(w.get("spans"), float) else ""
            print(f"  {g['name']:<14} steps {g['from_step']}–{g['to_step']} (window: {w.get('n', 0)} steps{spans}): "
                  f"mean {_num(cf.get('mean'))} N  std {_num(cf.get('std'))} N  max {_num(cf.get('max'))} N  "
                  f"min {_num(cf.get('min'))} N" + ("  [< 1 span]" if g.get("notes") and w.get("n") else ""))
    for sh in s.get("shadows") or []:
        for c, block in (sh.get("requested_control") or {}).items():
            a, b = block["shadow"], block["active"]
            print(f"  shadow {sh['name']} (not applied) requested {c}: mean {_num(a['mean'])} std {_num(a['std'])} "
                  f"{block['unit']}; the active controller's: mean {_num(b['mean'])} std {_num(b['std'])} "
                  f"{block['unit']}; rms difference {_num(block['difference_rms'])} {block['unit']}")


def _run(args, serve: bool) -> int:
    import os
    from .launch import run_scenario
    if args.zenoh_config is not None:  # read by the zenoh transport here and in spawned controllers
        os.environ["PANTOCOSIM_ZENOH_CONFIG"] = str(args.zenoh_config.resolve())
    from .progress import ProgressBar
    from .config.scenario import load_scenario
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
        _say_plots(res)
        return res.exit_status
    if not res.ok:
        print(f"plant-server: run failed: {res.error}", file=sys.stderr)
        if res.summary.get("last_complete_step") is not None:
            print(f"plant-server: partial results in {res.out_dir}/ (last complete step "
                  f"{res.summary.get('last_complete_step')})", file=sys.stderr)
            _say_plots(res)
        return EXIT_FAILED
    if not args.quiet:
        _print_summary(res, sc.name)
    return EXIT_OK


def _say_plots(res) -> None:
    """An incomplete run: where its plots are, or the command that makes them."""
    if not res.plots_wanted or res.summary.get("last_complete_step") is None:
        return
    if res.summary.get("plots"):
        print(f"plant-server: plots of what ran in {res.out_dir}/plots/", file=sys.stderr)
    else:
        print(f"plant-server: no plots were made; `plant-server report {_shell_word(str(res.out_dir))}` makes "
              "them (and the statistics again)", file=sys.stderr)


def _shell_word(a: str) -> str:
    import shlex
    return shlex.quote(a)


def _report(args) -> int:
    from .results.report import build_report
    if not (args.dir / "trace.csv").is_file():
        print(f"plant-server report: {args.dir} has no trace.csv; give a results folder", file=sys.stderr)
        return EXIT_USAGE
    s = build_report(args.dir, plots=not args.no_plots)
    print(f"{args.dir}: {s.get('last_complete_step')} last complete step, complete={s.get('complete')}")
    for line in _statistics_lines(s):
        print(line)
    if validity := s.get("validity"):
        print(f"warning: {validity['warning']}", file=sys.stderr)
    _print_segments(s)
    return EXIT_OK


@quiet_when_stdout_closes
def main(argv: list[str] | None = None) -> int:
    args = build_parser(argv).parse_args(argv)
    try:
        if args.command in ("run", "serve"):
            return _run(args, serve=args.command == "serve")
        if args.command == "report":
            return _report(args)
        if hasattr(args, "func"):
            return args.func(args)
    except ScenarioError as e:
        print(f"plant-server: {e}", file=sys.stderr)
        return EXIT_USAGE
    except (E.ConfigError, E.ConnectError) as e:
        print(f"plant-server: {e}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("plant-server: interrupted", file=sys.stderr)
        return 130
    return EXIT_USAGE


if __name__ == "__main__":
    sys.exit(main())
