"""The figures of a grouped run (several pantographs on one catenary, issue #27): the same
figures as a single pantograph's (plots.py), with one row per pantograph, each drawn from
that pantograph's columns (analysis/pantographs.py's view) and its own summary block (its
evaluation window along its own x, its own controller's swaps), titled with its name.

contact_force.png: per pantograph its contact force, and its control force when one acted;
head.png: per pantograph its head (and frame) displacement; spectrum.png: per pantograph the
contact force's spectrum; band_rms.png: per pantograph its band RMS.
"""
from __future__ import annotations

from pathlib import Path
from typing import Mapping

from plant_server.analysis.pantographs import PantographView
from plant_server.results.plot_marks import run_context
from plant_server.results.plots import (band_panel, control_panel, control_series, displacement_panel, figure,
                                        force_panel, save_png, spectrum_panel)

__all__ = ["grouped_plots"]


def _pantographs(trace, analysis: Mapping) -> list[tuple[str, PantographView, Mapping]]:
    blocks = analysis.get("pantographs") or {}
    groups = list(blocks)
    return [(g, PantographView(trace, g, groups), blocks[g]) for g in groups]


def _contact_force(rows, path: Path, context: str) -> str | None:
    rows = [r for r in rows if "contact_force" in r[1] and "t" in r[1]]
    if not rows:
        return None
    panels = [(g, view, block, control_series(view)) for g, view, block in rows]
    n = sum(1 + bool(controls) for *_, controls in panels)
    fig, axes = figure(n, 1, height=3.4 * n + 0.8, sharex=True)
    i = 0
    for g, view, block, controls in panels:
        force_panel(axes[i, 0], view, block, xlabel=i == n - 1, prefix=f"{g}: ")
        i += 1
        if controls:
            control_panel(axes[i, 0], view, block, controls, prefix=f"{g}: ")
            if i != n - 1:
                axes[i, 0].set_xlabel("")
            i += 1
    return save_png(fig, path, context)


def _head(rows, path: Path, context: str) -> str | None:
    rows = [r for r in rows if "z_head" in r[1]]
    if not rows:
        return None
    fig, axes = figure(len(rows), 1, height=3.0 * len(rows) + 0.8, sharex=True)
    for ax, (g, view, block) in zip(axes[:, 0], rows):
        displacement_panel(ax, view, block, "z_head", "head displacement z_head", "m", prefix=f"{g}: ")
    axes[-1, 0].set_xlabel("position along the track x [m]" if "x" in rows[-1][1] else "time t [s]")
    return save_png(fig, path, context)


def _spectrum(rows, path: Path, context: str) -> str | None:
    rows = [r for r in rows if "contact_force" in r[1] and "t" in r[1] and (r[2].get("window") or {}).get("n", 0) >= 8]
    if not rows:
        return None
    fig, axes = figure(len(rows), 1, height=3.2 * len(rows) + 0.8)
    for ax, (g, view, block) in zip(axes[:, 0], rows):
        spectrum_panel(ax, view, block, "contact_force", "contact force", "N", prefix=f"{g}: ")
    axes[-1, 0].set_xlabel("frequency [Hz]")
    return save_png(fig, path, context)


def _bands(rows, path: Path, context: str) -> str | None:
    rows = [r for r in rows if any(b.get("rms") is not None and k != "total"
                                   for k, b in (r[2].get("bands") or {}).items())]
    if not rows:
        return None
    fig, axes = figure(len(rows), 1, height=4.2 * len(rows) + 0.6)
    for ax, (g, _, block) in zip(axes[:, 0], rows):
        band_panel(ax, block["bands"], prefix=f"{g}: ")
    return save_png(fig, path, context)


def grouped_plots(trace, analysis: Mapping, run_meta: Mapping | None, out_dir) -> list[str]:
    """Write the grouped run's PNGs into ``out_dir/plots`` (or ``out_dir`` itself when it is
    named ``plots``), as plots.make_plots does for one pantograph; returns the paths written."""
    out = Path(out_dir)
    if out.name != "plots":
        out = out / "plots"
    context = run_context(run_meta, trace)
    rows = _pantographs(trace, analysis)
    written = [_contact_force(rows, out / "contact_force.png", context),
               _spectrum(rows, out / "spectrum.png", context),
               _bands(rows, out / "band_rms.png", context),
               _head(rows, out / "head.png", context)]
    return [p for p in written if p]
