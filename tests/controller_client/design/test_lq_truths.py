"""design/lq.py computes what python-control and scipy.signal compute, without importing them
(`import control` costs a controller process ~1.5 s of CPU, scipy.signal ~1 s): the LQ gains
with and without a cross weight, the discrete Kalman estimator, the actuator's realisation, the
Tustin discretisation and the pid-ideal loop check, each held to the library on the plants'
own models."""
import math

import numpy as np
import pytest
import scipy.signal

import control as ct
from tests.controller_client.ctl_helpers import plant
from controller_client.controllers.lqr_actuator import LQRActuator
from controller_client.controllers.pid import KD_CANDIDATES, loop_quality
from controller_client.design.lq import (augment_with_actuator, kalman_gain_discrete, lqr_gain, tf_realisation,
                                         tustin, zoh)
from controller_client.design.model import DesignError, actuator_model, linear_plant

TS = 1e-3


def close(a, b, rel=1e-9):
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and np.max(np.abs(a - b)) <= rel * max(np.max(np.abs(b)), 1e-300)


def same_eigenvalues(a, b, rel=1e-9):
    return close(np.sort_complex(np.asarray(a)), np.sort_complex(np.asarray(b)), rel)


@pytest.fixture(scope="module")
def air_spring():
    d = plant("air-spring").describe()
    lp, act = linear_plant(d), actuator_model(d)
    A, B, (Aa, Ba, Ca, Da) = augment_with_actuator(lp.A, lp.B, act)
    # J = (Cz x + Dz u)^2 + r u^2: the weights of a force that the request feeds through
    Cz, Dz = np.r_[lp.output_row("contact_force")[0], Ca[0]][None, :], np.array([[0.3]])
    return A, B, Cz.T @ Cz, Cz.T @ Dz, Dz.T @ Dz


def test_lqr_gain_equals_control_lqr_with_and_without_a_cross_weight(air_spring):
    A, B, Q, N, R = air_spring
    R = R + 1.3
    for ours, theirs in ((lqr_gain(A, B, Q, R), ct.lqr(A, B, Q, R)),
                         (lqr_gain(A, B, Q, R, N), ct.lqr(A, B, Q, R, N))):
        for a, b in zip(ours[:2], theirs[:2]):  # K, S
            assert close(a, b), (a, b)
        assert same_eigenvalues(ours[2], theirs[2])
    assert not close(lqr_gain(A, B, Q, R, N)[0], lqr_gain(A, B, Q, R)[0])  # the cross weight matters here


def test_kalman_gain_equals_control_dlqe_on_the_estimator_lqr_actuator_builds(air_spring):
    A, B = air_spring[:2]
    Ad, Gd = zoh(A, np.hstack([np.eye(A.shape[0])[:, [1]], B]), TS)
    C = np.eye(A.shape[0])[:4]
    QN, RN = np.diag([50.0 ** 2, 2.0 ** 2]), np.diag([1e-10, 1e-10, 1e-8, 1e-8])
    ours, theirs = kalman_gain_discrete(Ad, Gd, C, QN, RN), ct.dlqe(Ad, Gd, C, QN, RN)
    for a, b in zip(ours[:2], theirs[:2]):  # L, P
        assert close(a, b, 1e-8), (a, b)
    assert same_eigenvalues(ours[2], theirs[2], 1e-8)


def test_lqr_actuators_design_equals_the_one_made_with_control():
    d = plant("air-spring").describe()
    c = LQRActuator()
    c.design(d, TS)
    R = c.R
    Ncross = np.zeros((c.A.shape[0], 1))
    Ncross[c.n:, :] = c.q_act * c.Ca.T @ c.Da
    K = ct.lqr(c.A, c.B, c.Q, R, Ncross)[0] if np.any(Ncross) else ct.lqr(c.A, c.B, c.Q, R)[0]
    assert close(c.K, K)


@pytest.mark.parametrize("num, den", [([1.0], [0.02, 1.0]), ([2.0, 1.0], [1.0, 3.0, 2.0]),
                                      ([1.0, 3.0, 3.0], [2.0, 4.0, 2.0, 0.5]), ([5.0], [2.0])])
def test_tf_realisation_equals_scipys_tf2ss(num, den):
    ours = tf_realisation(num, den)
    for a, b in zip(ours, scipy.signal.tf2ss(num, den)):
        assert close(a, b, 1e-15), (a, b)
    theirs = ct.tf2ss(ct.tf(num, den), method="scipy")
    w = 1j * np.logspace(-1, 3, 30)
    Ao, Bo, Co, Do = ours
    H = np.array([(Co @ np.linalg.solve(s * np.eye(Ao.shape[0]) - Ao, Bo) + Do)[0, 0] for s in w])
    assert close(H, np.asarray(theirs(w)).reshape(-1), 1e-12)


def test_tf_realisation_refuses_an_improper_transfer_function():
    with pytest.raises(DesignError, match="at least as long as the numerator"):
        tf_realisation([1.0, 0.0, 0.0], [1.0, 1.0])


def test_the_plants_actuator_realised_from_its_tf_equals_its_own_state_space():
    d = plant("air-spring").describe()
    act = actuator_model(d)
    A, B, C, D = tf_realisation(act.num, act.den)
    ss = act.state_space
    w = 1j * np.logspace(-1, 3, 30)

    def response(A, B, C, D):
        A, B, C, D = (np.atleast_2d(np.asarray(m, float)) for m in (A, B, C, D))
        return np.array([(C @ np.linalg.solve(s * np.eye(A.shape[0]) - A, B) + D)[0, 0] for s in w])
    assert close(response(A, B, C, D), response(ss["A"], ss["B"], ss["C"], ss["D"]), 1e-9)


def test_tustin_equals_control_sample_system():
    lp = linear_plant(plant("frame").describe())
    C, D = np.vstack([np.eye(lp.n)[:2], lp.output_row("contact_force")[0]]), np.zeros((3, 1))
    ref = ct.sample_system(ct.ss(lp.A, lp.B, C, D), TS, "tustin")
    for a, b in zip(tustin(lp.A, lp.B, C, D, TS), (ref.A, ref.B, ref.C, ref.D)):
        assert np.allclose(a, b, rtol=1e-12, atol=1e-15)


def test_pid_loop_check_equals_one_built_with_control():
    """loop_quality (ZOH plant, Tustin PID in state space, head loop) against the same loop made
    of python-control's transfer functions: stability and max|S| for every candidate kd."""
    p = plant("head")
    d = p.describe()
    lp = linear_plant(d)
    rows = np.vstack([lp.output_row(n)[0] for n in ("contact_force", lp.head_state, lp.rate_of(lp.head_state))])
    G = ct.sample_system(ct.ss(lp.A, lp.B, rows, np.zeros((3, 1))), TS, "zoh")
    s, N, kz, cz, tau = ct.tf("s"), 2 * math.pi * 100, 1200.0, 60.0, 5.0
    hp = ct.tf([1.0, -1.0], [1.0, TS / tau - 1.0], TS)
    w = np.logspace(-1, np.log10(0.999 * math.pi / TS), 4000)
    seen = set()
    for kd in KD_CANDIDATES:
        pid = ct.sample_system(0.1 + 2.0 / s + (kd * N * s / (s + N) if kd else 0), TS, "tustin")
        L = ct.series(G[0, 0], ct.ss(pid)) + ct.series(G[1, 0], ct.ss(kz * hp)) + cz * G[2, 0]
        stable = bool(np.max(np.abs(np.linalg.eigvals(ct.feedback(L, 1).A))) < 1.0)
        ok, max_s = loop_quality(d, TS, 0.1, 2.0, kd, N, kz, cz, tau)
        assert ok == stable, kd
        if stable:
            assert max_s == pytest.approx(float(np.max(1 / np.abs(1 + np.asarray(L(np.exp(1j * w * TS))).reshape(-1)))),
                                          rel=1e-6), kd
        seen.add(stable)
    assert seen == {True, False}  # the candidates cross the stability boundary on this plant
