"""Running a scenario: build the plant, check it and the controllers, build the run (plant_run.py:
results folder, listener, serving loop), start the scenario's controllers at its address
(other OS processes over TCP or Zenoh, threads for --transport memory, called in the plant's
own thread for --transport inline), serve it, and add the
EN 50317 analysis and plots to its summary (results/report.py).

This is the one module that starts both sides of a run. The in-process (memory, inline) runs
import controller_client lazily; controllers still learn the plant only from WELCOME.
"""
from __future__ import annotations

import secrets
import signal
import sys
import threading
import time
import uuid
from dataclasses import dataclass
from pathlib import Path

from protocol.endpoints import parse_endpoint
from protocol.transports.token import load_token

from .config.checks import scenario_plant_problems
from .config.controllers import group_problems
from .config.errors import ScenarioError
from .config.scenario import Scenario
from .results.folder_lock import FolderLock
from .results.previous import check_replaceable
from .plant_run import PlantRun
from .plants.base import plant_problems
from .serving.groups import plant_groups
from .serving.options import RunStopped, ScheduledSwap, ServeOptions
from .serving.security import check_where
from .spawned import ControllerProcess, Spawned
from .stopping import stop_on_signals


@dataclass
class RunResult:
    ok: bool
    summary: dict
    out_dir: Path
    error: str | None = None
    exit_status: int | None = None  # a run a signal stopped: 128 + the signal
    plots_wanted: bool = False  # asked for (output.plots, not --no-plots): summary["plots"] lists those made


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
    from .plants.parameters import pantograph_parameter_problems, plant_parameter_problems
    # a key the chosen models do not use: before building
    if problems := plant_parameter_problems(p) + pantograph_parameter_problems(p):
        raise ScenarioError(sc.source, problems)
    if len(p.pantographs) > 1 and not p.catenary.startswith("fe:"):
        raise ScenarioError(sc.source, [
            f"plant.pantographs: {len(p.pantographs)} pantographs on catenary {p.catenary!r}: a lumped catenary "
            "carries one pantograph (it has no waves to carry from one to the next); use an fe: catenary "
            "(plant.catenary = \"fe:SYT 15/15\" or \"fe:en50318\") or one [[plant.pantographs]] entry"])
    if len(p.pantographs) == 1 and not p.catenary.startswith("fe:"):  # one pantograph: its keys, ungrouped
        kwargs.update({k: v for k, v in p.pantographs[0].as_dict().items() if k not in ("name", "position")})
        kwargs["actuator_params"] = kwargs["actuator_params"] or None
    try:
        if p.catenary.startswith("fe:"):
            from .plants.fe import make_fe_plant
            groups = [pg.as_dict() for pg in p.pantographs] or None
            return make_fe_plant(**kwargs, duration=sc.n_steps * sc.run.dt, pantographs=groups)  # sized to the run
        from .plants.lumped import make_plant
        return make_plant(**kwargs)
    except (ValueError, KeyError, FileNotFoundError) as e:
        raise ScenarioError(sc.source, [f"plant: {e}"]) from None


def pin_to_one_cpu(choice: str | int = "auto") -> int | None:
    """Pin this process (and so the controller it spawns) to one CPU (cpu_pin.py): a lockstep
    round trip between two processes costs ~11 µs on one CPU against ~85 µs across two here."""
    from .cpu_pin import pin
    return pin(choice)


def scenario_meta(sc: Scenario, plant) -> dict:
    """run.json's scenario part, over what every run's has (plant_run.plant_meta)."""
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
    group: str | None = None  # the pantograph it answers ([controllers.GROUP]); None: every channel


def controllers_of(sc: Scenario) -> list[ControllerSpec]:
    """Every controller the run starts: the active one (one per group with [controllers.GROUP]),
    the standbys, and the swap targets nobody declared (standby, no parameters)."""
    if sc.controllers:
        out = [ControllerSpec(c.name, c.name, c.params, group=g) for g, c in sc.controllers.items()]
    else:
        out = [ControllerSpec(sc.controller.name, sc.controller.name, sc.controller.params)]
    for s in sc.standby:
        out.append(ControllerSpec(s.controller, s.name, s.params, standby=True, shadow=s.shadow, group=s.group))
    for sw in sc.swaps:
        if (sw.group, sw.to) not in {(c.group, c.name) for c in out}:
            out.append(ControllerSpec(sw.to, sw.to, {}, standby=True, group=sw.group))
    return out


def run_scenario(sc: Scenario, *, out_dir: Path | None = None, transport: str | None = None,
                 pin: bool | str | int | None = None, progress=None, plots: bool | None = None,
                 endpoint: str | None = None, spawn_controller: bool = True, by: str = "plant-server run",
                 replace: bool = True) -> RunResult:
    """The main job. `spawn_controller=False` is `serve`: wait for controllers from outside.
    `by` says in run.json who ran it; `replace=False` refuses (ResultsExist) a folder holding a
    run somebody else (another `by`) made. The folder is locked from here to the report
    (results/folder_lock.py): a second run into it is refused (FolderInUse)."""
    kind, ep = _endpoint_of(sc, endpoint, transport)
    token = load_token()
    if kind == "raw":  # the raw peer (Simulink) is started by its user: run waits for it, as serve does
        spawn_controller = False
    check_where(ep, token, sc.transport.raw.allow)  # before the plant is built (PlantRun asks again)
    from .cpu_pin import parse_pin
    choice = parse_pin(pin if pin is not None else sc.transport.pin)
    if choice != "none" and kind != "inline":  # inline: one thread, nothing to keep together
        pin_to_one_cpu(choice)
    plant = build_plant(sc)
    model = plant.describe()
    # everything at once and before the folder is locked (PlantRun asks plant_problems again: the API's path)
    groups = {g.name: dict(g.model) for g in plant_groups(plant)} if sc.controllers else {}
    problems = (scenario_plant_problems(sc, plant)
                + plant_problems(plant, max_frame=sc.transport.max_frame, params=sc.controller.params)
                + group_problems(sc.controllers, tuple(g.name for g in plant_groups(plant)))
                + (_controller_problems(sc, model, groups) if spawn_controller else []))
    if problems:
        raise ScenarioError(sc.source, problems)
    notes = _controller_notes(sc, model) if spawn_controller else []
    for note in notes:  # the console has the scenario's own notes from the CLI; these need the plant
        print(f"plant-server: note: {note}", file=sys.stderr, flush=True)
    # The controllers run starts are the only ones it admits: each proves a secret made for this run.
    secret = secrets.token_urlsafe(32).encode() if spawn_controller and kind not in ("memory", "inline") else None
    out = Path(out_dir) if out_dir else sc.results_dir()
    opts = _serve_options(sc, kind, token, secret, spawn_controller)
    fallback = _fallback_controller(sc) if sc.run.on_controller_loss == "fallback" else None
    with FolderLock(out) as lock:
        if not replace:
            check_replaceable(out, by)
        return _serve_and_report(sc, plant, ep, opts, out, lock=lock, kind=kind, token=token, secret=secret,
                                 fallback=fallback, progress=progress, plots=plots, notes=sc.notes + tuple(notes),
                                 spawn_controller=spawn_controller, by=by)


def _endpoint_of(sc: Scenario, endpoint: str | None, transport: str | None):
    """(kind, endpoint) a run listens on: the one given, else the scenario's for its own kind,
    else a free loopback port of the kind asked for; memory and inline get a fresh name."""
    kind = parse_endpoint(endpoint).kind if endpoint else (transport or sc.transport.kind)
    kind = "raw" if kind == "raw+tcp" else kind
    ep_text = endpoint or (sc.transport.endpoint if kind == sc.transport.kind else
                           {"tcp": "tcp://127.0.0.1:0", "zenoh": "zenoh://127.0.0.1:0",
                            "raw": "raw+tcp://127.0.0.1:0"}.get(kind, ""))
    if kind in ("memory", "inline"):
        ep_text = f"{kind}://run-{uuid.uuid4().hex[:8]}"
    return kind, parse_endpoint(ep_text)


def _serve_options(sc: Scenario, kind: str, token, secret, spawn_controller: bool) -> ServeOptions:
    """The serving loop's options from the scenario's [run] table and what the run decided."""
    swaps = tuple(ScheduledSwap(sw.step if sw.step is not None else int(round(sw.at / sc.run.dt)), sw.to, sw.group)
                  for sw in sc.swaps)
    started = [c.name if c.group is None else (c.group, c.name) for c in controllers_of(sc)]
    return ServeOptions(n_steps=sc.n_steps, dt=sc.run.dt, t0=sc.run.t0, step_deadline=sc.run.step_deadline,
                        handshake_timeout=sc.run.handshake_timeout, connect_timeout=sc.run.connect_timeout,
                        token=token, server_name=f"pantocosim {sc.name}", scenario_hash=sc.hash,
                        controller_params=sc.controller.params, transport=kind, swaps=swaps,
                        history=sc.run.swap_history, on_controller_loss=sc.run.on_controller_loss,
                        hold_timeout=sc.run.hold_timeout, start_deadline=sc.run.start_deadline,
                        realtime=sc.run.realtime, overrun=sc.run.overrun,
                        shadow_lag=sc.run.shadow_lag,
                        wait_for=tuple(started) if spawn_controller else (),
                        controller_token=secret, per_group=bool(sc.controllers),
                        group_params={g: c.params for g, c in sc.controllers.items()})


def _serve_and_report(sc, plant, ep, opts, out, *, lock, kind, token, secret, fallback, progress, plots,
                      spawn_controller, by, notes=()) -> RunResult:
    """run_scenario's run, with its folder locked: start the controllers, serve, report."""
    threads: list[threading.Thread] = []
    thread_errors: list[BaseException] = []
    with stop_on_signals() as stops, PlantRun(
            plant, ep, opts, out, run_meta={**scenario_meta(sc, plant), "run_by": by, "notes": list(notes)},
            max_frame=sc.transport.max_frame,
            flush_every=max(1, round(sc.output.flush_every / sc.run.dt)), fallback=fallback, progress=progress,
            recording=sc.output.recording, trace_every=sc.output.trace_every, raw=sc.transport.raw,
            lock=lock) as run:
        stops.watch(run.server)
        children = Spawned(sc.run.max_restarts if sc.run.on_controller_loss == "hold" else 0, run.recorder.event)
        try:
            if spawn_controller:
                for c in controllers_of(sc):
                    if kind == "inline":
                        threads.append(_inline_controller(c, run.address, token, thread_errors))
                    elif kind == "memory":
                        threads.append(_controller_thread(c, run.address, token, sc.run.connect_timeout,
                                                          thread_errors))
                    else:
                        children.add(ControllerProcess(c, run.address, out, sc.run.connect_timeout, secret))
                if children.procs:
                    run.server.peer_alive = children.why_dead
                    run.server.on_hold = children.on_hold
                elif threads:  # a controller that failed to start in-process (bad parameter): say so at once
                    def failed():
                        for t in threads:
                            t.join(0.0)  # collects an inline controller's error; a thread's is there already
                        return f"the controller thread failed: {thread_errors[0]}" if thread_errors else None
                    run.server.peer_alive = failed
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
                # the controller's own words are in the error when it said them (ERROR): not twice
                said = getattr(failed, "peer_said", False)
                dead = [] if isinstance(failed, RunStopped) else [d for d in children.dead(tail=not said)
                                                                  if d not in error]
                if dead:
                    error += " [" + "; ".join(dead) + "]"
        finally:
            if stops.signum is not None:
                children.stop()
            for t in threads:
                t.join(timeout=sc.run.step_deadline + 1.0)
            children.finish()
        why = [f"the controller thread failed: {e}" for e in thread_errors
               if error and getattr(e, "message", str(e)) not in error]
        if why:  # in-process controllers: their own words (the plant may only have seen them go)
            error += " [" + "; ".join(why) + "]"
        final = run.finish(outcome, error)
        error = final["error"]  # with what could not be written (disk full)
    if run.kept_previous:  # nothing ran: the folder holds the previous run, not a report of this one
        return RunResult(ok=False, summary=final, out_dir=out, error=error, exit_status=stops.exit_status)
    want_plots = sc.output.plots if plots is None else plots
    summary = _report(out, want_plots, stops.signum)
    return RunResult(ok=error is None, summary=summary, out_dir=out, error=error, exit_status=stops.exit_status,
                     plots_wanted=want_plots)


def _report(out: Path, plots: bool, signum: int | None) -> dict:
    """The statistics, and the plots when wanted. After Ctrl-C (SIGINT) the plots are made too,
    announced, and a second Ctrl-C skips them (their partial files go; the statistics stay);
    after SIGTERM or SIGHUP (a supervisor, a closed terminal) only the statistics: the process
    is wanted gone. The console then names `plant-server report DIR` (commands/console.py)."""
    from .results.report import build_report, read_summary
    if signum is None or not plots:
        return build_report(out, plots=plots)
    if signum != signal.SIGINT:
        return build_report(out, plots=False)
    print(f"plant-server: making the plots of what ran in {out}/ (Ctrl-C again skips them)", file=sys.stderr,
          flush=True)
    try:
        return build_report(out, plots=True)
    except KeyboardInterrupt:
        print("plant-server: plots skipped", file=sys.stderr, flush=True)
        return read_summary(out)


NAME_KEY = {"swap": "to", "standby": "controller", "run": "fallback"}  # where each names its controller


def _controller_problems(sc: Scenario, model: dict, groups: dict | None = None) -> list[str]:
    """Every controller the run starts must load, with its parameters, and be able to control
    this plant (`model`: what WELCOME will carry; `groups`: each group's, with [controllers.GROUP])
    before anything is started: the same checks the controller's process makes (check_controller,
    then plant_problems on WELCOME)."""
    from controller_client.controllers import ControllerLoadError, check_controller, plant_problems
    problems = []
    groups = groups or {}
    declared = {(x.group, x.name) for x in sc.standby}
    first = [(f"controllers.{g}", c.name, c.params, g) for g, c in sc.controllers.items()] if sc.controllers \
        else [("controller", sc.controller.name, sc.controller.params, None)]
    actives = {(g, name) for _, name, _, g in first}
    entries = first + \
        [(f"standby[{i}]", s.controller, s.params, s.group) for i, s in enumerate(sc.standby)] + \
        [(f"swap[{i}]", s.to, {}, s.group) for i, s in enumerate(sc.swaps)
         if (s.group, s.to) not in declared and (s.group, s.to) not in actives]
    if sc.run.on_controller_loss == "fallback":  # built in the plant's process, called on a loss
        entries += [("run", sc.run.fallback, {}, g) for g in (sc.controllers or [None])]
    for path, spec, params, group in entries:
        model_of = groups.get(group, model) if group is not None else model
        name_key = f"{path}.{NAME_KEY.get(path.partition('[')[0], 'name')}"
        try:
            check_controller(spec, params)
            problems += [f"{name_key}: {why}" for why in plant_problems(spec, model_of, params)]
        except ControllerLoadError as e:
            if e.params:  # one line per wrong parameter, at its own key
                problems += [f"{path}.params.{key}: controller {spec!r}: {why}" for key, why in e.params]
            else:
                problems.append(f"{f'{path}.params' if 'refused its parameters' in str(e) else name_key}: {e}")
    return problems


def _controller_notes(sc: Scenario, model: dict) -> list[str]:
    """What the run says about its FMU controllers on this plant (controllers/fmu_notes)."""
    from controller_client.controllers import fmu_notes
    return [note for c in controllers_of(sc) for note in fmu_notes(c.spec, model, c.params)]


def _fallback_controller(sc: Scenario):
    from controller_client.controllers import ControllerLoadError, make_controller
    try:
        return make_controller(sc.run.fallback)
    except ControllerLoadError as e:
        raise ScenarioError(sc.source, [f"run.fallback: {e}"]) from None


class _Inline:
    """An inline controller where launch keeps its threads: nothing to join, its error said."""

    def __init__(self, client, errors: list):
        self.client, self.errors = client, errors

    def join(self, timeout: float = 0.0) -> None:
        error = self.client.error if self.client is not None else None
        if error is not None and error not in self.errors:
            self.errors.append(error)


def _inline_controller(c: ControllerSpec, endpoint, token, errors) -> _Inline:
    """A controller the plant's own thread calls (protocol/transports/inline.py)."""
    from controller_client.controllers import make_controller
    from controller_client.inline import InlineController
    try:
        client = InlineController(make_controller(c.spec, c.params), endpoint, name=c.name, token=token,
                                  standby=c.standby, shadow=c.shadow, group=c.group)
    except BaseException as e:  # reported through the server's view of the run, as a thread's
        errors.append(e)
        return _Inline(None, errors)
    return _Inline(client, errors)


def _controller_thread(c: ControllerSpec, endpoint, token, connect_timeout, errors):
    from controller_client.client import run_controller
    from controller_client.controllers import make_controller

    def target():
        try:
            run_controller(make_controller(c.spec, c.params), endpoint, name=c.name, token=token,
                           connect_timeout=connect_timeout, standby=c.standby, shadow=c.shadow, group=c.group)
        except BaseException as e:  # reported through the server's view of the run
            errors.append(e)

    of = f"{c.group}-" if c.group is not None else ""
    t = threading.Thread(target=target, name=f"pantocosim-controller-{of}{c.name}", daemon=True)
    t.start()
    return t
