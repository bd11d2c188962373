"""Gain synthesis from the WELCOME model description (never from plant code).

What a design reads from ``welcome.model`` (plant_server/plants/lumped.py ``describe()``):

* ``linear_model``: A, B, C, D (nested lists), ``states``, ``outputs``, ``operating_point``
  {contact_force F0, k_cat k_mean, state}: the chain linearised at the mean catenary
  stiffness; states are deviations from the operating point ``state`` (the positions there,
  by name, in the measurements' coordinates; velocities 0; a state it does not name, or an
  older plant without it, is at 0), named like the measurements (z_frame, vz_frame, roll,
  z_cat, ...); output ``contact_force`` is F_c - F0.
* ``catenary``: ``span``, ``x``/``k`` (the k(x) table over one span), ``k_mean``; ``w`` (the
  unloaded wire's height at the same x, pre-sag) and ``zigzag`` for design/effort.py.
* ``speed``: ``v_kmh`` (the reference speed, for the Riccati sweep in time).
* ``actuator``: {"kind", "num", "den", "lo", "hi", "rate", "offset"[, "state_space"]}: the
  requested -> delivered force TF (num [1], den [1] for the ideal "frame"/"head"), the
  control channel's limits, the valve rate [N/s] and the control value at the operating
  point (0: requests are deviations from the preload); a bare name is accepted too.
* measurements named like the states; for a modal catenary mass also ``stagger`` and
  ``roll`` (StateReader), for lqr-tv ``x``, for lqr-actuator ``actuator_force`` /
  ``actuator_request`` if the plant has them.

Two facts are *derived* from the linear model rather than read, because describe() does
not state them (exact for the plant's chain structure, checked against the plant in
tests/controller_client/design/test_design.py):

* body masses: K = -M A_qq is symmetric for a diagonal M, so m_i/m_j = A_qq[j,i]/A_qq[i,j]
  along every coupling, anchored by the actuated body's B entry 1/m_act;
* how the catenary stiffness k enters A: without a modal catenary mass the contact force
  row of C is k_s(k_mean) e_head with k_s(k) = k k_c/(k + k_c) (so k_c follows from
  k_s(k_mean) and k_mean), and the head feels -F_c; with a modal mass (state z_cat) k acts
  as the ground spring of z_cat (k itself, or k k_w / (k_w - k) when the operating point
  gives the wire's local stiffness k_wire: the head reaches the modal mass through the
  wire) and the contact row does not depend on k.

This module reads the description (LinearPlant and the derived facts above, the catenary table,
the reference speed, the actuator, the control channel) and reconstructs the model state from
the measurements (StateReader). The synthesis on top of it -- LQ / periodic Riccati gains,
actuator augmentation, ZOH and the delayed closed loop -- lives in design/lq.py.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "DesignError", "LinearPlant", "linear_plant", "state_measurement_indices", "catenary_table",
    "ActuatorModel", "actuator_model", "reference_speed", "StateReader", "control_channel",
]


class DesignError(ValueError):
    """The model description lacks (or contradicts) what a design needs."""


def _field(model: dict, *path: str):
    node = model
    for i, key in enumerate(path):
        if not isinstance(node, dict) or key not in node:
            where = "welcome.model" + "".join(f"[{k!r}]" for k in path[:i + 1])
            raise DesignError(f"the plant's model description has no {where}; this controller "
                              "designs its gains from it (plant_server describe())")
        node = node[key]
    return node


@dataclass
class LinearPlant:
    """The linear model of WELCOME as arrays, with what the designs derive from it."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    states: list[str]
    outputs: list[str]
    f0: float  # contact force at the operating point [N]
    k_mean: float  # catenary stiffness at the operating point [N/m]
    masses: dict[str, float] = field(default_factory=dict)  # by position-state name (z_head: 7.2)
    k_wire: float = float("inf")  # modal: the wire's local stiffness (operating_point.k_wire)
    origin: np.ndarray | None = None  # the operating point in measurement coordinates, per state (None: 0)

    @property
    def n(self) -> int:
        return self.A.shape[0]

    @property
    def nq(self) -> int:
        return self.n // 2

    def si(self, name: str) -> int:
        try:
            return self.states.index(name)
        except ValueError:
            raise DesignError(f"the linear model has no state {name!r}; states: {', '.join(self.states)}") from None

    def output_row(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        try:
            i = self.outputs.index(name)
        except ValueError:
            raise DesignError(f"the linear model has no output {name!r}; outputs: "
                              f"{', '.join(self.outputs)}") from None
        return self.C[i].copy(), self.D[i].copy()

    @property
    def modal(self) -> bool:
        return "z_cat" in self.states

    @property
    def head_state(self) -> str:
        """The position state the contact force acts on (the head)."""
        c, _ = self.output_row("contact_force")
        if self.modal:  # F = k_c (z_head - z_cat) + c_c (v_head - v_cat)
            cands = [s for i, s in enumerate(self.states[:self.nq]) if c[i] > 0 and s != "z_cat"]
        else:
            cands = [s for i, s in enumerate(self.states[:self.nq]) if c[i] != 0]
        if len(cands) != 1:
            raise DesignError(f"cannot tell the head from the contact-force row {c.tolist()}")
        return cands[0]

    def rate_of(self, pos: str) -> str:
        return self.states[self.si(pos) + self.nq]

    @property
    def actuated_state(self) -> str:
        """The position state of the body the control force acts on (its B entry is 1/m)."""
        b = self.B[self.nq:, 0]
        idx = [i for i in range(self.nq) if b[i] != 0.0]
        if len(idx) != 1:
            raise DesignError(f"the control force acts on {len(idx)} bodies in the linear model "
                              f"(B = {self.B[:, 0].tolist()}); expected exactly one")
        return self.states[idx[0]]

    # --- the catenary stiffness ---------------------------------------------------------
    @property
    def k_contact(self) -> float:
        """The contact spring in series with the catenary (non-modal)."""
        ks_mean = self.output_row("contact_force")[0][self.si(self.head_state)]
        inv = 1.0 / ks_mean - 1.0 / self.k_mean
        return 1.0 / inv if inv > 0 else float("inf")

    def g(self, k) -> np.ndarray:
        """The quantity k enters A through: k_s(k) = k k_c / (k + k_c), or (modal) the modal
        mass's spring, k itself or k k_w / (k_w - k) with the wire's local stiffness k_w."""
        k = np.asarray(k, dtype=float)
        if self.modal:
            return k if np.isinf(self.k_wire) else k * self.k_wire / (self.k_wire - k)
        kc = self.k_contact
        return k if np.isinf(kc) else k * kc / (k + kc)

    def dA_dg(self) -> np.ndarray:
        """A(k) = A + (g(k) - g(k_mean)) dA_dg, exactly."""
        pos = "z_cat" if self.modal else self.head_state
        i, j = self.si(pos), self.si(self.rate_of(pos))
        m = self.masses.get(pos)
        if m is None:
            raise DesignError(f"the mass of {pos!r} could not be derived from the linear model")
        d = np.zeros_like(self.A)
        d[j, i] = -1.0 / m
        return d

    def dCf_dg(self) -> np.ndarray:
        """contact_force row: C_f(k) = C_f + (g(k) - g(k_mean)) dCf_dg."""
        d = np.zeros(self.n)
        if not self.modal:
            d[self.si(self.head_state)] = 1.0
        return d

    def A_at(self, k: float) -> np.ndarray:
        return self.A + (float(self.g(k)) - float(self.g(self.k_mean))) * self.dA_dg()

    def Cf_at(self, k: float) -> np.ndarray:
        return self.output_row("contact_force")[0] + (float(self.g(k)) - float(self.g(self.k_mean))) * self.dCf_dg()


def _derive_masses(A: np.ndarray, B: np.ndarray, states: list[str]) -> dict[str, float]:
    """Masses of the position states from the symmetry of K = -M A_qq, anchored by B = 1/m_act."""
    n = A.shape[0]
    nq = n // 2
    Aqq = A[nq:, :nq]
    scale = np.max(np.abs(Aqq)) or 1.0
    b = B[nq:, 0] if B.size else np.zeros(nq)
    anchors = [i for i in range(nq) if b[i] != 0.0]
    rel: dict[int, float] = {}
    out: dict[str, float] = {}
    for a in anchors:
        if a in rel:
            continue
        rel = {a: 1.0 / b[a]}
        stack = [a]
        while stack:
            i = stack.pop()
            for j in range(nq):
                if j == i or j in rel:
                    continue
                if abs(Aqq[i, j]) > 1e-12 * scale and abs(Aqq[j, i]) > 1e-12 * scale:
                    rel[j] = rel[i] * Aqq[i, j] / Aqq[j, i]  # m_j A_ji = m_i A_ij
                    stack.append(j)
        out.update({states[i]: float(m) for i, m in rel.items()})
    return out


def linear_plant(model: dict) -> LinearPlant:
    lm = _field(model, "linear_model")
    for key in ("A", "B", "C", "D", "states", "outputs"):
        _field(model, "linear_model", key)
    A, B, C, D = (np.atleast_2d(np.asarray(lm[k], dtype=float)) for k in ("A", "B", "C", "D"))
    states, outputs = list(lm["states"]), list(lm["outputs"])
    if A.shape != (len(states), len(states)) or B.shape[0] != len(states) or C.shape != (len(outputs), len(states)):
        raise DesignError(f"linear_model shapes disagree: A {A.shape}, B {B.shape}, C {C.shape}, "
                          f"{len(states)} states, {len(outputs)} outputs")
    op = lm.get("operating_point", {})
    f0 = float(op.get("contact_force", model.get("static_contact_force", 0.0)))
    k_mean = op.get("k_cat", model.get("catenary", {}).get("k_mean"))
    if k_mean is None:
        raise DesignError("the model description gives no mean catenary stiffness "
                          "(linear_model.operating_point.k_cat or catenary.k_mean)")
    return LinearPlant(A, B, C, D, states, outputs, f0, float(k_mean), _derive_masses(A, B, states),
                       float(op.get("k_wire", float("inf"))), _origin(op.get("state"), states))


def _origin(state, states: list[str]) -> np.ndarray:
    """operating_point.state as a vector over the states (0 where it names none); DesignError if malformed."""
    origin = np.zeros(len(states))
    if state is None:
        return origin
    if not isinstance(state, dict):
        raise DesignError(f"welcome.model['linear_model']['operating_point']['state'] must map state names to "
                          f"numbers, got {state!r}")
    for name, value in state.items():
        if name not in states:
            raise DesignError(f"linear_model.operating_point.state names {name!r}, not a state of the linear "
                              f"model ({', '.join(states)})")
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
            raise DesignError(f"linear_model.operating_point.state[{name!r}] must be a finite number, got {value!r}")
        origin[states.index(name)] = float(value)
    return origin


def state_measurement_indices(lp: LinearPlant, welcome, states: list[str] | None = None) -> list[int]:
    """For each model state, the index of the measurement of the same name."""
    names = [s.name for s in welcome.measurements]
    missing = [s for s in (states or lp.states) if s not in names]
    if missing:
        raise DesignError(f"the plant measures none of the states {missing}; full-state feedback "
                          f"needs every state measured (measurements: {', '.join(names)})")
    return [names.index(s) for s in (states or lp.states)]


class StateReader:
    """The linear model's state from a measurement vector, by name: the measured value less
    the operating point (LinearPlant.origin, linear_model.operating_point.state).

    Every state is measured as it is (z_cat, on a modal catenary mass, is the modal mass's
    deflection from the unloaded wire: a body coordinate like the others) and taken about the
    operating point, where the pantograph runs on average; fed back about the linear model's
    origin instead, u = -K x would add a constant force (-K times the origin's offset, 28-48
    mm on fe:SYT 15/15 at 200-300 km/h) and move the mean contact force. What the linear model leaves out about
    that mean -- the wire's profile w(x) and the contact point's roll offset y(x) roll at the
    stagger -- lengthens the contact link as a disturbance (design/effort.py, less its mean),
    on the 2-mass model (head to wire) and the 3-mass one (head to z_cat) alike.
    """

    def __init__(self, lp: "LinearPlant", welcome, mean_window: float = 1.0):
        """mean_window: the operating point's positions tracked as the mean over that many spans
        (design/mean_tracker.py); 0: the plant's operating point as it is."""
        from .mean_tracker import MeanTracker, window_samples

        self.idx = state_measurement_indices(lp, welcome)
        self.origin = np.zeros(len(self.idx)) if lp.origin is None else lp.origin.copy()
        names = [s.name for s in welcome.measurements]
        n = window_samples(welcome.model or {}, welcome.dt, mean_window)
        self.tracker = None
        self.shift = np.zeros(len(self.idx))  # the tracked mean less the plant's point, at the last read
        if n and "control_force" in names:
            self._nq, self._i_force = lp.nq, names.index("control_force")
            self.tracker = MeanTracker(lp.A, lp.B, self.origin[:lp.nq], n)

    def __call__(self, y) -> np.ndarray:
        x = np.fromiter((y[i] for i in self.idx), float, len(self.idx))
        if self.tracker is None:
            return x - self.origin
        nq = self._nq
        mean = self.tracker.push(x[:nq], float(y[self._i_force]))
        self.shift[:nq] = mean - self.origin[:nq]
        x[:nq] -= mean
        return x

    def prime(self, y) -> None:
        """Take a sample of the past (a warm start's history row) into the operating point's mean."""
        self(y)


def catenary_table(model: dict) -> tuple[float, np.ndarray, np.ndarray]:
    """(span, x, k) over one span, x strictly increasing in [0, span)."""
    span = float(_field(model, "catenary", "span"))
    x = np.asarray(_field(model, "catenary", "x"), dtype=float)
    k = np.asarray(_field(model, "catenary", "k"), dtype=float)
    keep = x < span - 1e-9 * span  # the point at x = span repeats x = 0
    return span, x[keep], k[keep]


def reference_speed(model: dict) -> float:
    """The reference train speed [m/s]."""
    sp = model.get("speed", {})
    if "v_kmh" in sp:
        return float(sp["v_kmh"]) / 3.6
    raise DesignError("the model description gives no reference speed (welcome.model['speed']['v_kmh'])")


# --- actuators ------------------------------------------------------------------------------
@dataclass
class ActuatorModel:
    kind: str
    num: list[float] | None = None
    den: list[float] | None = None
    lo: float | None = None
    hi: float | None = None
    rate: float | None = None
    offset: float = 0.0  # the request at the operating point (air spring: the preload)

    state_space: dict | None = None  # the plant's own realisation {A, B, C, D, states}, if given

    @property
    def dynamic(self) -> bool:
        """Has states: a TF whose denominator has degree >= 1 (an ideal actuator says num [1], den [1])."""
        if self.num is None or self.den is None:
            return False
        return len(np.trim_zeros(np.asarray(self.den, dtype=float), "f")) > 1


def actuator_model(model: dict) -> ActuatorModel:
    """The actuator from welcome.model['actuator']: a name ('frame', 'head', 'none': ideal force,
    no dynamics) or a dict {kind, num, den, lo, hi, rate[, offset, state_space]} (num/den:
    requested -> delivered force, s-domain coefficients, highest power first; an ideal actuator
    has num [1], den [1]). ``offset`` is the control value at the linear model's operating point:
    the plant sends 0 (requests are deviations from the preload); when it is missing for an air
    spring the range is taken as an absolute force and the offset as the preload."""
    a = model.get("actuator", "frame")
    if isinstance(a, str):
        return ActuatorModel(kind=a)
    if not isinstance(a, dict) or "kind" not in a:
        raise DesignError(f"welcome.model['actuator'] must be a name or a dict with 'kind', got {a!r}")
    num, den = a.get("num"), a.get("den")
    if (num is None) != (den is None):
        raise DesignError("welcome.model['actuator'] needs both 'num' and 'den' (or neither)")
    offset = a.get("offset")
    if offset is None:
        offset = model.get("preload", 0.0) if a["kind"] == "air-spring" else 0.0
    f = (lambda v: None if v is None else float(v))
    ss = a.get("state_space")
    return ActuatorModel(kind=str(a["kind"]), num=None if num is None else [float(v) for v in num],
                         den=None if den is None else [float(v) for v in den],
                         lo=f(a.get("lo")), hi=f(a.get("hi")), rate=f(a.get("rate")), offset=float(offset),
                         state_space=ss if isinstance(ss, dict) and {"A", "B", "C", "D"} <= set(ss) else None)


def control_channel(welcome) -> tuple[float, float, float, list[float]]:
    """(lo, hi, offset, rest) of the first control: its limits, the request at the linear model's
    operating point (nonzero for an air spring whose range is an absolute force), and zeros for
    any further controls."""
    c = welcome.controls[0]
    offset = actuator_model(welcome.model or {}).offset
    return float(c.lo), float(c.hi), float(offset), [0.0] * (len(welcome.controls) - 1)
