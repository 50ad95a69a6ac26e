"""Calibrations the note asks for: Y2_ref, the unforced mean of y_w^2 of the discrete bistable model."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from sim_plant.config import PlantConfig
from sim_plant.plant import Plant


def calibrate_y2_ref(
    config: PlantConfig | None = None,
    seeds: Sequence[int] = tuple(range(8)),
    seconds: float = 200.0,
    warmup_s: float = 2.0,
) -> float:
    """Unforced mean of y_w^2 over ``seeds`` x ``seconds`` (after ``warmup_s``), bistability on.

    ``PlantConfig.y2_ref`` = 0.880 was measured with ``seeds=range(32), seconds=500``.
    """
    cfg = (config if config is not None else PlantConfig()).with_overrides(bistable=True)
    n_warm = round(warmup_s / cfg.dt_s)
    n = round(seconds / cfg.dt_s)
    if n <= 0 or not seeds:
        raise ValueError("give at least one seed and a positive duration")
    values = []
    for seed in seeds:
        plant = Plant(cfg, seed=seed, multi_input=True)
        plant.run_unforced(n_warm)
        values.append(float(np.mean(plant.run_unforced(n).column("y_w") ** 2)))
    return float(np.mean(values))
