"""What the laws of one campaign look like: inputs, outputs, operators, constants, lengths."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import numpy.typing as npt

from protocol.inputs import parse_input
from protocol.law import DEFAULT_MAX_INSTRUCTIONS, OPERATOR_ARITY, OPERATOR_NAMES, LawSpec

Instruction = tuple[int, int, int, int]


@dataclass(frozen=True)
class LawShape:
    """The fixed frame every law of a campaign shares; the genetic operators keep laws in it.

    The instruction count of a random law follows a Gaussian truncated to
    ``[min_instructions, max_instructions]`` (integer lengths, probabilities proportional to
    the density at each length). By default its mean is the middle of the range and its
    standard deviation a quarter of the range (5..30: mean 17.5, sd 6.25).
    """

    inputs: tuple[str, ...]
    constants: tuple[float, ...]
    n_outputs: int = 1
    operators: tuple[str, ...] = OPERATOR_NAMES
    min_instructions: int = 5
    max_instructions: int = 30
    length_mean: float | None = None
    length_sd: float | None = None
    _arity: tuple[int, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "inputs", tuple(_canonical_inputs(self.inputs)))
        object.__setattr__(self, "constants", tuple(float(c) for c in self.constants))
        object.__setattr__(self, "operators", tuple(self.operators))
        if self.n_outputs not in (1, 4):
            raise ValueError(f"n_outputs = {self.n_outputs}: use 1 (all edges in unison) or 4")
        if not self.operators:
            raise ValueError(f"operators is empty; list at least one of {', '.join(OPERATOR_NAMES)}")
        for name in self.operators:
            if name not in OPERATOR_ARITY:
                raise ValueError(
                    f"operators: {name!r} is not an operator; use one of {', '.join(OPERATOR_NAMES)}"
                )
        for position, c in enumerate(self.constants):
            if not math.isfinite(c):
                raise ValueError(f"constants[{position}] = {c!r} is not finite; use finite numbers")
        if not 1 <= self.min_instructions <= self.max_instructions <= DEFAULT_MAX_INSTRUCTIONS:
            raise ValueError(
                f"instruction bounds {self.min_instructions}..{self.max_instructions}: need "
                f"1 <= min_instructions <= max_instructions <= {DEFAULT_MAX_INSTRUCTIONS}"
            )
        if self.length_sd is not None and not self.length_sd > 0:
            raise ValueError(f"length_sd = {self.length_sd}: must be > 0 (or None for the default)")
        if self.length_mean is not None and not math.isfinite(self.length_mean):
            raise ValueError(f"length_mean = {self.length_mean}: must be finite (or None)")
        object.__setattr__(self, "_arity", tuple(OPERATOR_ARITY[name] for name in self.operators))

    @property
    def n_inputs(self) -> int:
        """N_s."""
        return len(self.inputs)

    @property
    def n_registers(self) -> int:
        """N_r = N_s + N_b + N_c; operands range over all of them."""
        return len(self.inputs) + self.n_outputs + len(self.constants)

    @property
    def n_destinations(self) -> int:
        """Input and output registers, the only writable ones (0 .. N_s + N_b - 1)."""
        return len(self.inputs) + self.n_outputs

    @property
    def arity(self) -> tuple[int, ...]:
        """Number of operands of each operator, by operator index."""
        return self._arity

    @cached_property
    def length_distribution(self) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64]]:
        """Possible instruction counts and their probabilities (the truncated Gaussian)."""
        lengths = np.arange(self.min_instructions, self.max_instructions + 1, dtype=np.int64)
        span = self.max_instructions - self.min_instructions
        middle = (self.min_instructions + self.max_instructions) / 2
        mean = middle if self.length_mean is None else self.length_mean
        sd = (span / 4 if span > 0 else 1.0) if self.length_sd is None else self.length_sd
        weights = np.exp(-0.5 * ((lengths - mean) / sd) ** 2)
        if not weights.sum() > 0:
            weights = np.ones_like(weights)
        return lengths, weights / weights.sum()

    def law(self, instructions: Sequence[Instruction]) -> LawSpec:
        """A validated law of this shape with the given rows (length bounds not enforced here)."""
        return LawSpec.model_validate(
            {
                "instructions": list(instructions),
                "operators": list(self.operators),
                "constants": list(self.constants),
                "inputs": list(self.inputs),
                "n_outputs": self.n_outputs,
            }
        )

    def check_law(self, law: LawSpec, *, lengths: bool = False) -> None:
        """Raise ValueError if ``law`` does not share this shape (and, if asked, its length bounds)."""
        mismatches = []
        if tuple(_canonical_inputs(law.inputs)) != self.inputs:
            mismatches.append(f"inputs {law.inputs} != {list(self.inputs)}")
        if law.n_outputs != self.n_outputs:
            mismatches.append(f"n_outputs {law.n_outputs} != {self.n_outputs}")
        if tuple(law.operators) != self.operators:
            mismatches.append(f"operators {law.operators} != {list(self.operators)}")
        if [c.hex() for c in law.constants] != [c.hex() for c in self.constants]:
            mismatches.append(f"constants {law.constants} != {list(self.constants)}")
        if mismatches:
            raise ValueError(
                "law does not match the campaign's shape: "
                + "; ".join(mismatches)
                + "; build it with this shape (LawShape.law, law_from_expression with the campaign's "
                "constant table)"
            )
        n = len(law.instructions)
        if lengths and not self.min_instructions <= n <= self.max_instructions:
            raise ValueError(
                f"law has {n} instructions, outside the bounds {self.min_instructions}.."
                f"{self.max_instructions}; bring it into them first with fit_to_shape"
            )


def _canonical_inputs(names: Sequence[str]) -> list[str]:
    """Canonical spellings of input names (ValueError naming the bad one)."""
    if not names:
        raise ValueError("inputs is empty; a law reads at least one input (e.g. s'4 or h7)")
    result = []
    for position, name in enumerate(names):
        try:
            result.append(parse_input(name).name)
        except ValueError as exc:
            raise ValueError(f"inputs[{position}]: {exc}") from None
    return result
