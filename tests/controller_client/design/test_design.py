"""controller_client.design: what it derives from the WELCOME model description, checked against the plant."""
import numpy as np
import pytest

import control as ct
from tests.controller_client.ctl_helpers import plant, welcome_for
from controller_client.design.lq import augment_with_actuator, zoh
from controller_client.design.model import (DesignError, StateReader, actuator_model, catenary_table, linear_plant,
                                            reference_speed, state_measurement_indices)
from plant_server.models.pantograph.chain import series
from plant_server.models.pantograph.linearize import state_matrix


@pytest.mark.parametrize("model, masses", [
    ("thesis-2mass", {"z_head": 7.2, "z_frame": 15.0}),
    ("thesis-3mass", {"z_head": 7.2, "z_frame": 15.0}),
    ("dsa380-3mass", {"z_head": 7.12, "z_upper": 6.0, "z_lower": 5.8}),
])
@pytest.mark.parametrize("actuator", ["frame", "head"])
def test_masses_and_stiffness_dependence_match_the_plant(model, masses, actuator):
    p = plant(actuator, model=model)
    lp = linear_plant(p.describe())
    for name, m in masses.items():
        assert lp.masses[name] == pytest.approx(m, rel=1e-12)
    assert lp.head_state == "z_head"
    assert lp.actuated_state == ("z_head" if actuator == "head" else p.describe()["linear_model"]["states"][0])
    nq = lp.nq
    rates = state_matrix(p.chain)[0][nq:, nq:]
    for k in (1400.0, lp.k_mean, 2700.0):
        A, B = state_matrix(p.chain, k)
        # the design follows the stiffness along the span; the contact's damper it holds at its
        # value at the mean stiffness (it varies by ~5 % along a span: chain.series_damping)
        assert np.abs(A[nq:, nq:] - rates).max() <= 0.1 * np.abs(rates).max()
        A[nq:, nq:] = rates
        assert np.allclose(lp.A_at(k), A, rtol=0, atol=1e-12 * np.abs(A).max())
        assert np.allclose(lp.B, B)
        if not lp.modal:
            cf = np.zeros(lp.n)
            cf[lp.si("z_head")] = series(k, p.chain.k_contact)
            cf[lp.si("vz_head")] = p.chain.c_series_mean
            assert np.allclose(lp.Cf_at(k), cf, rtol=1e-12)


def test_contact_stiffness_derived_from_the_contact_row():
    p = plant("frame")
    assert linear_plant(p.describe()).k_contact == pytest.approx(p.chain.k_contact, rel=1e-9)


def test_missing_fields_say_what_is_missing():
    d = plant("frame").describe()
    with pytest.raises(DesignError, match=r"welcome.model\['linear_model'\]"):
        linear_plant({k: v for k, v in d.items() if k != "linear_model"})
    with pytest.raises(DesignError, match=r"\['catenary'\]\['span'\]"):
        catenary_table({"catenary": {"x": [0.0], "k": [1.0]}})
    with pytest.raises(DesignError, match="no reference speed"):
        reference_speed({"speed": {"kind": "profile"}})


def test_unmeasured_state_is_a_clear_error():
    p = plant("frame")
    w = welcome_for(p)
    w = type(w)(**{**{f: getattr(w, f) for f in w.__dataclass_fields__},
                   "measurements": tuple(s for s in w.measurements if s.name != "vz_head")})
    with pytest.raises(DesignError, match="vz_head"):
        state_measurement_indices(linear_plant(w.model), w)


def test_catenary_table_drops_the_repeated_end_point():
    span, x, k = catenary_table(plant("frame").describe())
    assert span == 65.0 and x[0] == 0.0 and x[-1] < span and np.all(np.diff(x) > 0) and x.size == k.size


@pytest.mark.parametrize("realisation", ["plant", "tf2ss"])
def test_augmented_model_equals_python_control_series_and_the_plants(realisation):
    d = plant("air-spring").describe()
    if realisation == "tf2ss":  # without the plant's own state space: scipy's realisation of num/den
        d = {**d, "actuator": {k: v for k, v in d["actuator"].items() if k != "state_space"}}
    lp = linear_plant(d)
    act = actuator_model(d)
    assert act.dynamic and act.offset == 0.0 and (act.lo, act.hi) == (-10.0, 100.0)
    A, B, _ = augment_with_actuator(lp.A, lp.B, act)
    cf = lp.output_row("contact_force")[0]
    aug = ct.ss(A, B, np.r_[cf, np.zeros(3)][None, :], 0)
    ref = ct.series(ct.tf(act.num, act.den), ct.ss(lp.A, lp.B, cf[None, :], 0))
    lw = d["linear_with_actuator"]
    plant_aug = ct.ss(lw["A"], lw["B"], np.array(lw["C"])[:1], np.array(lw["D"])[:1])
    w = np.logspace(-1, 2.5, 50)
    for other in (ref, plant_aug):
        assert np.allclose(aug(1j * w), other(1j * w), rtol=1e-9, atol=1e-12)


def test_actuator_descriptions():
    assert actuator_model({"actuator": "frame"}).dynamic is False
    for kind in ("frame", "head", "none"):  # the plant describes ideal ones as num [1], den [1]
        assert actuator_model(plant(kind).describe()).dynamic is False
    # an absolute-force air spring without an offset: the request at the operating point is the preload
    a = actuator_model({"preload": 60.0, "actuator": {"kind": "air-spring", "num": [1.0], "den": [1.0, 1.0],
                                                            "lo": 50.0, "hi": 160.0, "rate": 1e3}})
    assert a.dynamic and a.offset == 60.0 and (a.lo, a.hi, a.rate) == (50.0, 160.0, 1e3)
    with pytest.raises(DesignError, match="both 'num' and 'den'"):
        actuator_model({"actuator": {"kind": "air-spring", "num": [1.0]}})


def test_zoh_equals_python_control():
    lp = linear_plant(plant("frame").describe())
    Ad, Bd = zoh(lp.A, lp.B, 1e-3)
    ref = ct.sample_system(ct.ss(lp.A, lp.B, np.eye(lp.n), 0), 1e-3, "zoh")
    assert np.allclose(Ad, ref.A, atol=1e-13) and np.allclose(Bd, ref.B, atol=1e-15)


def test_the_modal_contact_link_carries_the_wire_path():
    """Modal catenary + rolling head: the states are read as measured less the operating point,
    and the linear contact
    row plus the wire's path on the link (its profile w(x) and the roll offset y roll at the
    stagger, which the linear model leaves to the disturbance: design/effort.py) reproduces
    the measured force: F_c - F0 = row x - k_link (w - y roll) - c_link d/dt(w - y roll)
    (exactly, while in contact)."""
    p = plant("frame", model="thesis-3mass")
    w = welcome_for(p)
    lp = linear_plant(w.model)
    read = StateReader(lp, w, mean_window=0)  # the plant's operating point, held
    cf = lp.output_row("contact_force")[0]
    names = [m.name for m in w.measurements]
    i_x, i_f, i_r, i_rr = (names.index(n) for n in ("x", "contact_force", "roll", "roll_rate"))
    k_link, c_link, v = p.chain.k_link, p.chain.c_link, p.speed.v
    y, err = p.reset(), []
    for _ in range(1500):
        _, wire, stagger, dw_dx, dy_dx = p.catenary.at_with_slopes(y[i_x])
        path = wire - stagger * y[i_r]
        rate = dw_dx * v - stagger * y[i_rr] - dy_dx * v * y[i_r]
        err.append(cf @ (read(y) + read.origin) - k_link * path - c_link * rate - (y[i_f] - lp.f0))
        y = p.step([0.0])
    assert np.max(np.abs(err)) < 1e-6  # N, of a force varying by ~+-20 N
    x = read(p.reset()) + read.origin
    assert np.allclose(x, np.array(p.state[:len(x)]), rtol=0, atol=1e-15)  # as measured: the plant's own state
