"""Several pantographs on one FE catenary (models/fe/multi_step.py, plants/fe_group.py) against
truths from outside the coupled small system: the single-pantograph plant (one pantograph in a
group is it, bit for bit), the wave speed sqrt(T / rho) (the leading pantograph cannot feel the
trailing one before its waves arrive), scipy's solve_ivp of the coupled equations of motion, a
monolithic sparse solve of the two-contact Newmark step and of the two-contact static
equilibrium."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.integrate import solve_ivp

from plant_server.models.fe import kernel
from plant_server.models.fe.multi_step import MultiStepper
from plant_server.models.fe.params import fe_catenary_params
from plant_server.plants.fe import make_fe_plant
from plant_server.plants.groups import HasGroups

SHORT = {"spans": 5}
NEEDS_COMPILED = pytest.mark.skipif(kernel.IMPLEMENTATION != "compiled",
                                    reason="plant_server.models.fe._fekernel was not built (no C compiler)")
EN = dict(model="en50318-2mass", catenary="fe:en50318", actuator="frame")


@pytest.fixture(autouse=True)
def _private_cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("PANTOCOSIM_CACHE", str(tmp_path_factory.getbasetemp() / "fe_cache"))


def two(d: float, **kw):
    return [{"name": "lead"}, {"name": "trail", "position": float(d), **kw}]


def test_one_pantograph_in_a_group_is_the_single_pantograph_plant_bit_for_bit():
    kw = dict(**EN, catenary_params=SHORT, speed_kmh=300.0, x0=20.0, substeps=2)
    single = make_fe_plant(**kw)
    grouped = make_fe_plant(**kw, pantographs=[{"name": "lead"}])
    assert [m[0] for m in grouped.measurements] == [f"lead.{m[0]}" for m in single.measurements]
    assert [c[0] for c in grouped.controls] == ["lead.force"] and isinstance(grouped, HasGroups)
    assert grouped.groups[0].model == single.describe()
    ys, yg = single.reset(), grouped.reset()
    assert ys == yg
    for k in range(400):
        u = [80.0 * math.sin(0.03 * k)]
        ys, yg = single.step(u), grouped.step(u)
        assert ys == yg, k
    np.testing.assert_array_equal(single.support_uplifts(), grouped.support_uplifts())


def test_a_groups_model_is_what_a_single_plant_of_that_pantograph_describes():
    kw = dict(**EN, catenary_params=SHORT, speed_kmh=250.0, x0=60.0)
    plant = make_fe_plant(**kw, pantographs=two(50.0, preload=90.0, actuator="head"))
    alone = make_fe_plant(**{**kw, "x0": 10.0, "preload": 90.0, "actuator": "head"})
    assert plant.groups[1].model == alone.describe()
    assert plant.groups[1].model["x0"] == 10.0 and plant.groups[1].model["preload"] == 90.0
    d = plant.describe()
    assert d["groups"] == ["lead", "trail"] and d["pantographs"]["trail"]["position"] == 50.0
    assert "catenary" not in d["pantographs"]["trail"] and d["catenary"] == alone.describe()["catenary"]
    g = plant.groups
    assert [plant.measurements[i][0] for i in g[1].measurements][:3] == ["trail.x", "trail.v", "trail.contact_force"]
    assert g[0].controls == (0,) and g[1].controls == (1,)
    y = plant.reset()
    assert y[g[0].measurements[0]] == 60.0 and y[g[1].measurements[0]] == 10.0  # x_i = x - position_i


def test_the_leading_pantograph_feels_the_trailing_one_only_once_its_waves_can_arrive():
    """Both passive, 180 m apart at 100 km/h: the trailing pantograph's waves travel forward at
    c = sqrt(T / rho) and close on the leading one at c - v, so until d / (c - v) the leading
    pantograph's force is the single-pantograph run's (but for the static equilibrium's reach,
    2e-4 N here, and the beam's faster bending precursor); after it, it is not."""
    p = fe_catenary_params("en50318")
    c, v, d = math.sqrt(p["contact_tension"] / p["contact_mass"]), 100.0 / 3.6, 180.0
    t_c = d / (c - v)
    kw = dict(**EN, catenary_params={"spans": 8}, speed_kmh=100.0, x0=d + 10.0)
    one, both = make_fe_plant(**kw), make_fe_plant(**kw, pantographs=two(d))
    y1, y2 = one.reset(), both.reset()
    diffs = [abs(y2[2] - y1[2])]
    for _ in range(int(1.15 * t_c / one.dt)):
        y1, y2 = one.step([0.0]), both.step([0.0, 0.0])
        diffs.append(abs(y2[2] - y1[2]))
    t = np.arange(len(diffs)) * one.dt
    before, after = np.max(np.array(diffs)[t <= 0.95 * t_c]), np.max(np.array(diffs)[t > t_c])
    assert before < 0.01, before     # N, against a contact force of ~100 N
    assert after > 0.5, after        # the waves arrived: the test can tell


@pytest.mark.slow
def test_two_pantographs_5_m_apart_converge_to_solve_ivp_at_second_order():
    """The coupled equations of motion -- M u'' + C u' + K u = sum_i g_i F_i on the catenary,
    Mp q_i'' + Cp q_i' + Kp q_i = f_i - r F_i on each pantograph, F_i = max(0, kc (r q_i + pen0 -
    h0(x_i) - g_i u)) -- integrated by solve_ivp (DOP853, rtol 1e-10) on a coarse 3-span mesh
    without slack, 0.15 s at 300 km/h (the trailing pantograph's waves reach the leading one
    5 m ahead after 0.13 s): the plant's Newmark steps reach them at second order in dt."""
    def build(dt):
        return make_fe_plant(**EN, catenary_params={"spans": 3, "element_size": 2.0, "slack_droppers": 0},
                             speed_kmh=300.0, x0=70.0, dt=dt, pantographs=two(5.0))
    T = 0.15
    p = build(1e-4)
    p.reset()
    model, heads, pgs = p.model, p.stepper.heads, p.pantographs
    n = model.n
    K, M = model.K.tocsc(), model.M.tocsc()
    C = (model.alpha * M + model.beta * K).tocsc()
    m_lu = spla.splu(M)
    mp_inv = [np.linalg.inv(h.Mp) for h in heads]
    f_ext = [h.e_head * pg.chain.f_static for h, pg in zip(heads, pgs)]

    def contacts(t, u, qs):
        out = []
        for h, pg, q in zip(heads, pgs, qs):
            gi, gv, h0 = model.contact_vector(p.speed.position(t) - pg.position)
            out.append((gi, gv, max(0.0, h.kc * (float(h.r_vec(0.0) @ q) + h.pen0 - h0 - float(gv @ u[gi])))))
        return out

    def split(y):
        o, qs, qds = 2 * n, [], []
        for h in heads:
            qs.append(y[o:o + h.m])
            qds.append(y[o + h.m:o + 2 * h.m])
            o += 2 * h.m
        return y[:n], y[n:2 * n], qs, qds

    def rhs(t, y):
        u, v, qs, qds = split(y)
        fc = contacts(t, u, qs)
        load = -(C @ v) - (K @ u)
        for gi, gv, F in fc:
            np.add.at(load, gi, gv * F)
        out = [v, m_lu.solve(load)]
        for h, q, qd, f, mi, (_, _, F) in zip(heads, qs, qds, f_ext, mp_inv, fc):
            out += [qd, mi @ (f - h.r_vec(0.0) * F - h.Cp @ qd - h.Kp @ q)]
        return np.concatenate(out)

    y0 = np.concatenate([p.stepper.u, np.zeros(n)] + [a for h in heads for a in (h.q, np.zeros(h.m))])
    sol = solve_ivp(rhs, (0.0, T), y0, method="DOP853", rtol=1e-10, atol=1e-12, dense_output=True)
    assert sol.status == 0
    i_trail = p.groups[1].measurements[2]
    errors = []
    for dt in (2e-4, 1e-4):
        plant = build(dt)
        plant.reset()
        err, every = 0.0, int(round(1e-3 / dt))
        for k in range(1, int(round(T / dt)) + 1):
            y = plant.step([0.0, 0.0])
            if k % every == 0:
                u, _, qs, _ = split(sol.sol(k * dt))
                ref = [F for _, _, F in contacts(k * dt, u, qs)]
                err = max(err, abs(y[2] - ref[0]), abs(y[i_trail] - ref[1]))
        errors.append(err)
    assert errors[1] < 0.2, errors                      # N, forces of 10..150 N
    assert 3.5 < errors[0] / errors[1] < 4.5, errors    # Newmark's second order: the truth is solve_ivp's


def _monolithic(model, u, v, a, heads, xs, f_exts, slack_idx, ons, *, static=False):
    """One Newmark step (or the static equilibrium) of catenary + every pantograph + their contact
    springs as one sparse solve, slack droppers removed, for a given active set (the generalised
    test_fe_dynamic._monolithic_step)."""
    n = model.n
    K, M = model.K.tocsr(), model.M.tocsr()
    B = sp.csr_matrix((np.r_[np.ones(len(slack_idx)), -np.ones(len(slack_idx))],
                       (np.r_[model.d_up[slack_idx], model.d_cw[slack_idx]], np.r_[slack_idx, slack_idx])),
                      shape=(n, model.N0.size))
    Kc = K - model.kd * (B @ B.T)
    blocks, rhs = [], []
    if static:
        S, b = Kc, B @ model.N0
    else:
        a0, a1, a2, a3, a4, a5 = heads[0].c
        C = model.alpha * M + model.beta * K
        S = Kc + a0 * M + a1 * C
        b = M @ (a0 * u + a2 * v + a3 * a) + C @ (a1 * u + a4 * v + a5 * a) + B @ model.N0
    rhs.append(b)
    for hd, f in zip(heads, f_exts):
        if static:
            blocks.append(hd.Kp)
            rhs.append(f)
        else:
            blocks.append(hd.Sp)
            rhs.append(f + hd.Mp @ (a0 * hd.q + a2 * hd.qd + a3 * hd.qdd) + hd.Cp @ (a1 * hd.q + a4 * hd.qd + a5 * hd.qdd))
    A = sp.block_diag([S] + [sp.csr_matrix(bl) for bl in blocks]).tocsr()
    rhs = np.concatenate(rhs)
    offs = np.cumsum([n] + [hd.m for hd in heads])
    for i, (hd, x, on) in enumerate(zip(heads, xs, ons)):
        if not on:
            continue
        gi, gv, h0 = model.contact_vector(x)
        cvec = np.zeros(A.shape[0])
        cvec[gi] = -gv
        cvec[offs[i]:offs[i] + hd.m] = hd.r_vec(0.0)
        A = A + hd.kc * sp.csr_matrix(np.outer(cvec, cvec))
        rhs -= hd.kc * (hd.pen0 - h0) * cvec
    z = spla.spsolve(sp.csc_matrix(A), rhs)
    return z[:n], [z[offs[i]:offs[i] + hd.m] for i, hd in enumerate(heads)]


@pytest.mark.parametrize("compiled", [True, False])
def test_the_two_contact_step_equals_a_monolithic_solve(compiled):
    """0.2 m apart the two contact points share the wire within one step (g_i . G_j is not 0)."""
    plant = make_fe_plant(**EN, catenary_params=SHORT, speed_kmh=300.0, x0=40.0, pantographs=two(0.2))
    if not compiled:
        plant.stepper = MultiStepper(plant.model, [pg.chain for pg in plant.pantographs], plant.h,
                                     plant.model.p["slack_droppers"], compiled=False)
        plant.heads = tuple(plant.stepper.heads)
        plant.reset()
    for _ in range(300):  # into the run, droppers slack
        plant.step([30.0, -20.0])
    st = plant.stepper
    t1 = plant.t + plant.dt
    xs = [plant.speed.position(t1) - pg.position for pg in plant.pantographs]
    f_exts = [plant.heads[0].e_head * pg.chain.f_static + hd.bu * f
              for hd, pg, f in zip(plant.heads, plant.pantographs, (30.0, -20.0))]
    saved = (st.u.copy(), st.v.copy(), st.a.copy(), [(h.q.copy(), h.qd.copy(), h.qdd.copy()) for h in st.heads])
    st.step(xs, [0.0, 0.0], f_exts)
    slack_idx = np.flatnonzero(st.slack)
    ons = [h.on for h in st.heads]
    assert all(ons)
    u_new, q_new = st.u.copy(), [h.q.copy() for h in st.heads]
    (gi, gv, _), (gj, gw, _) = plant.model.contact_vector(xs[0]), plant.model.contact_vector(xs[1])
    g2 = np.zeros(plant.model.n)
    g2[gj] = gw
    assert abs(float(gv @ st.side.solve(g2)[gi])) > 0.01 * abs(float(gv @ st.kernel.G[gi]))  # coupled in the step
    u0, v0, a0, qs = saved
    for h, (q, qd, qdd) in zip(st.heads, qs):
        h.q, h.qd, h.qdd = q, qd, qdd
    u_ref, q_ref = _monolithic(plant.model, u0, v0, a0, st.heads, xs, f_exts, slack_idx, ons)
    np.testing.assert_allclose(u_new, u_ref, atol=1e-10, rtol=0)
    for qn, qr in zip(q_new, q_ref):
        np.testing.assert_allclose(qn, qr, atol=1e-10, rtol=0)


def test_static_equilibrium_with_two_pantographs_is_the_monolithic_static_solve():
    """Both preloads on the wire 20 m apart: each raises the wire under the other."""
    kw = dict(**EN, catenary_params={**SHORT, "slack_droppers": 1}, speed_kmh=250.0, x0=130.0)
    plant = make_fe_plant(**kw, pantographs=two(20.0, preload=150.0))
    y = plant.reset()
    st = plant.stepper
    xs = [130.0, 110.0]
    f_exts = [h.e_head * pg.chain.f_static for h, pg in zip(st.heads, plant.pantographs)]
    u_ref, q_ref = _monolithic(plant.model, None, None, None, st.heads, xs, f_exts, np.flatnonzero(st.slack),
                               [True, True], static=True)
    np.testing.assert_allclose(st.u, u_ref, atol=1e-10, rtol=0)
    for h, qr in zip(st.heads, q_ref):
        np.testing.assert_allclose(h.q, qr, atol=1e-10, rtol=0)
    alone = make_fe_plant(**kw).reset()
    assert abs(y[2] - alone[2]) > 0.05  # the trailing pantograph's uplift reaches the leading one's
    assert y[plant.groups[1].measurements[2]] > y[2]  # the heavier preload presses harder


@NEEDS_COMPILED
def test_compiled_and_numpy_paths_of_the_multi_step_agree_to_rounding():
    plant = make_fe_plant(**EN, catenary_params=SHORT, speed_kmh=300.0, x0=40.0, pantographs=two(1.5))
    chains = [pg.chain for pg in plant.pantographs]
    runs, slack = [], []
    for compiled in (True, False):
        st = MultiStepper(plant.model, chains, plant.h, plant.model.p["slack_droppers"], compiled=compiled)
        assert st.compiled_small == compiled
        xs = [40.0, 38.5]
        st.static(xs, [0.0, 0.0], [h.e_head * c.f_static for h, c in zip(st.heads, chains)])
        out = []
        for k in range(1, 200):
            xs = [40.0 + 300 / 3.6 * k * plant.h, 38.5 + 300 / 3.6 * k * plant.h]
            st.step(xs, [0.0, 0.0], [h.e_head * c.f_static + h.bu * 25.0 for h, c in zip(st.heads, chains)])
            out.append([h.F for h in st.heads])
            slack.append(st.slack.copy())
        runs.append(np.array(out))
    np.testing.assert_allclose(runs[0], runs[1], rtol=0, atol=1e-8)
    assert all(np.array_equal(a, b) for a, b in zip(slack[:199], slack[199:]))  # the same active sets
    assert any(s.any() for s in slack)  # droppers went slack on the way


@pytest.mark.parametrize("pantographs, words", [
    ([{"name": "lead"}, {"name": "lead", "position": 10.0}], "names two pantographs"),
    ([{"name": "lead", "position": 5.0}], "leading"),
    ([{"name": "lead"}, {"name": "trail", "position": 0.0}], "must be more than"),
    ([{"name": "lead.x"}], "group"),
    ([{"name": "lead"}, {"name": "trail", "position": 10.0, "speed": 3}], "unknown key"),
    ([{"name": "lead"}, {"name": "trail", "position": 100.0}], "x0 (run.x0) >= 100"),
    ([{"name": "lead"}, {"name": "trail", "position": 10.0, "actuator": "air-spring",
       "actuator_params": {"valve_hz": -1.0}}], "pantograph 'trail': actuator parameter 'valve_hz'"),
    ([{"name": "lead"}, {"name": "trail", "position": 10.0, "actuator": "pneumatic"}], "pantograph 'trail'"),
])
def test_bad_pantographs_say_what_and_which(pantographs, words):
    with pytest.raises(ValueError, match=None) as e:
        make_fe_plant(**EN, catenary_params=SHORT, speed_kmh=250.0, x0=20.0, pantographs=pantographs)
    assert words in str(e.value)


@NEEDS_COMPILED
def test_a_pantograph_pulled_down_loses_contact_alone_the_same_in_c_and_numpy():
    runs = []
    for compiled in (True, False):
        plant = make_fe_plant(**EN, catenary_params=SHORT, speed_kmh=250.0, x0=40.0, pantographs=two(3.0))
        plant.stepper = MultiStepper(plant.model, [pg.chain for pg in plant.pantographs], plant.h,
                                     plant.model.p["slack_droppers"], compiled=compiled)
        plant.heads = tuple(plant.stepper.heads)
        plant.reset()
        lead, trail = (g.measurements[3] for g in plant.groups)  # in_contact
        rows = [plant.step([0.0, -600.0 if 50 <= k < 90 else 0.0]) for k in range(450)]
        runs.append(np.array(rows))
        assert min(r[lead] for r in rows[:300]) == 1.0            # the leading one stays on the wire
        assert any(r[trail] == 0.0 for r in rows[100:300])       # the trailing one leaves it
        assert all(r[trail] == 1.0 for r in rows[400:])          # and lands again
    forces = [g.measurements[2] for g in plant.groups]
    contact = [g.measurements[3] for g in plant.groups]
    np.testing.assert_array_equal(runs[0][:, contact], runs[1][:, contact])  # the same steps in and out of contact
    np.testing.assert_allclose(runs[0][:, forces], runs[1][:, forces], rtol=0, atol=1e-6)  # N


@NEEDS_COMPILED
def test_rolling_heads_on_their_stops_the_same_in_c_and_numpy():
    """thesis-2mass (a rolling head: two stop units each) driven onto its stops, 2 m apart."""
    runs = []
    for compiled in (True, False):
        plant = make_fe_plant(model="thesis-2mass", catenary="fe:SYT 15/15", catenary_params={"spans": 4},
                              speed_kmh=250.0, actuator="head", x0=40.0, pantographs=two(2.0))
        plant.stepper = MultiStepper(plant.model, [pg.chain for pg in plant.pantographs], plant.h,
                                     plant.model.p["slack_droppers"], compiled=compiled)
        plant.heads = tuple(plant.stepper.heads)
        plant.reset()
        assert all(len(h.stops) == 2 for h in plant.heads)
        runs.append(np.array([plant.step([600.0 * math.sin(0.05 * k), -600.0 * math.sin(0.05 * k)])
                              for k in range(400)]))
    names = [m[0] for m in plant.groups[0].model["measurements"]]
    stops = [g.measurements[names.index("stop_force")] for g in plant.groups]
    assert all((runs[0][:, i] != 0.0).sum() > 100 for i in stops)  # both on their stops for a while
    np.testing.assert_array_equal(runs[0][:, stops] != 0.0, runs[1][:, stops] != 0.0)
    np.testing.assert_allclose(runs[0], runs[1], rtol=0, atol=1e-7)
