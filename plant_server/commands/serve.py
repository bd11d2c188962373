"""plant-server serve SCENARIO --endpoint ENDPOINT: the scenario's plant, listening for the
controllers that connect from other terminals or hosts (controller-client NAME --endpoint …)."""
from __future__ import annotations

import argparse

from plant_server.commands.run import add_scenario_args, run_one


def register(sub) -> None:
    serve = sub.add_parser("serve", help="serve a scenario's plant and wait for a controller to connect",
                           description="Listen on ENDPOINT and run the scenario with the controller that "
                           "connects (controller-client NAME --endpoint ENDPOINT, from any terminal or host).")
    serve.epilog = ("example:\n  plant-server serve scenarios/pd.toml --endpoint tcp://127.0.0.1:7447\n"
                    "  controller-client pd --endpoint tcp://127.0.0.1:7447     # in another terminal")
    serve.formatter_class = argparse.RawDescriptionHelpFormatter
    add_scenario_args(serve)
    serve.add_argument("--endpoint", required=True, metavar="ENDPOINT",
                       help="tcp://HOST:PORT, zenoh://HOST:PORT or raw+tcp://HOST:PORT (raw doubles for "
                            "Simulink's TCP/IP blocks; plant-server describe); port 0 picks a free one; a "
                            "non-loopback HOST needs a token (raw: transport.raw.allow)")
    serve.set_defaults(func=main)


def main(args) -> int:
    return run_one(args, serve=True)
