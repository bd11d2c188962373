"""Wave propagation check: a pulse on one tensioned beam, with the plant's own elements,
damping-free Newmark rule and banded factorisation, travels at c = sqrt(T / rho).

A Gaussian initial displacement (width sigma, zero velocity) splits into two halves that
run apart at c (bending raises the phase speed by EI k^2 / (2 rho c^2), ~0.1 % for
sigma = 2 m on the EN 50318 contact wire). The speed is the slope of a straight-line fit
of the right-hand peak's position (parabolic interpolation around the largest node)
against time, over the part of the run before it reaches the far end.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from plant_server.models.fe.mesh import beam_elements, sparse_from_elements
from plant_server.models.fe.model import NEWMARK_GAMMA, Side, newmark_constants

__all__ = ["pulse_speed"]


def pulse_speed(T: float, rho: float, EI: float, *, element_size: float = 0.25, h: float = 1e-3,
                length: float = 200.0, sigma: float = 2.0, duration: float | None = None) -> dict:
    """{'c_fe', 'c_theory', 'rel_error', ...} of a pulse on a beam pinned at both ends."""
    n_el = int(round(length / element_size))
    x = np.linspace(0.0, length, n_el + 1)
    n = x.size
    e = np.arange(n_el)
    dofs = np.stack((2 * e, 2 * e + 1, 2 * e + 2, 2 * e + 3), axis=1)
    Ke, Me = beam_elements(np.diff(x), T, EI, rho)
    K, M = sparse_from_elements(dofs, Ke, 2 * n), sparse_from_elements(dofs, Me, 2 * n)
    free = np.setdiff1d(np.arange(2 * n), [0, 2 * (n - 1)])  # w held at the ends; in position order
    K, M = K[free][:, free].tocsr(), M[free][:, free].tocsr()
    a0, a1, a2, a3, a4, a5 = newmark_constants(h)
    side = Side(K + a0 * M, np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64))
    x0 = 0.5 * length
    c = float(np.sqrt(T / rho))
    w_full = np.exp(-0.5 * ((x - x0) / sigma) ** 2)
    th_full = -(x - x0) / sigma ** 2 * w_full
    full = np.zeros(2 * n)
    full[0::2], full[1::2] = w_full, th_full
    u = full[free]
    v = np.zeros_like(u)
    a = -_solve_mass(M, K @ u)
    w_idx = np.flatnonzero(free % 2 == 0)
    xw = x[free[w_idx] // 2]
    t_end = duration if duration is not None else 0.8 * (0.5 * length - 4.0 * sigma) / c
    steps = int(t_end / h)
    times, peaks = [], []
    for k in range(1, steps + 1):
        b = M @ (a0 * u + a2 * v + a3 * a)
        u1 = side.solve(b)
        a_new = a0 * (u1 - u) - a2 * v - a3 * a
        v = v + h * ((1.0 - NEWMARK_GAMMA) * a + NEWMARK_GAMMA * a_new)
        u, a = u1, a_new
        t = k * h
        if c * t > 3.0 * sigma:  # the halves have separated
            wv = u[w_idx]
            right = xw > x0
            i = int(np.argmax(np.where(right, wv, -np.inf)))
            y0, y1, y2 = wv[i - 1], wv[i], wv[i + 1]
            dx = xw[i + 1] - xw[i]
            shift = 0.5 * (y0 - y2) / (y0 - 2.0 * y1 + y2) * dx
            times.append(t)
            peaks.append(xw[i] + shift)
    slope = float(np.polyfit(np.asarray(times), np.asarray(peaks), 1)[0])
    return {"c_fe": slope, "c_theory": c, "rel_error": slope / c - 1.0, "T": T, "rho": rho, "EI": EI,
            "element_size": element_size, "h": h, "sigma": sigma, "samples": len(times)}


def _solve_mass(M: sp.spmatrix, f: np.ndarray) -> np.ndarray:
    import scipy.sparse.linalg as spla

    return spla.spsolve(sp.csc_matrix(M), f)


def pulse_speed_in_model(model, x0: float, *, sigma: float = 2.0, duration: float = 0.15) -> dict:
    """The same pulse on the contact wire of an assembled FE catenary (``model``: FEModel,
    built with the droppers made negligible so that the CW runs free between its anchors),
    integrated with the model's own M, K, Rayleigh C and factorised Newmark matrix."""
    h = 1e-3
    a0, a1, a2, a3, a4, a5 = newmark_constants(h)
    side = model.newmark_side(h)
    mesh, red = model.mesh, model.red
    x = mesh.x
    w = np.exp(-0.5 * ((x - x0) / sigma) ** 2)
    th = -(x - x0) / sigma ** 2 * w
    u = np.zeros(model.n)
    for full, val in ((2 * np.arange(x.size), w), (2 * np.arange(x.size) + 1, th)):
        r = red[full]
        u[r[r >= 0]] = val[r >= 0]
    v, a = np.zeros_like(u), np.zeros_like(u)
    a = -_solve_mass(model.M, model.K @ u + model.beta * (model.K @ v))
    cw = red[2 * np.arange(x.size)]
    ok = cw >= 0
    xw, cw = x[ok], cw[ok]
    al, be = model.alpha, model.beta
    times, peaks = [], []
    c_guess = float(np.sqrt(model.p["contact_tension"] / model.p["contact_mass"]))
    for k in range(1, int(duration / h) + 1):
        b = model.M @ ((a0 + al * a1) * u + (a2 + al * a4) * v + (a3 + al * a5) * a)
        b += model.K @ (be * (a1 * u + a4 * v + a5 * a))
        u1 = side.solve(b)
        a_new = a0 * (u1 - u) - a2 * v - a3 * a
        v = v + h * ((1.0 - NEWMARK_GAMMA) * a + NEWMARK_GAMMA * a_new)
        u, a = u1, a_new
        t = k * h
        if c_guess * t > 3.0 * sigma:
            wv = np.where(xw > x0, u[cw], -np.inf)
            i = int(np.argmax(wv))
            y0, y1, y2 = u[cw[i - 1]], u[cw[i]], u[cw[i + 1]]
            shift = 0.5 * (y0 - y2) / (y0 - 2.0 * y1 + y2) * (xw[i + 1] - xw[i])
            times.append(t)
            peaks.append(xw[i] + shift)
    slope = float(np.polyfit(np.asarray(times), np.asarray(peaks), 1)[0])
    return {"c_fe": slope, "c_theory": c_guess, "rel_error": slope / c_guess - 1.0, "samples": len(times)}
