"""The declared bandwidth of an ideal actuator ('frame', 'head'): requested -> delivered force
through a unit-gain low-pass,

    order 2 (default):  H(s) = wb^2 / (s^2 + 2 zeta wb s + wb^2),   wb = 2 pi bandwidth_hz
    order 1:            H(s) = wb / (s + wb)

Default: order 2, 10 Hz, zeta = 1/sqrt(2) (Butterworth: -3 dB at 10 Hz, |H| = 0.24 at the
EN 50317 analysis filter's 20 Hz, 0.01 at 100 Hz). Why 10 Hz: it is representative of what a
real pantograph actuator can do (an electro-pneumatic air spring is slower still:
models/actuator.py, 3 Hz valve; an electro-mechanical or voice-coil actuator on the frame
reaches some 10-20 Hz), it passes the span-passing harmonics that carry the std at 200-300
km/h (v/L = 0.85-1.28 Hz, 5 v/L <= 6.4 Hz: |H| >= 0.85 there), and it keeps the force content
above the analysis filter small, so that no reduction of the 20 Hz low-passed contact force
comes from force the filter hides (the audit of issue 22: an unlimited pid-ideal put 91-93 % of
its power above 20 Hz). The thesis's ideal actuators have no stated bandwidth.

The request is held over each exchange step (ZOH), so the filter is discretised exactly:
x_k+1 = Ad x_k + Bd r_k, and the force the mechanics gets over the step is the filter's MEAN
output over it, Cm x_k + Dm r_k (both from one matrix exponential, Van Loan): exact for the
filter, and within O(dt^2 |dF/dt|) of the continuously varying force for the mechanics.

Scenario keys ([plant.actuator_params] with actuator = "frame" | "head"): bandwidth_hz
(> 0; inf: no low-pass, the force as requested), bandwidth_order (1 | 2), bandwidth_zeta
(order 2, > 0).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["ForceBandwidth", "make_bandwidth", "BANDWIDTH_PARAMS", "BANDWIDTH_DEFAULTS", "STATE_NAMES"]

BANDWIDTH_DEFAULTS = {"bandwidth_hz": 10.0, "bandwidth_order": 2, "bandwidth_zeta": 1.0 / math.sqrt(2.0)}
BANDWIDTH_PARAMS = tuple(BANDWIDTH_DEFAULTS)
STATE_NAMES = ("bw_force", "bw_force_rate")  # N, N/s (order 1: bw_force only)


@dataclass
class ForceBandwidth:
    hz: float
    order: int
    zeta: float
    dt: float
    A: np.ndarray = field(repr=False)
    B: np.ndarray = field(repr=False)
    C: np.ndarray = field(repr=False)
    Ad: np.ndarray = field(repr=False)
    Bd: np.ndarray = field(repr=False)
    Cm: np.ndarray = field(repr=False)
    Dm: float = 0.0
    x: np.ndarray = field(default=None, repr=False)

    def reset(self) -> None:
        self.x = np.zeros(self.order)

    def step(self, request: float) -> float:
        """The mean delivered force over the step the request is held for; advances the state."""
        x = self.x
        mean = float(self.Cm @ x) + self.Dm * request
        self.x = self.Ad @ x + self.Bd * request
        return mean

    def tf(self) -> tuple[list[float], list[float]]:
        wb = 2.0 * math.pi * self.hz
        if self.order == 1:
            return [wb], [1.0, wb]
        return [wb * wb], [1.0, 2.0 * self.zeta * wb, wb * wb]

    def response(self, f_hz: float) -> complex:
        num, den = self.tf()
        s = 2j * math.pi * f_hz
        return np.polyval(num, s) / np.polyval(den, s)

    def state_space(self) -> dict:
        return {"A": self.A.tolist(), "B": self.B[:, None].tolist(), "C": [self.C.tolist()], "D": [[0.0]],
                "states": list(STATE_NAMES[:self.order]), "inputs": ["request"], "outputs": ["delivered"]}

    def describe(self) -> dict:
        num, den = self.tf()
        poles = np.roots(den)
        return {"num": num, "den": den, "poles_hz": [float(abs(p)) / (2.0 * math.pi) for p in poles],
                "bandwidth_hz": self.hz, "bandwidth_order": self.order,
                "bandwidth_zeta": self.zeta if self.order == 2 else None,
                "gain_at_20_hz": float(abs(self.response(20.0))),
                "state_space": self.state_space()}


def _discretise(A: np.ndarray, B: np.ndarray, C: np.ndarray, dt: float):
    """(Ad, Bd, Cm, Dm): exact ZOH step and the mean output over the step."""
    from scipy.linalg import expm

    n = A.shape[0]
    M = np.zeros((3 * n, 3 * n))
    M[:n, :n] = A
    M[:n, n:2 * n] = np.eye(n)
    M[n:2 * n, 2 * n:] = np.eye(n)
    E = expm(M * dt)
    phi, g1, g2 = E[:n, :n], E[:n, n:2 * n], E[:n, 2 * n:]  # e^{A dt}, int_0^dt e^{As}, double integral
    return phi, g1 @ B, C @ g1 / dt, (C @ g2 @ B).item() / dt


def make_bandwidth(params: dict | None, dt: float) -> ForceBandwidth | None:
    """The low-pass from [plant.actuator_params] over the defaults; None for bandwidth_hz = inf.
    ValueError naming the key and what is allowed."""
    params = dict(params or {})
    unknown = sorted(set(params) - set(BANDWIDTH_PARAMS))
    if unknown:
        raise ValueError(f"unknown plant.actuator_params key(s) {', '.join(map(repr, unknown))} for an ideal "
                         f"actuator (head, frame): allowed {', '.join(BANDWIDTH_PARAMS)} (valve_hz, bellows_hz, "
                         "bellows_zeta, rate, lo, hi are the air-spring's)")
    v = {**BANDWIDTH_DEFAULTS, **params}
    for key, value in v.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)) or math.isnan(value):
            raise ValueError(f"actuator parameter {key!r} must be a number, got {value!r}")
    hz, order, zeta = float(v["bandwidth_hz"]), v["bandwidth_order"], float(v["bandwidth_zeta"])
    if not hz > 0.0:
        raise ValueError(f"actuator parameter 'bandwidth_hz' must be > 0 (inf: no low-pass), got {hz!r}")
    if order not in (1, 2):
        raise ValueError(f"actuator parameter 'bandwidth_order' must be 1 or 2, got {order!r}")
    if not (math.isfinite(zeta) and zeta > 0.0):
        raise ValueError(f"actuator parameter 'bandwidth_zeta' must be a finite number > 0, got {zeta!r}")
    if math.isinf(hz):
        return None
    wb = 2.0 * math.pi * hz
    if order == 1:
        A, B, C = np.array([[-wb]]), np.array([wb]), np.array([1.0])
    else:
        A, B, C = np.array([[0.0, 1.0], [-wb * wb, -2.0 * zeta * wb]]), np.array([0.0, wb * wb]), np.array([1.0, 0.0])
    Ad, Bd, Cm, Dm = _discretise(A, B[:, None], C[None, :], dt)
    bw = ForceBandwidth(hz=hz, order=int(order), zeta=zeta, dt=float(dt), A=A, B=B, C=C, Ad=Ad, Bd=Bd[:, 0],
                        Cm=Cm[0], Dm=Dm)
    bw.reset()
    return bw
