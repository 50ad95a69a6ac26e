"""PlantState: one numba type, shared arrays, checked input, and the same plant as its arrays."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

import numba
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim_plant import layout as L
from sim_plant.config import PlantConfig
from sim_plant.model import plant_step
from sim_plant.plant import Plant, new_plant_state
from sim_plant.state import FIELD_NAMES, FIELDS, PlantState

ROOT = Path(__file__).resolve().parents[3]
typeof: Any = numba.typeof


def test___every_plant___has_the_one_numba_type() -> None:
    single = new_plant_state(PlantConfig(), 0, False)
    multi = new_plant_state(PlantConfig(), 1, True, np.zeros((3, 20)), np.zeros(20))
    assert typeof(single) == typeof(multi) == typeof(single.scratch_copy())


def test___fields_from_python___are_the_arrays_the_kernel_writes() -> None:
    plant = Plant(seed=3)
    xf, cp = plant.state.xf, plant.state.cp
    plant.step(1)
    assert plant.state.xf is xf and plant.state.cp is cp
    assert plant.steps == 1 and plant.y is cp
    assert [name for name, *_ in FIELDS] == list(FIELD_NAMES)
    assert all(a is getattr(plant.state, n) for a, n in zip(plant.state.arrays, FIELD_NAMES, strict=True))


def test___scratch_copy___steps_without_touching_the_original() -> None:
    state = new_plant_state(PlantConfig(), 2, True)
    before = [a.copy() for a in state.arrays]
    copy = state.scratch_copy()
    plant_step(copy)
    assert all(np.array_equal(a, b) for a, b in zip(state.arrays, before, strict=True))
    assert copy.xi[L.I_STEPS] == 1 and state.xi[L.I_STEPS] == 0


def test___replace___shares_every_other_array() -> None:
    state = new_plant_state(PlantConfig(), 2, True, np.zeros((3, 17)), np.zeros(17))
    volts = np.zeros(17)
    other = state.replace(volts=volts)
    assert other.volts is volts
    assert all(a is b for a, b in zip(other.arrays[:-1], state.arrays[:-1], strict=True))
    with pytest.raises(ValueError, match="has no field volt; its fields are pf"):
        state.replace(volt=volts)


def test___table___is_made_read_only_and_a_writable_one_still_fits() -> None:
    state = new_plant_state(PlantConfig(), 0, False)
    arrays = list(state.arrays)
    arrays[2] = arrays[2].copy()
    assert arrays[2].flags.writeable
    rebuilt = PlantState(*arrays)
    assert not rebuilt.table.flags.writeable and arrays[2].flags.writeable
    assert typeof(rebuilt) == typeof(state)


@pytest.mark.parametrize(
    ("index", "bad", "message"),
    [
        (3, np.zeros(10, dtype=np.float32), r"PlantState.xf is float32\[1-d\]; give float64\[1-d\]"),
        (1, np.zeros(10), r"PlantState.shapes is float64\[1-d\]; give float64\[2-d\]"),
        (7, np.zeros(32)[::2], "PlantState.cp is not C-contiguous"),
        (5, [1, 2], "PlantState.rng is a list; give a numpy array"),
    ],
)
def test___a_wrong_array___is_refused_with_its_name(index: int, bad: Any, message: str) -> None:
    arrays: list[Any] = list(new_plant_state(PlantConfig(), 0, False).arrays)
    arrays[index] = bad
    with pytest.raises(ValueError, match=message):
        PlantState(*arrays)


def test___a_read_only_state_array___is_refused() -> None:
    arrays = list(new_plant_state(PlantConfig(), 0, False).arrays)
    arrays[3] = arrays[3].copy()
    arrays[3].setflags(write=False)
    with pytest.raises(ValueError, match=r"PlantState\.xf is read-only; the plant writes it"):
        PlantState(*arrays)


def test___too_few_arrays___are_refused() -> None:
    arrays = new_plant_state(PlantConfig(), 0, False).arrays
    with pytest.raises(ValueError, match=r"PlantState takes 11 arrays \(pf, shapes.*got 10"):
        PlantState(*arrays[:10])


@settings(max_examples=15, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    multi=st.booleans(),
    commands=st.lists(st.tuples(*[st.integers(0, 1)] * 4), min_size=1, max_size=60),
)
def test___stepping_the_structure___matches_plant_run_bit_for_bit(
    seed: int, multi: bool, commands: list[tuple[int, ...]]
) -> None:
    array = np.array(commands, dtype=np.uint8)
    if not multi:
        array = np.repeat(array[:, :1], 4, axis=1)
    trace = Plant(seed=seed, multi_input=multi).run(array)
    state = new_plant_state(PlantConfig(), seed, multi)
    for k, row in enumerate(array):
        state.latch[:] = row
        plant_step(state)
        assert state.cp.tobytes() == trace.cp[k].tobytes()
        assert state.diag.tobytes() == trace.diag[k].tobytes()


CACHE_SCRIPT = textwrap.dedent(
    """
    from sim_plant.model import plant_run
    from sim_plant.plant import Plant
    from sim_plant import state

    Plant(seed=1).run_unforced(3)
    hits = sum(plant_run.stats.cache_hits.values()) + sum(state._pack.stats.cache_hits.values())
    misses = sum(plant_run.stats.cache_misses.values()) + sum(state._pack.stats.cache_misses.values())
    print(hits, misses)
    """
)


def test___kernels_on_the_structure___load_from_the_disk_cache_in_a_new_process(tmp_path: Path) -> None:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path), "PYTHONPATH": str(ROOT)}
    rows = []
    for _ in range(2):  # the first run fills the (empty) cache, the second must only load
        done = subprocess.run(
            [sys.executable, "-c", CACHE_SCRIPT],
            env=env,
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=240,
        )
        assert done.returncode == 0, done.stderr
        rows.append(list(map(int, done.stdout.split())))
    assert rows[0] == [0, 2] and rows[1] == [2, 0], rows
