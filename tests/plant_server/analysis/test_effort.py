"""The control-effort metrics (analysis/effort.py) against values computed by hand on
synthetic signals: RMS, peak, the share of the variation above the analysis filter, the
saturation share, and the flags that mark a result coming from content above the filter."""

import math

import numpy as np
import pytest

from plant_server.analysis.effort import above_filter_flags, control_effort, hf_share_pct

DT = 1e-3
T = np.arange(0.0, 4.0, DT)
ALL = np.ones(T.size, bool)


def test_a_sine_above_the_filter_is_all_high_frequency():
    u = 30.0 * np.sin(2 * math.pi * 55.0 * T)
    assert hf_share_pct(T, u, ALL, 20.0) == pytest.approx(100.0, abs=0.01)


def test_a_sine_below_the_filter_is_none():
    u = 30.0 * np.sin(2 * math.pi * 3.0 * T) + 12.0  # the mean is not variation
    assert hf_share_pct(T, u, ALL, 20.0) == pytest.approx(0.0, abs=0.01)


def test_two_sines_split_by_their_powers():
    # amplitudes 3 and 4: powers 4.5 and 8, share above 20 Hz 8 / 12.5 = 64 %
    u = 3.0 * np.sin(2 * math.pi * 5.0 * T) + 4.0 * np.sin(2 * math.pi * 60.0 * T + 0.3)
    assert hf_share_pct(T, u, ALL, 20.0) == pytest.approx(64.0, abs=0.3)


def test_rms_peak_and_window():
    u = np.where(T < 2.0, 10.0 * np.sin(2 * math.pi * 4.0 * T), 500.0)  # the window is the first 2 s
    mask = T < 2.0
    c = control_effort(T, u, mask, 20.0)
    assert c["rms"] == pytest.approx(10.0 / math.sqrt(2.0), rel=1e-3)
    assert c["peak"] == pytest.approx(10.0, rel=1e-4)
    assert c["hf_share_pct"] == pytest.approx(0.0, abs=0.01)


def test_saturation_share_from_the_request():
    r = np.zeros(T.size)
    r[:1000] = 2500.0          # beyond the limit for 1 s of 4 s
    r[1000:1400] = -2000.0     # at the limit for 0.4 s
    r[1400:2000] = 100.0
    c = control_effort(T, np.clip(r, -2000, 2000), ALL, 20.0, request=r, lo=-2000.0, hi=2000.0)
    assert c["saturated_pct"] == pytest.approx(35.0)
    assert control_effort(T, r, ALL, 20.0)["saturated_pct"] is None  # no limits, no share


def test_flags_mark_a_result_from_content_above_the_filter():
    assert above_filter_flags(90.0, 66.0, 10.0) and "exceeds the unfiltered" in above_filter_flags(90.0, 66.0, 10.0)[0]
    assert "above the analysis filter" in above_filter_flags(11.0, 10.0, 92.0)[0]
    assert above_filter_flags(11.0, 9.0, 5.0) == []
    assert above_filter_flags(None, None, None) == []
