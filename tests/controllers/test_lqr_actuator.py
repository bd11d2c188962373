"""lqr-actuator: the augmented design and its Kalman estimator, against the LQR that ignores
the actuator, on a stand-in air spring (ctl_helpers.AirSpringPlant: 3 poles, 50-160 N)."""
import numpy as np
import pytest

from ctl_helpers import AirSpringPlant, make_plant, plant, run, stats, welcome_for
from controller_client.controllers import make_controller
from controller_client.controllers.lqr import LQR
from controller_client.controllers.lqr_actuator import LQRActuator
from controller_client.design import augment_with_actuator


def air(speed_kmh=250.0):
    return AirSpringPlant(plant("frame", speed_kmh=speed_kmh))


@pytest.fixture(scope="module")
def designed():
    p = air()
    w = welcome_for(p)
    c = LQRActuator()
    c.reset(w)
    return p, w, c


def full_loop_matrix(c):
    """Closed loop of the sampled augmented plant with the controller as implemented
    (estimator in current form, law on measured mechanical states + estimated actuator
    states), unsaturated: state [x_k, xhat_k-1, r_k-1]."""
    N, n = c.Ad.shape[0], c.n
    Cm = c.Cm
    Sa = np.hstack([np.zeros((c.na, n)), np.eye(c.na)])
    K = c.K[0]
    Km, Ka = K[:n], K[n:]

    def step(z):
        x, xh, r = z[:N], z[N:2 * N], z[2 * N]
        pred = c.Ad @ xh + c.Bd[:, 0] * r
        xh = pred + c.M @ (Cm @ x - Cm @ pred)
        r = -(Km @ (Cm @ x) + Ka @ (Sa @ xh))
        return np.r_[c.Ad @ x + c.Bd[:, 0] * r, xh, r]

    I = np.eye(2 * N + 1)
    return np.column_stack([step(I[:, j]) for j in range(2 * N + 1)])


def test_ideal_actuator_gives_the_lqr_gains():
    w = welcome_for(plant("frame"))
    a, b = LQRActuator(), LQR()
    a.reset(w)
    b.reset(w)
    assert np.allclose(a.K, b.K, rtol=1e-12)


def test_design_estimator_and_full_loop_are_stable(designed):
    p, w, c = designed
    assert c.na == 3 and c.K.shape == (1, c.lp.n + 3)
    assert np.max(c.E.real) < 0
    assert np.max(np.abs(c.E_est)) < 1.0
    rho = np.max(np.abs(np.linalg.eigvals(full_loop_matrix(c))))
    assert rho < 1.0


def test_lqr_ignoring_the_actuator_is_unstable_with_it(designed):
    p, w, c = designed
    naive = LQR()
    naive.reset(w)
    A, B, _ = augment_with_actuator(c.lp.A, c.lp.B, c.act)
    K = np.r_[naive.K[0], np.zeros(3)]
    assert np.max(np.linalg.eigvals(A - np.outer(B, K)).real) > 1.0  # 1/s


def test_requests_respect_the_range_and_the_rate(designed):
    p, w, c = designed
    Y, U = run(p, c, spans=3, welcome=w)
    assert U.min() >= 50.0 and U.max() <= 160.0
    assert np.max(np.abs(np.diff(np.r_[60.0, U[:, 0]]))) <= 2000.0 * p.dt + 1e-9


def test_estimator_tracks_the_delivered_force(designed):
    p, w, c = designed
    est = []

    class Spy:
        def reset(self, welcome):
            c.reset(welcome)

        def __call__(self, k, y):
            u = c(k, y)
            est.append(float(c.Ca[0] @ c.xhat[c.n:]))
            return u

    run(p, Spy(), spans=3, welcome=w)
    delivered = np.array(p.delivered) - p.offset
    # xhat_k estimates the actuator state at t_k; delivered[k] is the mean over [t_k, t_k+1)
    err = np.array(est[1:]) - delivered[:-1]
    assert np.sqrt(np.mean(err ** 2)) < 0.1 * np.std(delivered) + 0.5


def test_warm_start_is_bumpless(designed):
    p, w, c = designed
    a = LQRActuator()
    a.reset(w)
    y, hist, us = p.reset(), [], []
    for k in range(1500):
        u = a(k, y)
        us.append(u[0])
        y = p.step(u)
        hist.append([k + 1, *y])
    b = LQRActuator()
    b.reset(w)
    b.warm_start(1500, hist[-100:])  # the row of step 1500 itself is left for __call__
    step = np.max(np.abs(np.diff(us[-300:])))
    assert abs(b(1500, y)[0] - a(1500, y)[0]) <= 3 * step


def test_lqr_actuator_beats_passive_and_the_naive_lqr_at_250():
    p = air()
    s0 = stats(p, run(p, make_controller("passive"), welcome=welcome_for(plant("frame")), step=p.base.step)[0])
    w = welcome_for(p)
    s_act = stats(p, run(p, make_controller("lqr-actuator"), welcome=w)[0])
    s_naive = stats(p, run(p, make_controller("lqr"), welcome=w)[0])
    assert s_act["std"] < 0.9 * s0["std"] and s_act["loss_pct"] <= s0["loss_pct"]
    assert s_naive["std"] > 1.2 * s_act["std"]


@pytest.mark.slow
@pytest.mark.parametrize("speed", [200.0, 300.0])
def test_lqr_actuator_reduces_the_std_at_200_and_300(speed):
    base = plant("frame", speed_kmh=speed)
    p = AirSpringPlant(base)
    s0 = stats(base, run(base, make_controller("passive"))[0])
    Y, U = run(p, make_controller("lqr-actuator"), welcome=welcome_for(p))
    s = stats(p, Y)
    assert s["std"] < s0["std"] and s["loss_pct"] <= s0["loss_pct"] and np.all(np.isfinite(Y))
