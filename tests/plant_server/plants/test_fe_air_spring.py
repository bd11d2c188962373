"""The air-spring actuator on the FE plant (plants/fe_actuator.py): the delivered force against
scipy's response of the analytic G(s) in the linear region, against the lumped plant's actuator
states for the same request history (the same model, two code paths: bit for bit), the frame
getting exactly that force, each pantograph of a grouped plant its own air spring, and
lqr-actuator designing from the FE plant's model and running on it."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from plant_server.plants.base import plant_problems
from plant_server.plants.fe import make_fe_plant
from plant_server.plants.lumped import make_plant

FE = dict(model="thesis-2mass", catenary="fe:SYT 15/15", catenary_params={"spans": 4}, speed_kmh=250.0,
          preload=60.0)
ACT = ("control_force", "actuator_force", "actuator_request", "actuator_saturated", "actuator_rate_limited")
# a request history through every regime: linear, rate-limited, at the range's top, below its bottom
HISTORY = [20.0] * 150 + [95.0] * 350 + [130.0] * 200 + [-40.0] * 300 + [5.0] * 200


@pytest.fixture(autouse=True)
def _private_cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("PANTOCOSIM_CACHE", str(tmp_path_factory.getbasetemp() / "fe_cache"))


def columns(plant, requests, names=ACT, group=None) -> np.ndarray:
    """The named measurements at t_1 .. t_n under `requests` (one row per step)."""
    all_names = [m for m, _ in plant.measurements]
    idx = [all_names.index(n if group is None else f"{group}.{n}") for n in names]
    plant.reset()
    rows = []
    for r in requests:
        y = plant.step(r if isinstance(r, (list, tuple)) else [r])
        rows.append([y[i] for i in idx])
    return np.array(rows)


def test_the_fe_plant_takes_the_air_spring_with_the_lumped_plants_channels():
    fe = make_fe_plant(**FE, actuator="air-spring")
    lumped = make_plant(model="thesis-2mass", catenary="SYT 15/15", speed_kmh=250.0, preload=60.0,
                        actuator="air-spring")
    assert plant_problems(fe) == []
    assert fe.controls == lumped.controls == (("force", "N", -10.0, 100.0),)  # 50..160 N less the 60 N preload
    assert [m for m in fe.measurements] == [m for m in lumped.measurements] + [("uplift_support", "m")]
    d = fe.describe()
    assert d["actuator"] == lumped.describe()["actuator"]
    assert d["linear_with_actuator"]["states"][-3:] == ["act_valve", "act_force", "act_force_rate"]
    assert d["linear_with_actuator"]["inputs"] == ["force"] and d["linear"]["inputs"] == ["actuator_force"]


@pytest.mark.parametrize("amplitude", [20.0, -8.0])
def test_a_step_request_is_delivered_as_scipys_step_response_of_g(amplitude):
    # below rate / p (26.5 N) and inside -10..100 N: the linear transfer function exactly
    plant = make_fe_plant(**FE, actuator="air-spring")
    n = 1200
    rows = columns(plant, [amplitude] * n)
    act = plant.describe()["actuator"]
    _, y = signal.step((act["num"], act["den"]), T=plant.dt * np.arange(n + 1))
    assert np.max(np.abs(rows[:, 0] - amplitude * y[1:])) < 1e-6 * abs(amplitude)
    assert np.array_equal(rows[:, 0], rows[:, 1])  # control_force is the delivered force
    assert not rows[:, 3].any() and not rows[:, 4].any()
    assert rows[-1, 0] == pytest.approx(amplitude, rel=2e-3)


def test_a_sine_request_is_delivered_as_scipys_zoh_response_of_g():
    plant = make_fe_plant(**FE, actuator="air-spring", substeps=2)
    n = 1500
    t = plant.dt * np.arange(n)
    req = 40.0 - 40.0 * np.cos(2 * math.pi * 1.28 * t)  # 0..80 N: |r - v| < rate / p all along
    rows = columns(plant, list(req))
    act = plant.describe()["actuator"]
    _, y, _ = signal.lsim((act["num"], act["den"]), np.r_[req, req[-1]], np.r_[t, n * plant.dt], interp=False)
    assert np.max(np.abs(rows[:, 0] - y[1:])) < 1e-5
    assert not rows[:, 3].any() and not rows[:, 4].any()
    # and it lags: the phase at 1.28 Hz is the model's ~0.6 rad, not zero
    assert act["phase_lag_rad_at_1_28_hz"] == pytest.approx(0.6, abs=0.05)


@pytest.mark.parametrize("substeps", [1, 3])
def test_the_delivered_force_is_the_lumped_plants_bit_for_bit_in_every_regime(substeps):
    fe = make_fe_plant(**FE, actuator="air-spring", substeps=substeps, actuator_params={"valve_hz": 2.5})
    lumped = make_plant(model="thesis-2mass", catenary="SYT 15/15", speed_kmh=250.0, preload=60.0,
                        actuator="air-spring", substeps=substeps, actuator_params={"valve_hz": 2.5})
    a, b = columns(fe, HISTORY), columns(lumped, HISTORY)
    np.testing.assert_array_equal(a, b)
    ia = lumped.chain.n_plant_states
    assert fe.actuator.state == lumped.state[ia:]  # the states themselves, after the history
    assert a[:, 4].any() and a[:, 3].any()  # the history did reach the rate limit and the range
    assert a[:, 0].max() <= 100.0 and a[:, 0].min() >= -10.0


def test_the_frame_gets_the_delivered_force():
    """An ideal frame force with no bandwidth, fed the air run's delivered force, gives the very
    same mechanics: the air spring's force enters the Newmark step as control_force says."""
    air = make_fe_plant(**FE, actuator="air-spring")
    mech = ("contact_force", "z_frame", "vz_frame", "az_frame", "z_head", "az_head", "stop_force")
    a = columns(air, HISTORY, ("control_force",) + mech)
    ideal = make_fe_plant(**FE, actuator="frame", actuator_params={"bandwidth_hz": math.inf})
    b = columns(ideal, list(a[:, 0]), ("control_force",) + mech)
    np.testing.assert_array_equal(a, b)
    assert np.ptp(a[:, 1]) > 5.0  # the force moved the contact force


def test_each_pantograph_of_a_group_has_its_own_air_spring():
    plant = make_fe_plant(**FE, x0=120.0, actuator="air-spring",
                          pantographs=[{"name": "lead"},
                                       {"name": "trail", "position": 100.0, "actuator_params": {"rate": 200.0}}])
    assert plant.controls == (("lead.force", "N", -10.0, 100.0), ("trail.force", "N", -10.0, 100.0))
    assert [g.model["actuator"]["rate"] for g in plant.groups] == [500.0, 200.0]
    lead_u = HISTORY
    trail_u = [-r / 2.0 for r in HISTORY]
    both = list(zip(lead_u, trail_u))
    got = {g: columns(plant, both, group=g) for g in ("lead", "trail")}
    for g, u, params in (("lead", lead_u, None), ("trail", trail_u, {"rate": 200.0})):
        alone = make_plant(model="thesis-2mass", catenary="SYT 15/15", speed_kmh=250.0, preload=60.0,
                           actuator="air-spring", actuator_params=params)
        np.testing.assert_array_equal(got[g], columns(alone, u))
    assert not np.array_equal(got["lead"][:, 0], got["trail"][:, 0])


def test_lqr_actuator_designs_from_the_fe_air_spring_model_and_runs_on_it():
    from controller_client.controllers import make_controller
    from protocol.messages import ControlSignal, Signal, Welcome

    plant = make_fe_plant(**FE, actuator="air-spring")
    model = plant.describe()
    w = Welcome("s", plant.dt, plant.t0, 600, tuple(Signal(*m) for m in plant.measurements),
                tuple(ControlSignal(*c) for c in plant.controls), model, "h", True)
    ctl = make_controller("lqr-actuator")
    ctl.reset(w)
    names = [m for m, _ in plant.measurements]
    y = plant.reset()
    requests, delivered = [], []
    for k in range(600):
        u = ctl(k, y)
        assert len(u) == 1 and math.isfinite(float(u[0]))
        y = plant.step([float(u[0])])
        requests.append(float(u[0]))
        delivered.append(y[names.index("actuator_force")])
    assert max(abs(r) for r in requests) > 0.1  # it does control
    assert all(-10.0 <= f <= 100.0 for f in delivered)
