"""DAQ back ends behind one small interface; vendor libraries are imported lazily inside them."""

from hw_drivers.base import DaqBackend, DaqError, DaqNotFoundError, DaqReadError, DaqWriteError

__all__ = ["DaqBackend", "DaqError", "DaqNotFoundError", "DaqReadError", "DaqWriteError"]
