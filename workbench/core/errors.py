"""Exception hierarchy: every error names the argument, the value received and the limit."""

__all__ = ["WorkbenchError", "ParameterError", "GaitError", "SingularMatrixError", "ConfigError"]


class WorkbenchError(Exception):
    """Base class of the workbench's own errors."""


class ParameterError(WorkbenchError, ValueError):
    """A parameter has a value outside its allowed range."""


class GaitError(ParameterError):
    """The reference gait cannot be followed by this biped (out of reach, below the ground, ...)."""


class SingularMatrixError(WorkbenchError, ValueError):
    """A matrix the method must invert is singular or nearly so (M of eq 31, D, J Dc^-1 J^T)."""


class ConfigError(WorkbenchError, ValueError):
    """A configuration file has unknown keys or values of the wrong type."""
