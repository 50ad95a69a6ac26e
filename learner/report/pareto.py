"""The (J, C_mu) trade-off of every evaluated law: its points and their Pareto front.

A law's point is the mean J and the mean C_mu of its valid evaluations, C_mu as the
campaign's ``[energy]`` section obtains it (the simulated plant's energetics, or the
jet-velocity calibration of a rig). The front holds the laws no other law beats in both.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from learner.config import EnergyConfig
from learner.objective import energy_terms
from learner.report.data import CampaignData

PAPER_B_STAR = (0.664, 9.609e-3)
"""The paper's optimal periodic forcing b* (St_H 6.6, 33 %): J and C_mu (table of section 6.1)."""


@dataclass(frozen=True)
class LawPoint:
    """One evaluated law in the (J, C_mu) plane."""

    law_hash: str
    j: float
    c_mu: float
    n_evaluations: int


def law_points(data: CampaignData) -> list[LawPoint]:
    """Mean J and C_mu of every law with valid evaluations that carry C_mu (first-seen order)."""
    energy = EnergyConfig.model_validate(data.config.get("energy", {}))
    overrides = dict(data.config.get("plant", {}).get("overrides", {}))
    values: dict[str, list[tuple[float, float]]] = {}
    for evaluation in data.evaluations:
        if (
            evaluation.kind != "law"
            or not evaluation.valid
            or evaluation.j is None
            or not evaluation.law_hash
        ):
            continue
        terms = energy_terms(evaluation.result, energy, overrides)
        if terms is not None and np.isfinite(evaluation.j):
            values.setdefault(evaluation.law_hash, []).append((evaluation.j, terms.c_mu))
    return [
        LawPoint(law_hash, float(np.mean([j for j, _ in v])), float(np.mean([c for _, c in v])), len(v))
        for law_hash, v in values.items()
    ]


def pareto_front(points: Sequence[LawPoint]) -> list[LawPoint]:
    """The points no other point beats in both J and C_mu (lower is better), by increasing C_mu."""
    front: list[LawPoint] = []
    for point in sorted(points, key=lambda p: (p.c_mu, p.j, p.law_hash)):
        if not front or point.j < front[-1].j:
            front.append(point)
    return front
