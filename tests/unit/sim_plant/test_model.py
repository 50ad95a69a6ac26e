"""The plant kernel against its plain-Python twin, determinism, modes, delays and allocations."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from sim_plant import layout as L
from sim_plant.config import PlantConfig
from sim_plant.plant import Plant, as_commands
from sim_plant.rng import fill_normals, normal_table, seed_word
from tests.unit.sim_plant.reference_plant import DRAWS_PER_SAMPLE, RefPlant

ROOT = Path(__file__).resolve().parents[3]


def _mixed_commands(n: int, multi: bool) -> np.ndarray:
    """Rest, then different periodic forcings per edge, then rest again (covers the rest fast path)."""
    k = np.arange(n)
    cmds = np.zeros((n, 4), dtype=np.uint8)
    forced = (k >= 200) & (k < n - 300)
    cmds[:, 0] = forced & ((k % 6) < 2)
    cmds[:, 1] = forced & ((k % 10) < 3)
    cmds[:, 2] = forced & ((k % 8) < 4)
    cmds[:, 3] = forced & ((k % 5) < 2)
    if not multi:
        cmds[:] = cmds[:, :1]
    return cmds


@pytest.mark.parametrize(
    ("multi", "overrides"),
    [
        (False, {}),
        (True, {}),
        (True, {"bistable": True}),
        (False, {"valve_delay_samples": 0, "n_fd": 0}),
        (True, {"n_fd": 3, "valve_delay_samples": 5, "n_substeps": 8}),
        (False, {"fir_taps": (0.2, 0.5, 0.3)}),
    ],
)
def test___kernel___matches_the_reference_twin(multi: bool, overrides: dict[str, object]) -> None:
    config = PlantConfig(**overrides)
    n = 1200
    cmds = _mixed_commands(n, multi)
    trace = Plant(config, seed=5, multi_input=multi).run(cmds)
    g = np.empty(n * DRAWS_PER_SAMPLE)
    fill_normals(np.array([seed_word(5)], dtype=np.uint64), normal_table(), g)
    ref = RefPlant(config, multi)
    for k in range(n):
        cp, diag = ref.step(list(cmds[k]), g[k * DRAWS_PER_SAMPLE : (k + 1) * DRAWS_PER_SAMPLE])
        np.testing.assert_allclose(trace.cp[k], cp, rtol=0, atol=1e-12, err_msg=f"sample {k}")
        for name in ("c_b", "d", "p0_bar", "m", "a2"):
            assert trace.column(name)[k] == pytest.approx(diag[name], abs=1e-12), (k, name)


def test___same_seed___same_trace_and_other_seed_differs() -> None:
    cmds = _mixed_commands(3000, False)
    a = Plant(seed=11).run(cmds)
    b = Plant(seed=11).run(cmds)
    c = Plant(seed=12).run(cmds)
    assert np.array_equal(a.cp, b.cp) and np.array_equal(a.diag, b.diag)
    assert not np.allclose(a.cp, c.cp)


def test___reset___replays_the_same_trace() -> None:
    plant = Plant(seed=3)
    first = plant.run(_mixed_commands(800, False)).cp
    plant.reset()
    assert plant.steps == 0
    assert np.array_equal(plant.run(_mixed_commands(800, False)).cp, first)


def test___step_by_step___equals_run() -> None:
    cmds = _mixed_commands(600, False)
    stepped = Plant(seed=2)
    rows = [stepped.step(int(c)).copy() for c in cmds[:, 0]]
    assert np.array_equal(np.array(rows), Plant(seed=2).run(cmds).cp)


def test___single_and_multiple_input___agree_for_equal_commands() -> None:
    cmds = _mixed_commands(6000, False)
    single = Plant(seed=4, multi_input=False).run(cmds)
    multi = Plant(seed=4, multi_input=True).run(cmds)
    np.testing.assert_allclose(single.cp, multi.cp, rtol=0, atol=1e-9)
    np.testing.assert_allclose(single.diag, multi.diag, rtol=1e-9, atol=1e-9)


def test___initial_state___is_the_notes() -> None:
    plant = Plant()
    xf = plant.state.xf
    assert xf[L.X_P0] == 4.0 and xf[L.X_AR] == 1.0 and xf[L.X_AI] == 0.0
    for e in range(4):
        assert xf[L.X_EDGES + e * L.EDGE_STRIDE + L.E_PL] == 4.0
        assert xf[L.X_EDGES + e * L.EDGE_STRIDE + L.E_Q] == 1.0
    assert not xf[L.X_FIR :].any()


def test___first_samples___ramp_in_through_the_zero_fir_history() -> None:
    cp = Plant(seed=0).run_unforced(20).cp
    taps = PlantConfig().fir_taps
    assert abs(cp[0].mean()) < 0.05
    assert cp[0].mean() == pytest.approx(-0.2 * taps[0], abs=0.02)
    assert cp[19].mean() == pytest.approx(-0.2, abs=0.06)


def test___valve___acts_two_samples_after_the_command_is_handed_over() -> None:
    cmds = np.zeros(12, dtype=np.uint8)
    cmds[3:5] = 1
    trace = Plant(seed=0).run(cmds)
    x = trace.column("x_top")
    assert not x[:5].any()
    assert x[5] > 0.0
    no_delay = Plant(PlantConfig(valve_delay_samples=0), seed=0).run(cmds).column("x_top")
    assert not no_delay[:3].any() and no_delay[3] > 0.0


def test___diagnostics___are_consistent() -> None:
    trace = Plant(seed=1).run(_mixed_commands(2000, False))
    ratio = PlantConfig().jet_area_ratio
    np.testing.assert_allclose(trace.column("c_mu"), ratio * trace.column("m"))
    np.testing.assert_allclose(trace.column("mean_cp"), trace.cp.mean(axis=1), atol=1e-15)
    v = trace.column("v_top_m_s")
    np.testing.assert_allclose(trace.column("m"), (v / 15.0) ** 2, rtol=1e-12)
    assert trace.column("p0_bar").min() < 4.0
    assert 0.0 < trace.column("v_top_m_s").max() < 60.0


def test___commands___are_validated() -> None:
    with pytest.raises(ValueError, match="0 \\(valve OFF\\) or 1"):
        Plant().run(np.array([0, 2, 1]))
    with pytest.raises(ValueError, match="multi_input=True"):
        Plant().run(np.array([[1, 0, 0, 0]]))
    with pytest.raises(ValueError, match="shape"):
        as_commands(np.zeros((3, 3)), True)
    with pytest.raises(ValueError, match="non-negative"):
        Plant().run_unforced(-1)


NRT_SCRIPT = textwrap.dedent(
    """
    import numba, numpy as np
    from numba.core.runtime import rtsys
    from sim_plant import layout as L
    from sim_plant.model import plant_step
    from sim_plant.plant import Plant

    @numba.njit
    def driver(state, n):
        u = state.latch
        for k in range(n):
            u[0] = 1 if k % 6 < 2 else 0
            plant_step(state)

    for multi in (False, True):
        state = Plant(seed=0, multi_input=multi).state
        driver(state, 10)
        counts = []
        for n in (10, 50_000):
            before = rtsys.get_allocation_stats()
            driver(state, n)
            after = rtsys.get_allocation_stats()
            counts.append(after.alloc - before.alloc)
        print(counts[0], counts[1])
    """
)


def test___jitted_driver___nrt_allocations_do_not_grow_with_steps() -> None:
    env = {**os.environ, "NUMBA_NRT_STATS": "1", "PYTHONPATH": str(ROOT)}
    done = subprocess.run(
        [sys.executable, "-c", NRT_SCRIPT], env=env, cwd=ROOT, capture_output=True, text=True, timeout=240
    )
    assert done.returncode == 0, done.stderr
    rows = [list(map(int, line.split())) for line in done.stdout.splitlines() if line.strip()]
    assert len(rows) == 2
    for few, many in rows:
        assert few == many, rows


ASM_SCRIPT = textwrap.dedent(
    """
    import re
    import numpy as np
    from sim_plant.plant import Plant
    from sim_plant.model import plant_step

    Plant(seed=0).step(1)
    asm = next(iter(plant_step.inspect_asm().values()))
    core = [b for b in re.split(r"\\n\\t\\.globl\\t", asm) if b.startswith("_ZN9sim_plant5model10plant_step")]
    print(len(core), sum(b.count("NRT_incref") + b.count("NRT_decref") for b in core))
    """
)


def test___plant_step___keeps_no_reference_counting_per_call(tmp_path: Path) -> None:
    """keep_alive lets numba prune every incref/decref of the structure and its 9 arrays (~55 ns a step)."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path), "PYTHONPATH": str(ROOT)}
    done = subprocess.run(
        [sys.executable, "-c", ASM_SCRIPT], env=env, cwd=ROOT, capture_output=True, text=True, timeout=240
    )
    assert done.returncode == 0, done.stderr
    n_functions, n_refcount_sites = map(int, done.stdout.split())
    assert n_functions == 1
    assert n_refcount_sites == 0


@pytest.mark.parametrize("multi", [True, False])
def test___a_long_valves_off_stretch___leaves_no_subnormal_state_and_ends_at_exact_zero(multi: bool) -> None:
    plant = Plant(PlantConfig(), seed=5, multi_input=multi)
    pattern = np.zeros((2000, 4), dtype=np.uint8)
    pattern[:200:3] = 1
    plant.run(pattern)
    xf = plant.state.xf
    for _ in range(60):  # 30 s of valves OFF, looked at every 0.5 s
        plant.run(np.zeros((1000, 4), dtype=np.uint8))
        tiny = (xf != 0.0) & (np.abs(xf) < 1e-300)
        assert not tiny.any(), f"states {np.flatnonzero(tiny)} are subnormal: {xf[tiny]}"
    edges = xf[L.X_EDGES : L.X_EDGES + (4 if multi else 1) * L.EDGE_STRIDE].reshape(-1, L.EDGE_STRIDE)
    for name in ("E_I", "E_X", "E_V", "E_XI", "E_DEL", "E_U", "E_UD"):
        assert np.all(edges[:, getattr(L, name)] == 0.0), name
