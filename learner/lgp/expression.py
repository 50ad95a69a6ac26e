"""A law as text: the exact expression (round-trips bit for bit) and a simplified one for display.

Exact form: ``H(h5/h8 - 0.622)`` for one output, ``b1 = H(...); b2 = H(...); b3 = H(...);
b4 = H(...)`` for four. It keeps the program's exact operation tree: no algebra, every
binary operation parenthesised as the program groups it (floating point is not
associative), constants as ``repr`` (shortest text giving the same bits), an output
register read before it is written as ``0.0``. When inlining shared sub-expressions would
exceed ``max_inline_nodes``, each shared one is named once: ``t1 = h5*h8; H(t1/t1 - 0.5)``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from functools import cache
from typing import Any

from learner.lgp.dag import Dag, law_dag
from protocol.inputs import parse_input
from protocol.law import OPERATOR_ARITY, LawSpec

PRECEDENCE: dict[str, int] = {"+": 1, "-": 1, "*": 2, "/": 2}
ATOM = 3
MAX_INLINE_NODES = 200
"""Default size (in nodes of the inlined trees) above which shared sub-expressions are named."""
SIMPLIFY_MAX_NODES = 25
"""Outputs at most this large go through ``sympy.simplify`` (larger ones can take minutes)."""
SYMPY_MAX_NODES = 400
"""Laws larger than this are displayed without sympy: the exact form with rounded constants."""
CANCELLED_NOTE = (
    "  [simplification cancelled a division (x/x -> 1): the law computes 0/0 = NaN where x = 0, "
    "which holds the command]"
)
"""Shown after a simplified form whose algebra removed a division the kernel performs."""

NumberFormat = Callable[[float], str]


def output_name(e: int) -> str:
    """Name of output e (0-based) in expressions: b1 .. b4."""
    return f"b{e + 1}"


def exact_expression(law: LawSpec, *, max_inline_nodes: int = MAX_INLINE_NODES) -> str:
    """The law's effective program as an exact expression (``law_from_expression`` inverts it)."""
    return _render(law_dag(law), law, repr, "0.0", max_inline_nodes)


def simplified_expression(
    law: LawSpec,
    *,
    digits: int = 3,
    simplify_max_nodes: int = SIMPLIFY_MAX_NODES,
    sympy_max_nodes: int = SYMPY_MAX_NODES,
) -> str:
    """A readable form for display, e.g. ``H(h5/h8 - 0.622)``; never parse it back.

    sympy canonicalises every output, ``sympy.simplify`` (keeping the result only if it is
    no longer) those of at most ``simplify_max_nodes`` nodes, and constants are rounded to
    ``digits`` significant digits. sympy
    turns x/x into 1, so NaN cases vanish here: such a form ends with CANCELLED_NOTE. A law
    whose inlined trees exceed ``sympy_max_nodes`` is shown as the exact form with rounded
    constants instead.
    """
    dag = law_dag(law)
    number = _display_number(digits)
    if dag.inline_size() > sympy_max_nodes:
        return _render(dag, law, number, "0", sympy_max_nodes)
    sp = _sympy()
    sizes = dag.tree_sizes()
    printer = _printer_class()(number)
    exprs = _sympy_nodes(dag, law)
    cancelled = _cancels_a_division(dag, exprs)
    outputs = []
    for root in dag.roots:
        expr = exprs[root]
        if sizes[root] <= simplify_max_nodes:
            simplified = sp.simplify(expr, ratio=1.0)
            cancelled = cancelled or not _denominator_symbols(expr) <= _denominator_symbols(simplified)
            expr = simplified
        expr = _round_numbers(expr, digits)
        if expr.has(sp.AccumBounds, sp.zoo, sp.nan, sp.oo):
            # sympy evaluated a non-finite case (e.g. sin(log10(0))): show the program as it runs.
            return _render(dag, law, number, "0", sympy_max_nodes)
        outputs.append(f"H({printer.doprint(expr)})")
    return _join_outputs(outputs, []) + (CANCELLED_NOTE if cancelled else "")


def _cancels_a_division(dag: Dag, exprs: dict[int, Any]) -> bool:
    """True when sympy's quotient of some ``a / b`` lost a symbol of b from its denominator (x/x -> 1)."""
    for node, expr in exprs.items():
        if dag.kind(node) == "op" and dag.operator(node) == "/":
            divisor = exprs[dag.children(node)[1]]
            if not divisor.free_symbols <= set(_sympy().denom(expr).free_symbols):
                return True
    return False


def _denominator_symbols(expr: Any) -> set[Any]:
    """Symbols of the denominator of ``expr`` written as one fraction."""
    sp = _sympy()
    return set(sp.denom(sp.together(expr)).free_symbols)


def display_exact_expression(law: LawSpec, digits: int = 3) -> str:
    """The exact form with constants rounded to ``digits``: what is shown when sympy is not used."""
    return _render(law_dag(law), law, _display_number(digits), "0", MAX_INLINE_NODES)


def warm_sympy() -> None:
    """Import sympy and build its printer (a worker does this before its first law)."""
    _printer_class()


def program_listing(law: LawSpec) -> list[str]:
    """One line per instruction, ``r := a op b`` in input/output/constant names; '#' marks dead code."""
    names = _register_names(law)
    effective = set(law.effective_rows())
    lines = []
    for row, (op1, op2, _, dest) in enumerate(law.instructions):
        name = law.operator_name(row)
        binary = OPERATOR_ARITY[name] == 2
        body = f"{names[op1]} {name} {names[op2]}" if binary else f"{name}({names[op1]})"
        mark = " " if row in effective else "#"
        lines.append(f"{mark}{row:3d}: {names[dest]} := {body}")
    return lines


def _register_names(law: LawSpec) -> list[str]:
    inputs = [parse_input(name).name for name in law.inputs]
    outputs = [output_name(e) for e in range(law.n_outputs)]
    return inputs + outputs + [repr(c) for c in law.constants]


def _display_number(digits: int) -> NumberFormat:
    def number(value: float) -> str:
        return format(value, f".{digits}g")

    return number


def _join_outputs(outputs: list[str], temporaries: list[str]) -> str:
    if len(outputs) == 1:
        return "; ".join([*temporaries, outputs[0]])
    named = [f"{output_name(e)} = {text}" for e, text in enumerate(outputs)]
    return "; ".join(temporaries + named)


def _render(dag: Dag, law: LawSpec, number: NumberFormat, zero: str, max_inline_nodes: int) -> str:
    dag = _peel_copies(dag)
    uses = dag.use_counts()
    inline = dag.inline_size() <= max_inline_nodes
    inputs = [parse_input(name).name for name in law.inputs]
    texts: dict[int, tuple[str, int]] = {}
    temporaries: list[str] = []
    for node in dag.post_order():
        kind = dag.kind(node)
        if kind == "input":
            texts[node] = (inputs[dag.index(node)], ATOM)
            continue
        if kind == "const":
            texts[node] = (number(law.constants[dag.index(node)]), ATOM)
            continue
        if kind == "zero":
            texts[node] = (zero, ATOM)
            continue
        name = dag.operator(node)
        children = [texts[c] for c in dag.children(node)]
        if len(children) == 1:
            text, precedence = f"{name}({children[0][0]})", ATOM
        else:
            precedence = PRECEDENCE[name]
            (left, left_p), (right, right_p) = children
            if left_p < precedence:
                left = f"({left})"
            if right_p <= precedence:
                right = f"({right})"
            text = f"{left} {name} {right}" if precedence == 1 else f"{left}{name}{right}"
        if not inline and uses[node] > 1:
            temporary = f"t{len(temporaries) + 1}"
            temporaries.append(f"{temporary} = {text}")
            text, precedence = temporary, ATOM
        texts[node] = (text, precedence)
    return _join_outputs([f"H({texts[r][0]})" for r in dag.roots], temporaries)


def _peel_copies(dag: Dag) -> Dag:
    """The same graph with each output's copies ``v + 0.0`` / ``v - 0.0`` peeled off.

    H(v + 0.0) and H(v) agree for every v (only -0.0 turns into +0.0), so peeling keeps the
    commands exact. A sum is peeled only if no remaining operator reads it (repeated until
    nothing changes), so the round trip through ``law_from_expression``, which writes such
    copies, renders the same text again.
    """
    peeled = Dag(keys=dag.keys, roots=list(dag.roots), _index=dag._index)
    while True:
        uses = peeled.use_counts()
        parent_uses = [u - peeled.roots.count(node) for node, u in enumerate(uses)]
        roots = []
        for root in peeled.roots:
            node, allowed = root, 0
            while (
                dag.kind(node) == "op" and dag.operator(node) in ("+", "-") and parent_uses[node] == allowed
            ):
                value, other = dag.children(node)
                if dag.kind(other) != "zero" or value == other:
                    break
                node, allowed = value, 1
            roots.append(node)
        if roots == peeled.roots:
            return peeled
        peeled.roots = roots


def _sympy_nodes(dag: Dag, law: LawSpec) -> dict[int, Any]:
    """sympy expression of every reachable node (shared nodes share sympy objects)."""
    sp = _sympy()
    log10 = _log10_function()
    functions = {"sin": sp.sin, "cos": sp.cos, "tanh": sp.tanh, "log10": log10}
    uses = dag.use_counts()
    exprs: dict[int, Any] = {}
    for node in range(len(dag.keys)):
        if uses[node] == 0:
            continue
        kind = dag.kind(node)
        if kind == "input":
            exprs[node] = sp.Symbol(parse_input(law.inputs[dag.index(node)]).name)
        elif kind == "const":
            exprs[node] = sp.Float(law.constants[dag.index(node)])
        elif kind == "zero":
            exprs[node] = sp.Integer(0)
        else:
            name = dag.operator(node)
            args = [exprs[c] for c in dag.children(node)]
            if name in functions:
                exprs[node] = functions[name](args[0])
            elif name == "+":
                exprs[node] = args[0] + args[1]
            elif name == "-":
                exprs[node] = args[0] - args[1]
            elif name == "*":
                exprs[node] = args[0] * args[1]
            else:
                exprs[node] = args[0] / args[1]
    return exprs


def _sympy() -> Any:
    """sympy, imported on first use (it takes a quarter of a second)."""
    import sympy

    return sympy


@cache
def _log10_function() -> Any:
    """sympy function ``log10`` meaning log10(|x|), evaluated on numbers, opaque otherwise."""
    sp = _sympy()

    def eval_log10(cls: Any, arg: Any) -> Any:
        if arg.is_Number:
            return _log10_number(float(arg))
        return None

    def evalf_log10(self: Any, prec: int) -> Any:
        arg = self.args[0].evalf(prec)
        return _log10_number(float(arg)) if arg.is_Number else self

    return type("log10", (sp.Function,), {"eval": classmethod(eval_log10), "_eval_evalf": evalf_log10})


def _log10_number(value: float) -> Any:
    sp = _sympy()
    if math.isnan(value):
        return sp.nan
    if value == 0:
        return sp.S.NegativeInfinity
    if math.isinf(value):
        return sp.oo
    return sp.Float(math.log10(abs(value)))


def _round_numbers(expr: Any, digits: int) -> Any:
    """Floats rounded to ``digits`` significant digits; small whole numbers become integers."""
    sp = _sympy()
    replacements = {}
    for atom in expr.atoms(sp.Float):
        value = float(format(float(atom), f".{digits}g"))
        whole = value.is_integer() and abs(value) < 1000
        replacements[atom] = sp.Integer(int(value)) if whole else sp.Float(value)
    return expr.xreplace(replacements)


@cache
def _printer_class() -> Any:
    """sympy's str printer with numbers in the requested digits and inf/nan spelled plainly."""
    from sympy.printing.str import StrPrinter

    class DisplayPrinter(StrPrinter):  # type: ignore[misc]
        def __init__(self, number: NumberFormat) -> None:
            super().__init__()
            self._number = number

        def _print_Float(self, expr: Any) -> str:  # noqa: N802
            return self._number(float(expr))

        def _print_ComplexInfinity(self, expr: Any) -> str:  # noqa: N802
            return "inf"

        def _print_Infinity(self, expr: Any) -> str:  # noqa: N802
            return "inf"

        def _print_NegativeInfinity(self, expr: Any) -> str:  # noqa: N802
            return "-inf"

        def _print_NaN(self, expr: Any) -> str:  # noqa: N802
            return "nan"

    return DisplayPrinter
