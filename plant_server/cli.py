"""plant-server: run, serve and report pantograph-catenary co-simulations."""
# The commands are plant_server/commands/<name>.py (COMMANDS below); this module builds the
# parser from them and turns the errors a user can fix into a message and exit status 2.
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from protocol import errors as E
from protocol.about import version_line
from protocol.pipes import quiet_when_stdout_closes

from .config.errors import ScenarioError

EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2

# Every command: its module (plant_server/commands/<name>.py: `register(sub)` adds the parser
# and sets func=main; `main(args) -> exit status`), in the order --help lists them. Only the
# module of the command asked for is imported (calibrate and validate pull in scipy.optimize:
# ~1.5 s that `plant-server run` should not pay); all of them for --help or a typo.
COMMANDS = {name: f"plant_server.commands.{name}" for name in
            ("run", "serve", "swap", "replay", "calibrate", "study", "validate", "export", "describe", "watch",
             "report")}


class CommandMissing(RuntimeError):
    """A command's module cannot be imported: the installation is broken, not the command line."""


def load_command(module: str):
    import importlib
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as e:
        if e.name is not None and (module == e.name or module.startswith(e.name + ".")):  # it, or its package
            raise CommandMissing(f"the module of this command, {module}, is missing from the installation "
                                 f"in {Path(__file__).parent}: reinstall pantocosim (pip install -e .)") from None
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


def _modules_for(argv: list[str] | None) -> list[str]:
    """The command modules the command line needs: its command's, or all when there is no
    command yet (top-level --help, a typo: list every command)."""
    words = [a for a in (sys.argv[1:] if argv is None else argv) if not a.startswith("-")]
    if words and words[0] in COMMANDS:
        return [COMMANDS[words[0]]]
    return list(COMMANDS.values())


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    """The parser for `argv` (default sys.argv[1:]): only the subcommands it can need."""
    p = argparse.ArgumentParser(prog="plant-server", description=__doc__, epilog=EPILOG,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--version", action="version", version=version_line("plant-server"))
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for module in _modules_for(argv):  # each module adds its own subcommand (register) and runs it (main)
        load_command(module).register(sub)
    return p


@quiet_when_stdout_closes
def main(argv: list[str] | None = None) -> int:
    try:
        args = build_parser(argv).parse_args(argv)
    except CommandMissing as e:
        print(f"plant-server: {e}", file=sys.stderr)
        return EXIT_USAGE
    try:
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


if __name__ == "__main__":
    sys.exit(main())
