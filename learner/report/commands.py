"""Commands of a law regenerated on a stored sensor trace by the one tick kernel.

The kernel starts from a fresh state (identity calibration: it reads the stored Cp) with
the law's sample index k = trace.k0 at the trace's first row, so harmonic inputs have the
phase they had in the evaluation. Moving averages and Morlet filters start empty; the
first ``WARMUP_SAMPLES`` rows are therefore left out wherever commands are compared.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from protocol.constants import MORLET_TAPS, MOVING_AVERAGE_SAMPLES, N_SENSORS, N_VALVE_LINES
from protocol.law import LawSpec

if TYPE_CHECKING:
    from rt_loop.law.compile import CompiledLaw

WARMUP_SAMPLES = MOVING_AVERAGE_SAMPLES + MORLET_TAPS
"""Rows a fresh kernel needs before s', s_bar and s_hat are those of a running loop."""


def comparison_start(n_samples: int) -> int:
    """First row compared: after the warm-up, when the trace is long enough to spare it."""
    return WARMUP_SAMPLES if n_samples > 2 * WARMUP_SAMPLES else 0


def driven_lines(n_outputs: int) -> int:
    """Valve lines a law drives independently: 1 (all in unison) or 4."""
    return N_VALVE_LINES if n_outputs == N_VALVE_LINES else 1


def command_signal(lines: NDArray[np.integer], n_outputs: int) -> NDArray[np.float64]:
    """The actuation b(t) as one signal: line 0 for a single-output law, the mean of the 4 lines otherwise."""
    if lines.ndim != 2 or lines.shape[1] != N_VALVE_LINES:
        raise ValueError(f"valve lines must be N x {N_VALVE_LINES}; got shape {lines.shape}")
    used = lines[:, : driven_lines(n_outputs)].astype(np.float64)
    return np.asarray(used.mean(axis=1), dtype=np.float64)


class CommandGenerator:
    """Runs laws through the kernel over recorded Cp, reusing one state buffer and compiled laws."""

    def __init__(self) -> None:
        from rt_loop.law.kernel import new_state, run_block

        template = new_state()
        self._f0 = template.f.copy()
        self._i0 = template.i.copy()
        self._state = template
        self._run_block: Any = run_block
        self._compiled: dict[str, CompiledLaw] = {}

    def compiled(self, law: LawSpec) -> CompiledLaw:
        """The law packed for the kernel (cached by hash)."""
        from rt_loop.law.compile import compile_law

        key = law.content_hash()
        found = self._compiled.get(key)
        if found is None:
            found = compile_law(law)
            self._compiled[key] = found
        return found

    def lines(self, law: LawSpec | CompiledLaw, cp: NDArray[np.float64], k0: int = 0) -> NDArray[np.uint8]:
        """Valve lines (N x 4) the law computes from each row of ``cp`` (N x 16), k = k0, k0 + 1, ..."""
        compiled = self.compiled(law) if isinstance(law, LawSpec) else law
        block = np.ascontiguousarray(cp, dtype=np.float64)
        if block.ndim != 2 or block.shape[1] != N_SENSORS:
            raise ValueError(f"a sensor trace is N x {N_SENSORS} Cp; got shape {block.shape}")
        if k0 < 0:
            raise ValueError(f"k0 = {k0}; the law's sample index starts at 0")
        state = self._state
        state.f[:] = self._f0
        state.i[:] = self._i0
        u = np.zeros((block.shape[0], N_VALVE_LINES), dtype=np.uint8)
        self._run_block(compiled.law_i, compiled.law_f, state.f, state.i, block, int(k0), False, u)
        return u
