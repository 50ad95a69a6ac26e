"""Names of the signals a law can read, and their parsed form.

Canonical spellings (1-based sensor numbers, as in the paper):
``s'4`` fluctuation, ``sbar4`` 0.1 s moving average, ``s4`` raw Cp,
``shat4_4`` s'4 through the 4th Morlet wavelet (320 Hz), ``h7`` harmonic 7.
Tap-group differences (docs/laws.md): ``dlr`` = mean sbar of the left taps 5..8 minus that of
the right taps 9..12, ``dtb`` = mean sbar of the upper taps 1, 2, 5, 6, 9, 10 minus the lower
3, 4, 7, 8, 11, 12 (0.1 s moving means); ``dlr1s``, ``dtb1s`` the same over 1 s.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from enum import IntEnum
from functools import lru_cache

from protocol.constants import (
    BOTTOM_TAPS,
    HARMONIC_FREQUENCIES_HZ,
    LEFT_TAPS,
    MORLET_CENTRE_FREQUENCIES_HZ,
    N_SENSORS,
    RIGHT_TAPS,
    TOP_TAPS,
)


class InputKind(IntEnum):
    """Kind codes used in compiled laws (the kernel switches on these)."""

    FLUCTUATION = 0
    MOVING_AVERAGE = 1
    RAW = 2
    MORLET = 3
    HARMONIC = 4
    GROUP = 5


GROUP_NAMES: tuple[str, ...] = ("dlr", "dtb", "dlr1s", "dtb1s")
"""Tap-group inputs by index: left-right and top-bottom, over 0.1 s then 1 s."""


@dataclass(frozen=True)
class InputBinding:
    """One input register's source: kind, 0-based sensor, 0-based filter or harmonic."""

    kind: InputKind
    sensor: int = -1
    index: int = -1

    @property
    def name(self) -> str:
        """The canonical spelling of this binding."""
        s = self.sensor + 1
        if self.kind is InputKind.FLUCTUATION:
            return f"s'{s}"
        if self.kind is InputKind.MOVING_AVERAGE:
            return f"sbar{s}"
        if self.kind is InputKind.RAW:
            return f"s{s}"
        if self.kind is InputKind.MORLET:
            return f"shat{s}_{self.index + 1}"
        if self.kind is InputKind.GROUP:
            return GROUP_NAMES[self.index]
        return f"h{self.index + 1}"

    @property
    def sensors(self) -> tuple[int, ...]:
        """0-based sensors whose signals this input needs (none for a harmonic)."""
        if self.kind is InputKind.HARMONIC:
            return ()
        if self.kind is InputKind.GROUP:
            taps = (LEFT_TAPS + RIGHT_TAPS) if self.index % 2 == 0 else (TOP_TAPS + BOTTOM_TAPS)
            return tuple(sorted(t - 1 for t in taps))
        return (self.sensor,)


_PATTERN = re.compile(r"^(?:(s')(\d+)|(sbar)(\d+)|(shat)(\d+)_(\d+)|(s)(\d+)|(h)(\d+))$")
INPUT_SYNTAX_HELP = (
    f"use s'i, sbari, si or shati_k with sensor i in 1..{N_SENSORS} and Morlet filter k in "
    f"1..{len(MORLET_CENTRE_FREQUENCIES_HZ)}, or hj with j in 1..{len(HARMONIC_FREQUENCIES_HZ)}"
)
GROUP_SYNTAX_HELP = f"the tap-group differences are {', '.join(GROUP_NAMES)}"


@lru_cache(maxsize=4096)
def parse_input(name: str) -> InputBinding:
    """Parse a canonical input name; raise ValueError saying what is accepted."""
    if name.strip() in GROUP_NAMES:
        return InputBinding(InputKind.GROUP, -1, GROUP_NAMES.index(name.strip()))
    match = _PATTERN.match(name.strip())
    if match is None:
        group_hint = f"; {GROUP_SYNTAX_HELP}" if name.strip().startswith("d") else ""
        raise ValueError(f"unknown input {name!r}: {INPUT_SYNTAX_HELP}{group_hint}")
    g = match.groups()
    if g[0]:
        binding = InputBinding(InputKind.FLUCTUATION, int(g[1]) - 1)
    elif g[2]:
        binding = InputBinding(InputKind.MOVING_AVERAGE, int(g[3]) - 1)
    elif g[4]:
        binding = InputBinding(InputKind.MORLET, int(g[5]) - 1, int(g[6]) - 1)
        if not 0 <= binding.index < len(MORLET_CENTRE_FREQUENCIES_HZ):
            raise ValueError(f"unknown input {name!r}: Morlet filter out of range; {INPUT_SYNTAX_HELP}")
    elif g[7]:
        binding = InputBinding(InputKind.RAW, int(g[8]) - 1)
    else:
        binding = InputBinding(InputKind.HARMONIC, -1, int(g[10]) - 1)
        if not 0 <= binding.index < len(HARMONIC_FREQUENCIES_HZ):
            raise ValueError(f"unknown input {name!r}: harmonic out of range; {INPUT_SYNTAX_HELP}")
        return binding
    if not 0 <= binding.sensor < N_SENSORS:
        raise ValueError(f"unknown input {name!r}: sensor out of range; {INPUT_SYNTAX_HELP}")
    return binding


def sensors_read(names: list[str] | tuple[str, ...]) -> set[int]:
    """0-based sensors whose signals the named inputs need."""
    return {sensor for b in map(parse_input, names) for sensor in b.sensors}
