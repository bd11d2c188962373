"""Running a scenario: build the plant, open the results folder, listen, start the
scenario's controller (another OS process over TCP, or a thread for --transport memory),
serve the run, write the summary.

This is the one module that starts both sides of a run. The in-process (memory) run
imports controller_client lazily; controllers still learn the plant only from WELCOME.
"""
from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
import uuid
from dataclasses import dataclass
from pathlib import Path

from protocol import errors as E
from protocol.endpoints import parse_endpoint
from protocol.transports import listen
from protocol.transports.token import load_token

from .record import Recorder
from .scenario import Scenario
from .security import check_bind
from .server import PlantServer, RunFailed, ServeOptions


@dataclass
class RunResult:
    ok: bool
    summary: dict
    out_dir: Path
    error: str | None = None


def build_plant(sc: Scenario):
    """The scenario's plant: the lumped model, or the finite-element one for catenary 'fe:…'."""
    p = sc.plant
    kwargs = dict(model=p.model, catenary=p.catenary, catenary_params=p.catenary_params or None,
                  direction=p.direction, preload=p.preload, speed_kmh=p.speed,
                  speed_profile=list(p.speed_profile) if p.speed_profile else None,
                  actuator=p.actuator, overrides=p.overrides or None, dt=sc.run.dt,
                  substeps=sc.run.substeps, t0=sc.run.t0, x0=sc.run.x0)
    if p.actuator_params:
        kwargs["actuator_params"] = p.actuator_params
    try:
        if p.catenary.startswith("fe:"):
            from .models.fe_plant import make_fe_plant
            return make_fe_plant(**kwargs)
        from .plant import make_plant
        return make_plant(**kwargs)
    except (ValueError, KeyError, FileNotFoundError) as e:
        raise E.ScenarioError(sc.source, [f"plant: {e}"]) from None


def pin_to_one_cpu() -> int | None:
    """Pin this process (and so the controller it spawns) to one CPU: a lockstep round trip
    between two processes costs ~11 µs on one CPU against ~85 µs across two here."""
    try:
        cpu = sorted(os.sched_getaffinity(0))[-1]
        os.sched_setaffinity(0, {cpu})
        return cpu
    except (AttributeError, OSError):
        return None


def run_meta(sc: Scenario, plant, n_steps: int) -> dict:
    model = plant.describe()
    cat = model.get("catenary", {})
    return {
        "scenario": sc.raw, "scenario_name": sc.name, "scenario_hash": sc.hash, "source": sc.source,
        "n_steps": n_steps, "dt": sc.run.dt, "t0": sc.run.t0, "substeps": sc.run.substeps,
        "measurements": [list(m) for m in plant.measurements],
        "controls": [list(c) for c in plant.controls],
        "plant": {"span": cat.get("span"), "droppers": cat.get("droppers"), "speed_kmh": sc.plant.speed,
                  "model": model},
        "analysis": {"skip_spans": sc.analysis.skip_spans, "filter_hz": sc.analysis.filter_hz},
        "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }


class _ControllerProcess:
    """The scenario's controller as a child process: `controller-client NAME --endpoint …`."""

    def __init__(self, sc: Scenario, endpoint: str, log_path: Path):
        cmd = [sys.executable, "-m", "controller_client", sc.controller.name, "--endpoint", endpoint,
               "--quiet", "--connect-timeout", str(sc.run.connect_timeout)]
        for key, value in sc.controller.params.items():
            cmd += ["--set", f"{key}={_toml_value(value)}"]
        self.log_path = log_path
        self._log = open(log_path, "w")
        self.proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=self._log, stderr=subprocess.STDOUT)

    def dead(self) -> str | None:
        rc = self.proc.poll()
        if rc is None:
            return None
        return f"the controller process exited with status {rc}: {self.tail()}"

    def tail(self) -> str:
        self._log.flush()
        try:
            text = self.log_path.read_text().strip().splitlines()
        except OSError:
            return ""
        return " | ".join(text[-3:]) if text else "(no output)"

    def finish(self, timeout: float = 5.0) -> int | None:
        try:
            return self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            return self.proc.wait(1.0)
        finally:
            self._log.close()


def _toml_value(v) -> str:
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return repr(v)


def run_scenario(sc: Scenario, *, out_dir: Path | None = None, transport: str | None = None,
                 pin: bool | None = None, progress=None, plots: bool | None = None,
                 endpoint: str | None = None, spawn_controller: bool = True) -> RunResult:
    """The main job. `spawn_controller=False` is `serve`: wait for controllers from outside."""
    kind = transport or sc.transport.kind
    ep_text = endpoint or (sc.transport.endpoint if kind == sc.transport.kind else
                           {"tcp": "tcp://127.0.0.1:0", "zenoh": "zenoh://127.0.0.1:0"}.get(kind, ""))
    if kind == "memory":
        ep_text = f"memory://run-{uuid.uuid4().hex[:8]}"
    ep = parse_endpoint(ep_text)
    token = load_token()
    check_bind(ep, token)
    if pin if pin is not None else sc.transport.pin:
        pin_to_one_cpu()
    plant = build_plant(sc)
    n = sc.n_steps
    out = Path(out_dir) if out_dir else sc.results_dir()
    rec = Recorder(out, measurements=plant.measurements, controls=plant.controls, dt=sc.run.dt,
                   t0=sc.run.t0, flush_every=max(1, round(sc.output.flush_every / sc.run.dt)),
                   run_meta=run_meta(sc, plant, n))
    listener = listen(ep, max_frame=sc.transport.max_frame)
    opts = ServeOptions(n_steps=n, dt=sc.run.dt, t0=sc.run.t0, step_deadline=sc.run.step_deadline,
                        handshake_timeout=sc.run.handshake_timeout, connect_timeout=sc.run.connect_timeout,
                        token=token, server_name=f"pantocosim {sc.name}", scenario_hash=sc.hash,
                        controller_params=sc.controller.params, transport=kind)
    server = PlantServer(plant, listener, opts, rec, progress=progress)
    child = thread = None
    thread_error: list[BaseException] = []
    if spawn_controller and kind == "memory":
        thread = _controller_thread(sc, listener.address, token, thread_error)
    elif spawn_controller:
        child = _ControllerProcess(sc, listener.address, out / "controller.log")
        server.peer_alive = child.dead
    else:
        print(f"plant-server: listening on {listener.address} (waiting up to "
              f"{sc.run.connect_timeout:g} s for a controller)", file=sys.stderr, flush=True)
    error = None
    outcome = None
    try:
        outcome = server.serve()
    except RunFailed as e:
        error = str(e)
        if child is not None and child.dead():
            error += f" [{child.tail()}]"
    finally:
        listener.close()
        if thread is not None:
            thread.join(timeout=sc.run.step_deadline + 1.0)
        if child is not None:
            child.finish()
        rec.close()
    return _finish(sc, rec, out, outcome, error, kind, plots)


def _controller_thread(sc, endpoint, token, errors):
    from controller_client.client import run_controller
    from controller_client.controllers import make_controller

    def target():
        try:
            run_controller(make_controller(sc.controller.name, sc.controller.params), endpoint,
                           name=sc.controller.name, token=token, connect_timeout=sc.run.connect_timeout)
        except BaseException as e:  # reported through the server's view of the run
            errors.append(e)

    t = threading.Thread(target=target, name="pantocosim-controller", daemon=True)
    t.start()
    return t


def _finish(sc, rec, out, outcome, error, kind, plots) -> RunResult:
    steps = outcome.steps if outcome else rec.rows_written
    wall = outcome.wall_s if outcome else None
    summary = {
        "complete": error is None, "steps": steps, "n_steps": sc.n_steps,
        "last_complete_step": rec.last_step, "wall_s": wall,
        "steps_per_s": (steps / wall) if wall else None, "transport": kind,
        "controllers": outcome.controllers if outcome else [], "trace_sha256": rec.trace_sha256,
        "scenario_hash": sc.hash, "error": error,
    }
    if outcome and len(outcome.step_times):
        ts = sorted(outcome.step_times)
        q = lambda p: ts[min(len(ts) - 1, int(p * (len(ts) - 1)))] * 1e6  # noqa: E731
        summary["step_time_us"] = {"p50": q(0.5), "p99": q(0.99), "max": ts[-1] * 1e6}
    rec.write_summary(summary)
    from .report import build_report
    summary = build_report(out, plots=sc.output.plots if plots is None else plots)
    return RunResult(ok=error is None, summary=summary, out_dir=out, error=error)
