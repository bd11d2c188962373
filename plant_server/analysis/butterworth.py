"""The contact-force low-pass without scipy.signal: a Butterworth low-pass of even order in
second-order sections, its zero-phase application, and the periodic Hann window, each computed
as scipy.signal computes it (butter(..., output="sos"), sosfiltfilt, get_window("hann", n)).

Why not scipy.signal: importing it costs a process about 1 s of CPU (it pulls in scipy.stats,
scipy.interpolate, scipy.optimize), and every plant-server run, serve and report filters its
contact force once; the statistics need these three functions only.

What "as scipy computes it" means: the same sections in the same order (the analog prototype's
poles through the pre-warped bilinear transform, each conjugate pair a section with its two
zeros at z = -1, the pairs nearest the unit circle last, the gain in the first section), the
same odd extension of 3 (2 sections + 1) samples at both ends and the same initial states (each
section's steady state for a step, scaled by the gain of the sections before it). The
recursion itself is solved as a banded lower-triangular system (LAPACK tbtrs), so the result
equals scipy's to rounding, not bit for bit: tests/plant_server/analysis/test_butterworth.py
holds both to scipy.signal.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["butter_lowpass_sos", "padlen", "sosfiltfilt", "hann_periodic"]


def butter_lowpass_sos(order: int, cutoff_hz: float, fs: float) -> np.ndarray:
    """(order/2, 6) sections [b0 b1 b2 1 a1 a2] of the digital Butterworth low-pass at cutoff_hz
    for the sample rate fs, order even (an odd order has a first-order section that scipy pairs
    differently: use scipy.signal.butter)."""
    if order < 2 or order % 2:
        raise ValueError(f"butter_lowpass_sos: the order must be even and at least 2, got {order}")
    if not 0 < cutoff_hz < fs / 2:
        raise ValueError(f"butter_lowpass_sos: the cutoff {cutoff_hz} Hz must lie in (0, fs/2 = {fs / 2:g} Hz)")
    m = np.arange(-order + 1, order, 2)
    analog = -np.exp(1j * math.pi * m / (2 * order))  # the prototype's poles, cutoff 1 rad/s
    wn = 2.0 * cutoff_hz / fs  # normalised to Nyquist, then pre-warped at scipy's internal fs = 2
    warped = 2.0 * 2.0 * math.tan(math.pi * wn / 2.0)
    p = warped * analog
    k = warped ** order
    fs2 = 4.0
    z_poles = (fs2 + p) / (fs2 - p)
    gain = k * np.real(1.0 / np.prod(fs2 - p))
    upper = z_poles[z_poles.imag > 0]
    upper = upper[np.argsort(-np.abs(1.0 - np.abs(upper)), kind="stable")]  # nearest the unit circle last
    sos = np.zeros((upper.size, 6))
    for i, pole in enumerate(upper):
        sos[i] = [1.0, 2.0, 1.0, 1.0, -(pole + pole.conjugate()).real, (pole * pole.conjugate()).real]
    sos[0, :3] *= gain
    return sos


def padlen(sos: np.ndarray) -> int:
    """The samples sosfiltfilt extends the record by at each end (fewer for first-order sections)."""
    sos = np.asarray(sos, dtype=float)
    ntaps = 2 * len(sos) + 1 - min(int((sos[:, 2] == 0).sum()), int((sos[:, 5] == 0).sum()))
    return 3 * ntaps


def _step_states(sos: np.ndarray) -> np.ndarray:
    """(sections, 2): each section's transposed-direct-form state in steady state under a unit
    step into the cascade (scipy.signal.sosfilt_zi)."""
    zi, scale = np.empty((len(sos), 2)), 1.0
    for i, (b0, b1, b2, _, a1, a2) in enumerate(sos):
        i_minus_a = np.array([[1.0 + a1, -1.0], [a2, 1.0]])
        zi[i] = scale * np.linalg.solve(i_minus_a, np.array([b1 - a1 * b0, b2 - a2 * b0]))
        scale *= (b0 + b1 + b2) / (1.0 + a1 + a2)
    return zi


def _sosfilt(sos: np.ndarray, x: np.ndarray, zi: np.ndarray) -> np.ndarray:
    """The cascade applied to x from the states zi: per section y_n + a1 y_n-1 + a2 y_n-2 =
    b0 x_n + b1 x_n-1 + b2 x_n-2, the states entering the first two rows, solved as a banded
    triangular system."""
    from scipy.linalg.lapack import dtbtrs

    y = x
    n = y.size
    for (b0, b1, b2, _, a1, a2), (z0, z1) in zip(sos, zi):
        r = b0 * y
        r[1:] += b1 * y[:-1]
        r[2:] += b2 * y[:-2]
        r[0] += z0
        r[1] += z1
        band = np.empty((3, n))
        band[0], band[1], band[2] = 1.0, a1, a2  # A[j+1, j] = a1, A[j+2, j] = a2 (lower band storage)
        y, info = dtbtrs(band, r[:, None], uplo="L")
        if info != 0:
            raise ArithmeticError(f"the Butterworth recursion could not be solved (LAPACK tbtrs info {info})")
        y = y[:, 0]
    return y


def sosfiltfilt(sos, x) -> np.ndarray:
    """Zero-phase filtering of the 1-D record x by the sections (scipy.signal.sosfiltfilt with its
    defaults: odd extension by padlen(sos) samples, steady-state initial states)."""
    sos, x = np.asarray(sos, dtype=float), np.asarray(x, dtype=float)
    if sos.ndim != 2 or sos.shape[1] != 6 or not np.all(sos[:, 3] == 1.0):
        raise ValueError(f"sosfiltfilt needs sections [b0 b1 b2 1 a1 a2] (shape (n, 6), a0 = 1), got shape {sos.shape}")
    edge = padlen(sos)
    if x.ndim != 1 or x.size <= edge:
        raise ValueError(f"sosfiltfilt needs a 1-D record longer than {edge} samples, got shape {x.shape}")
    ext = np.concatenate((2 * x[0] - x[edge:0:-1], x, 2 * x[-1] - x[-2:-(edge + 2):-1]))
    zi = _step_states(sos)
    y = _sosfilt(sos, ext, zi * ext[0])
    y = _sosfilt(sos, y[::-1].copy(), zi * y[-1])[::-1]
    return y[edge:-edge]


def hann_periodic(n: int) -> np.ndarray:
    """The periodic Hann window of n points (scipy.signal.get_window("hann", n))."""
    fac = np.linspace(-math.pi, math.pi, n + 1)
    return (0.5 + 0.5 * np.cos(fac))[:n]
