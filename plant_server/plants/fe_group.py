"""Several pantographs on one FE catenary (a train's, issue #27): one Plant whose channels are
grouped per pantograph (plants/groups.py).

    plant = make_fe_plant(model="thesis-2mass", catenary="fe:SYT 15/15", speed_kmh=300.0, x0=200.0,
                          pantographs=[{"name": "lead"}, {"name": "trail", "position": 200.0}])
    plant.measurements  # lead.x, lead.v, lead.contact_force, ..., trail.x, ..., trail.uplift_support
    plant.controls      # lead.force, trail.force
    plant.groups        # ChannelGroup per pantograph, leading first, each with its own model

Pantograph i rides the same wires at x_i(t) = x(t) - position_i (x(t): the run's position, the
leading pantograph's; position_i: metres behind it), with its own set, preload, direction,
actuator (its bandwidth, or its own air spring: plants/fe_actuator.py), stops, aero and
control force; the catenary carries every pantograph's
waves to the others (models/fe/multi_step.py steps them together). One pantograph is stepped
by models/fe/step.py exactly as the single-pantograph plant (plants/fe.py) steps it: the same
numbers, bit for bit, only the names prefixed.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from plant_server.models.catenary import stagger
from plant_server.models.fe.model import FEModel
from plant_server.models.fe.multi_step import MultiStepper
from plant_server.models.fe.step import CoupledStepper
from plant_server.models.pantograph.chain import Chain
from plant_server.models.pantograph.params import PantographParams
from plant_server.plants.base import measurement_names
from plant_server.plants.fe_actuator import FEActuator
from plant_server.plants.fe_pantograph import (INTEGRATOR, describe_catenary, describe_pantograph, mean_static_state,
                                               observe_pantograph, on_catenary, pantograph_forces)
from plant_server.plants.groups import ChannelGroup, qualified

__all__ = ["FEPantograph", "GroupedFEPlant"]


@dataclass(frozen=True)
class FEPantograph:
    """One pantograph of a grouped FE plant: its group name, its distance behind the leading
    pantograph (m), and its own model as built (models/pantograph/build.py)."""

    name: str
    position: float
    params: PantographParams
    chain: Chain
    bandwidth: object | None  # models/bandwidth.py, for the frame/head actuators (the air spring: chain.air)
    direction: str


class GroupedFEPlant:
    """Pantographs `pantographs` (leading first) on the FE catenary `model`, stepped at dt."""

    def __init__(self, *, pantographs: Sequence[FEPantograph], model: FEModel, speed, catenary_name: str, dt: float,
                 substeps: int, t0: float, x0: float, catenary_rules: dict | None = None):
        self.pantographs = tuple(pantographs)
        self.model, self.speed, self.catenary_name = model, speed, catenary_name
        self.catenary_rules = dict(catenary_rules or {})
        self.dt, self.substeps, self.t0, self.x0 = dt, substeps, t0, x0
        self.h = dt / substeps
        chains = [pg.chain for pg in self.pantographs]
        slack = model.p["slack_droppers"]
        if len(chains) == 1:
            self.stepper = CoupledStepper(model, chains[0], self.h, slack)
            self.heads = (self.stepper,)
        else:
            self.stepper = MultiStepper(model, chains, self.h, slack)
            self.heads = tuple(self.stepper.heads)
        self._bws = tuple(pg.bandwidth if pg.chain.act_body >= 0 and pg.chain.air is None else None
                          for pg in self.pantographs)
        self.actuators = tuple(FEActuator(pg.chain, bw, self.h) for pg, bw in zip(self.pantographs, self._bws))
        self._own = [(measurement_names(pg.chain) + (("uplift_support", "m"),), (("force", "N", act.lo, act.hi),))
                     for pg, act in zip(self.pantographs, self.actuators)]
        self.measurements = tuple((qualified(pg.name, m), unit) for pg, (ms, _) in zip(self.pantographs, self._own)
                                  for m, unit in ms)
        self.controls = tuple((qualified(pg.name, c), unit, lo, hi) for pg, (_, cs) in zip(self.pantographs, self._own)
                              for c, unit, lo, hi in cs)
        self._catenary = describe_catenary(model, catenary_name, self.catenary_rules, self.h)
        groups, first = [], 0
        for i, (pg, (ms, _)) in enumerate(zip(self.pantographs, self._own)):
            groups.append(ChannelGroup(pg.name, tuple(range(first, first + len(ms))), (i,), self._model_of(i)))
            first += len(ms)
        self.groups = tuple(groups)
        self.k = 0
        self.reset()

    @property
    def t(self) -> float:
        return self.t0 + self.k * self.dt

    def _model_of(self, i: int) -> dict:
        """What a single-pantograph FE plant of pantograph i describes (a group's model): its
        operating point too is that plant's, the pantograph alone on the catenary."""
        pg, (ms, cs) = self.pantographs[i], self._own[i]
        state = mean_static_state(self.model, pg.chain, self.h)
        return {"model": pg.params.name, "parameters": pg.params.as_dict(), "catenary": self._catenary,
                **describe_pantograph(self, pg.params, pg.chain, self._bws[i], pg.direction, self.x0 - pg.position,
                                      ms, cs, state)}

    def _positions(self, t: float) -> list[float]:
        x = self.speed.position(t)
        return [on_catenary(self.model, x - pg.position) for pg in self.pantographs]

    def _forces(self, t: float, forces) -> list:
        return [pantograph_forces(hd, pg.chain, self.speed, t, f)
                for hd, pg, f in zip(self.heads, self.pantographs, forces)]

    def _staggers(self, xs) -> list[float]:
        span, zigzag = self.model.mesh.span, float(self.model.p["zigzag"])
        return [stagger(x, span, zigzag)[0] for x in xs]

    def reset(self) -> list[float]:
        self.k = 0
        for act in self.actuators:
            act.reset()
        xs = self._positions(self.t0)
        zero = [0.0] * len(self.heads)
        fs, ys = self._forces(self.t0, zero), self._staggers(xs)
        if len(self.heads) == 1:
            self.stepper.static(xs[0], ys[0], fs[0])
        else:
            self.stepper.static(xs, ys, fs)
        return self._observe(self.t0, xs)

    def step(self, u: Sequence[float]) -> list[float]:
        if len(u) != len(self.heads):
            raise ValueError(f"expected {len(self.heads)} control values "
                             f"({', '.join(c[0] for c in self.controls)}), got {len(u)}")
        for ui, act in zip(u, self.actuators):
            act.begin_step((ui,))
        t_k = self.t0 + self.k * self.dt
        xs = []
        for i in range(1, self.substeps + 1):
            t = t_k + i * self.h if i < self.substeps else self.t0 + (self.k + 1) * self.dt
            xs = self._positions(t)
            ys, fs = self._staggers(xs), self._forces(t, [act.substep() for act in self.actuators])
            if len(self.heads) == 1:
                self.stepper.step(xs[0], ys[0], fs[0])
            else:
                self.stepper.step(xs, ys, fs)
        self.k += 1
        return self._observe(self.t0 + self.k * self.dt, xs)

    def _observe(self, t: float, xs) -> list[float]:
        out = []
        for hd, pg, x, act in zip(self.heads, self.pantographs, xs, self.actuators):
            out += observe_pantograph(hd, self.stepper.u, pg.chain, self.model, self.speed, t, x, act.outputs())
        return out

    def support_uplifts(self):
        """Uplift of the contact wire at every support now (0 at the anchored ends), m."""
        j = self.model.support_red
        return np.where(j >= 0, self.stepper.u[np.maximum(j, 0)], 0.0)

    def describe(self) -> dict:
        """The whole plant: the catenary once, each pantograph's model under its group name
        (`pantographs`, leading first, each with its `position`), the run's channels."""
        pantographs = {}
        for i, pg in enumerate(self.pantographs):
            own = {k: v for k, v in self.groups[i].model.items() if k != "catenary"}
            pantographs[pg.name] = {"position": float(pg.position), **own}
        return {"catenary": self._catenary, "speed": self.speed.describe(), "dt": float(self.dt),
                "t0": float(self.t0), "x0": float(self.x0), "substeps": int(self.substeps), "integrator": INTEGRATOR,
                "groups": [pg.name for pg in self.pantographs], "pantographs": pantographs,
                "measurements": [list(m) for m in self.measurements],
                "controls": [list(c) for c in self.controls]}
