"""analysis/bands.py: the variance's shares per band, against signals whose spectrum is known."""
import numpy as np
import pytest

from plant_server.analysis.bands import BAND_NAMES, band_shares

V, SPAN = 250.0 / 3.6, 65.0
DROPPERS = (5.0, 14.1, 23.3, 32.5, 41.7, 50.9, 60.0)


def record(amplitudes: dict, spans: int = 12, dt: float = 1e-3):
    t = np.arange(0.0, spans * SPAN / V, dt)
    f1 = V / SPAN
    spacing = float(np.mean(np.diff(DROPPERS)))
    freq = {"span_1": f1, "span_2": 2 * f1, "span_3": 3 * f1, "dropper": V / spacing}
    force = 100.0 + sum(a * np.sin(2 * np.pi * freq[k] * t + 0.3) for k, a in amplitudes.items())
    x = V * t
    return t, force, (x >= 2 * SPAN) & (x < (spans - 2) * SPAN)


def test_tones_land_in_their_bands_in_proportion_to_their_power():
    t, f, mask = record({"span_1": 4.0, "span_2": 2.0, "dropper": 2.0})
    s = band_shares(t, f, mask, speed_m_s=V, span=SPAN, droppers=DROPPERS)
    assert set(s) == set(BAND_NAMES)
    assert sum(s.values()) == pytest.approx(1.0, abs=1e-12)
    power = {"span_1": 16.0, "span_2": 4.0, "dropper": 4.0}
    for k, p in power.items():  # whole spans: each tone on a bin; the 20 Hz filter passes them
        assert s[k] == pytest.approx(p / 24.0, abs=0.01)
    assert s["span_3"] < 1e-3 and s["rest"] < 0.01
