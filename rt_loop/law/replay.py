"""Open-loop replay: a recorded command sequence drives the valves instead of a law.

The sequence's row ``k mod N`` becomes the four outputs of a 4-output law with no
instructions, so the NaN hold, the 1 ms guard, the signals and the window accumulators
are the kernel's own (``_update_signals``, ``_drive_lines``, ``_accumulate``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from protocol.law import LawSpec
from rt_loop.law import layout as L
from rt_loop.law._jit import kernel_jit
from rt_loop.law.compile import CompiledLaw, compile_law
from rt_loop.law.kernel import _accumulate, _drive_lines, _update_signals

_NS = L.NS
_NL = L.NL

REPLAY_SPEC = LawSpec(instructions=[], constants=[], inputs=["h1"], n_outputs=4)
REPLAY_LAW: CompiledLaw = compile_law(REPLAY_SPEC)
"""Four outputs, no program: ``replay_tick`` writes the recorded commands into its output registers."""


@kernel_jit
def replay_tick(
    law_i: NDArray[np.int32],
    sf: NDArray[np.float64],
    si: NDArray[np.int64],
    volts: NDArray[np.float64],
    commands: NDArray[np.uint8],
    row: int,
    in_window: bool,
    u_out: NDArray[np.uint8],
) -> None:
    """One sample with the valves requested by ``commands[row]`` (N x 4 of 0/1) through the guard."""
    cp_sum, nonfinite, saturated = _update_signals(sf, si, volts)
    first_output = L.F_REGS + law_i[L.L_N_INPUTS]
    for e in range(_NL):
        sf[first_output + e] = float(commands[row, e])
    _drive_lines(law_i, sf, si, in_window, u_out)
    _accumulate(sf, si, volts, cp_sum, nonfinite, saturated, in_window)


def commands_from_bytes(data: bytes) -> NDArray[np.uint8]:
    """The N x 4 uint8 array of a replay message's bytes (row-major)."""
    return np.frombuffer(data, dtype=np.uint8).reshape(-1, _NL).copy()


def warm_up_replay() -> None:
    """Compile (or load from cache) the replay kernel before deadlines matter."""
    from rt_loop.law.kernel import new_state

    state = new_state()
    volts = np.zeros(_NS, dtype=np.float64)
    u = np.zeros(_NL, dtype=np.uint8)
    commands = np.zeros((1, _NL), dtype=np.uint8)
    replay_tick(REPLAY_LAW.law_i, state.f, state.i, volts, commands, 0, True, u)


__all__ = ["REPLAY_LAW", "REPLAY_SPEC", "commands_from_bytes", "replay_tick", "warm_up_replay"]
