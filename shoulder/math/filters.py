"""Zero-lag low-pass filtering of sampled signals (from :mod:`shoulder.io`, where it is still re-exported)."""

from __future__ import annotations

import numpy as np

from shoulder.errors import MotionError

__all__ = ["DEFAULT_CUTOFF_HZ", "lowpass"]

DEFAULT_CUTOFF_HZ = 6.0
"""Default cut-off of the marker low-pass filter, Hz (each of the two passes)."""


def lowpass(x, *, rate_hz: float, cutoff_hz: float) -> np.ndarray:
    """Zero-lag low-pass filter along axis 0.

    A 2nd-order Butterworth filter applied forwards and backwards (``scipy.signal.filtfilt``,
    odd extension at the ends): no phase lag, 4th-order roll-off, gain 1/2 (−6 dB) at
    ``cutoff_hz``. Without SciPy, a centred moving average of N = round(0.443 · rate / cutoff)
    samples (odd; −3 dB near ``cutoff_hz``) with the ends padded by reflection. A cut-off at or
    above the Nyquist frequency leaves ``x`` unchanged.
    """
    x = np.asarray(x, float)
    if cutoff_hz is None or cutoff_hz >= 0.5 * rate_hz:
        return x.copy()
    if not cutoff_hz > 0:
        raise ValueError(f"cutoff_hz={cutoff_hz!r}: must be a positive frequency")
    try:
        from scipy.signal import butter, filtfilt
    except ImportError:
        width = max(1, int(round(0.443 * rate_hz / cutoff_hz))) | 1
        if width == 1:
            return x.copy()
        half = width // 2
        if len(x) <= half:
            raise MotionError(f"{len(x)} frames are too few for a {width}-sample moving average")
        padded = np.concatenate([x[half:0:-1], x, x[-2 : -half - 2 : -1]], axis=0)
        kernel = np.ones(width) / width
        return np.apply_along_axis(lambda s: np.convolve(s, kernel, mode="valid"), 0, padded)
    b, a = butter(2, cutoff_hz / (0.5 * rate_hz))
    padlen = 3 * max(len(a), len(b))
    if len(x) <= padlen:
        raise MotionError(f"{len(x)} frames are too few to filter (at least {padlen + 1}); pass cutoff_hz=None (--cutoff-hz none)")
    return filtfilt(b, a, x, axis=0)
