"""A law's data flow as a hash-consed expression graph (identical sub-expressions share a node).

Node keys: ``("input", register)``, ``("const", table_index)``, ``("zero",)`` (an output
register read before it is written: outputs start at 0), ``("op", name, child, ...)``.
Children always have smaller ids than their parents, so ids are a topological order.
Sharing a node between identical sub-expressions is exact: the same operation on the same
bits gives the same bits, NaN included.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import cast

from protocol.law import OPERATOR_ARITY, LawSpec

NodeKey = tuple[object, ...]
ZERO_KEY: NodeKey = ("zero",)


@dataclass
class Dag:
    """Nodes by id with a key -> id index; ``roots[e]`` is output e's node."""

    keys: list[NodeKey] = field(default_factory=list)
    roots: list[int] = field(default_factory=list)
    _index: dict[NodeKey, int] = field(default_factory=dict)

    def add(self, key: NodeKey) -> int:
        """Id of the node with ``key``, created if new."""
        node = self._index.get(key)
        if node is None:
            node = len(self.keys)
            self.keys.append(key)
            self._index[key] = node
        return node

    def find(self, key: NodeKey) -> int | None:
        """Id of the node with ``key``, or None."""
        return self._index.get(key)

    def kind(self, node: int) -> str:
        """input, const, zero or op."""
        return cast(str, self.keys[node][0])

    def index(self, node: int) -> int:
        """Register of an input leaf, table index of a constant leaf."""
        return cast(int, self.keys[node][1])

    def operator(self, node: int) -> str:
        """Operator name of an operator node."""
        return cast(str, self.keys[node][1])

    def children(self, node: int) -> tuple[int, ...]:
        """Operand nodes of an operator node (empty for a leaf)."""
        key = self.keys[node]
        return cast(tuple[int, ...], key[2:]) if key[0] == "op" else ()

    def tree_sizes(self) -> list[int]:
        """Size of each node's fully inlined tree (exact integers; may be astronomically large)."""
        sizes: list[int] = []
        for node in range(len(self.keys)):
            sizes.append(1 + sum(sizes[c] for c in self.children(node)))
        return sizes

    def inline_size(self) -> int:
        """Total size of all outputs' inlined trees."""
        sizes = self.tree_sizes()
        return sum(sizes[r] for r in self.roots)

    def post_order(self) -> list[int]:
        """Reachable nodes, children before parents, outputs in order, operands left to right.

        Depends only on the graph's structure, not on node ids, so equal laws render equally.
        """
        order: list[int] = []
        seen: set[int] = set()
        for root in self.roots:
            stack: list[tuple[int, bool]] = [(root, False)]
            while stack:
                node, expanded = stack.pop()
                if expanded:
                    order.append(node)
                    continue
                if node in seen:
                    continue
                seen.add(node)
                stack.append((node, True))
                stack.extend((child, False) for child in reversed(self.children(node)))
        return order

    def use_counts(self) -> list[int]:
        """References to each node from reachable parents and from the outputs."""
        uses = [0] * len(self.keys)
        reachable = [False] * len(self.keys)
        for root in self.roots:
            reachable[root] = True
            uses[root] += 1
        for node in range(len(self.keys) - 1, -1, -1):
            if reachable[node]:
                for child in self.children(node):
                    reachable[child] = True
                    uses[child] += 1
        return uses


def law_dag(law: LawSpec) -> Dag:
    """Run the effective program symbolically; the registers' final nodes are the outputs."""
    dag = Dag()
    n_in = law.n_inputs
    registers = [dag.add(("input", r)) for r in range(n_in)]
    registers += [dag.add(ZERO_KEY)] * law.n_outputs
    registers += [dag.add(("const", k)) for k in range(len(law.constants))]
    for row in law.effective_rows():
        op1, op2, _, dest = law.instructions[row]
        name = law.operator_name(row)
        if OPERATOR_ARITY[name] == 2:
            registers[dest] = dag.add(("op", name, registers[op1], registers[op2]))
        else:
            registers[dest] = dag.add(("op", name, registers[op1]))
    dag.roots = [registers[n_in + e] for e in range(law.n_outputs)]
    return dag
