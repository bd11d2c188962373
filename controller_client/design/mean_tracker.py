"""Where the pantograph runs on average, tracked from the measurements: the operating point the
full-state laws take their deviations from (design.StateReader).

The plant states its operating point (linear_model.operating_point.state: the mean static
equilibrium along the wire). Running, the mean sits elsewhere by what statics leaves out: on
the FE catenary the waves lift the wire under a moving head (the passive mean of z_head on
fe:SYT 15/15 is 6 / 11 / 23 mm above the static mean at 200 / 250 / 300 km/h), on the lumped
plant the dynamics shift it by 0.5 mm. A law u = -K (x - x_op) about the static point then
still adds -K times that shift: -5 % / -7 % / -11 % of the mean contact force on the FE
plant. The tracker estimates the passive mean instead, as

    x_op = mean over the last span of  q - G0 f,

q the measured positions, f the force the actuator delivered (measurement control_force), G0
= -(A^-1 B) the linear model's static compliance to it: q - G0 f is where the positions would
be without the control, so the law does not fight its own estimate (a plain low-pass of q
does: its time constant grows by the loop's position gain, measured -4 % on the FE plant at
250 km/h with 0.5 s). To first order q - G0 f averages to the passive mean whatever the law
does, so the estimate converges to it and the law's own mean to 0: the mean force stays where
the passive pantograph has it (G0's error changes only how fast). The mean over exactly one
span has a zero at every harmonic of the span passing (at the reference speed), so the
span-periodic motion the law acts on passes untouched (a rolling head's roll, whose period
the alternating stagger makes two spans, averages to 0 either way; a window of two spans
brought the FE runs' mean force only a third as close in their short evaluation window:
-1.4 % against -0.1 % at 250 km/h). Until a span of samples has come in,
the plant's operating point fills the window (a run starts about the static mean); without
control_force, a span or a reference speed in WELCOME, or with window 0, the plant's point is
kept as it is.
"""
from __future__ import annotations

import numpy as np

__all__ = ["MeanTracker", "window_samples"]


def window_samples(model: dict, dt: float, spans: float) -> int:
    """Samples in `spans` spans at the reference speed (0: WELCOME cannot tell, or spans 0)."""
    cat, speed = model.get("catenary", {}) or {}, model.get("speed", {}) or {}
    span, v_kmh = cat.get("span"), speed.get("v_kmh")
    if not spans > 0 or not span or not v_kmh or not dt > 0:
        return 0
    return max(1, int(round(spans * float(span) / (float(v_kmh) / 3.6 * dt))))


class MeanTracker:
    """The running mean over n samples of q - G0 f, started at the plant's operating point."""

    def __init__(self, A: np.ndarray, B: np.ndarray, origin: np.ndarray, n: int):
        nq = origin.size
        try:
            self.g0 = -np.linalg.solve(A, B[:, 0])[:nq]
        except np.linalg.LinAlgError:
            self.g0 = np.zeros(nq)  # no static compliance: the positions as they are
        self.n, self.i = int(n), 0
        self.window = np.tile(origin, (self.n, 1))
        self.total = origin * self.n

    def push(self, q: np.ndarray, f: float) -> np.ndarray:
        """Take one sample; the mean over the window now."""
        v = q - self.g0 * f
        self.total += v - self.window[self.i]
        self.window[self.i] = v
        self.i += 1
        if self.i == self.n:  # once a window: the sum afresh, no rounding drift over a long run
            self.i = 0
            self.total = self.window.sum(axis=0)
        return self.total / self.n
