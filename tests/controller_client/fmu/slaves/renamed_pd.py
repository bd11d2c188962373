"""Test FMU: the PD again, under names the plant does not use (inputs head_position and
frame_velocity, output u), to be matched by an explicit mapping; it fails its step at
time fail_at (s) when fail_at > 0."""
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class RenamedPD(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.kp, self.kd, self.fail_at = 2000.0, 100.0, 0.0
        self.head_position = self.frame_velocity = self.u = 0.0
        self._ref = None
        for name in ("kp", "kd", "fail_at"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.tunable))
        self.register_variable(Real("head_position", causality=Fmi2Causality.input))
        self.register_variable(Real("frame_velocity", causality=Fmi2Causality.input))
        self.register_variable(Real("u", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        if 0.0 < self.fail_at <= current_time:
            return False
        z = self.head_position
        if self._ref is None:
            self._ref = z
        self.u = min(2000.0, max(-2000.0, -(self.kp * (z - self._ref) + self.kd * self.frame_velocity)))
        return True
