"""Seeds for the first generation: expressions, laws of earlier campaigns, periodic forcing.

Seeds are always evaluated again (an old cost is never trusted). Their literals join the
campaign's constant table before any law is drawn, so they keep their exact values. A
single-output seed in a 4-output campaign drives all four edges (out_e := out_1 + out_e).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from learner.config import CampaignConfig
from learner.errors import ConfigError, StoreError
from learner.lgp import LawShape, fit_to_shape, law_from_expression, literals_in_expression
from learner.periodic import periodic_grid
from protocol.inputs import parse_input
from protocol.law import OPERATOR_ARITY, LawSpec


@dataclass(frozen=True)
class SeedSource:
    """A seed before the constant table exists: how to build it, and the literals it needs."""

    kind: str
    """'expression', 'campaign' or 'periodic'."""
    origin: str
    literals: tuple[float, ...]
    expressions: tuple[str, ...] = ()
    law: LawSpec | None = None


@dataclass(frozen=True)
class Seed:
    """A seed law of the campaign's shape, with where it came from."""

    law: LawSpec
    operator: str
    origin: str


def seed_sources(config: CampaignConfig) -> list[SeedSource]:
    """Every seed the config names, with its literals (ConfigError for a bad expression or store)."""
    sources: list[SeedSource] = []
    for position, item in enumerate(config.seeding.expressions):
        texts = (item.expression,) if isinstance(item.expression, str) else tuple(item.expression)
        literals: list[float] = []
        for text in texts:
            try:
                literals += literals_in_expression(text)
            except ValueError as exc:
                raise ConfigError(f"seeding.expressions[{position}]: {exc}") from None
        sources.append(SeedSource("expression", "; ".join(texts), tuple(literals), texts))
    for position, campaign in enumerate(config.seeding.campaigns):
        where = f"seeding.campaigns[{position}]"
        for law_hash, law in _campaign_laws(campaign.store, campaign.top, where):
            used = _constants_used(law)
            sources.append(SeedSource("campaign", f"{campaign.store}#{law_hash}", tuple(used), law=law))
    if config.seeding.periodic_grid != "none":
        for case in periodic_grid(config.seeding.periodic_grid):
            sources.append(
                SeedSource(
                    "periodic",
                    f"St_H {case.strouhal:.2f} duty {case.duty:.3f}",
                    (case.threshold,),
                    (case.expression,),
                )
            )
    return sources


def build_seeds(rng: np.random.Generator, sources: list[SeedSource], shape: LawShape) -> list[Seed]:
    """Seed laws of ``shape`` (its table already holds every source's literals), fitted to its bounds."""
    seeds = []
    for position, source in enumerate(sources):
        where = f"seed {position + 1} ({source.origin})"
        try:
            if source.law is not None:
                law = adapt_law(source.law, shape)
            else:
                law = _from_expressions(source.expressions, shape)
            law = fit_to_shape(rng, law, shape)
        except ValueError as exc:
            raise ConfigError(f"{where}: {exc}") from None
        seeds.append(Seed(law, "periodic" if source.kind == "periodic" else "seed", source.origin))
    return seeds


def _from_expressions(texts: tuple[str, ...], shape: LawShape) -> LawSpec:
    """One expression (broadcast to 4 edges if needed), or one per output joined as b1..b4."""
    if len(texts) == 1:
        text = texts[0]
        if shape.n_outputs == 4 and "b1" not in text:
            single = law_from_expression(
                text, list(shape.inputs), 1, list(shape.constants), list(shape.operators)
            )
            return adapt_law(single, shape)
        return law_from_expression(
            text, list(shape.inputs), shape.n_outputs, list(shape.constants), list(shape.operators)
        )
    if len(texts) != shape.n_outputs:
        raise ValueError(
            f"{len(texts)} expressions for a {shape.n_outputs}-output law; give 1 or {shape.n_outputs}"
        )
    joined = "; ".join(f"b{e + 1} = {text}" for e, text in enumerate(texts))
    return law_from_expression(
        joined, list(shape.inputs), shape.n_outputs, list(shape.constants), list(shape.operators)
    )


def adapt_law(law: LawSpec, shape: LawShape) -> LawSpec:
    """The same effective program on ``shape``'s registers: inputs by name, constants by value.

    Input registers the program only uses as scratch (written before read) move to inputs
    of the shape the program does not read. A single-output law in a 4-output shape gets
    three instructions copying its output to the other edges.
    """
    if law.n_outputs == 4 and shape.n_outputs == 1:
        raise ValueError("a 4-output law cannot seed a single-output campaign")
    effective = law.effective()
    read = effective.registers_read()
    target_inputs = [parse_input(name).name for name in shape.inputs]
    mapping: dict[int, int] = {}
    for register in sorted(read):
        name = parse_input(law.inputs[register]).name
        if name not in target_inputs:
            raise ValueError(f"the law reads {name}, which the campaign's inputs {list(shape.inputs)} lack")
        mapping[register] = target_inputs.index(name)
    written = {row[3] for row in effective.instructions if row[3] < law.n_inputs}
    free = [r for r in range(shape.n_inputs) if r not in mapping.values()]
    for register in sorted(written - read):
        if not free:
            raise ValueError("the campaign has too few input registers for the law's intermediate values")
        mapping[register] = free.pop(0)
    for e in range(law.n_outputs):
        mapping[law.n_inputs + e] = shape.n_inputs + e
    table = {c.hex(): i for i, c in enumerate(shape.constants)}
    first_constant = shape.n_inputs + shape.n_outputs
    for c_index, value in enumerate(law.constants):
        if value.hex() in table:
            mapping[law.first_constant_register + c_index] = first_constant + table[value.hex()]
    operator_index = {name: i for i, name in enumerate(shape.operators)}
    rows: list[tuple[int, int, int, int]] = []
    for row, (op1, op2, _, dest) in enumerate(effective.instructions):
        name = effective.operator_name(row)
        if name not in operator_index:
            raise ValueError(f"the law uses operator {name!r}, which the campaign's operators lack")
        unary = OPERATOR_ARITY[name] == 1
        try:
            new = (
                mapping[op1],
                mapping[op1] if unary else mapping[op2],
                operator_index[name],
                mapping[dest],
            )
        except KeyError as exc:
            raise ValueError(
                f"the law's constant {law.constants[exc.args[0] - law.first_constant_register]!r} "
                "is not in the "
                "campaign's constant table (seed literals must join it)"
            ) from None
        rows.append(new)
    if law.n_outputs == 1 and shape.n_outputs == 4:
        if "+" not in operator_index:
            raise ValueError("copying a single-output law to four edges needs the '+' operator")
        out = shape.n_inputs
        rows += [(out, out + e, operator_index["+"], out + e) for e in range(1, 4)]
    return shape.law(rows)


def _constants_used(law: LawSpec) -> list[float]:
    """Constants the effective program reads (the literals a seeded law brings)."""
    first = law.first_constant_register
    used: list[float] = []
    for row in law.effective().instructions:
        for register in row[:2]:
            if register >= first and law.constants[register - first] not in used:
                used.append(law.constants[register - first])
    return used


def _campaign_laws(path: str, top: int, where: str) -> list[tuple[str, LawSpec]]:
    """The best ``top`` distinct laws of the last ranked generation of another store."""
    from learner.store import CampaignStore

    if not Path(path).is_file():
        raise ConfigError(f"{where}: campaign store {path!r} does not exist")
    try:
        store = CampaignStore(path, create=False)
    except StoreError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    try:
        generation = store.last_ranked_generation()
        if generation is None:
            raise ConfigError(f"{where}: campaign {path!r} has no ranked generation yet")
        rows = store.query(
            "SELECT r.law_hash AS law_hash, i.law_json AS law_json FROM rankings r JOIN individuals i"
            " ON i.generation = r.generation AND i.position = r.position"
            " WHERE r.generation = ? AND r.status = 'evaluated' ORDER BY r.rank",
            (generation,),
        )
    finally:
        store.close()
    laws: list[tuple[str, LawSpec]] = []
    for row in rows:
        if any(row["law_hash"] == known for known, _ in laws):
            continue
        laws.append((row["law_hash"], LawSpec.model_validate(json.loads(row["law_json"]))))
        if len(laws) == top:
            break
    return laws
