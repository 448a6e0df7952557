"""Biped sliding-mode workbench: robust control of a five-link underactuated planar biped (CasADi)."""

__version__ = "0.1.0"

from .errors import ConfigError, GaitError, ParameterError, SingularMatrixError, WorkbenchError
from .gait import Gait
from .model import Biped
from .params import BipedParams, GaitParams

__all__ = [
    "Biped", "BipedParams", "ConfigError", "Gait", "GaitError", "GaitParams", "ParameterError",
    "SingularMatrixError", "WorkbenchError", "__version__",
]
