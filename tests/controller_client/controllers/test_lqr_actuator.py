"""lqr-actuator: the augmented design and its Kalman estimator, against the LQR that ignores
the actuator, on the plant's air spring (3 poles, 50-160 N total, 500 N/s valve rate)."""
import numpy as np
import pytest

from tests.controller_client.ctl_helpers import plant, run, run_with_history, stats, welcome_for
from controller_client.controllers import make_controller
from controller_client.controllers.lqr import LQR
from controller_client.controllers.lqr_actuator import LQRActuator
from controller_client.design.lq import augment_with_actuator


@pytest.fixture(scope="module")
def designed():
    p = plant("air-spring")
    w = welcome_for(p)
    c = LQRActuator()
    c.reset(w)
    return p, w, c


def full_loop_matrix(c):
    """Closed loop of the sampled augmented plant with the controller as implemented
    (estimator in current form, law on measured mechanical states + estimated actuator
    states), unsaturated: state [x_k, xhat_k-1, r_k-1]."""
    N, n = c.Ad.shape[0], c.n
    Ka = c.K[0, n:]

    def step(z):
        x, xh, r = z[:N], z[N:2 * N], z[2 * N]
        pred = c.Ad @ xh + c.Bd[:, 0] * r
        xh = pred + c.M @ (c.Cm @ x - c.Cm @ pred)
        r = -(c.K[0, :n] @ x[:n] + Ka @ xh[n:])
        return np.r_[c.Ad @ x + c.Bd[:, 0] * r, xh, r]

    I = np.eye(2 * N + 1)
    return np.column_stack([step(I[:, j]) for j in range(2 * N + 1)])


def test_ideal_actuator_gives_the_lqr_gains():
    """Without a declared bandwidth the ideal actuator has no dynamics: lqr-actuator is lqr at the
    same weight; with one (the default 10 Hz) it designs on the plant and the low-pass in series."""
    w = welcome_for(plant("frame"))
    a, b = LQRActuator(r=0.1), LQR(r=0.1)
    a.reset(w)
    b.reset(w)
    assert a.na == 0 and np.allclose(a.K, b.K, rtol=1e-12)
    c = LQRActuator()
    c.reset(welcome_for(plant("frame", bandwidth_hz=10.0)))
    assert c.na == 2 and c.K.shape == (1, c.lp.n + 2) and np.max(c.E.real) < 0


def test_design_estimator_and_full_loop_are_stable(designed):
    p, w, c = designed
    assert c.na == 3 and c.K.shape == (1, c.lp.n + 3) and c.measures_delivered
    assert np.max(c.E.real) < 0
    assert np.max(np.abs(c.E_est)) < 1.0
    assert np.max(np.abs(np.linalg.eigvals(full_loop_matrix(c)))) < 1.0


def test_lqr_ignoring_the_actuator_is_unstable_with_it_at_the_ideal_weight(designed):
    """At r = 0.03 (what lqr takes for an ideal actuator) the LQR designed without the air
    spring's dynamics is unstable with them; lqr's default weight, chosen with those dynamics in
    its predicted loop (design/effort.py), is stable with them."""
    p, w, c = designed
    A, B, _ = augment_with_actuator(c.lp.A, c.lp.B, c.act)
    for params, unstable in (({"r": 0.03}, True), ({}, False)):
        naive = LQR(**params)
        naive.reset(w)
        K = np.r_[naive.K[0], np.zeros(3)]
        growth = np.max(np.linalg.eigvals(A - np.outer(B, K)).real)
        assert growth > 0.5 if unstable else growth < 0.0  # 1/s


def test_requests_respect_the_range_and_the_rate(designed):
    p, w, c = designed
    Y, U = run(p, c, spans=2, welcome=w)
    assert U.min() >= -10.0 and U.max() <= 100.0
    assert np.max(np.abs(np.diff(np.r_[0.0, U[:, 0]]))) <= 500.0 * p.dt + 1e-9
    names = [n for n, _ in p.measurements]
    assert Y[:, names.index("actuator_rate_limited")].max() == 0.0  # the valve never hits its limit


def test_estimator_tracks_the_actuator_states(designed):
    """Against the plant's own actuator states (the realisation is the plant's)."""
    p, w, c = designed
    est, true = [], []

    class Spy:
        def reset(self, welcome):
            c.reset(welcome)

        def __call__(self, k, y):
            u = c(k, y)
            est.append(c.xhat[c.n:].copy())
            true.append(np.array(p.state[-3:]))
            return u

    run(p, Spy(), spans=2, welcome=w)
    est, true = np.array(est), np.array(true)
    for j in range(3):  # act_valve [N], act_force [N], act_force_rate [N/s]
        assert np.sqrt(np.mean((est[:, j] - true[:, j]) ** 2)) < 0.05 * np.std(true[:, j]) + 1e-3


def test_warm_start_is_bumpless(designed):
    p, w, c = designed
    a = LQRActuator()
    a.reset(w)
    y, hist, us = run_with_history(p, a, 1500)
    b = LQRActuator()
    b.reset(w)
    # the row of step 1500 itself is left for __call__; a span of rows (936 at 250 km/h), as
    # run.swap_history's 2 s give, fills the operating point's running mean (design/mean_tracker.py)
    b.warm_start(1500, hist[-1000:])
    step = np.max(np.abs(np.diff(us[-300:])))
    assert abs(b(1500, y)[0] - a(1500, y)[0]) <= 0.2 * step


def saturated(p, Y) -> float:
    """Share of the run with the air spring saturated."""
    return float(Y[:, [n for n, _ in p.measurements].index("actuator_saturated")].mean())


def test_lqr_actuator_beats_passive_and_the_naive_lqr_at_250():
    """2-mass model, air spring, 250 km/h. The default weight keeps the request off the range's
    limits and beats passive (measured 3.8 %; the std here is mostly the dropper passings, above
    the valve's 3 Hz). Like with like at the ideal actuator's weight r = 0.03, the design with
    the actuator beats the one without it by more than 5 % (measured 7.2 % against 0.5 %; the
    naive request sits at a limit for half the run)."""
    p = plant("air-spring")
    s0 = stats(p, run(p, make_controller("passive"))[0])
    Y, _ = run(p, make_controller("lqr-actuator"))
    s = stats(p, Y)
    assert s["std"] < s0["std"] and s["loss_pct"] <= s0["loss_pct"] and saturated(p, Y) == 0.0
    s_act = stats(p, run(p, make_controller("lqr-actuator", {"r": 0.03}))[0])
    Yn, _ = run(p, make_controller("lqr", {"r": 0.03}))
    assert stats(p, Yn)["std"] > 1.05 * s_act["std"] and saturated(p, Yn) > 0.3


@pytest.mark.slow
@pytest.mark.parametrize("speed", [200.0, 300.0])
def test_lqr_actuator_at_200_and_300(speed):
    p = plant("air-spring", speed_kmh=speed)
    s0 = stats(p, run(p, make_controller("passive"))[0])
    s = stats(p, run(p, make_controller("lqr-actuator"))[0])
    assert s["std"] < s0["std"] and s["loss_pct"] <= s0["loss_pct"]
    s_act = stats(p, run(p, make_controller("lqr-actuator", {"r": 0.03}))[0])
    s_naive = stats(p, run(p, make_controller("lqr", {"r": 0.03}))[0])
    assert s_naive["std"] > s_act["std"]


@pytest.mark.slow
def test_on_the_3mass_model_lqr_actuator_beats_passive_and_the_naive_lqr_at_every_speed():
    """Thesis ch. 9: the 3-mass model through the air spring. At its default weight lqr-actuator
    beats passive at 200, 250 and 300 km/h without saturating (measured about the operating
    point, design/mean_tracker.py: +1.9 / +2.7 / +2.2 %: most of the passive variance is above the
    valve's 3 Hz). Pushed hard (r = 0.03), the LQR designed without the actuator sits at the
    valve's limits and is no better than passive, while the one designed through it stays better
    by more than 5 points (measured +8.2 / +7.8 / +9.2 % against -22.7 / +1.7 / -0.5 %; before
    the operating point, when both moved the mean force, -23.9 / -5.9 / -3.6 %). At moderate weights the naive design
    is not worse (same r as the default: +7.6 / +7.5 / +5.0 %): the actuator model pays off
    where the range binds, docs/control-study.md."""
    reduction, strong, naive = [], [], []
    for speed in (200.0, 250.0, 300.0):
        p = plant("air-spring", model="thesis-3mass", speed_kmh=speed)
        s0 = stats(p, run(p, make_controller("passive"))[0])
        Y, _ = run(p, make_controller("lqr-actuator"))
        s = stats(p, Y)
        assert s["loss_pct"] <= s0["loss_pct"] and saturated(p, Y) == 0.0
        reduction.append(100 * (1 - s["std"] / s0["std"]))
        strong.append(100 * (1 - stats(p, run(p, make_controller("lqr-actuator", {"r": 0.03}))[0])["std"] / s0["std"]))
        naive.append(100 * (1 - stats(p, run(p, make_controller("lqr", {"r": 0.03}))[0])["std"] / s0["std"]))
    assert min(reduction) > 1.0, reduction
    assert all(a > 0.0 and a > b + 5.0 for a, b in zip(strong, naive)), (strong, naive)
