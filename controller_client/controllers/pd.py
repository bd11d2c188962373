"""PD at the frame: damp the frame's velocity and push back on the head's displacement.

    u = -(kp * (z_head - z_head(0)) + kd * vz_frame), saturated to the plant's limits.

Not a thesis controller, just the simplest feedback that visibly changes the contact
force (it adds damping to the frame mode and stiffens the head against the wire's
unevenness). The reference is the head position at the first step, so it starts bumpless.
"""
from __future__ import annotations


class PD:
    def __init__(self, kp: float = 2000.0, kd: float = 100.0, head: str = "z_head", frame: str = "vz_frame"):
        self.kp, self.kd = float(kp), float(kd)
        self.head, self.frame = head, frame

    def reset(self, welcome) -> None:
        self._i_head = welcome.measurement_index(self.head)
        self._i_frame = welcome.measurement_index(self.frame)
        c = welcome.controls[0]
        self._lo, self._hi = c.lo, c.hi
        self._rest = [0.0] * (len(welcome.controls) - 1)
        self._ref = None

    def __call__(self, k: int, y) -> list[float]:
        z = y[self._i_head]
        if self._ref is None:
            self._ref = z
        u = -(self.kp * (z - self._ref) + self.kd * y[self._i_frame])
        return [min(self._hi, max(self._lo, u)), *self._rest]
