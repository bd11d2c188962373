"""Right-hand side of the pantograph-catenary model: pure functions of
(t, state, u, chain, catenary, speed). Coordinates and reference: see chain.py.

Forces on the chain (positive up), in deviation from the reference:
  - links: -k_i (z_i - z_{i-1}) - c_i (v_i - v_{i-1}) on body i, the opposite on i-1;
  - static: the reference contact force F0 on the head (the constant forces and the
    internal springs' static loads balance it at the reference), plus the change of the
    aero uplift from its reference value when the speed varies;
  - stops: zero inside the free stroke +-ds, ks * excess beyond. A rolling head has one
    stop of ks/2 in each of its two suspension units at +-b, acting on the unit's own
    stroke z_head +- b roll - z_below: the stops bound the roll as well as the heave;
  - contact (penalty, unilateral): 2-mass: the catenary element (k(x) parallel to the
    catenary damper c_cat) in series with the contact element (k_c parallel c_c),
    F_c = max(0, k_s(x) p + c_s(x) dp/dt) while p = z_c - w(x) + p0 > 0, else 0, with
    k_s = k k_c / (k + k_c), c_s = (k_c^2 c_cat + k^2 c_c) / (k + k_c)^2 (chain.series_damping),
    z_c = z_head + y(x) roll the contact point on the strip, p0 the static penetration and
    dp/dt = vz_head + y roll_rate + y' v roll - w' v: the damper sees the wire profile
    move under the head. F_c pushes the head down and gives the roll moment -F_c y;
    modal (thesis ch. 8): F_c = max(0, k_l d + c_l d') while d = z_c - w(x) - z_cat + p0 > 0
    (z_cat: the modal mass's deflection from the unloaded wire), the
    link k_l = series(k_c, k_w), c_l = series_damping(k_w, k_c, c_cat, c_c) (the contact
    element in series with the wire's local stiffness k_w and the catenary damper), and m_c
    hangs on k_g(x) = k k_w / (k_w - k) (chain.modal_spring) and a parallel damper c_c;
  - control: u on the actuated body (held over the exchange step); with the air spring
    (chain.air, models/actuator.py) u is the request (already clipped to the range by the
    plant), the body gets the delivered force clip(act_force) and the three actuator
    states, appended after the mechanical ones, follow the valve + bellows dynamics.

models/fast_two_body.py repeats this arithmetic for 2-body chains, operation for
operation (the results are bit-identical): change both together.
"""

from __future__ import annotations

import math

from plant_server.models.pantograph.chain import Chain

_INF = math.inf

__all__ = ["evaluate", "rhs"]


def evaluate(t: float, s, u: float, chain: Chain, catenary, speed):
    """(ds/dt, contact_force, stop_force, aero_force, k_cat, w, y, x) at time t, state s."""
    x = speed.position(t)
    v_train = speed.velocity(t)
    n, nq, h = chain.n_bodies, chain.n_q, chain.n_bodies - 1
    f = [0.0] * n
    f[h] = chain.f_static
    if speed.constant:
        aero = chain.aero_ref
    else:
        aero = chain.aero(v_train)
        f[chain.aero_body] += aero - chain.aero_ref
    _add_links(f, s, chain)

    i_roll = chain.i_roll
    theta = s[i_roll] if i_roll >= 0 else 0.0
    f_stop = m_stop = 0.0
    if chain.ks:
        f_stop, m_stop = _stops(s, chain, theta)
        f[h] += f_stop
        if h:
            f[h - 1] -= f_stop

    k_cat, w, y, dw_dx, dy_dx = catenary.at_with_slopes(x)
    if chain.modal:
        f_c, a_cat = _modal_contact(s, chain, v_train, theta, k_cat, w, y, dw_dx, dy_dx)
    else:
        f_c = _contact(s, chain, v_train, theta, k_cat, w, y, dw_dx, dy_dx)
    f[h] -= f_c

    air = chain.air
    act = chain.act_body
    if air is not None:
        ia = nq + nq
        f[act] += air.clip(s[ia + 1])
    elif act >= 0:
        f[act] += u

    deriv = list(s[nq:nq + nq])
    deriv += [fi * inv_m for fi, inv_m in zip(f, chain.inv_masses)]
    if i_roll >= 0:
        deriv.append((-chain.k_roll * theta - chain.c_roll * s[nq + i_roll] - f_c * y + m_stop) / chain.j_roll)
    if chain.modal:
        deriv.append(a_cat)
    if air is not None:
        deriv += air.rates(s[ia], s[ia + 1], s[ia + 2], u)
    return deriv, f_c, f_stop, aero, k_cat, w, y, x


def _add_links(f: list[float], s, chain: Chain) -> None:
    """The spring-damper links between the bodies, each on its body and, opposite, the one below."""
    stiffness, damping, nq = chain.stiffness, chain.damping, chain.n_q
    z_below = v_below = 0.0
    for i in range(chain.n_bodies):
        z, vz = s[i], s[nq + i]
        link = stiffness[i] * (z - z_below) + damping[i] * (vz - v_below)
        f[i] -= link
        if i:
            f[i - 1] += link
        z_below, v_below = z, vz


def _stops(s, chain: Chain, theta: float) -> tuple[float, float]:
    """(force, roll moment) of the stops on the head's stroke (chain.ks > 0)."""
    h, ks, ds = chain.n_bodies - 1, chain.ks, chain.ds
    rel = s[h] - s[h - 1] if h else s[h]
    if chain.i_roll >= 0:  # one stop of ks/2 in each suspension unit
        half, bt = 0.5 * ks, chain.b * theta
        r = rel + bt
        f_p = -half * (r - ds) if r > ds else (-half * (r + ds) if r < -ds else 0.0)
        r = rel - bt
        f_m = -half * (r - ds) if r > ds else (-half * (r + ds) if r < -ds else 0.0)
        return f_p + f_m, chain.b * (f_p - f_m)
    if rel > ds:
        return -ks * (rel - ds), 0.0
    if rel < -ds:
        return -ks * (rel + ds), 0.0
    return 0.0, 0.0


def _contact(s, chain: Chain, v_train: float, theta: float, k_cat: float, w: float, y: float,
             dw_dx: float, dy_dx: float) -> float:
    """The contact force of the 2-mass contact: catenary element in series with the contact element."""
    h, nq, kc = chain.n_bodies - 1, chain.n_q, chain.k_contact
    pen = s[h] + y * theta - w + chain.pen_ref
    if not pen > 0.0:  # (not <=: a NaN penetration gives no force, as it always did)
        return 0.0
    rate = s[nq + h] - dw_dx * v_train
    if chain.i_roll >= 0:
        rate += y * s[nq + chain.i_roll] + dy_dx * v_train * theta
    d = k_cat + kc
    f_c = k_cat * kc / d * pen + (kc * kc * chain.c_cat + k_cat * k_cat * chain.c_contact) / (d * d) * rate
    return 0.0 if f_c < 0.0 else f_c


def _modal_contact(s, chain: Chain, v_train: float, theta: float, k_cat: float, w: float, y: float,
                   dw_dx: float, dy_dx: float) -> tuple[float, float]:
    """(contact force, the modal catenary mass's acceleration) of the modal contact (thesis ch. 8)."""
    h, nq, ic = chain.n_bodies - 1, chain.n_q, chain.i_cat
    z_cat, v_cat = s[ic], s[nq + ic]
    gap = s[h] + y * theta - w - z_cat + chain.pen_ref
    f_c = 0.0
    if gap > 0.0:
        v_contact = s[nq + h] - dw_dx * v_train
        if chain.i_roll >= 0:
            v_contact += y * s[nq + chain.i_roll] + dy_dx * v_train * theta
        f_c = chain.k_link * gap + chain.c_link * (v_contact - v_cat)
        if f_c < 0.0:
            f_c = 0.0
    k_w = chain.k_wire
    k_g = k_cat if k_w == _INF else k_cat * k_w / (k_w - k_cat)  # chain.modal_spring, inlined
    return f_c, (f_c - k_g * (z_cat + chain.cat_ref) - chain.c_c * v_cat) / chain.m_c


def rhs(t: float, s, u: float, chain: Chain, catenary, speed) -> list[float]:
    """ds/dt: the pure right-hand side."""
    return evaluate(t, s, u, chain, catenary, speed)[0]
