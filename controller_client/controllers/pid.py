"""The thesis's "ideal" control at the head: a PID on the contact-force error, with the head
held to its mean position by a virtual spring and damper.

    e = F_ref - F_c
    u = Kp e + Ki/s e - Kd N s/(s + N) F_c                  (derivative on the measurement, filtered)
        - kz (z_head - z_mean) - cz vz_head                  (the head-displacement loop)
    z_mean' = (z_head - z_mean) / tau_z                      (the mean position, tracked slowly)

The PID is discretised with Tustin (integral and derivative filter), with back-calculation
anti-windup (the integrator is bled by Kb (u_sat - v), Kb = Ki/Kp by default), output
saturation to the control's limits and an optional rate limit du_max [N/s]. Unsaturated, with
kz = cz = 0 and the derivative on the error it equals ct.sample_system(Kp + Ki/s + Kd N s/(s+N),
dt, 'tustin') (tests/controller_client/controllers/test_pid.py).

Why the head-displacement loop. A loop on the force alone holds F_c = k_s(x) (z_head - w(x) + p0)
near F_ref, so it carries the head along the constant-force path w(x) + F_ref / k_s(x), which
swings with the wire's stiffness over the span; through the actuator's 10 Hz bandwidth it can
only do so at the span-passing harmonics, out of phase with the passive head, and the head's
peak-to-peak rose above passive (15.1 -> 16.7 mm at 200 km/h, docs/control-study.md). The
thesis's ideal PID reduced the head displacement and the force both. Pushing the head back to
its mean with a spring kz = the catenary's mean stiffness (WELCOME model['catenary']['k_mean']:
the head then sits between the wire and a spring as stiff as the wire, its span-periodic swing
shared half and half) and a damper cz = 2 zeta_z sqrt(kz m_head) (zeta_z 0.5 of that spring on
the head's mass, m_head from the linear model) lowers the head's peak-to-peak below passive at
200-300 km/h and the force's std more than the force loop alone (kz = 0 gives the former
controller; the front over kz: scenarios/study/fronts.toml). The force integrator still sets
the mean contact force to F_ref (a constant kz term is integrated away); z_mean (tau_z 5 s)
only keeps the spring from fighting the slow mean drift of the head's position.

F_ref: the `f_ref` parameter, else the static contact force of the model description
(welcome.model['static_contact_force'], the mean static force F0), else the mean of the
measured force over the first `ref_samples` steps (the controller holds u = 0 meanwhile).

Default gains Kp 0.1, Ki 2 1/s (chosen on the trade-off front, scenarios/study/fronts.toml and
docs/control-study.md: through the ideal actuator's 10 Hz bandwidth the knee at 200, 250 and 300
km/h; the former Kp 20, Ki 200 without a bandwidth was chatter above the analysis filter, and is
unstable with it), N = 2 pi 100 rad/s; Kd from the plant (kd None): the largest
of KD_CANDIDATES (0.3 s down to 0) for which the discrete loop on WELCOME's linear model (ZOH
plant at the exchange step, through the actuator's bandwidth when WELCOME's
linear_with_actuator carries it, Tustin PID and the head-displacement loop, broken at the
plant's input) is stable with max|S| <= 1.5 (modulus margin 0.67: gain
margins beyond x3 and /1.7, phase margin beyond 39 deg). The derivative is needed where the
contact force has no rate term of its own (contact spring alone: Kd 0.3 s, max|S| 1.31 on the
analytic catenary); where the catenary's damper gives it one (F_c = k_s p + c_s dp/dt, c_s =
235 N s/m on SYT 15/15) a derivative of the force reaches the head's acceleration, i.e. the
control itself, with the loop gain Kd c_s / m_head (9.8 for 0.3 s): there Kd is small (0.03 s
on SYT 15/15). Where no candidate holds with the default head loop (the undamped analytic
catenary), the head loop is weakened along HEAD_SCALES (kz x 0.5, 0.25, 0.1, 0; cz keeps its
damping ratio) until one does; a head loop given in the params is kept as given.
No candidate on a plant: DesignError (give kd). tests/controller_client/controllers/test_pid.py
checks the margins.

Params: kp, ki [1/s], kd [s] (None: from the plant, above), n_filter [rad/s]; kz [N/m] (None: the
catenary's mean stiffness, 0 without one; 0: the force loop alone), cz [N s/m] (None: from
zeta_z), zeta_z (0.5), tau_z [s] (5.0); f_ref [N] (None: the model's F0); ref_samples
(200, used only without F0); du_max [N/s] (None: no rate limit); kb (back-calculation gain,
None: Ki/Kp); force ("contact_force"), applied ("control_force"), displacement ("z_head") and
velocity ("vz_head"): the measurements read.
warm_start(k, history) reconstructs the filter, the integrator and the head's mean position from
the measured rows and the applied control, so a live swap continues the control without a bump.
"""
from __future__ import annotations

import math

import numpy as np

from ..controller import actuator_kind
from ..design.lq import tustin, zoh
from ..design.model import DesignError


class DiscretePID:
    """Tustin PID: integral, filtered derivative, back-calculation anti-windup, saturation, rate limit."""

    def __init__(self, Kp, Ki, Kd, N, Ts, u_min=-math.inf, u_max=math.inf, Kb=None, du_max=math.inf,
                 d_on_meas=False):
        self.Kp, self.Ki, self.Kd, self.N, self.Ts = float(Kp), float(Ki), float(Kd), float(N), float(Ts)
        self.u_min, self.u_max, self.du_max, self.d_on_meas = u_min, u_max, du_max, d_on_meas
        self.Kb = (Ki / Kp if Kp else 1.0 / Ts) if Kb is None else float(Kb)  # back-calculation gain 1/Tt
        self.a = (2.0 - N * Ts) / (2.0 + N * Ts)  # Tustin of Kd N s / (s + N)
        self.b = 2.0 * Kd * N / (2.0 + N * Ts)
        self.clear()

    def clear(self, u_prev: float = 0.0):
        self.I = self.D = self.e1 = self.x1 = self.aw = 0.0
        self.u1 = u_prev
        self.primed = False  # the first step takes e1, x1 from its own sample: no derivative kick

    def prime(self, r: float, y: float) -> None:
        e = r - y
        self.e1, self.x1, self.primed = e, (-y if self.d_on_meas else e), True

    def step(self, r: float, y: float, extra: float = 0.0) -> float:
        """u for the sample y; `extra` (another loop's term) is added before the saturation, so
        the anti-windup sees the sum."""
        e = r - y
        x = -y if self.d_on_meas else e
        self.I += 0.5 * self.Ki * self.Ts * (e + self.e1) + self.Ts * self.Kb * self.aw  # last step's excess
        self.D = self.a * self.D + self.b * (x - self.x1)
        v = self.Kp * e + self.I + self.D + extra
        u = min(self.u_max, max(self.u_min, v))
        if self.du_max < math.inf:
            step = self.du_max * self.Ts
            u = min(self.u1 + step, max(self.u1 - step, u))
        self.aw, self.e1, self.x1, self.u1 = u - v, e, x, u
        return u

    def preset(self, r: float, ys, u_prev: float, extras=None) -> None:
        """Bumpless start from measured history: ys = the measurements at steps j-m..j (oldest
        first) and u_prev = the control applied over the step ending at ys[-1] (u_j-1: what the
        plant measures as the applied force with y_j). The derivative filter is run over ys, the
        integrator set so that step j-1 would have output u_prev, then step j is taken: the
        state is then exactly that of this PID having run unsaturated all along (up to the
        filter's start-up, which decays as a^m). `extras`: step()'s extra term at each of ys
        (None: 0)."""
        ys = [float(v) for v in ys]
        extras = [0.0] * len(ys) if extras is None else [float(v) for v in extras]
        self.clear(u_prev)
        if not ys:
            return
        x_of = (lambda y: -y) if self.d_on_meas else (lambda y: r - y)
        self.x1, self.e1, self.primed = x_of(ys[0]), r - ys[0], True
        for y in ys[1:-1]:
            x = x_of(y)
            self.D = self.a * self.D + self.b * (x - self.x1)
            self.x1, self.e1 = x, r - y
        self.I = u_prev - self.Kp * self.e1 - self.D - extras[-2 if len(ys) > 1 else -1]
        if len(ys) > 1:
            self.step(r, ys[-1], extras[-1])


KD_CANDIDATES = (0.3, 0.1, 0.03, 0.01, 0.003, 0.0)  # s, tried from the largest
MAX_S = 1.5  # the largest |1 / (1 + L)| a default loop may have
ZETA_Z = 0.5  # the head-displacement spring's damping ratio on the head's mass
TAU_Z = 5.0   # s, the time constant of the mean head position the spring pushes back to
HEAD_SCALES = (1.0, 0.5, 0.25, 0.1, 0.0)  # the default head loop, weakened until a kd candidate holds


def head_loop_gains(model: dict, kz: float | None, cz: float | None, zeta_z: float) -> tuple[float, float]:
    """(kz, cz) of the head-displacement loop: kz the given value, else the catenary's mean
    stiffness (model['catenary']['k_mean'], else the linear model's; 0 without either); cz the
    given value, else 2 zeta_z sqrt(kz m_head) with the head's mass from the linear model."""
    from ..design.model import linear_plant

    lp = None
    if model.get("linear") or model.get("linear_model"):
        try:
            lp = linear_plant(model)
        except DesignError:
            lp = None
    if kz is None:
        k_mean = (model.get("catenary") or {}).get("k_mean")
        if k_mean is None and lp is not None:
            k_mean = lp.k_mean
        kz = float(k_mean) if k_mean else 0.0
    if cz is None:
        m_head = lp.masses.get(lp.head_state) if lp is not None else None
        cz = 2.0 * zeta_z * math.sqrt(kz * m_head) if kz > 0 and m_head else 0.0
    return float(kz), float(cz)


def _controller_ss(dt: float, kp: float, ki: float, kd: float, n_filter: float, kz: float, cz: float,
                   tau_z: float):
    """(A, B, C, D) of the discrete controller from (F_c, z_head, vz_head) to -u, as the
    controller computes it: Tustin PID on F_c, kz (z - z_mean) with z_mean's forward-Euler
    recursion, cz vz. The PID Kp + Ki/s + Kd N s/(s + N) in state space before Tustin: the
    integral of e and the filter state xf' = -N xf + e, out Ki xi - Kd N^2 xf + (Kp + Kd N) e
    (the filter state only with a derivative)."""
    if kd:
        Ac, Bc = np.diag([0.0, -n_filter]), np.ones((2, 1))
        Cc, Dc = np.array([[ki, -kd * n_filter ** 2]]), np.array([[kp + kd * n_filter]])
    else:
        Ac, Bc, Cc, Dc = np.zeros((1, 1)), np.ones((1, 1)), np.array([[ki]]), np.array([[kp]])
    Ap, Bp, Cp, Dp = tustin(Ac, Bc, Cc, Dc, dt)
    a = dt / tau_z
    n = Ap.shape[0]
    A = np.zeros((n + 1, n + 1))
    A[:n, :n], A[n, n] = Ap, 1.0 - a
    B = np.zeros((n + 1, 3))
    B[:n, 0], B[n, 1] = Bp[:, 0], a
    C = np.hstack([Cp, [[-kz]]])
    D = np.array([[Dp[0, 0], kz, cz]])
    return A, B, C, D


class _Loop:
    """The ZOH plant from u to (F_c, z_head, vz_head) at dt, with its frequency response on the
    grid max|S| is read on: computed once, then each candidate controller costs little."""

    def __init__(self, model: dict, dt: float):
        from ..design.model import LinearPlant, linear_plant

        lp = linear_plant(model)
        head = (lp.head_state, lp.rate_of(lp.head_state))  # named on the mechanical model (states q, q')
        lw = model.get("linear_with_actuator") or {}
        if lw.get("actuator_included") and len(lw.get("states", ())) > lp.n:
            lp = LinearPlant(*(np.asarray(lw[k], dtype=float) for k in ("A", "B", "C", "D")), list(lw["states"]),
                             list(lw["outputs"]), lp.f0, lp.k_mean)
        rows = [lp.output_row(name) for name in ("contact_force", *head)]
        C = np.vstack([np.ravel(c) for c, _ in rows])
        D = np.vstack([np.ravel(d)[:1] for _, d in rows])
        Ad, Bd = zoh(lp.A, lp.B, dt)  # the ZOH leaves C and D as they are
        self.A, self.B, self.C, self.D = (np.atleast_2d(np.asarray(m, dtype=float)) for m in (Ad, Bd, C, D))
        self.dt = dt
        w = np.logspace(-1, np.log10(0.999 * math.pi / dt), 4000)  # dense: the undamped head mode is a narrow peak
        self.zs = np.exp(1j * w * dt)
        self.Gz = _frequency_response(self.A, self.B, self.C, self.D, self.zs)  # (3, points)

    def quality(self, K) -> tuple[bool, float]:
        Ak, Bk, Ck, Dk = (np.atleast_2d(np.asarray(m, dtype=float)) for m in K)
        # u = -(Ck xc + Dk y), y = C x (+ D u, zero for these outputs of a force input through ZOH)
        if np.any(self.D):
            raise DesignError("pid-ideal: the linear model's force, head and head-rate outputs feed through the "
                              "control directly; the loop check assumes they do not")
        top = np.hstack([self.A - self.B @ Dk @ self.C, -self.B @ Ck])
        bottom = np.hstack([Bk @ self.C, Ak])
        if np.max(np.abs(np.linalg.eigvals(np.vstack([top, bottom])))) >= 1.0:
            return False, math.inf
        Kz = _frequency_response(Ak, Bk, Ck, Dk, self.zs)  # (1 x 3 inputs) flattened per input below
        L = np.einsum("ip,ip->p", Kz.reshape(3, -1), self.Gz)
        return True, float(np.max(1.0 / np.abs(1.0 + L)))


def loop_quality(model: dict, dt: float, kp: float, ki: float, kd: float, n_filter: float,
                 kz: float = 0.0, cz: float = 0.0, tau_z: float = TAU_Z, loop: _Loop | None = None
                 ) -> tuple[bool, float]:
    """(closed loop stable, max|S|) of the controller (Tustin PID on the force, the
    head-displacement loop) against the ZOH linear model (force at the actuated body; through
    the actuator's declared bandwidth when WELCOME's linear_with_actuator carries it) at the
    exchange step dt, the loop broken at the plant's input. In state space: a product of
    transfer functions of this order loses the loop's poles to rounding."""
    loop = loop or _Loop(model, dt)
    return loop.quality(_controller_ss(dt, kp, ki, kd, n_filter, kz, cz, tau_z))


def _frequency_response(A, B, C, D, zs: np.ndarray) -> np.ndarray:
    """C (z I - A)^-1 B + D at the points zs, (outputs x inputs, points) flattened to
    (outputs * inputs, points), through A's eigenvectors (one decomposition, not a solve per point)."""
    n = A.shape[0]
    if n == 0:
        return np.repeat(D.reshape(-1, 1), zs.size, axis=1).astype(complex)
    lam, V = np.linalg.eig(A)
    if np.linalg.cond(V) > 1e8:  # nearly defective: solve per point
        return np.stack([(C @ np.linalg.solve(z * np.eye(n) - A, B) + D).reshape(-1) for z in zs], axis=1)
    CV, VB = C @ V, np.linalg.solve(V, B)
    inv = 1.0 / (zs[None, :] - lam[:, None])  # (n, points)
    out = np.einsum("on,ni,np->oip", CV, VB, inv) + D[:, :, None]
    return out.reshape(-1, zs.size)


def derivative_gain(model: dict, dt: float, kp: float, ki: float, n_filter: float,
                    kz: float = 0.0, cz: float = 0.0, tau_z: float = TAU_Z, scalable: bool = False
                    ) -> tuple[float, float, float]:
    """(kd, kz, cz): the largest of KD_CANDIDATES whose loop is stable with max|S| <= MAX_S, with
    the head loop as given or, when `scalable` (its gains are the defaults), the first of
    HEAD_SCALES (kz x scale, cz x sqrt(scale): the same damping ratio) that has such a kd."""
    loop = _Loop(model, dt)
    for scale in HEAD_SCALES if scalable else (1.0,):
        kzs, czs = kz * scale, cz * math.sqrt(scale)
        for kd in KD_CANDIDATES:
            stable, max_s = loop_quality(model, dt, kp, ki, kd, n_filter, kzs, czs, tau_z, loop)
            if stable and max_s <= MAX_S:
                return kd, kzs, czs
    raise DesignError(f"pid-ideal: no derivative gain of {KD_CANDIDATES} s gives a stable loop with "
                      f"max|S| <= {MAX_S} on this plant (kp {kp:g}, ki {ki:g}, kz {kz:g}, cz {cz:g}"
                      f"{', the head loop scaled down to 0' if scalable else ''}); give kd (and kp, ki, kz, cz)")


class PIDIdeal:
    def plant_problems(self, model: dict) -> list[str]:
        """What reset would refuse, from the model alone: no actuator, a head loop without the
        head's measurements, or no stable default loop."""
        kind = actuator_kind(model)
        if kind == "none":
            return ["pid-ideal has no actuator to act through (plant.actuator = \"none\"): set plant.actuator = "
                    "\"head\" (the thesis's ideal case) or \"frame\""]
        kz, cz = head_loop_gains(model, self.kz_given, self.cz_given, self.zeta_z)
        names = [m[0] for m in model.get("measurements") or ()]
        missing = [n for n, g in ((self.displacement, kz), (self.velocity, cz)) if g and names and n not in names]
        if missing:
            return [f"pid-ideal's head-displacement loop reads {missing}, which this plant does not measure: "
                    "set controller.params kz = 0 and cz = 0 (the force loop alone)"]
        if self.kd_given is not None or not model.get("dt"):
            return []
        try:
            derivative_gain(model, float(model["dt"]), self.kp, self.ki, self.n_filter, kz, cz, self.tau_z,
                            self.head_scalable)
        except DesignError as e:
            other = "" if kind == "head" else "; or set plant.actuator = \"head\" (the thesis's ideal case)"
            return [f"{e} (actuator {kind!r}){other}"]
        return []

    def __init__(self, kp: float = 0.1, ki: float = 2.0, kd: float | None = None,
                 n_filter: float = 2 * math.pi * 100, kz: float | None = None, cz: float | None = None,
                 zeta_z: float = ZETA_Z, tau_z: float = TAU_Z, f_ref: float | None = None, ref_samples: int = 200,
                 du_max: float | None = None, kb: float | None = None, force: str = "contact_force",
                 applied: str = "control_force", displacement: str = "z_head", velocity: str = "vz_head"):
        self.kp, self.ki, self.n_filter = float(kp), float(ki), float(n_filter)
        self.kd_given = self.kd = None if kd is None else float(kd)
        self.kz_given = None if kz is None else float(kz)
        self.cz_given = None if cz is None else float(cz)
        self.zeta_z, self.tau_z = float(zeta_z), float(tau_z)
        if not self.tau_z > 0.0:
            raise ValueError(f"pid-ideal: tau_z must be > 0 s (got {tau_z!r})")
        self.kz = self.cz = 0.0
        self.f_ref_param = None if f_ref is None else float(f_ref)
        self.ref_samples = int(ref_samples)
        self.du_max = math.inf if du_max is None else float(du_max)
        self.kb = None if kb is None else float(kb)
        self.force, self.applied = force, applied
        self.displacement, self.velocity = displacement, velocity
        self.head_scalable = kz is None and cz is None

    def reset(self, welcome) -> None:
        model = welcome.model or {}
        self._i = welcome.measurement_index(self.force)
        names = [s.name for s in welcome.measurements]
        self._i_applied = names.index(self.applied) if self.applied in names else None
        c = welcome.controls[0]
        self._rest = [0.0] * (len(welcome.controls) - 1)
        self.kz, self.cz = head_loop_gains(model, self.kz_given, self.cz_given, self.zeta_z)
        for name, gain in ((self.displacement, self.kz), (self.velocity, self.cz)):
            if gain and name not in names:
                raise DesignError(f"pid-ideal's head-displacement loop reads {name!r}, which this plant does not "
                                  "measure: set controller.params kz = 0 and cz = 0 (the force loop alone)")
        self.kd = self.kd_given
        if self.kd is None:
            self.kd, self.kz, self.cz = derivative_gain(model, welcome.dt, self.kp, self.ki, self.n_filter,
                                                        self.kz, self.cz, self.tau_z, self.head_scalable)
        self._i_z = names.index(self.displacement) if self.kz else None
        self._i_v = names.index(self.velocity) if self.cz else None
        self.pid = DiscretePID(self.kp, self.ki, self.kd, self.n_filter, welcome.dt, c.lo, c.hi,
                               Kb=self.kb, du_max=self.du_max, d_on_meas=True)
        self._a_z = welcome.dt / self.tau_z
        self.z_mean = None
        self.f_ref = self.f_ref_param
        if self.f_ref is None:
            f0 = model.get("static_contact_force")
            self.f_ref = None if f0 is None else float(f0)
        self._acc: list[float] = []

    def _head_term(self, y) -> float:
        """-kz (z - z_mean) - cz vz at this sample, then z_mean's step (forward Euler, tau_z)."""
        if self._i_z is None and self._i_v is None:
            return 0.0
        term = 0.0
        if self._i_z is not None:
            z = y[self._i_z]
            if self.z_mean is None:
                self.z_mean = z
            term -= self.kz * (z - self.z_mean)
            self.z_mean += self._a_z * (z - self.z_mean)
        if self._i_v is not None:
            term -= self.cz * y[self._i_v]
        return term

    def warm_start(self, k: int, history) -> None:
        """Start bumpless from measured rows [k, y...] (oldest first) before step k (a row for
        step k itself is left for __call__): the head's mean position run over the rows, the
        derivative filter on the measured force, the integrator continuing from the applied
        control (measurement `applied`, control_force) less the head loop's share."""
        rows = [list(r) for r in history]
        past = [r for r in rows if r[0] < k]
        if not past:
            return
        ys = [r[1 + self._i] for r in past]
        if self.f_ref is None:
            self.f_ref = sum(ys) / len(ys)
        u_prev = past[-1][1 + self._i_applied] if self._i_applied is not None else 0.0
        # the head's mean position: the rows' mean (the old controller's 5 s mean is not in 50 rows),
        # then run over them with the head loop's term at each row
        self.z_mean = (sum(r[1 + self._i_z] for r in past) / len(past)) if self._i_z is not None else None
        extras = [self._head_term(r[1:]) for r in past]
        self.pid.preset(self.f_ref, ys, u_prev, extras)

    def __call__(self, k: int, y) -> list[float]:
        f = y[self._i]
        if self.f_ref is None:  # learn the reference from the first samples, u = 0 meanwhile
            self._acc.append(f)
            if len(self._acc) < self.ref_samples:
                return [0.0, *self._rest]
            self.f_ref = sum(self._acc) / len(self._acc)
            self.pid.preset(self.f_ref, self._acc[-3:], 0.0)
        if not self.pid.primed:
            self.pid.prime(self.f_ref, f)
        return [self.pid.step(self.f_ref, f, self._head_term(y)), *self._rest]
