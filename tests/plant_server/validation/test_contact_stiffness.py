"""The penalty contact spring must not decide the result (issue 22, item 1).

Truths: the finite-element plant, whose head meets a real wire, is insensitive to the contact
stiffness (fe:SYT 15/15, 250 km/h: 30.1 / 29.5 / 28.5 N at 25 / 50 / 100 kN/m: `python -m
plant_server.validation.contact --fe --speeds 250 --catenaries "SYT 15/15"`); the lumped
models must be too. The reduced grid holds the worst case before the fix (3-mass, SYT 15/15,
250 km/h: 13.7 / 32.1 / 13.25 N, the head resonating on the contact spring against the modal
mass) and the stiffer catenary's (SYT 7.0/9.8, 250 km/h: 44.0 vs 23.0 N)."""
import math

import numpy as np
import pytest
import scipy.linalg

from plant_server.models.pantograph.chain import series, series_damping
from plant_server.models.pantograph.linearize import state_matrix
from plant_server.plants.lumped import make_plant
from plant_server.validation.contact import passive_std

STIFFNESSES = (25000.0, 50000.0, 100000.0)


@pytest.mark.slow
@pytest.mark.parametrize("model", ["thesis-2mass", "thesis-3mass"])
@pytest.mark.parametrize("catenary", ["SYT 7.0/9.8", "SYT 15/15"])
def test_passive_std_within_10_percent_over_25_to_100_kn_per_m(model, catenary):
    stds = [passive_std(model, catenary, 250.0, k, spans=4) for k in STIFFNESSES]
    ref = stds[1]
    assert max(abs(s - ref) / ref for s in stds) <= 0.10, stds


def vertical_modes(chain):
    """(f [Hz], zeta) of the oscillatory modes of the vertical dof only (no roll)."""
    lam = np.linalg.eigvals(state_matrix(chain)[0])
    lam = lam[lam.imag > 0]
    return [(abs(l) / (2 * math.pi), -l.real / abs(l)) for l in lam]


@pytest.mark.parametrize("kc", STIFFNESSES)
def test_no_lightly_damped_head_mode_on_the_contact_spring(kc):
    """Before: head (7.2 kg) on k_c against the modal mass, ~14 Hz, zeta ~0.01. Now the link
    is k_c in series with the wire's k_w and damper: no mode above 5 Hz except the head roll
    (decoupled without stagger) damped below 0.15."""
    p = make_plant(model="thesis-3mass", catenary="SYT 15/15", speed_kmh=250.0, actuator="none",
                   overrides={"contact_stiffness": kc})
    roll_hz = math.sqrt(p.chain.k_roll / p.chain.j_roll) / (2 * math.pi)
    for f, z in vertical_modes(p.chain):
        if f > 5.0 and abs(f - roll_hz) > 0.05:
            assert z > 0.15, (f, z)


def test_the_link_is_the_series_of_contact_and_wire():
    """k_link = k_c k_w / (k_c + k_w), c_link = (k_c^2 c_cat + k_w^2 c_contact) / (k_c + k_w)^2,
    k_w = 6 T / a (SYT 15/15: T = 15 kN, 7 droppers in 65 m); the static stiffness the head
    meets is k(x) in series with k_c, as on the 2-mass model."""
    p = make_plant(model="thesis-3mass", catenary="SYT 15/15", speed_kmh=250.0, actuator="none")
    ch, cat = p.chain, p.catenary
    k_w = 6.0 * 15000.0 * 7 / 65.0
    assert cat.wire_stiffness == pytest.approx(k_w, rel=1e-12)
    kc, cc = 50000.0, 10.0
    assert ch.k_link == pytest.approx(kc * k_w / (kc + k_w), rel=1e-12)
    assert ch.c_link == pytest.approx((kc ** 2 * cat.damping + k_w ** 2 * cc) / (kc + k_w) ** 2, rel=1e-12)
    # static: head -> ground through k_link, then k_g = k k_w / (k_w - k)
    k = cat.k_mean
    k_g = k * k_w / (k_w - k)
    assert 1.0 / (1.0 / ch.k_link + 1.0 / k_g) == pytest.approx(series(k, kc), rel=1e-12)
    assert series_damping(k_w, kc, cat.damping, cc) == pytest.approx(ch.c_link, rel=1e-12)


def test_low_mode_frequency_and_damping_against_hand_matrices():
    """The 2-mass pantograph-catenary mode (frame and head in phase on the catenary) from M, C,
    K written here from the parameter values, against the model's state matrix."""
    p = make_plant(model="thesis-2mass", catenary="SYT 7.0/9.8", speed_kmh=250.0, actuator="none", preload=50.0)
    ch = p.chain
    m1, k1, c1, m2, k2, c2, j1, b = 7.2, 4200.0, 10.0, 15.0, 50.0, 90.0, 1.0, 0.6
    k, kc, c_cat, ccon = p.catenary.k_mean, 50000.0, p.catenary.damping, 10.0
    ks = k * kc / (k + kc)
    cs = (kc ** 2 * c_cat + k ** 2 * ccon) / (k + kc) ** 2
    M = np.diag([m2, m1, j1])
    K = np.array([[k2 + k1, -k1, 0], [-k1, k1 + ks, 0], [0, 0, k1 * b * b]])
    C = np.array([[c2 + c1, -c1, 0], [-c1, c1 + cs, 0], [0, 0, c1 * b * b]])
    # quadratic eigenproblem (M s^2 + C s + K) q = 0 in companion form
    A = np.block([[np.zeros((3, 3)), np.eye(3)], [-np.linalg.solve(M, K), -np.linalg.solve(M, C)]])
    lam = scipy.linalg.eigvals(A)
    lam = lam[lam.imag > 0]
    low = lam[np.argmin(abs(lam))]
    from plant_server.models.pantograph.modal import lowest_mode

    f, z = lowest_mode(state_matrix(ch)[0])
    assert f == pytest.approx(abs(low) / (2 * math.pi), rel=1e-9)
    assert z == pytest.approx(-low.real / abs(low), rel=1e-9)
    # and the undamped closed form of the 2x2 vertical problem, to first order in damping:
    a, d, e = (k2 + k1) / m2, (k1 + ks) / m1, k1 * k1 / (m1 * m2)
    w2 = 0.5 * (a + d) - math.sqrt(0.25 * (a - d) ** 2 + e)
    assert f == pytest.approx(math.sqrt(w2) / (2 * math.pi), rel=0.1)  # damping shifts it (zeta ~0.6)


def _std_and_share_above(t, x, force, span, skip=2, split_hz=5.0):
    from plant_server.analysis.contact import lowpass
    from plant_server.analysis.spectra import signal_band_rms

    n_spans = int(x[-1] // span)
    mask = (x >= skip * span) & (x < (n_spans - skip) * span)
    filtered = lowpass(t, force, 20.0)
    r = signal_band_rms(t, filtered, {"high": (split_hz, 20.0), "total": (1e-9, 20.0)}, mask)
    return float(np.std(filtered[mask])), (r["high"] / r["total"]) ** 2


@pytest.mark.slow
def test_three_mass_against_the_fe_plant_on_syt_15_15_at_250():
    """The 3-mass model (wire's local link) against the FE plant, same pantograph and catenary:
    std within 20 % (the criterion docs/fe-validation.md uses; before: 32.1 N against the FE's
    29.5 by luck at 50 kN/m, 13.7 / 13.25 N at 25 / 100 kN/m) and most of the variance above
    5 Hz in both (dropper passing and waves; before: the FE 74 %, the 3-mass 1 % off resonance)."""
    from plant_server.plants.fe import make_fe_plant
    from plant_server.validation.runs import run_passive

    spans = 8
    fe = make_fe_plant(model="thesis-2mass", catenary="fe:SYT 15/15", catenary_params={"spans": spans},
                       speed_kmh=250.0, actuator="none")
    r = run_passive(fe, fe.model.mesh.span * spans)
    fe_std, fe_high = _std_and_share_above(r["t"], r["x"], r["force"], fe.model.mesh.span)
    p = make_plant(model="thesis-3mass", catenary="SYT 15/15", speed_kmh=250.0, actuator="none", substeps=2)
    n = int(math.ceil(p.catenary.span * spans / p.speed.v / p.dt))
    names = [m for m, _ in p.measurements]
    rows = [p.reset()] + [p.step([0.0]) for _ in range(n)]
    x = np.array([y[names.index("x")] for y in rows])
    f = np.array([y[names.index("contact_force")] for y in rows])
    l_std, l_high = _std_and_share_above(p.dt * np.arange(n + 1), x, f, p.catenary.span)
    assert l_std == pytest.approx(fe_std, rel=0.20), (l_std, fe_std)
    assert fe_high > 0.5 and l_high > 0.5, (fe_high, l_high)
