"""Running a scenario: build the plant, check it and the controllers, build the run (run.py:
results folder, listener, serving loop), start the scenario's controllers at its address
(other OS processes over TCP or Zenoh, threads for --transport memory), serve it, and add the
EN 50317 analysis and plots to its summary (results/report.py).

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

from protocol.endpoints import parse_endpoint
from protocol.transports.token import load_token

from .config.checks import plant_problems
from .config.errors import ScenarioError
from .config.scenario import Scenario, toml_value
from .run import PlantRun
from .serving.options import ScheduledSwap, ServeOptions
from .serving.security import check_bind, check_raw_bind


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
            from .plants.fe import make_fe_plant
            return make_fe_plant(**kwargs)
        from .plants.lumped import make_plant
        return make_plant(**kwargs)
    except (ValueError, KeyError, FileNotFoundError) as e:
        raise ScenarioError(sc.source, [f"plant: {e}"]) from None


def pin_to_one_cpu() -> int | None:
    """Pin this process (and so the controller it spawns) to one CPU: a lockstep round trip
    between two processes costs ~11 µs on one CPU against ~85 µs across two here."""
    try:
        cpu = sorted(os.sched_getaffinity(0))[-1]
        os.sched_setaffinity(0, {cpu})
        return cpu
    except (AttributeError, OSError):
        return None


def scenario_meta(sc: Scenario, plant) -> dict:
    """run.json's scenario part, over what every run's has (run.plant_meta)."""
    model = plant.describe()
    cat = model.get("catenary", {})
    return {
        "scenario": sc.raw, "scenario_name": sc.name, "scenario_hash": sc.hash, "source": sc.source,
        "substeps": sc.run.substeps,
        "plant": {"span": cat.get("span"), "droppers": cat.get("droppers"), "speed_kmh": sc.plant.speed,
                  "model": model},
        "analysis": {"skip_spans": sc.analysis.skip_spans, "filter_hz": sc.analysis.filter_hz},
        "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }


@dataclass(frozen=True)
class ControllerSpec:
    """One controller a run starts: the scenario's, a [[standby]] entry, or a swap target."""
    spec: str
    name: str
    params: dict
    standby: bool = False
    shadow: bool = False


def controllers_of(sc: Scenario) -> list[ControllerSpec]:
    out = [ControllerSpec(sc.controller.name, sc.controller.name, sc.controller.params)]
    for s in sc.standby:
        out.append(ControllerSpec(s.controller, s.name, s.params, standby=True, shadow=s.shadow))
    for sw in sc.swaps:  # a swap target nobody declared: start it standby with no parameters
        if sw.to not in {c.name for c in out}:
            out.append(ControllerSpec(sw.to, sw.to, {}, standby=True))
    return out


class _ControllerProcess:
    """A controller as a child process: `controller-client SPEC --endpoint … --name NAME`."""

    def __init__(self, c: ControllerSpec, endpoint: str, log_path: Path, connect_timeout: float):
        cmd = [sys.executable, "-m", "controller_client", c.spec, "--endpoint", endpoint, "--name", c.name,
               "--quiet", "--connect-timeout", str(connect_timeout)]
        cmd += ["--standby"] * c.standby + ["--shadow"] * c.shadow
        for key, value in c.params.items():
            cmd += ["--set", f"{key}={toml_value(value)}"]
        self.name = c.name
        self.log_path = log_path
        self._log = open(log_path, "w")
        self.proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=self._log, stderr=subprocess.STDOUT)

    def dead(self) -> str | None:
        rc = self.proc.poll()
        if rc is None:
            return None
        return f"the controller process {self.name!r} exited with status {rc}: {self.tail()}"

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


def run_scenario(sc: Scenario, *, out_dir: Path | None = None, transport: str | None = None,
                 pin: bool | None = None, progress=None, plots: bool | None = None,
                 endpoint: str | None = None, spawn_controller: bool = True) -> RunResult:
    """The main job. `spawn_controller=False` is `serve`: wait for controllers from outside."""
    kind = parse_endpoint(endpoint).kind if endpoint else (transport or sc.transport.kind)
    kind = "raw" if kind == "raw+tcp" else kind
    ep_text = endpoint or (sc.transport.endpoint if kind == sc.transport.kind else
                           {"tcp": "tcp://127.0.0.1:0", "zenoh": "zenoh://127.0.0.1:0",
                            "raw": "raw+tcp://127.0.0.1:0"}.get(kind, ""))
    if kind == "memory":
        ep_text = f"memory://run-{uuid.uuid4().hex[:8]}"
    ep = parse_endpoint(ep_text)
    token = load_token()
    if kind == "raw":  # the raw peer (Simulink) is started by its user: run waits for it, as serve does
        check_raw_bind(ep, sc.transport.raw.allow)
        spawn_controller = False
    else:
        check_bind(ep, token)
    if pin if pin is not None else sc.transport.pin:
        pin_to_one_cpu()
    plant = build_plant(sc)
    problems = plant_problems(sc, plant) + _controller_problems(sc) if spawn_controller else plant_problems(sc, plant)
    if problems:
        raise ScenarioError(sc.source, problems)
    n = sc.n_steps
    out = Path(out_dir) if out_dir else sc.results_dir()
    swaps = tuple(ScheduledSwap(sw.step if sw.step is not None else int(round(sw.at / sc.run.dt)), sw.to)
                  for sw in sc.swaps)
    opts = ServeOptions(n_steps=n, dt=sc.run.dt, t0=sc.run.t0, step_deadline=sc.run.step_deadline,
                        handshake_timeout=sc.run.handshake_timeout, connect_timeout=sc.run.connect_timeout,
                        token=token, server_name=f"pantocosim {sc.name}", scenario_hash=sc.hash,
                        controller_params=sc.controller.params, transport=kind, swaps=swaps,
                        history=sc.run.swap_history, on_controller_loss=sc.run.on_controller_loss,
                        hold_timeout=sc.run.hold_timeout, start_deadline=sc.run.start_deadline,
                        shadow_lag=sc.run.shadow_lag,
                        wait_for=tuple(c.name for c in controllers_of(sc)) if spawn_controller else ())
    fallback = _fallback_controller(sc) if sc.run.on_controller_loss == "fallback" else None
    children: list[_ControllerProcess] = []
    threads: list[threading.Thread] = []
    thread_errors: list[BaseException] = []
    with PlantRun(plant, ep, opts, out, run_meta=scenario_meta(sc, plant), max_frame=sc.transport.max_frame,
                  flush_every=max(1, round(sc.output.flush_every / sc.run.dt)), fallback=fallback,
                  progress=progress, recording=sc.output.recording, trace_every=sc.output.trace_every,
                  raw=sc.transport.raw) as run:
        try:
            if spawn_controller:
                for c in controllers_of(sc):
                    if kind == "memory":
                        threads.append(_controller_thread(c, run.address, token, sc.run.connect_timeout,
                                                          thread_errors))
                    else:
                        children.append(_ControllerProcess(c, run.address, out / f"controller-{_safe(c.name)}.log",
                                                           sc.run.connect_timeout))
                if children:
                    run.server.peer_alive = lambda: children[0].dead()
                elif threads:  # a controller that failed to start in-process (bad parameter): say so at once
                    run.server.peer_alive = lambda: (f"the controller thread failed: {thread_errors[0]}"
                                                     if thread_errors else None)
            else:
                print(f"plant-server: listening on {run.address} (waiting up to "
                      f"{sc.run.connect_timeout:g} s for a controller)", file=sys.stderr, flush=True)
                if kind == "raw":
                    print(f"plant-server: raw doubles: `plant-server describe {sc.source}` says how to set the "
                          "Simulink blocks", file=sys.stderr, flush=True)
            outcome, failed = run.serve()
            error = None
            if failed is not None:
                error = str(failed)
                dead = [why for c in children if (why := c.dead())]
                if dead:
                    error += " [" + "; ".join(dead) + "]"
        finally:
            for t in threads:
                t.join(timeout=sc.run.step_deadline + 1.0)
            for c in children:
                c.finish()
        why = [f"the controller thread failed: {e}" for e in thread_errors if error and str(e) not in error]
        if why:  # in-process controllers: their own words (the plant may only have seen them go)
            error += " [" + "; ".join(why) + "]"
        run.finish(outcome, error)
    from .results.report import build_report
    summary = build_report(out, plots=sc.output.plots if plots is None else plots)
    return RunResult(ok=error is None, summary=summary, out_dir=out, error=error)


def _controller_problems(sc: Scenario) -> list[str]:
    """Every controller the run starts must exist before anything is started."""
    from controller_client.controllers import REGISTRY
    problems = []
    paths = [("controller.name", sc.controller.name)] + \
            [(f"standby[{i}].controller", s.controller) for i, s in enumerate(sc.standby)] + \
            [(f"swap[{i}].to", s.to) for i, s in enumerate(sc.swaps)
             if s.to not in {x.name for x in sc.standby}]
    for path, spec in paths:
        if ":" not in spec and spec not in REGISTRY:
            problems.append(f"{path}: unknown controller {spec!r}; registered: {', '.join(sorted(REGISTRY))}, "
                            "or 'path/file.py:Class' / 'package.module:Class'")
    return problems


def _safe(name: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in name)


def _fallback_controller(sc: Scenario):
    from controller_client.controllers import ControllerLoadError, make_controller
    try:
        return make_controller(sc.run.fallback)
    except ControllerLoadError as e:
        raise ScenarioError(sc.source, [f"run.fallback: {e}"]) from None


def _controller_thread(c: ControllerSpec, endpoint, token, connect_timeout, errors):
    from controller_client.client import run_controller
    from controller_client.controllers import make_controller

    def target():
        try:
            run_controller(make_controller(c.spec, c.params), endpoint, name=c.name, token=token,
                           connect_timeout=connect_timeout, standby=c.standby, shadow=c.shadow)
        except BaseException as e:  # reported through the server's view of the run
            errors.append(e)

    t = threading.Thread(target=target, name=f"pantocosim-controller-{c.name}", daemon=True)
    t.start()
    return t
