"""The library API: serve any object with the Plant interface, in a few lines.

    from plant_server.api import serve_plant
    result = serve_plant(MyPlant(), n_steps=5000, endpoint="tcp://127.0.0.1:7447")

A plant needs dt, measurements ((name, unit), ...), controls ((name, unit, lo, hi), ...),
reset() -> y0, step(u) -> y and describe() -> dict (the Plant protocol, plants/base.py). The
run is built like a scenario run (plant_run.py) and writes the same results folder as
`plant-server run` (trace.csv, events.jsonl, run.json, summary.json), without the EN 50317
analysis, which needs a pantograph's measurements.
"""
from __future__ import annotations

from pathlib import Path
from typing import Callable

from protocol.endpoints import parse_endpoint

from .plants.base import Plant
from .plant_run import PlantRun
from .serving.options import ScheduledSwap, ServeOptions


def serve_plant(plant: Plant, *, n_steps: int, endpoint: str = "tcp://127.0.0.1:0",
                out_dir: str | Path = "results/plant", step_deadline: float = 5.0,
                connect_timeout: float = 30.0, token: bytes | None = None, t0: float = 0.0,
                controller_params: dict | None = None, realtime: float | None = None, overrun: str = "warn",
                per_group: bool = False, swaps: tuple[ScheduledSwap, ...] = (), on_controller_loss: str = "abort",
                hold_timeout: float = 60.0, fallback=None,
                on_listening: Callable[[str], None] | None = None, progress=None) -> dict:
    """Listen on `endpoint`, run `n_steps` in lockstep with the first controller that
    connects, and return the summary (plant_run.SUMMARY_KEYS). `on_listening(address)` is called
    once the port is open (start your controller there). Raises RunFailed if the controller
    is lost; summary.json then says how far the run got. `realtime` paces the steps to the wall
    clock (a factor, docs/scenarios.md#real-time-pacing); `overrun` "warn" or "abort".
    `per_group`: a plant with channel groups (plants/groups.py) gets one controller per group,
    each connecting with its group (controller-client --group); else one controller answers every
    channel. `swaps` are scheduled (ScheduledSwap(step, to, group)); `on_controller_loss` is
    abort, hold (`hold_timeout` s) or fallback (to the controller object `fallback`)."""
    ep = parse_endpoint(endpoint)
    opts = ServeOptions(n_steps=n_steps, dt=plant.dt, t0=t0, step_deadline=step_deadline,
                        connect_timeout=connect_timeout, token=token, transport=ep.kind,
                        controller_params=controller_params or {}, realtime=realtime, overrun=overrun,
                        per_group=per_group, swaps=tuple(swaps), on_controller_loss=on_controller_loss,
                        hold_timeout=hold_timeout)
    with PlantRun(plant, ep, opts, out_dir, progress=progress, fallback=fallback) as run:
        if on_listening is not None:
            on_listening(run.address)
        outcome, failed = run.serve()
        summary = run.finish(outcome, str(failed) if failed else None)
    if failed is not None:
        raise failed
    return summary
