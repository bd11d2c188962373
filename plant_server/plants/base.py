"""What the serving loop asks of a plant (the Plant protocol) and what the plants share: the
control limit of the ideal actuators, the names of the measurements (a contract: controllers,
analysis and the trace read them), the preload choice, the control-force check and the factory
arguments every plant takes (lumped.py, fe.py)."""
from __future__ import annotations

import math
from typing import Protocol, Sequence, runtime_checkable

from plant_server.models.aero import DIRECTIONS
from plant_server.models.pantograph.chain import Chain
from plant_server.models.pantograph.params import PantographParams

__all__ = ["Plant", "CONTROL_LIMIT", "measurement_names", "choose_preload", "control_force", "check_run_args"]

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
