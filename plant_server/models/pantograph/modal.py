"""The modal catenary mass of the thesis's three-mass model (ch. 8).

The two-mass model sees the catenary as a massless spring, so its lowest eigenfrequency
(frame on the catenary) is too high. A modal mass m_c between the head's contact spring
and the catenary spring k(x) brings it down; m_c is chosen so that the lowest
eigenfrequency of the whole linear system at the mean stiffness is the target, and the
damper c_c parallel to k(x) so that the lowest mode keeps the damping ratio it had
without m_c.

The target is the catenary's own lowest mode (modal_target): for an FE-tabulated
catenary the lowest vertical eigenfrequency of its FE model (models/fe/modes.py; SYT
7.0/9.8 0.771 Hz, SYT 15/15 0.870 Hz, EN 50318 0.832 Hz); the analytic catenary has no
wires, so it takes the thesis's 0.80 Hz (derived in its ch. 8 from a 60 m span, which the
FE analysis of the 60 m SYT 7.0/9.8 meets within 4 %). `catenary_mode_hz` overrides it. Eigenfrequency and damping ratio of a mode are read from the
eigenvalues lambda of the state matrix: f = |lambda| / 2 pi, zeta = -Re(lambda) / |lambda|
(the natural frequency and ratio that control toolboxes' damp() report).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from scipy.optimize import brentq

from plant_server.models.pantograph.chain import Chain
from plant_server.models.pantograph.linearize import state_matrix

__all__ = ["lowest_mode", "choose_modal_mass", "modal_target", "THESIS_MODE_HZ"]

THESIS_MODE_HZ = 0.80  # the thesis's target (ch. 8, a 60 m span): for a catenary without wires


def modal_target(catenary_name: str, catenary_params: dict | None = None) -> tuple[float, str]:
    """(target [Hz], where it comes from) for the modal mass on catenary `catenary_name`."""
    if catenary_name == "analytic":
        return THESIS_MODE_HZ, "thesis ch. 8 (60 m span); the analytic catenary has no wires"
    from plant_server.models.fe.modes import lowest_mode_hz  # lazy: the FE model only when asked for

    name = catenary_name.removeprefix("fe:")
    return lowest_mode_hz(name, catenary_params), f"lowest mode of the FE catenary fe:{name} (models/fe/modes.py)"


def lowest_mode(A) -> tuple[float, float]:
    """(natural frequency [Hz], damping ratio) of the oscillatory mode with the smallest |lambda|."""
    lam = np.linalg.eigvals(np.asarray(A, dtype=float))
    osc = lam[lam.imag > 1e-9 * np.abs(lam).max()]
    if osc.size == 0:
        raise ValueError("the linear system has no oscillatory mode")
    low = osc[np.argmin(np.abs(osc))]
    return float(abs(low) / (2.0 * math.pi)), float(-low.real / abs(low))


def _without_modal_mass(chain: Chain) -> Chain:
    return replace(chain, modal=False, i_cat=-1, n_q=chain.n_q - 1,
                   state_names=tuple(n for n in chain.state_names if not n.endswith("_cat")))


def _damper_bracket(mode, m: float, zeta0: float, k_mean: float) -> tuple[float, float]:
    """[lo, hi] around the damper that gives zeta0: grow hi from small values, since a
    too large damper locks m_c and another mode becomes the lowest."""
    c_crit = 2.0 * math.sqrt(k_mean * m)
    lo = 0.0
    if mode(m, lo)[1] > zeta0:
        raise ValueError(f"the lowest mode is damped above {zeta0:.4f} even without a catenary damper; "
                         "give c_c explicitly")
    for frac in (1 / 16, 1 / 8, 1 / 4, 1 / 2, 1.0):
        hi = frac * c_crit
        if mode(m, hi)[1] > zeta0:
            return lo, hi
        lo = hi
    raise ValueError(f"no catenary damper keeps the damping ratio {zeta0:.4f} of the lowest mode "
                     f"(m_c = {m:.3f} kg); give c_c explicitly")


def choose_modal_mass(chain: Chain, target_hz: float, *, m_c: float | None = None,
                      c_c: float | None = None) -> tuple[float, float]:
    """(m_c, c_c); a value given is kept, the other chosen. Alternates two brentq solves
    (frequency in m_c, damping ratio in c_c) until both hold to ~1e-12."""
    f_base, zeta0 = lowest_mode(state_matrix(_without_modal_mass(chain))[0])
    if m_c is None and target_hz >= f_base:
        raise ValueError(f"catenary_mode_hz {target_hz} must be below the two-mass model's lowest "
                         f"eigenfrequency {f_base:.3f} Hz (a modal mass can only lower it)")

    def mode(m: float, c: float) -> tuple[float, float]:
        return lowest_mode(state_matrix(chain.with_modal(m, c))[0])

    m = m_c if m_c is not None else chain.k_mean / (2.0 * math.pi * target_hz) ** 2
    c = c_c if c_c is not None else 2.0 * zeta0 * math.sqrt(chain.k_mean * m)
    for _ in range(60):
        m_old, c_old = m, c
        if m_c is None:
            m = brentq(lambda mm: mode(mm, c)[0] - target_hz, 1e-6, 1e6, xtol=1e-14, rtol=1e-14)
        if c_c is None:
            c = brentq(lambda cc: mode(m, cc)[1] - zeta0, *_damper_bracket(mode, m, zeta0, chain.k_mean),
                       xtol=1e-12, rtol=1e-14)
        if abs(m - m_old) <= 1e-12 * m and abs(c - c_old) <= 1e-12 * max(c, 1.0):
            break
    else:
        raise ValueError("modal catenary mass: frequency and damping conditions did not converge")
    return m, c
