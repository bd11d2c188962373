"""EN 50317 contact-force statistics over the evaluation window (window.py): pure functions
on numpy arrays.

Conventions (the numbers in summary.json mean exactly this):

* **Contact-force statistics** - the force is low-pass filtered at ``filter_hz``
  (default 20 Hz, EN 50317) with a 4th-order Butterworth applied forwards and
  backwards (``scipy.signal.sosfiltfilt``: zero phase, magnitude |H|^2; computed as scipy
  does by butterworth.py, without importing scipy.signal) over the whole record, *then*
  windowed. mean, std (population, ddof = 0), max, min,
  stat_max = mean + 3 std, stat_min = mean - 3 std over the window samples.
  ``loss_pct`` = 100 * (window samples with the *unfiltered* force <= 0) / n.
"""
from __future__ import annotations

import numpy as np

from plant_server.analysis.butterworth import butter_lowpass_sos, padlen, sosfiltfilt
from plant_server.analysis.window import evaluation_window

__all__ = [
    "FILTER_ORDER", "STAT_KEYS", "lowpass", "sample_rate", "force_statistics",
    "contact_statistics",
]

FILTER_ORDER = 4
STAT_KEYS = ("mean", "std", "max", "min", "stat_max", "stat_min", "loss_pct")


def sample_rate(t: np.ndarray) -> float:
    t = np.asarray(t, dtype=float)
    if t.size < 2:
        raise ValueError(f"need at least 2 samples to know the sample rate, got {t.size}")
    dt = float(np.median(np.diff(t)))
    if not dt > 0:
        raise ValueError("time must increase (median time step is not positive)")
    return 1.0 / dt


# ---------------------------------------------------------------------- statistics
def lowpass(t, y, filter_hz: float | None, order: int = FILTER_ORDER) -> np.ndarray:
    """Zero-phase Butterworth low-pass (sosfiltfilt) of the whole record.
    ``filter_hz`` None or 0: a copy of ``y``."""
    y = np.asarray(y, dtype=float)
    if not filter_hz:
        return y.copy()
    fs = sample_rate(t)
    if not 0 < filter_hz < fs / 2:
        raise ValueError(f"filter_hz = {filter_hz} Hz must lie below the Nyquist frequency "
                         f"{fs / 2:g} Hz of the trace (sample rate {fs:g} Hz)")
    if not np.all(np.isfinite(y)):
        raise ValueError("cannot filter a signal with NaN/inf values")
    if order % 2 == 0:
        sos = butter_lowpass_sos(order, filter_hz, fs)
    else:  # a first-order section, paired as scipy pairs it
        from scipy.signal import butter
        sos = butter(order, filter_hz, btype="low", fs=fs, output="sos")
    if y.size <= padlen(sos):
        raise ValueError(f"record too short for the {filter_hz:g} Hz zero-phase filter: "
                         f"{y.size} samples, sosfiltfilt needs more than {padlen(sos)}")
    return sosfiltfilt(sos, y)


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
