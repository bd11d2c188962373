"""controller-client: run a controller against a plant server, one process per controller."""
from __future__ import annotations

import argparse
import json
import sys
import tomllib

from protocol import errors as E
from protocol.about import version_line
from protocol.pipes import quiet_when_stdout_closes
from protocol.transports.token import load_token

from .client import run_controller
from .controllers import REGISTRY, ControllerLoadError, make_controller

EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2

EPILOG = f"""\
registered controllers: {', '.join(sorted(REGISTRY))}
your own: a file and class, e.g. my_ctl.py:MyController, or package.module:Class;
the class needs reset(welcome) and __call__(k, y) -> list of floats.
an FMU (FMI 2.0/3.0 co-simulation, needs pantocosim[fmi]): fmu:path/to/ctrl.fmu; its inputs and
outputs match the plant's measurement and control names (or map them: --set 'inputs={{a="z_head"}}',
--set 'outputs={{u="force"}}'); any other --set is the start value of an FMU parameter.

examples:
  controller-client passive --endpoint tcp://127.0.0.1:7447
  controller-client pd --endpoint tcp://10.0.0.5:7447 --set kp=1500 --set kd=80
  controller-client fmu:build/PDController.fmu --endpoint tcp://127.0.0.1:7447 --set kp=1500
  controller-client lqr --endpoint tcp://127.0.0.1:7447 --group trail   # one pantograph of several

groups: a plant with several pantographs has a channel group each (lead, trail, ...). With
--group the controller answers that pantograph only, and sees its channels under their plain
names (contact_force, force) and its own model: a single-pantograph controller works unchanged.

auth: when the plant has a token, set PANTOCOSIM_TOKEN (or PANTOCOSIM_TOKEN_FILE) here too.
exit status: 0 the run finished (the plant said BYE); 1 the run failed (plant lost, protocol
error, rejected); 2 bad usage (unknown controller, bad parameter).
"""


def _parse_value(text: str):
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def _params_file(path: str) -> dict:
    """A JSON object of parameters (ValueError says what is wrong with the file)."""
    try:
        with open(path, encoding="utf-8") as f:
            params = json.load(f)
    except OSError as e:
        raise ValueError(f"cannot read it ({e.strerror or e})") from None
    except json.JSONDecodeError as e:
        raise ValueError(f"not JSON: {e}") from None
    if not isinstance(params, dict):
        raise ValueError(f"expected a JSON object of parameters, got {type(params).__name__}")
    return params


def _say_connected(name: str, endpoint: str, args: argparse.Namespace):
    """The line that tells a user at a terminal that this controller is in (and the next
    command, a swap to it say, can be typed)."""
    def say(welcome) -> None:
        role = ("active" if welcome.active else "shadow (answers every step, recorded only)" if args.shadow
                else "taking over at the next step" if args.takeover else "standby")
        of = f" of group {welcome.group}" if welcome.group is not None else ""
        print(f"controller-client [{name}]: connected to {endpoint}, {role}{of} ({len(welcome.measurements)} "
              f"measurements, {len(welcome.controls)} control(s), {welcome.n_steps} steps of {welcome.dt:g} s)",
              flush=True)
    return say


def _on_welcome(controller, name: str, say):
    """Once admitted: the controller's notes (an FMU's inputs left at their start values, its
    coarse step), also under --quiet (a spawned controller's log keeps them), then `say`."""
    def welcomed(welcome) -> None:
        for note in getattr(controller, "notes", ()):
            print(f"controller-client [{name}]: note: {note}", file=sys.stderr, flush=True)
        if say is not None:
            say(welcome)
    return welcomed


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="controller-client", description="Connect a controller to a pantocosim plant server and "
        "answer every step until the run ends.", epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--version", action="version", version=version_line("controller-client"))
    p.add_argument("controller", metavar="NAME", help="registered name, or file.py:Class / pkg.mod:Class")
    p.add_argument("--endpoint", required=True, help="the plant's endpoint, e.g. tcp://127.0.0.1:7447")
    p.add_argument("--name", help="the name this controller shows to the plant (default: NAME)")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help="a controller parameter (VALUE read as TOML, else as a string); repeatable")
    p.add_argument("--params-json", metavar="FILE",
                   help="controller parameters as one JSON object (values arrive exactly as written: "
                        "plant-server run hands a scenario's [controller.params] over this way); --set wins")
    p.add_argument("--standby", action="store_true", help="connect without becoming active")
    p.add_argument("--shadow", action="store_true", help="while standby, answer every STATE (recorded only)")
    p.add_argument("--takeover", action="store_true", help="become active at the next step boundary")
    p.add_argument("--group", metavar="GROUP",
                   help="answer one channel group (pantograph) of a plant with several, e.g. lead or trail; "
                        "without it the controller answers every channel")
    p.add_argument("--connect-timeout", type=float, default=10.0, metavar="S",
                   help="seconds to keep trying to reach the plant (default 10)")
    p.add_argument("--quiet", action="store_true", help="print nothing on success (notes still go to stderr)")
    p.add_argument("--zenoh-config", metavar="FILE", help="a Zenoh JSON5 config for zenoh:// endpoints")
    return p


@quiet_when_stdout_closes
def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        params = _params_file(args.params_json) if args.params_json else {}
    except ValueError as e:
        print(f"controller-client: --params-json {args.params_json}: {e}", file=sys.stderr)
        return EXIT_USAGE
    for item in args.sets:
        key, sep, value = item.partition("=")
        if not sep:
            print(f"controller-client: --set {item!r}: expected KEY=VALUE", file=sys.stderr)
            return EXIT_USAGE
        params[key.strip()] = _parse_value(value.strip())
    try:
        controller = make_controller(args.controller, params)
        token = load_token()
    except (ControllerLoadError, E.ConfigError) as e:
        print(f"controller-client: {e}", file=sys.stderr)
        return EXIT_USAGE
    name = args.name or args.controller
    try:
        result = run_controller(controller, args.endpoint, name=name, token=token,
                                connect_timeout=args.connect_timeout, standby=args.standby,
                                shadow=args.shadow, takeover=args.takeover, group=args.group,
                                transport_options={"zenoh_config": args.zenoh_config}
                                if args.zenoh_config and args.endpoint.startswith("zenoh://") else None,
                                on_welcome=_on_welcome(controller, name, None if args.quiet else
                                                       _say_connected(name, args.endpoint, args)))
    except E.ConfigError as e:  # this controller cannot control this plant (ChecksPlant): a usage error
        print(f"controller-client [{name}]: {e}", file=sys.stderr)
        return EXIT_USAGE
    except E.PantocosimError as e:
        print(f"controller-client [{name}]: {e}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print(f"controller-client [{name}]: interrupted", file=sys.stderr)
        return 130
    if not args.quiet:
        print(f"controller-client [{name}]: answered {result.steps_answered} steps; "
              f"plant said: {result.bye.reason}")
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
