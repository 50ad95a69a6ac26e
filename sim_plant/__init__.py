"""The reduced-order Ahmed-body plant (sim_plant_model.md), in numba; numpy, numba and pydantic only."""

from sim_plant._jit import keep_alive, plant_jit
from sim_plant.config import PlantCatalog, PlantConfig, load_plant_config
from sim_plant.energetics import energetics
from sim_plant.model import plant_run, plant_step
from sim_plant.openloop import PeriodicCase, WindowMeans, evaluate_pattern, reference_j
from sim_plant.plant import Plant, PlantTrace, new_plant_state
from sim_plant.state import PlantState

__all__ = [
    "PeriodicCase",
    "Plant",
    "PlantCatalog",
    "PlantConfig",
    "PlantState",
    "PlantTrace",
    "WindowMeans",
    "energetics",
    "evaluate_pattern",
    "keep_alive",
    "load_plant_config",
    "new_plant_state",
    "plant_jit",
    "plant_run",
    "plant_step",
    "reference_j",
]
