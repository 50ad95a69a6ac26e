"""Laws from expressions: a recursive-descent parser (no eval) for the exact expression syntax.

Grammar (whitespace is free; see docs/laws.md)::

    law       := statement (";" statement)* [";"]
    statement := [name "="] output | name "=" expr       (a named sub-expression)
    output    := "H" "(" expr ")" | expr
    expr      := term (("+" | "-") term)*                 (left to right)
    term      := unary (("*" | "/") unary)*               (left to right)
    unary     := "-" number | "-" unary | primary         (-x means 0.0 - x)
    primary   := number | input | name | function "(" expr ")" | "(" expr ")"
    function  := sin | cos | tanh | log10                  (log10 is log10(|x|))
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass

from learner.lgp.codegen import compile_dag
from learner.lgp.dag import ZERO_KEY, Dag
from protocol.inputs import INPUT_SYNTAX_HELP, parse_input
from protocol.law import OPERATOR_NAMES, LawSpec

FUNCTIONS = ("sin", "cos", "tanh", "log10")
OUTPUT_NAMES = ("b1", "b2", "b3", "b4")

_TOKEN = re.compile(
    r"\s*(?:(?P<number>(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)"
    r"|(?P<name>[A-Za-z_][A-Za-z0-9_]*(?:'\d+)?)"
    r"|(?P<symbol>[-+*/()=;]))"
)


@dataclass(frozen=True)
class Token:
    """One lexical token; ``position`` is the 0-based character offset."""

    kind: str
    text: str
    position: int


@dataclass(frozen=True)
class Node:
    """Syntax tree node: kind is num, name, call, bin or neg."""

    kind: str
    position: int
    value: float = 0.0
    text: str = ""
    children: tuple[Node, ...] = ()


@dataclass(frozen=True)
class Statement:
    """``target = expr`` (target None for a bare output); ``heaviside`` if written H(...)."""

    target: str | None
    expr: Node
    heaviside: bool
    position: int


def tokenize(text: str) -> list[Token]:
    """Tokens of ``text`` ending with an ``end`` token; ValueError at the first bad character."""
    tokens: list[Token] = []
    position = 0
    while True:
        while position < len(text) and text[position].isspace():
            position += 1
        if position == len(text):
            tokens.append(Token("end", "", position))
            return tokens
        match = _TOKEN.match(text, position)
        if match is None or match.end() == position:
            raise _error(text, position, f"unexpected character {text[position]!r}")
        kind = str(match.lastgroup)
        start = match.start(kind)
        tokens.append(Token(kind, match.group(kind), start))
        position = match.end()
        glued = position < len(text) and (text[position].isalnum() or text[position] in "_.'")
        if kind == "number" and glued:
            raise _error(text, position, f"unexpected {text[position]!r} after the number")


def parse_statements(text: str) -> list[Statement]:
    """The syntax tree of an expression (no name or literal checks yet)."""
    try:
        return _Parser(text).law()
    except RecursionError:
        raise ValueError(
            "expression is nested too deeply to parse; name sub-expressions (t1 = ...; ...)"
        ) from None


def literals_in_expression(text: str) -> list[float]:
    """Distinct literals (by bits, in order) the expression needs in the constant table.

    ``0.0`` is not listed: without a table entry it compiles to an output register still
    at 0, which is also how unary minus (0.0 - x) is compiled.
    """
    literals: list[float] = []
    seen: set[str] = set()
    for statement in parse_statements(text):
        for value in _numbers(statement.expr):
            if value.hex() not in seen and value.hex() != (0.0).hex():
                seen.add(value.hex())
                literals.append(value)
    return literals


def law_from_expression(
    text: str,
    inputs: Sequence[str],
    n_outputs: int,
    constant_table: Sequence[float],
    operators: Sequence[str] = OPERATOR_NAMES,
) -> LawSpec:
    """Compile an exact expression into a law reading ``inputs`` with the campaign's constants.

    Literals must be in ``constant_table`` bit for bit (see ``literals_in_expression``).
    Intermediate values live in input registers whose signal the expression does not need
    (after their last read) and in output registers; ValueError if they do not suffice.
    """
    if n_outputs not in (1, 4):
        raise ValueError(f"n_outputs = {n_outputs}: use 1 or 4")
    statements = parse_statements(text)
    resolver = _Resolver(text, inputs, constant_table)
    roots: list[int | None] = [None] * n_outputs
    temporaries: dict[str, int] = {}
    for statement in statements:
        node = resolver.resolve(statement.expr, temporaries)
        target = statement.target
        output = _output_index(target, n_outputs, statement, text)
        if output is None:
            assert target is not None
            if statement.heaviside:
                raise _error(text, statement.position, f"H(...) encloses an output, not {target}")
            if target in temporaries:
                raise _error(text, statement.position, f"{target} is defined twice")
            temporaries[target] = node
            continue
        if roots[output] is not None:
            raise _error(text, statement.position, f"output {OUTPUT_NAMES[output]} is defined twice")
        roots[output] = node
    missing = [OUTPUT_NAMES[e] for e, root in enumerate(roots) if root is None]
    if missing:
        raise ValueError(
            f"expression defines no {', '.join(missing)}; a {n_outputs}-output law needs "
            + ("one output expression" if n_outputs == 1 else "b1 = H(...); b2 = ...; b3 = ...; b4 = ...")
        )
    resolver.dag.roots = [r for r in roots if r is not None]
    canonical = [parse_input(name).name for name in inputs]
    instructions = compile_dag(resolver.dag, len(canonical), n_outputs, list(operators))
    return LawSpec(
        instructions=instructions,
        operators=list(operators),
        constants=[float(c) for c in constant_table],
        inputs=list(canonical),
        n_outputs=n_outputs,
    )


def _output_index(target: str | None, n_outputs: int, statement: Statement, text: str) -> int | None:
    """Output index of a statement's target, or None for a named sub-expression."""
    if target is None:
        if n_outputs != 1:
            raise _error(
                text,
                statement.position,
                "a 4-output law names each output: b1 = H(...); b2 = H(...); b3 = ...; b4 = ...",
            )
        return 0
    if target == "b" and n_outputs == 1:
        return 0
    if target in OUTPUT_NAMES:
        e = OUTPUT_NAMES.index(target)
        if e >= n_outputs:
            raise _error(text, statement.position, f"{target}: this law has only output b1")
        return e
    if target in FUNCTIONS or target == "H":
        raise _error(text, statement.position, f"{target} is a function and cannot be assigned")
    try:
        parse_input(target)
    except ValueError:
        return None
    raise _error(text, statement.position, f"{target} is an input and cannot be assigned")


def _numbers(node: Node) -> list[float]:
    found = [node.value] if node.kind == "num" else []
    for child in node.children:
        found += _numbers(child)
    return found


def _error(text: str, position: int, message: str) -> ValueError:
    return ValueError(f"{message} at position {position + 1} of {text!r}")


class _Parser:
    """Recursive descent over the token list, one method per grammar rule."""

    def __init__(self, text: str) -> None:
        self.text = text
        self.tokens = tokenize(text)
        self.at = 0

    def peek(self, offset: int = 0) -> Token:
        return self.tokens[min(self.at + offset, len(self.tokens) - 1)]

    def take(self) -> Token:
        token = self.tokens[self.at]
        self.at += 1
        return token

    def expect(self, symbol: str, what: str) -> Token:
        token = self.peek()
        if token.kind != "symbol" or token.text != symbol:
            raise self.unexpected(token, what)
        return self.take()

    def unexpected(self, token: Token, what: str) -> ValueError:
        found = "the end" if token.kind == "end" else repr(token.text)
        return _error(self.text, token.position, f"expected {what}, found {found}")

    def law(self) -> list[Statement]:
        statements = [self.statement()]
        while self.peek().text == ";":
            self.take()
            if self.peek().kind == "end":
                break
            statements.append(self.statement())
        if self.peek().kind != "end":
            raise self.unexpected(self.peek(), "an operator, ';' or the end")
        return statements

    def statement(self) -> Statement:
        start = self.peek()
        target = None
        if start.kind == "name" and self.peek(1).text == "=":
            target = start.text
            self.take()
            self.take()
        first = self.peek()
        if first.kind == "name" and first.text == "H" and self.peek(1).text == "(":
            self.take()
            self.take()
            expr = self.expr()
            self.expect(")", "')' closing H(")
            if self.peek().text not in (";", ""):
                raise _error(
                    self.text,
                    self.peek().position,
                    "H(...) must enclose the whole output; found more after it",
                )
            return Statement(target, expr, True, start.position)
        return Statement(target, self.expr(), False, start.position)

    def expr(self) -> Node:
        node = self.term()
        while self.peek().kind == "symbol" and self.peek().text in "+-":
            token = self.take()
            node = Node("bin", token.position, text=token.text, children=(node, self.term()))
        return node

    def term(self) -> Node:
        node = self.unary()
        while self.peek().kind == "symbol" and self.peek().text in "*/":
            token = self.take()
            node = Node("bin", token.position, text=token.text, children=(node, self.unary()))
        return node

    def unary(self) -> Node:
        token = self.peek()
        if token.kind == "symbol" and token.text == "-":
            self.take()
            if self.peek().kind == "number":
                number = self.take()
                return Node("num", token.position, value=-float(number.text))
            return Node("neg", token.position, children=(self.unary(),))
        return self.primary()

    def primary(self) -> Node:
        token = self.take()
        if token.kind == "number":
            return Node("num", token.position, value=float(token.text))
        if token.kind == "name":
            if self.peek().text == "(":
                if token.text == "H":
                    raise _error(self.text, token.position, "H(...) may only enclose a whole output")
                if token.text not in FUNCTIONS:
                    raise _error(
                        self.text,
                        token.position,
                        f"unknown function {token.text!r}; use one of {', '.join(FUNCTIONS)}",
                    )
                self.take()
                argument = self.expr()
                self.expect(")", f"')' closing {token.text}(")
                return Node("call", token.position, text=token.text, children=(argument,))
            return Node("name", token.position, text=token.text)
        if token.text == "(":
            node = self.expr()
            self.expect(")", "')'")
            return node
        self.at -= 1
        raise self.unexpected(token, "a number, an input, a function or '('")


class _Resolver:
    """Turns syntax trees into DAG nodes: names to registers, literals to table entries."""

    def __init__(self, text: str, inputs: Sequence[str], constant_table: Sequence[float]) -> None:
        self.text = text
        self.dag = Dag()
        self.inputs: dict[str, int] = {}
        for register, name in enumerate(inputs):
            try:
                self.inputs.setdefault(parse_input(name).name, register)
            except ValueError as exc:
                raise ValueError(f"inputs[{register}]: {exc}") from None
        self.input_names = list(inputs)
        self.table: dict[str, int] = {}
        for index, value in enumerate(constant_table):
            self.table.setdefault(float(value).hex(), index)

    def zero(self) -> int:
        """+0.0: the table's entry if it has one, else an output register not yet written."""
        if (0.0).hex() not in self.table:
            return self.dag.add(ZERO_KEY)
        return self.dag.add(("const", self.table[(0.0).hex()]))

    def resolve(self, node: Node, temporaries: dict[str, int]) -> int:
        if node.kind == "num":
            return self.literal(node)
        if node.kind == "name":
            return self.name(node, temporaries)
        children = [self.resolve(child, temporaries) for child in node.children]
        if node.kind == "neg":
            return self.dag.add(("op", "-", self.zero(), children[0]))
        return self.dag.add(("op", node.text, *children))

    def literal(self, node: Node) -> int:
        bits = node.value.hex()
        if bits == (0.0).hex():
            return self.zero()
        if bits not in self.table:
            raise _error(
                self.text,
                node.position,
                f"literal {node.value!r} is not in the campaign's constant table; add it first "
                "(campaign_constants(..., extra_literals=literals_in_expression(text)))",
            )
        return self.dag.add(("const", self.table[bits]))

    def name(self, node: Node, temporaries: dict[str, int]) -> int:
        if node.text in temporaries:
            return temporaries[node.text]
        if node.text in OUTPUT_NAMES or node.text == "b":
            raise _error(self.text, node.position, f"output {node.text} cannot be read in an expression")
        try:
            canonical = parse_input(node.text).name
        except ValueError:
            raise _error(
                self.text,
                node.position,
                f"unknown name {node.text!r}: not a sub-expression defined before it, nor an "
                f"input ({INPUT_SYNTAX_HELP})",
            ) from None
        if canonical not in self.inputs:
            raise _error(
                self.text,
                node.position,
                f"input {canonical} is not among the law's inputs {self.input_names}; add it to inputs",
            )
        return self.dag.add(("input", self.inputs[canonical]))
