"""LQ on the model augmented with the actuator's dynamics, requesting the actuator force,
with a Kalman estimator for the actuator states the plant does not measure.

Model (welcome.model): the mechanical linear model `linear_model` (input: the delivered
force) in series with the actuator `actuator` = {kind, num, den, lo, hi, rate[, state_space]}
(num/den: requested -> delivered force, s-domain). The plant's own realisation
`actuator.state_space` is used when given (its states are the plant's: act_valve, act_force,
act_force_rate), else num/den in controller canonical form (scipy's tf2ss):

    x'  = A x + B (Ca xa + Da r),   xa' = Aa xa + Ba r        (r: the request)

    J = integral of q_force (C_f x)^2 + q_head z_head^2 + q_act (Ca xa + Da r)^2 + r r_req^2 dt
    K = lqr(Aaug, Baug, Q, R[, N]) (design/lq.py, held to control.lqr),  r = -K [x; xa_hat]

Estimator: the ZOH model of the augmented plant at the exchange step; process noise w =
[force on the head (the catenary; sigma_head N), force at the actuator input (model error,
saturation; sigma_act N)]; measured: the mechanical states (sigma_pos m, sigma_vel m/s) and,
when the plant measures it, the delivered force `actuator_force` (sigma_force N). P from the
DARE as control.dlqe solves it (design/lq.py), used in the current form

    x_pred = Ad x_hat + Bd r_prev,  x_hat = x_pred + M (y - C x_pred),  M = P C'(C P C' + R)^-1.

The law uses the measured mechanical states, about the operating point as `lqr` reads them
(design.StateReader; the actuator's states are deviations from the preload already), and
the estimated actuator states. The request
is rate-limited to the actuator's `rate` (so the valve's own limit, which acts on its state,
is not reached: a first-order stage fed a rate-limited request moves no faster) and
saturated to the control's limits; the estimator is fed the request actually sent.

For an ideal actuator (no TF dynamics) this is `lqr` with the same weights.

Params: q_force (1 /N^2), q_head (0 /m^2), q_act (0 /N^2, on the delivered force), r (None: the
smallest r >= R_FLOOR = 0.001 /N^2 whose predicted request stays inside 70 % of each side of the range,
as `lqr` chooses it, here on the augmented loop; design/effort.py);
sigma_head (50 N), sigma_act (2 N), sigma_pos (1e-5 m), sigma_vel (1e-4 m/s), sigma_force
(0.1 N); rate_limit (True); delivered / request: the measurement names of the delivered force
and of the request the plant applied (warm start and estimator), used when present;
mean_window (1) as `lqr`.
Through the air spring (-10 ... +100 N about the preload) a fixed r = 0.03 drove the request onto
the -10 N limit; the weight chosen from the range keeps it off (r ~ 1 on the thesis 3-mass model
at SYT 15/15; the sweep scenarios/study/air-spring-weights.toml and docs/control-study.md show
what other weights do).
"""
from __future__ import annotations

import math

import numpy as np

from ..design.effort import Predictor, fit_weight
from ..design.model import StateReader, actuator_model, control_channel, linear_plant
from ..design.lq import augment_with_actuator, kalman_gain_discrete, lqr_gain, zoh
R_FLOOR = 0.001  # 1/N^2: the floor of the effort weight, chosen on the trade-off front (docs/control-study.md):
# on the 2-mass model through the ideal actuator's 10 Hz bandwidth the front's knee at 200/250/300 km/h is
# r = 0.03 / 0.001 / 0.001, the median 0.001. The air spring's range binds far above it (r ~ 0.8)


class LQRActuator:
    def __init__(self, q_force: float = 1.0, q_head: float = 0.0, q_act: float = 0.0, r: float | None = None,
                 sigma_head: float = 50.0, sigma_act: float = 2.0, sigma_pos: float = 1e-5,
                 sigma_vel: float = 1e-4, sigma_force: float = 0.1, rate_limit: bool = True,
                 delivered: str = "actuator_force", request: str = "actuator_request", mean_window: float = 1.0):
        self.q_force, self.q_head, self.q_act = float(q_force), float(q_head), float(q_act)
        self.mean_window = float(mean_window)
        if not self.mean_window >= 0:
            raise ValueError(f"lqr-actuator: mean_window must be >= 0 spans, got {mean_window!r}")
        self.r_given = self.r = None if r is None else float(r)
        if not (self.q_force >= 0 and self.q_head >= 0 and self.q_act >= 0 and (self.r is None or self.r > 0)):
            raise ValueError("lqr-actuator: q_force, q_head, q_act >= 0 and r > 0 needed")
        self.sigma = dict(head=float(sigma_head), act=float(sigma_act), pos=float(sigma_pos),
                          vel=float(sigma_vel), force=float(sigma_force))
        self.rate_limit = bool(rate_limit)
        self.delivered, self.request = delivered, request

    def design(self, model: dict, dt: float, measure_delivered: bool = False):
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
        # the delivered force Ca xa + Da r: its cost splits into Q, R and a cross term
        Q[n:, n:] += self.q_act * Ca.T @ Ca
        Ncross = np.zeros((N, 1))
        Ncross[n:, :] = self.q_act * Ca.T @ Da

        def gain(r: float):
            R = np.array([[r + self.q_act * float(Da[0, 0]) ** 2]])
            if np.any(Ncross):
                return (*lqr_gain(A, B, Q, R, Ncross), R)
            return (*lqr_gain(A, B, Q, R), R)

        self.r = self.r_given
        if self.r is None:
            self.r = R_FLOOR
            if act.lo is not None and act.hi is not None:
                pred = Predictor(lp, model)

                def extremes(r: float):  # of the request r = -K [x; xa]
                    Kr = np.asarray(gain(r)[0])
                    return pred.extremes(A - B @ Kr, -Kr[0])

                self.r = fit_weight(extremes, R_FLOOR, act.lo, act.hi)
        K, S, E, R = gain(self.r)
        self.A, self.B, self.Q, self.R = A, B, Q, R
        self.K, self.S, self.E = np.asarray(K), np.asarray(S), np.asarray(E)
        self.n, self.na = n, na
        self.Aa, self.Ba, self.Ca, self.Da = Aa, Ba, Ca, Da
        # the Kalman estimator on the ZOH model
        self.Ad, self.Bd = zoh(A, B, dt)
        Cm = np.hstack([np.eye(n), np.zeros((n, na))])
        noise = [self.sigma["pos"] ** 2] * lp.nq + [self.sigma["vel"] ** 2] * (n - lp.nq)
        self.measures_delivered = bool(measure_delivered and na)
        if self.measures_delivered:
            Cm = np.vstack([Cm, np.r_[np.zeros(n), Ca[0]]])
            noise.append(self.sigma["force"] ** 2)
        self.Cm = Cm
        if na:
            bh = np.zeros((N, 1))
            bh[lp.si(lp.rate_of(lp.head_state)), 0] = 1.0 / lp.masses[lp.head_state]
            _, Gd = zoh(A, np.hstack([bh, B]), dt)  # force on the head, force at the actuator input
            QN = np.diag([self.sigma["head"] ** 2, self.sigma["act"] ** 2])
            RN = np.diag(noise)
            _, P, E_est = kalman_gain_discrete(self.Ad, Gd, Cm, QN, RN)
            self.P, self.E_est = np.asarray(P), np.asarray(E_est)
            self.M = self.P @ Cm.T @ np.linalg.inv(Cm @ self.P @ Cm.T + RN)
        else:
            self.M = np.zeros((N, Cm.shape[0]))
            self.E_est = np.zeros(0)
        return self.K

    def reset(self, welcome) -> None:
        names = [s.name for s in welcome.measurements]
        self._i_delivered = names.index(self.delivered) if self.delivered in names else None
        self._i_request = names.index(self.request) if self.request in names else None
        self.design(welcome.model, welcome.dt, measure_delivered=self._i_delivered is not None)
        self.read = StateReader(self.lp, welcome, self.mean_window)
        self._lo, self._hi, self._u0, self._rest = control_channel(welcome)
        rate = self.act.rate if (self.rate_limit and self.act.rate) else math.inf
        self._du = rate * welcome.dt
        self._k = self.K[0].copy()
        self.xhat = None
        self.r_prev = 0.0  # the last request sent, deviation from the operating point

    def _steady_actuator(self, f: float) -> np.ndarray:
        """Actuator states at rest delivering the constant force f."""
        if not self.na:
            return np.zeros(0)
        xa_per_r = -np.linalg.solve(self.Aa, self.Ba[:, 0])
        dc = float(self.Ca[0] @ xa_per_r + self.Da[0, 0])
        return xa_per_r * (f / dc if dc else 0.0)

    def warm_start(self, k: int, history) -> None:
        """Bumpless start from measured rows [k, y...] (oldest first) before step k (a row for
        step k itself is left for __call__): the actuator at rest delivering the first row's
        measured force (`delivered`), then the estimator run over the rows with the requests the
        plant measured (`request`: the request held over the step ending at that row)."""
        rows = [list(r) for r in history if r[0] < k]
        if not rows:
            return
        f0 = rows[0][1 + self._i_delivered] if self._i_delivered is not None else 0.0
        self.r_prev = float(f0) - self._u0
        self.xhat = None
        for row in rows:
            y = row[1:]
            if self._i_request is not None and self.xhat is not None:
                self.r_prev = float(y[self._i_request]) - self._u0
            self._estimate(y)
        if self._i_request is not None:
            self.r_prev = float(rows[-1][1 + self._i_request]) - self._u0

    def _estimate(self, y) -> np.ndarray:
        """The mechanical states for the law (about the tracked operating point); the estimator
        reads them about the plant's fixed one, where its model's dynamics hold (a slowly moving
        origin would be taken for forces on the actuator)."""
        xm = self.read(y)
        ym = xm + self.read.shift
        if self.measures_delivered:
            ym = np.r_[ym, y[self._i_delivered]]
        if self.xhat is None:
            f = ym[-1] if self.measures_delivered else self.r_prev
            self.xhat = np.r_[ym[:self.n], self._steady_actuator(float(f))]
        else:
            pred = self.Ad @ self.xhat + self.Bd[:, 0] * self.r_prev
            self.xhat = pred + self.M @ (ym - self.Cm @ pred)
        return xm

    def __call__(self, k: int, y) -> list[float]:
        xm = self._estimate(y)
        r = -float(self._k[:self.n] @ xm + self._k[self.n:] @ self.xhat[self.n:])
        r = min(self.r_prev + self._du, max(self.r_prev - self._du, r))
        u = min(self._hi, max(self._lo, self._u0 + r))
        self.r_prev = u - self._u0
        return [u, *self._rest]
