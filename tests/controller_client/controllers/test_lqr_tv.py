"""lqr-tv: the Riccati sweep against the infinite-horizon LQR, its periodic table, stability
over a span, the per-step lookup, and a run."""
import copy

import numpy as np
import pytest

from controller_client.design.model import StateReader

from tests.controller_client.ctl_helpers import plant, run, stats, welcome_for
from controller_client.controllers import make_controller
from controller_client.controllers.lqr import LQR
from controller_client.controllers.lqr_tv import LQRTimeVarying
from scipy.linalg import expm


def flat_model(p):
    d = copy.deepcopy(p.describe())
    d["catenary"]["k"] = [d["linear_model"]["operating_point"]["k_cat"]] * len(d["catenary"]["k"])
    return d


@pytest.fixture(scope="module")
def both():
    p = plant("frame")
    w = welcome_for(p)
    lqr, tv = LQR(), LQRTimeVarying()
    lqr.reset(w)
    tv.reset(w)
    return p, lqr, tv


def test_constant_stiffness_equals_lqr_away_from_the_horizon_end():
    """S_f = 0, so the gains fade to 0 at the horizon's end; a span and more before it they
    equal the LQR gains to 1e-6."""
    p = plant("frame")
    lqr = LQR()
    lqr.design(p.describe())
    tv = LQRTimeVarying(terminal="zero")
    tv.design(flat_model(p))
    err = np.max(np.abs(tv.Ktab - lqr.K[0])) / np.max(np.abs(lqr.K))
    assert err <= 1e-6
    T = tv.spans * tv.span / tv.speed
    assert np.max(np.abs(tv.sol.sol(T))) < 1e-9 * np.max(np.abs(lqr.S))  # P(T) = S_f = 0: the fade
    assert np.max(np.abs(tv.sol.sol(T - 0.02))) < 0.5 * np.max(np.abs(lqr.S))


def test_constant_stiffness_with_care_terminal_is_a_fixed_point():
    p = plant("frame")
    lqr = LQR()
    lqr.design(p.describe())
    tv = LQRTimeVarying()
    tv.design(flat_model(p))
    assert np.max(np.abs(tv.Ktab - lqr.K[0])) <= 1e-6 * np.max(np.abs(lqr.K))


def test_gains_follow_the_stiffness(both):
    """G1 (z_frame) follows k(x) over the span: it varies by more than 5 % of |K| (measured 7.6 %),
    in step with k(x) (correlation 0.80). Before the catenary's damper, which damps the head on
    the wire whatever k is, G1 and G2 both varied by more than 10 %; G2 now varies by 2.8 %."""
    p, lqr, tv = both
    K = tv.Ktab
    spread = (K.max(0) - K.min(0)) / np.max(np.abs(lqr.K))
    assert spread[0] > 0.05 and spread[1] > 0.01
    d = p.describe()["catenary"]
    k = np.interp(tv.xs, d["x"], d["k"])
    assert np.corrcoef(k, K[:, 0])[0, 1] > 0.7
    assert np.all(K.min(0) <= lqr.K[0] + 1e-9) and np.all(K.max(0) >= lqr.K[0] - 1e-9)
    n = tv.lp.n
    P = tv.sol.sol(0.0).reshape(n, n)
    assert np.max(np.abs(P - P.T)) <= 1e-8 * np.max(np.abs(P))
    # the kept span is periodic: its gains at x = 0 and one span later agree
    K_next = np.linalg.inv(tv.R) @ tv.lp.B.T @ tv.sol.sol(tv.span / tv.speed).reshape(n, n)
    assert np.max(np.abs(K_next[0] - K[0])) <= 1e-4 * np.max(np.abs(K))


def test_closed_loop_is_stable_over_a_span(both):
    """Floquet: the product of the sampled closed-loop matrices over one span, with the plant
    at the local stiffness and the tabulated gains, has all multipliers inside the unit circle."""
    p, lqr, tv = both
    lp = tv.lp
    span, x, k = tv.span, np.array(p.describe()["catenary"]["x"]), np.array(p.describe()["catenary"]["k"])
    steps = int(round(span / tv.speed / p.dt))
    xi = np.arange(steps) * tv.speed * p.dt
    n = lp.n
    M = np.zeros((steps, n + 1, n + 1))  # ZOH of every step at once: expm of [[A, B], [0, 0]] dt
    M[:, :n, :n] = [lp.A_at(float(kk)) * p.dt for kk in np.interp(xi, x, k)]
    M[:, :n, n] = lp.B[:, 0] * p.dt
    E = expm(M)
    Phi = np.eye(n)
    for i in range(steps):
        Phi = (E[i, :n, :n] - np.outer(E[i, :n, n], tv.gains_at(xi[i]))) @ Phi
    assert np.max(np.abs(np.linalg.eigvals(Phi))) < 1.0


def test_lookup_by_position(both):
    p, lqr, tv = both
    names = [n for n, _ in p.measurements]
    y = list(np.random.default_rng(3).normal(size=len(names)) * 1e-3)
    w = welcome_for(p)
    tv.reset(w)
    mirror = StateReader(tv.lp, w)  # reads the same samples as tv's own: the same states
    for pos in (0.0, 10.3, 64.99, 65.0 * 7 + 31.2):
        y[names.index("x")] = pos
        xstate = mirror(y)
        assert tv(0, y)[0] == pytest.approx(-float(tv.gains_at(pos) @ xstate), rel=1e-9)
    assert np.allclose(tv.gains_at(0.0), tv.Ktab[0]) and np.allclose(tv.gains_at(tv.xs[5]), tv.Ktab[5])


def test_bad_params():
    with pytest.raises(ValueError):
        LQRTimeVarying(terminal="free")
    with pytest.raises(ValueError):
        LQRTimeVarying(spans=1)


def test_lqr_tv_run_meets_the_lqr_target():
    """The lqr target (test_lqr.py): beats passive, a third off the band below 4 Hz."""
    p = plant("frame")
    Y0 = run(p, make_controller("passive"))[0]
    Y = run(p, make_controller("lqr-tv"))[0]
    s0, s = stats(p, Y0), stats(p, Y)
    assert s["std"] <= 0.95 * s0["std"] and s["loss_pct"] <= s0["loss_pct"]
    assert stats(p, Y, filter_hz=4.0)["std"] <= 2.0 / 3.0 * stats(p, Y0, filter_hz=4.0)["std"]
