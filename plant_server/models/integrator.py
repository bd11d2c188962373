"""Fixed-step classical RK4 over one exchange step, the input held (zero-order hold).

Substep times are t_k + i h, computed from the step start, never accumulated. Plain
Python lists: for 4-8 states this is several times faster than numpy.
"""

from __future__ import annotations

__all__ = ["rk4_exchange_step", "INTEGRATOR"]

INTEGRATOR = "rk4"


def rk4_exchange_step(f, t_k: float, state, dt: float, substeps: int, args: tuple) -> list[float]:
    """Advance `state` from t_k to t_k + dt with `substeps` RK4 steps of f(t, s, *args)."""
    h = dt / substeps
    half, sixth = 0.5 * h, h / 6.0
    s = state
    for i in range(substeps):
        t = t_k + i * h
        k1 = f(t, s, *args)
        k2 = f(t + half, [a + half * b for a, b in zip(s, k1)], *args)
        k3 = f(t + half, [a + half * b for a, b in zip(s, k2)], *args)
        k4 = f(t_k + (i + 1) * h, [a + h * b for a, b in zip(s, k3)], *args)
        s = [a + sixth * (b1 + 2.0 * (b2 + b3) + b4) for a, b1, b2, b3, b4 in zip(s, k1, k2, k3, k4)]
    return s
