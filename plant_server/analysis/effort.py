"""The control effort of a run over the evaluation window: pure functions on numpy arrays.

What a control engineer checks beside a std reduction (issue 22): how hard the actuator
works and where in frequency its force goes.

* ``rms`` - sqrt(mean(u^2)) over the window [N] (the mean included: a controller that only
  holds a constant offset still spends effort);
* ``peak`` - max |u| over the window [N];
* ``hf_share_pct`` - the share of the force's variation (mean removed) above ``above_hz``
  (the EN 50317 analysis filter, 20 Hz): 100 sum_{f > above_hz} P(f) / sum_{f > 0} P(f),
  P the Hann-windowed periodogram of u over the window. A sine above the filter gives
  ~100 %, one below ~0 %. A large share means the controller's effort acts where the
  evaluated (low-passed) contact force does not look: a std reduction that comes with it
  may come from content the filter hides.
* ``saturated_pct`` - % of the window with the request (as sent) at or beyond a limit.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["control_effort", "hf_share_pct", "HF_SHARE_FLAG_PCT", "FILTER_GAP_FLAG_PCT", "above_filter_flags"]

HF_SHARE_FLAG_PCT = 50.0   # a control force with more of its variation above the filter than this is flagged
FILTER_GAP_FLAG_PCT = 10.0  # percentage points by which the filtered reduction may exceed the unfiltered one


def hf_share_pct(t, u, mask, above_hz: float) -> float | None:
    """% of the variation of u over the window above `above_hz` (None: too few samples or no variation)."""
    t = np.asarray(t, dtype=float)
    u = np.asarray(u, dtype=float)
    sel = np.asarray(mask, dtype=bool) & np.isfinite(u)
    if sel.sum() < 8:
        return None
    tt, uu = t[sel], u[sel]
    dt = float(np.median(np.diff(tt)))
    if not dt > 0.0:
        return None
    x = (uu - uu.mean()) * np.hanning(uu.size)
    p = np.abs(np.fft.rfft(x)) ** 2
    f = np.fft.rfftfreq(uu.size, dt)
    total = float(p[1:].sum())
    if not total > 1e-24 * max(1.0, float(np.max(np.abs(uu))) ** 2) * uu.size:
        return None
    return 100.0 * float(p[f > above_hz].sum()) / total


def control_effort(t, u, mask, above_hz: float = 20.0, request=None, lo: float | None = None,
                   hi: float | None = None) -> dict[str, Any]:
    """{rms, peak, mean, hf_share_pct, above_hz, saturated_pct} of the control force u over the
    window; saturated_pct from the request as sent against [lo, hi] (None without them)."""
    u = np.asarray(u, dtype=float)
    m = np.asarray(mask, dtype=bool) & np.isfinite(u)
    if not m.any():
        return {"rms": None, "peak": None, "mean": None, "hf_share_pct": None, "above_hz": above_hz,
                "saturated_pct": None}
    uw = u[m]
    sat = None
    if request is not None and lo is not None and hi is not None and math.isfinite(lo) and math.isfinite(hi):
        r = np.asarray(request, dtype=float)[m]
        sat = 100.0 * float(np.mean((r != 0.0) & ((r <= lo) | (r >= hi)))) if hi > lo else None
    return {"rms": float(np.sqrt(np.mean(uw * uw))), "peak": float(np.max(np.abs(uw))), "mean": float(uw.mean()),
            "hf_share_pct": hf_share_pct(t, u, mask, above_hz) if above_hz else None, "above_hz": above_hz,
            "saturated_pct": sat}


def above_filter_flags(std_reduction: float | None, unfiltered_reduction: float | None,
                       hf_share: float | None) -> list[str]:
    """Why a std reduction may come from content above the analysis filter (empty: no sign of it)."""
    flags = []
    if std_reduction is not None and unfiltered_reduction is not None and std_reduction > 0.0 \
            and std_reduction - unfiltered_reduction > FILTER_GAP_FLAG_PCT:
        flags.append(f"filtered reduction {std_reduction:+.1f} % exceeds the unfiltered {unfiltered_reduction:+.1f} % "
                     f"by more than {FILTER_GAP_FLAG_PCT:g} points")
    if hf_share is not None and hf_share > HF_SHARE_FLAG_PCT:
        flags.append(f"{hf_share:.0f} % of the control force's variation is above the analysis filter")
    return flags
