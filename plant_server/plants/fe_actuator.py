"""One pantograph's actuator on an FE plant: the force it delivers to its body at each Newmark
substep, and the measurements that say so (plants/fe.py, plants/fe_group.py share it).

- 'none': no force; 'frame' / 'head': the ideal force, clipped to +-CONTROL_LIMIT, through the
  declared bandwidth (models/bandwidth.py): the filter's mean output over the exchange step,
  the same force at every substep (what the FE plant always did, bit for bit);
- 'air-spring' (models/actuator.py): the control is the REQUESTED force deviation, clipped to
  the air spring's range; the valve and bellows states are integrated beside the catenary,
  one classical RK4 step per Newmark substep h with the request held (AirSpring.advance: the
  lumped plant's own RK4 substep on these states, so at the same h both plants deliver the
  same force, bit for bit). RK4 rather than the exact discretisation of the linear part: the
  rate limit and the clip are part of the model and switch within a step, where an exact
  linear step would be wrong, and one integrator keeps one set of numbers for both plants; its
  error at h = 1 ms is (|pole| h)^5 / 120 ~ 5e-9 of the state per step (bellows 9 Hz: 56.5
  rad/s), far below anything measured. The Newmark average-acceleration step enforces
  equilibrium at the substep's end, so the frame gets the delivered force clip(act_force) at
  that instant, and the measurement `control_force` is that force at t_k+1, as on the lumped
  plant; after it actuator_force, actuator_request, actuator_saturated, actuator_rate_limited
  as the lumped plant gives them (plants/lumped.py).
"""
from __future__ import annotations

from typing import Sequence

from plant_server.models.pantograph.chain import Chain
from plant_server.plants.base import CONTROL_LIMIT, control_force

__all__ = ["FEActuator"]


class FEActuator:
    """The actuator of `chain` (its bandwidth for the ideal ones), stepped at Newmark substep h."""

    def __init__(self, chain: Chain, bandwidth, h: float):
        self.air, self.h, self._out = chain.air, float(h), chain.act_body >= 0
        self.bandwidth = bandwidth if self._out and chain.air is None else None
        lim = 0.0 if chain.act_body < 0 else CONTROL_LIMIT
        self.lo, self.hi = (self.air.lo, self.air.hi) if self.air is not None else (-lim, lim)
        self.reset()

    def reset(self) -> None:
        """At rest: no request, the air spring's states at zero deviation."""
        self.sent = self.request = self.force = 0.0
        self.state = [0.0, 0.0, 0.0]
        if self.bandwidth is not None:
            self.bandwidth.reset()

    def begin_step(self, u: Sequence[float]) -> None:
        """Take its control (one value) held over the next exchange step; ValueError: not one
        finite value."""
        self.sent, self.request = control_force(u, self.lo, self.hi)
        if self.air is None:
            self.force = self.bandwidth.step(self.request) if self.bandwidth is not None else self.request

    def substep(self) -> float:
        """The force on the actuated body at the end of the next substep (advances the air spring)."""
        if self.air is not None:
            self.state = self.air.advance(self.state, self.request, self.h)
            self.force = self.air.clip(self.state[1])
        return self.force

    def outputs(self) -> list[float]:
        """control_force and, for the air spring, its four measurements (measurement_names)."""
        air = self.air
        if air is None:
            return [self.force if self._out else 0.0]
        f_act, r = self.state[1], self.sent  # as sent: a request AT a limit counts as saturated
        delivered = air.clip(f_act)
        saturated = (r != 0.0 and not (air.lo < r < air.hi)) or delivered != f_act
        return [delivered, delivered, self.request, 1.0 if saturated else 0.0,
                1.0 if air.rate_limited(self.state[0], self.request) else 0.0]
