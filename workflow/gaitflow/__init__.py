"""gaitflow: gait-lab recordings and OpenSim models to dynamically consistent simulations."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("gaitflow")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
