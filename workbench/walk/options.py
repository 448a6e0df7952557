"""The options of one walk: the push (a torso couple) and the integration and failure settings."""

from __future__ import annotations

import math
from dataclasses import dataclass

from workbench.core.validate import (
    CHUNK_MAX,
    CHUNK_MIN,
    IMPACT_WINDOW_MIN,
    MAX_STEP_TIME_FACTOR,
    MAX_STEPS,
    SAMPLES_PER_CHUNK_MAX,
    SAMPLES_PER_CHUNK_MIN,
    TOL_MAX,
    TOL_MIN,
    TORQUE_MAX,
    check_bool,
    check_choice,
    check_int,
    check_real,
)

__all__ = ["PUSH_TORQUE_MIN", "PushParams", "SimOptions", "DriverOptions", "ENGINE_NAMES", "check_walk_inputs"]

#: Smallest |couple| (N m) that counts as a push. Below it the push never acted: for 0.02 s it changes the torso's
#: angular momentum by under 2e-8 N m s, below what either engine's tolerances resolve, so a walk "pushed" with it is
#: reported ``push_applied = False`` and never "recovered" (a zero push is no push).
PUSH_TORQUE_MIN = 1e-6


@dataclass(frozen=True)
class PushParams:
    """A pure couple on the torso (+ pitches it forward) during one step (the paper's section 6.1).

    The controller does not see it; ``SurfaceGains.F0`` is its bound. Frozen and checked at construction
    (``ParameterError``).

    Parameters
    ----------
    torque : float
        The couple (N m), |.| <= ``TORQUE_MAX``; the paper's 700.
    duration : float
        How long it acts (s, > 0): 0.02.
    step : int
        The step it acts in (1-based): 4.
    start : float
        When it starts, after the start of that step (s, >= 0): 0.10.

    Examples
    --------
    >>> from dataclasses import replace
    >>> replace(PushParams.paper(), torque=300.0)
    PushParams(torque=300.0, duration=0.02, step=4, start=0.1)
    """

    torque: float = 700.0  # N m
    duration: float = 0.02  # s
    step: int = 4  # 1-based step index
    start: float = 0.10  # s after the start of that step

    @classmethod
    def paper(cls) -> PushParams:
        """The paper's push: 700 N m for 0.02 s from 0.10 s into step 4.

        Returns
        -------
        PushParams
            ``PushParams()``: the defaults are the paper's.
        """
        return cls()

    @property
    def acts(self) -> bool:
        """Whether the couple is large enough to count as a push: ``abs(torque) >= PUSH_TORQUE_MIN``."""
        return abs(self.torque) >= PUSH_TORQUE_MIN

    def __post_init__(self) -> None:
        _set = object.__setattr__
        _set(self, "torque", check_real("push.torque", self.torque, -TORQUE_MAX, TORQUE_MAX, unit="N m",
                                        limit="TORQUE_MAX"))
        _set(self, "duration", check_real("push.duration", self.duration, 0, lo_open=True, unit="s"))
        _set(self, "step", check_int("push.step", self.step, 1, MAX_STEPS, limit="steps are counted from 1; MAX_STEPS"))
        _set(self, "start", check_real("push.start", self.start, 0, unit="s"))


#: The walk engines' names, ``SimOptions.method``'s choices: the keys of ``workbench.walk.walker.ENGINES`` (each
#: engine class carries its name and its default tolerance, ``WalkEngine.default_rtol``).
ENGINE_NAMES = ("compiled", "cvodes")


@dataclass(frozen=True)
class SimOptions:
    """Integration accuracy, sampling and the failure criteria of a walk.

    Frozen and checked at construction (``ParameterError``); the limits are the constants of
    ``workbench.core.validate``. What each failure status means is in ``workbench.core.verdict``.

    Parameters
    ----------
    method : {"compiled", "cvodes"}
        ``"compiled"``: the whole hybrid loop generated as C with a Rosenbrock driver
        (``workbench.walk.compiled.fastwalk``);
        ``"cvodes"``: CasADi's CVODES driven from Python. The same results within the tolerances.
    rtol, atol : float or None
        Integration tolerances in [``TOL_MIN``, ``TOL_MAX``]; None: the engine's default (its ``default_rtol``:
        3e-7 compiled, 1e-10 cvodes).
    chunk : float
        Longest integration interval between checks (s), in [``CHUNK_MIN``, ``CHUNK_MAX``]: 0.05.
    samples_per_chunk : int
        Output samples per chunk: 50 (1 ms at the default chunk).
    impact_window : float
        The span after each touchdown sampled 10x finer, for the ground force's peaks (s), <= ``chunk``: 0.005.
    min_hip_height : float
        The walk has ``fell`` when the hip drops below this (m): 0.5.
    max_torso_angle : float
        The walk has ``fell`` when |q0| exceeds this (rad, < pi): 1.0.
    min_step_time : float
        A touchdown earlier than this into the step is ``early_touchdown`` (s): 0.1.
    max_step_time_factor : float
        No touchdown within this many times the gait's step time is ``no_touchdown``: 2
        (<= ``MAX_STEP_TIME_FACTOR``).
    pinned : bool
        Continue when the stance foot would lift off (vertical force or touchdown impulse below zero), as if it were
        pinned; the walk records the lift-off samples instead of stopping.

    Examples
    --------
    >>> SimOptions(method="cvodes").rtol is None       # the engine's default, CvodesWalk.default_rtol
    True
    >>> SimOptions(impact_window=0.1)
    Traceback (most recent call last):
    ...
    workbench.core.errors.ParameterError: `impact_window`=0.1 s must be a finite number in [1e-06, 0.05] ...
    """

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
        _set = object.__setattr__
        check_choice("method", self.method, ENGINE_NAMES)
        for name in ("rtol", "atol"):
            _set(self, name, check_real(name, getattr(self, name), TOL_MIN, TOL_MAX, optional=True,
                                        limit="TOL_MIN, TOL_MAX; None: the method's default"))
        _set(self, "chunk", check_real("chunk", self.chunk, CHUNK_MIN, CHUNK_MAX, unit="s",
                                       limit="CHUNK_MIN, CHUNK_MAX"))
        _set(self, "samples_per_chunk", check_int("samples_per_chunk", self.samples_per_chunk, SAMPLES_PER_CHUNK_MIN,
                                                  SAMPLES_PER_CHUNK_MAX, limit="SAMPLES_PER_CHUNK_MAX"))
        # the window after a touchdown is sampled at impact_window / samples_per_chunk: finer than a chunk's grid only
        # if it is no longer than a chunk
        _set(self, "impact_window", check_real("impact_window", self.impact_window, IMPACT_WINDOW_MIN, self.chunk,
                                               unit="s", limit="IMPACT_WINDOW_MIN, `chunk`"))
        _set(self, "min_hip_height", check_real("min_hip_height", self.min_hip_height, 0, lo_open=True, unit="m"))
        _set(self, "max_torso_angle", check_real("max_torso_angle", self.max_torso_angle, 0, math.pi, lo_open=True,
                                                 unit="rad"))
        _set(self, "min_step_time", check_real("min_step_time", self.min_step_time, 0, unit="s"))
        _set(self, "max_step_time_factor", check_real(
            "max_step_time_factor", self.max_step_time_factor, 0, MAX_STEP_TIME_FACTOR, lo_open=True,
            limit="MAX_STEP_TIME_FACTOR: every step's sample buffer is sized for the longest step"))
        _set(self, "pinned", check_bool("pinned", self.pinned))


@dataclass(frozen=True)
class DriverOptions:
    """Knobs of the compiled engine's Rosenbrock integrator (``workbench.walk.compiled.fastwalk``) that the CVODES
    engine does not have; the defaults are the measured choices.

    Attributes
    ----------
    h_init : float
        First step size after each impact (s).
    h_max, h_min : float
        Largest step (s); a step size below ``h_min`` ends the walk as ``diverged`` (detail ``underflow``).
    event_tol : float
        Touchdown and stop crossings are located to this time (s).
    max_steps : int
        More integration steps than this in one walking step is ``diverged`` (detail ``max_steps``).
    velocity_tol : float
        Scale of the velocities' error weight relative to the angles' (1: the same; larger is faster, less accurate).
    samples : bool
        False records only per-step data and the verdict (no time series): the fastest way to classify a walk.
    trace : int
        Record up to this many integration attempts in ``WalkResult.engine["trace"]`` (t, t_step, h, err,
        accepted, step), for profiling the step-size selection.
    """

    h_init: float = 1e-5
    h_max: float = 0.05
    h_min: float = 1e-13
    event_tol: float = 1e-13
    max_steps: int = 1_000_000
    velocity_tol: float = 1.0
    samples: bool = True
    trace: int = 0

    def __post_init__(self) -> None:
        _set = object.__setattr__
        _set(self, "h_max", check_real("h_max", self.h_max, 0, lo_open=True, unit="s"))
        _set(self, "h_min", check_real("h_min", self.h_min, 0, self.h_max, lo_open=True, unit="s", limit="`h_max`"))
        _set(self, "h_init", check_real("h_init", self.h_init, self.h_min, self.h_max, unit="s",
                                        limit="`h_min`, `h_max`"))
        # a touchdown located coarser than EVENT_TOL_MAX would move the walk, not just its report
        _set(self, "event_tol", check_real("event_tol", self.event_tol, 0, EVENT_TOL_MAX, lo_open=True, unit="s",
                                           limit="EVENT_TOL_MAX"))
        _set(self, "velocity_tol", check_real("velocity_tol", self.velocity_tol, 0, VELOCITY_TOL_MAX, lo_open=True,
                                              limit="VELOCITY_TOL_MAX"))
        _set(self, "max_steps", check_int("max_steps", self.max_steps, 1, MAX_INTEGRATION_STEPS,
                                          limit="MAX_INTEGRATION_STEPS"))
        _set(self, "samples", check_bool("samples", self.samples))
        _set(self, "trace", check_int("trace", self.trace, 0, MAX_TRACE, limit="MAX_TRACE"))


#: Coarsest event location a walk accepts (s).
EVENT_TOL_MAX = 1e-6
#: Largest weight ratio of the velocities' error to the angles' (beyond it the velocities are not controlled).
VELOCITY_TOL_MAX = 1e3
#: Largest integration-step budget of one walking step (the driver counts in a C long).
MAX_INTEGRATION_STEPS = 10**12
#: Largest number of traced integration attempts.
MAX_TRACE = 10**8


def check_walk_inputs(options, step_time: float, push=None) -> None:
    """What both walk engines check before a walk: option types and the limits that need the gait's step time.

    Parameters
    ----------
    options : SimOptions
        The walk's options.
    step_time : float
        The reference gait's step time T (s).
    push : PushParams or None
        The walk's push.

    Raises
    ------
    ParameterError
        ``options`` or ``push`` of the wrong type, or ``min_step_time`` not below the longest step
        (``max_step_time_factor`` T): every touchdown would be early.
    """
    from workbench.core.errors import ParameterError

    if not isinstance(options, SimOptions):
        raise ParameterError(f"`options` must be a SimOptions, got a {type(options).__name__}")
    if push is not None and not isinstance(push, PushParams):
        raise ParameterError(f"`push` must be a workbench.walk.options.PushParams or None, got a {type(push).__name__}")
    longest = options.max_step_time_factor * step_time
    if not options.min_step_time < longest:
        raise ParameterError(f"`min_step_time`={options.min_step_time!r} s must be below the longest step, "
                             f"`max_step_time_factor` x T = {longest:.4g} s")

