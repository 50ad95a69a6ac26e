"""Plain numpy float64 twins of the law semantics, for tests only (ARCHITECTURE.md, "One meaning").

``ref_run_program`` interprets a law's instructions one by one; ``ref_commands`` adds the
NaN/Inf hold, the Heaviside and the 2-tick guard per line. Start state of every line:
line 0 (OFF), previous request 0, ``ticks_in_state = GUARD_MIN_TICKS`` so that the first
change is allowed at once. The kernel starts an evaluation from the same state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from protocol.constants import (
    BOTTOM_TAPS,
    GUARD_MIN_TICKS,
    HARMONIC_FREQUENCIES_HZ,
    LEFT_TAPS,
    LONG_MOVING_AVERAGE_SAMPLES,
    MOVING_AVERAGE_SAMPLES,
    N_VALVE_LINES,
    RIGHT_TAPS,
    SAMPLE_RATE_HZ,
    TOP_TAPS,
)
from protocol.inputs import InputKind, parse_input
from protocol.law import LawSpec

FloatArray = npt.NDArray[np.float64]


def ref_operator(name: str, a: np.float64, b: np.float64) -> np.float64:
    """One operator in IEEE float64, never raising (log10 is log10 of |a|)."""
    with np.errstate(all="ignore"):
        if name == "+":
            return np.float64(a + b)
        if name == "-":
            return np.float64(a - b)
        if name == "*":
            return np.float64(a * b)
        if name == "/":
            return np.float64(np.divide(a, b))
        if name == "sin":
            return np.float64(np.sin(a))
        if name == "cos":
            return np.float64(np.cos(a))
        if name == "tanh":
            return np.float64(np.tanh(a))
        if name == "log10":
            return np.float64(np.log10(np.abs(a)))
    raise ValueError(f"unknown operator {name!r}")


def ref_initial_registers(law: LawSpec, input_values: npt.ArrayLike) -> FloatArray:
    """The register file at the start of a tick: inputs, outputs 0, the law's constants."""
    values = np.asarray(input_values, dtype=np.float64)
    if values.shape != (law.n_inputs,):
        raise ValueError(f"expected {law.n_inputs} input values, got shape {values.shape}")
    return np.concatenate([values, np.zeros(law.n_outputs), np.asarray(law.constants, dtype=np.float64)])


def ref_run_program(law: LawSpec, registers: npt.ArrayLike) -> FloatArray:
    """Output register values after running every instruction once.

    ``registers`` is either the N_s input values (outputs then start at 0 and constants
    come from the law) or a whole initial register file of N_r values (copied).
    """
    given = np.asarray(registers, dtype=np.float64)
    r = given.copy() if given.shape == (law.n_registers,) else ref_initial_registers(law, given)
    for row, (op1, op2, _, dest) in enumerate(law.instructions):
        r[dest] = ref_operator(law.operator_name(row), r[op1], r[op2])
    return r[law.n_inputs : law.first_constant_register].copy()


@dataclass
class RefLines:
    """Per tick and line: the valve command, plus per-line counters."""

    lines: npt.NDArray[np.int8]
    nan_holds: npt.NDArray[np.int64]
    deferrals: npt.NDArray[np.int64]
    switches: npt.NDArray[np.int64]


def ref_lines(outputs_per_tick: npt.ArrayLike) -> RefLines:
    """NaN/Inf hold, Heaviside and 2-tick guard on outputs (n_ticks x 1 or n_ticks x 4).

    With one output, all four lines follow it; with four, line e follows output e.
    """
    y = np.asarray(outputs_per_tick, dtype=np.float64)
    n_ticks, n_outputs = y.shape
    lines = np.zeros((n_ticks, N_VALVE_LINES), dtype=np.int8)
    nan_holds = np.zeros(N_VALVE_LINES, dtype=np.int64)
    deferrals = np.zeros(N_VALVE_LINES, dtype=np.int64)
    switches = np.zeros(N_VALVE_LINES, dtype=np.int64)
    line = [0] * N_VALVE_LINES
    request = [0] * N_VALVE_LINES
    ticks_in_state = [GUARD_MIN_TICKS] * N_VALVE_LINES
    for k in range(n_ticks):
        for e in range(N_VALVE_LINES):
            value = y[k, e if n_outputs == N_VALVE_LINES else 0]
            if np.isfinite(value):
                request[e] = 1 if value > 0 else 0
            else:
                nan_holds[e] += 1
            if request[e] != line[e] and ticks_in_state[e] >= GUARD_MIN_TICKS:
                line[e] = request[e]
                ticks_in_state[e] = 1
                switches[e] += 1
            else:
                ticks_in_state[e] += 1
                deferrals[e] += request[e] != line[e]
            lines[k, e] = line[e]
    return RefLines(lines, nan_holds, deferrals, switches)


def ref_outputs(law: LawSpec, input_values_per_tick: npt.ArrayLike) -> FloatArray:
    """Output register values per tick (n_ticks x n_outputs)."""
    values = np.asarray(input_values_per_tick, dtype=np.float64)
    return np.array([ref_run_program(law, row) for row in values]).reshape(len(values), law.n_outputs)


def ref_commands(law: LawSpec, input_values_per_tick: npt.ArrayLike) -> npt.NDArray[np.int8]:
    """Valve commands per tick (n_ticks x 4 lines) of ``law`` on the given input values."""
    return ref_lines(ref_outputs(law, input_values_per_tick)).lines


def ref_harmonic_inputs(names: list[str], n_ticks: int, first_index: int = 0) -> FloatArray:
    """h_j = sin(2 pi (k mod P_j) / P_j), P_j = F_RT / f_j samples, for k = first_index.. (k = 0 gives 0).

    Only harmonic names are allowed; the period is rounded to whole samples, which is
    exact for every f_j (periods 200, 100, 40, 20, 10, 8, 6, 5, 4).
    """
    k = np.arange(first_index, first_index + n_ticks, dtype=np.int64)
    columns = []
    for name in names:
        binding = parse_input(name)
        if binding.kind is not InputKind.HARMONIC:
            raise ValueError(f"{name} is not a harmonic input")
        period = round(SAMPLE_RATE_HZ / HARMONIC_FREQUENCIES_HZ[binding.index])
        columns.append(np.sin(2.0 * np.pi * (k % period) / period))
    return np.stack(columns, axis=1) if columns else np.zeros((n_ticks, 0))


UNIT_ROUNDOFF = 2.0**-53
MEAN_TOLERANCE_UNITS = 256
"""|sbar - exact| <= MEAN_TOLERANCE_UNITS * u * mean |Cp| over the window (docs/kernel.md)."""


def _exact_sum(values: FloatArray) -> float:
    """Correctly rounded sum of finite values; IEEE semantics (NaN, +-inf) otherwise."""
    if np.isfinite(values).all():
        return math.fsum(values.tolist())
    with np.errstate(all="ignore"):
        return float(np.sum(values))


@dataclass
class RefWindows:
    """Per tick and sensor: the exact moving mean, the fluctuation, and the mean's error bound."""

    means: FloatArray
    fluctuations: FloatArray
    mean_tolerance: FloatArray


def ref_windows(cp: npt.ArrayLike, window: int = MOVING_AVERAGE_SAMPLES) -> RefWindows:
    """Moving means over the last ``window`` samples (the current one included; fewer at the start).

    ``cp`` is n_ticks x n_sensors, the whole stream since a fresh kernel state (evaluations
    included: the kernel's windows carry across them). Sums are exact (math.fsum).
    """
    x = np.asarray(cp, dtype=np.float64)
    n_ticks, n_sensors = x.shape
    means = np.empty_like(x)
    tolerance = np.empty_like(x)
    for k in range(n_ticks):
        rows = x[max(0, k - window + 1) : k + 1]
        count = len(rows)
        for c in range(n_sensors):
            means[k, c] = _exact_sum(rows[:, c]) / count
            with np.errstate(all="ignore"):
                tolerance[k, c] = MEAN_TOLERANCE_UNITS * UNIT_ROUNDOFF * float(np.mean(np.abs(rows[:, c])))
    with np.errstate(all="ignore"):
        fluctuations = x - means
    return RefWindows(means, fluctuations, tolerance)


def ref_morlet(fluctuation: npt.ArrayLike, psi: npt.ArrayLike) -> FloatArray:
    """s_hat(n) = sum_m psi_m s'(n - 199 + m) per tick, s' taken as 0 before the first tick (exact sums)."""
    s = np.asarray(fluctuation, dtype=np.float64)
    weights = np.asarray(psi, dtype=np.float64)
    taps = len(weights)
    padded = np.concatenate([np.zeros(taps - 1), s])
    out = np.empty(len(s))
    for n in range(len(s)):
        with np.errstate(all="ignore"):
            out[n] = _exact_sum(weights * padded[n : n + taps])
    return out


def ref_group_inputs(cp: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Per tick: dlr, dtb, dlr1s, dtb1s (docs/laws.md) and an error bound of each (fresh-state stream).

    dlr = mean of sbar over the left taps - over the right taps, dtb the same top - bottom;
    dlr1s, dtb1s = the 1 s moving means of the per-tick raw-Cp group differences.
    """
    x = np.asarray(cp, dtype=np.float64)
    windows = ref_windows(x)
    groups = [(LEFT_TAPS, RIGHT_TAPS), (TOP_TAPS, BOTTOM_TAPS)]
    values = np.empty((len(x), 4))
    bounds = np.empty((len(x), 4))
    for g, (plus, minus) in enumerate(groups):
        a = [t - 1 for t in plus]
        b = [t - 1 for t in minus]
        with np.errstate(all="ignore"):
            values[:, g] = windows.means[:, a].mean(axis=1) - windows.means[:, b].mean(axis=1)
            magnitude = np.abs(windows.means[:, a + b]).max(axis=1)
            bounds[:, g] = windows.mean_tolerance[:, a + b].max(axis=1) * 2 + 16 * UNIT_ROUNDOFF * magnitude
            raw = x[:, a].mean(axis=1) - x[:, b].mean(axis=1)
            raw_magnitude = np.abs(x[:, a + b]).max(axis=1)
        long = ref_windows(raw[:, None], LONG_MOVING_AVERAGE_SAMPLES)
        values[:, 2 + g] = long.means[:, 0]
        spread = ref_windows(raw_magnitude[:, None], LONG_MOVING_AVERAGE_SAMPLES).means[:, 0]
        bounds[:, 2 + g] = long.mean_tolerance[:, 0] * 2 + 16 * UNIT_ROUNDOFF * spread
    return values, bounds
