"""The tick as it was before the window-exact moving sums (a running sum, add new, subtract old).

Kept only so that bench/kernel.py can time the old and the new moving sums in the same run
(`tick_cost_ratio_vs_before`); it reuses the kernel's other stages and its state layout
(the running sum lives in the F_PREFIX slots).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from rt_loop.law import layout as L
from rt_loop.law._jit import keep_alive, kernel_jit, kernel_jit_inline
from rt_loop.law.kernel import _accumulate, _drive_lines, _morlet, _run_program

_MA = L.MA
_NS = L.NS


@kernel_jit_inline
def _update_signals_before(
    sf: NDArray[np.float64], si: NDArray[np.int64], volts: NDArray[np.float64]
) -> tuple[float, bool, bool]:
    """The old update: running sum += new - oldest, recomputed from the ring only when non-finite."""
    pos = si[L.I_POS]
    count = si[L.I_COUNT]
    if count < _MA:
        count += 1
        si[L.I_COUNT] = count
    inverse = 1.0 / count
    cp_sum = 0.0
    nonfinite = False
    saturated = False
    for c in range(_NS):
        v = volts[c]
        if v < sf[L.F_VMIN + c] or v > sf[L.F_VMAX + c]:
            saturated = True
        cp = sf[L.F_SCALE + c] * v + sf[L.F_BIAS + c]
        if not np.isfinite(cp):
            nonfinite = True
        ring = L.F_MA_RING + c * _MA
        running = sf[L.F_PREFIX + c] + cp - sf[ring + pos]
        sf[ring + pos] = cp
        if not np.isfinite(running):
            running = 0.0
            for m in range(_MA):
                running += sf[ring + m]
        sf[L.F_PREFIX + c] = running
        mean = running * inverse
        fluct = cp - mean
        sf[L.F_CP + c] = cp
        sf[L.F_MEAN + c] = mean
        sf[L.F_FLUCT + c] = fluct
        fring = L.F_FLUCT_RING + c * 2 * _MA
        sf[fring + pos] = fluct
        sf[fring + pos + _MA] = fluct
        cp_sum += cp
    si[L.I_POS] = pos + 1 if pos + 1 < _MA else 0
    return cp_sum, nonfinite, saturated


@kernel_jit
def tick_before(
    law_i: NDArray[np.int32],
    law_f: NDArray[np.float64],
    sf: NDArray[np.float64],
    si: NDArray[np.int64],
    volts: NDArray[np.float64],
    k: int,
    in_window: bool,
    u_out: NDArray[np.uint8],
) -> None:
    """``rt_loop.law.kernel.tick`` with the old moving sums."""
    cp_sum, nonfinite, saturated = _update_signals_before(sf, si, volts)
    _morlet(law_i, sf, si)
    _run_program(law_i, law_f, sf, k)
    _drive_lines(law_i, sf, si, in_window, u_out)
    _accumulate(sf, si, volts, cp_sum, nonfinite, saturated, in_window)
    keep_alive(law_i, law_f, sf, si, volts, u_out)


@kernel_jit
def run_block_before(
    law_i: NDArray[np.int32],
    law_f: NDArray[np.float64],
    sf: NDArray[np.float64],
    si: NDArray[np.int64],
    volts_block: NDArray[np.float64],
    k0: int,
    in_window: bool,
    u_block: NDArray[np.uint8],
) -> None:
    """``rt_loop.law.kernel.run_block`` with the old moving sums."""
    for n in range(volts_block.shape[0]):
        tick_before(law_i, law_f, sf, si, volts_block[n], k0 + n, in_window, u_block[n])
    keep_alive(law_i, law_f, sf, si, volts_block, u_block)
