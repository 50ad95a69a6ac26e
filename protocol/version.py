"""The software version stamped on every result."""

from importlib.metadata import PackageNotFoundError, version

try:
    SOFTWARE_VERSION: str = version("lgpc")
except PackageNotFoundError:  # running from a source tree that was not installed
    SOFTWARE_VERSION = "0.0.0+source"
