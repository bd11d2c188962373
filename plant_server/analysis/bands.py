"""Where the contact force's variance lies: shares of the window's variance per band of the
20 Hz filtered force (issue 22, item 5: the spectrum as well as the std).

Bands (analysis/spectra.py's conventions): the span-passing harmonics n f1, f1 = v / span,
each +-0.25 f1 (span_1, span_2, span_3; span_4 and span_5 together as span_4-5); the dropper
band v / (mean dropper spacing) +-0.5 f1; `rest` is what falls in none of them, up to the
filter. Shares are of the band power summed over all bins (Parseval), so they add up to 1.
"""
from __future__ import annotations

import numpy as np

from plant_server.analysis.contact import lowpass
from plant_server.analysis.spectra import band_rms, passing_bands, passing_frequencies, spectrum, window_enbw

__all__ = ["BAND_NAMES", "band_shares"]

BAND_NAMES = ("span_1", "span_2", "span_3", "span_4-5", "dropper", "rest")


def band_shares(t, force, mask, *, speed_m_s: float, span: float, droppers=(), filter_hz: float = 20.0) -> dict:
    """{band: share of the variance} of the low-passed force over the window `mask`."""
    filtered = lowpass(t, force, filter_hz)
    f, amp = spectrum(t, filtered, mask)
    n = int(np.count_nonzero(mask))
    bands = passing_bands(passing_frequencies(speed_m_s, span, list(droppers)), df=float(f[1]), filter_hz=filter_hz)
    enbw = window_enbw("hann", n)
    total = band_rms(f, amp, {"total": bands["total"]}, enbw=enbw, nyquist_bin=(n % 2 == 0))["total"] ** 2
    power = {k: (band_rms(f, amp, {k: b}, enbw=enbw, nyquist_bin=(n % 2 == 0))[k] or 0.0) ** 2
             for k, b in bands.items() if k != "total"}
    out = {"span_1": power["span_1"], "span_2": power["span_2"], "span_3": power["span_3"],
           "span_4-5": power["span_4"] + power["span_5"], "dropper": power.get("dropper", 0.0)}
    out["rest"] = max(0.0, total - sum(out.values()))
    return {k: v / total for k, v in out.items()}
