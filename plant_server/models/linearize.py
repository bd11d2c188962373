"""Linear model of the chain at the reference (mean catenary stiffness, contact closed,
stop inactive, no stagger, constant speed), assembled from mass, stiffness and damping
matrices, for controller design.

    dx/dt = A x + B u,   y = C x + D u

x: the plant state (deviations from the static equilibrium), u: the control force.
Outputs are deviations too: contact_force is F_c - F0 (F0 in 'operating_point').
"""

from __future__ import annotations

import numpy as np

from .chain import Chain

__all__ = ["mck_matrices", "linear_model", "state_matrix"]


def mck_matrices(chain: Chain, k_cat: float | None = None):
    """(M, C, K, b_u) of M q'' + C q' + K q = b_u u in the coordinates q of chain.py."""
    k_cat = chain.k_mean if k_cat is None else k_cat
    nq, n, h = chain.n_q, chain.n_bodies, chain.n_bodies - 1
    M, C, K, b = (np.zeros((nq, nq)), np.zeros((nq, nq)), np.zeros((nq, nq)), np.zeros(nq))

    def couple(mat, i, j, value):  # element between q_i and q_j (j = -1: ground)
        mat[i, i] += value
        if j >= 0:
            mat[j, j] += value
            mat[i, j] -= value
            mat[j, i] -= value

    for i in range(n):
        M[i, i] = chain.masses[i]
        couple(K, i, i - 1, chain.stiffness[i])
        couple(C, i, i - 1, chain.damping[i])
    if chain.i_roll >= 0:
        r = chain.i_roll
        M[r, r], K[r, r], C[r, r] = chain.j_roll, chain.k_roll, chain.c_roll
    if chain.modal:
        c = chain.i_cat
        M[c, c] = chain.m_c
        couple(K, h, c, chain.k_contact)
        couple(C, h, c, chain.c_contact)
        couple(K, c, -1, k_cat)
        couple(C, c, -1, chain.c_c)
    else:
        couple(K, h, -1, k_cat * chain.k_contact / (k_cat + chain.k_contact))
    if chain.act_body >= 0:
        b[chain.act_body] = 1.0
    return M, C, K, b


def state_matrix(chain: Chain, k_cat: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of the first-order form, state = [q, q']."""
    M, C, K, b = mck_matrices(chain, k_cat)
    nq = chain.n_q
    Minv = np.linalg.inv(M)
    A = np.zeros((2 * nq, 2 * nq))
    A[:nq, nq:] = np.eye(nq)
    A[nq:, :nq] = -Minv @ K
    A[nq:, nq:] = -Minv @ C
    B = np.zeros((2 * nq, 1))
    B[nq:, 0] = Minv @ b
    return A, B


def linear_model(chain: Chain) -> dict:
    """A, B, C, D (nested lists) with state, input and output names."""
    A, B = state_matrix(chain)
    nq, h = chain.n_q, chain.n_bodies - 1
    ns = 2 * nq
    rows, names = [], []

    def output(name, c_row, d=0.0):
        names.append(name)
        rows.append((c_row, d))

    c_row = np.zeros(ns)
    if chain.modal:
        c = chain.i_cat
        c_row[h], c_row[c] = chain.k_contact, -chain.k_contact
        c_row[nq + h], c_row[nq + c] = chain.c_contact, -chain.c_contact
    else:
        c_row[h] = chain.k_series_mean
    output("contact_force", c_row)
    for i, body in enumerate(chain.body_names):
        output(f"z_{body}", np.eye(ns)[i])
        output(f"vz_{body}", np.eye(ns)[nq + i])
        output(f"az_{body}", A[nq + i], float(B[nq + i, 0]))
    for idx, (pos, rate) in ((chain.i_roll, ("roll", "roll_rate")), (chain.i_cat, ("z_cat", "vz_cat"))):
        if idx >= 0:
            output(pos, np.eye(ns)[idx])
            output(rate, np.eye(ns)[nq + idx])
    output("control_force", np.zeros(ns), 0.0 if chain.act_body < 0 else 1.0)
    Cm = np.array([r for r, _ in rows])
    Dm = np.array([[d] for _, d in rows])
    return {
        "A": A.tolist(), "B": B.tolist(), "C": Cm.tolist(), "D": Dm.tolist(),
        "states": list(chain.state_names), "inputs": ["force"], "outputs": names,
        "operating_point": {"contact_force": chain.f_static, "k_cat": chain.k_mean},
        "about": "deviations from the static equilibrium at the mean catenary stiffness; contact closed, "
                 "stop inactive, no stagger",
    }
