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


@numba.njit(**JIT_OPTIONS)
def keep_alive(*arrays):  # type: ignore[no-untyped-def]
    """Last use of a kernel's array arguments (a no-op once compiled).

    numba releases each array variable after its last use; when that falls inside a branch
    its reference-count pruning cannot pair the release with the acquire at entry and
    leaves an atomic incref/decref call per argument and per call (~90 ns per plant step
    with 9 arrays). Using every argument in the exit block lets the pass remove them all.
    """
