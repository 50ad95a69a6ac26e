"""Hypothesis strategies for valid laws of every shape (shared by the protocol and compiler tests)."""

from __future__ import annotations

from hypothesis import strategies as st

from protocol.law import OPERATOR_NAMES, LawSpec

operator_lists = st.one_of(
    st.just(list(OPERATOR_NAMES)), st.lists(st.sampled_from(OPERATOR_NAMES), min_size=1)
)
"""The default operator list, or any non-empty list of known operators (repeats allowed)."""


@st.composite
def law_specs(
    draw: st.DrawFn,
    inputs: st.SearchStrategy[list[str]],
    constants: st.SearchStrategy[float],
    max_constants: int,
    max_rows: int,
) -> LawSpec:
    """A valid law over the drawn inputs and constants: any operator list, 1 or 4 outputs, in-range rows."""
    names = draw(inputs)
    operators = draw(operator_lists)
    values = draw(st.lists(constants, max_size=max_constants))
    n_outputs = draw(st.sampled_from([1, 4]))
    n_registers = len(names) + n_outputs + len(values)
    row = st.tuples(
        st.integers(0, n_registers - 1),
        st.integers(0, n_registers - 1),
        st.integers(0, len(operators) - 1),
        st.integers(0, len(names) + n_outputs - 1),
    )
    rows = draw(st.lists(row, max_size=max_rows))
    return LawSpec(
        instructions=rows, operators=operators, constants=values, inputs=names, n_outputs=n_outputs
    )
