"""The in-process plant API: a thin stateful shell around the pure model functions.

    plant = make_plant(model="thesis-2mass", catenary="SYT 15/15", speed_kmh=250.0)
    y = plant.reset()            # measurements at t0, in static equilibrium
    y = plant.step([u])          # u held over [t_k, t_k+1); measurements at t_k+1

Measurement names are a contract (controllers, analysis, the trace read them).

Actuators: 'frame' / 'head' are ideal forces (the control is the force, clipped to
+-CONTROL_LIMIT, through the declared bandwidth: a unit-gain low-pass, 10 Hz 2nd order by
default, models/bandwidth.py; control_force = the mean delivered force over the step), 'none' ignores the control, 'air-spring' (thesis ch. 9,
models/actuator.py) makes the control the REQUESTED air-spring force as a deviation from
the static preload; the frame gets the delivered force. Its measurements add, after
control_force (= the delivered force): actuator_force, actuator_request (the request
after clipping to the range), actuator_saturated (1 while the request as sent is at or
beyond a range limit - the rest request 0 never counts - or the delivered force is
clipped), actuator_rate_limited (1 while the valve runs at its rate limit).
describe()["actuator"] carries the transfer function and the limits; describe()["linear"]
is the plant without the actuator, describe()["linear_with_actuator"] the two in series.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from plant_server.models.bandwidth import STATE_NAMES, ForceBandwidth, make_bandwidth
from plant_server.models.catenary import catenary_from_name, merge_params
from plant_server.models.pantograph.chain import ACTUATORS, Chain
from plant_server.models.pantograph.build import build_chain
from plant_server.models.pantograph.dynamics import evaluate, rhs
from plant_server.models.pantograph.equilibrium import mean_static_equilibrium, mechanical_chain, static_equilibrium
from plant_server.models.pantograph.fast_two_body import make_two_body_stepper
from plant_server.models.integrator import INTEGRATOR, rk4_exchange_step
from plant_server.models.pantograph.linearize import linear_model, linear_model_with_actuator, operating_state
from plant_server.models.pantograph.params import PantographParams, load_params
from plant_server.models.speed import make_speed
from plant_server.plants.base import CONTROL_LIMIT, choose_preload, check_run_args, control_force, measurement_names

__all__ = ["PantographPlant", "make_plant"]

def actuator_description(chain: Chain, bandwidth: ForceBandwidth | None = None) -> dict:
    """model["actuator"]: kind, requested->delivered transfer function (s-domain num/den,
    descending powers), poles [Hz], limits of the control channel lo/hi [N], rate [N/s]
    (None = no limit), the body it acts on, offset = the control value at the operating
    point (0: the request is a deviation from the preload)."""
    if chain.air is not None:
        return {**chain.air.describe(), "body": chain.body_names[chain.act_body]}
    lim = 0.0 if chain.act_body < 0 else CONTROL_LIMIT
    out = {"kind": chain.actuator, "num": [0.0] if chain.act_body < 0 else [1.0], "den": [1.0],
           "poles_hz": [], "lo": -lim, "hi": lim, "rate": None, "request": "force", "offset": 0.0,
           "control": "force", "bandwidth_hz": None,
           "body": chain.body_names[chain.act_body] if chain.act_body >= 0 else None,
           "about": "ideal actuator: delivered force = control force, clipped to [lo, hi]"
                    if chain.act_body >= 0 else "no actuator: the control is ignored"}
    if bandwidth is not None and chain.act_body >= 0:
        out.update(bandwidth.describe())
        out["about"] = ("ideal actuator with a declared bandwidth: delivered force = H(s) (control force "
                        "clipped to [lo, hi]), H the unit-gain low-pass num/den (models/bandwidth.py)")
    return out


def with_bandwidth(linear: dict, bandwidth: ForceBandwidth | None) -> dict:
    """The plant's linear model in series with the declared bandwidth (input: the request)."""
    if bandwidth is None:
        return {**linear, "actuator_included": True,
                "label": "ideal actuator without a bandwidth: identical to the plant-only model"}
    A, B, C, D = (np.array(linear[k], dtype=float) for k in ("A", "B", "C", "D"))
    Aa, Ba, Ca = bandwidth.A, bandwidth.B[:, None], bandwidth.C[None, :]
    n, na = A.shape[0], Aa.shape[0]
    return {**linear, "A": np.block([[A, B @ Ca], [np.zeros((na, n)), Aa]]).tolist(),
            "B": np.vstack([np.zeros((n, 1)), Ba]).tolist(), "C": np.hstack([C, D @ Ca]).tolist(),
            "D": np.zeros((C.shape[0], 1)).tolist(), "states": list(linear["states"]) + list(STATE_NAMES[:na]),
            "inputs": ["force"], "actuator_included": True,
            "label": f"plant + the ideal actuator's {bandwidth.hz:g} Hz low-pass in series: input = the "
                     "requested force"}


def linear_with_actuator(chain: Chain, bandwidth: ForceBandwidth | None = None, state: dict | None = None) -> dict:
    """describe()'s linear_with_actuator: the plant and its actuator in series, input = the
    control channel (the air spring's request; the ideal actuators' through their bandwidth);
    `state`: the operating point's positions (the bandwidth's states are 0 there, as the air spring's)."""
    if chain.air is not None or chain.act_body < 0:
        return linear_model_with_actuator(chain, state)
    return with_bandwidth(linear_model(chain, state), bandwidth)


class PantographPlant:
    """Pantograph + lumped catenary, stepped at dt with the control held (ZOH)."""

    def __init__(self, *, params: PantographParams, chain: Chain, catenary, catenary_name: str, speed,
                 direction: str, dt: float, substeps: int, t0: float, x0: float, fast_path: bool = True,
                 modal_target: tuple[float | None, str] = (None, ""), bandwidth: ForceBandwidth | None = None):
        self.params, self.chain, self.catenary, self.speed = params, chain, catenary, speed
        self.modal_target = modal_target  # (Hz, source) of a modal catenary mass's target
        self.catenary_name, self.direction = catenary_name, direction
        self.dt, self.substeps, self.t0, self.x0 = dt, substeps, t0, x0
        self.measurements = measurement_names(chain)
        lim = 0.0 if chain.act_body < 0 else CONTROL_LIMIT
        self._lo, self._hi = (chain.air.lo, chain.air.hi) if chain.air is not None else (-lim, lim)
        self.controls = (("force", "N", self._lo, self._hi),)
        self._air = chain.air
        self._bw = bandwidth if chain.act_body >= 0 and chain.air is None else None
        self._request = 0.0  # the last request as sent (air spring: saturation flag)
        # where the per-body outputs sit in the state and its derivative
        nq = chain.n_q
        self._body_idx = tuple((i, nq + i) for i in range(chain.n_bodies))
        self._extra_idx = tuple(j for idx in (chain.i_roll, chain.i_cat) if idx >= 0 for j in (idx, nq + idx))
        self._args_tail = (chain, catenary, speed)
        # bit-identical unrolled path for 2-body chains at constant speed (models/pantograph/fast_two_body.py)
        fast = make_two_body_stepper(chain, catenary, speed) if fast_path else None
        self._fast_step, self._fast_observe = fast if fast else (None, None)
        self._control_out = chain.act_body >= 0
        self.k = 0
        self.state: list[float] = []
        self._operating_state: dict | None = None
        self.reset()

    @property
    def t(self) -> float:
        return self.t0 + self.k * self.dt

    @property
    def fast(self) -> bool:
        """Its steps take the unrolled two-body path (models/pantograph/fast_two_body.py)."""
        return self._fast_step is not None

    @property
    def bandwidth(self):
        """The actuator's bandwidth filter (models/bandwidth.py) with its state; None: ideal."""
        return self._bw

    @property
    def operating_state(self) -> dict:
        """The linear model's operating point by position name: the mean static equilibrium along
        the wire at the reference speed (models/pantograph/equilibrium.py says why), computed once."""
        if self._operating_state is None:
            v_ref = self.speed.velocity(self.t0)
            self._operating_state = operating_state(self.chain, mean_static_equilibrium(self.chain, self.catenary, v_ref))
        return self._operating_state

    def reset(self) -> list[float]:
        """Back to t0, in static equilibrium at x0 on the local stiffness; y_0."""
        self.k = 0
        chain = self.chain
        # the actuator rests at zero deviation: equilibrium of the rest
        self.state = static_equilibrium(self.t0, mechanical_chain(chain), self.catenary, self.speed) + [0.0] * chain.n_act
        self._request = 0.0
        if self._bw is not None:
            self._bw.reset()
        return self._observe(self.t0, self.state, 0.0)

    def step(self, u: Sequence[float]) -> list[float]:
        self._request, force = control_force(u, self._lo, self._hi)
        if self._bw is not None:  # the mean delivered force over the step (models/bandwidth.py)
            force = self._bw.step(force)
        t_k = self.t0 + self.k * self.dt
        if self._fast_step is not None:
            self.state = self._fast_step(t_k, self.state, force, self.dt, self.substeps)
        else:
            self.state = rk4_exchange_step(rhs, t_k, self.state, self.dt, self.substeps,
                                           (force, *self._args_tail))
        self.k += 1
        return self._observe(self.t0 + self.k * self.dt, self.state, force)

    def _observe(self, t: float, s: list[float], force: float) -> list[float]:
        if self._fast_observe is not None:
            a0, a1, f_c, f_stop, k_cat, w, y, x = self._fast_observe(t, s, force)
            tail = (f_stop, self.chain.aero_ref, force if self._control_out else 0.0)
            head = [x, self.speed.v, f_c, 1.0 if f_c > 0.0 else 0.0, k_cat, w, y]
            if len(s) == 4:  # z_frame, z_head, vz_frame, vz_head
                return head + [s[0], s[2], a0, s[1], s[3], a1, *tail]
            # z_frame, z_head, roll, vz_frame, vz_head, roll_rate
            return head + [s[0], s[3], a0, s[1], s[4], a1, s[2], s[5], *tail]
        deriv, f_c, f_stop, aero, k_cat, w, y, x = evaluate(t, s, force, *self._args_tail)
        out = [x, self.speed.velocity(t), f_c, 1.0 if f_c > 0.0 else 0.0, k_cat, w, y]
        for i, j in self._body_idx:
            out += (s[i], s[j], deriv[j])
        out += [s[j] for j in self._extra_idx]
        air = self._air
        if air is None:
            out += (f_stop, aero, force if self._control_out else 0.0)
            return out
        ia = self.chain.n_plant_states
        f_act = s[ia + 1]
        delivered = air.clip(f_act)
        r = self._request  # as sent: a controller that clips to [lo, hi] itself sits AT the limit
        saturated = (r != 0.0 and not (air.lo < r < air.hi)) or delivered != f_act
        out += (f_stop, aero, delivered, delivered, force, 1.0 if saturated else 0.0,
                1.0 if air.rate_limited(s[ia], force) else 0.0)
        return out

    def describe(self) -> dict:
        """Plain data (str/int/float/bool/list/dict) for WELCOME and the run metadata."""
        chain = self.chain
        catenary = {"name": self.catenary_name, **self.catenary.describe()}
        linear = linear_model(chain, self.operating_state)
        out = {
            "model": self.params.name,
            "parameters": self.params.as_dict(),
            "catenary": catenary,
            "speed": self.speed.describe(),
            "direction": self.direction,
            "preload": float(chain.preload),
            "static_contact_force": float(chain.f_static),
            "actuator": actuator_description(chain, self._bw),
            "dt": float(self.dt), "t0": float(self.t0), "x0": float(self.x0),
            "substeps": int(self.substeps),
            "integrator": INTEGRATOR,
            "measurements": [list(m) for m in self.measurements],
            "controls": [list(c) for c in self.controls],
            "linear_model": linear,  # = "linear" (kept for existing readers)
            "linear": linear,
            "linear_with_actuator": linear_with_actuator(chain, self._bw, self.operating_state),
        }
        if chain.modal:
            out["modal_catenary"] = {"m_c": float(chain.m_c), "c_c": float(chain.c_c),
                                     "c_contact": float(chain.c_contact),
                                     "k_wire": float(chain.k_wire) if math.isfinite(chain.k_wire) else None,
                                     "k_link": float(chain.k_link), "c_link": float(chain.c_link),
                                     "target_hz": self.modal_target[0],
                                     "target_source": self.modal_target[1]}
        return out


def make_plant(*, model: str, catenary: str = "analytic", catenary_params: dict | None = None,
               direction: str = "closed", preload: float | None = None, speed_kmh: float | None = None,
               speed_profile=None, actuator: str = "frame", actuator_params: dict | None = None,
               overrides: dict | None = None, dt: float = 1e-3, substeps: int = 1, t0: float = 0.0,
               x0: float = 0.0) -> PantographPlant:
    """Build a plant; every bad argument raises ValueError saying what is allowed.
    `actuator_params` ([plant.actuator_params]): the air spring's valve_hz, bellows_hz,
    bellows_zeta, rate [N/s], lo/hi [N, total force] (models/actuator.py)."""
    if actuator not in ACTUATORS:
        raise ValueError(f"unknown actuator {actuator!r}; allowed: {', '.join(ACTUATORS)}")
    overrides = check_run_args(direction=direction, dt=dt, substeps=substeps, t0=t0, x0=x0,
                               overrides=overrides, preload=preload)
    params = choose_preload(load_params(model, overrides), preload, catenary)
    if params.catenary_rules and catenary != "analytic":  # fitted with the set; the scenario's win
        catenary_params = merge_params(dict(params.catenary_rules), dict(catenary_params or {}))
    cat = catenary_from_name(catenary, catenary_params)
    speed = make_speed(speed_kmh, speed_profile, float(t0), float(x0))
    mode = (params.catenary_mode_hz, "given (catenary_mode_hz)")
    if params.modal and params.catenary_mode_hz is None and params.m_c is None:
        from plant_server.models.pantograph.modal import modal_target  # lazy: scipy.optimize, the FE model

        mode = modal_target(catenary, catenary_params)  # the catenary's own lowest mode
    ideal = actuator in ("frame", "head")
    chain = build_chain(params, actuator=actuator, k_mean=cat.k_mean, c_cat=cat.damping, direction=direction,
                        v_ref=speed.velocity(float(t0)), actuator_params=None if ideal else actuator_params,
                        mode_hz=mode[0], k_wire=cat.wire_stiffness if params.modal else math.inf)
    return PantographPlant(params=params, chain=chain, catenary=cat, catenary_name=catenary, speed=speed,
                           direction=direction, dt=float(dt), substeps=substeps, t0=float(t0), x0=float(x0),
                           modal_target=mode, bandwidth=make_bandwidth(actuator_params, dt) if ideal else None)
