"""Fixed tables behind the law inputs: harmonic periods and sine tables, Morlet wavelets."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from protocol.constants import (
    HARMONIC_FREQUENCIES_HZ,
    MORLET_CENTRE_FREQUENCIES_HZ,
    MORLET_SIGMA_S,
    MORLET_TAPS,
    SAMPLE_RATE_HZ,
)


def harmonic_periods() -> NDArray[np.int64]:
    """Period in samples of each h_j (every f_j divides F_RT: 200, 100, ..., 4)."""
    periods = [round(SAMPLE_RATE_HZ / f) for f in HARMONIC_FREQUENCIES_HZ]
    for f, p in zip(HARMONIC_FREQUENCIES_HZ, periods, strict=True):
        if abs(SAMPLE_RATE_HZ / f - p) > 1e-9:
            raise ValueError(f"harmonic {f} Hz is not a whole number of samples at {SAMPLE_RATE_HZ} Hz")
    return np.array(periods, dtype=np.int64)


def harmonic_table() -> NDArray[np.float64]:
    """h_j(k) = sin(2 pi (k mod P_j) / P_j) for k mod P_j in 0..P_j-1, row j (padded with 0).

    Phases at a multiple of a half period are exactly 0 and quarter periods exactly +-1, so
    h_j(0) = 0 for every j (the 0/0 = NaN cases of harmonic laws are exact, not rounding noise).
    """
    periods = harmonic_periods()
    table = np.zeros((len(periods), int(periods.max())), dtype=np.float64)
    for j, period in enumerate(periods):
        m = np.arange(period)
        values = np.sin(2.0 * np.pi * m / period)
        values[(2 * m) % period == 0] = 0.0
        quarter = (4 * m) % period == 0
        values[quarter & ((4 * m) // period % 4 == 1)] = 1.0
        values[quarter & ((4 * m) // period % 4 == 3)] = -1.0
        table[j, :period] = values
    return table


def morlet_kernels() -> NDArray[np.float64]:
    """psi_k(tau_m), tau_m = (m - 99.5)/F_RT, m = 0..199, one row per centre frequency (no dt factor)."""
    tau = (np.arange(MORLET_TAPS, dtype=np.float64) - (MORLET_TAPS - 1) / 2.0) / SAMPLE_RATE_HZ
    sigma = MORLET_SIGMA_S
    envelope = np.exp(-(tau**2) / (2.0 * sigma**2)) / (np.sqrt(2.0 * np.pi) * sigma)
    rows = [envelope * np.cos(2.0 * np.pi * fc * tau) for fc in MORLET_CENTRE_FREQUENCIES_HZ]
    return np.ascontiguousarray(np.array(rows, dtype=np.float64))
