"""plant-server swap: ask a running plant to change its active controller (an admin
connection: HELLO role admin, SWAP, wait for SWAP_RESULT)."""
from __future__ import annotations

import argparse
import sys

from protocol import errors as E
from protocol.handshake import client_handshake
from protocol.messages import Swap, SwapResult
from protocol.transports import connect
from protocol.transports.token import load_token


ANSWER_GRACE = 10.0  # s beyond --timeout for the plant's answer (applied, refused or withdrawn) to arrive


def register(sub) -> None:
    p = sub.add_parser(
        "swap", help="swap the active controller of a running plant",
        description="Connect to a running plant as an admin and make the connected controller NAME "
        "the active one, at the next step boundary or at step K. The swap is atomic: step K-1 was "
        "answered by the old controller, step K by the new one.",
        epilog="examples:\n  controller-client lqr --endpoint tcp://127.0.0.1:7447 --standby   # connect it first\n"
               "  plant-server swap --endpoint tcp://127.0.0.1:7447 --to lqr\n"
               "  plant-server swap --endpoint tcp://127.0.0.1:7447 --to lqr --at-step 12000\n"
               "  plant-server swap --endpoint tcp://127.0.0.1:7447 --group trail --to lqr   # one pantograph's\n"
               "with one controller per pantograph (channel group), --group says whose controller is swapped;\n"
               "the other groups' controllers answer on, untouched.\n"
               "exit status: 0 the swap took effect (the effective step is printed); 1 refused or failed;\n"
               "2 bad usage.", formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--endpoint", required=True, help="the plant's endpoint, e.g. tcp://127.0.0.1:7447")
    p.add_argument("--to", required=True, metavar="NAME", help="name of a connected controller")
    p.add_argument("--at-step", type=int, metavar="K", help="the step the new controller answers first")
    p.add_argument("--group", metavar="GROUP",
                   help="the channel group (pantograph, e.g. trail) whose controller to swap, on a plant run "
                        "with one controller per group; NAME is a controller connected to that group")
    p.add_argument("--name", default="swap-cli", help="this admin's name in the plant's events")
    p.add_argument("--timeout", type=float, default=30.0, metavar="S",
                   help="seconds to wait for the plant to apply the swap (default 30); a swap not applied "
                   "by then is withdrawn by the plant and never happens")
    p.add_argument("--zenoh-config", metavar="FILE", help="a Zenoh JSON5 config for zenoh:// endpoints")
    p.set_defaults(func=main)


def request_swap(endpoint: str, to: str, at_step: int | None = None, *, name: str = "swap-cli",
                 token: bytes | None = None, timeout: float = 30.0, zenoh_config: str | None = None,
                 group: str | None = None) -> SwapResult:
    options = {"zenoh_config": zenoh_config} if zenoh_config and endpoint.startswith("zenoh://") else {}
    conn = connect(endpoint, min(timeout, 10.0), token=token, **options)
    ch, _ = client_handshake(conn, name=name, role="admin", token=token, timeout=min(timeout, 10.0))
    try:
        ch.send(Swap(to, at_step, timeout, group))  # the plant withdraws it when we stop waiting
        result = ch.recv(timeout + ANSWER_GRACE)
        if not isinstance(result, SwapResult):
            raise E.UnexpectedMessage(f"expected SWAP_RESULT, got {result.type.name}", peer=ch.peer)
        return result
    finally:
        ch.close()


def main(args) -> int:
    try:
        r = request_swap(args.endpoint, args.to, args.at_step, name=args.name, token=load_token(),
                         timeout=args.timeout, zenoh_config=args.zenoh_config, group=args.group)
    except E.ConfigError as e:
        print(f"plant-server swap: {e}", file=sys.stderr)
        return 2
    except E.PantocosimError as e:
        print(f"plant-server swap: {e}", file=sys.stderr)
        return 1
    if not r.ok:
        print(f"plant-server swap: refused: {r.reason}", file=sys.stderr)
        return 1
    of = f" for group {args.group!r}" if args.group else ""
    print(f"swapped to {r.to!r}{of} at step {r.effective_step}" + (f" ({r.reason})" if r.reason else ""))
    return 0
