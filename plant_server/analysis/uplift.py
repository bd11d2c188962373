"""Uplift of the contact wire at the supports (EN 50318): pure functions on numpy arrays.

Conventions (the numbers in summary.json mean exactly this):

* **Uplift at the support** - the trace's ``uplift_support`` column (the FE plant's
  measurement) is the contact wire's uplift from its static position at the support
  (steady arm) nearest the contact point, m. ``uplift_at_support_mm`` is 1000 times its
  largest value over the evaluation window (window.py): the largest uplift of a steady arm
  as the pantograph passes it, over the supports the window holds (x_start .. x_end, both
  bounding supports included). ``per_support``: the same largest value for each of those
  supports (the rows where it is the nearest one), ``support_x_m``: where the largest is.
"""
from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["support_uplift"]


def support_uplift(x, uplift, mask, span: float | None) -> dict[str, Any]:
    """The uplift-at-the-support block over the window ``mask`` (``uplift`` in m)."""
    x = np.asarray(x, dtype=float)
    up = np.asarray(uplift, dtype=float)
    m = np.asarray(mask, bool) & np.isfinite(up) & np.isfinite(x)
    if not m.any():
        return {"uplift_at_support_mm": None, "support_x_m": None, "per_support": [], "n": 0}
    xw, uw = x[m], up[m]
    i = int(np.argmax(uw))
    out: dict[str, Any] = {"uplift_at_support_mm": float(uw[i] * 1e3), "n": int(m.sum())}
    if span:
        nearest = np.rint(xw / span).astype(int)
        out["support_x_m"] = float(nearest[i] * span)
        out["per_support"] = [{"x_m": float(j * span), "max_mm": float(uw[nearest == j].max() * 1e3)}
                              for j in np.unique(nearest)]
    else:
        out.update(support_x_m=None, per_support=[])
    return out
