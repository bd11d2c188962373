"""PNG figures of a run (matplotlib, no display needed).

Figures are built with :class:`matplotlib.figure.Figure` and the Agg canvas
directly (results/figure_base.py) - pyplot (and so any GUI backend or global
figure registry) is never touched, nothing is shown, and every figure is
released after saving.

:func:`make_plots` writes ``plots/contact_force.png``, ``spectrum.png``,
``band_rms.png``, ``head.png`` and, for a speed-profile run, ``periods.png``;
figures whose inputs are missing are left out. :func:`compare_runs`
(results/compare_plot.py) overlays several runs.
"""
from __future__ import annotations

from pathlib import Path
from typing import Mapping

import numpy as np

from plant_server.analysis.contact import lowpass
from plant_server.analysis.spectra import spectrum
# the canvas and the comparison live beside: importable from here as they always were
from plant_server.results.compare_plot import compare_runs
from plant_server.results.figure_base import DPI, MAX_POINTS, column, envelope, figure, save_png, window_mask
from plant_server.results.plot_marks import content_fmax, fit_y, legend_beside, mark_swaps, robust_range, run_context

__all__ = ["make_plots", "compare_runs", "plot_contact_force", "plot_spectrum",
           "plot_band_rms", "plot_head", "plot_periods", "figure", "save_png", "envelope", "force_panel",
           "control_panel", "displacement_panel", "spectrum_panel", "band_panel", "control_series",
           "column", "window_mask", "DPI", "MAX_POINTS"]

def _mark_passing(ax, passing: Mapping | None, label: bool = True):
    if not passing:
        return
    for i, fn in enumerate(passing.get("harmonics_hz") or []):
        ax.axvline(fn, color="tab:red", ls="--", lw=0.8, alpha=0.7,
                   label=("span passing n·v/L" if label and i == 0 else None))
    if passing.get("dropper_hz"):
        ax.axvline(passing["dropper_hz"], color="tab:purple", ls="-.", lw=1.0,
                   label=("dropper passing" if label else None))


def control_series(trace) -> list[tuple[str, np.ndarray, dict]]:
    """The control force as applied (control_force) and as requested (u_ columns), when any is not 0."""
    out = []
    if "control_force" in trace:
        out.append(("applied control_force", column(trace, "control_force"), dict(color="tab:blue", lw=0.9)))
    for name in [n for n in getattr(trace, "names", trace) if str(n).startswith("u_")]:
        out.append((f"requested {name}", column(trace, name), dict(color="tab:red", lw=0.7, ls="--")))
    return out if any(np.any(v != 0) for _, v, _ in out) else []


def plot_contact_force(trace, analysis: Mapping, path: Path, context: str = "") -> str | None:
    t, f = column(trace, "t"), column(trace, "contact_force")
    if f is None or t is None:
        return None
    controls = control_series(trace)
    fig, axes = figure(2 if controls else 1, 1, height=8 if controls else 5, sharex=True)
    force_panel(axes[0, 0], trace, analysis, xlabel=not controls)
    if controls:
        control_panel(axes[1, 0], trace, analysis, controls)
    return save_png(fig, path, context)


def _position(trace):
    x, t = column(trace, "x"), column(trace, "t")
    return (x, "position along the track x [m]") if x is not None else (t, "time t [s]")


def control_panel(axc, trace, analysis: Mapping, controls, prefix: str = "") -> None:
    """The control force applied and requested (`controls`: _control_series) on `axc`."""
    pos, xlabel = _position(trace)
    inside = window_mask(trace, analysis)
    for label, v, style in controls:
        axc.plot(*envelope(pos, v), label=label, **style)
    mark_swaps(axc, pos, trace, label=False)
    clipped = fit_y(axc, [robust_range(v[inside] if inside is not None and inside.shape == v.shape else v)
                          for _, v, _ in controls])  # a controller's few spikes do not flatten the rest
    axc.set_title(prefix + "Control force" + (_FITTED if clipped else ""))
    axc.set_ylabel("force [N]")
    axc.set_xlabel(xlabel)
    legend_beside(axc)


def force_panel(ax, trace, analysis: Mapping, *, xlabel: bool = True, prefix: str = "") -> None:
    """The contact force, filtered and not, with the window, mean and mean ± 3σ, on `ax`."""
    x, t, f = column(trace, "x"), column(trace, "t"), column(trace, "contact_force")
    pos, pos_label = _position(trace)
    cf = analysis.get("contact_force") or {}
    inside = window_mask(trace, analysis)
    ax.plot(*envelope(pos, f), color="0.65", lw=0.6, label="unfiltered")
    shown = [_extent(f, inside)]
    fhz = cf.get("filter_hz")
    if fhz:
        try:
            filtered = lowpass(t, f, fhz)
            ax.plot(*envelope(pos, filtered), color="tab:blue", lw=1.0, label=f"{fhz:g} Hz low-pass")
            shown.append(_extent(filtered, inside))
        except ValueError:
            pass
    win = analysis.get("window") or {}
    if x is not None and win.get("x_start") is not None:
        ax.axvspan(win["x_start"], win["x_end"], color="tab:green", alpha=0.08,
                   label="evaluation window" + (" (whole run)" if win.get("reduced") else ""))
        lo, hi = win["x_start"], win["x_end"]
    else:
        lo, hi = float(np.nanmin(pos)), float(np.nanmax(pos))
    if cf.get("mean") is not None:
        ax.hlines(cf["mean"], lo, hi, color="k", lw=1.2, label=f"mean {cf['mean']:.1f} N")
        ax.hlines([cf["stat_max"], cf["stat_min"]], lo, hi, color="k", ls="--", lw=1.0,
                  label=f"mean ± 3σ (σ = {cf['std']:.1f} N)")
    ax.axhline(0.0, color="tab:red", lw=0.8, alpha=0.6)
    mark_swaps(ax, pos, trace)
    loss = cf.get("loss_pct")
    means = [cf[k] for k in ("stat_max", "stat_min") if cf.get(k) is not None]
    clipped = fit_y(ax, shown, extra=means)
    ax.set_title(prefix + "Contact force" + (f" - contact loss {loss:.2f} %" if loss is not None else "")
                 + (_FITTED if clipped else ""))
    if xlabel:
        ax.set_xlabel(pos_label)
    ax.set_ylabel("contact force [N]")
    legend_beside(ax)


_FITTED = "\n(y axis fitted to the evaluation window: the run reaches beyond it)"


def _extent(v: np.ndarray, inside: np.ndarray | None) -> tuple[float, float] | None:
    """min and max of `v` over the evaluation window (the whole run without one)."""
    v = np.asarray(v, float)
    if inside is not None and inside.shape == v.shape and inside.any():
        v = v[inside]
    v = v[np.isfinite(v)]
    return (float(v.min()), float(v.max())) if v.size else None


def plot_spectrum(trace, analysis: Mapping, path: Path, context: str = "") -> str | None:
    t = column(trace, "t")
    mask = window_mask(trace, analysis)
    sigs = [(n, lab, u) for n, lab, u in (("contact_force", "contact force", "N"),
                                          ("z_head", "head displacement", "m"))
            if n in trace]
    if t is None or mask is None or not sigs or mask.sum() < 8:
        return None
    fig, axes = figure(len(sigs), 1, height=3.2 * len(sigs) + 0.8)
    for ax, (name, label, unit) in zip(axes[:, 0], sigs):
        spectrum_panel(ax, trace, analysis, name, label, unit)
    axes[-1, 0].set_xlabel("frequency [Hz]")
    return save_png(fig, path, context)


def spectrum_panel(ax, trace, analysis: Mapping, name: str, label: str, unit: str, prefix: str = "") -> None:
    """The amplitude spectrum of one column over the evaluation window, the passing frequencies."""
    f, amp = spectrum(column(trace, "t"), column(trace, name), window_mask(trace, analysis))
    passing = analysis.get("passing")
    fmax = content_fmax(f, amp, passing)  # each signal's axis ends where its content does
    sel = f <= fmax
    ax.plot(f[sel], amp[sel], color="tab:blue", lw=1.0, label=label)
    _mark_passing(ax, passing)
    ax.set_xlim(0, fmax)
    ax.set_ylabel(f"amplitude [{unit}]")
    ax.set_title(f"{prefix}Amplitude spectrum of the {label} (evaluation window, Hann; axis fitted to the content)")
    legend_beside(ax)


def _band_label(name: str, b: Mapping) -> str:
    """What a band is: 'span passing 2×', 'dropper passing', with its centre and edges."""
    if name.startswith("span_"):
        what = f"span passing {name[5:]}× v/L"
    elif name == "dropper":
        what = "dropper passing"
    else:
        what = name
    centre = f" {b['f_hz']:.2f} Hz" if b.get("f_hz") else ""
    return f"{what}{centre}\n[{b['lo_hz']:.2f}, {b['hi_hz']:.2f}] Hz"


def _overlapping(items) -> bool:
    edges = sorted((b["lo_hz"], b["hi_hz"]) for _, b in items)
    return any(lo < prev_hi for (_, prev_hi), (lo, _) in zip(edges, edges[1:]))


def plot_band_rms(analysis: Mapping, path: Path, context: str = "") -> str | None:
    """The RMS in each band around a passing frequency as bars; the total (the whole filtered
    band) as a line: the bands are windows onto the spectrum, not a split of the total."""
    bands = analysis.get("bands") or {}
    if not any(b.get("rms") is not None and k != "total" for k, b in bands.items()):
        return None
    fig, axes = figure(height=4.5)
    band_panel(axes[0, 0], bands)
    return save_png(fig, path, context)


def band_panel(ax, bands: Mapping, prefix: str = "") -> bool:
    """The band RMS bars and the total on `ax`; False when there is no band to draw."""
    items = [(k, b) for k, b in bands.items() if b.get("rms") is not None and k != "total"]
    total = (bands.get("total") or {}).get("rms")
    if not items:
        return False
    vals = [b["rms"] for _, b in items]
    colors = ["tab:red" if k.startswith("span") else "tab:purple" for k, _ in items]
    ax.bar(range(len(vals)), vals, color=colors)
    ax.set_xticks(range(len(vals)), [_band_label(k, b) for k, b in items], fontsize=7)
    for i, v in enumerate(vals):
        ax.annotate(f"{v:.2f}", (i, v), ha="center", va="bottom", fontsize=8)
    if total is not None:
        tb = bands["total"]
        ax.axhline(total, color="0.4", ls="--", lw=1.0,
                   label=f"total RMS {tb['lo_hz']:.2g}–{tb['hi_hz']:.3g} Hz: {total:.2f} N (not the sum of the bars)")
        ax.set_ylim(0, 1.3 * max(vals + [total]))  # room above the bars and the total for the legend
        ax.legend(loc="upper right", fontsize=8)
    ax.set_xlabel("band around each passing frequency")
    ax.set_ylabel("RMS of the contact force [N]")
    kinds = ["the span-passing harmonics" if any(k.startswith("span_") for k, _ in items) else "",
             "the dropper passing" if any(k == "dropper" for k, _ in items) else ""]
    title = prefix + "Contact force RMS in bands around " + " and ".join(k for k in kinds if k)
    if _overlapping(items):  # a second line: one line of both would not fit the figure
        title += "\nthe bands overlap (short window): a bar counts content its neighbour counts too"
    ax.set_title(title, fontsize=10)
    return True


def plot_head(trace, analysis: Mapping, path: Path, context: str = "") -> str | None:
    x, t = column(trace, "x"), column(trace, "t")
    pos, xlabel = (x, "position along the track x [m]") if x is not None else (t, "time t [s]")
    rows = [(n, lab, u) for n, lab, u in (("z_head", "head displacement z_head", "m"),
                                          ("roll", "head roll angle", "rad")) if n in trace]
    if pos is None or not rows:
        return None
    span = (analysis.get("window") or {}).get("span_m")
    pp_rows = [(n, lab, u) for n, lab, u in rows
               if (analysis.get("head" if n == "z_head" else "roll") or {}).get("pp_per_span")]
    show_pp = bool(span and x is not None and pp_rows)
    nrows = len(rows) + (1 if show_pp else 0)
    fig, axes = figure(nrows, 1, height=3.0 * nrows + 0.8, sharex=True)
    if show_pp:
        ax = axes[-1, 0]
        twin = None
        for j, (name, label, unit) in enumerate(pp_rows):
            block = analysis.get("head" if name == "z_head" else "roll")
            starts = np.asarray(block["span_index"], float) * span
            pp = np.asarray([np.nan if p is None else p for p in block["pp_per_span"]], float)
            target = ax if j == 0 else (twin := ax.twinx())
            target.step(np.append(starts, starts[-1] + span), np.append(pp, pp[-1]), where="post",
                        color=f"C{j}", lw=1.2, label=f"{label} [{unit}]")
            target.set_ylabel(f"peak-to-peak [{unit}]", color=f"C{j}")
        win = analysis.get("window") or {}
        if win.get("x_start") is not None and not win.get("reduced"):
            ax.axvspan(win["x_start"], win["x_end"], color="tab:green", alpha=0.08,
                       label="evaluation window")
        ax.set_title("Peak-to-peak per span")
        handles = ax.get_legend_handles_labels()
        if twin is not None:
            h2 = twin.get_legend_handles_labels()
            handles = (handles[0] + h2[0], handles[1] + h2[1])
        if handles[0]:
            ax.legend(*handles, loc="upper left", bbox_to_anchor=(1.01 if twin is None else 1.08, 1.0),
                      borderaxespad=0.0, fontsize=8)
    for ax, (name, label, unit) in zip(axes[:, 0], rows):
        displacement_panel(ax, trace, analysis, name, label, unit)
    axes[-1, 0].set_xlabel(xlabel)
    return save_png(fig, path, context)


def displacement_panel(ax, trace, analysis: Mapping, name: str, label: str, unit: str, prefix: str = "") -> None:
    """One displacement (z_head with z_frame, or roll) along the track, its window and supports."""
    x = column(trace, "x")
    pos, _ = _position(trace)
    span = (analysis.get("window") or {}).get("span_m")
    inside = window_mask(trace, analysis)
    ax.plot(*envelope(pos, column(trace, name)), color="tab:blue", lw=0.9, label=label)
    shown = [_extent(column(trace, name), inside)]
    if name == "z_head" and "z_frame" in trace:
        ax.plot(*envelope(pos, column(trace, "z_frame")), color="tab:orange", lw=0.9,
                label="frame displacement z_frame")
        shown.append(_extent(column(trace, "z_frame"), inside))
    block = analysis.get("head" if name == "z_head" else "roll") or {}
    title = prefix + label.capitalize()
    if block.get("pp_max") is not None:
        title += f" - max peak-to-peak per span {block['pp_max']:.4g} {unit}"
    if fit_y(ax, shown):
        title += _FITTED
    win = analysis.get("window") or {}
    if x is not None and win.get("x_start") is not None and not win.get("reduced"):
        ax.axvspan(win["x_start"], win["x_end"], color="tab:green", alpha=0.08, label="evaluation window")
    supports = block.get("span_index") or []
    if span and x is not None and 0 < len(supports) <= 80:   # supports, when readable
        ax.vlines(np.asarray(supports) * span, 0, 1, transform=ax.get_xaxis_transform(),
                  color="0.75", lw=0.5)
    mark_swaps(ax, pos, trace)
    ax.set_title(title)
    ax.set_ylabel(("vertical displacement" if unit == "m" else "roll angle") + f" [{unit}]")
    legend_beside(ax)


def plot_periods(trace, analysis: Mapping, path: Path, context: str = "") -> str | None:
    periods = analysis.get("periods")
    t, v = column(trace, "t"), column(trace, "v")
    if not periods or t is None or v is None:
        return None
    fig, axes = figure(2, 1, height=6, sharex=True)
    ax = axes[0, 0]
    ax.plot(*envelope(t, v * 3.6), color="tab:blue", lw=1.0)
    for p in periods:
        ax.axvspan(p["t_start"], p["t_end"], color="tab:green", alpha=0.12)
    ax.set_ylabel("speed [km/h]")
    ax.set_title("Steady-speed periods (shaded)")
    ax2 = axes[1, 0]
    mid = [(p["t_start"] + p["t_end"]) / 2 for p in periods]
    if periods[0].get("mean") is not None:
        ax2.errorbar(mid, [p["mean"] for p in periods], yerr=[p["std"] for p in periods],
                     fmt="o", capsize=4, label="mean ± σ")
        ax2.plot(mid, [p["max"] for p in periods], "v", color="tab:red", label="max")
        ax2.plot(mid, [p["min"] for p in periods], "^", color="tab:purple", label="min")
        legend_beside(ax2)
    ax2.set_ylabel("contact force [N]")
    ax2.set_xlabel("time t [s]")
    ax2.set_title("Contact force statistics per steady period")
    return save_png(fig, path, context)


def make_plots(trace, analysis: Mapping, run_meta: Mapping | None, out_dir) -> list[str]:
    """Write the run's PNGs into ``out_dir/plots`` (or into ``out_dir`` itself when
    it is already named ``plots``); returns the paths written. A grouped run's (several
    pantographs): pantograph_plots.grouped_plots."""
    out = Path(out_dir)
    if out.name != "plots":
        out = out / "plots"
    context = run_context(run_meta, trace)
    written = [
        plot_contact_force(trace, analysis, out / "contact_force.png", context),
        plot_spectrum(trace, analysis, out / "spectrum.png", context),
        plot_band_rms(analysis, out / "band_rms.png", context),
        plot_head(trace, analysis, out / "head.png", context),
        plot_periods(trace, analysis, out / "periods.png", context),
    ]
    return [p for p in written if p]
