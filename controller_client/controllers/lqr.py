"""Infinite-horizon LQ at the frame on the WELCOME linear model (mean catenary stiffness).

    J = integral of  q_force (F_c - F0)^2 + q_head z_head^2 + r u^2  dt,   F_c - F0 = C_f x
    Q = q_force C_f' C_f + q_head e_head e_head',  R = r
    K = control.lqr(A, B, Q, R, method='scipy'),   u = sat(-K (x - x_ref))

x is read from the measurements of the same names as the model's states (z_frame, z_head,
roll, vz_frame, ...), less the operating point (design.StateReader): the positions' mean
over the last span with the control's own static effect taken out, started at the
plant's operating point (linear_model.operating_point.state, the mean static equilibrium
along the wire; design/mean_tracker.py says why a running mean is needed on top of it), so
that the law leaves the mean contact force where the passive pantograph has it; x_ref = 0.
mean_window (1 span; 0: the plant's operating point held) is that mean's length. No other
memory: a live swap is bumpless up to the gain change once the history (run.swap_history)
has run through the mean.

Defaults q_force 1 /N^2, q_head 0; r (the effort weight) from the actuator's range: the
smallest r >= R_FLOOR = 0.1 /N^2 whose predicted control on the line (design/effort.py: the
closed loop, with the actuator's dynamics when WELCOME gives them, under the catenary's
span-periodic disturbance at the reference speed) stays inside 70 % of each side of the
control's range. An ideal actuator's +-2000 N never binds: r = R_FLOOR, chosen on the
trade-off front (scenarios/study/fronts.toml; the ideal actuator's 10 Hz bandwidth is not in
this design, only in its effort prediction: lqr-actuator designs on it). The air spring's -10 N binds: r ~ 3 on the thesis 3-mass model. An
explicit r is used as given. For an actuator whose range is an absolute force (air spring),
u is added to the request at the operating point (design.control_channel).
"""
from __future__ import annotations

import numpy as np

from ..design.effort import Predictor, fit_weight, law_closed_loop
from ..design.model import StateReader, actuator_model, control_channel, linear_plant
from ..design.lq import lqr_gain

R_FLOOR = 0.1  # 1/N^2 against q_force = 1 /N^2: the effort weight when the range does not bind (the front's
# rule, docs/control-study.md: its knee at 200/250/300 km/h on the 2-mass model through the 10 Hz bandwidth
# is r = 0.1 / 0.1 / 0.3, the median 0.1; at 0.03 the design, blind to the bandwidth, nears instability)


class LQR:
    def __init__(self, q_force: float = 1.0, q_head: float = 0.0, r: float | None = None, mean_window: float = 1.0):
        self.q_force, self.q_head = float(q_force), float(q_head)
        self.r_given = None if r is None else float(r)
        self.r = self.r_given
        self.mean_window = float(mean_window)
        if not (self.q_force >= 0 and self.q_head >= 0 and (self.r is None or self.r > 0)):
            raise ValueError("lqr: q_force, q_head >= 0 and r > 0 needed")
        if not self.mean_window >= 0:
            raise ValueError(f"lqr: mean_window must be >= 0 spans, got {mean_window!r}")

    def weights(self, lp, r: float | None = None):
        cf = lp.output_row("contact_force")[0]
        Q = self.q_force * np.outer(cf, cf)
        ih = lp.si(lp.head_state)
        Q[ih, ih] += self.q_head
        return Q, np.array([[self.r if r is None else r]])

    def effort_weight(self, lp, model: dict) -> float:
        """r: as given, else the smallest r >= R_FLOOR whose control fits the range (design/effort.py)."""
        if self.r_given is not None:
            return self.r_given
        act = actuator_model(model)
        if act.lo is None or act.hi is None:
            return R_FLOOR
        pred = Predictor(lp, model)

        def extremes(r: float):
            K = lqr_gain(lp.A, lp.B, *self.weights(lp, r))[0]
            return pred.extremes(*law_closed_loop(lp, act, K))

        return fit_weight(extremes, R_FLOOR, act.lo, act.hi)

    def design(self, model: dict):
        lp = linear_plant(model)
        self.r = self.effort_weight(lp, model)
        Q, R = self.weights(lp)
        self.lp, self.Q, self.R = lp, Q, R
        self.K, self.S, self.E = lqr_gain(lp.A, lp.B, Q, R)
        return self.K

    def reset(self, welcome) -> None:
        self.design(welcome.model)
        self.read = StateReader(self.lp, welcome, self.mean_window)
        self._k = self.K[0].copy()
        self._lo, self._hi, self._u0, self._rest = control_channel(welcome)

    def warm_start(self, k: int, history) -> None:
        """No memory but the operating point's running mean (design.StateReader): the rows before
        step k go through it, as if this controller had read them."""
        for row in (r for r in history if r[0] < k):
            self.read.prime(list(row)[1:])

    def state(self, y) -> np.ndarray:
        return self.read(y)

    def __call__(self, k: int, y) -> list[float]:
        u = self._u0 - float(self._k @ self.state(y))
        return [min(self._hi, max(self._lo, u)), *self._rest]
