"""Numbers behind the spectral figures: Welch PSD, dominant frequency, duty cycle, coherence, one period.

Frequencies come out in Hz; the figures show them as St_H = f H / U_inf.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from protocol.constants import SAMPLE_RATE_HZ

MAX_SEGMENT = 2000
"""Longest Welch segment: 1 s at 2 kHz, so 1 Hz resolution (St_H 0.02)."""


def welch_segment(n_samples: int, longest: int = MAX_SEGMENT) -> int:
    """Segment length for Welch: the whole signal up to ``longest`` samples."""
    if n_samples < 2:
        raise ValueError(f"a spectrum needs at least 2 samples; got {n_samples}")
    return int(min(n_samples, longest))


def psd(
    signal: NDArray[np.floating], rate_hz: float = SAMPLE_RATE_HZ, segment: int | None = None
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """One-sided Welch PSD (mean removed, Hann window, half overlap): (f in Hz, S in 1/Hz)."""
    from scipy.signal import welch

    x = np.asarray(signal, dtype=np.float64)
    nperseg = welch_segment(x.size) if segment is None else int(segment)
    f, s = welch(x, fs=rate_hz, nperseg=nperseg, detrend="constant", scaling="density")
    return np.asarray(f, dtype=np.float64), np.asarray(s, dtype=np.float64)


def dominant_frequency(f: NDArray[np.float64], s: NDArray[np.float64]) -> float | None:
    """Frequency of the largest PSD value above 0 Hz (log-parabola refined); None for a flat PSD."""
    positive = f > 0
    if not positive.any():
        return None
    fp, sp = f[positive], s[positive]
    peak = int(np.argmax(sp))
    if not sp[peak] > 0:
        return None
    if 0 < peak < sp.size - 1 and sp[peak - 1] > 0 and sp[peak + 1] > 0:
        left, centre, right = np.log(sp[peak - 1 : peak + 2])
        curvature = left - 2.0 * centre + right
        if curvature < 0:
            offset = 0.5 * (left - right) / curvature
            return float(fp[peak] + offset * (fp[1] - fp[0]))
    return float(fp[peak])


def duty_cycle(command: NDArray[np.floating]) -> float:
    """Fraction of samples ON (for mean-of-lines signals, the mean valve opening)."""
    u = np.asarray(command, dtype=np.float64)
    if u.size == 0:
        raise ValueError("the duty cycle of an empty command is undefined")
    return float(u.mean())


def coherence_segment(n_samples: int) -> int:
    """Segment length for coherence: at least 8 segments (one segment would make it 1 everywhere)."""
    if n_samples < 32:
        raise ValueError(f"a coherence needs at least 32 samples; got {n_samples}")
    return int(max(16, min(512, n_samples // 8)))


def coherence_amplitude(
    x: NDArray[np.floating],
    y: NDArray[np.floating],
    rate_hz: float = SAMPLE_RATE_HZ,
    segment: int | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """|Psi_xy| = |G_xy| / sqrt(G_x G_y) (paper eq. 5.2) from scipy's magnitude-squared coherence.

    NaN where a signal has no power (0/0, e.g. at 0 Hz after the mean is removed).
    """
    from scipy.signal import coherence

    a = np.asarray(x, dtype=np.float64)
    b = np.asarray(y, dtype=np.float64)
    if a.shape != b.shape:
        raise ValueError(f"coherence needs signals of one length; got {a.shape} and {b.shape}")
    nperseg = coherence_segment(a.size) if segment is None else int(segment)
    with np.errstate(invalid="ignore", divide="ignore"):
        f, c = coherence(a, b, fs=rate_hz, nperseg=nperseg, detrend="constant")
    magnitude = np.asarray(c, dtype=np.float64)
    magnitude = np.where(np.isfinite(magnitude), np.clip(magnitude, 0.0, 1.0), np.nan)
    return np.asarray(f, dtype=np.float64), np.sqrt(magnitude)


def period_start(command: NDArray[np.floating], period: int, start: int = 0) -> int:
    """Index of the first rising edge at or after ``start`` leaving ``period`` samples (else ``start``)."""
    u = np.asarray(command, dtype=np.float64)
    if period < 1:
        raise ValueError(f"period = {period} samples; give at least 1")
    if u.size < start + period:
        raise ValueError(f"the command has {u.size} samples; one period of {period} from {start} needs more")
    rises = np.flatnonzero(u[start + 1 :] > u[start:-1])
    first = start + 1 + int(rises[0]) if rises.size else start
    return min(first, u.size - period)


def one_period(command: NDArray[np.floating], period: int, start: int = 0) -> NDArray[np.float64]:
    """``period`` samples of the command from its first rising edge at or after ``start``."""
    first = period_start(command, period, start)
    return np.asarray(command, dtype=np.float64)[first : first + period].copy()
