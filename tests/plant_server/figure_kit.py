"""Checks any matplotlib figure can be run through, for every figure pantocosim draws (run plots,
study figures, whatever comes next): `figure_problems(fig, window=...)` on a Figure, or
`checked_figures(...)` around code that saves figures (every Figure.savefig inside is checked
just before it writes, so figures built and cleared by the code under test are caught too).

What is checked, each problem a line naming the figure, the panel and the artist:
- every title, axis label, tick label, legend and annotation lies inside the figure (after a
  draw: each text's window extent against the figure's bounding box);
- no legend inside a panel covers a point of its curves (the peaks stay readable);
- in a panel (an axes with its twins), no two curves share a colour, and no labelled mark
  (a swap line, a passing frequency) has the colour of a curve or the style of another mark;
- where a panel's x axis is the position along the track (its own or a shared axis's label
  says "position"; `window=(x_lo, x_hi)` in metres) and runs over the evaluation window, its y-limits follow the data inside the window: they show the bulk of it (the
  middle 90 %, 5th to 95th percentile, of every curve) and are not stretched by what lies
  outside the window, nor by a few spikes of one curve (their span is at most `stretch` times
  the span of the curves' in-window bulk).

    with checked_figures(window=(130.0, 260.0)) as checked:
        build_report(out)
    assert checked.problems == [], "\\n".join(checked.problems)
"""
from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np
from matplotlib.colors import to_rgba
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.text import Text

SLACK_PX = 1.5  # rounding of extents to pixels


def figure_problems(fig: Figure, *, name: str = "figure", window: tuple[float, float] | None = None,
                    stretch: float = 3.0) -> list[str]:
    """What is wrong with `fig` (empty: nothing); see the module's docstring."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    problems = _texts_outside(fig, renderer, name)
    for panel in _panels(fig):
        where = f"{name}: panel {_panel_name(panel)!r}"
        problems += _shared_colours(panel, where)
        problems += _covering_legends(panel, renderer, where)
        if window is not None:
            problems += _ylim_problems(panel, window, stretch, where)
    return problems


@dataclass
class Checked:
    """What `checked_figures` saw: the files saved, every problem found, and per file its
    titles (suptitle and every panel's), each panel's legend labels and y-limits (by the
    panel's title), for tests of content."""
    saved: list[str] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)
    titles: dict[str, list[str]] = field(default_factory=dict)
    legends: dict[str, list[list[str]]] = field(default_factory=dict)
    ylims: dict[str, dict[str, tuple[float, float]]] = field(default_factory=dict)


@contextmanager
def checked_figures(*, window: tuple[float, float] | None = None, windows: dict | None = None,
                    stretch: float = 3.0):
    """Check every figure saved within; `windows` maps a file name (e.g. 'head.png') to its
    own window (None: no window check), `window` is the default."""
    checked = Checked()
    real = Figure.savefig

    def savefig(self, fname, *args, **kwargs):
        name = str(getattr(fname, "name", fname)).removesuffix(".tmp")
        short = name.rsplit("/", 1)[-1]
        win = (windows or {}).get(short, window)
        checked.problems += figure_problems(self, name=short, window=win, stretch=stretch)
        checked.saved.append(short)
        checked.titles[short] = [t.get_text() for t in self.texts if t.get_text()] + \
            [ax.get_title() for ax in self.axes if ax.get_title()]  # the figure's texts: its suptitle
        checked.legends[short] = [[t.get_text() for t in ax.get_legend().get_texts()] for ax in self.axes
                                  if ax.get_legend() is not None]
        checked.ylims[short] = {ax.get_title(): tuple(ax.get_ylim()) for ax in self.axes}
        return real(self, fname, *args, **kwargs)

    Figure.savefig = savefig
    try:
        yield checked
    finally:
        Figure.savefig = real


# --- texts ---------------------------------------------------------------------------------


def _texts_outside(fig, renderer, name) -> list[str]:
    box = fig.bbox
    out = []
    undrawn = _undrawn_tick_labels(fig)
    for t in fig.findobj(Text):
        if not t.get_visible() or not t.get_text().strip() or id(t) in undrawn:
            continue
        e = t.get_window_extent(renderer)
        if e.width == 0 and e.height == 0:
            continue
        if (e.x0 < box.x0 - SLACK_PX or e.x1 > box.x1 + SLACK_PX or e.y0 < box.y0 - SLACK_PX
                or e.y1 > box.y1 + SLACK_PX):
            out.append(f"{name}: text {t.get_text()[:60]!r} reaches outside the figure "
                       f"(x {e.x0:.0f}..{e.x1:.0f}, y {e.y0:.0f}..{e.y1:.0f} of {box.width:.0f}x{box.height:.0f} px)")
    return out


def _undrawn_tick_labels(fig) -> set[int]:
    """The tick labels matplotlib keeps but never draws: those of ticks outside the view (the
    locator gives a tick past each end) and spare tick objects with stale texts."""
    out = set()
    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis):
            lo, hi = sorted(axis.get_view_interval())
            eps = 1e-9 * max(abs(hi - lo), 1e-300)
            for ticks, locs in ((axis.majorTicks, axis.get_majorticklocs()),
                                (axis.minorTicks, axis.get_minorticklocs())):
                for i, tick in enumerate(ticks):
                    if i >= len(locs) or not lo - eps <= locs[i] <= hi + eps:
                        out.update((id(tick.label1), id(tick.label2)))
    return out


# --- panels and their series ---------------------------------------------------------------


def _panels(fig) -> list[list]:
    """Axes grouped by position: an axes and its twins are one panel."""
    groups: dict[tuple, list] = {}
    for ax in fig.axes:
        if not ax.get_visible():
            continue
        key = tuple(round(v, 4) for v in ax.get_position().bounds)
        groups.setdefault(key, []).append(ax)
    return list(groups.values())


def _panel_name(panel) -> str:
    return next((ax.get_title() for ax in panel if ax.get_title()), "") or \
        next((ax.get_ylabel() for ax in panel if ax.get_ylabel()), "untitled")


def _curves(panel) -> list[Line2D]:
    """The data series: lines of more than two points (an axhline/axvline is a mark)."""
    return [ln for ax in panel for ln in ax.get_lines()
            if ln.get_visible() and len(np.atleast_1d(ln.get_xdata())) > 2]


def _marks(panel) -> list[Line2D]:
    """Labelled straight lines (two points): swap lines, passing frequencies, means."""
    return [ln for ax in panel for ln in ax.get_lines() if ln.get_visible()
            and len(np.atleast_1d(ln.get_xdata())) <= 2 and not str(ln.get_label()).startswith("_")]


def _rgb(c) -> tuple:
    return tuple(round(v, 3) for v in to_rgba(c)[:3])


def _shared_colours(panel, where) -> list[str]:
    out = []
    seen: dict[tuple, str] = {}
    for ln in _curves(panel):
        c = _rgb(ln.get_color())
        if c in seen:
            out.append(f"{where}: curves {seen[c]!r} and {ln.get_label()!r} share the colour {c}")
        else:
            seen[c] = ln.get_label()
    styles: dict[tuple, str] = {}
    for m in _marks(panel):
        c = _rgb(m.get_color())
        if c in seen:
            out.append(f"{where}: the mark {m.get_label()!r} has the colour of the curve {seen[c]!r}")
        style = (c, m.get_linestyle())
        if style in styles:
            out.append(f"{where}: the marks {styles[style]!r} and {m.get_label()!r} share colour and line style")
        styles[style] = m.get_label()
    return out


def _covering_legends(panel, renderer, where) -> list[str]:
    out = []
    for ax in panel:
        legend = ax.get_legend()
        if legend is None or not legend.get_visible():
            continue
        box = legend.get_window_extent(renderer)
        for other in panel:
            clip = other.bbox
            for ln in _curves([other]):
                xy = other.transData.transform(np.column_stack([np.asarray(ln.get_xdata(), float),
                                                                np.asarray(ln.get_ydata(), float)]))
                xy = xy[np.isfinite(xy).all(1)]
                shown = (xy[:, 0] >= clip.x0) & (xy[:, 0] <= clip.x1) & (xy[:, 1] >= clip.y0) & (xy[:, 1] <= clip.y1)
                xy = xy[shown]
                inside = (xy[:, 0] > box.x0) & (xy[:, 0] < box.x1) & (xy[:, 1] > box.y0) & (xy[:, 1] < box.y1)
                if inside.any():
                    out.append(f"{where}: the legend covers {int(inside.sum())} point(s) of {ln.get_label()!r}")
    return out


# --- y-limits against the evaluation window ------------------------------------------------


def _ylim_problems(panel, window, stretch, where) -> list[str]:
    out = []
    for ax in panel:
        if not any("position" in sib.get_xlabel() for sib in ax.get_shared_x_axes().get_siblings(ax)):
            continue  # a spectrum, a speed axis: not the track
        x_lo, x_hi = sorted(ax.get_xlim())
        a, b = max(window[0], x_lo), min(window[1], x_hi)
        if b <= a:  # a view of another part of the track
            continue
        bulk = []
        for ln in ax.get_lines():
            if not ln.get_visible() or len(np.atleast_1d(ln.get_xdata())) <= 2:
                continue
            x = np.asarray(ln.get_xdata(), float)
            y = np.asarray(ln.get_ydata(), float)
            sel = (x >= a) & (x <= b) & np.isfinite(y)
            if sel.sum() >= 10:
                bulk.append((ln.get_label(), *np.percentile(y[sel], [5.0, 95.0])))
        if not bulk:
            continue
        y_lo, y_hi = sorted(ax.get_ylim())
        for label, p_lo, p_hi in bulk:
            if p_lo < y_lo or p_hi > y_hi:
                out.append(f"{where}: y-limits {y_lo:.4g}..{y_hi:.4g} hide the bulk of {label!r} in the "
                           f"evaluation window ({p_lo:.4g}..{p_hi:.4g})")
        lo = min(p for _, p, _ in bulk)
        hi = max(p for _, _, p in bulk)
        extent = max(hi - lo, 1e-12 * max(abs(lo), abs(hi), 1.0))
        if y_hi - y_lo > stretch * extent:
            out.append(f"{where}: y-limits {y_lo:.4g}..{y_hi:.4g} are stretched beyond the evaluation window's data "
                       f"({lo:.4g}..{hi:.4g}: a spike, or data outside the window, sets the axis)")
    return out
