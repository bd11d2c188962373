"""The PD controller of controller_client/controllers/pd.py as an FMI 2.0 co-simulation
FMU (pythonfmu). Build it with

    pythonfmu build -f examples/fmu/pd_fmu.py -d build/

and run it with `controller-client fmu:build/PDController.fmu --endpoint …` (or
`controller.name = "fmu:build/PDController.fmu"` in a scenario). Its inputs carry the plant's
measurement names (z_head, vz_frame), its output the control's name (force), so no mapping
is needed. The arithmetic is the Python PD's, operation for operation: same gains, same trace,
bit for bit (tests/controller_client/test_fmu.py).
"""
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class PDController(Fmi2Slave):
    description = "PD at the frame: u = -(kp (z_head - z_head(0)) + kd vz_frame), saturated"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.kp, self.kd = 2000.0, 100.0
        self.lo, self.hi = -2000.0, 2000.0
        self.z_head = self.vz_frame = self.force = 0.0
        self._ref = None
        for name in ("kp", "kd", "lo", "hi"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.tunable))
        self.register_variable(Real("z_head", causality=Fmi2Causality.input))
        self.register_variable(Real("vz_frame", causality=Fmi2Causality.input))
        self.register_variable(Real("force", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        z = self.z_head
        if self._ref is None:
            self._ref = z
        u = -(self.kp * (z - self._ref) + self.kd * self.vz_frame)
        self.force = min(self.hi, max(self.lo, u))
        return True
