"""Figures of a control study (plant-server study): per (model, catenary, speed, actuator
class) the contact-force spectra and the control force of every controller against its
passive reference, and per (model, catenary) the std reduction against speed.

Built like results/plots.py: matplotlib Figure + Agg canvas, no pyplot, nothing shown.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from plant_server.analysis.contact import lowpass
from plant_server.analysis.pantographs import PantographView
from plant_server.analysis.spectra import spectrum
from plant_server.results.plot_marks import fit_y, legend_beside, robust_range
from plant_server.results.plots import envelope, figure, save_png
from plant_server.studies.cases import slug
from plant_server.studies.flags import FLAG_HF, FLAG_MEAN, flagged
from plant_server.studies.pantographs import groups_of, pantograph_row

__all__ = ["study_figures", "plot_group", "plot_reductions", "controller_colors"]

IDEAL = ("none", "head", "frame")
FMAX = 20.0


def _actuator_class(actuator: str) -> str:
    return "ideal" if actuator in IDEAL else str(actuator)


def _load(row: Mapping):
    from plant_server.results.trace import read_trace, trace_names
    d = Path(row["results"])
    summary = json.loads((d / "summary.json").read_text())
    wanted = ("x", "contact_force", "control_force")  # a grouped run's G.x, G.contact_force too
    names = [n for n in trace_names(d / "trace.csv") if n in wanted or n.partition(".")[2] in wanted]
    trace = read_trace(d / "trace.csv", columns=tuple(names))
    return trace, summary


def _window(trace, summary):
    from plant_server.studies.runner import window_mask
    return window_mask(trace, summary)


def _who(row: Mapping) -> str:
    """The controller as the study names it: its name, and the case's `name` when it has one
    (two designs of one controller in one study are two lines, two colours)."""
    return f"{row['variant']} {row['controller']}" if row.get("variant") else row["controller"]


def _label(row: Mapping) -> str:
    return f"{_who(row)} ({row['actuator']})"


def controller_colors(rows: Sequence[Mapping], baseline: str = "passive") -> dict[str, str]:
    """One colour per controller (and case name), the same in every figure of a study."""
    who = sorted({_who(r) for r in rows if r["controller"] != baseline})
    if len(who) <= 10:
        return {c: f"C{i}" for i, c in enumerate(who)}
    from matplotlib import colormaps  # a weight sweep has more designs than the 10 default colours
    cmap = colormaps["tab20"]
    return {c: cmap(i % 20) for i, c in enumerate(who)}


def plot_group(runs: Sequence[tuple[Mapping, object, Mapping]], path: Path, title: str,
               colors: Mapping[str, str] | None = None, baseline: str = "passive") -> str:
    """runs = [(row, trace, summary)], the reference (the baseline controller) first. Runs of
    several pantographs: the three panels for each pantograph, one under the other."""
    groups = list((runs[0][2].get("pantographs") or {}) if runs else ())
    if not groups:
        fig, axes = figure(3, 1, height=10.5)
        _group_panels(axes[:, 0], runs, title, colors, baseline)
        return save_png(fig, Path(path))
    fig, axes = figure(3 * len(groups), 1, height=10.0 * len(groups))
    for i, g in enumerate(groups):
        mine = [(row, PantographView(trace, g, groups), summary["pantographs"][g])
                for row, trace, summary in runs if g in (summary.get("pantographs") or {})]
        _group_panels(axes[3 * i:3 * i + 3, 0], mine, f"pantograph {g}", colors, baseline)
    return save_png(fig, Path(path), context=title)  # the case on top, each pantograph's panels named


def _group_panels(axes, runs, title: str, colors, baseline: str) -> None:
    """The spectra, the contact force and the control force of `runs` on three axes."""
    ax_s, ax_f, ax_u = axes
    span = None
    x_lo = x_hi = None
    bulk_f, bulk_u = [], []  # what sets each panel's y-limits: every controller's bulk, not one's spikes
    for i, (row, trace, summary) in enumerate(runs):
        ref = row["controller"] == baseline
        c = (colors or {}).get(_who(row), f"C{i % 10}")
        # The reference behind the others, thin: it must not hide the controllers compared with it.
        style = dict(color="k", lw=1.0, ls="--", zorder=1) if ref else dict(color=c, lw=1.1, zorder=2 + i)
        t = np.asarray(trace["t"], float)
        mask = _window(trace, summary)
        f_c = np.asarray(trace["contact_force"], float)
        lab = _label(row)
        std = (summary.get("contact_force") or {}).get("std")
        if mask.sum() >= 8:
            f, amp = spectrum(t, f_c, mask)
            sel = f <= FMAX
            ax_s.plot(f[sel], amp[sel], label=f"{lab}, std {std:.1f} N" if std is not None else lab, **style)
        win = summary.get("window") or {}
        if span is None:
            span = win.get("span_m")
            passing = summary.get("passing") or {}
            for n, fn in enumerate(passing.get("harmonics_hz") or []):
                ax_s.axvline(fn, color="tab:red", ls="--", lw=0.7, alpha=0.6,
                             label="span passing n·v/L" if n == 0 else None)
            if passing.get("dropper_hz"):
                ax_s.axvline(passing["dropper_hz"], color="tab:purple", ls="-.", lw=0.8, label="dropper passing")
            if win.get("x_start") is not None and span:
                x_lo = win["x_start"]
                x_hi = min(x_lo + 2 * span, win.get("x_end") or x_lo + 2 * span)
        x = np.asarray(trace["x"], float)
        sel = (x >= x_lo) & (x <= x_hi) if x_lo is not None else mask
        if sel.any():
            try:
                f_filt = lowpass(t, f_c, 20.0)
            except ValueError:
                f_filt = f_c
            ax_f.plot(*envelope(x[sel], f_filt[sel]), label=lab, **style)
            bulk_f.append(robust_range(f_filt[sel], spiky=np.inf))
            if "control_force" in trace:
                u = np.asarray(trace["control_force"], float)[sel]
                ax_u.plot(*envelope(x[sel], u), label=lab, **style)
                if np.any(u != 0):
                    bulk_u.append(robust_range(u))
    ax_s.set_xlim(0, FMAX)
    ax_s.set_xlabel("frequency [Hz]")
    ax_s.set_ylabel("amplitude [N]")
    ax_s.set_title(f"{title}: contact-force amplitude spectra (evaluation window)")
    ax_f.set_ylabel("contact force [N]")
    fit_y(ax_f, bulk_f)
    ax_f.set_title("contact force (20 Hz low-pass), the first (up to two) spans of the window")
    ax_u.set_ylabel("control force [N]")
    ax_u.set_xlabel("position x [m]")
    classes = {_actuator_class(row["actuator"]) for row, _, _ in runs if row["controller"] != baseline}
    what = "air spring: delivered force deviation" if classes == {"air-spring"} else \
        "ideal actuator: the force applied" if classes == {"ideal"} else "the force applied or delivered"
    clipped = fit_y(ax_u, bulk_u)  # a controller's few spikes (pid-ideal's) would flatten the others
    ax_u.set_title(f"control force on the pantograph ({what})" +
                   ("\ny axis fitted to the bulk of every controller's force: a few spikes reach beyond it"
                    if clipped else ""))
    for ax in (ax_s, ax_f, ax_u):
        legend_beside(ax, fontsize=7)


def plot_reductions(rows: Sequence[Mapping], path: Path, title: str, baseline: str = "passive") -> str | None:
    """Against speed, a line per (controller, actuator), a column per actuator class (ideal |
    air-spring): top, the std reduction [%] (solid: 20 Hz low-pass, dashed: unfiltered; a red
    ring where the result is flagged HF: it may come from content above the filter; a black
    square where it is flagged MEAN: its mean contact force is not passive's); bottom,
    the head's peak-to-peak reduction [%]."""
    classes = [c for c in ("ideal", "air-spring")  # a panel only where a controller other than the baseline ran
               if any(_actuator_class(r["actuator"]) == c and r["controller"] != baseline for r in rows)]
    if not classes:
        return None
    fig, axes = figure(2, len(classes), height=8.0)
    color = controller_colors(rows, baseline)
    for j, cls in enumerate(classes):
        ax, ax_h = axes[0, j], axes[1, j]
        lines: dict[str, list[Mapping]] = {}
        for r in rows:
            if _actuator_class(r["actuator"]) != cls or r["controller"] == baseline:
                continue
            if r.get("status") == "ok" and r.get("std_reduction_pct") is not None:
                lines.setdefault(_label(r), []).append(r)
        for lab, rs in sorted(lines.items()):
            rs = sorted(rs, key=lambda r: float(r["speed"]))
            c = color[_who(rs[0])]
            v = [float(r["speed"]) for r in rs]
            get = (lambda key: [float("nan") if r.get(key) is None else float(r[key]) for r in rs])  # noqa: E731
            ax.plot(v, get("std_reduction_pct"), "o-", color=c, label=lab)
            ax.plot(v, get("std_unfiltered_reduction_pct"), "--", color=c, lw=0.9)
            for flag, marker, edge in ((FLAG_HF, "o", "red"), (FLAG_MEAN, "s", "black")):
                marked = [r for r in rs if flagged(r, flag)]
                if marked:
                    ax.plot([float(r["speed"]) for r in marked], [float(r["std_reduction_pct"]) for r in marked],
                            marker, mfc="none", mec=edge, ms=11 if flag == FLAG_HF else 14, mew=1.5)
            ax_h.plot(v, get("head_pp_reduction_pct"), "o-", color=c, label=lab)
        kind = "ideal actuators" if cls == "ideal" else cls
        for a, what in ((ax, "contact-force std reduction vs passive [%]"), (ax_h, "head pp reduction vs passive [%]")):
            a.axhline(0.0, color="k", lw=0.8)
            a.set_xlabel("speed [km/h]")
            a.set_ylabel(what)
        ax.set_title(f"{kind}: contact-force std reduction\n(solid: 20 Hz low-pass, dashed: unfiltered, "
                     "red ring: flagged HF, black square: flagged MEAN)", fontsize=8)
        ax_h.set_title(f"{kind}: head peak-to-peak reduction", fontsize=8)
        if lines:
            legend_beside(ax, fontsize=7, ncol=2 if len(lines) > 8 else 1)
    return save_png(fig, Path(path), context=f"{title}: reductions against passive")


def study_figures(rows: Sequence[Mapping], out: Path, baseline: str = "passive") -> list[tuple[str, str]]:
    """Write the figures of a study into `out`; [(caption, path)]."""
    out = Path(out)
    from plant_server.studies.fronts import plot_fronts
    fronts = plot_fronts(rows, out)
    rows = [r for r in rows if not r.get("sweep")]  # a sweep's points are on its front, not in these
    by_name = {r["scenario"]: r for r in rows}
    ok = [r for r in rows if r.get("status") == "ok" and r.get("results")]
    cache: dict[str, tuple] = {}

    def load(r):
        if r["scenario"] not in cache:
            cache[r["scenario"]] = _load(r)
        return cache[r["scenario"]]

    figures: list[tuple[str, str]] = list(fronts)
    colors = controller_colors(rows, baseline)
    groups: dict[tuple, list[Mapping]] = {}
    for r in ok:
        key = (r["model"], r["catenary"], r["speed"], _actuator_class(r["actuator"]), r.get("layout") or "")
        groups.setdefault(key, []).append(r)
    by_model: dict[tuple, list[Mapping]] = {}
    for r in rows:
        by_model.setdefault((r["model"], r["catenary"]), []).append(r)
    for (model, cat), rs in sorted(by_model.items()):
        single = [r for r in rs if not r.get("groups")]
        p = plot_reductions(single, out / f"reduction_{slug(model)}_{slug(cat)}.png", f"{model}, {cat}", baseline)
        if p:
            figures.append((f"Contact-force std reduction against passive, {model} on {cat}", p))
        for g in groups_of(rs):  # several pantographs: each one's reductions (against its passive self)
            own = [pantograph_row(r, g) for r in rs if g in (r.get("groups") or ())]
            p = plot_reductions(own, out / f"reduction_{slug(model)}_{slug(cat)}_{slug(g)}.png",
                                f"{model}, {cat}, pantograph {g}", baseline)
            if p:
                figures.append((f"Contact-force std reduction against passive, {model} on {cat}, pantograph {g}", p))
    for (model, cat, speed, cls, layout), rs in sorted(groups.items(), key=lambda kv: tuple(map(str, kv[0]))):
        active = [r for r in rs if r["controller"] != baseline]
        if not active:
            continue
        refs = []
        for r in rs:
            ref = by_name.get(r.get("reference") or "")
            if ref is not None and ref.get("status") == "ok" and ref not in refs:
                refs.append(ref)
        members = refs[:1] + active
        runs = []
        for r in members:
            try:
                runs.append((r, *load(r)))
            except (OSError, ValueError):
                continue
        if len(runs) < 1:
            continue
        speed_txt = f"{speed:g}" if isinstance(speed, (int, float)) else str(speed)
        name = f"group_{slug(model)}_{slug(cat)}_{cls}_{speed_txt}" + (f"_{slug(layout)}" if layout else "") + ".png"
        title = f"{model}, {cat}, {speed_txt} km/h, {'ideal actuators' if cls == 'ideal' else cls}" + \
            (f", pantographs {layout}" if layout else "")
        figures.append((f"{title}: spectra, contact force and control force against passive",
                        plot_group(runs, out / name, title, colors, baseline)))
    return figures
