"""The plant as a Python object: its preallocated arrays, reset, one step, and recorded runs.

``Plant.state`` is the ``PlantState`` structure the kernels take, so that a caller's own njit
loop (the DAQ, the batch evaluator) can call ``model.plant_step`` with no Python per tick.
Commands given to ``step``/``run`` are those *handed to the plant* at that step: the DAQ's
one-sample output latch is the caller's (``SimulatedDaq``, ``rt_loop.law.batch``), the 2-sample
mechanical valve delay is the plant's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sim_plant import layout as L
from sim_plant.config import N_EDGES, N_TAPS, PlantConfig
from sim_plant.model import plant_run, plant_step
from sim_plant.rng import normal_table, seed_word
from sim_plant.state import PlantState


@dataclass
class PlantTrace:
    """Recorded Cp (n x 16) and diagnostics (n x N_DIAG, columns ``layout.DIAG_NAMES``)."""

    cp: NDArray[np.float64]
    diag: NDArray[np.float64]

    def column(self, name: str) -> NDArray[np.float64]:
        """One diagnostic by name (``layout.DIAG_NAMES``)."""
        column: NDArray[np.float64] = self.diag[:, L.DIAG_NAMES.index(name)]
        return column

    @property
    def mean_cp(self) -> NDArray[np.float64]:
        """Spatial mean of the recorded Cp per sample."""
        mean: NDArray[np.float64] = self.cp.mean(axis=1)
        return mean


def new_plant_state(
    config: PlantConfig,
    seed: int,
    multi_input: bool,
    conversion: NDArray[np.float64] | None = None,
    volts: NDArray[np.float64] | None = None,
) -> PlantState:
    """Fresh arrays: the note's initial state, the generator seeded with ``seed``, lines OFF.

    ``conversion`` and ``volts`` are a DAQ's analog read-out (``hw_drivers.sim_daq``); a bare
    plant has no channels.
    """
    xf, xi = L.initial_state(config, multi_input)
    return PlantState(
        L.pack_parameters(config),
        L.pack_shapes(config),
        normal_table(),
        xf,
        xi,
        np.array([seed_word(seed)], dtype=np.uint64),
        np.zeros(N_EDGES, dtype=np.uint8),
        np.zeros(N_TAPS, dtype=np.float64),
        np.zeros(L.N_DIAG, dtype=np.float64),
        conversion if conversion is not None else np.zeros((3, 0), dtype=np.float64),
        volts if volts is not None else np.zeros(0, dtype=np.float64),
    )


def as_commands(commands: ArrayLike, multi_input: bool) -> NDArray[np.uint8]:
    """Validate commands: n values (all edges) or n x 4 (top, bottom, left, right), each 0 or 1."""
    array = np.asarray(commands)
    if array.ndim == 1:
        array = np.repeat(array[:, None], N_EDGES, axis=1)
    if array.ndim != 2 or array.shape[1] != N_EDGES:
        raise ValueError(f"commands have shape {array.shape}; give n values or an n x {N_EDGES} array")
    if array.size and not np.isin(array, (0, 1)).all():
        raise ValueError("commands must be 0 (valve OFF) or 1 (valve ON)")
    out = np.ascontiguousarray(array, dtype=np.uint8)
    if not multi_input and out.shape[0] and not (out == out[:, :1]).all():
        raise ValueError(
            "a single-input plant drives the four edges together but the commands differ "
            "between edges; build the plant with multi_input=True"
        )
    return out


class Plant:
    """The simulated Ahmed-body plant: same config and seed, same trace."""

    def __init__(self, config: PlantConfig | None = None, seed: int = 0, multi_input: bool = False) -> None:
        self.config = config if config is not None else PlantConfig()
        self.multi_input = multi_input
        self.seed = seed
        self.state = new_plant_state(self.config, seed, multi_input)

    @property
    def y(self) -> NDArray[np.float64]:
        """The 16 recorded Cp of the last sample."""
        return self.state.cp

    @property
    def diag(self) -> NDArray[np.float64]:
        """Diagnostics of the last sample (columns ``layout.DIAG_NAMES``)."""
        return self.state.diag

    def reset(self, seed: int | None = None) -> None:
        """Back to the initial state; reseed (with the same seed unless one is given)."""
        if seed is not None:
            self.seed = seed
        self.state = new_plant_state(self.config, self.seed, self.multi_input)

    @property
    def steps(self) -> int:
        """Samples advanced since the last reset."""
        return int(self.state.xi[L.I_STEPS])

    def step(self, u: ArrayLike = 0) -> NDArray[np.float64]:
        """Advance one sample with command(s) ``u``; return the 16 recorded Cp (a view of ``y``)."""
        commands = as_commands(
            np.broadcast_to(np.asarray(u, dtype=np.int64), (N_EDGES,))[None, :], self.multi_input
        )
        self.state.latch[:] = commands[0]
        plant_step(self.state)
        return self.state.cp

    def run(self, commands: ArrayLike) -> PlantTrace:
        """Step once per command row (n or n x 4, as handed to the plant); record everything."""
        array = as_commands(commands, self.multi_input)
        n = array.shape[0]
        cp = np.empty((n, N_TAPS), dtype=np.float64)
        diag = np.empty((n, L.N_DIAG), dtype=np.float64)
        plant_run(self.state, array, cp, diag)
        return PlantTrace(cp=cp, diag=diag)

    def run_unforced(self, n_samples: int) -> PlantTrace:
        """``n_samples`` with the valves OFF."""
        if n_samples < 0:
            raise ValueError(f"n_samples = {n_samples}; give a non-negative number of samples")
        return self.run(np.zeros((n_samples, N_EDGES), dtype=np.uint8))
