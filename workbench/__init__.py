"""Biped sliding-mode workbench: robust control of a five-link underactuated planar biped (CasADi)."""

from workbench._version import __version__
from workbench.core.errors import ConfigError, GaitError, ParameterError, SingularMatrixError, WorkbenchError
from workbench.model.biped import Biped
from workbench.model.control import Controller, SurfaceGains
from workbench.model.gait import Gait
from workbench.model.params import BipedParams, GaitParams
from workbench.stability.frozen import hurwitz_along_reference, hurwitz_margin, hurwitz_of_walk
from workbench.tune.frozen import tune
from workbench.walk.walker import PushParams, SimOptions, Walker, WalkResult, simulate

__all__ = [
    "Biped", "BipedParams", "ConfigError", "Controller", "Gait", "GaitError", "GaitParams", "ParameterError",
    "PushParams", "SimOptions", "SingularMatrixError", "SurfaceGains", "Walker", "WalkResult", "WorkbenchError",
    "__version__", "hurwitz_along_reference", "hurwitz_margin", "hurwitz_of_walk", "simulate", "tune",
]
