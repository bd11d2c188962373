"""Test FMU: the PD with the variable types an exporter's FMU has beside its doubles. Two
inputs no measurement feeds, an Integer `mode` (start 1) and a Boolean `enabled` (start
true): the PD acts only while mode == 1 and enabled, so a run whose trace is the Python PD's
proves both kept their start values. Outputs beside the Real `force`: an Integer
`force_rounded` (the force rounded to whole newtons) and a Boolean `saturated`."""
from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real


class TypedPD(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.kp, self.kd, self.lo, self.hi = 2000.0, 100.0, -2000.0, 2000.0
        self.z_head = self.vz_frame = self.force = 0.0
        self.mode, self.enabled = 1, True
        self.force_rounded, self.saturated = 0, False
        self._ref = None
        for name in ("kp", "kd", "lo", "hi"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.tunable))
        self.register_variable(Real("z_head", causality=Fmi2Causality.input))
        self.register_variable(Real("vz_frame", causality=Fmi2Causality.input))
        self.register_variable(Integer("mode", causality=Fmi2Causality.input))
        self.register_variable(Boolean("enabled", causality=Fmi2Causality.input))
        self.register_variable(Real("force", causality=Fmi2Causality.output))
        self.register_variable(Integer("force_rounded", causality=Fmi2Causality.output))
        self.register_variable(Boolean("saturated", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        z = self.z_head
        if self._ref is None:
            self._ref = z
        u = -(self.kp * (z - self._ref) + self.kd * self.vz_frame)
        if self.mode != 1 or not self.enabled:
            u = 0.0
        self.force = min(self.hi, max(self.lo, u))
        self.force_rounded = int(round(self.force))
        self.saturated = self.force in (self.lo, self.hi)
        return True
