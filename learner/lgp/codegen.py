"""Code generation: an expression DAG into straight-line register instructions, exactly.

Every operator node becomes one instruction, computed once. Its value is kept in a
register from its definition to its last use; registers are the inputs (an input's signal
is kept until its last read, then the register is free) and the outputs (output e's final
value is written into b_e and stays there). Allocation is by live intervals; a register
may be read and overwritten by the same instruction. An output whose value is a leaf or
was computed elsewhere is copied with ``b_e = v + b_e`` while b_e is still 0 (exact for
the command: only -0.0 becomes +0.0). A literal 0.0 that is not in the constant table
reads an output register that is still 0.
"""

from __future__ import annotations

from dataclasses import dataclass

from learner.lgp.dag import ZERO_KEY, Dag
from protocol.law import OPERATOR_ARITY

Instruction = tuple[int, int, int, int]
_ORDERS = ("need", "left", "right")


class _OutOfRegistersError(Exception):
    """No register is free for a value over its whole live interval."""


@dataclass(frozen=True)
class _Step:
    """An instruction to emit: an operator node, or a copy of ``node`` into output ``output``."""

    node: int
    output: int = -1


def compile_dag(dag: Dag, n_inputs: int, n_outputs: int, operators: list[str]) -> list[Instruction]:
    """Instructions computing ``dag.roots`` into the output registers; ValueError if impossible."""
    opcode: dict[str, int] = {}
    for code, name in enumerate(operators):
        opcode.setdefault(name, code)
    for node in range(len(dag.keys)):
        if dag.kind(node) == "op" and dag.operator(node) not in opcode:
            raise ValueError(
                f"the expression uses {dag.operator(node)!r}, which is not among the law's operators "
                f"{operators}; add it to operators"
            )
    copy_operator = "+" if "+" in opcode else "-" if "-" in opcode else None
    failure = ""
    for order in _ORDERS:
        for reverse_outputs in (False, True):
            for tight_zero in (True, False):
                try:
                    return _compile(
                        dag,
                        n_inputs,
                        n_outputs,
                        opcode,
                        copy_operator,
                        order,
                        reverse_outputs,
                        tight_zero,
                    )
                except _OutOfRegistersError as exc:
                    failure = str(exc)
    raise ValueError(
        f"the expression needs more registers than the law has ({failure}); add inputs the "
        "expression does not read (any unused input, e.g. h9, serves as a scratch register)"
    )


def _needs(dag: Dag) -> list[int]:
    """Sethi-Ullman register need of each node's tree (leaves need none)."""
    needs: list[int] = []
    for node in range(len(dag.keys)):
        children = [needs[c] for c in dag.children(node)]
        if not children:
            needs.append(0)
        elif len(children) == 1:
            needs.append(max(1, children[0]))
        else:
            a, b = children
            needs.append(a + 1 if a == b else max(a, b))
    return needs


def _schedule(dag: Dag, order: str, output_order: list[int]) -> tuple[list[_Step], dict[int, int]]:
    """Post-order of the operator nodes, outputs in ``output_order``.

    Returns the steps and, for each operator node that is an output's value, that output
    (its value is computed straight into the output register, wherever it is scheduled);
    a second output with the same value, or one whose value is a leaf, gets a copy step.
    """
    needs = _needs(dag)
    done: set[int] = set()
    steps: list[_Step] = []
    root_of: dict[int, int] = {}
    for e in output_order:
        root = dag.roots[e]
        stack: list[tuple[int, bool]] = [(root, False)]
        while stack:
            node, expanded = stack.pop()
            if node in done or dag.kind(node) != "op":
                continue
            if expanded:
                done.add(node)
                steps.append(_Step(node))
                continue
            children = list(dag.children(node))
            if order == "need":
                children.sort(key=lambda c: -needs[c])
            elif order == "right":
                children.reverse()
            stack.append((node, True))
            stack.extend((c, False) for c in reversed(children))
        if dag.kind(root) == "op" and root not in root_of:
            root_of[root] = e
        elif dag.keys[root] != ZERO_KEY:
            steps.append(_Step(root, e))
    return steps, root_of


def _compile(
    dag: Dag,
    n_inputs: int,
    n_outputs: int,
    opcode: dict[str, int],
    copy_operator: str | None,
    order: str,
    reverse_outputs: bool,
    tight_zero: bool,
) -> list[Instruction]:
    output_order = list(range(n_outputs))
    if reverse_outputs:
        output_order.reverse()
    steps, root_of = _schedule(dag, order, output_order)
    end = len(steps)
    first_output = n_inputs
    n_writable = n_inputs + n_outputs

    last_use: dict[int, int] = {}
    defined_at: dict[int, int] = {}
    for index, step in enumerate(steps):
        if step.output >= 0:
            last_use[step.node] = index
        else:
            defined_at[step.node] = index
            for child in dag.children(step.node):
                last_use[child] = index
    for node in root_of:
        last_use[node] = end

    occupied: list[list[tuple[int, int]]] = [[] for _ in range(n_writable)]
    register: dict[int, int] = {}
    for node in range(len(dag.keys)):
        if dag.kind(node) == "input" and node in last_use:
            register[node] = dag.index(node)
            occupied[register[node]].append((-1, last_use[node]))
    zero_until = [end] * n_outputs
    for node, e in root_of.items():
        register[node] = first_output + e
        occupied[first_output + e].append((defined_at[node], end))
        zero_until[e] = defined_at[node]
    for index, step in enumerate(steps):
        if step.output >= 0:
            if copy_operator is None:
                raise ValueError("copying a value into an output needs '+' or '-' among the law's operators")
            occupied[first_output + step.output].append((-1, end))
            zero_until[step.output] = index

    for e, root in enumerate(dag.roots):
        if dag.keys[root] == ZERO_KEY:
            occupied[first_output + e].append((-1, end))
    zero_node = dag.find(ZERO_KEY)
    if zero_node is not None and zero_node in last_use:
        register[zero_node] = _zero_register(
            last_use[zero_node],
            zero_until,
            occupied,
            first_output,
            set(root_of.values()),
            tight_zero,
        )

    for index, step in enumerate(steps):
        node = step.node
        if step.output >= 0 or node in register:
            continue
        interval = (index, last_use[node])
        dying = [register[c] for c in dag.children(node) if last_use.get(c) == index and c in register]
        for candidate in [*dying, *range(n_writable)]:
            if all(t <= interval[0] or interval[1] <= s for s, t in occupied[candidate]):
                register[node] = candidate
                occupied[candidate].append(interval)
                break
        else:
            live = sum(1 for r in range(n_writable) if occupied[r])
            raise _OutOfRegistersError(
                f"{live} of the {n_writable} input and output registers are busy when a value needs one"
            )

    instructions: list[Instruction] = []
    for step in steps:
        if step.output >= 0:
            destination = first_output + step.output
            source = _operand(dag, step.node, register, n_writable)
            assert copy_operator is not None
            instructions.append((source, destination, opcode[copy_operator], destination))
            continue
        name = dag.operator(step.node)
        operands = [_operand(dag, c, register, n_writable) for c in dag.children(step.node)]
        if OPERATOR_ARITY[name] == 1:
            operands.append(operands[0])
        instructions.append((operands[0], operands[1], opcode[name], register[step.node]))
    return instructions


def _zero_register(
    last_read: int,
    zero_until: list[int],
    occupied: list[list[tuple[int, int]]],
    first_output: int,
    written_by_root: set[int],
    tight: bool,
) -> int:
    """An output register that stays 0 through the last read of the zero leaf.

    ``tight`` picks the one written soonest after that read (leaving the others free for
    longer), otherwise the one that stays 0 longest.
    """
    sign = 1 if tight else -1
    for e in sorted(range(len(zero_until)), key=lambda e: sign * zero_until[e]):
        if zero_until[e] >= last_read:
            if e in written_by_root:
                occupied[first_output + e].append((-1, last_read))
            return first_output + e
    raise _OutOfRegistersError("no output register is still 0 where the expression reads 0.0")


def _operand(dag: Dag, node: int, register: dict[int, int], n_writable: int) -> int:
    if dag.kind(node) == "const":
        return n_writable + dag.index(node)
    return register[node]
