"""What every run figure shares beyond the drawing itself: the line that says which run it is
(scenario, speed, controllers), the swap marks, and the spectrum's fitted frequency range."""
from __future__ import annotations

from typing import Mapping

import numpy as np

from plant_server.analysis.segments import controller_segments

__all__ = ["run_context", "mark_swaps", "content_fmax"]


def _speed_text(meta: Mapping) -> str:
    scenario_plant = (meta.get("scenario") or {}).get("plant") or {}
    if scenario_plant.get("speed_profile"):
        return "speed profile"
    v = (meta.get("plant") or {}).get("speed_kmh") or scenario_plant.get("speed")
    return f"{float(v):g} km/h" if isinstance(v, (int, float)) else ""


def run_context(meta: Mapping | None, trace) -> str:
    """"scenario · 250 km/h · passive → pd": the run a figure belongs to."""
    meta = meta or {}
    parts = [meta.get("scenario_name") or "", _speed_text(meta)]
    if "controller" in trace:
        names = [name for name, _, _ in controller_segments(trace["controller"])]
        parts.append(" → ".join(names))
    else:
        parts.append(str(((meta.get("scenario") or {}).get("controller") or {}).get("name") or ""))
    return " · ".join(p for p in parts if p)


def mark_swaps(ax, pos: np.ndarray, trace, label: bool = True) -> None:
    """A vertical line where each controller after the first took over, with its name."""
    if "controller" not in trace:
        return
    for i, (name, a, _) in enumerate(controller_segments(trace["controller"])[1:]):
        ax.axvline(pos[a], color="tab:orange", lw=1.2, ls="-", alpha=0.9,
                   label=("controller swap" if label and i == 0 else None))
        if label:
            ax.annotate(f" {name}", (pos[a], 1.0), xycoords=("data", "axes fraction"), ha="left", va="top",
                        fontsize=8, color="tab:orange", rotation=0)


def content_fmax(f: np.ndarray, amp: np.ndarray, passing: Mapping | None, share: float = 0.995) -> float:
    """The frequency axis's upper end: where `share` of the spectrum's energy (DC aside) lies
    below, with 20 % room, and no less than twice the span-passing frequency."""
    f, e = np.asarray(f, float), np.asarray(amp, float) ** 2
    floor = 2.0 * float((passing or {}).get("span_hz") or 0.0)
    if f.size < 3 or not np.isfinite(e[1:]).all() or e[1:].sum() <= 0:
        return max(floor, float(f[-1]) if f.size else 1.0)
    cum = np.cumsum(e[1:]) / e[1:].sum()
    f_hi = float(f[1:][min(np.searchsorted(cum, share), f.size - 2)])
    return float(min(f[-1], max(floor, 1.2 * f_hi)))
