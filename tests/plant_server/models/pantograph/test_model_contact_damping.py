"""The damped contact (catenary damper parallel to k(x), in series with the contact
spring-damper) and the per-unit stops of a rolling head, against truths written here:

  - the series of two Kelvin-Voigt elements in the frequency domain (exact), of which the
    model keeps the first order in frequency: exact in the thesis's limit (one
    spring-damper, a rigid contact spring), off by about |k + i w c| / k_c otherwise;
  - the contact force of one state, by hand: F_c = k_s p + c_s dp/dt with the profile
    moving under the head, and F_c = 0 when that would pull;
  - the fixed-step RK4 against scipy's solve_ivp at tight tolerance with the damper on,
    pre-sag, stagger and roll all acting;
  - a rolling head pushed off-centre: each unit's stop carries ks/2 per metre of its own
    excess stroke, and the roll stays bounded by the stops.
"""

import math

import numpy as np
import pytest
from tests.plant_server.models.model_kit import kicked_plant, reference

from plant_server.models.pantograph.chain import series_damping
from plant_server.models.pantograph.dynamics import evaluate, rhs
from plant_server.plants.lumped import make_plant

DAMPED = {"alpha": 0.3, "zigzag": 0.3, "presag": 0.03, "damping": 190.0, "span": 60.0}


def test_series_damping_is_the_first_order_of_two_kelvin_voigt_elements_in_series():
    cc = 10.0
    for k, c in ((1000.0, 190.0), (2600.0, 330.0), (1400.0, 0.0)):
        def exact(w, kc):
            return 1.0 / (1.0 / (kc + 1j * w * cc) + 1.0 / (k + 1j * w * c))

        def model(w, kc):
            return k * kc / (k + kc) + 1j * w * series_damping(k, kc, c, cc)

        kc = 50000.0
        # first order: the slope of Im Z at w -> 0 is the damper
        w = 1e-4
        assert model(w, kc).imag == pytest.approx(exact(w, kc).imag, rel=1e-6)
        assert model(0.0, kc).real == pytest.approx(exact(0.0, kc).real, rel=1e-12)
        # the thesis's element (spring-damper straight to the wire): exact at every frequency
        for f in (1.0, 5.0, 20.0):
            w = 2 * math.pi * f
            assert model(w, 1e12) == pytest.approx(k + 1j * w * c, rel=1e-7)
            # with the 50 kN/m penalty spring the error is its compliance: ~ |k + i w c| / k_c
            bound = 1.5 * abs(k + 1j * w * c) / kc
            assert abs(exact(w, kc) - model(w, kc)) <= bound * abs(exact(w, kc)), (k, c, f)
        # the damper is nearly all the catenary's: the stiff contact spring passes it on
        assert series_damping(k, kc, c, cc) == pytest.approx(c * (kc / (k + kc)) ** 2 + cc * (k / (k + kc)) ** 2,
                                                           rel=1e-12)


def plant_at(model="thesis-2mass", **kw):
    return make_plant(model=model, catenary="analytic", catenary_params=DAMPED, speed_kmh=250.0,
                      preload=60.0, x0=10.0, **kw)


def test_contact_force_of_one_state_by_hand():
    plant = plant_at()
    chain, cat, speed = plant.chain, plant.catenary, plant.speed
    names = chain.state_names
    t = 0.05
    x = speed.position(t)
    k, w, y, dw, dy = cat.at_with_slopes(x)
    s = [0.0] * chain.n_states
    s[names.index("z_head")], s[names.index("roll")] = 0.002, 0.01
    s[names.index("vz_head")], s[names.index("roll_rate")] = 0.05, -0.2
    kc, v = chain.k_contact, speed.v
    pen = 0.002 + y * 0.01 - w + chain.pen_ref
    rate = 0.05 + y * -0.2 + dy * v * 0.01 - dw * v
    expected = k * kc / (k + kc) * pen + series_damping(k, kc, chain.c_cat, chain.c_contact) * rate
    assert dw != 0.0 and dy != 0.0 and expected > 0.0
    assert evaluate(t, s, 0.0, chain, cat, speed)[1] == pytest.approx(expected, rel=1e-12)
    # the moment of the force on the roll: j roll'' = -k_roll roll - c_roll roll' - F_c y
    j = chain.j_roll
    a_roll = rhs(t, s, 0.0, chain, cat, speed)[chain.n_q + chain.i_roll]
    assert j * a_roll == pytest.approx(-chain.k_roll * 0.01 + chain.c_roll * 0.2 - expected * y, rel=1e-12)


def test_the_damper_never_pulls():
    plant = plant_at()
    chain, cat, speed = plant.chain, plant.catenary, plant.speed
    s = [0.0] * chain.n_states
    # a little penetration, the head leaving fast: the spring pushes, the damper would pull harder
    x = speed.position(0.0)
    k, w, y, _, _ = cat.at_with_slopes(x)
    s[chain.state_names.index("z_head")] = w - chain.pen_ref + 1e-5
    s[chain.state_names.index("vz_head")] = -1.0
    assert evaluate(0.0, s, 0.0, chain, cat, speed)[1] == 0.0
    s[chain.state_names.index("vz_head")] = +1.0  # pushed up into the wire: spring and damper push
    assert evaluate(0.0, s, 0.0, chain, cat, speed)[1] > 100.0


def test_a_moving_profile_loads_the_damper_at_rest():
    # the head held at the reference height while the sagged wire runs past: dp/dt = -w' v
    plant = plant_at(model="en50318-2mass")
    chain, cat, speed = plant.chain, plant.catenary, plant.speed
    x = 15.0  # a quarter span: w' = -4 presag (1 - 2 s) / L = -1 mm/m
    t = (x - speed.x0) / speed.v
    _, w, _, dw, _ = cat.at_with_slopes(x)
    assert dw == pytest.approx(-0.001, rel=1e-12)
    s = [0.0] * chain.n_states
    s[chain.state_names.index("z_head")] = w
    f_c = evaluate(t, s, 0.0, chain, cat, speed)[1]
    k = cat.at(x)[0]
    ks = k * chain.k_contact / (k + chain.k_contact)
    damper = series_damping(k, chain.k_contact, 190.0, chain.c_contact) * 0.001 * speed.v
    assert f_c == pytest.approx(ks * chain.pen_ref + damper, rel=1e-12)
    assert damper > 10.0  # N: not a negligible term at 250 km/h


T_END = 0.8


@pytest.mark.parametrize("model", ["thesis-2mass", "en50318-2mass", "thesis-3mass"])
def test_rk4_with_the_damped_contact_matches_solve_ivp(model):
    plant = kicked_plant(model, catenary_params=DAMPED)
    speed = plant.speed
    ref = reference(plant, T_END)
    error = 0.0
    for _ in range(round(T_END / plant.dt)):
        y = plant.step([0.0])
        assert y[3] == 1.0 and y[-3] == 0.0  # in contact, stops idle: a smooth case
        error = max(error, float(np.max(np.abs(np.array(plant.state) - ref(plant.t)))))
    assert speed.position(plant.t) < 60.0  # inside one span: no stagger kink
    # the bounds of test_model_integrator.py: RK4's (omega_max h)^4, the thesis head's roll included
    assert error < {"thesis-3mass": 5e-6, "thesis-2mass": 3e-8}.get(model, 1e-8)


def test_each_suspension_unit_has_its_own_stop_and_the_roll_is_bounded():
    ks, ds = 1.0e5, 0.01
    plant = make_plant(model="thesis-2mass", catenary="analytic", catenary_params={"zigzag": 0.3, "alpha": 0.0},
                       speed_kmh=100.0, preload=60.0, actuator="head", overrides={"ks": ks, "ds": ds})
    chain = plant.chain
    b = chain.b
    names = [n for n, _ in plant.measurements]
    rows = [plant.reset()] + [plant.step([900.0 * math.sin(2 * math.pi * k * 1e-3)]) for k in range(3000)]
    y = {n: np.array(c) for n, c in zip(names, zip(*rows))}
    rel = y["z_head"] - y["z_frame"]
    units = [rel + b * y["roll"], rel - b * y["roll"]]
    expect = sum(np.where(r > ds, -0.5 * ks * (r - ds), np.where(r < -ds, -0.5 * ks * (r + ds), 0.0)) for r in units)
    assert y["stop_force"] == pytest.approx(expect, rel=1e-9, abs=1e-9)
    one_engaged = (np.abs(units[0]) > ds) != (np.abs(units[1]) > ds)
    assert one_engaged.sum() > 20  # the stagger tips the head: one unit reaches its stop first
    # the stops hold the roll near ds / b + what the stops' own compliance allows
    assert np.max(np.abs(y["roll"])) < 2.0 * ds / b + 0.02
