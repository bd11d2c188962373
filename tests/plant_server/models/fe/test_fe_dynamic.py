"""The dynamic FE catenary plant (plant_server/plants/fe.py and plant_server/models/fe/)
against truths from outside it: the wave speed sqrt(T / rho), the static FE model of the
lumped plant, the designed shape, a monolithic sparse solve of the same step, the Plant
contract of PantographPlant."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from plant_server.models.fe import static as fe_static
from plant_server.models.fe.mesh import assemble, build_mesh
from plant_server.models.fe.model import fe_model, newmark_constants
from plant_server.models.fe.params import fe_catenary_params
from plant_server.models.fe.step import CoupledStepper
from plant_server.validation.wave import pulse_speed, pulse_speed_in_model
from plant_server.plants.fe import FEPlant, make_fe_plant
from plant_server.plants.lumped import make_plant

SHORT = {"spans": 5}  # a 5-span model keeps the unit tests fast


@pytest.fixture(autouse=True)
def _private_cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("PANTOCOSIM_CACHE", str(tmp_path_factory.getbasetemp() / "fe_cache"))


def en50318_static_params(**extra) -> dict:
    """The EN 50318 wires as a parameter dict of the static model (fe_static)."""
    p = fe_catenary_params("en50318")
    return {"span": p["span"], "dropper_positions": p["dropper_positions"],
            "messenger_tension": p["messenger_tension"], "contact_tension": p["contact_tension"],
            "contact_mass": p["contact_mass"], "stitch_length": 0.0, "stitch_tension": 0.0,
            "zigzag": p["zigzag"], "presag": p["presag_m"],
            "dropper_stiffness": p["dropper_stiffness"], "steady_arm_stiffness": p["steady_arm_stiffness"],
            "messenger_support_stiffness": p["messenger_support_stiffness"], **extra}


# ---- wave propagation ------------------------------------------------------------------

@pytest.mark.parametrize("T, rho, EI", [(20000.0, 1.35, 195.0), (15000.0, 1.08, 125.0), (9800.0, 0.89, 0.0)])
def test_a_pulse_travels_along_the_contact_wire_at_sqrt_T_over_rho(T, rho, EI):
    r = pulse_speed(T, rho, EI, element_size=0.25, h=1e-3)
    assert r["samples"] > 100
    assert abs(r["rel_error"]) < 0.02, r
    assert abs(r["rel_error"]) < 0.005, r  # what it actually does (bending adds ~0.1-0.2 %)


@pytest.mark.parametrize("name", ["en50318", "SYT 15/15"])
def test_a_pulse_on_the_assembled_catenarys_contact_wire_travels_at_sqrt_T_over_rho(name):
    """The plant's own assembled M, K, C and factorisation (droppers made negligible, so the
    contact wire runs free): catches a wrong mass or tension in the assembly."""
    m = fe_model(fe_catenary_params(name, {"spans": 3, "dropper_stiffness": 1e-3, "steady_arm_stiffness": 0.0}))
    r = pulse_speed_in_model(m, 1.5 * m.mesh.span)
    assert abs(r["rel_error"]) < 0.02, r


# ---- statics ---------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["en50318", "SYT 15/15", "SYT 7.0/9.8"])
def test_static_stiffness_agrees_with_the_static_fe_model(name):
    """Tension only (EI = 0): the same wires as fe_static's strings, within 1 % everywhere at half
    the default elements; with the bending stiffness, within 4 % (bending stiffens the point
    load's kink). At the default elements the tension-only deviation doubles (the cubic's kink)."""
    static = (fe_static.static_catenary(en50318_static_params(), spans=5, points=241) if name == "en50318"
              else fe_static.static_catenary(name, spans=5))
    half = 0.5 * fe_catenary_params("fe:" + name)["element_size"]  # the kink's error halves with the element
    no_ei = {"contact_EI": 0.0, "messenger_EI": 0.0}
    devs = {}
    for extra, tol_max, tol_mean in ((no_ei, 0.01, 0.006), ({}, 0.04, 0.02), ({**no_ei, "element_size": 2 * half},
                                                                            None, None)):
        m = fe_model(fe_catenary_params("fe:" + name, {**SHORT, "element_size": half, **extra}))
        k = np.interp(static.x, m.k_x, m.k_tab)
        devs[extra.get("element_size", half), bool(extra)] = dev = np.max(np.abs(k / static.k - 1.0))
        if tol_max is not None:
            assert dev < tol_max, (name, extra)
            assert abs(m.k_mean / static.k_mean - 1.0) < tol_mean, (name, extra)
    # the default elements: the tension-only deviation is the same kink error, first order in the element
    assert 1.5 < devs[2 * half, True] / devs[half, True] < 2.5, devs


def test_the_contact_wire_hangs_at_the_designed_shape():
    p = fe_catenary_params("en50318", SHORT)
    m = fe_model(p)
    mesh, U0 = m.mesh, m.U0
    xi = np.mod(mesh.x, p["span"]) / p["span"]
    design = -4.0 * p["presag_m"] * xi * (1.0 - xi)
    z = U0[0:2 * mesh.n_nodes:2]
    np.testing.assert_allclose(z[mesh.dropper_node], design[mesh.dropper_node], atol=1e-12)
    np.testing.assert_allclose(z[mesh.support_nodes], 0.0, atol=1e-12)
    mid = np.argmin(np.abs(mesh.x - 2.5 * p["span"]))
    assert z[mid] == pytest.approx(-p["presag_m"], abs=2e-3)  # between droppers the wire sags a little more
    assert np.all(m.N0 > 0.0)
    # droppers, steady arms and the two anchors carry the contact wire's weight
    weight = p["contact_mass"] * 9.81 * p["span"] * p["spans"]
    held = m.N0.sum() + m.design.steady_arm_force.sum() + m.design.anchor_force.sum()
    assert held == pytest.approx(weight, rel=1e-9)


def test_the_full_system_solved_from_the_dropper_lengths_gives_the_designed_state():
    """Gravity + unstretched dropper lengths + spring rest positions -> one linear solve of
    the assembled stiffness reproduces U0 (so the dynamics start in equilibrium)."""
    p = fe_catenary_params("SYT 15/15", SHORT)  # stitched: exercises the stitch wire too
    mesh = build_mesh(p)
    mats = assemble(mesh, p)
    m = fe_model(p)
    d = m.design
    n = mesh.n_nodes
    f = mats["f_cw"] + mats["f_up"]
    kd = p["dropper_stiffness"]
    np.add.at(f, mesh.dropper_upper, kd * d.dropper_length)
    np.add.at(f, 2 * mesh.dropper_node, -kd * d.dropper_length)
    sup = 2 * mesh.support_nodes[1:-1]
    rest = d.U0[sup] + d.steady_arm_force / p["steady_arm_stiffness"]
    np.add.at(f, sup, p["steady_arm_stiffness"] * rest)
    K = (mats["K_cw"] + mats["K_up"] + mats["K_spr"]).tocsr()
    held = mats["held"]
    mw_sup = 2 * n + 2 * mesh.support_nodes
    vals = np.where(np.isin(held, mw_sup), p["encumbrance"], 0.0)
    free = np.setdiff1d(np.arange(mesh.n_full), held)
    X = np.zeros(mesh.n_full)
    X[held] = vals
    X[free] = spla.spsolve(sp.csc_matrix(K[free][:, free]), f[free] - K[free][:, held] @ vals)
    np.testing.assert_allclose(X, d.U0, atol=1e-9)


# ---- the coupled implicit step -----------------------------------------------------------

def _monolithic_step(st: CoupledStepper, x1, f_ext, slack_idx, on):
    """The same Newmark step as one sparse solve of catenary + pantograph + contact spring,
    slack droppers removed, for a given active set."""
    model = st.model
    a0, a1, a2, a3, a4, a5 = st.c
    al, be = model.alpha, model.beta
    K, M = model.K.tocsr(), model.M.tocsr()
    C = al * M + be * K
    gi, gv, h0 = model.contact_vector(x1)
    n = model.n
    B = sp.csr_matrix((np.r_[np.ones(len(slack_idx)), -np.ones(len(slack_idx))],
                       (np.r_[model.d_up[slack_idx], model.d_cw[slack_idx]], np.r_[slack_idx, slack_idx])),
                      shape=(n, model.N0.size))
    Kc = K - model.kd * (B @ B.T)
    S = Kc + a0 * M + a1 * C
    b = M @ (a0 * st.u + a2 * st.v + a3 * st.a) + C @ (a1 * st.u + a4 * st.v + a5 * st.a)
    b += B @ model.N0  # a slack dropper's static tension is released too
    Sp = st.Sp
    bq = f_ext + st.Mp @ (a0 * st.q + a2 * st.qd + a3 * st.qdd) + st.Cp @ (a1 * st.q + a4 * st.qd + a5 * st.qdd)
    g = np.zeros(n)
    g[gi] = gv
    r = st.r_vec(0.0)
    A = sp.bmat([[S, None], [None, sp.csr_matrix(Sp)]]).tolil()
    rhs = np.r_[b, bq]
    if on:
        kc = st.kc
        cvec = np.r_[-g, r]  # penetration = r q - g u + (pen0 - h0)
        A = A + kc * sp.csr_matrix(np.outer(cvec, cvec))
        rhs -= kc * (st.pen0 - h0) * cvec
    z = spla.spsolve(sp.csc_matrix(A), rhs)
    return z[:n], z[n:]


def test_the_coupled_step_equals_a_monolithic_solve_of_the_same_system():
    plant = make_fe_plant(model="en50318-2mass", catenary="fe:en50318", catenary_params=SHORT,
                          speed_kmh=300.0, actuator="frame")
    for _ in range(400):  # into the run, some droppers slack
        plant.step([30.0])
    st = plant.stepper
    x1 = plant.speed.position(plant.t + plant.dt)
    f_ext = plant.forces(plant.t + plant.dt, 30.0)
    saved = (st.u.copy(), st.v.copy(), st.a.copy(), st.q.copy(), st.qd.copy(), st.qdd.copy())
    st.step(x1, 0.0, f_ext)
    slack_idx = np.flatnonzero(st.slack)
    u_new, q_new = st.u.copy(), st.q.copy()
    st.u, st.v, st.a, st.q, st.qd, st.qdd = saved
    u_ref, q_ref = _monolithic_step(st, x1, f_ext, slack_idx, st.on)
    assert st.on
    np.testing.assert_allclose(u_new, u_ref, atol=1e-10, rtol=0)
    np.testing.assert_allclose(q_new, q_ref, atol=1e-10, rtol=0)


def test_slack_droppers_carry_no_compression_and_taut_ones_no_tension_sign_change():
    """A large static uplift at mid-span: the active set found makes every slack dropper's
    linear force negative (so zero is right) and every taut one's positive."""
    plant = make_fe_plant(model="en50318-2mass", catenary="fe:en50318", catenary_params=SHORT,
                          speed_kmh=0.0, x0=150.0, preload=1500.0)
    st, m = plant.stepper, plant.model
    n_lin = m.N0 + m.kd * (st.u[m.d_up] - st.u[m.d_cw])
    assert st.slack.any()
    assert np.all(n_lin[st.slack] < 0.0) and np.all(n_lin[~st.slack] >= 0.0)
    # equilibrium of the catenary: K u = g F + (slack droppers' released force)
    gi, gv, _ = m.contact_vector(150.0)
    f = np.zeros(m.n)
    f[gi] += gv * st.F
    s = np.flatnonzero(st.slack)
    np.add.at(f, m.d_up[s], n_lin[s])
    np.add.at(f, m.d_cw[s], -n_lin[s])
    np.testing.assert_allclose(m.K @ st.u, f, atol=1e-8 * st.F)
    assert st.F == pytest.approx(1500.0 - plant.chain.stiffness[0] * st.q[0], rel=1e-9)


# ---- the Plant contract ------------------------------------------------------------------

@pytest.mark.parametrize("model", ["en50318-2mass", "thesis-2mass", "dsa380-3mass"])
def test_measurements_are_the_lumped_plants_plus_the_support_uplift(model):
    lumped = make_plant(model=model, catenary="SYT 15/15", speed_kmh=200.0)
    fe = make_fe_plant(model=model, catenary="fe:SYT 15/15", catenary_params=SHORT, speed_kmh=200.0)
    assert fe.measurements == lumped.measurements + (("uplift_support", "m"),)
    assert fe.controls == lumped.controls
    y = fe.reset()
    assert len(y) == len(fe.measurements) and all(math.isfinite(v) for v in y)
    d = fe.describe()
    assert d["linear_model"]["operating_point"]["k_cat"] == pytest.approx(fe.model.k_mean)
    assert d["catenary"]["span"] == 65.0 and len(d["catenary"]["droppers"]) == 7


def test_reset_is_static_equilibrium_and_stays_there_at_standstill():
    plant = make_fe_plant(model="thesis-2mass", catenary="fe:SYT 15/15", catenary_params=SHORT,
                          speed_kmh=0.0, x0=160.0)
    names = [n for n, _ in plant.measurements]
    y0 = dict(zip(names, plant.reset()))
    assert y0["contact_force"] == pytest.approx(plant.chain.f_static - 50.0 * y0["z_frame"], rel=1e-9)
    assert y0["wire_height"] == pytest.approx(y0["z_head"] + 0.0 * y0["roll"], abs=1e-2)
    for _ in range(50):
        y = dict(zip(names, plant.step([0.0])))
    assert y["contact_force"] == pytest.approx(y0["contact_force"], abs=1e-6)
    assert y["z_head"] == pytest.approx(y0["z_head"], abs=1e-9)


def test_k_cat_is_the_static_stiffness_and_wire_height_the_loaded_wire():
    plant = make_fe_plant(model="en50318-2mass", catenary="fe:en50318", catenary_params=SHORT,
                          speed_kmh=0.0, x0=150.0)
    names = [n for n, _ in plant.measurements]
    y = dict(zip(names, plant.reset()))
    m = plant.model
    assert y["k_cat"] == pytest.approx(np.interp(30.0, m.k_x, m.k_tab))
    # static uplift at mid-span ~ F / k (the pantograph's own roof spring aside)
    uplift = y["wire_height"] - m.contact_vector(150.0)[2]
    assert uplift == pytest.approx(y["contact_force"] / y["k_cat"], rel=0.01)


def test_two_runs_are_bit_identical():
    def run():
        p = make_fe_plant(model="thesis-2mass", catenary="fe:SYT 7.0/9.8", catenary_params=SHORT,
                          speed_kmh=250.0, substeps=2)
        return [p.step([10.0 * math.sin(0.01 * k)]) for k in range(300)]
    assert run() == run()


def test_the_control_force_acts_on_the_frame_within_the_limits():
    plant = make_fe_plant(model="en50318-2mass", catenary="fe:en50318", catenary_params=SHORT,
                          speed_kmh=0.0, x0=150.0, actuator="frame",
                          actuator_params={"bandwidth_hz": math.inf})  # the limits, not the 10 Hz filter
    names = [n for n, _ in plant.measurements]
    lo, hi = plant.controls[0][2:]
    y = dict(zip(names, plant.step([1e9])))
    assert y["control_force"] == hi
    # statically, 20 N more at the frame is 20 N more at the contact (less the roof spring's share)
    st = plant.stepper
    st.static(150.0, 0.0, plant.forces(0.0, 20.0))
    assert st.F == pytest.approx(140.0 - plant.chain.stiffness[0] * st.q[0], rel=1e-9)
    # the roof spring (50 N/m) takes k2 times the frame's rise, about the wire's static uplift F / k(x)
    assert st.F == pytest.approx(140.0 - 50.0 * 140.0 / plant.model.k_at(150.0), rel=0.01)
    plant.reset()
    forces = [dict(zip(names, plant.step([20.0])))["contact_force"] for _ in range(400)]
    assert max(forces) > 135.0 and np.mean(forces) > 125.0  # the frame pushes the head into the wire
    none = make_fe_plant(model="en50318-2mass", catenary="fe:en50318", catenary_params=SHORT,
                         speed_kmh=0.0, x0=150.0, actuator="none")
    assert none.controls[0][2:] == (0.0, 0.0)
    assert dict(zip(names, none.step([50.0])))["control_force"] == 0.0


@pytest.mark.parametrize("kwargs, words", [
    ({"catenary": "fe:nowhere"}, ["fe:en50318", "fe:SYT 15/15"]),
    ({"catenary_params": {"bogus": 1.0}}, ["bogus", "element_size"]),
    ({"catenary_params": {"spans": 2}}, ["spans"]),
    ({"model": "thesis-3mass"}, ["modal", "thesis-2mass"]),
    ({"actuator_params": {"tau": 0.1}}, ["actuator_params"]),
    ({"actuator": "pneumatic"}, ["none", "frame", "head", "air-spring"]),
    ({"actuator": "air-spring", "actuator_params": {"bandwidth_hz": 5.0}}, ["bandwidth_hz", "valve_hz"]),
    ({"actuator": "none", "actuator_params": {"rate": 5.0}}, ["actuator_params", "valve_hz"]),
    ({"x0": 700.0}, ["x0"]),
    ({"speed_kmh": None}, ["speed"]),
])
def test_factory_errors_say_what_is_not_supported(kwargs, words):
    args = {"model": "en50318-2mass", "catenary": "fe:en50318", "speed_kmh": 250.0, **kwargs}
    with pytest.raises(ValueError) as e:
        make_fe_plant(**args)
    for w in words:
        assert w in str(e.value)


def test_leaving_the_model_is_an_error_that_says_what_to_do():
    plant = make_fe_plant(model="en50318-2mass", catenary="fe:en50318", catenary_params=SHORT,
                          speed_kmh=300.0, x0=299.0)
    with pytest.raises(ValueError, match="spans"):
        for _ in range(100):
            plant.step([0.0])


def test_a_scenario_with_an_fe_catenary_builds_the_fe_plant():
    from plant_server.launch import build_plant
    from plant_server.config.scenario import load_scenario

    sc = load_scenario("scenarios/en50318_300.toml", ["plant.catenary_params.spans=5", "run.distance=100.0"])
    plant = build_plant(sc)
    assert isinstance(plant, FEPlant)
    assert plant.describe()["catenary"]["spans"] == 5
    assert sc.analysis.skip_spans == 4


def test_newmark_constants_are_the_average_acceleration_rule():
    a0, a1, a2, a3, a4, a5 = newmark_constants(1e-3)
    assert (a0, a1, a2, a3, a4, a5) == (4e6, 2e3, 4e3, 1.0, 1.0, 0.0)


def test_a_speed_profile_is_followed_and_its_aero_force_reported():
    plant = make_fe_plant(model="thesis-2mass", catenary="fe:SYT 15/15", catenary_params=SHORT,
                          speed_profile=[[0.0, 100.0], [1.0, 200.0]], x0=10.0)
    names = [n for n, _ in plant.measurements]
    for _ in range(200):
        y = dict(zip(names, plant.step([0.0])))
    assert y["x"] == pytest.approx(plant.speed.position(0.2))
    assert y["v"] == pytest.approx(120.0 / 3.6)
    assert y["aero_force"] == pytest.approx(plant.chain.aero(120.0 / 3.6))
    assert 0.0 < y["contact_force"] < 300.0
