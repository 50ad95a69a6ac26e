"""Seeding: a law given as an expression, compiled for a campaign's shape and length bounds."""

from __future__ import annotations

import numpy as np

from learner.lgp.parse import law_from_expression
from learner.lgp.random_law import fit_to_shape
from learner.lgp.shape import LawShape
from protocol.law import LawSpec


def seed_law(rng: np.random.Generator, text: str, shape: LawShape) -> LawSpec:
    """``law_from_expression`` with the shape's inputs, outputs, table and operators, then fitted.

    The campaign's table must already hold the expression's literals
    (``campaign_constants(..., extra_literals=literals_in_expression(text))``).
    """
    law = law_from_expression(
        text, list(shape.inputs), shape.n_outputs, list(shape.constants), list(shape.operators)
    )
    return fit_to_shape(rng, law, shape)
