"""The finite-element catenary plant: a Plant like PantographPlant, with the wires modelled.

    plant = make_fe_plant(model="en50318-2mass", catenary="fe:en50318", speed_kmh=300.0)
    y = plant.reset()      # static equilibrium of pantograph + catenary at x0
    y = plant.step([u])    # u held over [t_k, t_k+1); measurements at t_k+1

Same measurement names as PantographPlant for the same pantograph, same control
("force", same limits, actuators none | frame | head), same head stops (one per suspension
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

Files (models/fe/): params (data), mesh (elements, assembly), initial
(designed shape, static stiffness), model (matrices, factorisations),
step (the coupled implicit step). docs/fe-validation.md: formulation and
validation.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from plant_server.plants.base import (CONTROL_LIMIT, choose_preload, check_run_args, control_force,
                                      measurement_names)
from plant_server.models.catenary import stagger
from plant_server.models.pantograph.chain import Chain
from plant_server.models.pantograph.build import build_chain
from plant_server.models.fe.model import NEWMARK_BETA, NEWMARK_GAMMA, FEModel, fe_model
from plant_server.models.fe.params import EN50318, fe_catenary_params
from plant_server.models.fe.step import CoupledStepper
from plant_server.models.pantograph.linearize import linear_model
from plant_server.models.pantograph.params import PantographParams, load_params
from plant_server.models.speed import make_speed
from plant_server.models.bandwidth import BANDWIDTH_PARAMS, make_bandwidth
from plant_server.plants.lumped import actuator_description, with_bandwidth

INTEGRATOR = "newmark-average-acceleration"
FE_ACTUATORS = ("none", "frame", "head")  # the air-spring's own dynamics are not integrated here
END_TOLERANCE = 1.0  # m the contact point may run past the model's last anchor (a last step)

__all__ = ["FEPlant", "make_fe_plant", "sized_spans", "INTEGRATOR"]


class FEPlant:
    """Pantograph chain + dynamic FE catenary, stepped at dt (substeps Newmark steps)."""

    def __init__(self, *, params: PantographParams, chain: Chain, model: FEModel, speed, catenary_name: str,
                 direction: str, dt: float, substeps: int, t0: float, x0: float, bandwidth=None,
                 catenary_rules: dict | None = None):
        self.params, self.chain, self.model, self.speed = params, chain, model, speed
        self._bw = bandwidth if chain.act_body >= 0 else None  # models/bandwidth.py
        self.catenary_rules = dict(catenary_rules or {})  # the parameter set's, as applied (apply_catenary_rules)
        self.catenary_name, self.direction = catenary_name, direction
        self.dt, self.substeps, self.t0, self.x0 = dt, substeps, t0, x0
        self.h = dt / substeps
        self.measurements = measurement_names(chain) + (("uplift_support", "m"),)
        lim = 0.0 if chain.act_body < 0 else CONTROL_LIMIT
        self.controls = (("force", "N", -lim, lim),)
        self._lo, self._hi = -lim, lim
        self.stepper = CoupledStepper(model, chain, self.h, model.p["slack_droppers"])
        self._zigzag, self._span = float(model.p["zigzag"]), model.mesh.span
        self._bu = self.stepper.bu
        self.k = 0
        self.reset()

    @property
    def t(self) -> float:
        return self.t0 + self.k * self.dt

    def forces(self, t: float, force: float) -> np.ndarray:
        st = self.stepper
        f = st.e_head * self.chain.f_static + self._bu * force
        if not self.speed.constant:
            f = f + st.e_aero * (self.chain.aero(self.speed.velocity(t)) - self.chain.aero_ref)
        return f

    def _position(self, t: float) -> float:
        x = self.speed.position(t)
        if not (-1e-9 <= x <= self.model.length + END_TOLERANCE):
            raise ValueError(f"the contact point left the FE catenary at x = {x:.2f} m (the model covers "
                             f"0..{self.model.length:g} m): give more spans (catenary_params.spans) "
                             "or a shorter run")
        return x

    def reset(self) -> list[float]:
        self.k = 0
        if self._bw is not None:
            self._bw.reset()
        x = self._position(self.t0)
        self.stepper.static(x, stagger(x, self._span, self._zigzag)[0], self.forces(self.t0, 0.0))
        return self._observe(self.t0, x, 0.0)

    def step(self, u: Sequence[float]) -> list[float]:
        _, force = control_force(u, self._lo, self._hi)
        if self._bw is not None:  # the mean delivered force over the step
            force = self._bw.step(force)
        t_k = self.t0 + self.k * self.dt
        x = 0.0
        for i in range(1, self.substeps + 1):
            t = t_k + i * self.h if i < self.substeps else self.t0 + (self.k + 1) * self.dt
            x = self._position(t)
            self.stepper.step(x, stagger(x, self._span, self._zigzag)[0], self.forces(t, force))
        self.k += 1
        return self._observe(self.t0 + self.k * self.dt, x, force)

    def _observe(self, t: float, x: float, force: float) -> list[float]:
        st, chain, model = self.stepper, self.chain, self.model
        gi, gv, h0 = model.contact_vector(x)
        f_c = float(st.F)
        out = [x, self.speed.velocity(t), f_c, 1.0 if f_c > 0.0 else 0.0, model.k_at(x),
               h0 + float(gv @ st.u[gi]), stagger(x, self._span, self._zigzag)[0]]
        q, qd, qdd = st.q, st.qd, st.qdd
        for i in range(chain.n_bodies):
            out += (float(q[i]), float(qd[i]), float(qdd[i]))
        if chain.i_roll >= 0:
            out += (float(q[chain.i_roll]), float(qd[chain.i_roll]))
        aero = chain.aero_ref if self.speed.constant else chain.aero(self.speed.velocity(t))
        j = model.nearest_support(x)
        out += (float(st.f_stop), float(aero), force if chain.act_body >= 0 else 0.0,
                float(st.u[j]) if j >= 0 else 0.0)
        return out

    def support_uplifts(self) -> np.ndarray:
        """Uplift of the contact wire at every support now (0 at the anchored ends), m."""
        j = self.model.support_red
        return np.where(j >= 0, self.stepper.u[np.maximum(j, 0)], 0.0)

    def describe(self) -> dict:
        chain, model, p = self.chain, self.model, self.model.p
        mesh = model.mesh
        nd = len(p["dropper_positions"])
        central = slice((mesh.spans // 2) * nd, (mesh.spans // 2 + 1) * nd)
        catenary = {
            "name": self.catenary_name, "kind": "fe", "span": float(mesh.span), "spans": int(mesh.spans),
            "k_mean": model.k_mean, "k_min": float(model.k_tab.min()), "k_max": float(model.k_tab.max()),
            "zigzag": float(p["zigzag"]), "droppers": [float(d) for d in p["dropper_positions"]],
            "dropper_lengths": [float(v) for v in model.design.dropper_length[central]],  # central span
            "dropper_tensions": [float(v) for v in model.N0[central]],
            "presag_m": float(p["presag_m"]), **model.table(),
            "parameter_set_rules": self.catenary_rules,
            "parameters": {k: _plain(v) for k, v in p.items() if k != "dropper_positions"},
            "fe": {"elements": "Hermite tensioned Euler-Bernoulli beams (CW, MW), string (stitch), bars "
                               "(droppers" + (", slack in compression)" if p["slack_droppers"] else ")"),
                   "nodes": int(mesh.n_nodes), "dofs": int(model.n), "element_size": float(p["element_size"]),
                   "damping": {"kind": "rayleigh", "alpha": model.alpha, "beta": model.beta,
                               "source": p["damping_source"]},
                   "integrator": INTEGRATOR, "newmark_beta": NEWMARK_BETA, "newmark_gamma": NEWMARK_GAMMA,
                   "step": self.h, "contact": "penalty, unilateral, implicit (monolithic small system)"},
        }
        return {
            "model": self.params.name, "parameters": self.params.as_dict(), "catenary": catenary,
            "speed": self.speed.describe(), "direction": self.direction, "preload": float(chain.preload),
            "static_contact_force": float(chain.f_static), "actuator": actuator_description(chain, self._bw),
            "dt": float(self.dt), "t0": float(self.t0), "x0": float(self.x0), "substeps": int(self.substeps),
            "integrator": INTEGRATOR,
            "measurements": [list(m) for m in self.measurements],
            "controls": [list(c) for c in self.controls],
            "linear_model": linear_model(chain),
            "linear": linear_model(chain),
            "linear_with_actuator": with_bandwidth(linear_model(chain), self._bw),
        }


def _plain(v):
    """A parameter value for describe(): plain float (inf as the string 'inf': JSON has none)."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return v
    return float(v) if math.isfinite(v) else str(v)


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
                  actuator_params: dict | None = None, duration: float | None = None) -> FEPlant:
    """make_plant's keywords for an 'fe:<name>' catenary; ValueError says what is not allowed.

    duration (s, the run's): without `spans` in catenary_params, the model gets as many spans
    as the run's distance needs (sized_spans), never fewer than the catenary's default."""
    if not isinstance(catenary, str) or not catenary.startswith("fe:"):
        raise ValueError(f"the FE plant needs catenary 'fe:<name>', got {catenary!r}")
    if actuator not in FE_ACTUATORS:
        raise ValueError(f"actuator {actuator!r} is not supported by the FE plant; allowed: "
                         f"{', '.join(FE_ACTUATORS)}")
    if actuator_params and actuator == "none":
        raise ValueError("actuator_params: actuator 'none' has none (frame | head take "
                         f"{', '.join(BANDWIDTH_PARAMS)})")
    bandwidth = make_bandwidth(actuator_params, dt) if actuator != "none" else None
    overrides = check_run_args(direction=direction, dt=dt, substeps=substeps, t0=t0, x0=x0,
                               overrides=overrides, preload=preload)
    params = choose_preload(load_params(model, overrides), preload, catenary)
    catenary_params, rules = apply_catenary_rules(catenary, dict(params.catenary_rules), catenary_params)
    p = fe_catenary_params(catenary, catenary_params)
    speed = make_speed(speed_kmh, speed_profile, float(t0), float(x0))
    if duration is not None and "spans" not in (catenary_params or {}):
        spans = sized_spans(speed, float(t0), float(duration), p["span"], p["spans"])
        if spans != p["spans"]:
            p = fe_catenary_params(catenary, {**(catenary_params or {}), "spans": spans})
    if params.modal:
        raise ValueError(f"pantograph {params.name!r} carries a modal catenary mass (a lumped catenary "
                         "model); on an FE catenary use the pantograph without it, e.g. thesis-2mass")
    fem = fe_model(p)
    if not 0.0 <= x0 < fem.length:
        raise ValueError(f"x0 = {x0} m must lie on the FE catenary, 0..{fem.length:g} m")
    chain = build_chain(params, actuator=actuator, k_mean=fem.k_mean, direction=direction,
                        v_ref=speed.velocity(float(t0)))
    return FEPlant(params=params, chain=chain, model=fem, speed=speed, catenary_name=catenary,
                   direction=direction, dt=float(dt), substeps=substeps, t0=float(t0), x0=float(x0),
                   bandwidth=bandwidth, catenary_rules=rules)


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
