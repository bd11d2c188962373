"""pantocosim serves any plant: a mass-spring-damper and a PD controller, two processes.

    python examples/mass_spring.py plant        # terminal 1: prints its endpoint
    python examples/mass_spring.py controller tcp://127.0.0.1:PORT   # terminal 2
"""
import sys


class MassSpring:
    """m x'' + c x' + k x = u, exact for u held over a step (semi-analytic via RK4 substeps)."""

    dt = 0.001
    measurements = (("x", "m"), ("v", "m/s"))
    controls = (("force", "N", -50.0, 50.0),)

    def __init__(self, m=1.0, k=400.0, c=0.4, x0=0.05):
        self.m, self.k, self.c, self.x0 = m, k, c, x0

    def _acc(self, x, v, u):
        return (u - self.k * x - self.c * v) / self.m

    def reset(self):
        self.x, self.v = self.x0, 0.0
        return [self.x, self.v]

    def step(self, u):
        h, x, v, f = self.dt, self.x, self.v, u[0]
        a1 = self._acc(x, v, f)
        a2 = self._acc(x + h / 2 * v, v + h / 2 * a1, f)
        a3 = self._acc(x + h / 2 * (v + h / 2 * a1), v + h / 2 * a2, f)
        a4 = self._acc(x + h * (v + h / 2 * a2), v + h * a3, f)
        self.x = x + h * (v + h / 6 * (a1 + a2 + a3))
        self.v = v + h / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
        return [self.x, self.v]

    def describe(self):
        return {"model": "mass-spring-damper", "m": self.m, "k": self.k, "c": self.c}


class PDController:
    def __init__(self, kp=200.0, kd=20.0):
        self.kp, self.kd = kp, kd

    def reset(self, welcome):
        self.ix, self.iv = welcome.measurement_index("x"), welcome.measurement_index("v")

    def __call__(self, k, y):
        return [-self.kp * y[self.ix] - self.kd * y[self.iv]]


if __name__ == "__main__":
    if sys.argv[1] == "plant":
        from plant_server.api import serve_plant
        summary = serve_plant(MassSpring(), n_steps=3000, endpoint="tcp://127.0.0.1:0",
                              out_dir="results/mass_spring", on_listening=lambda a: print(a, flush=True))
        print(f"{summary['steps']} steps, {summary['steps_per_s']:.0f} steps/s")
    else:
        from controller_client.client import run_controller
        result = run_controller(PDController(), sys.argv[2], name="pd-example")
        print(f"answered {result.steps_answered} steps")
