"""Finite-horizon LQ with the time-varying catenary stiffness: gains G1..Gn scheduled on the
position in the span.

The plant seen along the track, x(t) = V t, is x' = A(k(x(t))) x + B u, with A(k) from the
WELCOME linear model and the k(x) table (design.LinearPlant.A_at). The cost is the `lqr`
cost with the contact-force row at the local stiffness, Q(x) = q_force C_f(k)' C_f(k) +
q_head e_head e_head'. The Riccati differential equation

    -P' = A(t)' P + P A(t) - P B R^-1 B' P + Q(t),   P(T) = S_f

is integrated backwards with scipy (LSODA) over `spans` spans (default 4) from S_f = S_inf (the CARE
solution at the mean stiffness; terminal="zero" gives S_f = 0). The first span, furthest
from the horizon's end, is the periodic part: its gains K(x) = R^-1 B' P(x/V) are kept as a
table against x mod L and looked up (linear, periodic interpolation) from the measured x:

    u = sat(-K(x mod L) (x_state - x_ref)),  x_ref = 0,

x_state about the operating point as `lqr` reads it (design.StateReader).

Params: q_force, q_head, r, mean_window as `lqr` (r from the actuator's range unless given, at the mean
stiffness); spans (4) integrated, points (400) in the table,
terminal "care" | "zero", speed_kmh (default: the model's reference speed), rtol (1e-7) and
atol_rel (1e-9, times max|S_inf|) of LSODA. With a constant k(x) the table equals the `lqr`
gains (to 2e-10 with S_f = 0, tests/controller_client/controllers/test_lqr_tv.py). The k(x) table is
interpolated by a periodic cubic spline for the sweep (a C2 right-hand side: LSODA needs
~7000 evaluations, ~0.5 s, instead of ~50000 at the kinks of a piecewise-linear table).
"""
from __future__ import annotations

import numpy as np

from ..design.model import StateReader, catenary_table, control_channel, reference_speed
from ..design.lq import riccati_periodic_gains
from .lqr import LQR


class LQRTimeVarying(LQR):
    def __init__(self, q_force: float = 1.0, q_head: float = 0.0, r: float | None = None, spans: int = 4,
                 points: int = 400, terminal: str = "care", speed_kmh: float | None = None,
                 rtol: float = 1e-7, atol_rel: float = 1e-9, mean_window: float = 1.0):
        super().__init__(q_force, q_head, r, mean_window)
        if terminal not in ("care", "zero"):
            raise ValueError(f"lqr-tv: terminal must be 'care' or 'zero', got {terminal!r}")
        if int(spans) < 2 or int(points) < 8:
            raise ValueError("lqr-tv: spans >= 2 and points >= 8 needed")
        self.spans, self.points, self.terminal = int(spans), int(points), terminal
        self.speed_kmh = None if speed_kmh is None else float(speed_kmh)
        self.rtol, self.atol_rel = float(rtol), float(atol_rel)

    def design(self, model: dict):
        from scipy.interpolate import CubicSpline

        super().design(model)  # the infinite-horizon gains: S_inf, and the fallback
        lp = self.lp
        span, xt, kt = catenary_table(model)
        v = self.speed_kmh / 3.6 if self.speed_kmh else reference_speed(model)
        # g(k(x)) - g(k_mean) as a periodic cubic spline through the table: C2, so the ODE solver
        # is not stopped at every kink of a piecewise-linear k(x); evaluated by hand (Horner on
        # the spline's pieces), the right-hand side runs thousands of times
        g_tab = lp.g(np.r_[kt, kt[0]])
        g0 = float(lp.g(lp.k_mean))
        spline = CubicSpline(np.r_[xt, span], g_tab - g0, bc_type="periodic")
        brk, coef = spline.x, spline.c
        A0, dA, cf0, dcf = lp.A, lp.dA_dg(), lp.output_row("contact_force")[0], lp.dCf_dg()
        ih = lp.si(lp.head_state)
        qf, qh = self.q_force, self.q_head
        last = [None, None, None]

        def parts(x):
            if last[0] != x:
                s_ = x % span
                i = min(max(int(np.searchsorted(brk, s_, side="right")) - 1, 0), len(brk) - 2)
                h = s_ - brk[i]
                dg = ((coef[0, i] * h + coef[1, i]) * h + coef[2, i]) * h + coef[3, i]
                cf = cf0 + dg * dcf
                Q = qf * np.outer(cf, cf)
                Q[ih, ih] += qh
                last[:] = [x, A0 + dg * dA, Q]
            return last

        def A_of_x(x):
            return parts(x)[1]

        def Q_of_x(x):
            return parts(x)[2]

        S_f = self.S if self.terminal == "care" else np.zeros_like(self.S)
        self.span, self.speed = span, v
        self.xs, self.Ktab, self.sol = riccati_periodic_gains(
            A_of_x, lp.B, Q_of_x, self.R, span=span, speed=v, spans=self.spans, points=self.points,
            S_f=S_f, rtol=self.rtol, atol=self.atol_rel * float(np.max(np.abs(self.S))))
        return self.Ktab

    def gains_at(self, x: float) -> np.ndarray:
        xs = np.r_[self.xs, self.span]
        s = x % self.span
        return np.array([np.interp(s, xs, np.r_[col, col[0]]) for col in self.Ktab.T])

    def reset(self, welcome) -> None:
        self.design(welcome.model)
        self.read = StateReader(self.lp, welcome, self.mean_window)
        self._ix = welcome.measurement_index("x")
        self._lo, self._hi, self._u0, self._rest = control_channel(welcome)
        # the table closed periodically, for a fast per-step lookup
        self._tab = np.vstack([self.Ktab, self.Ktab[:1]])
        self._dx = self.span / self.points

    def __call__(self, k: int, y) -> list[float]:
        s = (y[self._ix] % self.span) / self._dx
        i = min(int(s), self.points - 1)
        f = s - i
        gain = (1.0 - f) * self._tab[i] + f * self._tab[i + 1]
        u = self._u0 - float(gain @ self.state(y))
        return [min(self._hi, max(self._lo, u)), *self._rest]
