"""Biped sliding-mode workbench: robust control of a five-link underactuated planar biped (CasADi).

The public names below are imported on first use (PEP 562), so ``import workbench`` and the command line start
without loading CasADi: ``workbench --help`` answers at once, and a Ctrl-C during start-up is the command line's
own one line (exit 130), not a traceback from deep inside an import.
"""

import importlib

from workbench._version import __version__

#: Each public name and the module that defines it.
_EXPORTS = {
    "ConfigError": "workbench.core.errors", "GaitError": "workbench.core.errors",
    "ParameterError": "workbench.core.errors", "SingularMatrixError": "workbench.core.errors",
    "WorkbenchError": "workbench.core.errors", "Biped": "workbench.model.biped",
    "Controller": "workbench.model.control", "SurfaceGains": "workbench.model.control",
    "Gait": "workbench.model.gait", "BipedParams": "workbench.model.params", "GaitParams": "workbench.model.params",
    "hurwitz_along_reference": "workbench.stability.frozen", "hurwitz_margin": "workbench.stability.frozen",
    "hurwitz_of_walk": "workbench.stability.frozen", "tune": "workbench.tune.frozen",
    "PushParams": "workbench.walk.options", "SimOptions": "workbench.walk.options", "Walker": "workbench.walk.walker",
    "WalkResult": "workbench.walk.results", "simulate": "workbench.walk.walker",
}

__all__ = [
    "Biped", "BipedParams", "ConfigError", "Controller", "Gait", "GaitError", "GaitParams", "ParameterError",
    "PushParams", "SimOptions", "SingularMatrixError", "SurfaceGains", "Walker", "WalkResult", "WorkbenchError",
    "__version__", "hurwitz_along_reference", "hurwitz_margin", "hurwitz_of_walk", "simulate", "tune",
]


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'workbench' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # once: the next lookup is an ordinary attribute
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
