"""The njit options of every kernel (shared with the plant): IEEE numerics, no fastmath, cached."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

import numba

from sim_plant._jit import JIT_OPTIONS, keep_alive

F = TypeVar("F", bound=Callable[..., Any])

__all__ = ["JIT_OPTIONS", "keep_alive", "kernel_jit", "kernel_jit_inline"]


def kernel_jit(function: F) -> F:
    """Compile ``function`` with the kernel options (non-finite values stay detectable)."""
    return numba.njit(**JIT_OPTIONS)(function)  # type: ignore[no-any-return]


def kernel_jit_inline(function: F) -> F:
    """Like ``kernel_jit``, inlined into its njit callers (the tick's per-stage helpers)."""
    return numba.njit(inline="always", **JIT_OPTIONS)(function)  # type: ignore[no-any-return]
