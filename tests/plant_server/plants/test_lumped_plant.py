"""PantographPlant: the measurement contract, the factory's errors, describe(),
determinism, time and position bookkeeping."""

import math
import struct

import msgpack
import pytest

from plant_server.plants.base import Plant
from plant_server.plants.lumped import make_plant

COMMON = ["x", "v", "contact_force", "in_contact", "k_cat", "wire_height", "stagger"]
TAIL = ["stop_force", "aero_force", "control_force"]


def body(*names):
    return [f"{q}_{b}" for b in names for q in ("z", "vz", "az")]


EXPECTED = {
    "en50318-2mass": COMMON + body("frame", "head") + TAIL,
    "thesis-2mass": COMMON + body("frame", "head") + ["roll", "roll_rate"] + TAIL,
    "thesis-3mass": COMMON + body("frame", "head") + ["roll", "roll_rate", "z_cat", "vz_cat"] + TAIL,
    "dsa380-3mass": COMMON + body("lower", "upper", "head") + TAIL,
}
UNITS = {"x": "m", "v": "m/s", "contact_force": "N", "in_contact": "1", "k_cat": "N/m", "wire_height": "m",
         "stagger": "m", "roll": "rad", "roll_rate": "rad/s", "stop_force": "N", "aero_force": "N",
         "control_force": "N", "z": "m", "vz": "m/s", "az": "m/s^2"}


@pytest.mark.parametrize("model", sorted(EXPECTED))
def test_measurement_names_and_units(model):
    plant = make_plant(model=model, speed_kmh=200.0)
    assert [n for n, _ in plant.measurements] == EXPECTED[model]
    for name, unit in plant.measurements:
        assert unit == UNITS.get(name, UNITS.get(name.split("_")[0])), name
    assert plant.controls == (("force", "N", -2000.0, 2000.0),)
    assert isinstance(plant, Plant)
    y = plant.reset()
    assert len(y) == len(plant.measurements) and all(isinstance(v, float) for v in y)
    assert len(plant.step([0.0])) == len(y)


def test_actuator_none_keeps_the_control_but_ignores_it():
    plant = make_plant(model="en50318-2mass", speed_kmh=200.0, actuator="none")
    assert plant.controls == (("force", "N", 0.0, 0.0),)
    other = make_plant(model="en50318-2mass", speed_kmh=200.0, actuator="none")
    plant.reset(), other.reset()
    for _ in range(100):
        a, b = plant.step([500.0]), other.step([0.0])
    assert a == b and a[-1] == 0.0


def test_control_is_clipped_to_its_limits_and_reported():
    plant = make_plant(model="en50318-2mass", speed_kmh=200.0, actuator="head",
                       actuator_params={"bandwidth_hz": float("inf")})  # the clip, without the low-pass after it
    plant.reset()
    assert plant.step([1e6])[-1] == 2000.0
    assert plant.step([-1e6])[-1] == -2000.0
    assert plant.step([12.5])[-1] == 12.5
    for bad in ([float("nan")], [1.0, 2.0], []):
        with pytest.raises(ValueError):
            plant.step(bad)


@pytest.mark.parametrize("kwargs, words", [
    (dict(model="nope"), ["nope", "thesis-2mass"]),
    (dict(model="thesis-2mass", catenary="SYT 1/1"), ["SYT 1/1", "analytic"]),
    (dict(model="thesis-2mass", actuator="jet"), ["jet", "frame", "head", "none"]),
    (dict(model="thesis-2mass", direction="up"), ["up", "open", "closed"]),
    (dict(model="thesis-2mass", overrides={"kk": 1.0}), ["kk", "k1"]),
    (dict(model="thesis-2mass", catenary_params={"k": 1.0}), ["'k'", "k0", "alpha"]),
    (dict(model="thesis-2mass", dt=0.0), ["dt"]),
    (dict(model="thesis-2mass", substeps=0), ["substeps"]),
    (dict(model="thesis-2mass", preload=-5.0), ["preload"]),
    (dict(model="thesis-2mass", speed_profile=[[0.0, 100.0], [0.0, 200.0]]), ["increase"]),
])
def test_factory_errors_say_what_was_wrong_and_what_is_allowed(kwargs, words):
    kwargs.setdefault("speed_kmh", None if "speed_profile" in kwargs else 200.0)
    with pytest.raises(ValueError) as err:
        make_plant(**kwargs)
    for word in words:
        assert word in str(err.value)


def test_speed_is_required_once():
    with pytest.raises(ValueError, match="exactly one"):
        make_plant(model="thesis-2mass")
    with pytest.raises(ValueError, match="exactly one"):
        make_plant(model="thesis-2mass", speed_kmh=100.0, speed_profile=[[0.0, 100.0]])


def test_preload_defaults_follow_the_catenary():
    assert make_plant(model="thesis-2mass", speed_kmh=200.0).chain.preload == 60.0
    assert make_plant(model="thesis-2mass", speed_kmh=200.0, preload=55.0).chain.preload == 55.0
    assert make_plant(model="en50318-2mass", speed_kmh=200.0).chain.preload == 120.0


def test_describe_is_plain_data():
    plant = make_plant(model="thesis-3mass", speed_kmh=250.0, substeps=2)
    d = plant.describe()
    assert msgpack.unpackb(msgpack.packb(d)) == d
    assert d["model"] == "thesis-3mass" and d["integrator"] == "rk4" and d["substeps"] == 2
    assert d["actuator"]["kind"] == "frame" and d["speed"]["v_kmh"] == pytest.approx(250.0)
    cat = d["catenary"]
    assert cat["kind"] == "analytic" and cat["span"] == 65.0 and cat["k_mean"] == 2000.0
    assert 2 <= len(cat["x"]) == len(cat["k"]) <= 200
    lin = d["linear_model"]
    n = len(lin["states"])
    assert len(lin["A"]) == n and len(lin["B"][0]) == 1 and len(lin["C"]) == len(lin["outputs"])
    assert "contact_force" in lin["outputs"]


def bits(rows):
    return b"".join(struct.pack(f"{len(r)}d", *r) for r in rows)


@pytest.mark.parametrize("kwargs", [
    dict(model="thesis-2mass", speed_kmh=300.0),
    dict(model="thesis-3mass", speed_profile=[[0.0, 100.0], [0.5, 250.0]]),
    dict(model="dsa380-3mass", speed_kmh=280.0, substeps=3),
])
def test_two_runs_are_bit_identical(kwargs):
    def one_run():
        plant = make_plant(**kwargs)
        rows = [plant.reset()]
        rows += [plant.step([30.0 * math.sin(0.05 * k)]) for k in range(1500)]
        return bits(rows)
    first, second = one_run(), one_run()
    assert first == second
    plant = make_plant(**kwargs)  # and reset() starts the same run again
    plant.reset()
    for k in range(200):
        plant.step([1.0])
    rows = [plant.reset()] + [plant.step([30.0 * math.sin(0.05 * k)]) for k in range(1500)]
    assert bits(rows) == first


def test_time_and_position_are_computed_not_accumulated():
    plant = make_plant(model="en50318-2mass", speed_kmh=300.0, dt=1e-3, t0=2.0, x0=10.0)
    plant.reset()
    for _ in range(7777):
        y = plant.step([0.0])
    assert plant.t == 2.0 + 7777 * 1e-3
    assert y[0] == 10.0 + (300.0 / 3.6) * ((2.0 + 7777 * 1e-3) - 2.0)


def test_speed_profile_position_is_the_exact_integral():
    # 0 -> 1 s at 36 km/h (10 m/s), ramp to 72 km/h (20 m/s) at 3 s, then constant
    plant = make_plant(model="en50318-2mass", speed_profile=[[1.0, 36.0], [3.0, 72.0]], dt=1e-3, x0=5.0)
    y0 = plant.reset()
    assert y0[0] == 5.0 and y0[1] == pytest.approx(10.0)
    rows = [plant.step([0.0]) for _ in range(5000)]
    at = lambda t: rows[round(t / 1e-3) - 1]
    assert at(0.5)[0] == pytest.approx(5.0 + 5.0, rel=1e-12)
    assert at(2.0)[1] == pytest.approx(15.0, rel=1e-12)
    assert at(2.0)[0] == pytest.approx(5.0 + 10.0 + 10.0 * 1.0 + 0.5 * 5.0 * 1.0**2, rel=1e-12)
    assert at(5.0)[0] == pytest.approx(5.0 + 10.0 + 30.0 + 20.0 * 2.0, rel=1e-12)
