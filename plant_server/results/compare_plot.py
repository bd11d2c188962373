"""One figure comparing several runs: their contact-force spectra overlaid, each over its own
evaluation window, and bars of the filtered force's std, max and min (results/plots.py draws a single run)."""
from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from plant_server.analysis.spectra import spectrum
from plant_server.results.figure_base import column, figure, save_png, window_mask
from plant_server.results.plot_marks import legend_beside

__all__ = ["compare_runs"]


def compare_runs(runs: Sequence[tuple[str, Any, Mapping]], out_png) -> str:
    """One figure comparing runs [(label, trace, analysis), ...]: contact-force
    spectra overlaid (each over its own evaluation window) and bars of std/max/min."""
    if not runs:
        raise ValueError("compare_runs needs at least one run")
    fig, axes = figure(2, 1, height=8)
    ax = axes[0, 0]
    colors = [f"C{i % 10}" for i in range(len(runs))]
    fmax = 25.0
    for (label, trace, analysis), c in zip(runs, colors):
        t, mask = column(trace, "t"), window_mask(trace, analysis)
        if t is None or mask is None or "contact_force" not in trace or mask.sum() < 8:
            continue
        f, amp = spectrum(t, column(trace, "contact_force"), mask)
        sel = f <= fmax
        ax.plot(f[sel], amp[sel], color=c, lw=1.0, label=label)
        passing = analysis.get("passing") or {}
        if passing.get("span_hz"):
            ax.axvline(passing["span_hz"], color=c, ls="--", lw=0.8, alpha=0.7)
        if passing.get("dropper_hz"):
            ax.axvline(passing["dropper_hz"], color=c, ls="-.", lw=0.8, alpha=0.7)
    ax.set_xlim(0, fmax)
    ax.set_xlabel("frequency [Hz]  (dashed: span passing v/L, dash-dot: dropper passing)")
    ax.set_ylabel("amplitude [N]")
    ax.set_title("Contact force amplitude spectra")
    if ax.lines:
        legend_beside(ax)
    ax2 = axes[1, 0]
    keys = ("std", "max", "min")
    width = 0.8 / len(runs)
    xs = np.arange(len(keys))
    for i, ((label, _, analysis), c) in enumerate(zip(runs, colors)):
        cf = analysis.get("contact_force") or {}
        vals = [cf.get(k) if cf.get(k) is not None else np.nan for k in keys]
        bars = ax2.bar(xs + (i - (len(runs) - 1) / 2) * width, vals, width, color=c, label=label)
        for b, val in zip(bars, vals):
            if np.isfinite(val):
                ax2.annotate(f"{val:.1f}", (b.get_x() + b.get_width() / 2, val),
                             ha="center", va="bottom", fontsize=7)
    ax2.set_xticks(xs, ["std", "max", "min"])
    ax2.set_ylabel("contact force [N]")
    ax2.set_title("Contact force statistics (filtered, evaluation window)")
    legend_beside(ax2)
    return save_png(fig, Path(out_png))
