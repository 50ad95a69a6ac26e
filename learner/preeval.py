"""Pre-evaluation and harmonic equivalence: a law's commands computed by the one tick kernel.

Pre-evaluation runs a law on the latest unforced trace: a command that never changes
after the settle time (always OFF or always ON where J is measured) earns a penalty
without costing rig time. Laws of harmonics only are open-loop, so their commands depend
on the sample index alone; two of them whose commands agree after the settle time over a
common period of their harmonics are the same actuation. Feedback laws are compared by
their commands on the campaign's first unforced trace (after the settle time).
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass
from functools import reduce

import numpy as np
from numpy.typing import NDArray

from protocol.constants import GUARD_MIN_TICKS, N_SENSORS, N_VALVE_LINES
from protocol.inputs import InputKind, parse_input
from rt_loop.law.compile import CompiledLaw
from rt_loop.law.features import harmonic_periods
from rt_loop.law.kernel import KernelState, new_state, run_block, warm_up

_PERIODS = [int(p) for p in harmonic_periods()]
EQUIVALENCE_SAMPLES = 2 * reduce(math.lcm, _PERIODS, 1)
"""Samples compared for harmonic equivalence: two periods common to every h_j (2 x 600) after settling."""
STEADY_AFTER = 8 * GUARD_MIN_TICKS
"""Samples after which the commands of a law reading no input no longer change (guard included)."""


@dataclass(frozen=True)
class PreEvaluation:
    """What the kernel said of a law: constant command (and which), or varying."""

    verdict: str
    """'varying', 'constant_off' or 'constant_on'."""

    @property
    def constant(self) -> bool:
        """True for a command that never changes."""
        return self.verdict != "varying"


class CommandRunner:
    """Runs compiled laws through the kernel from a fresh state, reusing one state buffer.

    Creating one loads the kernel (numba cache) at once, so that no generation pays for it.
    """

    def __init__(self) -> None:
        warm_up()
        self._template = new_state()
        self._state = KernelState(f=self._template.f.copy(), i=self._template.i.copy())
        self._zeros = np.zeros((0, N_SENSORS), dtype=np.float64)

    def commands(self, law: CompiledLaw, cp: NDArray[np.float64]) -> NDArray[np.uint8]:
        """Valve lines (N x 4) the law applies over the rows of ``cp`` (k = 0, 1, ...)."""
        state = self._state
        state.f[:] = self._template.f
        state.i[:] = self._template.i
        u = np.zeros((cp.shape[0], N_VALVE_LINES), dtype=np.uint8)
        run_block(law.law_i, law.law_f, state.f, state.i, cp, 0, True, u)
        return u

    def zeros(self, n_samples: int) -> NDArray[np.float64]:
        """An all-zero sensor block (harmonic-only laws do not read it)."""
        if self._zeros.shape[0] < n_samples:
            self._zeros = np.zeros((n_samples, N_SENSORS), dtype=np.float64)
        return self._zeros[:n_samples]


def verdict_of(u: NDArray[np.uint8], n_outputs: int, settle_samples: int = 0) -> PreEvaluation:
    """Constant when no line the law drives changes from sample ``settle_samples`` on.

    The first samples are not judged: ``H(sin(h3/h3))`` is OFF at k = 0 (0/0 = NaN holds the
    initial OFF) and ON ever after, which is steady blowing for every sample J sees.
    """
    lines = u[settle_samples:, : (N_VALVE_LINES if n_outputs == N_VALVE_LINES else 1)]
    if lines.shape[0] == 0 or np.all(lines == lines[0]):
        return PreEvaluation("constant_on" if lines.shape[0] and lines[0].any() else "constant_off")
    return PreEvaluation("varying")


def common_period(inputs_read: tuple[str, ...] | list[str]) -> int:
    """Least common multiple of the periods (samples) of the harmonics read; 1 when none."""
    periods = [_PERIODS[parse_input(name).index] for name in inputs_read]
    return reduce(math.lcm, periods, 1)


def reads_only_harmonics(inputs_read: tuple[str, ...] | list[str]) -> bool:
    """True when every input the effective law reads is an h_j (an open-loop forcing)."""
    return all(parse_input(name).kind is InputKind.HARMONIC for name in inputs_read)


def harmonic_commands(runner: CommandRunner, law: CompiledLaw, settle_samples: int = 0) -> NDArray[np.uint8]:
    """The commands of a harmonic-only law from k = 0 over the settle time plus EQUIVALENCE_SAMPLES.

    A law that reads no input computes the same value every tick, so its commands are
    steady once the 1 ms guard has passed: the kernel runs STEADY_AFTER samples and the
    last row is repeated (about half of the random laws, most of generation 1's re-draws).
    """
    total = settle_samples + EQUIVALENCE_SAMPLES
    if law.inputs_read or total <= STEADY_AFTER:
        return runner.commands(law, runner.zeros(total))
    head = runner.commands(law, runner.zeros(STEADY_AFTER))
    return np.concatenate([head, np.repeat(head[-1:], total - STEADY_AFTER, axis=0)])


def actuation_key(u: NDArray[np.uint8], n_outputs: int, settle_samples: int = 0, prefix: str = "act") -> str:
    """Identity of an actuation: a hash of the commands, from ``settle_samples`` on, of the lines driven.

    ``prefix`` says what the commands were computed on: ``act`` (open loop, exact) or
    ``cmd`` (a feedback law on the campaign's first unforced trace).
    """
    lines = np.ascontiguousarray(u[settle_samples:, : (N_VALVE_LINES if n_outputs == N_VALVE_LINES else 1)])
    digest = hashlib.blake2b(lines.tobytes(), digest_size=12)
    digest.update(str(lines.shape).encode())
    return f"{prefix}:" + digest.hexdigest()
