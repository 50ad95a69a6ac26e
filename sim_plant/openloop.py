"""Open-loop evaluations on the plant alone: periodic command patterns over a timeline.

A periodic forcing is a command sequence that repeats every ``period`` samples with
``n_on`` samples ON. With at least 2 samples ON and 2 OFF (the 1 ms guard), the loop's
guard passes the sequence unchanged, so evaluating the sequence directly is exact; the
patterns here refuse anything the guard would alter. Timing follows the loop: the command
computed from sample k (the law's sample index k, 0 at the first law sample) is handed to
the plant at step k + 1 (the DAQ's output latch); the plant adds its own valve delay.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from protocol.timeline import PhaseTicks, seconds_to_ticks
from sim_plant import layout as L
from sim_plant._jit import keep_alive, plant_jit
from sim_plant.config import N_EDGES, N_TAPS, PlantConfig
from sim_plant.model import plant_step
from sim_plant.plant import new_plant_state
from sim_plant.state import PlantState

GUARD_MIN_SAMPLES: int = 2
"""1 ms minimum ON and OFF time at 2 kHz (protocol.GUARD_MIN_TICKS)."""

# Accumulator layout of ``run_pattern``.
A_SUM_MEAN_CP = 0
A_SUM_M = 1
A_SUM_V3 = 2
A_SUM_P0 = 3
A_TICKS = 4
A_TAPS = 8  # 16 per-tap sums
A_ON = A_TAPS + N_TAPS  # 4 on-tick counts
A_SWITCH = A_ON + N_EDGES  # 4 switch counts
N_ACC = A_SWITCH + N_EDGES


@dataclass(frozen=True)
class PeriodicCase:
    """A periodic forcing: ``n_on`` samples ON out of every ``period`` samples (SIPF)."""

    period: int
    n_on: int

    def __post_init__(self) -> None:
        if self.period < 2 * GUARD_MIN_SAMPLES:
            raise ValueError(
                f"period = {self.period} samples; periodic forcing needs at least "
                f"{2 * GUARD_MIN_SAMPLES} ({GUARD_MIN_SAMPLES} ON and {GUARD_MIN_SAMPLES} OFF)"
            )
        if not GUARD_MIN_SAMPLES <= self.n_on <= self.period - GUARD_MIN_SAMPLES:
            raise ValueError(
                f"n_on = {self.n_on} of {self.period} samples; the 1 ms guard needs "
                f"{GUARD_MIN_SAMPLES}..{self.period - GUARD_MIN_SAMPLES} samples ON"
            )

    def frequency_hz(self, sample_rate_hz: float = 2000.0) -> float:
        """Forcing frequency."""
        return sample_rate_hz / self.period

    def st_h(self, config: PlantConfig | None = None) -> float:
        """St_H = f H / U (39.6 / period with the default rig)."""
        cfg = config if config is not None else PlantConfig()
        return cfg.strouhal(self.frequency_hz(cfg.sample_rate_hz))

    @property
    def duty(self) -> float:
        """n_on / period."""
        return self.n_on / self.period

    def pattern(self) -> NDArray[np.uint8]:
        """One period of commands, ON first (period x 4, all edges together)."""
        one = (np.arange(self.period) < self.n_on).astype(np.uint8)
        return np.ascontiguousarray(np.repeat(one[:, None], N_EDGES, axis=1))


def validate_pattern(pattern: NDArray[np.uint8]) -> NDArray[np.uint8]:
    """Check a repeating (P x 4) 0/1 pattern keeps every ON and OFF run >= 2 samples, cyclically."""
    array = np.asarray(pattern)
    if array.ndim == 1:
        array = np.repeat(array[:, None], N_EDGES, axis=1)
    if array.ndim != 2 or array.shape[1] != N_EDGES or array.shape[0] == 0:
        raise ValueError(f"pattern has shape {array.shape}; give P values or a P x {N_EDGES} array")
    if not np.isin(array, (0, 1)).all():
        raise ValueError("pattern values must be 0 or 1")
    for e in range(N_EDGES):
        line = array[:, e].astype(np.int64)
        if line.min() == line.max():
            continue
        start = int(np.flatnonzero(line != line[-1])[0])
        rolled = np.roll(line, -start)
        edges = np.flatnonzero(np.diff(np.concatenate([rolled, rolled[:1]])) != 0)
        runs = np.diff(np.concatenate([[-1], edges]))
        if runs.min() < GUARD_MIN_SAMPLES:
            raise ValueError(
                f"pattern line {e} has a run of {int(runs.min())} sample(s); the 1 ms guard "
                f"would alter it (every ON and OFF run needs >= {GUARD_MIN_SAMPLES} samples)"
            )
    return np.ascontiguousarray(array, dtype=np.uint8)


@plant_jit
def run_pattern(
    state: PlantState,
    pattern: NDArray[np.uint8],
    n_rest: int,
    n_settle: int,
    n_window: int,
    acc: NDArray[np.float64],
) -> None:
    """Rest (OFF), then the repeating ``pattern`` through the output latch; accumulate the window."""
    u = state.latch
    y = state.cp
    diag = state.diag
    for e in range(4):
        u[e] = 0
    for _ in range(n_rest):
        plant_step(state)
    period = pattern.shape[0]
    phase = 0
    previous = np.zeros(4, dtype=np.uint8)
    for k in range(n_settle + n_window):
        plant_step(state)
        in_window = k >= n_settle
        for e in range(4):
            line = pattern[phase, e]
            if in_window:
                acc[A_ON + e] += line
                if line != previous[e]:
                    acc[A_SWITCH + e] += 1.0
            previous[e] = line
            u[e] = line
        phase += 1
        if phase == period:
            phase = 0
        if in_window:
            acc[A_SUM_MEAN_CP] += diag[L.D_MEAN_CP]
            acc[A_SUM_M] += diag[L.D_M]
            acc[A_SUM_V3] += diag[L.D_V3]
            acc[A_SUM_P0] += diag[L.D_P0]
            acc[A_TICKS] += 1.0
            for i in range(16):
                acc[A_TAPS + i] += y[i]
    keep_alive(state, pattern, acc, u, y, diag, previous)


@dataclass(frozen=True)
class WindowMeans:
    """Window averages of one open-loop run."""

    mean_cp: float
    mean_cp_per_tap: tuple[float, ...]
    m: float
    v3: float
    p0_bar: float
    duty_cycle: tuple[float, ...]
    switch_count: tuple[int, ...]
    window_samples: int
    jet_area_ratio: float

    @property
    def c_mu(self) -> float:
        """C_mu = (S_jet / S) mean of sum_e w_e (V_e / U)^2."""
        return self.jet_area_ratio * self.m

    @property
    def jet_power_coefficient(self) -> float:
        """(S_jet / S) mean of sum_e w_e (V_e / U)^3, the jets' share in A_e and P_s."""
        return self.jet_area_ratio * self.v3


def seconds_to_samples(seconds: float, config: PlantConfig) -> int:
    """Whole samples in ``seconds`` at the plant's rate (the one rule of protocol.timeline)."""
    return seconds_to_ticks(seconds, config.sample_rate_hz)


def evaluate_pattern(
    pattern: NDArray[np.uint8],
    seed: int,
    rest_s: float,
    settle_s: float,
    window_s: float,
    config: PlantConfig | None = None,
    multi_input: bool | None = None,
) -> WindowMeans:
    """Run rest -> pattern (settle, window) from the initial state; window means."""
    cfg = config if config is not None else PlantConfig()
    array = validate_pattern(pattern)
    multi = bool((array != array[:, :1]).any()) if multi_input is None else multi_input
    if not multi and (array != array[:, :1]).any():
        raise ValueError("the pattern drives edges differently; evaluate it with multi_input=True")
    phases = PhaseTicks.from_seconds(rest_s, settle_s, window_s, cfg.sample_rate_hz)
    acc = np.zeros(N_ACC, dtype=np.float64)
    run_pattern(new_plant_state(cfg, seed, multi), array, phases.rest, phases.settle, phases.window, acc)
    ticks = acc[A_TICKS]
    return WindowMeans(
        mean_cp=float(acc[A_SUM_MEAN_CP] / ticks),
        mean_cp_per_tap=tuple(float(v) for v in acc[A_TAPS : A_TAPS + N_TAPS] / ticks),
        m=float(acc[A_SUM_M] / ticks),
        v3=float(acc[A_SUM_V3] / ticks),
        p0_bar=float(acc[A_SUM_P0] / ticks),
        duty_cycle=tuple(float(v) for v in acc[A_ON : A_ON + N_EDGES] / ticks),
        switch_count=tuple(int(v) for v in acc[A_SWITCH : A_SWITCH + N_EDGES]),
        window_samples=int(ticks),
        jet_area_ratio=cfg.jet_area_ratio,
    )


OFF_PATTERN: NDArray[np.uint8] = np.zeros((1, N_EDGES), dtype=np.uint8)


def reference_j(
    pattern: NDArray[np.uint8] | None,
    seed: int,
    config: PlantConfig | None = None,
    unforced_s: float = 2.0,
    forced_s: float = 10.0,
) -> tuple[float, WindowMeans]:
    """The note's reference protocol: 2 s unforced, 10 s forced, J = mean Cp / -C_b0."""
    cfg = config if config is not None else PlantConfig()
    means = evaluate_pattern(
        OFF_PATTERN if pattern is None else pattern,
        seed,
        rest_s=unforced_s,
        settle_s=0.0,
        window_s=forced_s,
        config=cfg,
    )
    return means.mean_cp / -cfg.c_b0, means
