"""What every run figure shares beyond the drawing itself: the line that says which run it is
(scenario, speed, controllers), the swap marks, the spectrum's fitted frequency range, legends
beside the data (never over a peak) and y-limits fitted to the evaluation window (a transient
outside it, or a few spikes, never flattens what is evaluated).

The rules every figure keeps are tests: tests/plant_server/figure_kit.py checks texts inside
the figure, one colour per series, legends off the data and y-limits against the window."""
from __future__ import annotations

from typing import Mapping

import numpy as np

from plant_server.analysis.pantographs import group_controllers, pantograph_names
from plant_server.analysis.segments import controller_segments

__all__ = ["run_context", "mark_swaps", "content_fmax", "SWAP_COLOR", "legend_beside", "fit_y", "robust_range"]

# The swap marks' colour: no series of any run figure is drawn in it (C0-C3 and grey are).
SWAP_COLOR = "tab:brown"


def _speed_text(meta: Mapping) -> str:
    scenario_plant = (meta.get("scenario") or {}).get("plant") or {}
    if scenario_plant.get("speed_profile"):
        return "speed profile"
    v = (meta.get("plant") or {}).get("speed_kmh") or scenario_plant.get("speed")
    return f"{float(v):g} km/h" if isinstance(v, (int, float)) else ""


def run_context(meta: Mapping | None, trace) -> str:
    """"scenario · 250 km/h · passive → pd": the run a figure belongs to ("… · lead pd · trail
    passive → lqr" for several pantographs)."""
    meta = meta or {}
    parts = [meta.get("scenario_name") or "", _speed_text(meta)]
    groups = pantograph_names(trace)
    if "controller" in trace and groups:  # several pantographs: "lead pd · trail passive → lqr"
        for g in groups:
            names = [name for name, _, _ in controller_segments(group_controllers(trace["controller"], g))]
            parts.append(f"{g} " + " → ".join(n or "-" for n in names))
    elif "controller" in trace:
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
        ax.axvline(pos[a], color=SWAP_COLOR, lw=1.2, ls="-", alpha=0.9,
                   label=("controller swap" if label and i == 0 else None))
        if label:
            ax.annotate(f" {name}", (pos[a], 1.0), xycoords=("data", "axes fraction"), ha="left", va="top",
                        fontsize=8, color=SWAP_COLOR, rotation=0)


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


def legend_beside(ax, fontsize: float = 8, **kw) -> None:
    """The legend to the right of the axes (the layout makes room): it never covers a peak."""
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, fontsize=fontsize, **kw)


def robust_range(values, spiky: float = 3.0, room: float = 0.25) -> tuple[float, float] | None:
    """(lo, hi) to show of a series: its whole range, unless a few spikes make that more than
    `spiky` times the range of its middle 90 % (5th to 95th percentile); then that middle range
    widened by `room` on each side (the spikes reach past it, the bulk is readable)."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return None
    lo, hi = float(v.min()), float(v.max())
    p5, p95 = (float(q) for q in np.percentile(v, [5.0, 95.0]))
    if p95 > p5 and hi - lo > spiky * (p95 - p5):
        pad = room * (p95 - p5)
        return max(lo, p5 - pad), min(hi, p95 + pad)
    return lo, hi


def fit_y(ax, ranges, extra=(), margin: float = 0.08) -> bool:
    """Set the y-limits to hold every (lo, hi) of `ranges` (the data that matters: inside the
    evaluation window, or its bulk) and the values `extra` (mean lines), with a margin; True
    when something drawn reaches past them (the caller says so in the title)."""
    ranges = [r for r in ranges if r is not None]
    if not ranges:
        return False
    lo = min([r[0] for r in ranges] + [float(e) for e in extra])
    hi = max([r[1] for r in ranges] + [float(e) for e in extra])
    pad = margin * (hi - lo) if hi > lo else max(abs(hi), 1.0) * 0.05
    ax.set_ylim(lo - pad, hi + pad)
    drawn = [np.asarray(ln.get_ydata(), float) for ln in ax.get_lines() if len(ln.get_ydata()) > 2]  # curves, not marks
    drawn = [y[np.isfinite(y)] for y in drawn]
    return any(y.size and (y.min() < lo - pad or y.max() > hi + pad) for y in drawn)
