"""The fixed-step RK4 of the plant against scipy's solve_ivp (DOP853, rtol 1e-10,
atol 1e-12) on a smooth case: varying stiffness, stagger, no contact loss, no stop, and
within one span (the stagger has kinks at the supports)."""

import math

import numpy as np
import pytest
from tests.plant_server.models.model_kit import kicked_plant, reference as _reference

T_END = 0.8  # s: at 250 km/h from x0 = 1 m the head stays inside the first span (65 m)


def reference(plant):
    return _reference(plant, T_END)


def max_error(plant, ref):
    error = 0.0
    for _ in range(round(T_END / plant.dt)):
        y = plant.step([0.0])
        assert y[3] == 1.0 and y[-3] == 0.0  # in contact, stop idle: the smooth case
        error = max(error, float(np.max(np.abs(np.array(plant.state) - ref(plant.t)))))
    assert plant.speed.position(plant.t) < 65.0
    return error


# Bounds on max |state - reference| over 0.8 s (states are O(1e-2) m, m/s, rad, rad/s).
# RK4's global error scales as (omega_max h)^4 with h = 1 ms: omega_max ~ 30 rad/s for the
# two-mass chains (head on k1 + catenary) and ~39 rad/s for the thesis head's roll
# (k1 b^2 / j1 with b = 0.6 m: (39/30)^4 ~ 3x the error), ~55 rad/s for DSA380 (upper on
# 14.1 kN/m) and ~90 rad/s for the modal model (head on the bare 50 kN/m contact spring).
BOUNDS = {"thesis-2mass": 3e-8, "en50318-2mass": 1e-8, "dsa380-3mass": 2e-7, "thesis-3mass": 5e-6}


@pytest.mark.parametrize("model", sorted(BOUNDS))
def test_rk4_matches_solve_ivp_at_the_working_step(model):
    plant = kicked_plant(model, dt=1e-3, substeps=1, preload=None if "dsa" in model else 60.0)
    assert max_error(plant, reference(plant)) < BOUNDS[model]


def test_substeps_converge_on_the_reference():
    errors = [max_error(p, reference(p)) for p in (kicked_plant("thesis-3mass", 1e-3, n) for n in (1, 2))]
    assert errors[1] < errors[0] / 10  # 16 for order 4


def test_rk4_convergence_order_is_four():
    errors = {}
    for substeps in (12, 20):
        plant = kicked_plant("thesis-2mass", dt=0.05, substeps=substeps)  # h = 4.2 ms, 2.5 ms
        errors[substeps] = max_error(plant, reference(plant))
    order = math.log(errors[12] / errors[20]) / math.log(20 / 12)
    assert errors[20] > 1e-9  # well above the reference's own error
    assert 3.6 < order < 4.4, (errors, order)
