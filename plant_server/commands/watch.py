"""plant-server watch ENDPOINT: connect to a running plant as an observer (HELLO watch) and
show it live: on a terminal one line refreshed in place, piped one line per second, with
--plot a matplotlib window of the signal's last seconds. The run never waits for the view:
a view that falls behind loses steps and says how many (SPEC.md §4.13)."""
from __future__ import annotations

import argparse
import sys

from protocol import errors as E
from protocol.transports.token import load_token

from plant_server.watch.observer import watch
from plant_server.watch.view import LiveView

TTY_REFRESH_S = 0.25
PIPE_REFRESH_S = 1.0


def register(sub) -> None:
    p = sub.add_parser(
        "watch", help="watch a running plant live (an observer: it never slows the run)",
        description="Connect to a running plant as an observer and show the step, the time, a signal's "
        "mean / std / min over the last second and the active controller, until the run ends. A view "
        "slower than the run skips steps (and says how many); the run never waits for it.",
        epilog="examples:\n  plant-server serve scenarios/pd.toml --endpoint tcp://127.0.0.1:7447 &\n"
               "  plant-server watch tcp://127.0.0.1:7447\n"
               "  plant-server watch tcp://127.0.0.1:7447 --plot --signal z_head\n"
               "exit status: 0 the run finished; 1 the connection was lost or refused; 2 bad usage.",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("endpoint", metavar="ENDPOINT", help="the plant's endpoint, e.g. tcp://127.0.0.1:7447")
    p.add_argument("--signal", default="contact_force",
                   help="the measurement to summarize (default contact_force; on a plant with several pantographs "
                        "each one's G.contact_force, or one pantograph's with --signal trail.contact_force)")
    p.add_argument("--plot", action="store_true", help="also a live matplotlib window of the signal")
    p.add_argument("--name", default="watch", help="this observer's name in the plant's events")
    p.add_argument("--timeout", type=float, default=3600.0, metavar="S",
                   help="give up after S seconds without a message (default 3600: a plant may wait long "
                        "for its controller)")
    p.add_argument("--zenoh-config", metavar="FILE", help="a Zenoh JSON5 config for zenoh:// endpoints")
    p.set_defaults(func=main)


class _Printer:
    """Prints the view's line: in place on a terminal, one line per period when piped."""

    def __init__(self, stream, tty: bool):
        self.stream, self.tty = stream, tty
        self.period = TTY_REFRESH_S if tty else PIPE_REFRESH_S
        self.last = -1e9

    def __call__(self, view: LiveView, now: float) -> None:
        if now - self.last < self.period and view.ended is None:
            return
        self.last = now
        if self.tty:
            self.stream.write("\r" + view.line(now) + "\x1b[K")
        else:
            self.stream.write(view.line(now) + "\n")
        self.stream.flush()


def main(args) -> int:
    printer = _Printer(sys.stdout, sys.stdout.isatty())
    kw = dict(signal=args.signal, name=args.name, token=load_token(), timeout=args.timeout,
              zenoh_config=args.zenoh_config)
    try:
        view = _watch(args, printer, kw)
    except KeyError as e:  # no such signal
        print(f"plant-server watch: {e.args[0]}", file=sys.stderr)
        return 2
    except (E.ConnectError, E.Rejected, E.ConfigError) as e:
        print(f"plant-server watch: {e}", file=sys.stderr)
        return 1
    if printer.tty:
        sys.stdout.write("\n")
    return 0 if view.ended in ("finished", "window closed") else 1


def _watch(args, printer: _Printer, kw: dict) -> LiveView:
    if args.plot:
        from plant_server.watch.plot import can_show, watch_with_plot  # matplotlib only when asked
        why = can_show()
        if why is None:
            return watch_with_plot(args.endpoint, printer, kw)
        print(f"plant-server watch: no --plot window: {why}; showing the text view only", file=sys.stderr)
    return watch(args.endpoint, on_message=printer, **kw)
