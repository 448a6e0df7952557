"""The options of one walk: the push (a torso couple) and the integration and failure settings.

The module stays whole: every option a walk takes (its disturbances, SimOptions, the driver's knobs) is in one place,
checked by the same validators, so both engines and the walk's record read one definition.
"""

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

__all__ = ["PUSH_TORQUE_MIN", "RISE_MAX", "CONTROL_PERIOD_MIN", "CONTROL_PERIOD_MAX", "PushParams", "Ground",
           "Disturbance", "SimOptions", "DriverOptions",
           "ENGINE_NAMES", "check_walk_inputs", "disturbance_table", "normal_rises"]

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


#: Largest |rise| of one foothold over the last (m): a third of the leg (0.81 m); a rise beyond it is no walk.
RISE_MAX = 0.25


@dataclass(frozen=True)
class Ground:
    """The ground the walk meets: the height of each foothold above the one before (flat by default).

    The walk is blind to it: the reference gait and the law are unchanged, only the touchdown guard meets the ground.
    ``rise[k - 1]`` is how far the foothold step k lands on lies above the foot it started from (its stance foot);
    steps beyond the tuple land on flat ground (rise 0). While the swing foot is behind its stance foot the ground
    under it is the level of the foothold it left; ahead of it, the level of the foothold it is heading for
    (docs/verdicts.md, "Rough ground"): a foot that passes the stance foot below a step up has tripped on the riser.

    Parameters
    ----------
    rise : sequence of float
        Per-step rises (m, each within +-``RISE_MAX``; negative is a step down).

    Raises
    ------
    ParameterError
        A rise not finite or beyond ``RISE_MAX``, or more rises than ``MAX_STEPS``.

    Examples
    --------
    >>> Ground.step(at=3, rise=-0.02).rise
    (0.0, 0.0, -0.02)
    >>> Ground.random(sigma=0.01, steps=4, seed=1).rise == Ground.random(sigma=0.01, steps=4, seed=1).rise
    True
    """

    rise: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        rise = self.rise
        if isinstance(rise, (str, bytes)) or not hasattr(rise, "__len__"):
            from workbench.core.errors import ParameterError

            raise ParameterError(f"`ground.rise` must be a sequence of heights (m), got a {type(rise).__name__}")
        if len(rise) > MAX_STEPS:
            from workbench.core.errors import ParameterError

            raise ParameterError(f"`ground.rise` has {len(rise)} entries, above MAX_STEPS = {MAX_STEPS}")
        object.__setattr__(self, "rise", tuple(
            check_real(f"ground.rise[{i}]", v, -RISE_MAX, RISE_MAX, unit="m", limit="RISE_MAX")
            for i, v in enumerate(rise)))

    @classmethod
    def flat(cls) -> Ground:
        """Level ground (the paper's).

        Returns
        -------
        Ground
            ``Ground()``.
        """
        return cls()

    @classmethod
    def step(cls, at: int, rise: float) -> Ground:
        """One step up (``rise`` > 0) or down (< 0), landed on by step ``at``; flat before and after.

        Parameters
        ----------
        at : int
            The step (1-based) that lands on the new level.
        rise : float
            Its height (m).

        Returns
        -------
        Ground
            The profile.
        """
        at = check_int("at", at, 1, MAX_STEPS, limit="steps are counted from 1; MAX_STEPS")
        return cls((0.0,) * (at - 1) + (float(rise),))

    @classmethod
    def stairs(cls, rise: float, steps: int, first: int = 1) -> Ground:
        """A staircase: ``steps`` consecutive steps of ``rise`` each, from step ``first`` on.

        Parameters
        ----------
        rise : float
            The rise of each stair (m).
        steps : int
            How many stairs.
        first : int
            The step (1-based) that lands on the first stair.

        Returns
        -------
        Ground
            The profile.
        """
        steps = check_int("steps", steps, 1, MAX_STEPS, limit="MAX_STEPS")
        first = check_int("first", first, 1, MAX_STEPS, limit="steps are counted from 1; MAX_STEPS")
        return cls((0.0,) * (first - 1) + (float(rise),) * steps)

    @classmethod
    def random(cls, sigma: float, steps: int, seed: int, first: int = 1) -> Ground:
        """Stochastically rough ground: each foothold's rise over the last drawn from N(0, sigma^2).

        Independent rises per step, as in the step-to-step terrain of Byl and Tedrake (2009) and Saglam and Byl
        (2013); the heights themselves are then a random walk. Draws beyond +-``RISE_MAX`` are redrawn (at the
        sigmas of interest, a few millimetres to centimetres, that never happens).

        Parameters
        ----------
        sigma : float
            The standard deviation of a rise (m, >= 0).
        steps : int
            Rises to draw (one per step).
        seed : int
            The seed of ``numpy.random.default_rng``: the same seed gives the same ground.
        first : int
            The first step landing on rough ground (earlier ones are flat).

        Returns
        -------
        Ground
            The profile.
        """
        import numpy as np

        sigma = check_real("sigma", sigma, 0, RISE_MAX, unit="m", limit="RISE_MAX")
        steps = check_int("steps", steps, 1, MAX_STEPS, limit="MAX_STEPS")
        first = check_int("first", first, 1, MAX_STEPS, limit="steps are counted from 1; MAX_STEPS")
        rng = np.random.default_rng(check_int("seed", seed, 0))
        rise = normal_rises(rng, sigma, steps)
        return cls((0.0,) * (first - 1) + tuple(float(v) for v in rise))

    def at(self, step: int) -> float:
        """The rise a step lands on.

        Parameters
        ----------
        step : int
            The step (1-based).

        Returns
        -------
        float
            Its rise (m; 0 beyond the profile).
        """
        return self.rise[step - 1] if 1 <= step <= len(self.rise) else 0.0

    @property
    def is_flat(self) -> bool:
        """Every rise is zero."""
        return not any(self.rise)


def normal_rises(rng, sigma: float, shape):
    """Rises ~ N(0, sigma^2), a draw beyond +-``RISE_MAX`` drawn again (``Ground.random`` and the Monte Carlo's).

    Parameters
    ----------
    rng : numpy.random.Generator
        The stream.
    sigma : float
        The standard deviation (m).
    shape : int or tuple of int
        The draws' shape.

    Returns
    -------
    numpy.ndarray
        The rises (m), each within +-``RISE_MAX``.
    """
    import numpy as np

    rise = rng.normal(0.0, sigma, shape)
    bad = np.abs(rise) > RISE_MAX
    while bad.any():
        rise[bad] = rng.normal(0.0, sigma, int(bad.sum()))
        bad = np.abs(rise) > RISE_MAX
    return rise


@dataclass(frozen=True)
class Disturbance:
    """What a walk meets besides its own dynamics: torso couples in any number of steps, and the ground.

    ``PushParams`` is one couple in one step; a ``Disturbance`` holds several (at most one per step) and a
    ``Ground``. Both engines read it as one table, a row per step (``disturbance_table``).

    Parameters
    ----------
    pushes : sequence of PushParams
        The couples, at most one per step.
    ground : Ground
        The ground (default flat).

    Raises
    ------
    ParameterError
        A push that is not a ``PushParams``, two in one step, or ``ground`` not a ``Ground``.

    Examples
    --------
    >>> d = Disturbance((PushParams(torque=50.0, step=2), PushParams(torque=-30.0, step=5)), Ground.step(3, 0.01))
    >>> disturbance_table(d, 5)[:, 0].tolist()
    [0.0, 50.0, 0.0, 0.0, -30.0]
    """

    pushes: tuple = ()
    ground: Ground = Ground()

    def __post_init__(self) -> None:
        from workbench.core.errors import ParameterError

        pushes = self.pushes
        if isinstance(pushes, PushParams):
            pushes = (pushes,)
        if isinstance(pushes, (str, bytes, dict)) or not hasattr(pushes, "__len__"):
            raise ParameterError(f"`pushes` must be a sequence of PushParams, got a {type(pushes).__name__}")
        pushes = tuple(sorted(pushes, key=lambda p: getattr(p, "step", 0)))
        seen = set()
        for i, p in enumerate(pushes):
            if not isinstance(p, PushParams):
                raise ParameterError(f"`pushes[{i}]` must be a PushParams, got a {type(p).__name__}")
            if p.step in seen:
                raise ParameterError(f"two pushes in step {p.step}: a walk takes at most one couple per step")
            seen.add(p.step)
        if not isinstance(self.ground, Ground):
            raise ParameterError(f"`ground` must be a Ground, got a {type(self.ground).__name__}")
        object.__setattr__(self, "pushes", pushes)

    def push_in(self, step: int) -> PushParams | None:
        """The couple of one step.

        Parameters
        ----------
        step : int
            The step (1-based).

        Returns
        -------
        PushParams or None
            Its push, or None.
        """
        for p in self.pushes:
            if p.step == step:
                return p
        return None

    @property
    def is_none(self) -> bool:
        """No push and flat ground: the undisturbed walk."""
        return not self.pushes and self.ground.is_flat


def as_disturbance(push=None, disturbance: Disturbance | None = None) -> Disturbance:
    """One ``Disturbance`` of a walk's ``push`` (a PushParams, or None) and ``disturbance`` (or None).

    Parameters
    ----------
    push : PushParams or None
        A single couple.
    disturbance : Disturbance or None
        Couples and ground.

    Returns
    -------
    Disturbance
        Both together (``push`` added to the disturbance's couples).

    Raises
    ------
    ParameterError
        A wrong type, or ``push`` in a step that ``disturbance`` already pushes.
    """
    from workbench.core.errors import ParameterError

    if push is not None and not isinstance(push, PushParams):
        raise ParameterError(f"`push` must be a workbench.walk.options.PushParams or None, got a {type(push).__name__}")
    if disturbance is None:
        return Disturbance((push,) if push is not None else ())
    if not isinstance(disturbance, Disturbance):
        raise ParameterError(f"`disturbance` must be a Disturbance or None, got a {type(disturbance).__name__}")
    if push is None:
        return disturbance
    return Disturbance((push, *disturbance.pushes), disturbance.ground)


def disturbance_table(disturbance: Disturbance, steps: int):
    """The per-step table both engines read (``layout.DISTURBANCE``: torque, start, duration, rise), a row per step.

    Parameters
    ----------
    disturbance : Disturbance
        The walk's couples and ground.
    steps : int
        Rows (the walk's steps); couples and rises beyond them are never reached.

    Returns
    -------
    numpy.ndarray
        (steps, 4), C-contiguous; a step without a couple has torque 0 (start and duration 0 too).
    """
    import numpy as np

    from workbench.core.layout import DISTURBANCE

    table = np.zeros((steps, DISTURBANCE.size))
    for p in disturbance.pushes:
        if p.step <= steps:
            table[p.step - 1, DISTURBANCE.index("torque")] = p.torque
            table[p.step - 1, DISTURBANCE.index("start")] = p.start
            table[p.step - 1, DISTURBANCE.index("duration")] = p.duration
    rise = disturbance.ground.rise[:steps]
    table[:len(rise), DISTURBANCE.index("rise")] = rise
    return table


#: Shortest sampled controller's period (s): 1 MHz, beyond any rate a boundary layer of the workbench's gains needs
#: (each period is an integration interval of its own).
CONTROL_PERIOD_MIN = 1e-6
#: Longest sampled controller's period (s): a tenth of a second, a few samples per step.
CONTROL_PERIOD_MAX = 0.1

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
    control_period : float or None
        None (the default): the law is evaluated continuously inside the integrator, the paper's idealisation. A
        period h (s, in [``CONTROL_PERIOD_MIN``, ``CONTROL_PERIOD_MAX``]): a sampled-data controller, the law
        evaluated every h seconds on the sampled state and the reference's clock and its torques held constant
        (a zero-order hold) until the next sample, as the exported C code would run on a robot at the rate 1/h.
        Touchdown is located exactly as without it; at each touchdown the reference's clock resets and the hold
        restarts with a sample of the post-impact state (``workbench.walk.cvodes``). Only the CVODES engine
        samples the law (the compiled one refuses the option).
    control_delay : bool
        With ``control_period``: a one-sample delay, each sample's torques applied from the next sample on (a
        controller that computes during one period and writes its command at the next tick). The walk's first
        period applies the start state's command; at a touchdown the motors keep the torques they apply (relabelled
        to the new legs) for the first period and the pending command of the old labelling is dropped.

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
    control_period: float | None = None  # s; None: the continuous law, h: sampled every h s, held between samples
    control_delay: bool = False  # with control_period: each sample's torques applied one period later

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
        _set(self, "control_period", check_real(
            "control_period", self.control_period, CONTROL_PERIOD_MIN, CONTROL_PERIOD_MAX, optional=True, unit="s",
            limit="CONTROL_PERIOD_MIN, CONTROL_PERIOD_MAX; None: the continuous law"))
        _set(self, "control_delay", check_bool("control_delay", self.control_delay))
        if self.control_delay and self.control_period is None:
            from workbench.core.errors import ParameterError

            raise ParameterError("`control_delay`=True delays a sampled controller's torques by one period: it needs "
                                 "a `control_period`, got None (the continuous law)")

    @property
    def control_rate(self) -> float | None:
        """The sampled controller's rate 1 / ``control_period`` (Hz), or None for the continuous law."""
        return None if self.control_period is None else 1.0 / self.control_period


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

