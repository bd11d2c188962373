"""The static FE model of a stitched catenary over several spans (the numerical core).

Wires (all tensioned strings, see strings.py): the messenger (fixed vertically at every
support, or on a support spring), the contact wire (on a steady-arm spring at every
support, anchored at the two ends of the model) and, at every support, a stitch wire of
``stitch_length`` centred on it, attached to the messenger at its two ends and at the
support clamp. Droppers are stiff vertical bars from the contact wire to the messenger;
the two droppers nearest each support hang from the stitch wire instead.

The input is the normalised parameter dict made by static.normalise_params; this file
does no I/O and no caching.
"""

from __future__ import annotations

import numpy as np

from plant_server.models.fe.strings import (FIXED, SpringNetwork, compliance_at, solve_prescribed,
                                            string_load_vector)

G = 9.81  # m/s^2, for the contact wire's own weight in the pre-sag
MERGE_TOL = 1e-4  # m: an evaluation point this close to a structural node uses that node

__all__ = ["G", "MERGE_TOL", "solve_static_catenary", "stiffness_along_span", "presag_along_span"]


def _merge_nodes(structural: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sorted node positions = structural ∪ points, and the node index of every point.

    A point within MERGE_TOL of a structural node is that node (the structural position
    is kept exactly); structural nodes within MERGE_TOL of each other are merged too.
    """
    s = np.sort(np.asarray(structural, dtype=float))
    keep = np.concatenate(([True], np.diff(s) >= MERGE_TOL))
    s = s[keep]
    pts = np.asarray(points, dtype=float)
    pos = np.clip(np.searchsorted(s, pts), 1, s.size - 1)
    left, right = s[pos - 1], s[pos]
    nearest = np.where(pts - left <= right - pts, left, right)
    snapped = np.where(np.abs(pts - nearest) < MERGE_TOL, nearest, pts)
    nodes = np.unique(np.concatenate((s, snapped)))
    return nodes, np.searchsorted(nodes, snapped)


def _nearest(nodes: np.ndarray, xq: float) -> int:
    i = int(np.argmin(np.abs(nodes - xq)))
    if abs(nodes[i] - xq) >= MERGE_TOL:
        raise AssertionError(f"no node at x = {xq}")  # a bug in the mesh, not a user error
    return i


def stiffness_along_span(p: dict, spans: int, grid: np.ndarray) -> np.ndarray:
    """k at the points ``grid`` (0..span) of the central span of a ``spans``-span model."""
    L = p["span"]
    D = np.asarray(p["dropper_positions"], dtype=float)
    s_half = 0.5 * p["stitch_length"]
    stitched = s_half > 0.0
    c = spans // 2
    supports = L * np.arange(spans + 1)
    droppers = (L * np.arange(spans)[:, None] + D[None, :]).ravel()

    n_dofs = 0

    def new_dofs(n: int) -> np.ndarray:
        nonlocal n_dofs
        out = np.arange(n_dofs, n_dofs + n)
        n_dofs += n
        return out

    # contact wire: supports, droppers, the evaluation points of the central span
    cx, eval_nodes = _merge_nodes(np.concatenate((supports, droppers)), c * L + grid)
    c_dof = np.full(cx.size, FIXED)
    c_dof[1:-1] = new_dofs(cx.size - 2)  # anchored at the model's two ends
    # messenger: supports, droppers hung from it, stitch ends
    nd = D.size
    from_stitch = np.zeros((spans, nd), dtype=bool)
    if stitched:
        from_stitch[:, 0] = from_stitch[:, -1] = True
    from_stitch = from_stitch.ravel()
    ends = np.concatenate((supports[1:] - s_half, supports[:-1] + s_half)) if stitched else []
    mx, _ = _merge_nodes(np.concatenate((supports, droppers[~from_stitch], ends)), np.empty(0))
    m_sup = np.array([_nearest(mx, xs) for xs in supports])
    fixed_support = not np.isfinite(p["messenger_support_stiffness"])
    m_free = np.ones(mx.size, dtype=bool)
    if fixed_support:
        m_free[m_sup] = False
    m_dof = np.full(mx.size, FIXED)
    m_dof[m_free] = new_dofs(int(m_free.sum()))

    springs: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    strings: list[tuple[np.ndarray, np.ndarray, float]] = [
        (c_dof, cx, p["contact_tension"]),
        (m_dof, mx, p["messenger_tension"]),
    ]
    # the upper ends of the droppers: the messenger, or a stitch wire next to a support
    upper = np.full(droppers.size, FIXED)
    for n in np.flatnonzero(~from_stitch):
        upper[n] = m_dof[_nearest(mx, droppers[n])]
    if stitched:
        for j, xs in enumerate(supports):
            dofs, xs_nodes = [m_dof[m_sup[j]]], [xs]  # the support clamp
            if j > 0:  # left half: stitch end, last dropper of span j-1, clamp
                left = new_dofs(1)[0]
                upper[j * nd - 1] = left
                dofs = [m_dof[_nearest(mx, xs - s_half)], left] + dofs
                xs_nodes = [xs - s_half, droppers[j * nd - 1]] + xs_nodes
            if j < spans:  # right half: clamp, first dropper of span j, stitch end
                right = new_dofs(1)[0]
                upper[j * nd] = right
                dofs += [right, m_dof[_nearest(mx, xs + s_half)]]
                xs_nodes += [droppers[j * nd], xs + s_half]
            strings.append((np.array(dofs), np.array(xs_nodes), p["stitch_tension"]))
    c_at_dropper = c_dof[[_nearest(cx, xd) for xd in droppers]]
    springs.append((c_at_dropper, upper, np.full(droppers.size, p["dropper_stiffness"])))
    # steady arms at the interior supports; messenger support springs if not fixed
    c_sup = c_dof[[_nearest(cx, xs) for xs in supports[1:-1]]]
    if p["steady_arm_stiffness"] > 0.0:
        springs.append((c_sup, np.full(c_sup.size, FIXED), np.full(c_sup.size, p["steady_arm_stiffness"])))
    if not fixed_support:
        ms = m_dof[m_sup]
        springs.append((ms, np.full(ms.size, FIXED), np.full(ms.size, p["messenger_support_stiffness"])))

    net = SpringNetwork(n_dofs)
    for dofs, xs_nodes, tension in strings:
        net.add_string(dofs, xs_nodes, tension)
    for i, j, k in springs:
        net.add_springs(i, j, k)
    return 1.0 / compliance_at(net.stiffness(), c_dof[eval_nodes])


def presag_along_span(p: dict, grid: np.ndarray) -> np.ndarray:
    """Unloaded contact-wire height w at ``grid`` relative to the supports (m, up +).

    The dropper points (and the supports) are held on the designed parabola with the
    mid-span sag presag [m]; between them the contact wire, a string of tension
    T_contact, sags under its own weight contact_mass·g.
    """
    L = p["span"]
    held_x = np.concatenate(([0.0], np.asarray(p["dropper_positions"], dtype=float), [L]))
    nodes, eval_nodes = _merge_nodes(held_x, grid)
    n = nodes.size
    dofs = np.arange(n)
    net = SpringNetwork(n)
    net.add_string(dofs, nodes, p["contact_tension"])
    f = string_load_vector(n, dofs, nodes, -p["contact_mass"] * G)
    held = np.array([_nearest(nodes, xh) for xh in held_x])
    xi = nodes[held] / L
    design = -4.0 * p["presag"] * xi * (1.0 - xi)
    design[0] = design[-1] = 0.0
    u = solve_prescribed(net.stiffness(), f, held, design)
    return u[eval_nodes]


def solve_static_catenary(p: dict, spans: int, points: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x, k, w) on ``points`` equally spaced points over one span, 0..span."""
    x = np.linspace(0.0, p["span"], points)
    return x, stiffness_along_span(p, spans, x), presag_along_span(p, x)
