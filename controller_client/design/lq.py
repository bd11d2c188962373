"""LQ synthesis on the linear model read by design/model.py: gains, actuator augmentation, discretisation.

* ``lqr_gain`` / ``kalman_gain_discrete``: the infinite-horizon LQ and the discrete Kalman
  estimator, scipy's Riccati solvers (what python-control's lqr and dlqe compute with
  method='scipy', which the tests hold them to; not imported here: `import control` costs
  a controller process ~1.5 s of CPU);
* ``riccati_periodic_gains``: the finite-horizon Riccati sweep in time along x = speed t, whose
  first-span gains are the periodic LQ for the stiffness varying over the span;
* ``actuator_ss`` / ``augment_with_actuator``: the actuator as states in series with the plant,
  so the gains act on the request rather than on the delivered force; ``tf_realisation``: a
  transfer function in controller canonical form (scipy.signal.tf2ss's);
* ``zoh`` / ``tustin`` / ``closed_loop_with_delay``: exact and bilinear discretisation, and the
  closed loop with outputs that see the force held over the previous step.

"""
from __future__ import annotations

import numpy as np

from controller_client.design.model import ActuatorModel, DesignError

__all__ = ["lqr_gain", "kalman_gain_discrete", "riccati_periodic_gains", "actuator_ss", "tf_realisation",
           "augment_with_actuator", "closed_loop_with_delay", "zoh", "tustin"]


# --- LQ gains -------------------------------------------------------------------------------
def lqr_gain(A, B, Q, R, N=None):
    """(K, S, E) of the infinite-horizon LQ, u = -K x, J = integral of x'Qx + u'Ru + 2x'Nu: S the
    stabilising solution of the CARE, K = R^-1 (B'S + N'), E the closed loop's eigenvalues."""
    import scipy.linalg as la

    A, B, Q, R = (np.atleast_2d(np.asarray(m, dtype=float)) for m in (A, B, Q, R))
    N = None if N is None else np.atleast_2d(np.asarray(N, dtype=float))
    S = la.solve_continuous_are(A, B, Q, R, s=N)
    K = np.linalg.solve(R, B.T @ S if N is None else B.T @ S + N.T)
    return K, S, np.linalg.eig(A - B @ K)[0]


def kalman_gain_discrete(A, G, C, QN, RN):
    """(L, P, E) of the steady-state discrete Kalman estimator of x_k+1 = A x_k + G w_k,
    y_k = C x_k + v_k (cov w = QN, cov v = RN): P the stabilising solution of the DARE of the
    dual problem, L = A P C' (C P C' + RN)^-1 (the predictor's gain), E the eigenvalues of A - L C."""
    import scipy.linalg as la

    A, G, C, QN, RN = (np.atleast_2d(np.asarray(m, dtype=float)) for m in (A, G, C, QN, RN))
    P = la.solve_discrete_are(A.T, C.T, G @ QN @ G.T, RN)
    Lt = la.solve(C @ P @ C.T + RN, C @ P @ A.T)
    return Lt.T, P, la.eigvals(A.T - C.T @ Lt)


def riccati_periodic_gains(A_of_x, B, Q_of_x, R, *, span: float, speed: float, spans: int = 6,
                           points: int = 200, S_f=None, rtol: float = 1e-8, atol: float = 1e-8):
    """The finite-horizon LQ on x' = A(x(t)) x + B u with x(t) = speed t, t in [0, T = spans*span/speed]:
    -P' = A'P + PA - PBR^-1B'P + Q, P(T) = S_f (default: the CARE solution at A(0)), integrated
    backwards with LSODA. Returns (xs, K_table, sol): the gains over the *first* span (the periodic
    part, furthest from the horizon's end) at positions xs in [0, span), and the ODE solution."""
    from scipy.integrate import solve_ivp

    B = np.asarray(B, dtype=float)
    R = np.atleast_2d(np.asarray(R, dtype=float))
    Rinv = np.linalg.inv(R)
    BRB = B @ Rinv @ B.T
    n = B.shape[0]
    T = spans * span / speed
    if S_f is None:
        S_f = lqr_gain(A_of_x(0.0), B, Q_of_x(0.0), R)[1]

    def rhs(t, p):
        P = p.reshape(n, n)
        x = speed * t
        A = A_of_x(x)
        AtP = A.T @ P
        return -(AtP + AtP.T - P @ BRB @ P + Q_of_x(x)).ravel()

    sol = solve_ivp(rhs, (T, 0.0), np.asarray(S_f, dtype=float).ravel(), method="LSODA",
                    rtol=rtol, atol=atol, dense_output=True)
    if not sol.success:
        raise DesignError(f"Riccati sweep failed: {sol.message}")
    xs = np.linspace(0.0, span, points, endpoint=False)
    K = np.array([(Rinv @ B.T @ sol.sol(x / speed).reshape(n, n))[0] for x in xs])
    return xs, K, sol


# --- actuator augmentation, discretisation ------------------------------------------------
def actuator_ss(act: ActuatorModel):
    """(Aa, Ba, Ca, Da) of the actuator: the plant's own realisation when the description gives
    one (actuator.state_space: its states are the plant's, e.g. act_force is measured), else
    the TF in controller canonical form."""
    if act.state_space is not None:
        ss = act.state_space
        return tuple(np.atleast_2d(np.asarray(ss[k], dtype=float)) for k in ("A", "B", "C", "D"))
    return tf_realisation(act.num, act.den)


def tf_realisation(num, den):
    """(A, B, C, D) of num(s)/den(s) (coefficients from the highest power) in controller
    canonical form, as scipy.signal.tf2ss gives it: A's first row -den[1:]/den[0], ones below
    the diagonal, B = e1, C = num - num[0] den (both normalised, num padded), D = num[0]."""
    num, den = (np.trim_zeros(np.atleast_1d(np.asarray(c, dtype=float)), "f") for c in (num, den))
    if den.size == 0 or num.size > den.size:
        raise DesignError(f"actuator transfer function num {num.tolist()} / den {den.tolist()}: the denominator "
                          "must be nonzero and at least as long as the numerator (a proper transfer function)")
    num, den = np.r_[np.zeros(den.size - num.size), num] / den[0], den / den[0]
    n = den.size - 1
    if n == 0:
        return np.zeros((1, 1)), np.zeros((1, 1)), np.zeros((1, 1)), np.array([[num[0]]])
    A = np.vstack([-den[1:], np.eye(n - 1, n)])
    return A, np.eye(n, 1), (num[1:] - num[0] * den[1:])[None, :], np.array([[num[0]]])


def augment_with_actuator(A, B, act: ActuatorModel):
    """Plant driven by the delivered force F = Ca xa + Da r, actuator xa' = Aa xa + Ba r:
    state [x; xa], input r (the request). Returns (Aaug, Baug, (Aa, Ba, Ca, Da))."""
    Aa, Ba, Ca, Da = actuator_ss(act)
    n, na = A.shape[0], Aa.shape[0]
    Aug = np.zeros((n + na, n + na))
    Aug[:n, :n] = A
    Aug[:n, n:] = B @ Ca
    Aug[n:, n:] = Aa
    Bug = np.vstack([B @ Da, Ba])
    return Aug, Bug, (Aa, Ba, Ca, Da)


def closed_loop_with_delay(Ad, Bd, G, Cy, Dy) -> np.ndarray:
    """Closed-loop matrix of x_k+1 = Ad x_k + Bd u_k, u_k = G y_k, y_k = Cy x_k + Dy u_k-1 (outputs
    such as accelerations that the plant evaluates with the force held over the previous step):
    state [x_k; u_k-1]."""
    G = np.atleast_2d(G)
    Cy, Dy = np.atleast_2d(Cy), np.atleast_2d(Dy)
    n, m = Ad.shape[0], Bd.shape[1]
    M = np.zeros((n + m, n + m))
    M[:n, :n] = Ad + Bd @ G @ Cy
    M[:n, n:] = Bd @ G @ Dy
    M[n:, :n] = G @ Cy
    M[n:, n:] = G @ Dy
    return M


def zoh(A, B, dt: float):
    """Exact ZOH discretisation (Ad, Bd)."""
    from scipy.linalg import expm

    n, m = A.shape[0], B.shape[1]
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    E = expm(M * dt)
    return E[:n, :n], E[:n, n:]


def tustin(A, B, C, D, dt: float):
    """The bilinear (Tustin) discretisation (Ad, Bd, Cd, Dd), in scipy.signal.cont2discrete's
    form (gbt, alpha 1/2): Ad = (I - A dt/2)^-1 (I + A dt/2), Bd = (I - A dt/2)^-1 B dt,
    Cd = C (I - A dt/2)^-1, Dd = D + C Bd / 2."""
    A, B, C, D = (np.atleast_2d(np.asarray(m, dtype=float)) for m in (A, B, C, D))
    I = np.eye(A.shape[0])
    ima = I - 0.5 * dt * A
    Bd = np.linalg.solve(ima, dt * B)
    return np.linalg.solve(ima, I + 0.5 * dt * A), Bd, np.linalg.solve(ima.T, C.T).T, D + 0.5 * (C @ Bd)
