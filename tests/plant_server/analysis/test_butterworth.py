"""analysis/butterworth.py computes the contact-force filter and the spectra's window as
scipy.signal does, without importing it: the sections, the zero-phase filtering (on records
near the shortest allowed, on steps, on noise, on a run's force) and the Hann window, each
held to scipy.signal itself."""
import numpy as np
import pytest
import scipy.signal as sps

from plant_server.analysis.butterworth import butter_lowpass_sos, hann_periodic, padlen, sosfiltfilt
from plant_server.analysis.contact import lowpass
from plant_server.analysis.spectra import spectrum, window_enbw


@pytest.mark.parametrize("order", [2, 4, 6, 8])
@pytest.mark.parametrize("cutoff, fs", [(20.0, 1000.0), (20.0, 2500.0), (20.0, 10_000.0), (5.0, 200.0), (400.0, 1000.0)])
def test_the_sections_are_scipys(order, cutoff, fs):
    ours, theirs = butter_lowpass_sos(order, cutoff, fs), sps.butter(order, cutoff, btype="low", fs=fs, output="sos")
    assert ours.shape == theirs.shape
    assert np.allclose(ours, theirs, rtol=1e-13, atol=1e-16 * np.max(np.abs(theirs[0, :3]))), (ours, theirs)


def test_odd_orders_and_bad_cutoffs_are_refused():
    with pytest.raises(ValueError, match="even"):
        butter_lowpass_sos(3, 20.0, 1000.0)
    with pytest.raises(ValueError, match="fs/2"):
        butter_lowpass_sos(4, 600.0, 1000.0)


def records():
    rng = np.random.default_rng(7)
    n = 4000
    t = np.arange(n) * 1e-3
    yield "noise", rng.normal(size=n)
    yield "step", np.r_[np.zeros(n // 2), np.ones(n // 2)] * 120.0
    yield "force", 120.0 + 30.0 * np.sin(2 * np.pi * 3.1 * t) + 8.0 * np.sin(2 * np.pi * 47.0 * t) + rng.normal(size=n)
    yield "shortest", rng.normal(size=40)  # cut to one more than the padding below


@pytest.mark.parametrize("name, x", list(records()))
@pytest.mark.parametrize("sections", ["ours", "scipy's odd order"])
def test_zero_phase_filtering_is_scipys(name, x, sections):
    sos = butter_lowpass_sos(4, 20.0, 1000.0) if sections == "ours" else sps.butter(5, 20.0, fs=1000.0, output="sos")
    x = x[:padlen(sos) + 1] if name == "shortest" else x
    ours, theirs = sosfiltfilt(sos, x), sps.sosfiltfilt(sos, x)
    assert ours.shape == theirs.shape
    assert np.max(np.abs(ours - theirs)) <= 1e-10 * max(np.max(np.abs(theirs)), 1.0), name


def test_the_padding_is_scipys_and_a_record_no_longer_is_refused():
    sos4, sos5 = butter_lowpass_sos(4, 20.0, 1000.0), sps.butter(5, 20.0, fs=1000.0, output="sos")
    assert (padlen(sos4), padlen(sos5)) == (15, 18)  # a first-order section has b2 = a2 = 0
    for sos in (sos4, sos5):
        with pytest.raises(ValueError):
            sps.sosfiltfilt(sos, np.ones(padlen(sos)))
        with pytest.raises(ValueError, match="longer than"):
            sosfiltfilt(sos, np.ones(padlen(sos)))


def test_lowpass_of_a_trace_is_scipys_for_every_order():
    t = np.arange(3000) * 4e-4
    f = 150.0 + 40.0 * np.sin(2 * np.pi * 2.0 * t) + 10.0 * np.sign(np.sin(2 * np.pi * 60.0 * t))
    for order in (1, 3, 4, 6):
        ref = sps.sosfiltfilt(sps.butter(order, 20.0, fs=2500.0, output="sos"), f)
        assert np.max(np.abs(lowpass(t, f, 20.0, order=order) - ref)) <= 1e-10 * np.max(np.abs(ref)), order


@pytest.mark.parametrize("n", [4, 5, 64, 1001, 4096])
def test_the_hann_window_is_scipys(n):
    assert np.allclose(hann_periodic(n), sps.get_window("hann", n), rtol=0, atol=1e-15)
    assert window_enbw("hann", n) == pytest.approx(float(n * np.sum(sps.get_window("hann", n) ** 2)
                                                         / np.sum(sps.get_window("hann", n)) ** 2), rel=1e-13)


def test_a_spectrum_with_another_window_is_scipys():
    t = np.arange(512) * 1e-3
    x = np.sin(2 * np.pi * 40.0 * t)
    f, a = spectrum(t, x, window="blackman")
    w = sps.get_window("blackman", 512)
    assert np.allclose(a[1:-1], 2 * np.abs(np.fft.rfft((x - x.mean()) * w))[1:-1] / np.sum(w), rtol=1e-12)
