"""The finite-element catenary plant: a Plant like PantographPlant, with the wires modelled.

    plant = make_fe_plant(model="en50318-2mass", catenary="fe:en50318", speed_kmh=300.0)
    y = plant.reset()      # static equilibrium of pantograph + catenary at x0
    y = plant.step([u])    # u held over [t_k, t_k+1); measurements at t_k+1

Same measurement names as PantographPlant for the same pantograph, same control
("force", same limits, actuators none | frame | head | air-spring: plants/fe_actuator.py, the
air spring's states integrated beside the catenary), same head stops (one per suspension
unit for a rolling head), plus ``uplift_support`` [m]: the contact wire's uplift from its
static position at the support nearest the contact point (summary.json's
``catenary.uplift_at_support_mm`` is its largest value over the evaluation window).

What the shared names mean here:
- ``k_cat``: the FE model's own static stiffness at the contact point (1 / compliance of
  the contact-wire node with every dropper taut, from the central span, repeated span by
  span), finite everywhere; the same quantity the lumped plant uses as k(x);
- ``wire_height``: the contact wire's actual height at the contact point (designed
  pre-sag + dynamic uplift), m, relative to the support level;
- ``z_head`` etc.: models/pantograph/chain.py's coordinates: 0 = head at a wire of height 0 with the contact
  spring compressed by F0 / k_contact.

Several pantographs on the same catenary (`pantographs=[{"name": "lead"}, {"name": "trail",
"position": 200.0}]`, a scenario's [[plant.pantographs]]): a GroupedFEPlant (plants/fe_group.py)
with GROUP.NAME channels; what both plants share per pantograph is plants/fe_pantograph.py.

Files (models/fe/): params (data), mesh (elements, assembly), initial
(designed shape, static stiffness), model (matrices, factorisations),
step (the coupled implicit step), multi_step (the same with several contact
points). docs/fe-validation.md: formulation and validation.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from plant_server.plants.base import choose_preload, check_run_args, measurement_names
from plant_server.plants.fe_actuator import FEActuator
from plant_server.models.catenary import stagger
from plant_server.models.pantograph.chain import Chain
from plant_server.models.pantograph.build import build_chain
from plant_server.models.fe.model import FEModel, fe_model
from plant_server.models.fe.params import EN50318, fe_catenary_params
from plant_server.models.fe.multi_step import MAX_PANTOGRAPHS
from plant_server.models.fe.step import CoupledStepper
from plant_server.models.pantograph.params import PantographParams, load_params
from plant_server.models.speed import make_speed
from plant_server.models.bandwidth import BANDWIDTH_PARAMS, make_bandwidth
from plant_server.models.actuator import ACTUATOR_PARAMS
from plant_server.config.pantographs import PANTOGRAPH_KEYS
from plant_server.plants.groups import check_group_name
from plant_server.plants.fe_pantograph import (INTEGRATOR, describe_catenary, describe_pantograph, mean_static_state,
                                               observe_pantograph, on_catenary, pantograph_forces)

FE_ACTUATORS = ("none", "frame", "head", "air-spring")  # the air spring's states: plants/fe_actuator.py

__all__ = ["FEPlant", "make_fe_plant", "sized_spans", "INTEGRATOR"]


class FEPlant:
    """Pantograph chain + dynamic FE catenary, stepped at dt (substeps Newmark steps)."""

    def __init__(self, *, params: PantographParams, chain: Chain, model: FEModel, speed, catenary_name: str,
                 direction: str, dt: float, substeps: int, t0: float, x0: float, bandwidth=None,
                 catenary_rules: dict | None = None):
        self.params, self.chain, self.model, self.speed = params, chain, model, speed
        self._bw = bandwidth if chain.act_body >= 0 and chain.air is None else None  # models/bandwidth.py
        self.catenary_rules = dict(catenary_rules or {})  # the parameter set's, as applied (apply_catenary_rules)
        self.catenary_name, self.direction = catenary_name, direction
        self.dt, self.substeps, self.t0, self.x0 = dt, substeps, t0, x0
        self.h = dt / substeps
        self.measurements = measurement_names(chain) + (("uplift_support", "m"),)
        self.actuator = FEActuator(chain, self._bw, self.h)
        self.controls = (("force", "N", self.actuator.lo, self.actuator.hi),)
        self.stepper = CoupledStepper(model, chain, self.h, model.p["slack_droppers"])
        self._zigzag, self._span = float(model.p["zigzag"]), model.mesh.span
        self.k = 0
        self._operating_state: dict | None = None
        self.reset()

    @property
    def t(self) -> float:
        return self.t0 + self.k * self.dt

    @property
    def operating_state(self) -> dict:
        """The linear model's operating point by position name (fe_pantograph.mean_static_state), once."""
        if self._operating_state is None:
            self._operating_state = mean_static_state(self.model, self.chain, self.h)
        return self._operating_state

    def forces(self, t: float, force: float) -> np.ndarray:
        return pantograph_forces(self.stepper, self.chain, self.speed, t, force)

    def _position(self, t: float) -> float:
        return on_catenary(self.model, self.speed.position(t))

    def reset(self) -> list[float]:
        self.k = 0
        self.actuator.reset()
        x = self._position(self.t0)
        self.stepper.static(x, stagger(x, self._span, self._zigzag)[0], self.forces(self.t0, 0.0))
        return self._observe(self.t0, x)

    def step(self, u: Sequence[float]) -> list[float]:
        act = self.actuator
        act.begin_step(u)
        t_k = self.t0 + self.k * self.dt
        x = 0.0
        for i in range(1, self.substeps + 1):
            t = t_k + i * self.h if i < self.substeps else self.t0 + (self.k + 1) * self.dt
            x = self._position(t)
            self.stepper.step(x, stagger(x, self._span, self._zigzag)[0], self.forces(t, act.substep()))
        self.k += 1
        return self._observe(self.t0 + self.k * self.dt, x)

    def _observe(self, t: float, x: float) -> list[float]:
        return observe_pantograph(self.stepper, self.stepper.u, self.chain, self.model, self.speed, t, x,
                                  self.actuator.outputs())

    def support_uplifts(self) -> np.ndarray:
        """Uplift of the contact wire at every support now (0 at the anchored ends), m."""
        j = self.model.support_red
        return np.where(j >= 0, self.stepper.u[np.maximum(j, 0)], 0.0)

    def describe(self) -> dict:
        return {"model": self.params.name, "parameters": self.params.as_dict(),
                "catenary": describe_catenary(self.model, self.catenary_name, self.catenary_rules, self.h),
                **describe_pantograph(self, self.params, self.chain, self._bw, self.direction, self.x0,
                                      self.measurements, self.controls, self.operating_state)}


def sized_spans(speed, t0: float, duration: float, span: float, default: int) -> int:
    """Spans an FE model needs so that the contact point stays on it for the whole run: the
    run's end position (speed profiles included) rounded up to whole spans, at least `default`
    (the catenary's own: the EN 50318 case's 10 spans of 60 m end exactly where its 600 m run
    does). The waves need no more at the ends than the default gives them: the start is
    anchored where the run starts and its first spans are outside the evaluation window
    (analysis.skip_spans), and the last span is past the window's end too."""
    x_end = max(speed.position(t0 + duration), speed.position(t0))
    need = math.ceil(x_end / span - 1e-9)
    if need > 100:
        raise ValueError(f"the run covers {x_end:.0f} m: {need} spans of {span:g} m, more than the FE "
                         "plant's 100; shorten run.duration or split the run")
    return max(int(default), need)


def make_fe_plant(*, model: str, catenary: str = "fe:en50318", catenary_params: dict | None = None,
                  direction: str = "closed", preload: float | None = None, speed_kmh: float | None = None,
                  speed_profile=None, actuator: str = "frame", overrides: dict | None = None,
                  dt: float = 1e-3, substeps: int = 1, t0: float = 0.0, x0: float = 0.0,
                  actuator_params: dict | None = None, duration: float | None = None,
                  pantographs: Sequence[dict] | None = None):
    """make_plant's keywords for an 'fe:<name>' catenary; ValueError says what is not allowed.

    duration (s, the run's): without `spans` in catenary_params, the model gets as many spans
    as the run's distance needs (sized_spans), never fewer than the catenary's default.

    pantographs: several pantographs on this catenary (a GroupedFEPlant, plants/fe_group.py),
    one dict each, leading first: `name` (its group), `position` (m behind the leading one,
    first 0, increasing) and any of model, preload, actuator, direction, overrides,
    actuator_params (default: the keywords'). None: one pantograph, an FEPlant."""
    if not isinstance(catenary, str) or not catenary.startswith("fe:"):
        raise ValueError(f"the FE plant needs catenary 'fe:<name>', got {catenary!r}")
    own = dict(model=model, preload=preload, actuator=actuator, direction=direction, overrides=overrides,
               actuator_params=actuator_params)
    specs = [{"name": None, "position": 0.0, **own}] if pantographs is None else check_pantographs(pantographs, own)
    built = [_build_pantograph(s, catenary=catenary, dt=dt, substeps=substeps, t0=t0, x0=x0) for s in specs]
    params = built[0][0]
    for spec, (other, *_) in zip(specs[1:], built[1:]):
        if dict(other.catenary_rules) != dict(params.catenary_rules):
            raise ValueError(f"pantograph {spec['name']!r}: its set {other.name!r} has other catenary rules than the "
                             f"leading pantograph's {params.name!r}; the pantographs share one catenary: use sets "
                             "with the same [catenary] table (or none)")
    catenary_params, rules = apply_catenary_rules(catenary, dict(params.catenary_rules), catenary_params)
    p = fe_catenary_params(catenary, catenary_params)
    speed = make_speed(speed_kmh, speed_profile, float(t0), float(x0))
    if duration is not None and "spans" not in (catenary_params or {}):
        spans = sized_spans(speed, float(t0), float(duration), p["span"], p["spans"])
        if spans != p["spans"]:
            p = fe_catenary_params(catenary, {**(catenary_params or {}), "spans": spans})
    fem = fe_model(p)
    if not 0.0 <= x0 < fem.length:
        raise ValueError(f"x0 = {x0} m must lie on the FE catenary, 0..{fem.length:g} m")
    last = specs[-1]
    if x0 - last["position"] < 0.0:
        raise ValueError(f"pantograph {last['name']!r}, {last['position']:g} m behind the leading one, would start at "
                         f"x = {x0 - last['position']:g} m, before the FE catenary's start: give x0 (run.x0) >= "
                         f"{last['position']:g} m, the leading pantograph's start")
    chains = [_chain(s, par, fem.k_mean, speed.velocity(float(t0))) for s, (par, _) in zip(specs, built)]
    if pantographs is None:
        return FEPlant(params=params, chain=chains[0], model=fem, speed=speed, catenary_name=catenary,
                       direction=direction, dt=float(dt), substeps=substeps, t0=float(t0), x0=float(x0),
                       bandwidth=built[0][1], catenary_rules=rules)
    from plant_server.plants.fe_group import FEPantograph, GroupedFEPlant
    heads = [FEPantograph(s["name"], float(s["position"]), par, ch, bw, s["direction"])
             for s, (par, bw), ch in zip(specs, built, chains)]
    return GroupedFEPlant(pantographs=heads, model=fem, speed=speed, catenary_name=catenary, dt=float(dt),
                          substeps=substeps, t0=float(t0), x0=float(x0), catenary_rules=rules)


def _build_pantograph(spec: dict, *, catenary: str, dt, substeps, t0, x0) -> tuple:
    """(parameter set with its preload, bandwidth or None) of one pantograph; ValueError names it.
    The air spring's actuator_params are checked when its chain is built (_chain)."""
    who = f"pantograph {spec['name']!r}: " if spec["name"] is not None else ""
    actuator, actuator_params = spec["actuator"], spec["actuator_params"]
    try:
        if actuator not in FE_ACTUATORS:
            raise ValueError(f"actuator {actuator!r} is not supported by the FE plant; allowed: "
                             f"{', '.join(FE_ACTUATORS)}")
        if actuator_params and actuator == "none":
            raise ValueError("actuator_params: actuator 'none' has none (frame | head take "
                             f"{', '.join(BANDWIDTH_PARAMS)}; air-spring {', '.join(ACTUATOR_PARAMS)})")
        bandwidth = make_bandwidth(actuator_params, dt) if actuator in ("frame", "head") else None
        overrides = check_run_args(direction=spec["direction"], dt=dt, substeps=substeps, t0=t0, x0=x0,
                                   overrides=spec["overrides"], preload=spec["preload"])
        params = choose_preload(load_params(spec["model"], overrides), spec["preload"], catenary)
        if params.modal:
            raise ValueError(f"pantograph {params.name!r} carries a modal catenary mass (a lumped catenary "
                             "model); on an FE catenary use the pantograph without it, e.g. thesis-2mass")
    except ValueError as e:
        raise ValueError(f"{who}{e}") from None
    return params, bandwidth


def _chain(spec: dict, params: PantographParams, k_mean: float, v_ref: float) -> Chain:
    """One pantograph's chain on the FE catenary (the air spring with its actuator_params);
    ValueError names the pantograph."""
    air = spec["actuator"] == "air-spring"
    try:
        return build_chain(params, actuator=spec["actuator"], k_mean=k_mean, direction=spec["direction"],
                           v_ref=v_ref, actuator_params=spec["actuator_params"] if air else None)
    except ValueError as e:
        raise ValueError(f"pantograph {spec['name']!r}: {e}" if spec["name"] is not None else str(e)) from None


def check_pantographs(pantographs: Sequence[dict], defaults: dict) -> list[dict]:
    """The pantographs of a grouped plant, each completed from `defaults`; ValueError: unknown
    keys, bad or repeated names, positions not 0 first and increasing."""
    if not pantographs:
        raise ValueError("pantographs: give at least one (name, position)")
    if len(pantographs) > MAX_PANTOGRAPHS:
        raise ValueError(f"pantographs: {len(pantographs)} on one catenary; at most {MAX_PANTOGRAPHS}")
    out, names = [], set()
    for i, pg in enumerate(pantographs):
        if not isinstance(pg, dict):
            raise ValueError(f"pantographs[{i}]: expected a table of {', '.join(PANTOGRAPH_KEYS)}, got {pg!r}")
        if unknown := sorted(set(pg) - set(PANTOGRAPH_KEYS)):
            raise ValueError(f"pantographs[{i}]: unknown key(s) {', '.join(unknown)}; allowed: "
                             f"{', '.join(PANTOGRAPH_KEYS)}")
        name = pg.get("name")
        if (why := check_group_name(name)) is not None:
            raise ValueError(f"pantographs[{i}].name: {why}")
        if name in names:
            raise ValueError(f"pantographs[{i}].name: {name!r} names two pantographs; each needs its own")
        names.add(name)
        pos = pg.get("position", 0.0)
        if isinstance(pos, bool) or not isinstance(pos, (int, float)) or not math.isfinite(pos):
            raise ValueError(f"pantographs[{i}].position: expected a finite number of metres, got {pos!r}")
        if i == 0 and pos != 0.0:
            raise ValueError(f"pantographs[0].position: the first (leading) pantograph is at 0 m, got {pos:g}; "
                             "positions are metres behind it")
        if i and pos <= out[-1]["position"]:
            raise ValueError(f"pantographs[{i}].position: {pos:g} m must be more than {out[-1]['name']!r}'s "
                             f"{out[-1]['position']:g} m (leading first, each further behind)")
        own = {k: v for k, v in pg.items() if v is not None}
        if own.get("actuator", defaults["actuator"]) != defaults["actuator"] and "actuator_params" not in own:
            own["actuator_params"] = None  # the keywords' actuator_params are for their actuator
        out.append({**defaults, **own, "position": float(pos)})
    return out


# The lumped catenary's dashpot (damping [N s/m], or damping_factor times the wire's impedance
# 2 sqrt(T rho)) stands in for the energy the waves carry away from the contact point; the FE
# catenary carries those waves itself (and has its own Rayleigh damping).
_DASHPOT_REASON = ("the lumped catenary's dashpot stands in for the waves the FE catenary carries itself "
                   "(its own damping is Rayleigh's, catenary_params.damping_ratio)")


def apply_catenary_rules(catenary: str, rules: dict, catenary_params: dict | None) -> tuple[dict, dict]:
    """A parameter set's [catenary] rules on an FE catenary: (catenary_params to build it with,
    what was applied and what not, with the reason -- describe()'s catenary.parameter_set_rules).
    The scenario's own catenary_params win, as on the lumped plant. The pre-sag rules apply on
    the SYT catenaries; fe:en50318's pre-sag is the standard's, so a set that would change it
    is refused."""
    given = dict(catenary_params or {})
    applied, skipped = {}, {}
    for key, value in rules.items():
        if key in given or (key in ("presag", "presag_design_force") and
                            ({"presag", "presag_design_force"} & set(given))):
            skipped[key] = "the scenario's plant.catenary_params gives it"
        elif key in ("damping", "damping_factor"):
            skipped[key] = _DASHPOT_REASON
        elif catenary.removeprefix("fe:") == EN50318:
            raise ValueError(f"the parameter set's catenary rule {key} = {value:g} would change {catenary}'s "
                             "pre-sag, which is the EN 50318 reference model's own; use a parameter set "
                             "without a [catenary] table on fe:en50318, or run it on a SYT catenary")
        else:
            applied[key] = float(value)
    return {**applied, **given}, ({"applied": applied, "not_applied": skipped} if rules else {})
