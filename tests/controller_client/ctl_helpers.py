"""In-process runs for controller tests: a plant_server plant, the WELCOME the server would
send for it (plant_server/serving/server.py _welcome_for), and a hand-written lockstep loop.

Only tests import plant_server; the controllers see nothing but the Welcome.
"""
from __future__ import annotations

import math

import functools

import numpy as np

from plant_server.analysis.contact import contact_statistics
from plant_server.plants.lumped import make_plant
from protocol.messages import ControlSignal, Signal, Welcome

# the controllers' laws are checked against the ideal force without the actuator's declared
# bandwidth (bandwidth_hz inf) unless a test asks for it; the study (tests/plant_server/studies)
# runs every default through it
SETUP = dict(model="thesis-2mass", catenary="SYT 15/15", speed_kmh=250.0, bandwidth_hz=math.inf)


def welcome_for(plant, params: dict | None = None, *, model: dict | None = None) -> Welcome:
    """The WELCOME of plant_server/serving/server.py for this plant (model: a replaced description)."""
    return Welcome(
        session="test", dt=plant.dt, t0=plant.t0, n_steps=0,
        measurements=tuple(Signal(n, u) for n, u in plant.measurements),
        controls=tuple(ControlSignal(n, u, lo, hi) for n, u, lo, hi in plant.controls),
        model=plant.describe() if model is None else model, scenario_hash="", active=True,
        params=dict(params or {}))


@functools.lru_cache(maxsize=None)
def _plant(actuator: str, model: str, catenary: str, speed_kmh: float, bandwidth_hz: float = math.inf):
    params = {"bandwidth_hz": bandwidth_hz} if actuator in ("frame", "head") else None
    return make_plant(model=model, catenary=catenary, speed_kmh=speed_kmh, actuator=actuator, actuator_params=params)


def plant(actuator: str = "frame", **kw):
    """A (cached, reset before every run) plant; kw overrides SETUP."""
    s = {**SETUP, **kw}
    return _plant(actuator, s["model"], s["catenary"], float(s["speed_kmh"]), float(s["bandwidth_hz"]))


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


def stats(p, Y, filter_hz: float = 20.0) -> dict:
    """EN 50317 statistics (2 spans skipped at each end); filter_hz 4 keeps the band a force at
    the frame reaches (below the head's mode, 4.8 Hz on the thesis 2-mass model)."""
    names = [n for n, _ in p.measurements]
    t = p.t0 + np.arange(len(Y)) * p.dt
    return contact_statistics(t, Y[:, names.index("x")], Y[:, names.index("contact_force")],
                              span=p.describe()["catenary"]["span"], filter_hz=filter_hz)



def run_with_history(p, ctl, steps: int):
    """ctl (reset already) on p for `steps` steps: the last measurements, the history rows a swap
    hands over ([k, y...] after each step) and the control force of each step."""
    y, hist, us = p.reset(), [], []
    for k in range(steps):
        u = ctl(k, y)
        us.append(u[0])
        y = p.step(u)
        hist.append([k + 1, *y])
    return y, hist, us
