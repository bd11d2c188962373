"""Where a lumped catenary stops meaning anything: speeds near the contact wire's wave speed.

    v = lumped_validity(run_meta["plant"]["model"], v_max_kmh)   # None, or the warning block

A lumped plant represents the catenary by its static stiffness k(x) (and a dashpot): no mass
on the wire, so no waves. The wire's transverse waves travel at c = sqrt(T / rho) (contact
wire tension and mass per length) and the pantograph's own wave field steepens as the train
approaches c (the Doppler factor 1 / (1 - v/c) ahead of it). The thesis compared its lumped
model with a finite-element program and found "a good accordance up to 60 % of the average
speed of the wave propagation in the catenary" (Tieri, abstract and §3): above that fraction
a lumped result is not the catenary's. (EN 50119 designs lines for at most 70 % of it: the
lumped limit is below what the line itself is built for.) On SYT 7.0/9.8, c = 104.9 m/s =
378 km/h: the limit is 227 km/h; on SYT 15/15 (424 km/h) 254 km/h; the FE catenary
(`fe:<name>`) carries the waves at any speed below c.
"""

from __future__ import annotations

import math
from typing import Mapping

LUMPED_WAVE_FRACTION = 0.6  # the thesis's lumped-vs-FE agreement limit (above)

__all__ = ["LUMPED_WAVE_FRACTION", "lumped_validity"]


def lumped_validity(model: Mapping | None, v_max_kmh: float | None) -> dict | None:
    """The warning block for a lumped run faster than LUMPED_WAVE_FRACTION of its catenary's
    contact-wire wave speed (the plant's describe(): catenary.wave_speed, m/s), or None (an FE catenary, a catenary without wires -- 'analytic' --
    or a speed inside the range)."""
    cat = (model or {}).get("catenary") or {}
    c = cat.get("wave_speed")
    if cat.get("kind") == "fe" or not c or v_max_kmh is None or not math.isfinite(v_max_kmh):
        return None
    c_kmh = float(c) * 3.6
    ratio = float(v_max_kmh) / c_kmh
    if ratio <= LUMPED_WAVE_FRACTION:
        return None
    name = cat.get("name") or "this catenary"
    fe = name if str(name).startswith("fe:") else f"fe:{name}"
    return {
        "wave_speed_kmh": c_kmh, "speed_kmh": float(v_max_kmh), "ratio": ratio, "limit": LUMPED_WAVE_FRACTION,
        "warning": (f"{v_max_kmh:.0f} km/h is {ratio:.2f} of {name}'s contact-wire wave speed ({c_kmh:.0f} km/h): "
                    f"a lumped catenary (no mass on the wire, no waves) agrees with the wave dynamics only up to "
                    f"{LUMPED_WAVE_FRACTION:.1f} of it; run this speed on the FE catenary: "
                    f"--set 'plant.catenary=\"{fe}\"'"),
    }
