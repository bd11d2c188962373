"""A plant with two channel groups, one controller process each: two independent
mass-spring-dampers side by side, `lead` and `trail` (as a train's two pantographs would be).

    python examples/two_mass_springs.py plant      # terminal 1: prints its endpoint
    controller-client examples/mass_spring.py:PDController --endpoint tcp://127.0.0.1:PORT --group lead
    controller-client examples/mass_spring.py:PDController --endpoint tcp://127.0.0.1:PORT --group trail

Each controller sees its own group's channels under their plain names (`x`, `v`, `force`), so
the single-plant controller of examples/mass_spring.py answers either one unchanged.
"""
from mass_spring import MassSpring  # this folder is on sys.path when the script runs (and in the tests)

from plant_server.plants.groups import ChannelGroup, qualified


class TwoMassSprings:
    """`lead` and `trail`: two MassSprings of different stiffness and start, no coupling. The
    channels are GROUP.NAME; `groups` says which belong to whom (plants/groups.py)."""

    dt = MassSpring.dt

    def __init__(self, lead: dict | None = None, trail: dict | None = None):
        self.parts = {"lead": MassSpring(**(lead or {})),
                      "trail": MassSpring(**(trail or {"k": 250.0, "x0": -0.03}))}
        names = list(self.parts)
        self.measurements = tuple((qualified(g, n), u) for g in names for n, u in MassSpring.measurements)
        self.controls = tuple((qualified(g, n), u, lo, hi) for g in names for n, u, lo, hi in MassSpring.controls)
        n_y, n_u = len(MassSpring.measurements), len(MassSpring.controls)
        self.groups = tuple(ChannelGroup(g, tuple(range(i * n_y, (i + 1) * n_y)), tuple(range(i * n_u, (i + 1) * n_u)),
                                         model=self.parts[g].describe()) for i, g in enumerate(names))

    def reset(self):
        return [v for part in self.parts.values() for v in part.reset()]

    def step(self, u):
        y = []
        for g, part in zip(self.groups, self.parts.values()):
            y += part.step([u[j] for j in g.controls])
        return y

    def describe(self):
        return {"model": "two mass-spring-dampers", "groups": {g: p.describe() for g, p in self.parts.items()}}


if __name__ == "__main__":
    from plant_server.api import serve_plant
    summary = serve_plant(TwoMassSprings(), n_steps=3000, endpoint="tcp://127.0.0.1:0", per_group=True,
                          out_dir="results/two_mass_springs", on_listening=lambda a: print(a, flush=True))
    print(f"{summary['steps']} steps, {summary['steps_per_s']:.0f} steps/s")
