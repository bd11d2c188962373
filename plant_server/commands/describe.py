"""plant-server describe SCENARIO: what a raw-doubles peer (Simulink's TCP/IP blocks) must be
set to for this scenario: counts, order, names and units of the measurements and controls,
byte order, data type, sample time, ports, who sends first, and the lockstep rule."""
from __future__ import annotations

import argparse
from pathlib import Path

from protocol.endpoints import parse_endpoint
from protocol.raw_format import DTYPES, RawSettings

EXIT_OK = 0
MATLAB_TYPE = {"f64": "double", "f32": "single"}
ORDER_TEXT = {"big": "BigEndian (network order)", "little": "LittleEndian"}


def register(sub) -> None:
    p = sub.add_parser("describe", help="print what Simulink's TCP/IP blocks must be set to for a scenario",
                       description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter,
                       epilog="example:\n  plant-server describe scenarios/pd.toml --endpoint raw+tcp://127.0.0.1:7448\n"
                              "  plant-server serve scenarios/pd.toml --endpoint raw+tcp://127.0.0.1:7448")
    p.add_argument("scenario", metavar="SCENARIO")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--endpoint", metavar="ENDPOINT", help="the raw+tcp://HOST:PORT you will serve on")
    p.set_defaults(func=main)


def describe(measurements, controls, dt: float, settings: RawSettings, endpoint: str) -> str:
    """The text: pure, from the plant's signals and the raw settings."""
    ep = parse_endpoint(endpoint)
    size = DTYPES[settings.dtype][1]
    n_y, n_u = len(measurements), len(controls)
    lines = [f"raw doubles on {endpoint} (no header, no length, no step index; plant = TCP server)", ""]
    if settings.connections == 1:
        lines.append(f"connection      one TCP client socket to {ep.host}, port {ep.port}, both ways")
    else:
        lines += [f"connections     two TCP clients: the Receive block (measurements) to {ep.host}:{ep.port},",
                  f"                the Send block (controls) to {ep.host}:{ep.port + 1}"]
    lines += [
        f"sample time     {dt:g} s (= run.dt; one frame each way per step)",
        f"byte order      {ORDER_TEXT[settings.byte_order]}",
        f"data type       {MATLAB_TYPE[settings.dtype]} ({settings.dtype}, {size} bytes)",
        f"receive block   {n_y} values = {n_y * size} bytes per step (the measurements, order below)",
        f"send block      {n_u} value(s) = {n_u * size} bytes per step (the controls, order below)",
    ]
    if settings.first == "plant":
        lines.append("who sends first the plant: per step, the measurements of step k go out, then the plant "
                     "waits for the controls of step k (Receive before Send in the model)")
    else:
        init = (f"transport.raw.initial_control = {list(settings.initial_control)} replaces it"
                if settings.initial_control is not None else "it is applied as sent")
        lines.append("who sends first the controller: per step, the plant reads a controls frame, then sends the "
                     f"measurements; that frame is the control of step k, computed from step k-1. The first frame "
                     f"(before any measurement): {init}")
    lines += ["",
              "lockstep        the plant advances step k only when the controls of step k have arrived; nothing",
              "                checks the step on the wire, the order does: a value lost or added shifts every",
              "                later one. A silent peer ends the run: at step 0 after run.start_deadline,",
              "                later after run.step_deadline.",
              f"security        loopback peers only, and the addresses in transport.raw.allow "
              f"({', '.join(settings.allow) or 'none'})",
              "", f"measurements ({n_y}, in this order; the trace's columns between t and the first u_):",
              "  MATLAB  index  name                    unit"]
    lines += [f"  {i + 1:>6}  {i:>5}  {name:<22}  {unit}" for i, (name, unit) in enumerate(measurements)]
    lines += ["", f"controls ({n_u}, in this order; the trace's u_ columns):",
              "  MATLAB  index  name                    unit   range"]
    lines += [f"  {i + 1:>6}  {i:>5}  {c[0]:<22}  {c[1]:<5}  [{c[2]:g}, {c[3]:g}]" for i, c in enumerate(controls)]
    return "\n".join(lines)


def main(args) -> int:
    from plant_server.config.scenario import load_scenario
    from plant_server.launch import build_plant
    sc = load_scenario(Path(args.scenario), args.sets)
    plant = build_plant(sc)
    endpoint = args.endpoint or (sc.transport.endpoint if sc.transport.kind == "raw" else "raw+tcp://127.0.0.1:7448")
    print(f"{sc.name}: " + describe(plant.measurements, plant.controls, sc.run.dt, sc.transport.raw, endpoint))
    return EXIT_OK
