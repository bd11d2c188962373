"""The assembled dynamic FE catenary: reduced M, K, C, the design state, the static
stiffness table, and factorised system matrices (built once, cached by parameters).

    model = fe_model(fe_catenary_params("en50318"))
    side = model.newmark_side(h)          # S = K + a0 M + a1 C factorised once (splu), per h
    gi, gv, h0 = model.contact_vector(x)  # where the contact point x loads the contact wire

Damping: Rayleigh, C = alpha M + beta K (from the damping ratio at two frequencies, or
given). The Newmark family (beta_N, gamma_N) defaults to the average acceleration rule
(1/4, 1/2): unconditionally stable, second order, no numerical damping.
"""

from __future__ import annotations

import bisect
import functools
import json

import numpy as np
import scipy.sparse as sp
from scipy.linalg import lapack

from plant_server.models.fe.mesh import FEMesh, assemble, build_mesh
from plant_server.models.fe.initial import Design, central_compliance, design_state, reduce_dofs

NEWMARK_BETA, NEWMARK_GAMMA = 0.25, 0.5

__all__ = ["FEModel", "Side", "fe_model", "clear_memory_cache", "newmark_constants", "bandwidth", "upper_band", "NEWMARK_BETA",
           "NEWMARK_GAMMA"]


def newmark_constants(h: float, beta: float = NEWMARK_BETA, gamma: float = NEWMARK_GAMMA) -> tuple:
    """(a0, a1, a2, a3, a4, a5) of the displacement form of Newmark's method."""
    return (1.0 / (beta * h * h), gamma / (beta * h), 1.0 / (beta * h), 0.5 / beta - 1.0,
            gamma / beta - 1.0, 0.5 * h * (gamma / beta - 2.0))


class Side:
    """A factorised catenary matrix S (symmetric positive definite) with S^-1 B for every
    dropper (B^T u = u_upper - u_cw).

    The factorisation is a banded Cholesky (LAPACK pbtrf, once) of S, whose dofs are
    ordered by position along the line (bandwidth 5-6: CW and MW dofs of neighbouring nodes, the
    stitch dofs between them); a solve is pbtrs. Measured here on the EN 50318 model
    (9602 dofs, 2 right-hand sides): 1.0 ms, against 4.8 ms for scipy's splu.solve with
    the same fill; the factorisation is the same idea (fixed, computed once)."""

    def __init__(self, S: sp.spmatrix, d_cw: np.ndarray, d_up: np.ndarray):
        self.n = S.shape[0]
        bw = bandwidth(S)
        self.chol, info = lapack.dpbtrf(upper_band(S, bw))
        if info != 0:
            raise ValueError(f"the catenary matrix is not positive definite (pbtrf info {info})")
        self.bandwidth = bw
        nd = d_cw.size
        B = np.zeros((self.n, nd))
        B[d_up, np.arange(nd)] += 1.0
        B[d_cw, np.arange(nd)] -= 1.0
        self.Z = np.asfortranarray(self.solve(B)) if nd else np.zeros((self.n, 0))
        self.BZ = self.Z[d_up] - self.Z[d_cw]

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """S^-1 rhs (rhs: (n,) or (n, k))."""
        x, info = lapack.dpbtrs(self.chol, rhs)
        if info != 0:
            raise RuntimeError(f"pbtrs failed (info {info})")
        return x


def bandwidth(A: sp.spmatrix) -> int:
    P = sp.coo_matrix(A)
    return int(np.max(np.abs(P.row - P.col))) if P.nnz else 0


def upper_band(A: sp.spmatrix, bw: int) -> np.ndarray:
    """A symmetric matrix's upper band in LAPACK's storage: ab[bw + i - j, j] = A[i, j], i <= j."""
    P = sp.coo_matrix(A)
    ab = np.zeros((bw + 1, A.shape[0]))
    up = P.row <= P.col
    if np.any(P.col[up] - P.row[up] > bw):
        raise ValueError(f"the matrix is wider than bandwidth {bw}")
    np.add.at(ab, (bw + P.row[up] - P.col[up], P.col[up]), P.data[up])
    return ab


class FEModel:
    def __init__(self, p: dict):
        self.p = p
        self.mesh: FEMesh = build_mesh(p)
        mats = assemble(self.mesh, p)
        self.design: Design = design_state(self.mesh, mats, p)
        mesh = self.mesh
        free, _ = reduce_dofs(mesh.n_full, mats["held"])
        free = free[_position_order(mesh, free)]  # reduced dofs in order along the line: banded
        self.free = free
        self.red = np.full(mesh.n_full, -1, dtype=np.int64)
        self.red[free] = np.arange(free.size)
        K = (mats["K_cw"] + mats["K_up"] + mats["K_spr"]).tocsr()
        self.K = K[free][:, free].tocsr()
        self.M = mats["M"][free][:, free].tocsr()
        self.alpha, self.beta = float(p["rayleigh_alpha"]), float(p["rayleigh_beta"])
        self.n = free.size
        self.d_cw = self.red[2 * mesh.dropper_node]
        self.d_up = self.red[mesh.dropper_upper]
        if np.any(self.d_cw < 0) or np.any(self.d_up < 0):
            raise AssertionError("a dropper ends on a held dof")  # mesh bug
        self.N0 = self.design.N0
        self.kd = float(p["dropper_stiffness"])
        self.U0 = self.design.U0
        self.static = Side(self.K, self.d_cw, self.d_up)
        self.k_x, self.k_tab = central_compliance(self.static.solve, self.n, mesh, self.red)
        xk = self.k_x
        self.k_mean = float(np.sum(0.5 * (self.k_tab[1:] + self.k_tab[:-1]) * np.diff(xk)) / mesh.span)
        self.support_red = self.red[2 * mesh.support_nodes]  # -1 at the anchored ends
        self._x = mesh.x
        self._le = np.diff(mesh.x)
        self._x_list, self._le_list = mesh.x.tolist(), self._le.tolist()  # bisect on floats: no numpy per step
        full = 2 * np.arange(self._le.size)[:, None] + np.arange(4)[None, :]  # each CW element's 4 full dofs
        self._elem_red, self._elem_U0 = self.red[full], self.U0[full].tolist()
        self._elem_free = (self._elem_red >= 0).all(axis=1).tolist()  # False at the anchored ends
        self._sides: dict[tuple, Side] = {}
        self._last_contact: tuple = (None, None)  # (x, contact_vector(x)) of the last call

    @property
    def length(self) -> float:
        return self.mesh.length

    def newmark_side(self, h: float, beta: float = NEWMARK_BETA, gamma: float = NEWMARK_GAMMA) -> Side:
        key = (float(h), beta, gamma)
        if key not in self._sides:
            a0, a1 = newmark_constants(h, beta, gamma)[:2]
            S = (1.0 + a1 * self.beta) * self.K + (a0 + a1 * self.alpha) * self.M
            self._sides[key] = Side(S, self.d_cw, self.d_up)
        return self._sides[key]

    def element_at(self, x: float) -> tuple[int, float]:
        xs = self._x_list
        e = bisect.bisect_right(xs, x) - 1
        e = 0 if e < 0 else (len(xs) - 2 if e > len(xs) - 2 else e)
        s = (x - xs[e]) / self._le_list[e]
        return e, (0.0 if s < 0.0 else (1.0 if s > 1.0 else s))  # past an end: at the anchor

    def contact_vector(self, x: float) -> tuple[np.ndarray, np.ndarray, float]:
        """(reduced dofs, Hermite weights, static height U0 at x) of the contact wire at x.
        The last answer is kept: a step asks at its end position and the plant's observation
        asks again at the same x. (One tuple, replaced whole: safe for plants sharing the model.)"""
        last = self._last_contact
        if last[0] == x:
            return last[1]
        out = self._contact_vector(x)
        self._last_contact = (x, out)
        return out

    def _contact_vector(self, x: float) -> tuple[np.ndarray, np.ndarray, float]:
        e, s = self.element_at(x)
        le = self._le_list[e]
        s2, s3 = s * s, s * s * s
        n = (1.0 - 3.0 * s2 + 2.0 * s3, le * (s - 2.0 * s2 + s3), 3.0 * s2 - 2.0 * s3, le * (s3 - s2))
        u0 = self._elem_U0[e]
        h0 = n[0] * u0[0] + n[1] * u0[1] + n[2] * u0[2] + n[3] * u0[3]
        N, r = np.array(n), self._elem_red[e]
        if self._elem_free[e]:
            return r, N, h0
        keep = r >= 0  # an anchored end: its w is held
        return r[keep], N[keep], h0

    def k_at(self, x: float) -> float:
        """Static stiffness at x: the central span's table, repeated span by span."""
        return float(np.interp(x % self.mesh.span, self.k_x, self.k_tab))

    def nearest_support(self, x: float) -> int:
        """Reduced dof of the CW at the support nearest x (-1 at an anchored end)."""
        j = int(round(x / self.mesh.span))
        j = min(max(j, 0), self.mesh.spans)
        return int(self.support_red[j])

    def table(self, points: int = 200) -> dict:
        xs = np.linspace(0.0, self.mesh.span, points)
        return {"x": xs.tolist(), "k": np.interp(xs, self.k_x, self.k_tab).tolist()}


def _position_order(mesh: FEMesh, free: np.ndarray) -> np.ndarray:
    """Reduced dofs sorted by position along the line (CW w, CW theta, MW w, MW theta, stitch)."""
    n = mesh.n_nodes
    pos = np.concatenate((np.repeat(mesh.x, 2), np.repeat(mesh.x, 2), mesh.stitch_x))
    kind = np.concatenate((np.tile([0, 1], n), np.tile([2, 3], n), np.full(mesh.stitch_x.size, 4)))
    return np.lexsort((kind[free], pos[free]))


def _key(p: dict) -> str:
    return json.dumps(p, sort_keys=True, default=str)


@functools.lru_cache(maxsize=8)
def _cached(key: str) -> FEModel:
    return FEModel(json.loads(key))


def fe_model(p: dict) -> FEModel:
    """The model for a parameter dict (fe_dynamic_params.fe_catenary_params), cached."""
    return _cached(_key(p))


def clear_memory_cache() -> None:
    """Empty fe_model's memory cache: the next call builds its model again (a build time that is real)."""
    _cached.cache_clear()
