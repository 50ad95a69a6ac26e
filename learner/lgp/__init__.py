"""Linear genetic programming for lgpc laws: random laws, crossover, mutation, expressions.

Every random choice takes an explicit ``numpy.random.Generator``. The law model itself is
``protocol.law.LawSpec``; ``LawShape`` is the frame a campaign's laws share.
"""

from learner.lgp.constants import campaign_constants
from learner.lgp.crossover import crossover, segment_lengths
from learner.lgp.effective import effective_fraction, effective_rows_per_output
from learner.lgp.expression import (
    exact_expression,
    output_name,
    program_listing,
    simplified_expression,
)
from learner.lgp.mutation import mutate
from learner.lgp.parse import law_from_expression, literals_in_expression
from learner.lgp.random_law import fit_to_shape, random_instructions, random_law, random_length
from learner.lgp.seed import seed_law
from learner.lgp.shape import LawShape

__all__ = [
    "LawShape",
    "campaign_constants",
    "crossover",
    "effective_fraction",
    "effective_rows_per_output",
    "exact_expression",
    "fit_to_shape",
    "law_from_expression",
    "literals_in_expression",
    "mutate",
    "output_name",
    "program_listing",
    "random_instructions",
    "random_law",
    "random_length",
    "seed_law",
    "segment_lengths",
    "simplified_expression",
]
