"""The plant's arrays as one numba structure (a ``structref``): what every plant-stepping kernel takes.

One ``PlantState`` holds the plant's parameters and state (``pf``, ``shapes``, ``table``, ``xf``,
``xi``, ``rng``), its input and outputs of one sample (``latch``: the commands handed to it at the
next step; ``cp``: the 16 recorded Cp; ``diag``: the diagnostics) and a DAQ's analog read-out of
it (``conversion``: 3 x channels; ``volts``: one value per channel; no channels for a bare plant).
A kernel receives the structure as one pointer: a call from Python unboxes one object instead of
eleven arrays, and an njit caller passes one word instead of eleven array structs
(docs/performance.md, "The plant's state as one structure"). The arrays are shared, not copied:
a ``PlantState`` is a view of arrays its owner (``Plant``, ``SimulatedDaq``) keeps.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import from_dtype
from numba.core import types
from numba.experimental import structref
from numpy.typing import NDArray

from sim_plant._jit import plant_jit

FIELDS: tuple[tuple[str, Any, int, bool], ...] = (
    ("pf", np.float64, 1, True),
    ("shapes", np.float64, 2, True),
    ("table", np.float64, 1, False),
    ("xf", np.float64, 1, True),
    ("xi", np.int64, 1, True),
    ("rng", np.uint64, 1, True),
    ("latch", np.uint8, 1, True),
    ("cp", np.float64, 1, True),
    ("diag", np.float64, 1, True),
    ("conversion", np.float64, 2, True),
    ("volts", np.float64, 1, True),
)
"""(name, dtype, ndim, writable) of each array, in order; every array is C-contiguous."""

FIELD_NAMES: tuple[str, ...] = tuple(name for name, _, _, _ in FIELDS)


@structref.register
class PlantStateType(types.StructRef):
    """The numba type of ``PlantState`` (one type: every kernel compiles one specialization for it)."""


_state_type: Any = PlantStateType  # numba's type classes are untyped
_new_struct: Any = structref.new
_define_boxing: Any = structref.define_boxing

PLANT_STATE_TYPE: Any = _state_type(
    [
        (name, types.Array(from_dtype(np.dtype(dtype)), ndim, "C", readonly=not writable))
        for name, dtype, ndim, writable in FIELDS
    ]
)


@plant_jit
def _pack(
    pf: NDArray[np.float64],
    shapes: NDArray[np.float64],
    table: NDArray[np.float64],
    xf: NDArray[np.float64],
    xi: NDArray[np.int64],
    rng: NDArray[np.uint64],
    latch: NDArray[np.uint8],
    cp: NDArray[np.float64],
    diag: NDArray[np.float64],
    conversion: NDArray[np.float64],
    volts: NDArray[np.float64],
) -> PlantState:
    """The structure holding the given arrays (compiled once, cached like every plant kernel)."""
    state = _new_struct(PLANT_STATE_TYPE)
    state.pf = pf
    state.shapes = shapes
    state.table = table
    state.xf = xf
    state.xi = xi
    state.rng = rng
    state.latch = latch
    state.cp = cp
    state.diag = diag
    state.conversion = conversion
    state.volts = volts
    packed: PlantState = state
    return packed


def _checked(name: str, dtype: Any, ndim: int, writable: bool, value: Any) -> NDArray[Any]:
    """``value`` as the field's array type, or a ValueError naming what is wrong."""
    if not isinstance(value, np.ndarray):
        raise ValueError(f"PlantState.{name} is a {type(value).__name__}; give a numpy array")
    if value.dtype != dtype or value.ndim != ndim:
        raise ValueError(
            f"PlantState.{name} is {value.dtype}[{value.ndim}-d]; give {np.dtype(dtype)}[{ndim}-d]"
        )
    if not value.flags.c_contiguous:
        raise ValueError(f"PlantState.{name} is not C-contiguous; give np.ascontiguousarray of it")
    if writable and not value.flags.writeable:
        raise ValueError(f"PlantState.{name} is read-only; the plant writes it, give a writable array")
    checked: NDArray[Any] = value
    if not writable and checked.flags.writeable:
        checked = checked.view()
        checked.setflags(write=False)
    return checked


class PlantState(structref.StructRefProxy):
    """The plant's arrays as one structure; from Python, its fields are the arrays themselves.

    Build it with the arrays in ``FIELD_NAMES`` order; they are checked, shared and never
    replaced, so reading ``state.xf`` from Python is a plain attribute read.
    """

    __slots__ = ("_arrays",)
    _arrays: tuple[NDArray[Any], ...]

    def __new__(cls, *values: NDArray[Any]) -> PlantState:
        if len(values) != len(FIELDS):
            raise ValueError(
                f"PlantState takes {len(FIELDS)} arrays ({', '.join(FIELD_NAMES)}), got {len(values)}"
            )
        arrays = tuple(_checked(*field, value) for field, value in zip(FIELDS, values, strict=True))
        state: PlantState = _pack(*arrays)
        state._arrays = arrays
        return state

    @property
    def arrays(self) -> tuple[NDArray[Any], ...]:
        """The eleven arrays, in ``FIELD_NAMES`` order."""
        return self._arrays

    def replace(self, **arrays: NDArray[Any]) -> PlantState:
        """Another structure sharing these arrays except the ones given by name (e.g. ``volts``)."""
        unknown = sorted(set(arrays) - set(FIELD_NAMES))
        if unknown:
            raise ValueError(
                f"PlantState has no field {', '.join(unknown)}; its fields are {', '.join(FIELD_NAMES)}"
            )
        return PlantState(
            *(arrays.get(name, value) for name, value in zip(FIELD_NAMES, self._arrays, strict=True))
        )

    def scratch_copy(self) -> PlantState:
        """A structure on copies of every array (same numba type), for warm-ups that leave the plant alone."""
        return PlantState(*(np.copy(a) for a in self._arrays))

    @property
    def pf(self) -> NDArray[np.float64]:
        """Packed parameters (``layout.P_*``)."""
        return self._arrays[0]

    @property
    def shapes(self) -> NDArray[np.float64]:
        """Per-tap shape coefficients (``layout.S_*`` x 16)."""
        return self._arrays[1]

    @property
    def table(self) -> NDArray[np.float64]:
        """The normal quantile table of the noise generator (read-only)."""
        return self._arrays[2]

    @property
    def xf(self) -> NDArray[np.float64]:
        """Float state (``layout.X_*``)."""
        return self._arrays[3]

    @property
    def xi(self) -> NDArray[np.int64]:
        """Integer state (``layout.I_*``)."""
        return self._arrays[4]

    @property
    def rng(self) -> NDArray[np.uint64]:
        """The xorshift64* generator's word."""
        return self._arrays[5]

    @property
    def latch(self) -> NDArray[np.uint8]:
        """The 4 commands handed to the plant at its next step (a DAQ's output latch)."""
        return self._arrays[6]

    @property
    def cp(self) -> NDArray[np.float64]:
        """The 16 recorded Cp of the last step."""
        return self._arrays[7]

    @property
    def diag(self) -> NDArray[np.float64]:
        """Diagnostics of the last step (``layout.DIAG_NAMES``)."""
        return self._arrays[8]

    @property
    def conversion(self) -> NDArray[np.float64]:
        """A DAQ's volts conversion (3 x channels; ``hw_drivers.sim_daq.conversion_table``)."""
        return self._arrays[9]

    @property
    def volts(self) -> NDArray[np.float64]:
        """A DAQ's analog channels in volts, written by ``hw_drivers.sim_daq.simulated_read``."""
        return self._arrays[10]


_define_boxing(PlantStateType, PlantState)
# Every PlantState has this one type: a class attribute instead of the base's property saves
# numba's dispatcher a Python-level property call per call (measurable on the paced tick).
PlantState._numba_type_ = PLANT_STATE_TYPE  # type: ignore[method-assign]

__all__ = ["FIELDS", "FIELD_NAMES", "PLANT_STATE_TYPE", "PlantState", "PlantStateType"]
