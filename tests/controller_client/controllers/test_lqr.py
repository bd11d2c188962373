"""lqr: gains equal python-control's, stable closed loop, the law as implemented, the target."""
import numpy as np
import pytest

import control as ct
from tests.controller_client.ctl_helpers import plant, run, stats, welcome_for
from controller_client.controllers import make_controller
from controller_client.controllers.lqr import LQR
from controller_client.design.model import DesignError, linear_plant
from controller_client.design.lq import zoh


@pytest.fixture(scope="module")
def designed():
    p = plant("frame")
    c = LQR()
    c.reset(welcome_for(p))
    return p, c


def test_gains_equal_python_control_lqr(designed):
    p, c = designed
    lp = linear_plant(p.describe())
    cf = np.array(p.describe()["linear_model"]["C"][0])
    Q = 1.0 * np.outer(cf, cf)
    R = np.array([[0.1]])  # R_FLOOR: the range does not bind an ideal actuator
    for K in (ct.lqr(lp.A, lp.B, Q, R)[0], ct.lqr(ct.ss(lp.A, lp.B, np.eye(lp.n), 0), Q, R)[0]):
        assert np.max(np.abs(c.K - K)) <= 1e-9 * np.max(np.abs(K))
    # and with a head-displacement weight
    c2 = LQR(q_force=2.0, q_head=1e6, r=0.01)
    c2.design(p.describe())
    Q2 = 2.0 * np.outer(cf, cf)
    Q2[1, 1] += 1e6
    K2 = ct.lqr(lp.A, lp.B, Q2, 0.01)[0]
    assert np.max(np.abs(c2.K - K2)) <= 1e-9 * np.max(np.abs(K2))


def test_closed_loop_is_stable_continuous_and_sampled(designed):
    p, c = designed
    lp = c.lp
    E = np.linalg.eigvals(lp.A - lp.B @ c.K)
    assert np.max(E.real) < 0 and np.allclose(np.sort_complex(E), np.sort_complex(c.E))
    Ad, Bd = zoh(lp.A, lp.B, p.dt)  # u_k = -K x_k held over the step, as the co-simulation does
    assert np.max(np.abs(np.linalg.eigvals(Ad - Bd @ c.K))) < 1.0


def test_the_law_reads_states_from_measurements_by_name(designed):
    """By name, about the operating point: the plant's, and the mean of the positions with the
    control's static effect taken out (design/mean_tracker.py), here after one sample."""
    p, c = designed
    w = welcome_for(p)
    c.reset(w)
    names = [n for n, _ in p.measurements]
    y = np.random.default_rng(0).normal(size=len(names)) * 1e-3
    x = np.array([y[names.index(s)] for s in c.lp.states])
    op = w.model["linear_model"]["operating_point"]["state"]
    origin = np.array([op.get(s, 0.0) for s in c.lp.states])
    nq, n = c.lp.nq, c.read.tracker.n
    g0 = -np.linalg.solve(c.lp.A, c.lp.B[:, 0])[:nq]
    mean = origin.copy()
    mean[:nq] += (x[:nq] - g0 * y[names.index("control_force")] - origin[:nq]) / n
    assert c(0, list(y))[0] == pytest.approx(-float(c.K[0] @ (x - mean)), rel=1e-9)
    y[names.index("z_frame")] = 1.0  # far out: saturated
    assert c(0, list(y)) == [-2000.0]


def test_needs_the_full_state_measured():
    p = plant("frame")
    w = welcome_for(p)
    w = type(w)(**{**{f: getattr(w, f) for f in w.__dataclass_fields__},
                   "measurements": tuple(s for s in w.measurements if s.name != "roll_rate")})
    with pytest.raises(DesignError, match="roll_rate"):
        LQR().reset(w)


def test_bad_weights_are_refused():
    with pytest.raises(ValueError):
        LQR(r=0.0)


def test_lqr_beats_passive_and_takes_a_third_off_the_band_the_frame_reaches():
    """2-mass, SYT 15/15, 250 km/h, ideal force at the frame. A force at the frame reaches the
    contact force below the head's mode (4.8 Hz): lqr takes a third off the std of the force
    low-passed at 4 Hz (measured 38 %). The std at 20 Hz falls by 10 %: most of it is now the
    dropper passings (7.5 and 15 Hz at 250 km/h, above the head's mode), which the catenary's
    damper makes sharp (c_s w'(x) v at the droppers' kinks); the target was 20 % before the
    plant had them."""
    p = plant("frame")
    Y0 = run(p, make_controller("passive"))[0]
    s0, b0 = stats(p, Y0), stats(p, Y0, filter_hz=4.0)
    Y, U = run(p, make_controller("lqr"))
    s, b = stats(p, Y), stats(p, Y, filter_hz=4.0)
    assert s["std"] <= 0.95 * s0["std"] and b["std"] <= 2.0 / 3.0 * b0["std"]
    assert s["loss_pct"] <= s0["loss_pct"]
    assert np.max(np.abs(U)) < 2000.0  # never saturated
