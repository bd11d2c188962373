"""Fast path for the lockstep loop: the two-body chain (frame, head, optional roll) at
constant speed, RK4 unrolled on local floats.

It exists because the generic chain (dynamics.evaluate + integrator) costs ~30 us per
exchange step and the loop budget is ~20 us (bench/plant_step.py). It does the SAME
floating-point operations in the SAME order as dynamics.evaluate and
integrator.rk4_exchange_step, so the results are bit-identical (tests/plant_server/models/
pantograph/test_fast_path.py checks it, stop and contact loss included). Change both together.
"""

from __future__ import annotations

from plant_server.models.pantograph.chain import Chain

__all__ = ["make_two_body_stepper"]


def make_two_body_stepper(chain: Chain, catenary, speed):
    """(step, observe) closures, or None when the fast path does not apply.

    step(t_k, state, u, dt, substeps) -> state at t_k + dt
    observe(t, state, u) -> (a_frame, a_head, f_c, f_stop, k_cat, w, y, x)
    """
    if chain.n_bodies != 2 or chain.modal or not speed.constant or chain.air is not None:
        return None  # the air spring's states take the generic path
    at = catenary.at_with_slopes
    # The catenary is a pure function of x, and a step asks it at only three positions: RK4's
    # stages 2 and 3 share t + h/2, stage 4 and `observe` share t + h (often the next step's
    # stage 1 too). Remembering the last few answers, by the exact x, halves the lookups and
    # changes no bit (tests/plant_server/models/pantograph/test_fast_path.py).
    seen: dict = {}
    x0, v_train, t0 = speed.x0, speed.v, speed.t0
    k0, k1 = chain.stiffness
    c0, c1 = chain.damping
    im0, im1 = chain.inv_masses
    f_static, pen_ref, kc = chain.f_static, chain.pen_ref, chain.k_contact
    c_cat, c_ct = chain.c_cat, chain.c_contact
    ks, ds, b = chain.ks, chain.ds, chain.b
    half_ks = 0.5 * ks
    roll = chain.i_roll >= 0
    k_roll, c_roll, j_roll = chain.k_roll, chain.c_roll, chain.j_roll
    act = chain.act_body

    def accelerations(t, z0, z1, th, v0, v1, om, u):
        x = x0 + v_train * (t - t0)
        f0 = 0.0
        link = k0 * z0 + c0 * v0  # generic: k (z - 0.0) + c (v - 0.0), the same bits
        f0 -= link
        link = k1 * (z1 - z0) + c1 * (v1 - v0)
        f1 = f_static - link
        f0 += link
        f_stop = m_stop = 0.0
        if ks:
            rel = z1 - z0
            if roll:
                bt = b * th
                r = rel + bt
                f_p = -half_ks * (r - ds) if r > ds else (-half_ks * (r + ds) if r < -ds else 0.0)
                r = rel - bt
                f_m = -half_ks * (r - ds) if r > ds else (-half_ks * (r + ds) if r < -ds else 0.0)
                f_stop = f_p + f_m
                m_stop = b * (f_p - f_m)
            elif rel > ds:
                f_stop = -ks * (rel - ds)
            elif rel < -ds:
                f_stop = -ks * (rel + ds)
            f1 += f_stop
            f0 -= f_stop
        wire = seen.get(x)
        if wire is None:
            if len(seen) > 4:
                seen.clear()
            wire = seen[x] = at(x)
        k_cat, w, y, dw_dx, dy_dx = wire
        pen = z1 + y * th - w + pen_ref
        f_c = 0.0
        if pen > 0.0:
            rate = v1 - dw_dx * v_train
            if roll:
                rate += y * om + dy_dx * v_train * th
            d = k_cat + kc
            f_c = k_cat * kc / d * pen + (kc * kc * c_cat + k_cat * k_cat * c_ct) / (d * d) * rate
            if f_c < 0.0:
                f_c = 0.0
        f1 -= f_c
        if act == 0:
            f0 += u
        elif act == 1:
            f1 += u
        a_roll = (-k_roll * th - c_roll * om - f_c * y + m_stop) / j_roll if roll else 0.0
        return f0 * im0, f1 * im1, a_roll, f_c, f_stop, k_cat, w, y, x

    def step(t_k, state, u, dt, substeps):
        if roll:
            z0, z1, th, v0, v1, om = state
        else:
            z0, z1, v0, v1 = state
            th = om = 0.0
        h = dt / substeps
        half, sixth = 0.5 * h, h / 6.0
        for i in range(substeps):
            t = t_k + i * h
            a0, a1, ar = accelerations(t, z0, z1, th, v0, v1, om, u)[:3]
            # stage states exactly as the list comprehensions of the generic integrator
            # (the position rates of a stage are the velocities of its state)
            p_z0, p_z1, p_th = v0 + half * a0, v1 + half * a1, om + half * ar
            b0, b1, br = accelerations(t + half, z0 + half * v0, z1 + half * v1, th + half * om,
                                       p_z0, p_z1, p_th, u)[:3]
            q_z0, q_z1, q_th = v0 + half * b0, v1 + half * b1, om + half * br
            c_0, c_1, cr = accelerations(t + half, z0 + half * p_z0, z1 + half * p_z1, th + half * p_th,
                                         q_z0, q_z1, q_th, u)[:3]
            r_z0, r_z1, r_th = v0 + h * c_0, v1 + h * c_1, om + h * cr
            d0, d1, dr = accelerations(t_k + (i + 1) * h, z0 + h * q_z0, z1 + h * q_z1, th + h * q_th,
                                       r_z0, r_z1, r_th, u)[:3]
            z0, z1, th, v0, v1, om = (
                z0 + sixth * (v0 + 2.0 * (p_z0 + q_z0) + r_z0),
                z1 + sixth * (v1 + 2.0 * (p_z1 + q_z1) + r_z1),
                th + sixth * (om + 2.0 * (p_th + q_th) + r_th),
                v0 + sixth * (a0 + 2.0 * (b0 + c_0) + d0),
                v1 + sixth * (a1 + 2.0 * (b1 + c_1) + d1),
                om + sixth * (ar + 2.0 * (br + cr) + dr),
            )
        return [z0, z1, th, v0, v1, om] if roll else [z0, z1, v0, v1]

    def observe(t, state, u):
        if roll:
            z0, z1, th, v0, v1, om = state
        else:
            (z0, z1, v0, v1), th, om = state, 0.0, 0.0
        a0, a1, _, f_c, f_stop, k_cat, w, y, x = accelerations(t, z0, z1, th, v0, v1, om, u)
        return a0, a1, f_c, f_stop, k_cat, w, y, x

    return step, observe
