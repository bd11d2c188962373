"""Scenario files: TOML -> frozen dataclasses (config/types.py). The key names are a contract (docs/scenarios.md):
tools and CI scripts set them with --set. Every problem is collected with its key path
and reported at once, with what is allowed.
"""
from __future__ import annotations

import copy
import dataclasses
import datetime
import math
from pathlib import Path
from typing import Any

from protocol.errors import ConfigError
from protocol.raw_format import RawSettings

from plant_server.config.errors import ScenarioError
from plant_server.config.toml_file import read_toml

from plant_server.config.expect import key_problem
from plant_server.config.pantographs import pantographs_cfg
from plant_server.config.sets import Sets, apply_sets
from plant_server.config.controllers import check_entry_groups, group_controllers
from plant_server.config.schema import Checker
# the types a scenario loads into, importable from here as they always were
from plant_server.config.types import (  # noqa: F401
    AnalysisCfg, ControllerCfg, Expectation, OutputCfg, PlantCfg, RunCfg, Scenario, StandbyCfg, SwapCfg, TransportCfg,
)

MAX_STEPS = 10**10  # 116 days of 1 ms steps: beyond it a number is a typo, not a run
LOSS_POLICIES = ("abort", "hold", "fallback")
OVERRUN_POLICIES = ("warn", "abort")  # run.overrun: a real-time step that lost its slot
ACTUATORS = ("none", "head", "frame", "air-spring")
DIRECTIONS = ("open", "closed")
TRANSPORTS = ("tcp", "zenoh", "memory", "inline", "raw")


# --- --set KEY=VALUE --------------------------------------------------------------------


def _check_trace_every(c: Checker, output: OutputCfg, analysis: AnalysisCfg, dt) -> None:
    """The statistics come from the rows written: every N-th step must still sample the
    filtered force above twice the filter's corner (no anti-alias filter runs before)."""
    n, f = output.trace_every, analysis.filter_hz
    if isinstance(n, int) and n > 1 and isinstance(dt, (int, float)) and f:
        nyquist = 1.0 / (2.0 * n * dt)
        if nyquist <= f:
            c.problem(f"output.trace_every: {n} steps of {dt:g} s sample at {1 / (n * dt):g} Hz, whose Nyquist "
                      f"frequency {nyquist:g} Hz is not above analysis.filter_hz = {f:g} Hz; use "
                      f"trace_every < {1.0 / (2.0 * dt * f):g}")


# --- loading ----------------------------------------------------------------------------


def load_scenario(path: str | Path, sets: Sets = ()) -> Scenario:
    """The scenario file at `path` with `sets` applied: "KEY=VALUE" text (--set) or a mapping
    of dotted keys to Python values (config/sets.py)."""
    path = Path(path)
    raw = read_toml(path)
    return scenario_from_dict(raw, name=path.stem, source=str(path), sets=sets)


def scenario_from_dict(raw: dict, *, name: str = "scenario", source: str = "<scenario>",
                       sets: Sets = ()) -> Scenario:
    raw = copy.deepcopy(raw)
    before = _catenary_of(raw)
    keys, problems = apply_sets(raw, sets)
    notes = _catenary_replaced(raw, before, keys, source)
    c = Checker(raw, problems)
    sc = _build(c, name, source, raw)
    if problems:
        raise ScenarioError(source, problems)
    return dataclasses.replace(sc, notes=tuple(notes)) if notes else sc


def _catenary_of(raw: dict) -> tuple[str, dict]:
    plant = raw.get("plant") if isinstance(raw.get("plant"), dict) else {}
    params = plant.get("catenary_params")
    return plant.get("catenary", "analytic"), dict(params) if isinstance(params, dict) else {}


def _catenary_replaced(raw: dict, before: tuple[str, dict], keys: list[str], source: str) -> list[str]:
    """--set plant.catenary=X choosing another catenary than the file's: the file's
    plant.catenary_params describe the file's catenary (k0, alpha, span of 'analytic' mean
    nothing to 'SYT 7.0/9.8'), so they go with it; keys given with --set
    plant.catenary_params.KEY stay (and are checked against X). Returns the note that says so."""
    old_name, old_params = before
    new_name, _ = _catenary_of(raw)
    if new_name == old_name or not old_params or not isinstance(raw.get("plant"), dict):
        return []
    table = raw["plant"].get("catenary_params")
    if not isinstance(table, dict):
        return []
    set_keys = {k.removeprefix("plant.catenary_params.") for k in keys if k.startswith("plant.catenary_params.")}
    if "plant.catenary_params" in keys:  # the table itself was given with --set: it is the new catenary's
        return []
    dropped = [k for k in old_params if k not in set_keys and table.get(k) == old_params[k]]
    for k in dropped:
        del table[k]
    if not table:
        del raw["plant"]["catenary_params"]
    if not dropped:
        return []
    return [f"--set plant.catenary={new_name!r} replaces {source}'s catenary {old_name!r}, and its "
            f"plant.catenary_params ({', '.join(dropped)}) with it; give the new catenary's with --set "
            "plant.catenary_params.KEY=VALUE"]


def _dates(node, path: str = ""):
    """Key paths of TOML dates and times: no key takes one (they would pass for strings)."""
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _dates(v, f"{path}.{k}" if path else str(k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _dates(v, f"{path}[{i}]")
    elif isinstance(node, (datetime.date, datetime.time)):
        yield path, node


def _check_length(c: Checker, duration, distance, dt, speed) -> None:
    """The run has between 1 and MAX_STEPS steps, and a distance is covered at a speed."""
    if distance is not None and speed is not None and speed <= 0:
        c.problem(f"run.distance: {distance:g} m is never covered at plant.speed = {speed:g} km/h; "
                  "give plant.speed > 0 or run.duration")
        return
    if not dt or (duration is None and (distance is None or speed is None)):
        return
    n = duration / dt if duration is not None else distance / (speed / 3.6) / dt
    key, what = ("run.duration", f"{duration:g} s") if duration is not None else ("run.distance", f"{distance:g} m")
    if round(n) < 1 if duration is not None else n <= 0:
        c.problem(f"{key}: {what} is less than one step of run.dt = {dt:g} s: the run would have no step")
    elif n > MAX_STEPS:
        c.problem(f"{key}: {what} is {n:.3g} steps of {dt:g} s; at most {MAX_STEPS:.0e} steps")


def _check_dates(c: Checker, raw: dict) -> None:
    """After the typed checks (which name a date where a number or string belongs): the dates
    left are in free tables (controller parameters, [expect] values), which would pass them on."""
    for path, value in _dates(raw):
        if not any(p.startswith(f"{path}:") for p in c.problems):
            c.problem(f"{path}: a TOML date/time ({value}) is not a value any key takes; write a number or "
                      "a quoted string")


def _build(c: Checker, name: str, source: str, raw: dict) -> Scenario | None:
    """The Scenario of a raw table, section by section; every problem goes to `c` (in this order)."""
    c.allow_sections("run", "plant", "controller", "controllers", "swap", "standby", "transport", "output",
                     "analysis", "expect")
    run = _run_cfg(c)
    plant = _plant_cfg(c, run)
    controller, swaps, standby = _controllers(c, run)
    by_group = {g: ControllerCfg(**t) for g, t in group_controllers(c).items()}
    check_entry_groups(c, by_group, standby, swaps)
    transport = _transport_cfg(c)
    o = c.section("output", ("dir", "flush_every", "plots", "recording", "trace_every"))
    output = OutputCfg(dir=o.folder_below("dir", "results/{scenario}"),
                       flush_every=o.number("flush_every", 1.0, lo=0.0, lo_open=True, unit="s"),
                       plots=o.boolean("plots", True), recording=o.boolean("recording", True),
                       trace_every=o.integer("trace_every", 1, lo=1))
    a = c.section("analysis", ("skip_spans", "filter_hz"))
    analysis = AnalysisCfg(skip_spans=a.integer("skip_spans", 2, lo=0),
                           filter_hz=a.number("filter_hz", 20.0, lo=0.0, unit="Hz"))
    _check_trace_every(c, output, analysis, run.dt)
    expect = tuple(_expectation(c, k, v) for k, v in c.table_at("expect").items())
    _check_dates(c, raw)
    return Scenario(name=name, source=source, run=run, plant=plant, controller=controller, swaps=swaps,
                    standby=standby, controllers=by_group,
                    transport=transport, output=output, analysis=analysis, expect=expect, raw=raw)


def _run_cfg(c: Checker) -> RunCfg:
    r = c.section("run", ("duration", "distance", "dt", "substeps", "seed", "step_deadline",
                          "handshake_timeout", "connect_timeout", "on_controller_loss", "t0", "x0",
                          "hold_timeout", "fallback", "swap_history", "start_deadline", "shadow_lag",
                          "max_restarts", "realtime", "overrun"))
    duration = r.number("duration", None, lo=0.0, lo_open=True, unit="s")
    distance = r.number("distance", None, lo=0.0, lo_open=True, unit="m")
    if duration is not None and distance is not None:
        c.problem("run: give exactly one of run.duration (s) and run.distance (m), not both")
    if duration is None and distance is None:
        c.problem("run: give run.duration (s) or run.distance (m)")
    return RunCfg(
        duration=duration, distance=distance, dt=r.number("dt", 0.001, lo=1e-6, hi=0.01, unit="s"),
        substeps=r.integer("substeps", 1, lo=1, hi=1000),
        seed=r.integer("seed", 0, lo=0),
        step_deadline=r.number("step_deadline", 5.0, lo=0.0, lo_open=True, unit="s"),
        handshake_timeout=r.number("handshake_timeout", 10.0, lo=0.0, lo_open=True, unit="s"),
        connect_timeout=r.number("connect_timeout", 30.0, lo=0.0, lo_open=True, unit="s"),
        on_controller_loss=r.choice("on_controller_loss", "abort", LOSS_POLICIES),
        t0=r.number("t0", 0.0, unit="s"), x0=r.number("x0", 0.0, unit="m"),
        hold_timeout=r.number("hold_timeout", 60.0, lo=0.0, lo_open=True, unit="s"),
        fallback=r.string("fallback", "passive"), swap_history=r.integer("swap_history", None, lo=1, hi=100000),
        start_deadline=r.number("start_deadline", 60.0, lo=0.0, lo_open=True, unit="s"),
        shadow_lag=r.integer("shadow_lag", 1000, lo=1),
        max_restarts=r.integer("max_restarts", 3, lo=0, hi=1000),
        realtime=r.number("realtime", None, lo=0.0, lo_open=True, hi=1000.0),
        overrun=r.choice("overrun", "warn", OVERRUN_POLICIES))


def _plant_cfg(c: Checker, run: RunCfg) -> PlantCfg:
    p = c.section("plant", ("model", "catenary", "catenary_params", "direction", "preload", "speed",
                            "speed_profile", "actuator", "actuator_params", "overrides", "pantographs"))
    speed = p.number("speed", None, lo=0.0, hi=600.0, unit="km/h")
    profile = p.profile("speed_profile")
    if speed is not None and profile is not None:
        c.problem("plant: give plant.speed or plant.speed_profile, not both")
    if speed is None and profile is None:
        c.problem("plant: give plant.speed (km/h) or plant.speed_profile = [[t_s, v_kmh], ...]")
    if run.distance is not None and profile is not None:
        c.problem("run.distance needs a constant plant.speed; with a speed profile give run.duration")
    _check_length(c, run.duration, run.distance, run.dt, speed)
    cfg = PlantCfg(
        model=p.string("model", "en50318-2mass"), catenary=p.string("catenary", "analytic"),
        catenary_params=p.number_table("catenary_params"),
        direction=p.choice("direction", "closed", DIRECTIONS),
        preload=p.number("preload", None, lo=0.0, hi=500.0, unit="N"),
        speed=speed, speed_profile=profile,
        actuator=p.choice("actuator", "frame", ACTUATORS), actuator_params=p.table("actuator_params"),
        overrides=p.number_table("overrides"))
    return dataclasses.replace(cfg, pantographs=pantographs_cfg(c, p.t, cfg, actuators=ACTUATORS,
                                                                directions=DIRECTIONS))


def _controllers(c: Checker, run: RunCfg) -> tuple[ControllerCfg, tuple, tuple]:
    """(controller, swaps, standby): the active one, the scheduled swaps, the standbys."""
    ctl = c.section("controller", ("name", "params"))
    controller = ControllerCfg(name=ctl.string("name", "passive"), params=ctl.table("params"))
    swaps = tuple(_swap(c, i, s) for i, s in enumerate(c.array_of_tables("swap")))
    standby = tuple(_standby(c, i, s) for i, s in enumerate(c.array_of_tables("standby")))
    names = [controller.name] + [s.name for s in standby if s]
    if len(set(names)) != len(names) and not c.table_at("controllers"):  # by group: config/controllers.py
        c.problem(f"standby: controller names must be unique, got {', '.join(names)}")
    for i, sw in enumerate(swaps):
        if sw and sw.step is not None and run.duration is not None \
                and sw.step >= round(run.duration / (run.dt or 0.001)):
            c.problem(f"swap[{i}].step: {sw.step} is beyond the run's last step")
    return controller, swaps, standby


def _transport_cfg(c: Checker) -> TransportCfg:
    t = c.section("transport", ("kind", "endpoint", "max_frame", "pin", "raw"))
    kind = t.choice("kind", "tcp", TRANSPORTS)
    default_ep = {"tcp": "tcp://127.0.0.1:0", "zenoh": "zenoh://127.0.0.1:0", "memory": "memory://run",
                  "inline": "inline://run", "raw": "raw+tcp://127.0.0.1:0"}[kind or "tcp"]
    try:
        raw_settings = RawSettings.from_table(t.table("raw"))
    except (ConfigError, TypeError) as e:
        c.problem(str(e))
        raw_settings = RawSettings()
    return TransportCfg(kind=kind, endpoint=t.string("endpoint", default_ep),
                        max_frame=t.integer("max_frame", 1 << 20, lo=1024, hi=1 << 30),
                        pin=_pin(t), raw=raw_settings)


def _swap(c: Checker, i: int, entry: Any) -> SwapCfg | None:
    s = c.entry(f"swap[{i}]", entry, ("at", "step", "to", "group"))
    at = s.number("at", None, lo=0.0, unit="s")
    step = s.integer("step", None, lo=0)
    if (at is None) == (step is None):
        c.problem(f"swap[{i}]: give exactly one of 'at' (s) or 'step'")
    return SwapCfg(to=s.string("to", None, required=True), at=at, step=step, group=s.string("group", None))


def _standby(c: Checker, i: int, entry: Any) -> StandbyCfg | None:
    s = c.entry(f"standby[{i}]", entry, ("name", "controller", "params", "shadow", "group"))
    controller = s.string("controller", None, required=True)
    return StandbyCfg(name=s.string("name", controller), controller=controller, params=s.table("params"),
                      shadow=s.boolean("shadow", False), group=s.string("group", None))


def _expectation(c: Checker, key: str, spec: Any) -> Expectation | None:
    path = f"expect.{key}"
    if not isinstance(spec, dict):
        c.problem(f"{path}: expected a table like {{ value = 96.5, rel = 0.02 }}, got {spec!r}")
        return None
    e = c.entry(path, spec, ("value", "rel", "abs"))
    rel, ab = e.number("rel", None, lo=0.0), e.number("abs", None, lo=0.0)
    if (why := key_problem(key)) is not None:
        c.problem(f"{path}: {why}")
    if isinstance(spec.get("value"), float) and not math.isfinite(spec["value"]):
        c.problem(f"{path}.value: {spec['value']} can never be matched; expect a finite number")
    elif "value" not in spec:
        c.problem(f"{path}.value: missing (the expected value)")
    elif isinstance(spec["value"], (int, float)) and not isinstance(spec["value"], bool) \
            and rel is None and ab is None:
        c.problem(f"{path}: a number needs a tolerance, rel = … or abs = …")
    return Expectation(key=key, value=spec.get("value"), rel=rel, abs=ab)


def _pin(t) -> str | int:
    from plant_server.cpu_pin import parse_pin
    value = t.t.get("pin", True)
    try:
        return parse_pin(value)
    except ConfigError:
        t.problems.append(f"{t.key_path('pin')}: expected auto, none, true, false or a CPU number, got {value!r}")
        return "auto"

