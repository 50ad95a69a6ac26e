"""The one tick kernel: volts -> Cp -> features -> law -> NaN hold -> Heaviside -> 1 ms guard.

Every use of a law (real-time loop, pre-evaluation, batch campaigns, analysis) runs this
kernel on a ``CompiledLaw``; it mutates the flat state arrays it is given and allocates nothing.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from protocol.constants import GUARD_MIN_TICKS
from rt_loop.law import layout as L
from rt_loop.law._jit import keep_alive, kernel_jit, kernel_jit_inline
from rt_loop.law.features import harmonic_periods, harmonic_table, morlet_kernels

_HARMONIC_TABLE = harmonic_table()
_HARMONIC_PERIODS = harmonic_periods()
_MORLET = morlet_kernels()

_MA = L.MA
_NS = L.NS
_NL = L.NL
_LMA = L.LMA
_LEFT = np.array(L.LEFT, dtype=np.int64)
_RIGHT = np.array(L.RIGHT, dtype=np.int64)
_TOP = np.array(L.TOP, dtype=np.int64)
_BOTTOM = np.array(L.BOTTOM, dtype=np.int64)
_INV_MA = 1.0 / L.MA  # what 1.0 / count gives once the window is full (the same bits)
_INV_LMA = 1.0 / L.LMA
_INV_LEFT = 1.0 / len(L.LEFT)
_INV_RIGHT = 1.0 / len(L.RIGHT)
_INV_TOP = 1.0 / len(L.TOP)
_INV_BOTTOM = 1.0 / len(L.BOTTOM)
_GUARD = GUARD_MIN_TICKS


@dataclass
class KernelState:
    """The kernel's preallocated state: ``f`` float64 and ``i`` int64 flat arrays (see layout.py)."""

    f: NDArray[np.float64]
    i: NDArray[np.int64]


@dataclass(frozen=True)
class WindowStats:
    """What the kernel accumulated over the ticks flagged ``in_window``."""

    window_ticks: int
    mean_cp: float
    mean_cp_per_tap: list[float]
    duty_cycle: list[float]
    switch_count: list[int]
    nan_holds: int
    guard_deferrals: int
    nonfinite_ticks: int
    saturated_ticks: int
    q_window_pa: float | None = None
    """q from the Pitot channel averaged over the window (None without a Pitot channel or
    finite readings); when set, ``mean_cp`` and ``mean_cp_per_tap`` are divided by it."""


def new_state() -> KernelState:
    """Fresh state: identity calibration, no saturation limits, lines OFF and free to switch."""
    state = KernelState(f=np.zeros(L.F_SIZE, dtype=np.float64), i=np.zeros(L.I_SIZE, dtype=np.int64))
    set_calibration(state, np.ones(L.NS), np.zeros(L.NS))
    state.i[L.I_TICKS_IN_STATE : L.I_TICKS_IN_STATE + L.NL] = GUARD_MIN_TICKS
    state.i[L.I_PITOT_CHANNEL] = -1
    return state


def set_calibration(
    state: KernelState,
    scale: NDArray[np.float64] | list[float],
    bias: NDArray[np.float64] | list[float],
    min_v: NDArray[np.float64] | list[float] | None = None,
    max_v: NDArray[np.float64] | list[float] | None = None,
    q_pa: float | None = None,
) -> None:
    """Cp_i = scale_i * v_i + bias_i; a volt outside [min_v, max_v] counts as saturated.

    ``q_pa``: the dynamic pressure this calibration divides by, so that ``window_stats`` can
    put the window's mean Cp on the window's Pitot q (``set_pitot``).
    """
    state.f[L.F_SCALE : L.F_SCALE + L.NS] = scale
    state.f[L.F_BIAS : L.F_BIAS + L.NS] = bias
    state.f[L.F_VMIN : L.F_VMIN + L.NS] = -np.inf if min_v is None else min_v
    state.f[L.F_VMAX : L.F_VMAX + L.NS] = np.inf if max_v is None else max_v
    state.f[L.F_Q_CAL] = 0.0 if q_pa is None else q_pa


def set_pitot(state: KernelState, channel: int, gain_pa_per_v: float, zero_v: float) -> None:
    """Average volts[channel] over every window: q = gain * (mean volts - zero) (ARCHITECTURE.md).

    Every ``volts`` given to ``tick`` must then hold that channel (the loop's full read buffer).
    """
    if channel < L.NS:
        raise ValueError(
            f"Pitot channel {channel} is a sensor channel; give its index after the {L.NS} sensors"
        )
    state.i[L.I_PITOT_CHANNEL] = channel
    state.f[L.F_PITOT_GAIN] = gain_pa_per_v
    state.f[L.F_PITOT_ZERO] = zero_v


def reset_accumulators(state: KernelState) -> None:
    """Zero the window statistics (not the signals, the moving averages nor the guard)."""
    state.f[L.F_ACC_MEAN : L.F_ACC_TAP + L.NS] = 0.0
    state.f[L.F_ACC_PITOT] = 0.0
    state.i[L.I_WINDOW_TICKS : L.I_SATURATED + 1] = 0
    state.i[L.I_PITOT_TICKS] = 0


def window_stats(state: KernelState) -> WindowStats:
    """Read the accumulators into plain Python numbers (mean Cp on the window's q, see ``set_pitot``)."""
    f, i = state.f, state.i
    ticks = int(i[L.I_WINDOW_TICKS])
    denominator = max(ticks, 1)
    q_window = _window_q(state)
    rescale = 1.0 if q_window is None else float(f[L.F_Q_CAL]) / q_window
    return WindowStats(
        window_ticks=ticks,
        mean_cp=rescale * float(f[L.F_ACC_MEAN]) / denominator,
        mean_cp_per_tap=[rescale * float(v) / denominator for v in f[L.F_ACC_TAP : L.F_ACC_TAP + L.NS]],
        duty_cycle=[int(v) / denominator for v in i[L.I_ON_TICKS : L.I_ON_TICKS + L.NL]],
        switch_count=[int(v) for v in i[L.I_SWITCHES : L.I_SWITCHES + L.NL]],
        nan_holds=int(i[L.I_NAN_HOLDS]),
        guard_deferrals=int(i[L.I_DEFERRALS]),
        nonfinite_ticks=int(i[L.I_NONFINITE]),
        saturated_ticks=int(i[L.I_SATURATED]),
        q_window_pa=q_window,
    )


def _window_q(state: KernelState) -> float | None:
    """gain * (mean Pitot volts over the window - zero), when it is a positive number and the
    calibration's own q is known; None otherwise (the calibration's q then stands)."""
    f, i = state.f, state.i
    readings = int(i[L.I_PITOT_TICKS])
    if i[L.I_PITOT_CHANNEL] < 0 or readings == 0 or not f[L.F_Q_CAL] > 0.0:
        return None
    q = float(f[L.F_PITOT_GAIN] * (f[L.F_ACC_PITOT] / readings - f[L.F_PITOT_ZERO]))
    return q if np.isfinite(q) and q > 0.0 else None


def lines(state: KernelState) -> list[int]:
    """The 4 valve line states the guard holds now."""
    return [int(v) for v in state.i[L.I_LINE : L.I_LINE + L.NL]]


@kernel_jit_inline
def _rebuild_suffix(sf: NDArray[np.float64], ring: int, pos: int, window: int) -> None:
    """At ring slot p, the sum of the block's samples from p to the block's newest (slot pos - 1).

    Summed from the newest sample back, from the ring alone: no earlier sample leaves a trace.
    The ring holds ``window`` (sample, suffix) pairs.
    """
    acc = 0.0
    for m in range(pos - 1, -1, -1):
        acc += sf[ring + 2 * m]
        sf[ring + 2 * m + 1] = acc
    for m in range(window - 1, pos, -1):
        acc += sf[ring + 2 * m]
        sf[ring + 2 * m + 1] = acc


@kernel_jit_inline
def _group_difference(sf: NDArray[np.float64], base: int, index: int) -> float:
    """Mean of ``sf[base + tap]`` over the left (index 0) or top (1) taps minus the right or bottom."""
    plus = 0.0
    minus = 0.0
    if index == 0:
        for t in range(_LEFT.shape[0]):
            plus += sf[base + _LEFT[t]]
        for t in range(_RIGHT.shape[0]):
            minus += sf[base + _RIGHT[t]]
        return plus * _INV_LEFT - minus * _INV_RIGHT
    for t in range(_TOP.shape[0]):
        plus += sf[base + _TOP[t]]
    for t in range(_BOTTOM.shape[0]):
        minus += sf[base + _BOTTOM[t]]
    return plus * _INV_TOP - minus * _INV_BOTTOM


@kernel_jit_inline
def _update_long_means(sf: NDArray[np.float64], si: NDArray[np.int64]) -> None:
    """1 s window-exact means of the raw-Cp group differences (same suffix + prefix scheme, LMA samples)."""
    pos = si[L.I_LONG_POS]
    count = si[L.I_LONG_COUNT]
    inverse = _INV_LMA
    if count < _LMA:
        count += 1
        si[L.I_LONG_COUNT] = count
        inverse = 1.0 / count
    after = pos + 1 if pos + 1 < _LMA else 0
    for g in range(L.N_GROUP_SIGNALS):
        value = _group_difference(sf, L.F_CP, g)
        ring = L.F_LONG_RING + 2 * _LMA * g
        phase = (g * _LMA) // L.N_GROUP_SIGNALS
        if pos == phase:
            _rebuild_suffix(sf, ring, pos, _LMA)
            prefix = value
        else:
            prefix = sf[L.F_LONG_PREFIX + g] + value
        older = 0.0 if after == phase else sf[ring + 2 * after + 1]
        sf[L.F_LONG_PREFIX + g] = prefix
        sf[ring + 2 * pos] = value
        sf[L.F_LONG_MEAN + g] = (older + prefix) * inverse
    si[L.I_LONG_POS] = after


@kernel_jit_inline
def _update_signals(
    sf: NDArray[np.float64], si: NDArray[np.int64], volts: NDArray[np.float64]
) -> tuple[float, bool, bool]:
    """Calibrate, update moving averages and fluctuation rings; return (sum Cp, nonfinite, saturated).

    The window sum of channel c is (suffix sum of the part of the previous block still in the
    window) + (prefix sum of the current block): both are sums over window samples only, so a
    sample that has left the window (huge, NaN or Inf) leaves no trace and a window of zeros
    sums to exactly 0. Channel c starts a block at ring position c * MA // NS.
    """
    pos = si[L.I_POS]
    count = si[L.I_COUNT]
    inverse = _INV_MA
    if count < _MA:
        count += 1
        si[L.I_COUNT] = count
        inverse = 1.0 / count
    after = pos + 1 if pos + 1 < _MA else 0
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
        ring = L.F_MA_RING + 2 * _MA * c
        phase = (c * _MA) // _NS
        if pos == phase:
            _rebuild_suffix(sf, ring, pos, _MA)
            prefix = cp
        else:
            prefix = sf[L.F_PREFIX + c] + cp
        older = 0.0 if after == phase else sf[ring + 2 * after + 1]
        sf[L.F_PREFIX + c] = prefix
        sf[ring + 2 * pos] = cp
        mean = (older + prefix) * inverse
        fluct = cp - mean
        sf[L.F_CP + c] = cp
        sf[L.F_MEAN + c] = mean
        sf[L.F_FLUCT + c] = fluct
        fring = L.F_FLUCT_RING + c * 2 * _MA
        sf[fring + pos] = fluct
        sf[fring + pos + _MA] = fluct
        cp_sum += cp
    si[L.I_POS] = after
    _update_long_means(sf, si)
    return cp_sum, nonfinite, saturated


@kernel_jit_inline
def _morlet(law_i: NDArray[np.int32], sf: NDArray[np.float64], si: NDArray[np.int64]) -> None:
    """s_hat(n) = sum_m psi(tau_m) s'(n - 199 + m) for the (sensor, filter) pairs the law reads."""
    n_pairs = law_i[L.L_N_PAIRS]
    if n_pairs == 0:
        return
    start = si[L.I_POS]  # the oldest of the last 200 samples, just overwritten slot + 1
    base = law_i[L.L_PAIRS]
    for p in range(n_pairs):
        sensor = law_i[base + 2 * p]
        filt = law_i[base + 2 * p + 1]
        ring = L.F_FLUCT_RING + sensor * 2 * _MA + start
        acc = 0.0
        for m in range(_MA):
            acc += _MORLET[filt, m] * sf[ring + m]
        sf[L.F_MORLET_OUT + p] = acc


@kernel_jit_inline
def _run_program(
    law_i: NDArray[np.int32], law_f: NDArray[np.float64], sf: NDArray[np.float64], k: int
) -> None:
    """Initialise the registers from the signals and run the effective instructions."""
    n_instr = law_i[L.L_N_INSTRUCTIONS]
    n_inputs = law_i[L.L_N_INPUTS]
    n_outputs = law_i[L.L_N_OUTPUTS]
    n_constants = law_i[L.L_N_CONSTANTS]
    bind = law_i[L.L_BINDINGS]
    regs = L.F_REGS
    for r in range(n_inputs):
        kind = law_i[bind + 3 * r]
        sensor = law_i[bind + 3 * r + 1]
        index = law_i[bind + 3 * r + 2]
        value = 0.0
        if kind == L.KIND_FLUCTUATION:
            value = sf[L.F_FLUCT + sensor]
        elif kind == L.KIND_MOVING_AVERAGE:
            value = sf[L.F_MEAN + sensor]
        elif kind == L.KIND_RAW:
            value = sf[L.F_CP + sensor]
        elif kind == L.KIND_MORLET:
            value = sf[L.F_MORLET_OUT + index]
        elif kind == L.KIND_HARMONIC:
            value = _HARMONIC_TABLE[index, k % _HARMONIC_PERIODS[index]]
        elif kind == L.KIND_GROUP:
            value = _group_difference(sf, L.F_MEAN, index) if index < 2 else sf[L.F_LONG_MEAN + index - 2]
        sf[regs + r] = value
    for o in range(n_outputs):
        sf[regs + n_inputs + o] = 0.0
    first_constant = regs + n_inputs + n_outputs
    for c in range(n_constants):
        sf[first_constant + c] = law_f[c]
    prog = law_i[L.L_PROGRAM]
    for n in range(n_instr):
        row = prog + 4 * n
        a = sf[regs + law_i[row]]
        b = sf[regs + law_i[row + 1]]
        op = law_i[row + 2]
        if op == 0:
            result = a + b
        elif op == 1:
            result = a - b
        elif op == 2:
            result = a * b
        elif op == 3:
            result = a / b
        elif op == 4:
            result = np.sin(a)
        elif op == 5:
            result = np.cos(a)
        elif op == 6:
            result = np.tanh(a)
        else:
            result = np.log10(np.abs(a))
        sf[regs + law_i[row + 3]] = result


@kernel_jit_inline
def _drive_lines(
    law_i: NDArray[np.int32],
    sf: NDArray[np.float64],
    si: NDArray[np.int64],
    in_window: bool,
    u_out: NDArray[np.uint8],
) -> None:
    """NaN/Inf hold, Heaviside, and the 2-tick minimum ON/OFF guard per line (no queue)."""
    n_inputs = law_i[L.L_N_INPUTS]
    n_outputs = law_i[L.L_N_OUTPUTS]
    for e in range(_NL):
        counted = in_window and (n_outputs == _NL or e == 0)
        output = e if n_outputs == _NL else 0
        y = sf[L.F_REGS + n_inputs + output]
        if np.isfinite(y):
            request = 1 if y > 0.0 else 0
        else:
            request = si[L.I_REQUEST + e]
            if counted:
                si[L.I_NAN_HOLDS] += 1
        si[L.I_REQUEST + e] = request
        line = si[L.I_LINE + e]
        if request != line and si[L.I_TICKS_IN_STATE + e] >= _GUARD:
            line = request
            si[L.I_LINE + e] = line
            si[L.I_TICKS_IN_STATE + e] = 1
            if in_window:
                si[L.I_SWITCHES + e] += 1
        else:
            si[L.I_TICKS_IN_STATE + e] += 1
            if counted and request != line:
                si[L.I_DEFERRALS] += 1
        u_out[e] = line
        if in_window:
            si[L.I_ON_TICKS + e] += line


@kernel_jit_inline
def _accumulate(
    sf: NDArray[np.float64],
    si: NDArray[np.int64],
    volts: NDArray[np.float64],
    cp_sum: float,
    nonfinite: bool,
    saturated: bool,
    in_window: bool,
) -> None:
    """Count the tick and, in the window, add its Cp, sensor flags and Pitot volts to the J statistics."""
    si[L.I_TICKS] += 1
    if in_window:
        si[L.I_WINDOW_TICKS] += 1
        sf[L.F_ACC_MEAN] += cp_sum / _NS
        for c in range(_NS):
            sf[L.F_ACC_TAP + c] += sf[L.F_CP + c]
        pitot = si[L.I_PITOT_CHANNEL]
        if pitot >= 0:
            v = volts[pitot]
            if np.isfinite(v):
                sf[L.F_ACC_PITOT] += v
                si[L.I_PITOT_TICKS] += 1
        if nonfinite:
            si[L.I_NONFINITE] += 1
        if saturated:
            si[L.I_SATURATED] += 1


@kernel_jit
def tick(
    law_i: NDArray[np.int32],
    law_f: NDArray[np.float64],
    sf: NDArray[np.float64],
    si: NDArray[np.int64],
    volts: NDArray[np.float64],
    k: int,
    in_window: bool,
    u_out: NDArray[np.uint8],
) -> None:
    """One sample: ``u_out`` receives the 4 lines to apply at the next sample; k drives h_j."""
    cp_sum, nonfinite, saturated = _update_signals(sf, si, volts)
    _morlet(law_i, sf, si)
    _run_program(law_i, law_f, sf, k)
    _drive_lines(law_i, sf, si, in_window, u_out)
    _accumulate(sf, si, volts, cp_sum, nonfinite, saturated, in_window)
    keep_alive(law_i, law_f, sf, si, volts, u_out)


@kernel_jit
def run_block(
    law_i: NDArray[np.int32],
    law_f: NDArray[np.float64],
    sf: NDArray[np.float64],
    si: NDArray[np.int64],
    volts_block: NDArray[np.float64],
    k0: int,
    in_window: bool,
    u_block: NDArray[np.uint8],
) -> None:
    """Run ``tick`` over recorded samples (rows of ``volts_block``) with k = k0, k0 + 1, ..."""
    for n in range(volts_block.shape[0]):
        tick(law_i, law_f, sf, si, volts_block[n], k0 + n, in_window, u_block[n])
    keep_alive(law_i, law_f, sf, si, volts_block, u_block)


def warm_up() -> None:
    """Compile (or load from cache) the kernel before any deadline matters."""
    from rt_loop.law.compile import OFF_LAW

    state = new_state()
    volts = np.zeros((2, max(L.NS, 1)), dtype=np.float64)
    u_block = np.zeros((2, L.NL), dtype=np.uint8)
    run_block(OFF_LAW.law_i, OFF_LAW.law_f, state.f, state.i, volts, 0, True, u_block)
    tick(OFF_LAW.law_i, OFF_LAW.law_f, state.f, state.i, volts[0], 0, False, u_block[0])
