"""What every run figure is drawn on and from: a matplotlib Figure on the Agg canvas (no
pyplot, no display, no global figure registry), written as PNG whole or not at all and then
released; min/max decimation that keeps every peak; a trace's columns as float arrays and
the rows of its evaluation window."""
from __future__ import annotations

import os
from pathlib import Path
from typing import Mapping

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

__all__ = ["figure", "save_png", "envelope", "column", "window_mask", "DPI", "MAX_POINTS"]

DPI = 110
MAX_POINTS = 20000


def figure(nrows: int = 1, ncols: int = 1, height: float = 4.5, **kw):
    """A Figure on the Agg canvas (no pyplot) and its grid of axes, every one with a grid."""
    fig = Figure(figsize=(10, height), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, squeeze=False, **kw)
    for ax in axes.flat:
        ax.grid(True, alpha=0.4)
    return fig, axes


def save_png(fig: Figure, path: Path, context: str = "") -> str:
    """Write `fig` to `path` as PNG (whole or not at all), release it; returns the path.
    `context` (scenario · speed · controllers) becomes the figure's top title."""
    if context:
        fig.suptitle(context, fontsize=10, color="0.25")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    fig.savefig(tmp, format="png")
    fig.clear()
    os.replace(tmp, path)
    return str(path)


def envelope(x: np.ndarray, y: np.ndarray, n_max: int = MAX_POINTS):
    """Min/max decimation for drawing: keeps every peak, at most ~n_max points."""
    n = x.size
    if n <= n_max:
        return x, y
    nb = n_max // 2
    size = n // nb
    m = nb * size
    yb = y[:m].reshape(nb, size)
    base = np.arange(nb) * size
    i_min, i_max = base + yb.argmin(1), base + yb.argmax(1)
    idx = np.sort(np.concatenate((i_min, i_max, np.arange(m, n)[-1:])))
    return x[idx], y[idx]


def column(trace, name):
    """The column `name` of a trace as floats, or None when the trace has no such column."""
    return np.asarray(trace[name], dtype=float) if name in trace else None


def window_mask(trace, analysis: Mapping) -> np.ndarray | None:
    """The rows inside the evaluation window (every finite time without one); None without t."""
    win = analysis.get("window") or {}
    x = column(trace, "x")
    t = column(trace, "t")
    if x is not None and win.get("x_start") is not None and not win.get("reduced"):
        eps = 1e-9 * (win.get("span_m") or 1.0)
        return (x >= win["x_start"] - eps) & (x <= win["x_end"] + eps)
    if t is not None:
        return np.isfinite(t)
    return None
