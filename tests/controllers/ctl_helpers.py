"""In-process runs for controller tests: a plant_server plant, the WELCOME the server would
send for it (plant_server/server.py _welcome_for), and a hand-written lockstep loop.

Only tests import plant_server; the controllers see nothing but the Welcome.
"""
from __future__ import annotations

import functools

import numpy as np

from plant_server.analysis import contact_statistics
from plant_server.plant import make_plant
from protocol.messages import ControlSignal, Signal, Welcome

SETUP = dict(model="thesis-2mass", catenary="SYT 15/15", speed_kmh=250.0)


def welcome_for(plant, params: dict | None = None, *, model: dict | None = None) -> Welcome:
    """The WELCOME of plant_server/server.py for this plant (model: a replaced description)."""
    return Welcome(
        session="test", dt=plant.dt, t0=plant.t0, n_steps=0,
        measurements=tuple(Signal(n, u) for n, u in plant.measurements),
        controls=tuple(ControlSignal(n, u, lo, hi) for n, u, lo, hi in plant.controls),
        model=plant.describe() if model is None else model, scenario_hash="", active=True,
        params=dict(params or {}))


@functools.lru_cache(maxsize=None)
def _plant(actuator: str, model: str, catenary: str, speed_kmh: float):
    return make_plant(model=model, catenary=catenary, speed_kmh=speed_kmh, actuator=actuator)


def plant(actuator: str = "frame", **kw):
    """A (cached, reset before every run) plant; kw overrides SETUP."""
    s = {**SETUP, **kw}
    return _plant(actuator, s["model"], s["catenary"], float(s["speed_kmh"]))


def spans_steps(p, spans: float) -> int:
    d = p.describe()
    v = d["speed"]["v_kmh"] / 3.6
    return int(round(spans * d["catenary"]["span"] / v / p.dt))


def run(p, ctl, *, spans: float = 8, welcome: Welcome | None = None, step=None):
    """Lockstep loop: y0 = reset(); u_k = ctl(k, y_k); y_k+1 = step(u_k). Returns (Y, U)."""
    if welcome is None:
        welcome = welcome_for(p)
    ctl.reset(welcome)
    n = spans_steps(p, spans)
    y = p.reset()
    step = step or p.step
    Y, U = [y], []
    for k in range(n):
        u = ctl(k, y)
        U.append(list(u))
        y = step(u)
        Y.append(y)
    return np.array(Y), np.array(U)


def stats(p, Y) -> dict:
    names = [n for n, _ in p.measurements]
    t = p.t0 + np.arange(len(Y)) * p.dt
    return contact_statistics(t, Y[:, names.index("x")], Y[:, names.index("contact_force")],
                              span=p.describe()["catenary"]["span"])


# --- a stand-in air spring (the plant's own is another engineer's work) -------------------------
def air_spring_tf(valve_hz: float = 6.0, bellows_hz: float = 5.0, zeta: float = 0.7):
    """3-pole requested -> delivered force, unit DC gain: a valve pole and a 2nd-order bellows."""
    p1, wn = 2 * np.pi * valve_hz, 2 * np.pi * bellows_hz
    num = [p1 * wn * wn]
    den = list(np.polymul([1.0, p1], [1.0, 2 * zeta * wn, wn * wn]))
    return num, den


class AirSpringPlant:
    """The frame-actuated plant behind an air spring: the request (absolute force, N) is
    saturated to lo..hi and rate limited, filtered by the TF (exact ZOH of its states), and the
    mean delivered force over the step, minus the preload, drives the frame."""

    def __init__(self, base, num=None, den=None, lo: float = 50.0, hi: float = 160.0, rate: float = 2000.0):
        from scipy.signal import tf2ss

        from controller_client.design import zoh

        if num is None:
            num, den = air_spring_tf()
        self.base, self.num, self.den, self.lo, self.hi, self.rate = base, list(num), list(den), lo, hi, rate
        self.dt, self.t0 = base.dt, base.t0
        self.measurements = base.measurements
        self.controls = (("force", "N", lo, hi),)
        self.offset = float(base.describe()["preload"])
        Aa, Ba, Ca, Da = tf2ss(num, den)
        self.Ad, self.Bd = zoh(Aa, Ba, self.dt)
        self.Aa, self.Ba, self.Ca, self.Da = Aa, Ba, Ca, Da
        self.reset()

    def reset(self):
        self.r = self.offset
        self.xa = -np.linalg.solve(self.Aa, self.Ba[:, 0]) * self.offset
        self.delivered = []
        return self.base.reset()

    def step(self, u):
        r = min(self.hi, max(self.lo, float(u[0])))
        d = self.rate * self.dt
        self.r = r = min(self.r + d, max(self.r - d, r))
        xa1 = self.Ad @ self.xa + self.Bd[:, 0] * r
        f = float(self.Ca[0] @ (self.xa + xa1)) / 2 + float(self.Da[0, 0]) * r
        self.xa = xa1
        self.delivered.append(f)
        return self.base.step([f - self.offset])

    def describe(self):
        d = dict(self.base.describe())
        d["actuator"] = {"kind": "air-spring", "num": self.num, "den": self.den, "lo": self.lo,
                         "hi": self.hi, "rate": self.rate}
        d["controls"] = [list(c) for c in self.controls]
        return d
