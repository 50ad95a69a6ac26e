"""The plant kernels as they were called before ``sim_plant.PlantState``: eleven arrays per call.

Kept only so that bench/plant.py can time the old argument list and the one structure in the
same run (``*_ratio_vs_before``). The bodies are the product's (``model.advance``, the volts
conversion, ``kernel.tick``, the prefetches and the clock of ``spin_tick``); only the way the
plant's arrays travel differs: as separate arguments, pre-built into a tuple the caller splats.
"""

# mypy: allow-untyped-defs, allow-untyped-calls

from __future__ import annotations

from typing import Any

import numpy as np

from hw_drivers.sim_daq import C_GAIN, C_OFFSET, C_P0
from hw_drivers.spin_tick import (
    N_TIMES,
    T_DONE,
    T_WAKE,
    _clock_monotonic_ns,
    _prefetch_all,
    _prefetch_noise,
    monotonic_ns,
)
from rt_loop.daemon.ring import put_sample
from rt_loop.law import kernel
from rt_loop.law._jit import kernel_jit
from rt_loop.law.batch import B_STOP_TICKS, B_SUM_M, B_SUM_P0, B_SUM_V3, MAX_STOP_TICKS, _record
from sim_plant import layout as PL
from sim_plant._jit import keep_alive, plant_jit
from sim_plant.model import advance
from sim_plant.state import PlantState


def arguments(plant: PlantState) -> tuple[Any, ...]:
    """The old ``fused_arguments`` tuple: the structure's eleven arrays, in order."""
    return plant.arrays


@plant_jit
def plant_step_before(pf, shapes, table, xf, xi, rng, u, y, diag):
    """The old ``plant_step``: nine arrays."""
    advance(pf, shapes, table, xf, xi, rng, u, y, diag)
    keep_alive(pf, shapes, table, xf, xi, rng, u, y, diag)


@plant_jit
def simulated_read_before(pf, shapes, table, xf, xi, rng, latch, cp, diag, conversion, volts):
    """The old ``simulated_read``: eleven arrays."""
    plant_step_before(pf, shapes, table, xf, xi, rng, latch, cp, diag)
    p0 = diag[PL.D_P0]
    for j in range(conversion.shape[1]):
        value = conversion[C_OFFSET, j] + conversion[C_P0, j] * p0
        if j < 16:
            value += conversion[C_GAIN, j] * cp[j]
        volts[j] = value
    keep_alive(pf, shapes, table, xf, xi, rng, latch, cp, diag, conversion, volts)


@kernel_jit
def sim_tick_before(
    pf, shapes, table, xf, xi, rng, latch, cp, diag, conversion, volts, law_i, law_f, sf, si, k, in_window, u
):
    """The old ``sim_tick``."""
    simulated_read_before(pf, shapes, table, xf, xi, rng, latch, cp, diag, conversion, volts)
    kernel.tick(law_i, law_f, sf, si, volts, k, in_window, u)
    for e in range(latch.shape[0]):
        latch[e] = 1 if u[e] else 0


@kernel_jit
def spin_tick_before(
    pf,
    shapes,
    table,
    xf,
    xi,
    rng,
    latch,
    cp,
    diag,
    conversion,
    volts,
    law_i,
    law_f,
    sf,
    si,
    k,
    in_window,
    u,
    deadline_ns,
    times,
):
    """The old ``spin_tick``."""
    if times.shape[0] < N_TIMES:
        raise ValueError("spin_tick: times must be int64[2] (wake_ns, done_ns)")
    now = _clock_monotonic_ns()
    if now < deadline_ns:
        _prefetch_all(pf)
        _prefetch_all(shapes)
        _prefetch_all(xf)
        _prefetch_all(xi)
        _prefetch_all(rng)
        _prefetch_all(latch)
        _prefetch_all(cp)
        _prefetch_all(diag)
        _prefetch_all(conversion)
        _prefetch_all(volts)
        _prefetch_all(law_i)
        _prefetch_all(law_f)
        _prefetch_all(sf)
        _prefetch_all(si)
        _prefetch_all(u)
        _prefetch_noise(table, rng)
        while now < deadline_ns:
            now = _clock_monotonic_ns()
    times[T_WAKE] = now
    plant = (pf, shapes, table, xf, xi, rng, latch, cp, diag, conversion, volts)
    sim_tick_before(*plant, law_i, law_f, sf, si, k, in_window, u)
    times[T_DONE] = _clock_monotonic_ns()


@kernel_jit
def run_ticks_before(
    pf,
    shapes,
    table,
    xf,
    xi,
    rng,
    latch,
    cp,
    diag,
    conversion,
    volts,
    law_i,
    law_f,
    sf,
    si,
    job_k,
    in_window,
    u,
    header,
    ints,
    floats,
    diag_out,
    lines_out,
    k,
    job,
    phase,
    m_index,
    v3_index,
    n,
):
    """The old ``run_ticks``."""
    for step in range(n):
        start = monotonic_ns()
        sim_tick_before(
            pf,
            shapes,
            table,
            xf,
            xi,
            rng,
            latch,
            cp,
            diag,
            conversion,
            volts,
            law_i,
            law_f,
            sf,
            si,
            job_k + step,
            in_window,
            u,
        )
        done = monotonic_ns()
        put_sample(
            header,
            ints,
            floats,
            diag_out,
            lines_out,
            k + step,
            job,
            phase,
            0,
            done - start,
            False,
            sf,
            volts,
            u,
            diag,
            m_index,
            v3_index,
        )


@kernel_jit
def evaluate_before(
    pf,
    shapes,
    table,
    xf,
    xi,
    rng,
    law_i,
    law_f,
    off_i,
    off_f,
    kf,
    ki,
    n_rest,
    n_settle,
    n_window,
    bacc,
    cp_trace,
    line_trace,
    diag_trace,
    trace_first,
):
    """The old ``rt_loop.law.batch._evaluate``."""
    latch = np.zeros(4, dtype=np.uint8)
    u_out = np.zeros(4, dtype=np.uint8)
    y = np.zeros(16, dtype=np.float64)
    diag = np.zeros(PL.N_DIAG, dtype=np.float64)
    n = 0
    for k in range(n_rest):
        plant_step_before(pf, shapes, table, xf, xi, rng, latch, y, diag)
        kernel.tick(off_i, off_f, kf, ki, y, k, False, u_out)
        for e in range(4):
            latch[e] = u_out[e]
        _record(n - trace_first, y, u_out, diag, cp_trace, line_trace, diag_trace)
        n += 1
    for k in range(n_settle + n_window):
        plant_step_before(pf, shapes, table, xf, xi, rng, latch, y, diag)
        in_window = k >= n_settle
        kernel.tick(law_i, law_f, kf, ki, y, k, in_window, u_out)
        for e in range(4):
            latch[e] = u_out[e]
        if in_window:
            bacc[B_SUM_M] += diag[PL.D_M]
            bacc[B_SUM_V3] += diag[PL.D_V3]
            bacc[B_SUM_P0] += diag[PL.D_P0]
        _record(n - trace_first, y, u_out, diag, cp_trace, line_trace, diag_trace)
        n += 1
    k = n_settle + n_window
    stops = 0
    while stops < MAX_STOP_TICKS:
        if latch[0] == 0 and latch[1] == 0 and latch[2] == 0 and latch[3] == 0:
            break
        plant_step_before(pf, shapes, table, xf, xi, rng, latch, y, diag)
        kernel.tick(off_i, off_f, kf, ki, y, k, False, u_out)
        for e in range(4):
            latch[e] = u_out[e]
        _record(n - trace_first, y, u_out, diag, cp_trace, line_trace, diag_trace)
        n += 1
        k += 1
        stops += 1
    bacc[B_STOP_TICKS] = stops
    keep_alive(
        pf,
        shapes,
        table,
        xf,
        xi,
        rng,
        law_i,
        law_f,
        off_i,
        off_f,
        kf,
        ki,
        bacc,
        cp_trace,
        line_trace,
        diag_trace,
        latch,
        u_out,
        y,
        diag,
    )


__all__ = [
    "arguments",
    "evaluate_before",
    "plant_step_before",
    "run_ticks_before",
    "sim_tick_before",
    "simulated_read_before",
    "spin_tick_before",
]
