"""Linear model of the chain at the reference (mean catenary stiffness, contact closed,
stop inactive, no stagger, constant speed), assembled from mass, stiffness and damping
matrices, for controller design.

    dx/dt = A x + B u,   y = C x + D u

x: the plant state (deviations from the operating point), u: the control force.
Outputs are deviations too: contact_force is F_c - F0 (F0 in 'operating_point').
'operating_point.state' (when the plant gives it: equilibrium.mean_static_equilibrium) is
where x = 0 sits in the plant's coordinates, the positions by name (velocities 0): a
controller subtracts it from the measured positions.

`linear_model` is the plant WITHOUT actuator dynamics: its input is the force on the
actuated body (for the air spring: the delivered force deviation, named
'actuator_force'). `linear_model_with_actuator` puts the actuator in series (the air
spring's 3 states appended, input = the control channel 'force' = the request); for the
ideal actuators it is the plant model itself, labelled so.
"""

from __future__ import annotations

import numpy as np

from plant_server.models.pantograph.chain import Chain, modal_spring, series_damping

__all__ = ["mck_matrices", "linear_model", "linear_model_with_actuator", "state_matrix", "operating_state"]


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
        couple(K, h, c, chain.k_link)
        couple(C, h, c, chain.c_link)
        couple(K, c, -1, modal_spring(k_cat, chain.k_wire))
        couple(C, c, -1, chain.c_c)
    else:
        couple(K, h, -1, k_cat * chain.k_contact / (k_cat + chain.k_contact))
        couple(C, h, -1, series_damping(k_cat, chain.k_contact, chain.c_cat, chain.c_contact))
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


def operating_state(chain: Chain, positions) -> dict:
    """operating_point.state: the positions q (chain coordinates, in order) by state name."""
    return {name: float(v) for name, v in zip(chain.state_names[:chain.n_q], positions)}


def linear_model(chain: Chain, state: dict | None = None) -> dict:
    """A, B, C, D (nested lists) with state, input and output names; `state`: the operating
    point's positions by name (operating_state), stated in operating_point.state."""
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
        c_row[h], c_row[c] = chain.k_link, -chain.k_link
        c_row[nq + h], c_row[nq + c] = chain.c_link, -chain.c_link
    else:
        c_row[h] = chain.k_series_mean
        c_row[nq + h] = chain.c_series_mean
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
    air = chain.air is not None
    return {
        "A": A.tolist(), "B": B.tolist(), "C": Cm.tolist(), "D": Dm.tolist(),
        "states": list(chain.state_names[:ns]), "inputs": ["actuator_force" if air else "force"],
        "outputs": names,
        "operating_point": {"contact_force": chain.f_static, "k_cat": chain.k_mean,
                            **({"k_wire": chain.k_wire} if chain.modal and chain.k_wire < float("inf") else {}),
                            **({"state": dict(state)} if state is not None else {})},
        "about": "deviations from the operating point (operating_point.state: the mean static equilibrium "
                 "along the wire), linearised at the mean catenary stiffness; contact closed, "
                 "stop inactive, no stagger",
        "actuator_included": False,
        "label": ("plant only: input = the air spring's DELIVERED force at the frame (no actuator dynamics)"
                  if air else f"plant only, ideal actuator '{chain.actuator}': input = the control force"),
    }


def linear_model_with_actuator(chain: Chain, state: dict | None = None) -> dict:
    """The plant in series with the actuator: x = [plant states, actuator states], u = the
    control channel 'force' (the air spring's request). Outputs: the plant's, with
    control_force = the delivered force, plus actuator_force and actuator_request. The
    actuator's states are deviations from the preload already: operating_point.state has none."""
    plant = linear_model(chain, state)
    if chain.air is None:
        return {**plant, "actuator_included": True,
                "label": f"ideal actuator '{chain.actuator}': identical to the plant-only model"}
    act = chain.air.state_space()
    A, B, C, D = (np.array(plant[k], dtype=float) for k in ("A", "B", "C", "D"))
    Aa, Ba, Ca, Da = (np.array(act[k], dtype=float) for k in ("A", "B", "C", "D"))
    n, na = A.shape[0], Aa.shape[0]
    A_aug = np.block([[A, B @ Ca], [np.zeros((na, n)), Aa]])
    B_aug = np.vstack([B @ Da, Ba])
    C_aug = np.vstack([np.hstack([C, D @ Ca]), np.hstack([np.zeros((1, n)), Ca]), np.zeros((1, n + na))])
    D_aug = np.vstack([D @ Da, Da, np.ones((1, 1))])
    return {
        "A": A_aug.tolist(), "B": B_aug.tolist(), "C": C_aug.tolist(), "D": D_aug.tolist(),
        "states": plant["states"] + list(act["states"]), "inputs": ["force"],
        "outputs": plant["outputs"] + ["actuator_force", "actuator_request"],
        "operating_point": {**plant["operating_point"], "preload": chain.air.preload},
        "about": plant["about"] + "; actuator linear (no range or rate limit)",
        "actuator_included": True,
        "label": "plant + air-spring actuator in series: input = the REQUESTED force deviation "
                 "(the control channel 'force'), states = plant states + act_valve, act_force, act_force_rate",
    }
