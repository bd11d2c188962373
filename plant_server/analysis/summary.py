"""EN 50317 / EN 50318 processing of a run: pure functions on numpy arrays.

:func:`analyse` builds the summary block of a run (summary.json). The exact meaning of
each number is documented with the code that computes it:

* evaluation window - :mod:`plant_server.analysis.window`;
* contact-force statistics - :mod:`plant_server.analysis.contact`;
* spectrum, band RMS and the passing-frequency bands - :mod:`plant_server.analysis.spectra`;
* steady-speed periods - :mod:`plant_server.analysis.periods`;
* per-span peak-to-peak - :func:`per_span` below (head, frame, roll);
* the control force's RMS, peak, share above the analysis filter, saturation -
  :mod:`plant_server.analysis.effort`;
* uplift of the contact wire at the supports (FE plant) - :mod:`plant_server.analysis.uplift`;
* the EN 50318 quantities against their ranges - :mod:`plant_server.analysis.en50318`;
* a grouped run (several pantographs, `G.contact_force` columns) - every block above per
  pantograph under ``pantographs.G`` (:func:`analyse_pantographs`,
  :mod:`plant_server.analysis.pantographs`).
"""
from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from plant_server.analysis.contact import STAT_KEYS, force_statistics, lowpass
from plant_server.analysis.effort import control_effort
from plant_server.analysis.en50318 import en50318_check
from plant_server.analysis.pantographs import PantographView, has_statistics, pantograph_model, pantograph_names
from plant_server.analysis.periods import steady_periods
from plant_server.analysis.segments import segment_blocks, shadow_blocks
from plant_server.analysis.spectra import band_rms, passing_bands, passing_frequencies, spectrum, window_enbw
from plant_server.analysis.uplift import support_uplift
from plant_server.analysis.validity import lumped_validity
from plant_server.analysis.window import evaluation_window

__all__ = ["per_span", "analyse", "analyse_pantographs", "has_statistics", "jsonable"]


def jsonable(obj: Any) -> Any:
    """Plain Python copy of ``obj``: numpy -> float/int/list, NaN/inf -> None."""
    if isinstance(obj, Mapping):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, np.ndarray):
        return [jsonable(v) for v in obj.tolist()]
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        return v if math.isfinite(v) else None
    return obj



# ---------------------------------------------------------------------- per span
def per_span(x, z, span: float) -> tuple[np.ndarray, np.ndarray]:
    """(span index i, peak-to-peak of z) for each whole span [i*span, (i+1)*span]
    covered by the run (both support samples belong to the span)."""
    x = np.asarray(x, dtype=float)
    z = np.asarray(z, dtype=float)
    ok = np.isfinite(x) & np.isfinite(z)
    x, z = x[ok], z[ok]
    if x.size == 0:
        return np.zeros(0, int), np.zeros(0)
    eps = 1e-9 * span
    first = math.ceil((x.min() - eps) / span)
    last = math.floor((x.max() + eps) / span)
    idx = np.arange(first, last, dtype=int)
    pp = np.full(idx.size, np.nan)
    monotone = bool(np.all(np.diff(x) >= 0))
    for j, i in enumerate(idx):
        lo, hi = i * span - eps, (i + 1) * span + eps
        if monotone:
            seg = z[np.searchsorted(x, lo, "left"):np.searchsorted(x, hi, "right")]
        else:
            seg = z[(x >= lo) & (x <= hi)]
        if seg.size:
            pp[j] = float(seg.max() - seg.min())
    return idx, pp


# ---------------------------------------------------------------------- analyse
def _col(trace, name):
    return np.asarray(trace[name], dtype=float) if name in trace else None


def _series_block(x, z, mask, span, window_info):
    """Peak-to-peak per span (all whole spans) and window statistics of z."""
    block: dict[str, Any] = {}
    if span and x is not None:
        idx, pp = per_span(x, z, span)
        block["span_index"] = idx
        block["pp_per_span"] = pp
        first = window_info.get("first_span")
        n_win = window_info.get("spans") or 0
        if not window_info.get("reduced") and first is not None:
            sel = (idx >= first) & (idx < first + n_win)
        else:
            sel = np.ones(idx.size, bool)
        ppw = pp[sel & np.isfinite(pp)]
        block["pp_max"] = float(ppw.max()) if ppw.size else None
        block["pp_mean"] = float(ppw.mean()) if ppw.size else None
    else:
        block.update(span_index=[], pp_per_span=[], pp_max=None, pp_mean=None)
    zw = z[mask & np.isfinite(z)]
    block.update(mean=float(zw.mean()) if zw.size else None,
                 std=float(zw.std()) if zw.size else None,
                 max=float(zw.max()) if zw.size else None,
                 min=float(zw.min()) if zw.size else None)
    return block


def analyse(trace, run_meta: Mapping | None = None, analysis_cfg: Mapping | None = None,
            shadows: Mapping | None = None) -> dict:
    """The summary block of a run (json-ready: plain floats/lists, None for NaN).

    ``trace``: a :class:`~plant_server.results.trace.Trace` (or any mapping name -> array).
    ``run_meta``: run.json content (plant.span, plant.droppers, plant.speed_kmh, dt,
    scenario). ``analysis_cfg``: the scenario's [analysis] table (skip_spans,
    filter_hz; optional harmonics, accel_tol, min_duration, settle_s); defaults to
    run_meta["analysis"] over run_meta["scenario"]["analysis"]. ``shadows``: name -> (k, U)
    of shadow.csv, for the shadows' block (segments.py).
    """
    meta = dict(run_meta or {})
    if analysis_cfg is None:
        analysis_cfg = {**((meta.get("scenario") or {}).get("analysis") or {}),
                        **(meta.get("analysis") or {})}
    cfg = dict(analysis_cfg)
    if groups := pantograph_names(trace):
        return analyse_pantographs(trace, groups, meta, cfg, shadows)
    skip = 2 if cfg.get("skip_spans") is None else int(cfg["skip_spans"])
    filter_hz = cfg.get("filter_hz", 20.0)
    plant = meta.get("plant") or {}
    span = float(plant["span"]) if plant.get("span") else None
    notes: list[str] = []

    t, k, x, v = _time_and_position(trace, meta, plant, notes)
    n = t.size
    mask, window = _window(t, x, span, skip, notes)
    wi = np.flatnonzero(mask)

    result: dict[str, Any] = {}
    force = _col(trace, "contact_force")
    _force_blocks(result, trace, t, k, x, force, mask, span, filter_hz, notes)
    if shadows and k is not None:
        controls = [c for c in getattr(trace, "names", trace) if str(c).startswith("u_")]
        units = getattr(trace, "units", {})
        result["shadows"] = shadow_blocks(k, mask, {c[2:]: _col(trace, c) for c in controls},
                                          {c[2:]: units.get(c, "") for c in controls}, shadows)
    control = _body_blocks(result, trace, t, x, mask, span, window, plant, filter_hz, notes)

    passing = _passing(v, mask, plant, span, int(cfg.get("harmonics", 5)))
    result["passing"] = passing
    result["bands"] = _bands(t, force, mask, passing, filter_hz, notes) \
        if force is not None and passing is not None and wi.size >= 8 else {}
    result["window"] = window
    check = en50318_check(result, plant.get("model") or {}, filter_hz,
                          controlled=control is not None and bool((control != 0.0).any()))
    if check is not None:
        result["en50318"] = check

    has_profile = bool(((meta.get("scenario") or {}).get("plant") or {}).get("speed_profile"))
    if v is not None and n >= 3 and (has_profile or (passing or {}).get("speed_varies")):
        try:
            result["periods"] = steady_periods(
                t, v, force, x=x, accel_tol=float(cfg.get("accel_tol", 0.05)),
                min_duration=float(cfg.get("min_duration", 5.0)),
                settle_s=float(cfg.get("settle_s", 0.0)),
                filter_hz=filter_hz)
        except ValueError as exc:
            notes.append(f"no steady periods: {exc}")
    v_max = float(np.nanmax(v)) * 3.6 if v is not None and v.size else plant.get("speed_kmh")
    if validity := lumped_validity(plant.get("model"), v_max):
        result["validity"] = validity
    result["notes"] = notes
    return jsonable(result)


def analyse_pantographs(trace, groups, meta: Mapping, cfg: Mapping, shadows: Mapping | None = None) -> dict:
    """The summary block of a grouped run: ``pantographs.G`` is what :func:`analyse` gives for
    pantograph G alone (its own columns, its own evaluation window along its own x, its own
    controller's segments, its EN 50318 quantities against its own description); ``segments``
    lists every pantograph's, each with its ``group``; the notes name the pantograph."""
    plant = dict(meta.get("plant") or {})
    blocks: dict[str, Any] = {}
    segments: list[dict] = []
    notes: list[str] = []
    for g in groups:
        view = PantographView(trace, g, groups)
        own = {**meta, "plant": {**plant, "model": pantograph_model(plant.get("model"), g)}}
        block = analyse(view, own, cfg)
        for seg in block.get("segments") or []:
            seg["group"] = g
        segments += block.get("segments") or []
        if (check := block.get("en50318")) is not None:  # the standard's reference case has one pantograph
            check["differs"].append(f"{len(groups)} pantographs on the wire (the reference case has one)")
            check["reference_case"] = False
        notes += [f"{g}: {n}" for n in block.get("notes") or []]
        blocks[g] = block
    result: dict[str, Any] = {"pantographs": blocks, "segments": segments}
    k = _col(trace, "k")
    if shadows and k is not None:  # each pantograph has its own window: a shadow's rows are the whole run's
        controls = [c for c in getattr(trace, "names", trace) if str(c).startswith("u_")]
        units = getattr(trace, "units", {})
        try:
            result["shadows"] = shadow_blocks(k, np.ones(k.size, bool), {c[2:]: _col(trace, c) for c in controls},
                                              {c[2:]: units.get(c, "") for c in controls}, shadows)
            notes.append("shadows: over every row of the run (each pantograph has its own evaluation window)")
        except (ValueError, IndexError) as exc:
            notes.append(f"no shadow statistics: {exc}")
    result["notes"] = notes
    return jsonable(result)


def _time_and_position(trace, meta: dict, plant: dict, notes: list[str]):
    """(t, k, x, v) of the trace's rows: t from k and dt when the trace has no 't', x from 'v'
    or the plant's speed when it has no 'x' (None when neither: no per-span results)."""
    t = _col(trace, "t")
    k = _col(trace, "k")
    if t is None and k is not None and meta.get("dt"):
        t = k * float(meta["dt"])
    if t is None:
        raise ValueError("trace has neither a 't' column nor 'k' with run_meta['dt']")
    n = t.size
    if k is not None and n > 2 and int(np.median(np.diff(k))) > 1:
        notes.append(f"trace.csv holds every {int(np.median(np.diff(k)))}-th step (output.trace_every): the "
                     f"statistics come from those rows only")
    v = _col(trace, "v")
    x = _col(trace, "x")
    if x is None:
        if v is not None and n:
            x = np.concatenate(([0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))))
            notes.append("no 'x' column: position integrated from 'v'")
        elif plant.get("speed_kmh"):
            x = float(plant["speed_kmh"]) / 3.6 * (t - t[0])
            notes.append("no 'x' column: position from plant.speed_kmh")
        else:
            notes.append("no 'x' column and no speed: whole run used, no per-span results")
    return t, k, x, v


def _window(t, x, span, skip: int, notes: list[str]) -> tuple[np.ndarray, dict]:
    """(mask, window block): EN 50317's whole spans after `skip`, or the whole run (said why)."""
    n = t.size
    if span and x is not None and n:
        mask, window = evaluation_window(x, span, skip)
    else:
        mask = np.ones(n, bool)
        window = {"spans": None, "reduced": True, "skip_spans": skip, "span_m": span,
                  "x_start": None, "x_end": None, "first_span": None, "n": n,
                  "reason": "no span length or position: whole run used"}
    if window.get("reason"):
        notes.append(window["reason"])
    wi = np.flatnonzero(mask)
    window["t_start"] = float(t[wi[0]]) if wi.size else None
    window["t_end"] = float(t[wi[-1]]) if wi.size else None
    return mask, window


def _force_blocks(result: dict, trace, t, k, x, force, mask, span, filter_hz, notes: list[str]) -> None:
    """contact_force (filtered), contact_force_unfiltered and, with a controller column, segments."""
    empty = {**{kk: None for kk in STAT_KEYS}, "n": 0}
    if force is None:
        notes.append("no 'contact_force' column")
        result["contact_force"] = {**empty, "filter_hz": filter_hz or None}
        result["contact_force_unfiltered"] = {**empty, "filter_hz": None}
        return
    unf = force_statistics(force, force, mask)
    stat_force = None
    try:
        stat_force = lowpass(t, force, filter_hz)
        filt = force_statistics(stat_force, force, mask)
    except ValueError as exc:
        notes.append(f"contact force not filtered: {exc}")
        filt = {**empty, "loss_pct": unf["loss_pct"], "n": unf["n"], "error": str(exc)}
    filt["filter_hz"] = float(filter_hz) if filter_hz else None
    unf["filter_hz"] = None
    result["contact_force"] = filt
    result["contact_force_unfiltered"] = unf
    if "controller" in trace and stat_force is not None:
        result["segments"] = segment_blocks(k if k is not None else np.arange(t.size), t, x, trace["controller"],
                                            stat_force, force, mask, span)


def _body_blocks(result: dict, trace, t, x, mask, span, window, plant: dict, filter_hz, notes: list[str]):
    """head, frame, roll, control and catenary blocks, as the trace has their columns; returns
    the control-force column (None without one): EN 50318's check asks whether it acted."""
    z_head = _col(trace, "z_head")
    if z_head is not None:
        result["head"] = _series_block(x, z_head, mask, span, window)
    else:
        notes.append("no 'z_head' column")
    z_frame = _col(trace, "z_frame")
    if z_frame is not None:
        result["frame"] = _series_block(x, z_frame, mask, span, window)
    control = _col(trace, "control_force")
    if control is not None:
        limits = ((plant.get("model") or {}).get("controls") or [[None, None, None, None]])[0]
        lo, hi = (float(limits[2]), float(limits[3])) if len(limits) >= 4 and limits[2] is not None else (None, None)
        result["control"] = control_effort(t, control, mask, float(filter_hz) if filter_hz else 0.0,
                                           request=_col(trace, "u_force"), lo=lo, hi=hi)
        if (sat := _col(trace, "actuator_saturated")) is not None and mask.any():  # the plant's own flag wins
            result["control"]["saturated_pct"] = 100.0 * float(np.mean(sat[mask] > 0))
    roll = _col(trace, "roll")
    if roll is not None:
        result["roll"] = _series_block(x, roll, mask, span, window)
    uplift = _col(trace, "uplift_support")
    if uplift is not None and x is not None:
        result["catenary"] = support_uplift(x, uplift, mask, span)
    return control


def _passing(v, mask, plant: dict, span, n_harm: int) -> dict | None:
    """The passing frequencies from the speed actually run over the window (None without a
    speed or a span)."""
    speed = None
    if v is not None and mask.any():
        speed = float(np.mean(v[mask]))
    elif plant.get("speed_kmh"):
        speed = float(plant["speed_kmh"]) / 3.6
    if not (speed and span):
        return None
    passing = passing_frequencies(speed, span, plant.get("droppers"), n_harm)
    if v is not None and mask.any():
        passing["speed_varies"] = bool(float(np.ptp(v[mask])) > 0.01 * abs(speed))
    return passing


def _bands(t, force, mask, passing: dict, filter_hz, notes: list[str]) -> dict:
    """The contact force's RMS per passing band over the window (bands.py's edges)."""
    bands: dict[str, Any] = {}
    wi = np.flatnonzero(mask)
    try:
        f, amp = spectrum(t, force, mask)
        nw = int(wi.size)
        df = float(f[1] - f[0])
        edges = passing_bands(passing, df=df, filter_hz=filter_hz)
        rms = band_rms(f, amp, edges, enbw=window_enbw("hann", nw), nyquist_bin=nw % 2 == 0)
        centres = {f"span_{i}": fn for i, fn in enumerate(passing["harmonics_hz"], 1)}
        centres["dropper"] = passing.get("dropper_hz")
        centres["total"] = None
        for name, (lo, hi) in edges.items():
            bands[name] = {"f_hz": centres.get(name), "lo_hz": lo, "hi_hz": hi, "rms": rms[name]}
        if 2 * df > 0.5 * passing["span_hz"]:
            notes.append("window too short to separate the span-passing harmonics "
                         f"(bin {df:.3g} Hz): the harmonic bands overlap")
        if passing.get("speed_varies"):
            notes.append("speed varies over the window: bands are smeared; see 'periods'")
    except ValueError as exc:
        notes.append(f"no band RMS: {exc}")
    return bands
