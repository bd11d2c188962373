"""Static equilibrium of the chain at one time/position: positions with zero velocities
where every acceleration vanishes (local stiffness, wire height and stagger included).

Static means no damper acts: the catenary and contact dampers also see the wire profile
moving under a head at rest (-w' v), a force with no static counterpart that can, on a
strongly damped line, pull harder than the static force pushes (then no state at rest is
in contact and Newton would cycle). The run starts from the static state and meets that
force in its first step, inside the spans the statistics skip.

Forces are piecewise linear in the positions, so Newton with a finite-difference
Jacobian converges in a few iterations.

`mean_static_equilibrium` is the linear model's operating point in the plant's coordinates
(describe()'s linear_model.operating_point.state): the positions a controller's deviations
are taken from. The linear model's origin (q = 0: the mean stiffness, the unloaded wire at
w = 0) is not where the pantograph runs: along a real span the wire sags (w(x)), the
compliance varies (mean(1/k) != 1/mean(k)), the head rolls at the stagger and a modal mass
deflects, so a law u = -K x would add the constant -K q_mean and move the mean contact force.
The natural operating point is the mean of the static equilibrium along the wire, over its
period (one span; two when a rolling head meets the alternating stagger), at the reference
speed's constant forces: the mean position the pantograph holds when it runs at a constant
force (on the lumped plant within 0.5 mm of a passive run's mean, docs/control-study.md).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from plant_server.models.pantograph.chain import Chain
from plant_server.models.pantograph.dynamics import rhs
from plant_server.models.speed import ConstantSpeed

__all__ = ["static_equilibrium", "mean_static_equilibrium", "mechanical_chain", "OPERATING_POINTS"]

OPERATING_POINTS = 64  # midpoints per period: the mean to ~5 um on SYT 15/15 (256: the reference)


def mechanical_chain(chain: Chain) -> Chain:
    """The chain without its actuator's own states (the air spring at rest: zero deviation)."""
    if chain.air is None:
        return chain
    return replace(chain, air=None, n_act=0, state_names=chain.state_names[:chain.n_plant_states])


def mean_static_equilibrium(chain: Chain, catenary, v_ref: float, points: int = OPERATING_POINTS) -> list[float]:
    """The positions q (velocities 0) of the static equilibrium averaged over the wire's period
    (midpoint rule, `points` positions), at the constant forces of the reference speed v_ref
    [m/s]. The stagger alternates span to span: with a rolling head the period is two spans
    (the roll's mean over one span would depend on where it starts)."""
    mech = mechanical_chain(chain)
    period = catenary.span * (2 if mech.i_roll >= 0 and getattr(catenary, "zigzag", 0.0) else 1)
    qs = [static_equilibrium(0.0, mech, catenary, ConstantSpeed(v_ref, 0.0, (j + 0.5) * period / points))[:mech.n_q]
          for j in range(points)]
    return [float(v) for v in np.mean(qs, axis=0)]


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
