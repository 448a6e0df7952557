"""The options of one walk: the push (a torso couple) and the integration and failure settings."""

from __future__ import annotations

import math
from dataclasses import dataclass

from .errors import ParameterError

__all__ = ["PushParams", "SimOptions", "METHODS"]


@dataclass(frozen=True)
class PushParams:
    """A pure couple on the torso (+ pitches it forward) during one step (the paper's section 6.1)."""

    torque: float = 700.0  # N m
    duration: float = 0.02  # s
    step: int = 4  # 1-based step index
    start: float = 0.10  # s after the start of that step

    @classmethod
    def paper(cls) -> PushParams:
        return cls()

    def __post_init__(self) -> None:
        if not math.isfinite(self.torque):
            raise ParameterError(f"`push.torque`={self.torque!r} N m must be finite")
        if not (math.isfinite(self.duration) and self.duration > 0):
            raise ParameterError(f"`push.duration`={self.duration!r} s must be > 0")
        if not (isinstance(self.step, int) and self.step >= 1):
            raise ParameterError(f"`push.step`={self.step!r} must be an integer >= 1 (steps are counted from 1)")
        if not (math.isfinite(self.start) and self.start >= 0):
            raise ParameterError(f"`push.start`={self.start!r} s must be >= 0")


#: Integration paths and their default tolerances (rtol = atol).
METHODS = {"compiled": 3e-7, "cvodes": 1e-10}


@dataclass(frozen=True)
class SimOptions:
    """Integration accuracy, sampling and the failure criteria of a walk."""

    method: str = "compiled"  # "compiled" (C, fastwalk) or "cvodes" (CasADi's CVODES from Python)
    rtol: float | None = None  # None: the method's default (compiled 3e-7, cvodes 1e-10)
    atol: float | None = None
    chunk: float = 0.05  # s, longest integration interval between checks
    samples_per_chunk: int = 50  # output samples per chunk (1 ms at the default chunk)
    impact_window: float = 0.005  # s after each touchdown sampled 10x finer (GRF peaks)
    min_hip_height: float = 0.5  # m
    max_torso_angle: float = 1.0  # rad, |q0|
    min_step_time: float = 0.1  # s
    max_step_time_factor: float = 2.0  # times the gait's step time
    pinned: bool = False  # continue when the foot would lift off, as if pinned

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ParameterError(f"`method`={self.method!r} must be one of {list(METHODS)}")
        for name in ("rtol", "atol"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v > 0):
                raise ParameterError(f"`{name}`={v!r} must be > 0 (or None for the method's default)")
        for name in ("chunk", "impact_window", "min_hip_height", "max_torso_angle",
                     "max_step_time_factor"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ParameterError(f"`{name}`={v!r} must be > 0")
        if self.samples_per_chunk < 2:
            raise ParameterError(f"`samples_per_chunk`={self.samples_per_chunk} must be >= 2")
