"""One pantograph of an FE plant, the parts a single-pantograph plant (plants/fe.py) and a
plant of several pantographs on one catenary (plants/fe_group.py) share: its forces, its
measurements from the shared catenary's state, and describe()'s catenary and pantograph parts
(so that a group's model is what a single-pantograph plant of that pantograph describes)."""

from __future__ import annotations

import math

import numpy as np

from plant_server.models.catenary import stagger
from plant_server.models.fe.model import NEWMARK_BETA, NEWMARK_GAMMA, FEModel
from plant_server.models.pantograph.chain import Chain
from plant_server.models.fe.step import CoupledStepper
from plant_server.models.pantograph.linearize import linear_model, operating_state
from plant_server.models.pantograph.params import PantographParams
from plant_server.plants.lumped import actuator_description, linear_with_actuator

INTEGRATOR = "newmark-average-acceleration"
END_TOLERANCE = 1.0  # m the contact point may run past the model's last anchor (a last step)

__all__ = ["pantograph_forces", "on_catenary", "observe_pantograph", "describe_catenary", "describe_pantograph",
           "mean_static_state", "INTEGRATOR", "END_TOLERANCE", "OPERATING_POINTS_PER_SPAN"]

OPERATING_POINTS_PER_SPAN = 32  # static solves per span: the mean to ~5 um on fe:SYT 15/15 (64: the reference)


def pantograph_forces(st, chain: Chain, speed, t: float, force: float) -> np.ndarray:
    """The constant and control forces on pantograph `chain` (stepper `st`: its vectors) at t."""
    f = st.e_head * chain.f_static + st.bu * force
    if not speed.constant:
        f = f + st.e_aero * (chain.aero(speed.velocity(t)) - chain.aero_ref)
    return f


def on_catenary(model: FEModel, x: float) -> float:
    """x, when a contact point there is on the FE catenary; ValueError says what to change."""
    if not (-1e-9 <= x <= model.length + END_TOLERANCE):
        raise ValueError(f"the contact point left the FE catenary at x = {x:.2f} m (the model covers "
                         f"0..{model.length:g} m): give more spans (catenary_params.spans) "
                         "or a shorter run")
    return x


def observe_pantograph(st, u: np.ndarray, chain: Chain, model: FEModel, speed, t: float, x: float,
                       control: list[float]) -> list[float]:
    """One pantograph's measurements (measurement_names + uplift_support) at time t, its contact
    point at x: `st` holds its state (q, qd, qdd, F, f_stop), u the catenary's displacements,
    `control` its actuator's measurements (FEActuator.outputs: control_force, ...)."""
    zigzag, span = float(model.p["zigzag"]), model.mesh.span
    gi, gv, h0 = model.contact_vector(x)
    f_c = float(st.F)
    out = [x, speed.velocity(t), f_c, 1.0 if f_c > 0.0 else 0.0, model.k_at(x),
           h0 + float(gv @ u[gi]), stagger(x, span, zigzag)[0]]
    q, qd, qdd = st.q, st.qd, st.qdd
    for i in range(chain.n_bodies):
        out += (float(q[i]), float(qd[i]), float(qdd[i]))
    if chain.i_roll >= 0:
        out += (float(q[chain.i_roll]), float(qd[chain.i_roll]))
    aero = chain.aero_ref if speed.constant else chain.aero(speed.velocity(t))
    j = model.nearest_support(x)
    out += (float(st.f_stop), float(aero), *control, float(u[j]) if j >= 0 else 0.0)
    return out


def mean_static_state(model: FEModel, chain: Chain, h: float, points: int = OPERATING_POINTS_PER_SPAN) -> dict:
    """The linear model's operating point (operating_point.state) on the FE catenary: the
    pantograph's static equilibrium with the catenary (every dropper's slack as the run has
    it) averaged over the central span (the one the k(x) table is taken from), or the two
    spans about the model's middle with a rolling head (the stagger alternates: its period),
    at the reference speed's constant forces (the same definition as the lumped plant's,
    models/pantograph/equilibrium.py; the FE coordinates' 0 is a wire of height 0, 28-48 mm
    below where the head rests on fe:SYT 15/15 at 200-300 km/h). Its own stepper: the plant's state is
    not touched. About 30 ms for 64 solves (fe:SYT 15/15, 5600 dofs)."""
    st = CoupledStepper(model, chain, h, model.p["slack_droppers"], compiled=False)
    span, zigzag = model.mesh.span, float(model.p["zigzag"])
    spans = model.mesh.spans
    two = chain.i_roll >= 0 and zigzag and spans >= 2
    n = 2 * points if two else points
    first = (0.5 * spans - 1.0) * span if two else (spans // 2) * span
    f_ext = st.e_head * chain.f_static
    qs = []
    for j in range(n):
        x = first + (j + 0.5) * span / points
        st.static(x, stagger(x, span, zigzag)[0], f_ext)
        qs.append(st.q.copy())
    return operating_state(chain, np.mean(qs, axis=0))


def describe_catenary(model: FEModel, catenary_name: str, rules: dict, h: float) -> dict:
    """describe()'s `catenary`: the FE model, its parameters and its integration."""
    p, mesh = model.p, model.mesh
    nd = len(p["dropper_positions"])
    central = slice((mesh.spans // 2) * nd, (mesh.spans // 2 + 1) * nd)
    return {
        "name": catenary_name, "kind": "fe", "span": float(mesh.span), "spans": int(mesh.spans),
        "k_mean": model.k_mean, "k_min": float(model.k_tab.min()), "k_max": float(model.k_tab.max()),
        "zigzag": float(p["zigzag"]), "droppers": [float(d) for d in p["dropper_positions"]],
        "dropper_lengths": [float(v) for v in model.design.dropper_length[central]],  # central span
        "dropper_tensions": [float(v) for v in model.N0[central]],
        "presag_m": float(p["presag_m"]), **model.table(),
        "parameter_set_rules": rules,
        "parameters": {k: _plain(v) for k, v in p.items() if k != "dropper_positions"},
        "fe": {"elements": "Hermite tensioned Euler-Bernoulli beams (CW, MW), string (stitch), bars "
                           "(droppers" + (", slack in compression)" if p["slack_droppers"] else ")"),
               "nodes": int(mesh.n_nodes), "dofs": int(model.n), "element_size": float(p["element_size"]),
               "damping": {"kind": "rayleigh", "alpha": model.alpha, "beta": model.beta,
                           "source": p["damping_source"]},
               "integrator": INTEGRATOR, "newmark_beta": NEWMARK_BETA, "newmark_gamma": NEWMARK_GAMMA,
               "step": h, "contact": "penalty, unilateral, implicit (monolithic small system)"},
    }


def describe_pantograph(plant, params: PantographParams, chain: Chain, bandwidth, direction: str, x0: float,
                        measurements, controls, state: dict) -> dict:
    """describe()'s part for one pantograph (all but `catenary`), as a single-pantograph FE plant
    of it gives it: its set, actuator, linear models (about the operating point `state`,
    mean_static_state), its channels; the run's speed, dt, t0, x0."""
    speed = plant.speed.describe()
    speed["x0"] = float(x0)
    return {
        "model": params.name, "parameters": params.as_dict(),
        "speed": speed, "direction": direction, "preload": float(chain.preload),
        "static_contact_force": float(chain.f_static), "actuator": actuator_description(chain, bandwidth),
        "dt": float(plant.dt), "t0": float(plant.t0), "x0": float(x0), "substeps": int(plant.substeps),
        "integrator": INTEGRATOR,
        "measurements": [list(m) for m in measurements],
        "controls": [list(c) for c in controls],
        "linear_model": linear_model(chain, state),
        "linear": linear_model(chain, state),
        "linear_with_actuator": linear_with_actuator(chain, bandwidth, state),
    }


def _plain(v):
    """A parameter value for describe(): plain float (inf as the string 'inf': JSON has none)."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return v
    return float(v) if math.isfinite(v) else str(v)


