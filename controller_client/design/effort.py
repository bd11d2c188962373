"""The control a linear design will ask for on the line, from WELCOME alone, and the weight or
gain scale that keeps it inside the actuator's range.

The disturbance: the pantograph runs along a wire whose height and stiffness repeat every
span. To first order about the linear model's operating point (contact force F0, mean
stiffness), the contact element sees an effective wire height

    d(x) = w(x) + F0 / g(k(x)) + F0 y(x)^2 / k_roll   (less its mean),

the path a constant force F0 would take: w(x) the unloaded wire (pre-sag,
welcome.model['catenary']['w']; 0 if the plant does not give it), g the stiffness the wire
is met with (design.LinearPlant.g: k in series with the contact spring, or k itself on a modal
catenary mass), and the head's roll at the stagger y(x) (+-zigzag at the supports, linear in
between): the contact point at y sinks by F y^2 / k_roll as the head rolls, which the linear
model (no stagger) does not carry (on a modal catenary mass the profile and the roll term
lengthen the head-to-z_cat link, the compliance enters at z_cat's spring: two inputs); k_roll = -A[roll_rate, roll] j1, j1 from the model's
parameter values (left out without them). The compliance is kept whole, not linearised in k:
the pre-sag is designed to cancel it (F_d (1/k_mid - 1/k_support)), and what the cancellation
leaves is the disturbance. Against the plant (tests/controller_client/design/test_effort.py)
it is exact where the first-order model is: a pre-sag alone on a uniform wire, or the roll
alone, within 2 % on the control's harmonics. On the SYT catenaries, where the pre-sag
cancels the compliance's first harmonic, the products it leaves dominate that harmonic
(the head's heave there: 3 to 4 times the predicted on SYT 15/15 at 200 km/h). d enters
where the wire joins the pantograph, through that body's springs and dampers to ground
(disturbance_input). At the reference speed v, d(v t) is periodic in the span; its
harmonics through the closed loop give the periodic steady state of the control.

A design then chooses the smallest LQ control weight r (not below its floor) whose predicted
control stays inside HEADROOM times the actuator's range, or the largest gain scale (not
above 1) that does so: the fraction left over is for what this first-order model does not
carry (products of the force's variation with k(x)'s, which the pre-sag leaves as the main
low-frequency excitation; transients). Measured on the thesis 3-mass model through the air
spring at 200-300 km/h, the LQ designs' requests reached 0.75-1.4 times the predicted
minimum. An ideal actuator's +-2000 N never binds and the floor (or the unscaled law) is
kept; the air spring's -10 N binds.
"""
from __future__ import annotations

import math
from typing import Callable

import numpy as np

from controller_client.design.lq import augment_with_actuator
from controller_client.design.model import ActuatorModel, DesignError, LinearPlant, catenary_table, reference_speed

HEADROOM = 0.7     # the predicted extremes may fill this fraction of each side of the range
HARMONICS = 40     # of the span-passing frequency
SAMPLES = 400      # points per period where the extremes are read

__all__ = ["wire_disturbance", "disturbance_input", "harmonic_response", "periodic_extremes", "Predictor",
           "law_closed_loop",
           "fit_weight", "fit_scale", "HEADROOM"]


def wire_disturbance(lp: LinearPlant, model: dict, part: str = "all") -> tuple[np.ndarray, np.ndarray]:
    """(omega [rad/s], complex amplitudes D_h) of d(v t) = sum_h 2 Re(D_h exp(i omega_h t)).
    `part`: "all" (d whole), "path" (the wire's profile and the roll at the stagger: what
    the contact itself meets), "compliance" (F0 / g(k(x)): what the catenary's spring meets)."""
    span, x, k = catenary_table(model)
    w_all = model.get("catenary", {}).get("w")
    w = np.zeros_like(x) if w_all is None else np.asarray(w_all, dtype=float)[: x.size]
    if w.shape != x.shape:
        raise DesignError("welcome.model['catenary']['w'] must have one value per point of 'x'")
    path = w + lp.f0 * _roll_compliance(lp, model, x / span)
    compliance = lp.f0 / lp.g(k)
    d = {"all": path + compliance, "path": path, "compliance": compliance}[part]
    grid = np.linspace(0.0, span, 2 * HARMONICS + 2, endpoint=False)  # uniform: the FFT's samples
    dg = np.interp(grid, np.r_[x, span], np.r_[d, d[0]])
    coef = np.fft.rfft(dg - dg.mean()) / grid.size
    h = np.arange(1, HARMONICS + 1)
    return 2.0 * math.pi * h * reference_speed(model) / span, coef[1:HARMONICS + 1]


def _roll_compliance(lp: LinearPlant, model: dict, s: np.ndarray) -> np.ndarray:
    """y(x)^2 / k_roll at the fractions s of the span (0 without a rolling head in the model)."""
    zigzag = float(model.get("catenary", {}).get("zigzag", 0.0) or 0.0)
    j1 = (model.get("parameters", {}).get("values", {}) or {}).get("j1")
    if "roll" not in lp.states or not zigzag or not j1:
        return np.zeros_like(s)
    k_roll = -float(lp.A[lp.si("roll_rate"), lp.si("roll")]) * float(j1)
    return (zigzag * (1.0 - 2.0 * s)) ** 2 / k_roll


def disturbance_input(lp: LinearPlant, where: str = "ground") -> tuple[np.ndarray, np.ndarray]:
    """(e_pos, e_vel): x' = A x + B u + e_pos d + e_vel d'. "ground": d meets one body (z_cat
    on a modal catenary mass, else the head) through its springs and dampers to ground, which
    are the row sums of its row of A (every other link joins two bodies and sums to zero).
    "link" (modal only): d lengthens the link from the head to z_cat (the gap is
    z_head - z_cat - d), whose entries are A's couplings of the two."""
    nq = lp.nq
    e_pos, e_vel = np.zeros(lp.n), np.zeros(lp.n)
    if where == "link":
        h, c = lp.si(lp.head_state), lp.si("z_cat")
        rh, rc = lp.si(lp.rate_of(lp.head_state)), lp.si(lp.rate_of("z_cat"))
        e_pos[rh], e_pos[rc] = float(lp.A[rh, c]), -float(lp.A[rc, h])
        e_vel[rh], e_vel[rc] = float(lp.A[rh, nq + c]), -float(lp.A[rc, nq + h])
        return e_pos, e_vel
    body = "z_cat" if lp.modal else lp.head_state
    row = lp.si(lp.rate_of(body))
    e_pos[row] = -float(np.sum(lp.A[row, :nq]))
    e_vel[row] = -float(np.sum(lp.A[row, nq:2 * nq]))
    return e_pos, e_vel


def harmonic_response(A_cl: np.ndarray, c_out: np.ndarray, parts, omega: np.ndarray) -> np.ndarray:
    """Complex amplitudes Y_h of the steady-state output c_out x of x' = A_cl x + sum over the
    parts (e_pos, e_vel, D) of e_pos d + e_vel d' (states beyond e_pos's length get none)."""
    n = A_cl.shape[0]
    Y = np.zeros(len(omega), dtype=complex)
    for e_pos, e_vel, D in parts:
        ep, ev = np.zeros(n), np.zeros(n)
        ep[:e_pos.size], ev[:e_vel.size] = e_pos, e_vel
        Y += np.array([c_out @ np.linalg.solve(1j * w * np.eye(n) - A_cl, (ep + 1j * w * ev) * dh)
                       for w, dh in zip(omega, D)])
    return Y


def periodic_extremes(A_cl: np.ndarray, c_out: np.ndarray, parts, omega: np.ndarray) -> tuple[float, float]:
    """(min, max) over a period of the steady-state output (harmonic_response); (-inf, inf) if
    A_cl is not stable."""
    if np.max(np.linalg.eigvals(A_cl).real) >= 0.0:
        return -math.inf, math.inf
    Y = harmonic_response(A_cl, c_out, parts, omega)
    t = np.linspace(0.0, 2.0 * math.pi / omega[0], SAMPLES, endpoint=False)
    y = 2.0 * np.real(np.exp(1j * np.outer(t, omega)) @ Y)
    return float(y.min()), float(y.max())


def law_closed_loop(lp: LinearPlant, act: ActuatorModel, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(A_cl, c_u) of u = -K x on the mechanical states, with the actuator's dynamics in the loop
    when WELCOME describes them (the request u then drives the actuator), c_u x = u."""
    K = np.atleast_2d(np.asarray(K, dtype=float))
    if not act.dynamic:
        return lp.A - lp.B @ K, -K[0]
    A, B, _ = augment_with_actuator(lp.A, lp.B, act)
    Ka = np.hstack([K, np.zeros((1, A.shape[0] - lp.n))])
    return A - B @ Ka, -Ka[0]


class Predictor:
    """The predicted control extremes of designs on one WELCOME model."""

    def __init__(self, lp: LinearPlant, model: dict):
        if lp.modal:  # the path meets the contact link, the compliance the catenary's spring
            self.omega, d_path = wire_disturbance(lp, model, "path")
            d_comp = wire_disturbance(lp, model, "compliance")[1]
            self.parts = [(*disturbance_input(lp, "link"), d_path), (*disturbance_input(lp), d_comp)]
        else:
            self.omega, d = wire_disturbance(lp, model)
            self.parts = [(*disturbance_input(lp), d)]

    def extremes(self, A_cl: np.ndarray, c_out: np.ndarray) -> tuple[float, float]:
        return periodic_extremes(A_cl, c_out, self.parts, self.omega)

    def amplitudes(self, A_cl: np.ndarray, c_out: np.ndarray, count: int) -> np.ndarray:
        """|2 Y_h| of the first `count` span harmonics of the output."""
        return 2.0 * np.abs(harmonic_response(A_cl, c_out, self.parts, self.omega[:count]))


def _fits(ext: tuple[float, float], lo: float, hi: float) -> bool:
    return ext[0] >= HEADROOM * min(lo, 0.0) and ext[1] <= HEADROOM * max(hi, 0.0)


def fit_weight(extremes_at: Callable[[float], tuple[float, float]], r_floor: float, lo: float, hi: float,
               decades: float = 6.0) -> float:
    """The smallest r >= r_floor whose predicted control fits the range (bisection in log r;
    the control shrinks as r grows). The ceiling r_floor * 10^decades if nothing below does."""
    if _fits(extremes_at(r_floor), lo, hi):
        return r_floor
    a, b = math.log10(r_floor), math.log10(r_floor) + decades
    if not _fits(extremes_at(10.0 ** b), lo, hi):
        return 10.0 ** b
    for _ in range(30):
        m = 0.5 * (a + b)
        a, b = (a, m) if _fits(extremes_at(10.0 ** m), lo, hi) else (m, b)
    return 10.0 ** b


def fit_scale(extremes_at: Callable[[float], tuple[float, float]], lo: float, hi: float) -> float:
    """The largest s in (0, 1] whose law s * gains gives a predicted control inside the range."""
    if _fits(extremes_at(1.0), lo, hi):
        return 1.0
    a, b = 0.0, 1.0
    for _ in range(30):
        m = 0.5 * (a + b)
        a, b = (m, b) if _fits(extremes_at(m), lo, hi) else (a, m)
    return a
