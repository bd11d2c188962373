"""LQ on the model augmented with the actuator's dynamics, requesting the actuator force,
with a Kalman estimator for the actuator states (which the plant does not measure).

Model (welcome.model): the mechanical linear model (input: the delivered force deviation)
in series with the actuator, welcome.model['actuator'] = {kind, num, den, lo, hi, rate}
(num/den: requested -> delivered force, s-domain); realised with scipy's tf2ss:

    x'  = A x + B (Ca xa + Da r),   xa' = Aa xa + Ba r        (r: request deviation)

    J = integral of q_force (C_f x)^2 + q_head z_head^2 + q_act (Ca xa + Da r)^2 + r_req r^2 dt
    K = control.lqr(Aaug, Baug, Q, R, method='scipy'),  r = -K [x; xa_hat]

Estimator: the ZOH model of the augmented plant at the exchange step, process noise w =
[force on the head (the catenary, sigma_head N), force at the actuator input (model error,
saturation; sigma_act N)], measurement noise on the measured mechanical states (sigma_pos m,
sigma_vel m/s); L, P from control.dlqe, used in the *current* form
    x_pred = Ad x_hat + Bd r_prev,  x_hat = x_pred + M (y - C x_pred),  M = P C'(C P C' + R)^-1.
The mechanical states in the law are the measured ones; only xa comes from the estimate.
The request is rate-limited to the actuator's rate and saturated to the control's limits;
the estimator is fed the request actually sent.

For an ideal actuator (model['actuator'] a name, no TF) this is `lqr` with the same weights.
"""
from __future__ import annotations

import math

import numpy as np

from ..design import (DesignError, actuator_model, augment_with_actuator, control_channel, linear_plant,
                      lqr_gain, state_measurement_indices, zoh)


class LQRActuator:
    def __init__(self, q_force: float = 1.0, q_head: float = 0.0, q_act: float = 0.0, r: float = 0.03,
                 sigma_head: float = 50.0, sigma_act: float = 2.0, sigma_pos: float = 1e-5,
                 sigma_vel: float = 1e-4, rate_limit: bool = True, window: int = 40):
        self.q_force, self.q_head, self.q_act, self.r = float(q_force), float(q_head), float(q_act), float(r)
        if not (self.q_force >= 0 and self.q_head >= 0 and self.q_act >= 0 and self.r > 0):
            raise ValueError("lqr-actuator: q_force, q_head, q_act >= 0 and r > 0 needed")
        self.sigma = dict(head=float(sigma_head), act=float(sigma_act), pos=float(sigma_pos), vel=float(sigma_vel))
        self.rate_limit = bool(rate_limit)
        self.window = int(window)

    def design(self, model: dict, dt: float):
        import control as ct

        lp = linear_plant(model)
        act = actuator_model(model)
        self.lp, self.act = lp, act
        n = lp.n
        cf = lp.output_row("contact_force")[0]
        ih = lp.si(lp.head_state)
        if act.dynamic:
            A, B, (Aa, Ba, Ca, Da) = augment_with_actuator(lp.A, lp.B, act)
        else:
            A, B = lp.A, lp.B
            Aa, Ba, Ca, Da = (np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.ones((1, 1)))
        na = Aa.shape[0]
        N = n + na
        Q = np.zeros((N, N))
        Q[:n, :n] = self.q_force * np.outer(cf, cf)
        Q[ih, ih] += self.q_head
        # delivered force Ca xa + Da r: its cost splits into Q, R and a cross term N
        Q[n:, n:] += self.q_act * Ca.T @ Ca
        R = np.array([[self.r + self.q_act * float(Da[0, 0]) ** 2]])
        Ncross = np.zeros((N, 1))
        Ncross[n:, :] = self.q_act * Ca.T @ Da
        if self.q_act and np.any(Ncross):
            K, S, E = ct.lqr(A, B, Q, R, Ncross, method="scipy")
        else:
            K, S, E = lqr_gain(A, B, Q, R)
        self.A, self.B, self.Q, self.R = A, B, Q, R
        self.K, self.S, self.E = np.asarray(K), np.asarray(S), np.asarray(E)
        self.n, self.na = n, na
        self.Aa, self.Ba, self.Ca, self.Da = Aa, Ba, Ca, Da
        # the Kalman estimator on the ZOH model
        self.Ad, self.Bd = zoh(A, B, dt)
        self.Cm = np.hstack([np.eye(n), np.zeros((n, na))])
        if na:
            bh = np.zeros((N, 1))
            bh[lp.si(lp.rate_of(lp.head_state)), 0] = 1.0 / lp.masses[lp.head_state]
            G = np.hstack([bh, B])  # force on the head, force at the actuator's input
            _, Gd = zoh(A, G, dt)
            QN = np.diag([self.sigma["head"] ** 2, self.sigma["act"] ** 2])
            RN = np.diag([self.sigma["pos"] ** 2] * lp.nq + [self.sigma["vel"] ** 2] * (n - lp.nq))
            L, P, Eest = ct.dlqe(self.Ad, Gd, self.Cm, QN, RN, method="scipy")
            self.P, self.E_est = np.asarray(P), np.asarray(Eest)
            self.M = self.P @ self.Cm.T @ np.linalg.inv(self.Cm @ self.P @ self.Cm.T + RN)
        else:
            self.M = np.zeros((N, n))
            self.E_est = np.zeros(0)
        return self.K

    def reset(self, welcome) -> None:
        self.design(welcome.model, welcome.dt)
        self._idx = state_measurement_indices(self.lp, welcome)
        self._lo, self._hi, self._u0, self._rest = control_channel(welcome)
        rate = self.act.rate if (self.rate_limit and self.act.rate) else math.inf
        self._du = rate * welcome.dt
        names = [s.name for s in welcome.measurements]
        self._i_applied = names.index("control_force") if "control_force" in names else None
        self._dt = welcome.dt
        self._k = self.K[0].copy()
        self.xhat = None
        self.r_prev = 0.0  # the last request, deviation from the operating point

    def _steady_actuator(self, f: float) -> np.ndarray:
        """Actuator states delivering the constant force f (DC)."""
        if not self.na:
            return np.zeros(0)
        xa_per_r = -np.linalg.solve(self.Aa, self.Ba[:, 0])
        dc = float(self.Ca[0] @ xa_per_r + self.Da[0, 0])
        return xa_per_r * (f / dc if dc else 0.0)

    def warm_start(self, k: int, history) -> None:
        """Bumpless start from measured rows [k, y...] (oldest first) before step k.

        The actuator states are fitted to the measured delivered force (measurement
        control_force, a deviation from the operating point, taken as the mean force over the
        step ending at its row): least squares over the last `window` rows for the actuator
        state at the window's start and a request ramp r0 + r1 j, propagated to the last row.
        Without control_force the actuator starts at rest."""
        rows = [list(r) for r in history if r[0] < k]
        if not rows:
            return
        last = rows[-1][1:]
        if self._i_applied is None or not self.na:
            self.r_prev = 0.0
            self.xhat = np.r_[self._meas(last), self._steady_actuator(0.0)]
            return
        f = np.array([r[1 + self._i_applied] for r in rows[-self.window:]])
        m = f.size
        Ad_a, Bd_a = self.Ad[self.n:, self.n:], self.Bd[self.n:, 0]
        Ca = self.Ca[0]

        def sim(theta):  # theta = [xa_0 (na), r0, r1] -> (f_1..f_m-1, xa_m-1, r_m-2)
            xa, out, r = theta[:self.na].copy(), [], 0.0
            for j in range(1, m):
                r = theta[self.na] + theta[self.na + 1] * (j - 1)
                xa1 = Ad_a @ xa + Bd_a * r
                out.append(0.5 * float(Ca @ (xa + xa1)))
                xa = xa1
            return np.array(out), xa, r

        basis = np.eye(self.na + 2)
        if m >= self.na + 3:
            F = np.column_stack([sim(e)[0] for e in basis])
            scale = np.r_[np.full(self.na, 1.0), 1.0, float(m)]  # condition the ramp column
            theta = np.linalg.lstsq(F / scale, f[1:], rcond=None)[0] / scale
            _, xa, r = sim(theta)
        else:
            xa, r = self._steady_actuator(float(f[-1])), float(f[-1])
        self.r_prev = float(r)
        self.xhat = np.r_[self._meas(last), xa]

    def _meas(self, y) -> np.ndarray:
        return np.fromiter((y[i] for i in self._idx), float, len(self._idx))

    def _estimate(self, y) -> np.ndarray:
        xm = self._meas(y)
        if self.xhat is None:
            self.xhat = np.r_[xm, self._steady_actuator(self.r_prev)]
        else:
            pred = self.Ad @ self.xhat + self.Bd[:, 0] * self.r_prev
            self.xhat = pred + self.M @ (xm - pred[:self.n])
        return xm

    def __call__(self, k: int, y) -> list[float]:
        xm = self._estimate(y)
        x = np.r_[xm, self.xhat[self.n:]]
        r = -float(self._k @ x)
        r = min(self.r_prev + self._du, max(self.r_prev - self._du, r))
        u = min(self._hi, max(self._lo, self._u0 + r))
        self.r_prev = u - self._u0
        return [u, *self._rest]


__all__ = ["LQRActuator", "DesignError"]
