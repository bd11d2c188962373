"""The unrolled two-body fast path gives the same bits as the generic chain path, through
contact loss and stop impacts, with and without roll, for every actuator and substeps."""

import copy
import random
import struct

import pytest

from plant_server.plants.lumped import PantographPlant, make_plant


def generic_twin(plant):
    return PantographPlant(params=plant.params, chain=plant.chain, catenary=plant.catenary,
                           catenary_name=plant.catenary_name, speed=plant.speed, direction=plant.direction,
                           dt=plant.dt, substeps=plant.substeps, t0=plant.t0, x0=plant.x0, fast_path=False,
                           bandwidth=copy.deepcopy(plant.bandwidth))  # the actuator's own filter state


def bits(row):
    return struct.pack(f"{len(row)}d", *row)


@pytest.mark.parametrize("substeps", [1, 3])
@pytest.mark.parametrize("actuator", ["frame", "head", "none"])
@pytest.mark.parametrize("model", ["en50318-2mass", "thesis-2mass"])
def test_fast_path_is_bit_identical(model, actuator, substeps):
    # soft preloads (the thesis set adds ~70 N aero uplift at 320 km/h) so the head leaves the wire
    preload = {"en50318-2mass": 40.0, "thesis-2mass": 10.0}[model]
    # a damped catenary (its damper sees the moving profile and the roll) and a soft unit stop
    fast = make_plant(model=model, catenary_params={"alpha": 0.5, "presag": 0.15, "damping": 20.0}, preload=preload,
                      speed_kmh=320.0, actuator=actuator, substeps=substeps, x0=3.0, t0=0.25,
                      overrides={"ks": 1e5, "ds": 0.01})
    slow = generic_twin(fast)
    assert fast.fast and not slow.fast
    assert bits(fast.reset()) == bits(slow.reset())
    rng = random.Random(7)
    lost = stopped = 0
    for k in range(3000):
        u = [rng.uniform(-800.0, 800.0)]
        a, b = fast.step(u), slow.step(u)
        assert bits(a) == bits(b), k
        lost += a[3] == 0.0
        stopped += a[-3] != 0.0
    assert fast.state == slow.state
    assert lost > 5 and stopped > 5  # both nonlinearities were exercised


def test_fast_path_on_a_tabulated_catenary():
    pytest.importorskip("plant_server.models.fe.static")
    fast = make_plant(model="thesis-2mass", catenary="SYT 7.0/9.8", speed_kmh=250.0, direction="open")
    slow = generic_twin(fast)
    for k in range(2000):
        assert bits(fast.step([5.0])) == bits(slow.step([5.0])), k


def test_fast_path_not_used_where_it_does_not_apply():
    assert not make_plant(model="dsa380-3mass", speed_kmh=200.0).fast
    assert not make_plant(model="thesis-3mass", speed_kmh=200.0).fast
    assert not make_plant(model="thesis-2mass", speed_profile=[[0.0, 200.0]]).fast
