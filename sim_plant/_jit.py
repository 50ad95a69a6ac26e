"""One place for the njit options of the plant kernels: IEEE numerics, no fastmath, cached."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

import numba

F = TypeVar("F", bound=Callable[..., Any])

JIT_OPTIONS: dict[str, Any] = {"cache": True, "error_model": "numpy", "fastmath": False, "nogil": True}


def plant_jit(function: F) -> F:
    """Compile ``function`` with the plant's kernel options (same flags as rt_loop's kernel)."""
    return numba.njit(**JIT_OPTIONS)(function)  # type: ignore[no-any-return]


def plant_jit_inline(function: F) -> F:
    """Like ``plant_jit``, inlined into its njit callers at numba IR level.

    Separately compiled (cached) njit functions are called through a pointer, never inlined
    by LLVM; for the small helpers called ~50 times per sample that call costs more than
    their body, so they are inlined at the numba level instead.
    """
    return numba.njit(inline="always", **JIT_OPTIONS)(function)  # type: ignore[no-any-return]
