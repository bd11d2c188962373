"""Static equilibrium of the chain at one time/position: positions with zero velocities
where every acceleration vanishes (local stiffness, wire height and stagger included).

Static means no damper acts: the catenary and contact dampers also see the wire profile
moving under a head at rest (-w' v), a force with no static counterpart that can, on a
strongly damped line, pull harder than the static force pushes (then no state at rest is
in contact and Newton would cycle). The run starts from the static state and meets that
force in its first step, inside the spans the statistics skip.

Forces are piecewise linear in the positions, so Newton with a finite-difference
Jacobian converges in a few iterations.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from plant_server.models.pantograph.chain import Chain
from plant_server.models.pantograph.dynamics import rhs

__all__ = ["static_equilibrium"]


def static_equilibrium(t: float, chain: Chain, catenary, speed, u: float = 0.0) -> list[float]:
    """The state [q, 0] with zero accelerations at time t (control u held)."""
    nq = chain.n_q
    chain = replace(chain, c_cat=0.0, c_contact=0.0, c_c=0.0, c_link=0.0)  # static: no damper acts

    def accelerations(q: np.ndarray) -> np.ndarray:
        return np.array(rhs(t, [*map(float, q), *([0.0] * nq)], u, chain, catenary, speed)[nq:])

    q = np.zeros(nq)
    scale = chain.f_static / chain.k_series_mean + chain.ds + 1e-3  # a length typical of q
    for _ in range(50):
        a = accelerations(q)
        eps = 1e-7 * scale
        J = np.column_stack([(accelerations(q + eps * e) - accelerations(q - eps * e)) / (2 * eps)
                             for e in np.eye(nq)])
        dq = np.linalg.solve(J, -a)
        q = q + dq
        if np.max(np.abs(dq)) <= 1e-14 * scale:
            break
    else:
        raise RuntimeError("static equilibrium did not converge")
    return [*map(float, q), *([0.0] * nq)]
