"""One implicit step of catenary + pantograph with the moving unilateral penalty contact.

Both are integrated with the same Newmark rule (average acceleration), as one monolithic
system, and the catenary's matrix S = K + a0 M + a1 C stays factorised for the whole run:

- the catenary's step without contact, u0 = S^-1 b, and the response to the contact load,
  G = S^-1 g(x), come from one solve with two right-hand sides (g(x): Hermite weights of
  the contact point on the contact wire at the step's end);
- the contact force F, the slack droppers' corrections c (a slack dropper's linear force
  N0 + k_d B^T u cancelled by an equal load, the columns S^-1 B precomputed) and the
  pantograph's coordinates q (small dense Newmark matrix, the stroke stops as
  piecewise-linear springs) solve one small dense system; its active sets (contact
  closed?, which droppers slack, each stop's side) are found by iterating to a fixed
  point (usually 1-2 passes, warm-started from the last step);
- then u = u0 + G F + Z_s c.

So the contact stiffness (50 kN/m), the slack droppers and the stops are all treated
implicitly and exactly (no lagged forces, no stability limit), and nothing is refactorised.

With the compiled kernel the small system (the pantograph's load, the iteration, its update)
is one call into _fesmall.c; the Python iteration here is its twin and reference (the
numpy kernel uses it, and the static equilibrium always).

Stops as in models/pantograph/dynamics.py: a head without roll has one stop of ks on its
stroke d.q = z_head - z_below; a rolling head has one stop of ks/2 in each suspension unit,
on the unit's stroke z_head +- b roll - z_below, so the stops bound the roll as well.
"""

from __future__ import annotations

import numpy as np

from plant_server.models.pantograph.chain import Chain
from plant_server.models.fe.kernel import StepKernel, compiled_kernel
from plant_server.models.fe.model import NEWMARK_GAMMA, FEModel, newmark_constants
from plant_server.models.pantograph.linearize import mck_matrices

MAX_PASSES = 30
_NO_SLACK, _NO_C = np.zeros(0, dtype=np.int64), np.zeros(0)
_C = compiled_kernel()

__all__ = ["CoupledStepper", "MAX_PASSES"]


class CoupledStepper:
    """State and step of the FE catenary + pantograph chain (coordinates of pantograph/chain.py)."""

    def __init__(self, model: FEModel, chain: Chain, h: float, slack: bool, compiled: bool | None = None,
                 kernel: StepKernel | None = None):
        if chain.modal:
            raise ValueError("a pantograph set with a modal catenary mass (thesis-3mass) models the catenary "
                             "itself; on the FE catenary use its pantograph without it (e.g. thesis-2mass)")
        self.model, self.chain, self.h, self.slack_on = model, chain, float(h), bool(slack)
        self.side = model.newmark_side(self.h)
        self.c = newmark_constants(self.h)
        a0, a1, a2, a3, a4, a5 = self.c
        al, be = model.alpha, model.beta
        self._cm = (a0 + al * a1, a2 + al * a4, a3 + al * a5)  # M (..) terms of b, C = al M + be K
        self._ck = (be * a1, be * a4, be * a5)
        # several pantographs on one catenary share one kernel (models/fe/multi_step.py)
        self.kernel = kernel or StepKernel(model, self.side, self.h, self._cm, self._ck, compiled)
        self._w = (self.h * (1.0 - NEWMARK_GAMMA), self.h * NEWMARK_GAMMA)
        Mp, Cp, Kp, bu = mck_matrices(chain, 0.0)  # k_cat = 0: no contact spring inside
        self.Mp, self.Cp, self.Kp, self.bu = Mp, Cp, Kp, bu
        self.Sp = Kp + a0 * Mp + a1 * Cp
        self._Sp_inv = np.linalg.inv(self.Sp)  # the common case's pantograph block (no stop engaged)
        m, hd = chain.n_q, chain.n_bodies - 1
        self.m, self.head = m, hd
        self.e_head = np.eye(m)[hd]
        self.d = self.e_head - (np.eye(m)[hd - 1] if hd else 0.0)  # head relative to the body below
        self.stops = self._stop_units()
        self._no_stop = (0,) * len(self.stops)  # every stop inside its free stroke
        self._free_terms = self._compute_stop_terms(self._no_stop)  # the common case, once
        self.e_aero = np.eye(m)[chain.aero_body]
        self.kc = chain.k_contact
        self.pen0 = chain.f_static / chain.k_contact  # contact spring's static compression
        nd = model.N0.size
        self.n, self.nd = model.n, nd
        self.on, self.slack, self.sigma = False, np.zeros(nd, dtype=bool), self._no_stop
        self.passes_max, self.unconverged = 0, 0
        self._compiled_small = self._small_buffers() if self.kernel.compiled else None
        self.reset_state()

    @property
    def compiled_small(self) -> bool:
        """Its small system (contact, droppers, stops) is solved in C (_fesmall.c)."""
        return self._compiled_small is not None

    def _small_buffers(self) -> dict:
        """The compiled small system's fixed inputs and its state, output and work arrays."""
        m, nd, model = self.m, self.nd, self.model
        units = self.stops if self.chain.ks else ()  # without a stop stiffness no stop can engage
        size = m + 1 + nd
        consts = np.array(self.c + self._w + (float(self.chain.ds or 0.0), self.kc, model.kd, 0.0))
        return {"mats": np.ascontiguousarray(np.stack((self.Sp, self.Mp, self.Cp)), dtype=float),
                "stop_dv": np.ascontiguousarray(np.array([dv for dv, _, _ in units]).reshape(len(units), m)),
                "stop_k": np.array([k for _, k, _ in units], dtype=float), "consts": consts,
                "Z": np.ascontiguousarray(self.side.Z), "BZ": np.ascontiguousarray(self.side.BZ),
                "d_up": np.ascontiguousarray(model.d_up, dtype=np.int64),
                "d_cw": np.ascontiguousarray(model.d_cw, dtype=np.int64),
                "N0": np.ascontiguousarray(model.N0, dtype=float), "on": np.zeros(1, dtype=np.int64),
                "sigma": np.zeros(len(units), dtype=np.int64), "s": np.zeros(nd, dtype=np.int64), "c": np.zeros(nd),
                "info": np.zeros(5), "work": np.zeros(size * (size + 1) + 4 * nd)}

    def reset_state(self):
        n, m = self.model.n, self.m
        self.u, self.v, self.a = np.zeros(n), np.zeros(n), np.zeros(n)
        self.q, self.qd, self.qdd = np.zeros(m), np.zeros(m), np.zeros(m)
        self.F = self.f_stop = 0.0
        self.on, self.slack[:], self.sigma = False, False, self._no_stop

    def _stop_units(self) -> tuple:
        """(stroke vector, stiffness, outer product) of each stop: one on the head's stroke,
        or, for a rolling head, one of ks/2 per suspension unit (stroke d.q +- b roll)."""
        chain, ks = self.chain, self.chain.ks
        if chain.i_roll < 0:
            units = ((self.d, ks),)
        else:
            e_roll = np.eye(self.m)[chain.i_roll]
            units = tuple((self.d + sign * chain.b * e_roll, 0.5 * ks) for sign in (1.0, -1.0))
        return tuple((dv, k, np.outer(dv, dv)) for dv, k in units)

    def stop_terms(self, sigma) -> tuple:
        return self._free_terms if sigma == self._no_stop else self._compute_stop_terms(sigma)

    def _compute_stop_terms(self, sigma) -> tuple:
        """(matrix, load) the active stops add to the pantograph's rows: a stop on side s
        (+-1) beyond its free stroke ds is the spring k (d.q - s ds) on its stroke d.q. One stop
        gives exactly the single stop's operations of before (a head without roll: bit for bit)."""
        ds = self.chain.ds
        mats = [k * dd for (_, k, dd), sg in zip(self.stops, sigma) if sg]
        loads = [(sg * k * ds) * dv for (dv, k, _), sg in zip(self.stops, sigma)]
        mat = mats[0] if len(mats) == 1 else (mats[0] + mats[1] if mats else 0.0)
        return mat, (loads[0] if len(loads) == 1 else loads[0] + loads[1])

    def stop_sides(self, q) -> tuple:
        ds = self.chain.ds
        return tuple(1 if (rel := float(dv @ q)) > ds else (-1 if rel < -ds else 0) for dv, _, _ in self.stops)

    def stop_force(self, q, sigma) -> float:
        """Vertical force of the stops on the head (the sum over the units), N."""
        if sigma == self._no_stop:
            return 0.0
        ds = self.chain.ds
        forces = [-k * (float(dv @ q) - sg * ds) if sg else 0.0 for (dv, k, _), sg in zip(self.stops, sigma)]
        return forces[0] if len(forces) == 1 else forces[0] + forces[1]

    def r_vec(self, y: float) -> np.ndarray:
        """Contact point on the strip: z_head + y roll."""
        r = self.e_head.copy()
        if self.chain.i_roll >= 0:
            r[self.chain.i_roll] = y
        return r

    # -- the small system ----------------------------------------------------------
    def solve_common(self, bq, r, u0, G, gi, gv, h0):
        """The small system in its common active set -- contact closed, every dropper taut, no
        stop engaged -- by the Schur complement on the pantograph block (Sp^-1 once per run):
        q = Sp^-1 (bq - r F), F from the contact row. None when the answer leaves that set (then
        solve_small iterates from it as always). The same equations as solve_small's pass in
        that set, a few small products instead of assembling and factorising its matrix."""
        model, kc = self.model, self.kc
        gG = float(gv @ G[gi])
        gu0 = float(gv @ u0[gi])
        Pi = self._Sp_inv
        Pr, Pb = Pi @ r, Pi @ bq
        gap = self.pen0 - h0 - gu0
        F = (kc * gap + kc * float(r @ Pb)) / (1.0 + kc * gG + kc * float(r @ Pr))
        q = Pb - Pr * F
        if float(r @ q) + gap - gG * F <= 0.0:
            return None
        if self.slack_on:
            gZ = gv @ self.side.Z[gi]
            if np.any(model.N0 + model.kd * ((u0[model.d_up] - u0[model.d_cw]) + gZ * F) < 0.0):
                return None
        if self.chain.ks and self.stop_sides(q) != self._no_stop:
            return None
        self.passes_max = max(self.passes_max, 1)
        return q, F, _NO_SLACK, _NO_C, 0.0

    def solve_small(self, side, Sp, bq, r, u0, G, gi, gv, h0):
        model, kc, m = self.model, self.kc, self.m
        kd = model.kd
        gG = float(gv @ G[gi])
        gu0 = float(gv @ u0[gi])
        gZ = gv @ side.Z[gi]                       # = B^T S^-1 g (S symmetric)
        BTu0 = u0[model.d_up] - u0[model.d_cw]
        N0 = model.N0
        ks = self.chain.ks
        on, slack, sigma = self.on, self.slack.copy(), self.sigma
        for passes in range(1, MAX_PASSES + 1):
            s = np.flatnonzero(slack)
            ns = s.size
            A = np.zeros((m + 1 + ns, m + 1 + ns))
            b = np.zeros(m + 1 + ns)
            stop_mat, stop_load = self.stop_terms(sigma)
            A[:m, :m] = Sp + stop_mat
            A[:m, m] = r
            b[:m] = bq + stop_load
            if on:
                A[m, :m] = -kc * r
                A[m, m] = 1.0 + kc * gG
                A[m, m + 1:] = kc * gZ[s]
                b[m] = kc * (self.pen0 - h0 - gu0)
            else:
                A[m, m] = 1.0
            if ns:
                A[m + 1:, m] = -kd * gZ[s]
                A[m + 1:, m + 1:] = np.eye(ns) - kd * side.BZ[np.ix_(s, s)]
                b[m + 1:] = N0[s] + kd * BTu0[s]
            z = np.linalg.solve(A, b)
            q, F, c = z[:m], z[m], z[m + 1:]
            pen = float(r @ q) + self.pen0 - h0 - gu0 - gG * F - float(gZ[s] @ c)
            new_on = pen > 0.0
            new_slack = slack
            if self.slack_on:
                n_lin = N0 + kd * (BTu0 + gZ * F + side.BZ[:, s] @ c)
                new_slack = n_lin < 0.0
            new_sigma = self.stop_sides(q) if ks else self._no_stop
            if new_on == on and new_sigma == sigma and np.array_equal(new_slack, slack):
                break
            on, slack, sigma = new_on, new_slack, new_sigma
        else:
            self.unconverged += 1
        self.passes_max = max(self.passes_max, passes)
        self.on, self.slack, self.sigma = on, slack, sigma
        return q, (F if on else 0.0), s, c, self.stop_force(q, sigma)

    def _step_compiled(self, f_ext1, r, u0, G, gi, gv, h0) -> tuple:
        """The pantograph's load, solve_small's iteration and the pantograph's update in C
        (_fesmall.c), from the same state to the same state; (F, slack droppers, corrections)."""
        b = self._compiled_small
        b["on"][0] = self.on
        if b["sigma"].size:
            b["sigma"][:] = self.sigma
        b["consts"][11] = self.pen0 - h0
        self.slack = np.ascontiguousarray(self.slack, dtype=bool)
        pq = np.empty((3, self.m))
        _C.small(b["mats"], r, f_ext1, self.q, self.qd, self.qdd, b["stop_dv"], b["stop_k"], b["consts"], u0, G,
                 gi, gv, b["Z"], b["BZ"], b["d_up"], b["d_cw"], b["N0"], self.slack_on, MAX_PASSES, b["on"],
                 self.slack, b["sigma"], pq, b["s"], b["c"], b["info"], b["work"])
        F, f_stop, passes, converged, ns = b["info"].tolist()
        self.on = bool(b["on"][0])
        if b["sigma"].size:
            self.sigma = tuple(b["sigma"].tolist())
        if not converged:
            self.unconverged += 1
        self.passes_max = max(self.passes_max, int(passes))
        self.q, self.qd, self.qdd = pq
        self.F, self.f_stop = F, f_stop
        ns = int(ns)
        return F, b["s"][:ns], b["c"][:ns]

    # -- static equilibrium ----------------------------------------------------------
    def static(self, x: float, y: float, f_ext: np.ndarray) -> None:
        """Static equilibrium at contact position x (stagger y) under the constant forces."""
        model, side = self.model, self.model.static
        self.reset_state()
        gi, gv, h0 = model.contact_vector(x)
        rhs = np.zeros(model.n)
        rhs[gi] = gv
        G = side.solve(rhs)
        self.on = True
        q, F, s, c, f_stop = self.solve_small(side, self.Kp, f_ext, self.r_vec(y), np.zeros(model.n), G,
                                               gi, gv, h0)
        self.u = G * F + side.Z[:, s] @ c
        self.q, self.F, self.f_stop = q, F, f_stop

    # -- one Newmark step --------------------------------------------------------------
    def step(self, x1: float, y1: float, f_ext1: np.ndarray) -> None:
        """Advance h to the state at contact position x1 (stagger y1) under forces f_ext1."""
        model, kern = self.model, self.kernel
        a0, a1, a2, a3, a4, a5 = self.c
        gi, gv, h0 = model.contact_vector(x1)
        kern.predict(self.u, self.v, self.a, gi, gv)
        r = self.r_vec(y1)
        w0, w1 = self._w
        if self._compiled_small is not None:
            F, s, c = self._step_compiled(f_ext1, r, kern.u0, kern.G, gi, gv, h0)
            kern.update(self.u, self.v, self.a, F, s, c, a0, a2, a3, w0, w1)
            return
        q, qd, qdd = self.q, self.qd, self.qdd
        bq = f_ext1 + self.Mp @ (a0 * q + a2 * qd + a3 * qdd) + self.Cp @ (a1 * q + a4 * qd + a5 * qdd)
        common = self.on and self.sigma == self._no_stop and not self.slack.any()
        out = self.solve_common(bq, r, kern.u0, kern.G, gi, gv, h0) if common else None
        if out is None:
            out = self.solve_small(self.side, self.Sp, bq, r, kern.u0, kern.G, gi, gv, h0)
        q1, F, s, c, f_stop = out
        kern.update(self.u, self.v, self.a, F, s, c, a0, a2, a3, w0, w1)
        qdd1 = a0 * (q1 - q) - a2 * qd - a3 * qdd
        self.qd = qd + w0 * qdd + w1 * qdd1
        self.q, self.qdd = q1, qdd1
        self.F, self.f_stop = F, f_stop
