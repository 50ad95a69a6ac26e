"""Flush subnormal floats to zero on the unpaced tick thread (x86-64 MXCSR FTZ and DAZ bits).

The simulated plant's decaying states (a closed valve's jet velocity, the line pressure's
transients) pass through the subnormal range (below 2.2e-308) on their way to exactly zero,
and every operation on a subnormal costs about a hundred cycles: a valves-OFF stretch ticks
at about 16 us instead of 0.5 us. With FTZ/DAZ those values are zero at once, which changes
nothing above 1e-308 (the campaign's J values are bit-identical, docs/performance.md).
The MXCSR is per thread (a thread started meanwhile inherits it), so other threads are not affected. On other
architectures ``flush_subnormals`` leaves the floating-point state alone.
"""

from __future__ import annotations

import platform
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from llvmlite import ir
from numba import types
from numba.core import cgutils as _cgutils
from numba.extending import intrinsic

from rt_loop.law._jit import kernel_jit

FTZ_DAZ_BITS = 0x8040
"""MXCSR bit 15 (flush to zero) and bit 6 (denormals are zero)."""
SUPPORTED = platform.machine().lower() in ("x86_64", "amd64")
"""True where the MXCSR exists (x86-64)."""
cgutils: Any = _cgutils  # numba's code-generation helpers are untyped


def _mxcsr_call(builder: Any, name: str, slot: Any) -> None:
    bytes_ptr = ir.IntType(8).as_pointer()
    function = cgutils.get_or_insert_function(
        builder.module, ir.FunctionType(ir.VoidType(), [bytes_ptr]), name
    )
    builder.call(function, [builder.bitcast(slot, bytes_ptr)])


def _read_mxcsr_typer(typingctx: Any) -> Any:
    """The calling thread's MXCSR (SSE control and status register), as int64."""

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        slot = cgutils.alloca_once(builder, ir.IntType(32))
        _mxcsr_call(builder, "llvm.x86.sse.stmxcsr", slot)
        return builder.zext(builder.load(slot), ir.IntType(64))

    return types.int64(), codegen


def _write_mxcsr_typer(typingctx: Any, value: Any) -> Any:
    """Load ``value`` (low 32 bits) into the calling thread's MXCSR."""

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        slot = cgutils.alloca_once(builder, ir.IntType(32))
        builder.store(builder.trunc(args[0], ir.IntType(32)), slot)
        _mxcsr_call(builder, "llvm.x86.sse.ldmxcsr", slot)
        return context.get_dummy_value()

    return types.none(value), codegen


_read_mxcsr: Any = intrinsic(_read_mxcsr_typer)
_write_mxcsr: Any = intrinsic(_write_mxcsr_typer)


@kernel_jit
def _swap_mxcsr(value: int) -> int:
    """Set the MXCSR to ``value``; return what it was."""
    old: int = _read_mxcsr()
    _write_mxcsr(value)
    return old


@kernel_jit
def _get_mxcsr() -> int:
    """The MXCSR as it is."""
    value: int = _read_mxcsr()
    return value


def flush_enabled() -> bool:
    """True when the calling thread flushes subnormals to zero (FTZ and DAZ both set)."""
    if not SUPPORTED:
        return False
    get: Any = _get_mxcsr
    return int(get()) & FTZ_DAZ_BITS == FTZ_DAZ_BITS


@contextmanager
def flush_subnormals() -> Iterator[bool]:
    """Within the block the calling thread flushes subnormals to zero; the previous state comes back after.

    Yields whether flushing is on (False where the MXCSR does not exist).
    """
    if not SUPPORTED:
        yield False
        return
    get: Any = _get_mxcsr
    swap: Any = _swap_mxcsr
    old = int(swap(int(get()) | FTZ_DAZ_BITS))
    try:
        yield True
    finally:
        swap(old)


__all__ = ["FTZ_DAZ_BITS", "SUPPORTED", "flush_enabled", "flush_subnormals"]
