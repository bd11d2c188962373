"""The ideal actuators' declared bandwidth (models/bandwidth.py) against its analytic transfer
function: the exact ZOH step at the samples (scipy.signal.lsim on the continuous TF with the
request held), the force the mechanics gets (the mean over each step, from a fine integration),
|H| at the analysis filter's 20 Hz from the formula; and in the plant: control_force is the
filter's output, describe() carries num/den, and bad parameters are clear errors."""

import math

import numpy as np
import pytest
from scipy import signal

from plant_server.models.bandwidth import BANDWIDTH_DEFAULTS, make_bandwidth
from plant_server.plants.lumped import make_plant

DT = 1e-3


def held_request(n):
    rng = np.random.default_rng(3)
    k = np.arange(n)
    return 80.0 * np.sin(2 * math.pi * 3.0 * k * DT) + 40.0 * rng.standard_normal(n)


@pytest.mark.parametrize("params", [{}, {"bandwidth_order": 1, "bandwidth_hz": 5.0},
                                    {"bandwidth_hz": 25.0, "bandwidth_zeta": 0.3}])
def test_samples_and_step_means_equal_the_continuous_filter(params):
    bw = make_bandwidth(params, DT)
    num, den = bw.tf()
    r = held_request(400)
    means = np.array([bw.step(v) for v in r])
    fine = 50  # the held request on a fine grid: the continuous filter's truth
    t = np.arange(r.size * fine + 1) * (DT / fine)
    u = np.append(np.repeat(r, fine), r[-1])
    _, y, _ = signal.lsim((num, den), u, t, interp=False)  # the request held, as the plant holds it
    at_samples = y[::fine][1:]  # y(t_k+1)
    bw2 = make_bandwidth(params, DT)
    states = []
    for v in r:
        bw2.step(v)
        states.append(float(bw2.C @ bw2.x))
    np.testing.assert_allclose(states, at_samples, atol=1e-6 * np.max(np.abs(y)))
    seg = y[:-1].reshape(r.size, fine)
    trap = (seg.sum(axis=1) - 0.5 * seg[:, 0] + 0.5 * y[fine::fine]) / fine  # trapezoid over each step
    np.testing.assert_allclose(means, trap, atol=2e-3 * np.max(np.abs(y)))


def test_default_is_a_10_hz_butterworth():
    bw = make_bandwidth(None, DT)
    assert (bw.hz, bw.order) == (10.0, 2) and bw.zeta == pytest.approx(1 / math.sqrt(2))
    for f in (1.28, 6.4, 10.0, 20.0, 100.0):  # |H| = 1 / sqrt(1 + (f/fb)^4)
        assert abs(bw.response(f)) == pytest.approx(1 / math.sqrt(1 + (f / 10.0) ** 4), rel=1e-9)
    assert bw.describe()["gain_at_20_hz"] == pytest.approx(0.2425, abs=1e-4)
    assert set(BANDWIDTH_DEFAULTS) == {"bandwidth_hz", "bandwidth_order", "bandwidth_zeta"}


@pytest.mark.parametrize("actuator", ["frame", "head"])
def test_the_plant_applies_it(actuator):
    plant = make_plant(model="thesis-2mass", catenary="SYT 15/15", speed_kmh=250.0, actuator=actuator)
    d = plant.describe()
    assert d["actuator"]["den"] == pytest.approx([1.0, 2 * math.pi * 10 * math.sqrt(2), (2 * math.pi * 10) ** 2])
    assert d["linear_with_actuator"]["states"][-2:] == ["bw_force", "bw_force_rate"]
    bw = make_bandwidth(None, plant.dt)
    i = [m[0] for m in plant.measurements].index("control_force")
    plant.reset()
    for k in range(50):
        assert plant.step([150.0])[i] == pytest.approx(bw.step(150.0), rel=1e-12, abs=1e-12)
    off = make_plant(model="thesis-2mass", catenary="SYT 15/15", speed_kmh=250.0, actuator=actuator,
                     actuator_params={"bandwidth_hz": math.inf})
    off.reset()
    assert off.step([150.0])[i] == 150.0 and off.describe()["actuator"]["den"] == [1.0]


@pytest.mark.parametrize("params, words", [({"bandwidth_hz": -1.0}, "bandwidth_hz"),
                                           ({"bandwidth_order": 3}, "bandwidth_order"),
                                           ({"valve_hz": 3.0}, "bandwidth_hz")])
def test_bad_parameters_say_what_is_allowed(params, words):
    with pytest.raises(ValueError, match=words):
        make_plant(model="thesis-2mass", catenary="SYT 15/15", speed_kmh=250.0, actuator="frame",
                   actuator_params=params)
