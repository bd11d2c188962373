"""Mesh and matrices of the dynamic FE catenary (sparse, vectorised, no I/O).

Wires over ``spans`` spans, x = 0 .. spans * span, supports at x = j * span:

- contact wire (CW) and messenger (MW): tensioned Euler-Bernoulli beams, two-node Hermite
  elements with dofs (w, theta) per node: stiffness = bending EI + geometric T (the
  consistent geometric stiffness of the cubic), consistent mass rho A;
- stitch wire (when stitch_length > 0): a tensioned string (two-node linear elements, w
  only, consistent mass) from the messenger at stitch_length/2 before a support, through
  the support clamp (the messenger's support node), to stitch_length/2 after it; the
  dropper nearest each support hangs from it (as in stitched.py);
- droppers: vertical bars of stiffness dropper_stiffness, CW node to MW (or stitch) node;
- steady arms: springs to ground at the CW's interior support nodes; messenger supports:
  springs to ground at every support (or the MW's w held there when the stiffness is inf);
- the CW's w is held at the model's two ends (the anchors). Rotations are free everywhere.

CW and MW share one node set: a uniform grid of ``element_size`` per span with every
structural point (dropper, stitch end) added, grid points closer than 0.4 element to one
removed, so elements are 0.4 .. 1.4 element_size long and loads act at nodes.

Full dof numbering: CW node i -> (2i, 2i+1); MW node i -> (2n+2i, 2n+2i+1); stitch node k
-> 4n + k.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

G = 9.81

__all__ = ["FEMesh", "build_mesh", "beam_elements", "sparse_from_elements", "assemble", "G"]


@dataclass(frozen=True, eq=False)
class FEMesh:
    x: np.ndarray                 # node positions (CW and MW), increasing
    span: float
    spans: int
    support_nodes: np.ndarray     # node index of every support, x = j * span
    dropper_x: np.ndarray
    dropper_node: np.ndarray      # CW node of each dropper
    dropper_upper: np.ndarray     # full dof of its upper end (MW w or a stitch node)
    dropper_on_stitch: np.ndarray  # bool
    stitch_x: np.ndarray          # position of each stitch dof
    stitch_elems: np.ndarray      # (ne, 2) full dofs of the stitch string elements
    n_full: int

    @property
    def n_nodes(self) -> int:
        return int(self.x.size)

    @property
    def length(self) -> float:
        return self.span * self.spans

    def cw_w(self, i):
        return 2 * np.asarray(i)

    def mw_w(self, i):
        return 2 * self.n_nodes + 2 * np.asarray(i)


def _span_nodes(span: float, h: float, structural: np.ndarray) -> np.ndarray:
    n_el = max(4, math.ceil(span / h - 1e-9))
    grid = np.linspace(0.0, span, n_el + 1)
    step = span / n_el
    s = np.unique(structural)
    if s.size:
        near = np.min(np.abs(grid[:, None] - s[None, :]), axis=1) < 0.4 * step
        near[0] = near[-1] = False
        grid = grid[~near]
    nodes = np.unique(np.concatenate((grid, s)))
    keep = np.concatenate(([True], np.diff(nodes) > 1e-6))  # a structural point on a grid point
    return nodes[keep]


def build_mesh(p: dict) -> FEMesh:
    L, N, h = float(p["span"]), int(p["spans"]), float(p["element_size"])
    D = np.asarray(p["dropper_positions"], dtype=float)
    s_half = 0.5 * float(p["stitch_length"])
    stitched = s_half > 0.0
    structural = np.concatenate((D, [s_half, L - s_half] if stitched else []))
    local = _span_nodes(L, h, structural)
    x = np.unique(np.concatenate([j * L + local for j in range(N)]))
    x = x[np.concatenate(([True], np.diff(x) > 1e-6))]
    n = x.size

    def node(xq) -> np.ndarray:
        xq = np.atleast_1d(np.asarray(xq, dtype=float))
        i = np.clip(np.searchsorted(x, xq), 1, n - 1)
        i = np.where(np.abs(x[i - 1] - xq) < np.abs(x[i] - xq), i - 1, i)
        if np.any(np.abs(x[i] - xq) > 1e-6):
            raise AssertionError("structural point not on a node")  # a mesh bug, not a user error
        return i

    supports = node(L * np.arange(N + 1))
    dx = (L * np.arange(N)[:, None] + D[None, :]).ravel()
    d_node = node(dx)
    on_stitch = np.zeros((N, D.size), dtype=bool)
    if stitched:
        on_stitch[:, 0] = on_stitch[:, -1] = True
    on_stitch = on_stitch.ravel()
    upper = 2 * n + 2 * d_node  # MW w
    stitch_x: list[float] = []
    elems: list[tuple[int, int]] = []
    if stitched:
        nd = D.size
        for j in range(N + 1):
            clamp = supports[j]
            halves = []
            if j > 0:
                halves.append((node(j * L - s_half)[0], clamp, j * nd - 1))
            if j < N:
                halves.append((clamp, node(j * L + s_half)[0], j * nd))
            for a, b, drop in halves:
                dofs = [2 * n + 2 * a]
                for i in range(a + 1, b):
                    dofs.append(4 * n + len(stitch_x))
                    stitch_x.append(float(x[i]))
                    if i == d_node[drop]:
                        upper[drop] = dofs[-1]
                dofs.append(2 * n + 2 * b)
                elems += list(zip(dofs[:-1], dofs[1:]))
    return FEMesh(x=x, span=L, spans=N, support_nodes=supports, dropper_x=dx, dropper_node=d_node,
                  dropper_upper=upper, dropper_on_stitch=on_stitch, stitch_x=np.asarray(stitch_x),
                  stitch_elems=np.asarray(elems, dtype=np.int64).reshape(-1, 2),
                  n_full=4 * n + len(stitch_x))


def beam_elements(le: np.ndarray, T: float, EI: float, rho: float) -> tuple[np.ndarray, np.ndarray]:
    """(K, M) of two-node Hermite beam elements, shape (ne, 4, 4), dofs (w1, t1, w2, t2)."""
    l = np.asarray(le, dtype=float)[:, None, None]
    kb = np.array([[12, 6, -12, 6], [6, 4, -6, 2], [-12, -6, 12, -6], [6, 2, -6, 4]], dtype=float)
    kg = np.array([[36, 3, -36, 3], [3, 4, -3, -1], [-36, -3, 36, -3], [3, -1, -3, 4]], dtype=float)
    mm = np.array([[156, 22, 54, -13], [22, 4, 13, -3], [54, 13, 156, -22], [-13, -3, -22, 4]], dtype=float)
    # powers of l per entry: rotation dofs carry one l each
    pw = np.array([[0, 1, 0, 1], [1, 2, 1, 2], [0, 1, 0, 1], [1, 2, 1, 2]])
    lp = l ** pw[None]
    K = EI * kb[None] * lp / l ** 3 + T * kg[None] * lp / (30.0 * l)
    M = rho * mm[None] * lp * l / 420.0
    return K, M


def sparse_from_elements(dofs: np.ndarray, mats: np.ndarray, n: int) -> sp.csr_matrix:
    """The n x n sparse sum of element matrices mats[e] placed at the dofs[e] of element e."""
    k = dofs.shape[1]
    rows = np.repeat(dofs, k, axis=1).ravel()
    cols = np.tile(dofs, (1, k)).ravel()
    return sp.coo_matrix((mats.ravel(), (rows, cols)), shape=(n, n)).tocsr()


def _springs(i, j, k, n: int) -> sp.csr_matrix:
    """Springs k between full dofs i and j (j = -1: ground)."""
    i, j, k = (np.asarray(a) for a in np.broadcast_arrays(i, j, k))
    rows, cols, vals = [i], [i], [k]
    tied = j >= 0
    rows += [j[tied], i[tied], j[tied]]
    cols += [j[tied], j[tied], i[tied]]
    vals += [k[tied], -k[tied], -k[tied]]
    return sp.coo_matrix((np.concatenate(vals).astype(float), (np.concatenate(rows), np.concatenate(cols))),
                         shape=(n, n)).tocsr()


def assemble(mesh: FEMesh, p: dict) -> dict:
    """Full-dof matrices and load vectors:
    K_cw (CW beams), K_up (MW beams + stitch), K_spr (droppers, steady arms, supports),
    M, f_cw / f_up (gravity on CW / on MW + stitch), held (full dofs held at 0 motion)."""
    n, nf = mesh.n_nodes, mesh.n_full
    le = np.diff(mesh.x)
    e = np.arange(n - 1)
    cw_dofs = np.stack((2 * e, 2 * e + 1, 2 * e + 2, 2 * e + 3), axis=1)
    mw_dofs = cw_dofs + 2 * n
    Kc, Mc = beam_elements(le, p["contact_tension"], p["contact_EI"], p["contact_mass"])
    Km, Mm = beam_elements(le, p["messenger_tension"], p["messenger_EI"], p["messenger_mass"])
    K_cw = sparse_from_elements(cw_dofs, Kc, nf)
    M = sparse_from_elements(cw_dofs, Mc, nf) + sparse_from_elements(mw_dofs, Mm, nf)
    K_up = sparse_from_elements(mw_dofs, Km, nf)
    f_cw, f_up = np.zeros(nf), np.zeros(nf)
    for dofs, rho, f in ((cw_dofs, p["contact_mass"], f_cw), (mw_dofs, p["messenger_mass"], f_up)):
        q = -rho * G
        np.add.at(f, dofs[:, 0], 0.5 * q * le)
        np.add.at(f, dofs[:, 1], q * le ** 2 / 12.0)
        np.add.at(f, dofs[:, 2], 0.5 * q * le)
        np.add.at(f, dofs[:, 3], -q * le ** 2 / 12.0)
    if mesh.stitch_elems.size:
        se = mesh.stitch_elems
        xs = np.zeros(nf)
        xs[2 * n + 2 * np.arange(n)] = mesh.x
        xs[4 * n:] = mesh.stitch_x
        ls = xs[se[:, 1]] - xs[se[:, 0]]
        ts, rs = p["stitch_tension"], p["stitch_mass"]
        ke = ts / ls[:, None, None] * np.array([[1.0, -1.0], [-1.0, 1.0]])[None]
        me = rs * ls[:, None, None] / 6.0 * np.array([[2.0, 1.0], [1.0, 2.0]])[None]
        K_up = K_up + sparse_from_elements(se, ke, nf)
        M = M + sparse_from_elements(se, me, nf)
        np.add.at(f_up, se[:, 0], -0.5 * rs * G * ls)
        np.add.at(f_up, se[:, 1], -0.5 * rs * G * ls)
    cw_sup = 2 * mesh.support_nodes
    mw_sup = 2 * n + 2 * mesh.support_nodes
    i = [mesh.cw_w(mesh.dropper_node)]
    j = [mesh.dropper_upper]
    k = [np.full(mesh.dropper_node.size, float(p["dropper_stiffness"]))]
    if p["steady_arm_stiffness"] > 0.0:
        inner = cw_sup[1:-1]
        i.append(inner), j.append(np.full(inner.size, -1)), k.append(np.full(inner.size, p["steady_arm_stiffness"]))
    held = [cw_sup[[0, -1]]]
    if math.isfinite(p["messenger_support_stiffness"]):
        i.append(mw_sup), j.append(np.full(mw_sup.size, -1))
        k.append(np.full(mw_sup.size, float(p["messenger_support_stiffness"])))
    else:
        held.append(mw_sup)
    K_spr = _springs(np.concatenate(i), np.concatenate(j), np.concatenate(k), nf)
    return {"K_cw": K_cw, "K_up": K_up, "K_spr": K_spr, "M": M.tocsr(), "f_cw": f_cw, "f_up": f_up,
            "held": np.unique(np.concatenate(held))}
