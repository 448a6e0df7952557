"""Biped sliding-mode workbench: robust control of a five-link underactuated planar biped (CasADi)."""

from ._version import __version__
from .control import Controller, SurfaceGains
from .errors import ConfigError, GaitError, ParameterError, SingularMatrixError, WorkbenchError
from .gait import Gait
from .model import Biped
from .params import BipedParams, GaitParams
from .simulate import PushParams, SimOptions, Walker, WalkResult, simulate
from .stability import hurwitz_along_reference, hurwitz_margin, hurwitz_of_walk
from .tune import tune

__all__ = [
    "Biped", "BipedParams", "ConfigError", "Controller", "Gait", "GaitError", "GaitParams", "ParameterError",
    "PushParams", "SimOptions", "SingularMatrixError", "SurfaceGains", "Walker", "WalkResult", "WorkbenchError",
    "__version__", "hurwitz_along_reference", "hurwitz_margin", "hurwitz_of_walk", "simulate", "tune",
]
