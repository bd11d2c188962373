"""Several pantographs on one FE catenary: the coupled implicit step of models/fe/step.py with
P contact points on the same wires (a train's pantographs, issue #27).

Per Newmark step, as for one pantograph (step.py says why each part is implicit):
- the catenary's predict gives u0 = S^-1 b and G_0 = S^-1 g_0 (g_i: the Hermite weights of
  pantograph i's contact point at the step's end), one more substitution per further contact
  point gives G_i = S^-1 g_i with the same factor (kernel.response);
- the small dense system holds every pantograph's coordinates q_i, every contact force F_i and
  the slack droppers' corrections c; the contacts couple through the wire's response:
  the wire under contact i moves by g_i . (u0 + sum_j G_j F_j + Z_s c), so contact row i
  carries kc_i (g_i . G_j) F_j for every j, and a slack dropper's row every g_j . Z;
  its active sets (each contact closed?, which droppers slack, each pantograph's stops) are
  iterated to a fixed point, warm-started from the last step;
- then u = u0 + sum_j G_j F_j + Z_s c.

Each pantograph keeps its own CoupledStepper for what is its own (its Newmark matrices, stops,
contact spring, state q, qd, qdd, F); the catenary's state u, v, a and the slack set are this
object's. One pantograph never comes here: plants run step.py's CoupledStepper alone, so a
single pantograph is stepped exactly as before.
"""

from __future__ import annotations

import numpy as np

from plant_server.models.fe.model import NEWMARK_GAMMA, FEModel
from plant_server.models.fe.kernel import compiled_kernel
from plant_server.models.fe.step import MAX_PASSES, CoupledStepper
from plant_server.models.pantograph.chain import Chain

__all__ = ["MultiStepper", "MAX_PANTOGRAPHS"]

MAX_PANTOGRAPHS = 16  # _femulti.c's MAX_PANTOGRAPHS
_NO_SLACK, _NO_C = np.zeros(0, dtype=np.int64), np.zeros(0)
_C = compiled_kernel()


class MultiStepper:
    """State and step of the FE catenary with the pantographs `chains` on it (leading first)."""

    def __init__(self, model: FEModel, chains: list[Chain], h: float, slack: bool, compiled: bool | None = None):
        if len(chains) < 2:
            raise ValueError("MultiStepper is for two or more pantographs; one is step.CoupledStepper's")
        if len(chains) > MAX_PANTOGRAPHS:
            raise ValueError(f"{len(chains)} pantographs on one catenary: at most {MAX_PANTOGRAPHS} (a train's)")
        first = CoupledStepper(model, chains[0], h, slack, compiled)
        self.heads = [first] + [CoupledStepper(model, ch, h, slack, compiled, kernel=first.kernel)
                                for ch in chains[1:]]
        self.model, self.h, self.slack_on, self.kernel = model, float(h), bool(slack), first.kernel
        self.side, self.c = first.side, first.c
        self._w = (self.h * (1.0 - NEWMARK_GAMMA), self.h * NEWMARK_GAMMA)
        n, nd = model.n, model.N0.size
        self.n, self.nd = n, nd
        self._G = [np.zeros(n) for _ in chains[1:]]                       # G_1.. (G_0 is the kernel's)
        self._win = [np.zeros(2, dtype=np.int64) for _ in chains[1:]]
        self.passes_max, self.unconverged = 0, 0
        self._Sp_inv = [np.linalg.inv(hd.Sp) for hd in self.heads]  # the common case's blocks, once per run
        self._Zc = np.ascontiguousarray(self.side.Z)                   # rows gi of Z: contiguous
        self._compiled_small = self._small_buffers() if self.kernel.compiled else None
        self.reset_state()

    @property
    def compiled_small(self) -> bool:
        """Its small system is solved in C (_femulti.c; solve_small is its twin)."""
        return self._compiled_small is not None

    def _small_buffers(self) -> dict:
        """The compiled small system's fixed inputs and its output and work arrays."""
        heads, model = self.heads, self.model
        P, nd, mq = len(heads), self.nd, sum(hd.m for hd in heads)
        units = [hd.stops if hd.chain.ks else () for hd in heads]  # without a stop stiffness none engages
        size = mq + P + nd
        return {"ms": np.array([hd.m for hd in heads], dtype=np.int64),
                "mats": np.concatenate([np.stack((hd.Sp, hd.Mp, hd.Cp)).ravel() for hd in heads]),
                "nus": np.array([len(u) for u in units], dtype=np.int64),
                "stop_dv": np.array([x for u in units for dv, _, _ in u for x in dv], dtype=float),
                "stop_k": np.array([k for u in units for _, k, _ in u], dtype=float),
                "ds": np.array([float(hd.chain.ds or 0.0) for hd in heads]),
                "kc": np.array([hd.kc for hd in heads]),
                "consts": np.array(self.c + self._w + (model.kd,)),
                "BZ": np.ascontiguousarray(self.side.BZ), "N0": np.ascontiguousarray(model.N0, dtype=float),
                "on": np.zeros(P, dtype=np.int64), "sigma": np.zeros(sum(len(u) for u in units), dtype=np.int64),
                "pq": np.zeros(3 * mq), "s": np.zeros(nd, dtype=np.int64), "c": np.zeros(nd), "F": np.zeros(P),
                "f_stop": np.zeros(P), "info": np.zeros(3), "work": np.zeros(size * (size + 1) + nd + mq),
                "units": [len(u) for u in units]}

    def _step_compiled(self, f_exts, rs, u0, Gs, contacts) -> tuple:
        """solve_small's iteration and every pantograph's update in C (_femulti.c), from the same
        state to the same state; (F per pantograph, slack droppers, corrections)."""
        b, heads, model = self._compiled_small, self.heads, self.model
        gG = np.array([[float(gv @ G[gi]) for G in Gs] for gi, gv, _ in contacts])
        gap = np.array([hd.pen0 - h0 - float(gv @ u0[gi]) for hd, (gi, gv, h0) in zip(heads, contacts)])
        gZ = np.concatenate([gv @ self._Zc[gi] for gi, gv, _ in contacts]) if self.nd else np.zeros(0)
        BTu0 = u0[model.d_up] - u0[model.d_cw]
        b["on"][:] = [hd.on for hd in heads]
        if b["sigma"].size:
            b["sigma"][:] = [x for hd, nu in zip(heads, b["units"]) if nu for x in hd.sigma]
        cat = np.concatenate
        _C.multi(b["ms"], b["mats"], cat(rs), cat(f_exts), cat([hd.q for hd in heads]),
                 cat([hd.qd for hd in heads]), cat([hd.qdd for hd in heads]), b["nus"], b["stop_dv"], b["stop_k"],
                 b["ds"], b["kc"], gap, b["consts"], gG.ravel(), gZ, BTu0, b["BZ"], b["N0"], self.slack_on,
                 MAX_PASSES, b["on"], self.slack, b["sigma"], b["pq"], b["s"], b["c"], b["F"], b["f_stop"],
                 b["info"], b["work"])
        passes, converged, ns = b["info"].tolist()
        if not converged:
            self.unconverged += 1
        self.passes_max = max(self.passes_max, int(passes))
        mq = int(b["ms"].sum())
        pq, at, first = b["pq"], 0, 0
        for hd, nu in zip(heads, b["units"]):
            m = hd.m
            hd.q, hd.qd, hd.qdd = (pq[k * mq + at:k * mq + at + m].copy() for k in range(3))
            at += m
            if nu:
                hd.sigma = tuple(int(v) for v in b["sigma"][first:first + nu])
                first += nu
        on = b["on"].tolist()
        F = b["F"].tolist()
        for i, hd in enumerate(heads):
            hd.on, hd.F, hd.f_stop = bool(on[i]), F[i], float(b["f_stop"][i])
        ns = int(ns)
        return F, b["s"][:ns], b["c"][:ns]

    def reset_state(self):
        n = self.model.n
        self.u, self.v, self.a = np.zeros(n), np.zeros(n), np.zeros(n)
        self.slack = np.zeros(self.nd, dtype=bool)
        for hd in self.heads:
            hd.reset_state()

    # -- the small system ----------------------------------------------------------
    def solve_common(self, bqs, rs, u0, Gs, contacts):
        """The small system in its common active set -- every contact closed, every dropper taut,
        no stop engaged -- by the Schur complement on each pantograph's block: q_i = Sp_i^-1 (bq_i
        - r_i F_i), the forces from P contact rows. None when the answer leaves that set (then
        solve_small iterates from it). The same equations as solve_small's in that set."""
        heads, P = self.heads, len(self.heads)
        A, b = np.empty((P, P)), np.empty(P)
        Pr, Pb, gaps = [], [], []
        for i, (hd, (gi, gv, h0)) in enumerate(zip(heads, contacts)):
            Pi = self._Sp_inv[i]
            Pr.append(Pi @ rs[i])
            Pb.append(Pi @ bqs[i])
            kc = hd.kc
            gaps.append(hd.pen0 - h0 - float(gv @ u0[gi]))
            for j, G in enumerate(Gs):
                A[i, j] = kc * float(gv @ G[gi])
            A[i, i] += 1.0 + kc * float(rs[i] @ Pr[i])
            b[i] = kc * (gaps[i] + float(rs[i] @ Pb[i]))
        F = np.linalg.solve(A, b)
        qs = [Pb[i] - Pr[i] * F[i] for i in range(P)]
        for i, (hd, (gi, gv, _)) in enumerate(zip(heads, contacts)):
            if float(rs[i] @ qs[i]) + gaps[i] - sum(float(gv @ G[gi]) * F[j] for j, G in enumerate(Gs)) <= 0.0:
                return None
            if hd.chain.ks and hd.stop_sides(qs[i]) != hd.sigma:
                return None
        if self.slack_on:
            model = self.model
            n_lin = model.N0 + model.kd * (u0[model.d_up] - u0[model.d_cw])
            for (gi, gv, _), f in zip(contacts, F):
                n_lin = n_lin + (model.kd * f) * (gv @ self._Zc[gi])
            if np.any(n_lin < 0.0):
                return None
        self.passes_max = max(self.passes_max, 1)
        return qs, [float(f) for f in F], _NO_SLACK, _NO_C, [0.0] * P

    def solve_small(self, side, Sps, bqs, rs, u0, Gs, contacts) -> tuple:
        """Every pantograph's q_i, F_i and the slack droppers' corrections c in one dense system,
        active sets iterated (step.CoupledStepper.solve_small's, for P contacts).
        contacts: (gi, gv, h0) per pantograph. Returns (qs, Fs, s, c, stop forces)."""
        model, heads = self.model, self.heads
        kd, N0 = model.kd, model.N0
        P = len(heads)
        ms = [hd.m for hd in heads]
        off = np.concatenate(([0], np.cumsum(ms))).astype(int)
        mq = int(off[-1])
        gG = np.array([[float(gv @ Gj[gi]) for Gj in Gs] for gi, gv, _ in contacts])   # g_i . G_j
        gu0 = np.array([float(gv @ u0[gi]) for gi, gv, _ in contacts])
        Z = self._Zc if side is self.side else side.Z
        gZ = np.array([gv @ Z[gi] for gi, gv, _ in contacts]).reshape(P, self.nd)  # g_i . Z
        BTu0 = u0[model.d_up] - u0[model.d_cw]
        gap = np.array([hd.pen0 - h0 for hd, (_, _, h0) in zip(heads, contacts)]) - gu0
        kcs = np.array([hd.kc for hd in heads])
        on = [hd.on for hd in heads]
        sigma = [hd.sigma for hd in heads]
        slack = self.slack.copy()
        for passes in range(1, MAX_PASSES + 1):
            s = np.flatnonzero(slack)
            ns = s.size
            N = mq + P + ns
            A, b = np.zeros((N, N)), np.zeros(N)
            for i, hd in enumerate(heads):
                qi = slice(off[i], off[i + 1])
                stop_mat, stop_load = hd.stop_terms(sigma[i])
                A[qi, qi] = Sps[i] + stop_mat
                A[qi, mq + i] = rs[i]
                b[qi] = bqs[i] + stop_load
                row = mq + i
                if on[i]:
                    A[row, qi] = -kcs[i] * rs[i]
                    A[row, mq:mq + P] = kcs[i] * gG[i]
                    A[row, row] += 1.0
                    A[row, mq + P:] = kcs[i] * gZ[i, s]
                    b[row] = kcs[i] * gap[i]
                else:
                    A[row, row] = 1.0
            if ns:
                A[mq + P:, mq:mq + P] = -kd * gZ[:, s].T
                A[mq + P:, mq + P:] = np.eye(ns) - kd * side.BZ[np.ix_(s, s)]
                b[mq + P:] = N0[s] + kd * BTu0[s]
            z = np.linalg.solve(A, b)
            qs = [z[off[i]:off[i + 1]] for i in range(P)]
            F, c = z[mq:mq + P], z[mq + P:]
            pen = np.array([float(rs[i] @ qs[i]) for i in range(P)]) + gap - gG @ F - gZ[:, s] @ c
            new_on = [bool(p > 0.0) for p in pen]
            new_slack = slack
            if self.slack_on:
                new_slack = N0 + kd * (BTu0 + gZ.T @ F + side.BZ[:, s] @ c) < 0.0
            new_sigma = [hd.stop_sides(q) if hd.chain.ks else sg for hd, q, sg in zip(heads, qs, sigma)]
            if new_on == on and new_sigma == sigma and np.array_equal(new_slack, slack):
                break
            on, slack, sigma = new_on, new_slack, new_sigma
        else:
            self.unconverged += 1
        self.passes_max = max(self.passes_max, passes)
        self.slack = slack
        forces = []
        for i, hd in enumerate(heads):
            hd.on, hd.sigma = on[i], sigma[i]
            forces.append(float(F[i]) if on[i] else 0.0)
        stops = [hd.stop_force(q, sg) for hd, q, sg in zip(heads, qs, sigma)]
        return qs, forces, s, c, stops

    # -- static equilibrium ----------------------------------------------------------
    def static(self, xs, ys, f_exts) -> None:
        """Static equilibrium with pantograph i at contact position xs[i] (stagger ys[i]) under its
        constant forces f_exts[i]: both preloads on the wire at once."""
        model, side = self.model, self.model.static
        self.reset_state()
        contacts = [model.contact_vector(x) for x in xs]
        Gs = []
        for gi, gv, _ in contacts:
            rhs = np.zeros(model.n)
            rhs[gi] = gv
            Gs.append(side.solve(rhs))
        for hd in self.heads:
            hd.on = True
        qs, Fs, s, c, stops = self.solve_small(side, [hd.Kp for hd in self.heads], list(f_exts),
                                               [hd.r_vec(y) for hd, y in zip(self.heads, ys)], np.zeros(model.n),
                                               Gs, contacts)
        self.u = sum(G * F for G, F in zip(Gs, Fs)) + side.Z[:, s] @ c
        for hd, q, F, fs in zip(self.heads, qs, Fs, stops):
            hd.q, hd.F, hd.f_stop = q, F, fs

    # -- one Newmark step --------------------------------------------------------------
    def step(self, xs, ys, f_exts) -> None:
        """Advance h to the state with pantograph i at contact position xs[i] (stagger ys[i])
        under its forces f_exts[i]."""
        model, kern, heads = self.model, self.kernel, self.heads
        a0, a1, a2, a3, a4, a5 = self.c
        contacts = [model.contact_vector(x) for x in xs]
        gi0, gv0, _ = contacts[0]
        kern.predict(self.u, self.v, self.a, gi0, gv0)
        for (gi, gv, _), G, win in zip(contacts[1:], self._G, self._win):
            kern.response(gi, gv, G, win)
        Gs = [kern.G] + self._G
        rs = [hd.r_vec(y) for hd, y in zip(heads, ys)]
        w0, w1 = self._w
        if self._compiled_small is not None:
            self._update_catenary(*self._step_compiled(f_exts, rs, kern.u0, Gs, contacts))
            return
        bqs = [f + hd.Mp @ (a0 * hd.q + a2 * hd.qd + a3 * hd.qdd) + hd.Cp @ (a1 * hd.q + a4 * hd.qd + a5 * hd.qdd)
               for hd, f in zip(heads, f_exts)]
        common = not self.slack.any() and all(hd.on and not any(hd.sigma) for hd in heads)
        out = self.solve_common(bqs, rs, kern.u0, Gs, contacts) if common else None
        if out is None:
            out = self.solve_small(self.side, [hd.Sp for hd in heads], bqs, rs, kern.u0, Gs, contacts)
        qs, Fs, s, c, stops = out
        self._update_catenary(Fs, s, c)
        for hd, q1, F, fs in zip(heads, qs, Fs, stops):
            qdd1 = a0 * (q1 - hd.q) - a2 * hd.qd - a3 * hd.qdd
            hd.qd = hd.qd + w0 * hd.qdd + w1 * qdd1
            hd.q, hd.qdd = q1, qdd1
            hd.F, hd.f_stop = F, fs

    def _update_catenary(self, Fs, s, c) -> None:
        """u = u0 + sum_j G_j F_j + Z_s c, with Newmark's v and a: the G_j F_j of j > 0 into u0,
        then the kernel's update adds G_0 F_0 and the droppers'."""
        kern = self.kernel
        for G, F in zip(self._G, Fs[1:]):
            if F:
                kern.u0 += F * G
        a0, _, a2, a3, _, _ = self.c
        kern.update(self.u, self.v, self.a, Fs[0], s, c, a0, a2, a3, *self._w)
