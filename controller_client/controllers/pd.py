"""PD at the frame: damp the frame's velocity and push back on the head's displacement.

    u = -(kp * (z_head - z_ref) + kd * vz_frame), saturated to the plant's limits.

Not a thesis controller, just the simplest feedback that visibly changes the contact
force (it adds damping to the frame mode and stiffens the head against the wire's
unevenness). The reference z_ref is the head's running mean (first-order, time constant
mean_tau = 1 s; 0: the first position, held), starting at the first position so it starts
bumpless: the PD pushes back on the head's oscillation, not on its mean height, which the
aerodynamic uplift raises with speed (fighting that lowers the mean force and, through the
air spring, spends its 10 N of relief: saturated 54-94 % of the time on the 3-mass model
with the first position held, 0-13 % with the running mean).

Taking over a running plant (a live swap, --takeover) the running mean starts from ACTIVATE's
history (warm_start), where it would be had this PD run all along: started at the head's
position instead, it pushes the head back to wherever the head was at the swap, for seconds
(docs/swap-and-replay.md#bumpless-takeover).

Default gains kp 2000 N/m, kd 100 N s/m, scaled down (both by one factor) when their predicted
control on the line would leave 70 % of the actuator's range (design/effort.py: the air
spring's -10 N binds, an ideal +-2000 N does not); without a linear model in WELCOME they are
used as they are. Explicit kp / kd are used as given.
"""
from __future__ import annotations

import numpy as np

from ..design.effort import Predictor, fit_scale, law_closed_loop
from ..design.model import DesignError, actuator_model, linear_plant

DEFAULT_KP, DEFAULT_KD = 2000.0, 100.0


class PD:
    def __init__(self, kp: float | None = None, kd: float | None = None, head: str = "z_head",
                 frame: str = "vz_frame", mean_tau: float = 1.0):
        self.fit = kp is None and kd is None  # the default gains fit themselves to the range
        self.kp0 = DEFAULT_KP if kp is None else float(kp)
        self.kd0 = DEFAULT_KD if kd is None else float(kd)
        self.kp, self.kd, self.scale = self.kp0, self.kd0, 1.0
        self.head, self.frame = head, frame
        self.mean_tau = float(mean_tau)

    def range_scale(self, model: dict) -> float:
        """The factor on the default gains that keeps the predicted control inside the range."""
        try:
            lp = linear_plant(model)
            K = np.zeros((1, lp.n))
            K[0, lp.si(self.head)], K[0, lp.si(self.frame)] = self.kp0, self.kd0
        except DesignError:
            return 1.0
        act = actuator_model(model)
        if act.lo is None or act.hi is None:
            return 1.0
        pred = Predictor(lp, model)
        return fit_scale(lambda s: pred.extremes(*law_closed_loop(lp, act, s * K)), act.lo, act.hi)

    def reset(self, welcome) -> None:
        self._i_head = welcome.measurement_index(self.head)
        self._i_frame = welcome.measurement_index(self.frame)
        if self.fit:
            self.scale = self.range_scale(welcome.model or {})
            self.kp, self.kd = self.scale * self.kp0, self.scale * self.kd0
        c = welcome.controls[0]
        self._lo, self._hi = c.lo, c.hi
        self._rest = [0.0] * (len(welcome.controls) - 1)
        self._ref = None
        self._a = 0.0 if self.mean_tau <= 0 else welcome.dt / (self.mean_tau + welcome.dt)

    @property
    def reference(self) -> float | None:
        """z_ref: the head's running mean so far (None before the first step or warm start)."""
        return self._ref

    @property
    def smoothing(self) -> float:
        """The running mean's weight of each new position: dt / (mean_tau + dt) (0: held)."""
        return self._a

    def warm_start(self, k: int, history) -> None:
        """Take over bumpless (a live swap, --takeover): the running mean as if this controller had
        been running. The mean of the rows stands in for the head's mean before them, then the
        rows run through the filter; without rows it starts at the first position, as at step 0.
        The mean needs about a span of rows to be right (the head rises and falls with the
        stiffness over every span): ACTIVATE carries run.swap_history rows (default 2 s)."""
        zs = [r[1 + self._i_head] for r in history if r[0] < k]
        if not zs:
            return
        ref = sum(zs) / len(zs)
        for z in zs:
            ref += self._a * (z - ref)
        self._ref = ref

    def __call__(self, k: int, y) -> list[float]:
        z = y[self._i_head]
        if self._ref is None:
            self._ref = z
        self._ref += self._a * (z - self._ref)  # the head's running mean (0: the first position)
        u = -(self.kp * (z - self._ref) + self.kd * y[self._i_frame])
        return [min(self._hi, max(self._lo, u)), *self._rest]
