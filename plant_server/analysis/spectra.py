"""Spectra of a run: amplitude spectrum, band RMS and the passing-frequency bands
(pure functions on numpy arrays).

Conventions (the numbers in summary.json mean exactly this):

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
from typing import Mapping, Sequence

import numpy as np

from plant_server.analysis.butterworth import hann_periodic
from plant_server.analysis.contact import sample_rate

__all__ = [
    "HANN_ENBW", "spectrum", "window_enbw", "passing_frequencies", "passing_bands",
    "band_rms", "signal_band_rms",
]

HANN_ENBW = 1.5


def get_window(window: str, n: int) -> np.ndarray:
    """scipy.signal.get_window(window, n): the Hann window without importing scipy.signal (~1 s)."""
    if window == "hann":
        return hann_periodic(n)
    from scipy.signal import get_window as scipys
    return scipys(window, n)


def window_enbw(window: str, n: int) -> float:
    """Equivalent noise bandwidth in bins: n sum(w^2) / (sum w)^2."""
    w = get_window(window, n)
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
    fs = sample_rate(t)
    w = get_window(window, n)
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
