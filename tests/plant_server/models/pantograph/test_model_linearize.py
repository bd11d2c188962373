"""The linear model (assembled from M, C, K) against finite differences of the nonlinear
right-hand side, and the modal catenary mass of the 3-mass model against hand-built
matrices."""

import math

import numpy as np
import pytest
import scipy.linalg

from plant_server.models.pantograph.dynamics import evaluate, rhs
from plant_server.plants.lumped import make_plant

MODELS = ["en50318-2mass", "thesis-2mass", "thesis-3mass", "dsa380-3mass"]
FLAT = {"alpha": 0.0, "zigzag": 0.0}  # the linearisation point: mean stiffness, no stagger


def flat_plant(model, actuator="frame", damping=0.0):
    return make_plant(model=model, catenary_params={**FLAT, "damping": damping}, speed_kmh=250.0, actuator=actuator,
                      preload=None if model in ("en50318-2mass", "dsa380-3mass") else 60.0)


def fd_jacobians(plant, eps=1e-7):
    chain, cat, speed = plant.chain, plant.catenary, plant.speed
    n = chain.n_states
    f = lambda s, u: np.array(rhs(0.3, list(s), u, chain, cat, speed))
    A = np.column_stack([(f(eps * e, 0.0) - f(-eps * e, 0.0)) / (2 * eps) for e in np.eye(n)])
    B = ((f(np.zeros(n), 1.0) - f(np.zeros(n), -1.0)) / 2.0)[:, None]
    return A, B


@pytest.mark.parametrize("model", MODELS)
def test_reference_is_an_equilibrium(model):
    plant = flat_plant(model)
    d = rhs(0.3, [0.0] * plant.chain.n_states, 0.0, plant.chain, plant.catenary, plant.speed)
    assert np.max(np.abs(d)) < 1e-12
    assert np.max(np.abs(plant.state)) < 1e-12  # reset() lands on it


@pytest.mark.parametrize("actuator", ["frame", "head", "none"])
@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("damping", [0.0, 190.0])
def test_linear_model_matches_finite_differences(model, actuator, damping):
    plant = flat_plant(model, actuator, damping)
    lin = plant.describe()["linear_model"]
    A, B = np.array(lin["A"]), np.array(lin["B"])
    A_fd, B_fd = fd_jacobians(plant)
    assert lin["states"] == list(plant.chain.state_names) and lin["inputs"] == ["force"]
    assert A == pytest.approx(A_fd, rel=1e-6, abs=1e-6 * np.abs(A).max())
    assert B == pytest.approx(B_fd, rel=1e-9, abs=1e-12)
    if actuator == "none":
        assert not B.any()


@pytest.mark.parametrize("model", MODELS)
def test_outputs_match_the_plant_measurements(model):
    plant = flat_plant(model, "head", damping=190.0)
    lin = plant.describe()["linear_model"]
    C, D = np.array(lin["C"]), np.array(lin["D"])
    names = [n for n, _ in plant.measurements]
    assert set(lin["outputs"]) <= set(names)
    # a small state and input: the plant's measurements (deviation from the operating
    # point) agree with C x + D u to first order
    rng = np.random.default_rng(1)
    x = 1e-6 * rng.standard_normal(plant.chain.n_states)
    u = 0.5
    deriv, f_c, *_ = evaluate(0.3, list(x), u, plant.chain, plant.catenary, plant.speed)
    by_name = {f"z_{b}": x[i] for i, b in enumerate(plant.chain.body_names)}
    nq = plant.chain.n_q
    by_name.update({f"vz_{b}": x[nq + i] for i, b in enumerate(plant.chain.body_names)})
    by_name.update({f"az_{b}": deriv[nq + i] for i, b in enumerate(plant.chain.body_names)})
    for name in ("roll", "z_cat"):
        if name in plant.chain.state_names:
            j = plant.chain.state_names.index(name)
            by_name[name], by_name[plant.chain.state_names[nq + j]] = x[j], x[nq + j]
    by_name["contact_force"] = f_c - lin["operating_point"]["contact_force"]
    by_name["control_force"] = u
    y = C @ x + D[:, 0] * u
    for i, name in enumerate(lin["outputs"]):
        assert y[i] == pytest.approx(by_name[name], rel=1e-6, abs=1e-9), name


def test_three_mass_lowest_eigenfrequency_is_0p80_hz():
    plant = flat_plant("thesis-3mass")
    d = plant.describe()
    lam = scipy.linalg.eig(np.array(d["linear_model"]["A"]), right=False)
    osc = lam[lam.imag > 0]
    low = osc[np.argmin(np.abs(osc))]
    assert abs(low) / (2 * math.pi) == pytest.approx(0.80, rel=1e-9)

    # the same from matrices built here: frame, head, roll, modal mass (thesis-2mass values)
    m1, k1, c1, m2, k2, c2, j1, b, kc, k0 = 7.2, 4200.0, 10.0, 15.0, 50.0, 90.0, 1.0, 0.3, 50000.0, 2000.0
    mc, cc, ccon = (d["modal_catenary"][k] for k in ("m_c", "c_c", "c_contact"))
    assert ccon == 10.0

    def state_matrix(M, C, K):
        Minv = np.linalg.inv(M)
        n = len(M)
        return np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ K, -Minv @ C]])

    def lowest(A):
        lam = scipy.linalg.eig(A, right=False)
        lam = lam[lam.imag > 0]
        low = lam[np.argmin(np.abs(lam))]
        return abs(low) / (2 * math.pi), -low.real / abs(low)

    # head - m_c: the contact element (kc, ccon) in series with the wire's local stiffness k_w
    # (analytic default 5 k0; no catenary damper here), folded to first order: kl, cl;
    # m_c - ground: k_g = k0 k_w / (k_w - k0) (in series with k_w: k0)
    kw = 5.0 * k0
    kl, cl = kc * kw / (kc + kw), ccon * (kw / (kw + kc)) ** 2
    kg = k0 * kw / (kw - k0)
    M = np.diag([m2, m1, j1, mc])
    K = np.array([[k2 + k1, -k1, 0, 0], [-k1, k1 + kl, 0, -kl], [0, 0, k1 * b * b, 0], [0, -kl, 0, kl + kg]])
    C = np.array([[c2 + c1, -c1, 0, 0], [-c1, c1 + cl, 0, -cl], [0, 0, c1 * b * b, 0],
                  [0, -cl, 0, cl + cc]])
    f3, zeta3 = lowest(state_matrix(M, C, K))
    assert f3 == pytest.approx(0.80, rel=1e-9)
    # the damper keeps the damping ratio the two-mass system (catenary as a spring) had
    # (catenary as a spring, no catenary damper on the analytic catenary; the contact damper
    # in series with it: ccon (k0 / (k0 + kc))^2)
    ks = k0 * kc / (k0 + kc)
    cs = ccon * (k0 / (k0 + kc)) ** 2
    M2 = np.diag([m2, m1, j1])
    K2 = np.array([[k2 + k1, -k1, 0], [-k1, k1 + ks, 0], [0, 0, k1 * b * b]])
    C2 = np.array([[c2 + c1, -c1, 0], [-c1, c1 + cs, 0], [0, 0, c1 * b * b]])
    f2, zeta2 = lowest(state_matrix(M2, C2, K2))
    assert f2 > 1.2  # the massless catenary puts it much higher
    assert zeta3 == pytest.approx(zeta2, rel=1e-9)


def test_three_mass_target_and_explicit_mass_are_overridable():
    plant = make_plant(model="thesis-3mass", catenary_params=FLAT, speed_kmh=250.0,
                       overrides={"catenary_mode_hz": 0.9})
    lam = np.linalg.eigvals(np.array(plant.describe()["linear_model"]["A"]))
    lam = lam[lam.imag > 0]
    assert np.abs(lam).min() / (2 * math.pi) == pytest.approx(0.9, rel=1e-9)
    fixed = make_plant(model="thesis-3mass", speed_kmh=250.0, overrides={"m_c": 30.0, "c_c": 50.0})
    assert fixed.describe()["modal_catenary"]["m_c"] == 30.0
    with pytest.raises(ValueError, match="below"):
        make_plant(model="thesis-3mass", speed_kmh=250.0, overrides={"catenary_mode_hz": 5.0})
