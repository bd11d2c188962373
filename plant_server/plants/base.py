"""What the serving loop asks of a plant (the Plant protocol) and what the plants share: the
control limit of the ideal actuators, the names of the measurements (a contract: controllers,
analysis and the trace read them), the preload choice, the control-force check and the factory
arguments every plant takes (lumped.py, fe.py); `plant_problems`, what a run checks of any plant
(a user's own) before it touches its results folder."""
from __future__ import annotations

import json
import math
from typing import Protocol, Sequence, runtime_checkable

from protocol.codec import encode
from protocol.errors import ConfigError
from protocol.framing import DEFAULT_MAX_FRAME
from protocol.messages import ControlSignal, Signal, Welcome

from plant_server.models.aero import DIRECTIONS
from plant_server.models.pantograph.chain import Chain
from plant_server.models.pantograph.params import PantographParams

__all__ = ["Plant", "CONTROL_LIMIT", "measurement_names", "choose_preload", "control_force", "check_run_args",
           "plant_problems", "check_plant", "PlantProblems", "welcome_size"]

CONTROL_LIMIT = 2000.0  # N, the control force range of actuators 'frame' and 'head'


@runtime_checkable
class Plant(Protocol):
    """A plant: what the serving loop (serving/server.py) steps in lockstep and
    `plant_server.api.serve_plant` serves. The shipped plants (lumped.py, fe.py) and a user's
    own class (examples/mass_spring.py) are plants; nothing needs to subclass this.

    `dt` is the step in seconds: u is held over [t_k, t_k + dt) (zero-order hold).
    `measurements` names the measurement vector y, `(name, unit)` per value, in order; the
    names are a contract (controllers find their inputs by name in WELCOME, the trace and the
    analysis read them). `controls` names the control vector u, `(name, unit, lo, hi)` per
    value; lo and hi are the limits WELCOME tells the controllers.

    `reset()` puts the plant at its initial state (t0) and returns y_0; the loop calls it once,
    before step 0. `step(u)` applies u_k (one float per control, already checked: the right
    length, all finite) over one dt and returns y_{k+1}, one float per measurement, all finite
    (the loop will not send a non-finite STATE: LocalProtocolError). Both return plain
    sequences of floats. A plant that cannot go on raises (ValueError, or a PantocosimError):
    the run fails at that step, with an event and an ERROR to every controller. `step` runs
    inside every lockstep round: its time is the plant's share of the step (bench/plant_step.py).

    `describe()` is the model description sent to controllers in WELCOME (`welcome.model`) and
    written to run.json: a JSON-able dict (msgpack-encodable, under the frame limit), whatever
    a model-based controller needs to design itself (the shipped plants give the parameters,
    `linear` state-space matrices and, for the pantograph, `catenary` with span and droppers).
    """

    dt: float
    measurements: tuple[tuple[str, str], ...]  # (name, unit)
    controls: tuple[tuple[str, str, float, float], ...]  # (name, unit, lo, hi)

    def reset(self) -> Sequence[float]: ...

    def step(self, u: Sequence[float]) -> Sequence[float]: ...

    def describe(self) -> dict: ...


def measurement_names(chain: Chain) -> tuple[tuple[str, str], ...]:
    names = [("x", "m"), ("v", "m/s"), ("contact_force", "N"), ("in_contact", "1"), ("k_cat", "N/m"),
             ("wire_height", "m"), ("stagger", "m")]
    for body in chain.body_names:
        names += [(f"z_{body}", "m"), (f"vz_{body}", "m/s"), (f"az_{body}", "m/s^2")]
    if chain.i_roll >= 0:
        names += [("roll", "rad"), ("roll_rate", "rad/s")]
    if chain.i_cat >= 0:
        names += [("z_cat", "m"), ("vz_cat", "m/s")]
    names += [("stop_force", "N"), ("aero_force", "N"), ("control_force", "N")]
    if chain.air is not None:
        names += [("actuator_force", "N"), ("actuator_request", "N"), ("actuator_saturated", "1"),
                  ("actuator_rate_limited", "1")]
    return tuple(names)


def choose_preload(params: PantographParams, preload, catenary: str) -> PantographParams:
    """Explicit preload > override > set value; a thesis set with choices [50, 60] takes
    50 N on SYT 7.0/9.8 and 60 N otherwise (thesis 3.1.2: the usual pairing)."""
    if preload is not None:
        value = float(preload)
        if not (math.isfinite(value) and value > 0.0):
            raise ValueError(f"preload must be a positive number of N, got {preload!r}")
        return params.with_preload(value)
    if params.preload is not None:
        return params
    if not params.preload_choices:
        raise ValueError(f"pantograph {params.name!r} has no preload/static_uplift: give preload")
    soft = catenary.removeprefix("fe:") == "SYT 7.0/9.8"
    return params.with_preload(params.preload_choices[0] if soft else params.preload_choices[-1])


def control_force(u: Sequence[float], lo: float, hi: float) -> tuple[float, float]:
    """(requested, applied) force of a control vector: one finite value, saturated to [lo, hi].
    The protocol's vector rule for n = 1 (protocol/vectors.py), written out: this runs in every
    plant.step, and protocol.vectors.fits costs ~0.4 µs more per step here."""
    if len(u) != 1:
        raise ValueError(f"expected 1 control value (force), got {len(u)}")
    force = float(u[0])
    if not math.isfinite(force):
        raise ValueError(f"control force must be finite, got {u[0]!r}")
    return force, (lo if force < lo else (hi if force > hi else force))


def check_run_args(*, direction, dt, substeps, t0, x0, overrides, preload) -> dict:
    """The factory arguments every plant shares (lumped and FE); returns the overrides."""
    if direction not in DIRECTIONS:
        raise ValueError(f"unknown direction {direction!r}; allowed: {', '.join(DIRECTIONS)}")
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0.0):
        raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
    if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
        raise ValueError(f"substeps must be an integer >= 1, got {substeps!r}")
    if not (math.isfinite(t0) and math.isfinite(x0)):
        raise ValueError("t0 and x0 must be finite")
    overrides = dict(overrides or {})
    if preload is not None and ({"preload", "static_uplift"} & set(overrides)):
        raise ValueError("preload given both as an argument and in overrides; give it once")
    return overrides


# --- what a run checks of any plant -------------------------------------------------------
# The trace's header is `k, t [s], name [unit], ..., u_name [unit], ..., controller`: a name or
# unit with one of these characters, or a measurement named like a fixed column, would not
# read back (results/format.py, results/trace.py).
_NOT_IN_NAMES = (",", "[", "]", "\n", "\r", '"')
_FIXED_COLUMNS = ("k", "t", "controller")


class PlantProblems(ConfigError):
    """A plant that cannot be served: every problem `plant_problems` found, in one message."""

    def __init__(self, plant, problems: list[str]):
        self.problems = list(problems)
        what = type(plant).__name__
        super().__init__(f"plant {what} cannot be served ({len(problems)} problem{'s' * (len(problems) > 1)}; "
                         "see the Plant protocol, plant_server/plants/base.py):\n"
                         + "\n".join(f"  - {p}" for p in problems))


def plant_problems(plant, *, max_frame: int = DEFAULT_MAX_FRAME, params: dict | None = None) -> list[str]:
    """What keeps `plant` from being served, each problem with where it is; [] for a good one.

    In the spirit of Gymnasium's check_env: `dt` a positive finite number; `measurements`
    (name, unit) and `controls` (name, unit, lo, hi) pairs and quadruples of text that the
    trace can hold, names unique, limits numbers with lo <= hi; `describe()` a dict that JSON
    (run.json) and msgpack (WELCOME) both encode, the WELCOME (with the controllers' `params`)
    under `max_frame` bytes; and
    `reset()` a vector of one finite number per measurement. It calls describe() and reset()
    (reset puts a plant at its initial state, so the run's own reset starts from the same),
    never step().
    """
    problems: list[str] = []
    dt = getattr(plant, "dt", None)
    if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not (math.isfinite(dt) and dt > 0):
        problems.append(f"dt must be a positive finite number of seconds, got {dt!r}")
    measurements = _signals(plant, "measurements", ("name", "unit"), problems, reserved=_FIXED_COLUMNS)
    controls = _signals(plant, "controls", ("name", "unit", "lo", "hi"), problems)
    model = _described(plant, problems)
    if model is not None and measurements is not None and controls is not None and not problems:
        _fits_a_frame(plant, model, params, max_frame, problems)
    if measurements is not None:
        _reset_fits(plant, [str(m[0]) for m in measurements], problems)
    return problems


def check_plant(plant, *, max_frame: int = DEFAULT_MAX_FRAME, params: dict | None = None) -> None:
    """Raise PlantProblems listing everything `plant_problems` finds."""
    if problems := plant_problems(plant, max_frame=max_frame, params=params):
        raise PlantProblems(plant, problems)


def _signals(plant, attr: str, fields: tuple[str, ...], problems: list[str], *,
             reserved: tuple[str, ...] = ()) -> list[tuple] | None:
    """`plant.<attr>` as a list of tuples when each entry has `fields`; None (with problems) if not."""
    rows = getattr(plant, attr, None)
    shape = "(" + ", ".join(fields) + ")"
    if isinstance(rows, (str, bytes)) or not isinstance(rows, Sequence):
        problems.append(f"{attr} must be a sequence of {shape}, got {type(rows).__name__}")
        return None
    out, seen, ok = [], set(), True
    for i, row in enumerate(rows):
        where = f"{attr}[{i}]"
        if isinstance(row, (str, bytes)) or not isinstance(row, Sequence) or len(row) != len(fields):
            problems.append(f"{where} must be {shape}, got {row!r}")
            ok = False
            continue
        for field_name, text in zip(fields[:2], row[:2]):
            if not isinstance(text, str):
                problems.append(f"{where}: the {field_name} must be text, got {text!r}")
                ok = False
            elif bad := [c for c in _NOT_IN_NAMES if c in text]:
                problems.append(f"{where}: the {field_name} {text!r} has {' '.join(map(repr, bad))}, which the "
                                "trace's header cannot hold")
                ok = False
            elif field_name == "name" and (not text.strip() or text != text.strip()):
                problems.append(f"{where}: the name {text!r} must be non-empty, without spaces around it")
                ok = False
        if isinstance(row[0], str):
            if row[0] in reserved:
                problems.append(f"{where}: {row[0]!r} names a trace column of its own "
                                f"({', '.join(reserved)}); rename it")
                ok = False
            elif row[0] in seen:
                problems.append(f"{where}: the name {row[0]!r} is given twice; names must be unique")
                ok = False
            seen.add(row[0])
        if len(fields) == 4:
            lo, hi = row[2], row[3]
            if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and not math.isnan(v)
                       for v in (lo, hi)):
                problems.append(f"{where}: lo and hi must be numbers, got {lo!r}, {hi!r}")
                ok = False
            elif lo > hi:
                problems.append(f"{where}: lo {lo!r} is above hi {hi!r}")
                ok = False
        out.append(tuple(row))
    return out if ok else None


def _described(plant, problems: list[str]) -> dict | None:
    describe = getattr(plant, "describe", None)
    if not callable(describe):
        problems.append("describe() is missing: give a method returning a dict (it may be empty)")
        return None
    try:
        model = describe()
    except Exception as e:  # a user's code: whatever it raises is the problem to report
        problems.append(f"describe() raised {type(e).__name__}: {e}")
        return None
    if not isinstance(model, dict):
        problems.append(f"describe() must return a dict, got {type(model).__name__}")
        return None
    try:
        json.dumps(model, allow_nan=True)
    except (TypeError, ValueError) as e:
        problems.append(f"describe() must return plain data that JSON encodes (for run.json): {e} "
                        "(convert numpy arrays with .tolist(), numpy numbers with float())")
        return None
    return model


def welcome_size(plant, params: dict | None = None, *, model: dict | None = None) -> int:
    """Bytes of the WELCOME a controller of this plant receives (a full-length session id): the
    largest frame of a run's start, so max_frame must take it. `model`: describe()'s result when
    the caller has it. Raises LocalProtocolError when it (or `params`) holds what msgpack cannot
    encode."""
    w = Welcome(session="0" * 32, dt=float(plant.dt), t0=0.0, n_steps=2**62, scenario_hash="0" * 64,
                measurements=tuple(Signal(n, u) for n, u in plant.measurements),
                controls=tuple(ControlSignal(n, u, lo, hi) for n, u, lo, hi in plant.controls),
                model=plant.describe() if model is None else model, active=True, start_step=2**62, step_deadline=1.0, params=dict(params or {}))
    return len(encode(w))


def _fits_a_frame(plant, model: dict, params: dict | None, max_frame: int, problems: list[str]) -> None:
    """The WELCOME that carries describe() encodes and fits one frame (the largest one sent)."""
    try:
        size = welcome_size(plant, params, model=model)
    except Exception as e:  # LocalProtocolError: describe() holds what msgpack cannot encode
        problems.append(f"describe(): the WELCOME that carries it does not encode ({e})")
        return
    if size > max_frame:
        problems.append(f"describe(): the WELCOME that carries it is {size} bytes, over the frame limit of "
                        f"{max_frame} bytes (transport.max_frame): send less, or give a limit of at least {size}")


def _reset_fits(plant, names: list[str], problems: list[str]) -> None:
    reset = getattr(plant, "reset", None)
    if not callable(reset) or not callable(getattr(plant, "step", None)):
        problems.append("reset() and step(u) must both be methods")
        return
    try:
        y0 = reset()
    except Exception as e:  # a user's code: whatever it raises is the problem to report
        problems.append(f"reset() raised {type(e).__name__}: {e}")
        return
    try:
        values = [float(v) for v in y0]
    except (TypeError, ValueError) as e:
        problems.append(f"reset() must return a sequence of numbers, one per measurement: {e}")
        return
    if len(values) != len(names):
        problems.append(f"reset() returned {len(values)} value{'s' * (len(values) != 1)}, but measurements "
                        f"names {len(names)}")
    elif bad := [f"{names[i]}={v!r}" for i, v in enumerate(values) if not math.isfinite(v)]:
        problems.append(f"reset() returned non-finite values: {', '.join(bad)}")
