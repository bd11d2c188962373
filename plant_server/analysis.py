"""EN 50317 / EN 50318 processing of a run: pure functions on numpy arrays.

Conventions (the numbers in summary.json mean exactly this):

* **Evaluation window** - supports sit at x = i*span (x = 0 is a support). The run
  covers the whole spans lying inside [min x, max x]; ``skip_spans`` whole spans are
  dropped at each end (partial spans at the ends are never in the window). With too
  few spans for that (fewer than 2*skip_spans + 1 whole spans) the whole run is used
  and the window info says ``reduced: True``.
* **Contact-force statistics** - the force is low-pass filtered at ``filter_hz``
  (default 20 Hz, EN 50317) with a 4th-order Butterworth applied forwards and
  backwards (``scipy.signal.sosfiltfilt``: zero phase, magnitude |H|^2) over the
  whole record, *then* windowed. mean, std (population, ddof = 0), max, min,
  stat_max = mean + 3 std, stat_min = mean - 3 std over the window samples.
  ``loss_pct`` = 100 * (window samples with the *unfiltered* force <= 0) / n.
* **Spectrum** - single-sided amplitude spectrum of the windowed samples, mean
  removed, periodic Hann window, amplitude-corrected: a sine of amplitude A centred
  on a bin reads A at that bin. ``amp[k] = c_k |X_k| / sum(w)`` with c = 1 at DC
  (and at Nyquist for even n), c = 2 elsewhere.
* **Band RMS** (Parseval on the one-sided spectrum) - the power in bin k is
  ``p_k = amp_k^2 / 2`` (``amp_k^2`` at DC and Nyquist); the band RMS is
  ``sqrt(sum_{lo <= f_k <= hi} p_k / ENBW)`` with ENBW = n sum(w^2) / (sum w)^2
  (= 1.5 bins for the periodic Hann window). Summed over all bins this is exactly
  ``sqrt(sum((w s)^2) / sum(w^2))`` - the RMS of the de-meaned signal, weighted by
  the window - which equals the std for a stationary signal; a tone of amplitude A
  whose leakage falls inside the band gives A / sqrt(2).
* **Bands** - span-passing harmonics n*f1 (f1 = v / span, n = 1..5) each
  +/- max(0.25 f1, 2 bins); the dropper band f_d +/- max(0.5 f1, 2 bins) with
  f_d = v / (mean spacing of the droppers within a span); ``total`` = (0, filter_hz].
  Bands are computed on the unfiltered force in the window.
"""
from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

import numpy as np
from scipy import signal as sps

__all__ = [
    "HANN_ENBW", "evaluation_window", "lowpass", "contact_statistics", "force_statistics",
    "spectrum", "window_enbw", "passing_frequencies", "passing_bands", "band_rms",
    "signal_band_rms", "per_span", "steady_periods", "analyse", "jsonable",
]

HANN_ENBW = 1.5
FILTER_ORDER = 4
STAT_KEYS = ("mean", "std", "max", "min", "stat_max", "stat_min", "loss_pct")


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


def _sample_rate(t: np.ndarray) -> float:
    t = np.asarray(t, dtype=float)
    if t.size < 2:
        raise ValueError(f"need at least 2 samples to know the sample rate, got {t.size}")
    dt = float(np.median(np.diff(t)))
    if not dt > 0:
        raise ValueError("time must increase (median time step is not positive)")
    return 1.0 / dt


# ----------------------------------------------------------------------------- window
def evaluation_window(x, span: float, skip_spans: int = 2) -> tuple[np.ndarray, dict]:
    """(mask, info): samples in the whole spans left after skipping ``skip_spans``
    whole spans at each end. info = {spans, reduced, skip_spans, span_m, x_start,
    x_end, first_span, n[, reason]}."""
    x = np.asarray(x, dtype=float)
    if not (span and span > 0):
        raise ValueError(f"span must be a positive length in m, got {span!r}")
    skip = int(skip_spans or 0)
    if skip < 0:
        raise ValueError(f"skip_spans must be >= 0, got {skip_spans!r}")
    finite = np.isfinite(x)
    info: dict[str, Any] = {"skip_spans": skip, "span_m": float(span)}
    if not finite.any():
        info.update(spans=0, reduced=True, x_start=None, x_end=None, first_span=None, n=0,
                    reason="no finite positions")
        return finite, info
    x0, x1 = float(x[finite].min()), float(x[finite].max())
    eps = 1e-9 * span
    first = math.ceil((x0 - eps) / span)
    last = math.floor((x1 + eps) / span)
    n_whole = max(0, last - first)
    n_win = n_whole - 2 * skip
    if n_win >= 1:
        a, b = (first + skip) * span, (last - skip) * span
        mask = finite & (x >= a - eps) & (x <= b + eps)
        info.update(spans=n_win, reduced=False, x_start=a, x_end=b, first_span=first + skip)
    else:
        mask = finite
        info.update(spans=n_whole, reduced=True, x_start=x0, x_end=x1,
                    first_span=first if n_whole else None,
                    reason=(f"the run covers {n_whole} whole span(s), fewer than "
                            f"2*skip_spans+1 = {2 * skip + 1}: whole run used"))
    info["n"] = int(mask.sum())
    return mask, info


# ---------------------------------------------------------------------- statistics
def lowpass(t, y, filter_hz: float | None, order: int = FILTER_ORDER) -> np.ndarray:
    """Zero-phase Butterworth low-pass (sosfiltfilt) of the whole record.
    ``filter_hz`` None or 0: a copy of ``y``."""
    y = np.asarray(y, dtype=float)
    if not filter_hz:
        return y.copy()
    fs = _sample_rate(t)
    if not 0 < filter_hz < fs / 2:
        raise ValueError(f"filter_hz = {filter_hz} Hz must lie below the Nyquist frequency "
                         f"{fs / 2:g} Hz of the trace (sample rate {fs:g} Hz)")
    if not np.all(np.isfinite(y)):
        raise ValueError("cannot filter a signal with NaN/inf values")
    sos = sps.butter(order, filter_hz, btype="low", fs=fs, output="sos")
    padlen = 3 * (2 * len(sos) + 1 - min(int((sos[:, 2] == 0).sum()), int((sos[:, 5] == 0).sum())))
    if y.size <= padlen:
        raise ValueError(f"record too short for the {filter_hz:g} Hz zero-phase filter: "
                         f"{y.size} samples, sosfiltfilt needs more than {padlen}")
    return sps.sosfiltfilt(sos, y)


def force_statistics(stat_force, raw_force, mask=None) -> dict:
    """mean/std/max/min/stat_max/stat_min of ``stat_force`` and loss_pct of
    ``raw_force`` (<= 0) over ``mask``; None values for an empty window."""
    f = np.asarray(stat_force, dtype=float)
    r = np.asarray(raw_force, dtype=float)
    m = np.ones(f.shape, bool) if mask is None else np.asarray(mask, bool)
    fw, rw = f[m], r[m]
    n = int(fw.size)
    if n == 0:
        return {**{k: None for k in STAT_KEYS}, "n": 0}
    mean, std = float(np.mean(fw)), float(np.std(fw))
    return {"mean": mean, "std": std, "max": float(np.max(fw)), "min": float(np.min(fw)),
            "stat_max": mean + 3 * std, "stat_min": mean - 3 * std,
            "loss_pct": 100.0 * float(np.count_nonzero(rw <= 0)) / n, "n": n}


def contact_statistics(t, x, force, *, span: float, skip_spans: int = 2,
                       filter_hz: float | None = 20.0) -> dict:
    """EN 50317 statistics of the contact force over the evaluation window."""
    force = np.asarray(force, dtype=float)
    mask, info = evaluation_window(x, span, skip_spans)
    filtered = lowpass(t, force, filter_hz)
    out = force_statistics(filtered, force, mask)
    out["filter_hz"] = float(filter_hz) if filter_hz else None
    out["window"] = info
    return out


# ------------------------------------------------------------------------ spectra
def window_enbw(window: str, n: int) -> float:
    """Equivalent noise bandwidth in bins: n sum(w^2) / (sum w)^2."""
    w = sps.get_window(window, n)
    return float(n * np.sum(w * w) / np.sum(w) ** 2)


def spectrum(t, sig, mask=None, *, window: str = "hann") -> tuple[np.ndarray, np.ndarray]:
    """(f [Hz], amplitude [unit of sig]) one-sided, amplitude-corrected, mean removed.
    ``mask`` must select one contiguous stretch (the evaluation window)."""
    t = np.asarray(t, dtype=float)
    s = np.asarray(sig, dtype=float)
    if mask is not None:
        m = np.asarray(mask, bool)
        idx = np.flatnonzero(m)
        if idx.size and idx[-1] - idx[0] + 1 != idx.size:
            raise ValueError("spectrum: the mask must select one contiguous stretch of samples")
        t, s = t[m], s[m]
    n = s.size
    if n < 4:
        raise ValueError(f"spectrum needs at least 4 samples, got {n}")
    if not np.all(np.isfinite(s)):
        raise ValueError("spectrum: signal has NaN/inf values")
    fs = _sample_rate(t)
    w = sps.get_window(window, n)
    amp = np.abs(np.fft.rfft((s - s.mean()) * w)) / np.sum(w)
    amp[1:] *= 2.0
    if n % 2 == 0:
        amp[-1] /= 2.0
    return np.fft.rfftfreq(n, 1.0 / fs), amp


def band_rms(f, amplitude, bands: Mapping[str, Sequence[float]], *,
             enbw: float = HANN_ENBW, nyquist_bin: bool = False) -> dict:
    """RMS in each band {name: (lo_hz, hi_hz)} from a :func:`spectrum` result
    (Parseval, see the module docstring). ``nyquist_bin``: the last bin is the
    Nyquist bin (even n). A band holding no bin gives None."""
    f = np.asarray(f, dtype=float)
    a = np.asarray(amplitude, dtype=float)
    p = a * a / 2.0
    p[f == 0] = a[f == 0] ** 2
    if nyquist_bin and p.size:
        p[-1] = a[-1] ** 2
    out = {}
    for name, (lo, hi) in bands.items():
        sel = (f >= lo) & (f <= hi)
        out[name] = float(np.sqrt(p[sel].sum() / enbw)) if sel.any() else None
    return out


def signal_band_rms(t, sig, bands, mask=None, *, window: str = "hann") -> dict:
    """:func:`band_rms` straight from a time signal."""
    f, a = spectrum(t, sig, mask, window=window)
    n = int(np.count_nonzero(mask)) if mask is not None else np.asarray(sig).size
    return band_rms(f, a, bands, enbw=window_enbw(window, n), nyquist_bin=(n % 2 == 0))


def passing_frequencies(speed_m_s: float, span: float, droppers=None, n_harmonics: int = 5) -> dict:
    """Span-passing f1 = v / span with harmonics n*f1 and the dropper-passing
    frequency v / (mean spacing of the dropper positions within a span)."""
    v, L = float(speed_m_s), float(span)
    f1 = v / L
    spacing = None
    d = sorted(float(p) for p in (droppers or []))
    if len(d) >= 2:
        spacing = float(np.mean(np.diff(d)))
    elif len(d) == 1:
        spacing = L
    return {"speed_m_s": v, "speed_kmh": v * 3.6, "span_m": L, "span_hz": f1,
            "harmonics_hz": [n * f1 for n in range(1, n_harmonics + 1)],
            "n_droppers": len(d), "dropper_spacing_m": spacing,
            "dropper_hz": (v / spacing) if spacing else None}


def passing_bands(passing: Mapping, *, df: float = 0.0, halfwidth_rel: float = 0.25,
                  dropper_halfwidth_rel: float = 0.5, filter_hz: float | None = 20.0) -> dict:
    """{name: (lo, hi)}: span_1..span_N, dropper, total (see the module docstring)."""
    f1 = passing["span_hz"]
    hw = max(halfwidth_rel * f1, 2.0 * df)
    bands = {f"span_{n}": (fn - hw, fn + hw) for n, fn in enumerate(passing["harmonics_hz"], 1)}
    if passing.get("dropper_hz"):
        fd = passing["dropper_hz"]
        hwd = max(dropper_halfwidth_rel * f1, 2.0 * df)
        bands["dropper"] = (fd - hwd, fd + hwd)
    bands["total"] = (df / 2.0 if df else 1e-12, float(filter_hz) if filter_hz else math.inf)
    return bands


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


# --------------------------------------------------------------- steady periods
def steady_periods(t, v, force=None, *, x=None, accel_tol: float = 0.05,
                   min_duration: float = 5.0, settle_s: float = 0.0,
                   filter_hz: float | None = 20.0) -> list[dict]:
    """Split a speed-profile run into steady-speed periods (|dv/dt| <= accel_tol
    m/s^2 for at least ``min_duration`` s after ``settle_s`` s of settling) and give
    the contact-force statistics of each (filtered over the whole record first)."""
    t = np.asarray(t, dtype=float)
    v = np.asarray(v, dtype=float)
    if t.size < 3:
        return []
    acc = np.gradient(v, t)
    steady = np.abs(acc) <= accel_tol
    edges = np.flatnonzero(np.diff(np.concatenate(([0], steady.view(np.int8), [0]))))
    raw = filt = None
    if force is not None:
        raw = np.asarray(force, dtype=float)
        filt = lowpass(t, raw, filter_hz)
    out = []
    for s, e in zip(edges[0::2], edges[1::2]):  # samples s .. e-1 are steady
        t_start = t[s] + settle_s
        s2 = int(np.searchsorted(t, t_start - 1e-12, "left"))
        if s2 >= e or t[e - 1] - t[s2] < min_duration:
            continue
        sl = slice(s2, e)
        item = {"t_start": float(t[s2]), "t_end": float(t[e - 1]),
                "duration_s": float(t[e - 1] - t[s2]),
                "speed_m_s": float(np.mean(v[sl])), "speed_kmh": float(np.mean(v[sl]) * 3.6),
                "n": int(e - s2)}
        if x is not None:
            xx = np.asarray(x, dtype=float)
            item["x_start"], item["x_end"] = float(xx[s2]), float(xx[e - 1])
        if raw is not None:
            st = force_statistics(filt[sl], raw[sl])
            st.pop("n")
            item.update(st)
        out.append(item)
    return out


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


def analyse(trace, run_meta: Mapping | None = None, analysis_cfg: Mapping | None = None) -> dict:
    """The summary block of a run (json-ready: plain floats/lists, None for NaN).

    ``trace``: a :class:`~plant_server.tracefile.Trace` (or any mapping name -> array).
    ``run_meta``: run.json content (plant.span, plant.droppers, plant.speed_kmh, dt,
    scenario). ``analysis_cfg``: the scenario's [analysis] table (skip_spans,
    filter_hz; optional harmonics, accel_tol, min_duration, settle_s); defaults to
    run_meta["analysis"] over run_meta["scenario"]["analysis"].
    """
    meta = dict(run_meta or {})
    if analysis_cfg is None:
        analysis_cfg = {**((meta.get("scenario") or {}).get("analysis") or {}),
                        **(meta.get("analysis") or {})}
    cfg = dict(analysis_cfg)
    skip = 2 if cfg.get("skip_spans") is None else int(cfg["skip_spans"])
    filter_hz = cfg.get("filter_hz", 20.0)
    n_harm = int(cfg.get("harmonics", 5))
    plant = meta.get("plant") or {}
    span = plant.get("span")
    span = float(span) if span else None
    notes: list[str] = []

    t = _col(trace, "t")
    k = _col(trace, "k")
    if t is None and k is not None and meta.get("dt"):
        t = k * float(meta["dt"])
    if t is None:
        raise ValueError("trace has neither a 't' column nor 'k' with run_meta['dt']")
    n = t.size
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

    result: dict[str, Any] = {}
    force = _col(trace, "contact_force")
    empty = {**{kk: None for kk in STAT_KEYS}, "n": 0}
    if force is None:
        notes.append("no 'contact_force' column")
        result["contact_force"] = {**empty, "filter_hz": filter_hz or None}
        result["contact_force_unfiltered"] = {**empty, "filter_hz": None}
    else:
        unf = force_statistics(force, force, mask)
        try:
            filt = force_statistics(lowpass(t, force, filter_hz), force, mask)
        except ValueError as exc:
            notes.append(f"contact force not filtered: {exc}")
            filt = {**empty, "loss_pct": unf["loss_pct"], "n": unf["n"], "error": str(exc)}
        filt["filter_hz"] = float(filter_hz) if filter_hz else None
        unf["filter_hz"] = None
        result["contact_force"] = filt
        result["contact_force_unfiltered"] = unf

    z_head = _col(trace, "z_head")
    if z_head is not None:
        result["head"] = _series_block(x, z_head, mask, span, window)
    else:
        notes.append("no 'z_head' column")
    roll = _col(trace, "roll")
    if roll is not None:
        result["roll"] = _series_block(x, roll, mask, span, window)

    # passing frequencies from the speed actually run over the window
    speed = None
    if v is not None and wi.size:
        speed = float(np.mean(v[mask]))
    elif plant.get("speed_kmh"):
        speed = float(plant["speed_kmh"]) / 3.6
    passing = None
    if speed and span:
        passing = passing_frequencies(speed, span, plant.get("droppers"), n_harm)
        if v is not None and wi.size:
            vr = float(np.ptp(v[mask]))
            passing["speed_varies"] = bool(vr > 0.01 * abs(speed))
    result["passing"] = passing

    bands: dict[str, Any] = {}
    if force is not None and passing is not None and wi.size >= 8:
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
    result["bands"] = bands
    result["window"] = window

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
    result["notes"] = notes
    return jsonable(result)
