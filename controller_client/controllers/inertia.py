"""Classical non-collocated feedback at the frame: inertia compensation of both masses plus
frame-velocity (sky-hook) damping.

    u = g_head m_head az_head + g_frame sum(m_i az_i, bodies below the head) - g_vel vz_frame

g_head, g_frame are the fractions of each inertia the actuator supplies (0 = none, 1 = all:
the pantograph then looks massless to the wire); g_vel [N s/m] damps the actuated body
against the car roof. The accelerations are the plant's az_* measurements, which it
evaluates with the force held over the previous step, so the loop has one sample of delay.
Masses come from the WELCOME linear model (design/model.py derives them from A and B).

Gain sets (thesis: "regular" and "top"); representative values for the thesis 2-mass model:

    regular: g_head 0,   g_frame 0.5,  g_vel 300 N s/m   stable with the one-step delay
    top:     g_head 0.5, g_frame 0.99, g_vel 0           stable in continuous time, unstable
             with the one-step delay: a 13 Hz loop pole at |z| = 1.0026 (trend 2 of the notes);
             in a run the actuator falls into a limit cycle between its +-2000 N limits.

The regular set supplies no head inertia: the frame reaches the head only through the head
suspension, so it can supply the head's inertia force only below the head's own mode (4.8
Hz on the thesis 2-mass model); the head's acceleration is dominated above it by the dropper
passings (7 and 14 per span: 7.5 and 15 Hz at 250 km/h on SYT 15/15), where the frame's force
arrives reversed. With g_head 0.5 the regular set lowered the std by 0.3 / 1.6 / 2.3 % at
200 / 250 / 300 km/h, with 0 by 5.0 / 5.5 / 5.5 %.

A gain set is scaled down (all three gains by one factor) when its predicted control on the
line would leave 70 % of the actuator's range (design/effort.py; the air spring's -10 N binds,
an ideal +-2000 N does not). Explicit g_head / g_frame / g_vel override the chosen set and are
used as given.
"""
from __future__ import annotations

import numpy as np

from ..design.effort import Predictor, fit_scale, law_closed_loop
from ..design.model import actuator_model, control_channel, linear_plant

GAIN_SETS = {
    "regular": {"g_head": 0.0, "g_frame": 0.5, "g_vel": 300.0},
    "top": {"g_head": 0.5, "g_frame": 0.99, "g_vel": 0.0},
}


class Inertia:
    def __init__(self, gains: str = "regular", g_head: float | None = None, g_frame: float | None = None,
                 g_vel: float | None = None):
        if gains not in GAIN_SETS:
            raise ValueError(f"inertia: unknown gain set {gains!r}; allowed: {', '.join(GAIN_SETS)}")
        g = dict(GAIN_SETS[gains])
        for key, value in (("g_head", g_head), ("g_frame", g_frame), ("g_vel", g_vel)):
            if value is not None:
                g[key] = float(value)
        self.gains = gains
        self.fit = g_head is None and g_frame is None and g_vel is None  # a set fits itself to the range
        self.g0 = (g["g_head"], g["g_frame"], g["g_vel"])
        self.g_head, self.g_frame, self.g_vel = self.g0
        self.scale = 1.0

    def feedback(self, lp, gains: tuple[float, float, float] | None = None) -> dict[str, float]:
        """{measurement name: gain} of the linear law u = sum(gain * y[name]) (gains: g_head,
        g_frame, g_vel; default the controller's own)."""
        g_head, g_frame, g_vel = gains or (self.g_head, self.g_frame, self.g_vel)
        head, act = lp.head_state, lp.actuated_state
        bodies = [s for s in lp.states[:lp.nq] if s.startswith("z_") and s != "z_cat"]
        out = {}
        for pos in bodies:
            g = g_head if pos == head else g_frame
            if g:
                out["az_" + pos[2:]] = g * lp.masses[pos]
        out["vz_" + act[2:]] = out.get("vz_" + act[2:], 0.0) - g_vel
        return out

    def continuous_gain(self, lp, gains: tuple[float, float, float] | None = None) -> np.ndarray:
        """K of u = -K x: the law with the acceleration of the force it asks for (no delay),
        u = G (C x + D u)  ->  u = (1 - G D)^-1 G C x."""
        law = self.feedback(lp, gains)
        G = np.array([list(law.values())])
        rows = [lp.output_row(name) for name in law]
        C, D = np.array([c for c, _ in rows]), np.array([[d[0]] for _, d in rows])
        return -np.linalg.solve(np.eye(1) - G @ D, G @ C)

    def range_scale(self, lp, model: dict) -> float:
        """The factor on the set's gains that keeps the predicted control inside the range."""
        act = actuator_model(model)
        if act.lo is None or act.hi is None:
            return 1.0
        pred = Predictor(lp, model)
        return fit_scale(lambda s: pred.extremes(*law_closed_loop(
            lp, act, self.continuous_gain(lp, tuple(s * g for g in self.g0)))), act.lo, act.hi)

    def reset(self, welcome) -> None:
        self.lp = linear_plant(welcome.model)
        if self.fit:
            self.scale = self.range_scale(self.lp, welcome.model)
            self.g_head, self.g_frame, self.g_vel = (self.scale * g for g in self.g0)
        self.law = self.feedback(self.lp)
        self._terms = [(welcome.measurement_index(n), g) for n, g in self.law.items()]
        self._lo, self._hi, self._u0, self._rest = control_channel(welcome)

    def warm_start(self, k: int, history) -> None:
        """Stateless: nothing to preset (the measured accelerations carry the last force)."""

    def __call__(self, k: int, y) -> list[float]:
        u = self._u0 + sum(g * y[i] for i, g in self._terms)
        return [min(self._hi, max(self._lo, u)), *self._rest]
