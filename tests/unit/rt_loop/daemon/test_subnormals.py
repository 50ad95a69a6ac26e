"""Flushing subnormals on the unpaced tick thread: on inside the block, the previous state after."""

from __future__ import annotations

import threading

import numba
import numpy as np
import pytest

from rt_loop.daemon.subnormals import SUPPORTED, flush_enabled, flush_subnormals

TINY = float(np.finfo(np.float64).tiny)

pytestmark = pytest.mark.skipif(not SUPPORTED, reason="the MXCSR exists on x86-64 only")


@numba.njit(cache=False)
def _halve(value: float) -> float:
    return value * 0.5


def test___inside_the_block___numba_arithmetic_flushes_subnormals_to_zero() -> None:
    assert _halve(TINY) > 0.0
    with flush_subnormals() as flushing:
        assert flushing
        assert flush_enabled()
        assert _halve(TINY) == 0.0
        assert _halve(4.0 * TINY) == 2.0 * TINY


def test___after_the_block___the_previous_state_is_back() -> None:
    before = flush_enabled()
    with flush_subnormals():
        pass
    assert flush_enabled() == before
    assert _halve(TINY) > 0.0


def test___an_exception_inside___still_restores_the_state() -> None:
    with pytest.raises(RuntimeError), flush_subnormals():
        raise RuntimeError("boom")
    assert not flush_enabled()
    assert _halve(TINY) > 0.0


def test___a_thread_started_before___is_not_affected() -> None:
    go = threading.Event()
    seen: list[float] = []

    def halve_when_told() -> None:
        go.wait(timeout=30)
        seen.append(_halve(TINY))

    worker = threading.Thread(target=halve_when_told)
    worker.start()
    with flush_subnormals():
        go.set()
        worker.join(timeout=30)
    assert seen and seen[0] > 0.0
