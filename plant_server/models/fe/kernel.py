"""The FE catenary's per-step linear algebra: the large, linear part of a Newmark step.

    kern = StepKernel(model, side, cm, ck)      # once per stepper
    kern.predict(u, v, a, gi, gv)               # kern.u0 = S^-1 b, kern.G = S^-1 g(x)
    kern.response(gi2, gv2, G2, window2)        # G2 = S^-1 g(x2): another pantograph's contact
    kern.update(u, v, a, F, s, c, consts)       # u, v, a advanced in place

b = M wm + K wk is the Newmark right-hand side (wm = cm . (u, v, a), wk = ck . (u, v, a);
C = alpha M + beta K folded in), g(x) the contact point's Hermite weights, and the update
u1 = u0 + F G + Z[:, s] c with Newmark's a and v. The small system between the two (contact,
slack droppers, stops) is models/fe/step.py's (compiled: _fesmall.c, in this same extension).

Two implementations of one contract: the compiled one (_fekernel.c, built on install when a C
compiler is there: a row-oriented substitution with the diagonal's reciprocals, the two
right-hand sides in one pass, one fused product over M and K) and the numpy/LAPACK one below
(the reference: scipy's CSR products and LAPACK's pbtrs). They agree to rounding
(tests/plant_server/models/fe/test_fe_kernel.py). PANTOCOSIM_PURE_PYTHON=1 forces numpy, as
it does for the step codec; IMPLEMENTATION says which runs.
"""

from __future__ import annotations

import os

import numpy as np

from plant_server.models.fe.model import newmark_constants, upper_band

__all__ = ["StepKernel", "IMPLEMENTATION", "compiled_kernel"]


def compiled_kernel():
    """The compiled module, or None (no compiler at install, or PANTOCOSIM_PURE_PYTHON=1)."""
    if os.environ.get("PANTOCOSIM_PURE_PYTHON") == "1":
        return None
    try:
        from plant_server.models.fe import _fekernel
    except ImportError:
        return None
    return _fekernel


_C = compiled_kernel()
IMPLEMENTATION = "compiled" if _C is not None else "python"


class StepKernel:
    """predict/update of one catenary (model) at one step size (side); compiled=None picks the
    module's default, True/False forces one (the tests compare the two)."""

    def __init__(self, model, side, h: float, cm: tuple, ck: tuple, compiled: bool | None = None):
        if compiled and _C is None:
            raise RuntimeError("the compiled FE kernel is not built (no C compiler at install?)")
        self.compiled = (_C is not None) if compiled is None else bool(compiled)
        self.model, self.side = model, side
        self.cm, self.ck = tuple(map(float, cm)), tuple(map(float, ck))
        n = model.n
        a0, a1 = newmark_constants(h)[:2]
        self.u0, self.G = np.zeros(n), np.zeros(n)
        if self.compiled:
            band = np.array(side.chol.T)                  # row i = LAPACK's upper band column i of U
            bw = band.shape[1] - 1
            diag = band[:, -1].copy()
            for k in range(1, bw + 1):                    # W = D^-1 U: row i - k of U over U[i-k, i-k]
                band[k:, bw - k] /= diag[:-k]
            band[:, -1] = 1.0
            self._w_band, self._rdiag = np.ascontiguousarray(band), 1.0 / (diag * diag)
            self._m_band = np.ascontiguousarray(upper_band(model.M, bw).T)
            s_k, s_m = 1.0 + a1 * model.beta, a0 + a1 * model.alpha  # S = s_k K + s_m M
            self._scale = (1.0 / s_k, s_m / s_k)
            self._wm, self._wk, self._work = np.zeros(n), np.zeros(n), np.zeros(n)
            self.window = np.zeros(2, dtype=np.int64)
            self._Zt = np.ascontiguousarray(side.Z.T)
        else:
            self._rhs = np.zeros((n, 2), order="F")

    def predict(self, u, v, a, gi, gv) -> None:
        cm, ck = self.cm, self.ck
        if self.compiled:
            _C.predict(self._m_band, self._w_band, self._rdiag, self._scale, cm[0], cm[1], cm[2], ck[0], ck[1],
                       ck[2], u, v, a, np.asarray(gi, dtype=np.int64), np.asarray(gv, dtype=float), self.u0,
                       self.G, self._wm, self._wk, self.window)
            return
        model = self.model
        b = model.M @ (cm[0] * u + cm[1] * v + cm[2] * a)
        if ck[0] or ck[1] or ck[2]:
            b += model.K @ (ck[0] * u + ck[1] * v + ck[2] * a)
        rhs = self._rhs
        rhs[:, 0] = b
        rhs[:, 1] = 0.0
        rhs[gi, 1] = gv
        X = self.side.solve(rhs)
        self.u0[:], self.G[:] = X[:, 0], X[:, 1]

    def response(self, gi, gv, G, window) -> None:
        """G = S^-1 g of one more contact point (gi, gv): predict's second right-hand side for
        another pantograph on the same catenary. window (int64, 2; zeros at first) is G's own:
        the compiled substitution zeroes last call's rows and keeps to where G is not 0."""
        if self.compiled:
            _C.response(self._w_band, self._rdiag, np.asarray(gi, dtype=np.int64), np.asarray(gv, dtype=float), G,
                        window)
            return
        rhs = np.zeros(self.model.n)
        rhs[gi] = gv
        G[:] = self.side.solve(rhs)

    def update(self, u, v, a, F: float, s, c, a0: float, a2: float, a3: float, w0: float, w1: float) -> None:
        """u, v, a (the caller's arrays) advanced in place to the step's end."""
        if self.compiled:
            _C.update(u, v, a, self.u0, self.G, float(F), self._Zt, np.asarray(s, dtype=np.int64),
                      np.asarray(c, dtype=float), a0, a2, a3, w0, w1, self._work)
            return
        u1 = self.u0 + self.G * F
        if len(s):
            u1 += self.side.Z[:, s] @ c
        a_new = a0 * (u1 - u) - a2 * v - a3 * a
        v += w0 * a          # (v + w0 a) + w1 a1: the order of the monolithic step before
        v += w1 * a_new
        u[:], a[:] = u1, a_new
