"""The walk engines' one protocol: ``WalkEngine``, the base class of the compiled and the CVODES engine.

Shaped like ``scipy.integrate.solve_ivp``'s ``METHODS`` and its ``OdeSolver`` subclasses (and rockit's
``SamplingMethod``): ``workbench.walk.walker.ENGINES`` maps each ``SimOptions.method`` to its class; every engine is
built from a plant and a controller, carries its ``name`` and its default tolerance ``default_rtol``, and walks with
the same ``walk(gains, steps, x0, push, options, driver, progress=...)``. ``WalkEngine.walk`` checks the inputs, once
for every engine (steps, the gains' type, the start state's shape and finiteness, the options' and the push's types,
the step-time limits against the gait's step time, and M of eq 31 along the gait once per gain set), and hands them,
checked, to the subclass's ``_integrate``: an engine implements only its integration.
"""

from __future__ import annotations

import weakref
from typing import ClassVar

import numpy as np

from workbench.core.errors import ParameterError, WorkbenchError
from workbench.core.layout import STATE
from workbench.core.validate import validate_steps
from workbench.model.biped import Biped
from workbench.model.control import Controller, SurfaceGains
from workbench.walk.options import (
    ENGINE_NAMES,
    Disturbance,
    DriverOptions,
    PushParams,
    SimOptions,
    as_disturbance,
    check_walk_inputs,
)
from workbench.walk.results import WalkResult

__all__ = ["WalkEngine", "EngineUnavailable"]

#: Most alpha0 vectors whose M check is remembered per controller (a sweep may try millions).
_MAX_CHECKED = 65536
#: Controller -> the alpha0 vectors whose M passed ``Controller.check_gains``: shared by the engines of one
#: controller, so a walker's two engines (and ``Walker.check_gains``) check a gain set once between them.
_CHECKED: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


class EngineUnavailable(WorkbenchError, RuntimeError):
    """A walk engine cannot be built here (the compiled one: no C compiler, or its build failed)."""


class WalkEngine:
    """The base of the walk engines: the inputs checked once, the integration left to the subclass.

    Parameters
    ----------
    plant : Biped
        The simulated robot.
    controller : Controller
        The sliding-mode law (on its own model of the robot) and its reference gait.

    Attributes
    ----------
    name : str
        The engine's ``SimOptions.method`` (a class attribute).
    default_rtol : float
        Its tolerance when ``SimOptions.rtol`` / ``atol`` is None (a class attribute; rtol = atol).
    driver_options : type or None
        The class of its own integrator knobs (``DriverOptions`` for the compiled engine), or None: it takes none.
    plant, controller : Biped, Controller
        As given.
    gait : Gait
        The controller's reference gait.
    step_time : float
        The gait's step time T (s).
    x_reference : numpy.ndarray
        (10,) the reference's state at t = 0, the default start.
    """

    name: ClassVar[str] = ""
    default_rtol: ClassVar[float] = float("nan")
    driver_options: ClassVar[type | None] = None

    def __init_subclass__(cls, **kwargs) -> None:
        super().__init_subclass__(**kwargs)
        if cls.name not in ENGINE_NAMES:
            raise TypeError(f"{cls.__name__}.name={cls.name!r} is not one of options.ENGINE_NAMES {ENGINE_NAMES}")

    def __init__(self, plant: Biped, controller: Controller):
        self.plant, self.controller = plant, controller
        self.gait = controller.gait
        self.step_time = float(self.gait.step_time)
        q_d, dq_d, _ = self.gait.reference(0.0)
        self.x_reference = np.concatenate([np.array(q_d, dtype=float).ravel(), np.array(dq_d, dtype=float).ravel()])

    def tolerances(self, options: SimOptions) -> tuple[float, float]:
        """The walk's (rtol, atol): ``options``' own, or this engine's ``default_rtol`` where they are None.

        Parameters
        ----------
        options : SimOptions
            The walk's options.

        Returns
        -------
        tuple of float
            (rtol, atol).
        """
        return tuple(self.default_rtol if v is None else v for v in (options.rtol, options.atol))

    def check_gains(self, gains: SurfaceGains) -> None:
        """Check M of eq 31 along the gait (``Controller.check_gains``), once per alpha0 (only alpha0 enters M).

        Parameters
        ----------
        gains : SurfaceGains
            The gains.

        Raises
        ------
        SingularMatrixError
            M is singular or ill-conditioned along the gait.
        """
        checked = _CHECKED.setdefault(self.controller, set())
        key = tuple(gains.alpha0)
        if key not in checked:
            self.controller.check_gains(gains)
            if len(checked) >= _MAX_CHECKED:
                checked.clear()
            checked.add(key)

    def check_inputs(self, gains: SurfaceGains | None, steps: int, x0, push: PushParams | None,
                     options: SimOptions | None, driver=None, disturbance: Disturbance | None = None) -> tuple:
        """The inputs of ``walk``, checked and with their defaults filled in.

        Parameters
        ----------
        gains, steps, x0, push, options, driver, disturbance
            As for ``walk``.

        Returns
        -------
        tuple
            (gains, steps, x0 as a fresh (10,) float array, the ``Disturbance`` of ``push`` and ``disturbance``
            together, options, driver).

        Raises
        ------
        ParameterError
            A wrong type, ``steps`` out of range, ``x0`` not 10 finite numbers, a ``driver`` this engine does not
            take, or step-time limits that no touchdown can meet (``options.check_walk_inputs``).
        SingularMatrixError
            M of eq 31 is singular along the gait for these gains.
        """
        steps = validate_steps(steps)
        gains = SurfaceGains.paper() if gains is None else gains
        if not isinstance(gains, SurfaceGains):
            raise ParameterError(f"`gains` must be a SurfaceGains, got a {type(gains).__name__} "
                                 f"(SurfaceGains.from_vector(v) packs a vector)")
        options = SimOptions(method=self.name) if options is None else options
        check_walk_inputs(options, self.step_time, push)
        disturbance = as_disturbance(push, disturbance)
        if driver is not None and (self.driver_options is None or not isinstance(driver, self.driver_options)):
            takes = f"a {self.driver_options.__name__} or None" if self.driver_options else "None (it has no knobs)"
            raise ParameterError(f"`driver` of the {self.name} engine must be {takes}, got a {type(driver).__name__}")
        x = self.x_reference.copy() if x0 is None else np.array(x0, dtype=float).ravel()
        if x.shape != (STATE.size,) or not np.all(np.isfinite(x)):
            raise ParameterError(f"`x0` must be {STATE.size} finite numbers [q (5), dq (5)], got shape {x.shape}")
        self.check_gains(gains)
        return gains, steps, x, disturbance, options, driver

    def walk(self, gains: SurfaceGains | None = None, steps: int = 120, x0=None, push: PushParams | None = None,
             options: SimOptions | None = None, driver: DriverOptions | None = None, *,
             disturbance: Disturbance | None = None, progress=None) -> WalkResult:
        """Walk ``steps`` steps from ``x0`` and return the ``WalkResult`` (a fall is a result, never an exception).

        Parameters
        ----------
        gains : SurfaceGains, optional
            The controller's gains (default: the paper's); runtime inputs, no rebuild.
        steps : int
            Steps to walk (1 to ``validate.MAX_STEPS``).
        x0 : array_like, optional
            Start state [q, dq] (10); default: the reference at t = 0.
        push : PushParams, optional
            A torso couple during one step.
        options : SimOptions, optional
            The walk's options (tolerances, sampling, failure thresholds, ``pinned``); ``method`` is not read: the
            engine is this one.
        driver : DriverOptions, optional
            The compiled engine's integrator knobs (``driver_options``); an engine without knobs takes only None.
        disturbance : Disturbance, optional
            Torso couples in any steps (with ``push``: both, at most one per step) and the ground (``Ground``).
        progress : callable, optional
            A ``workbench.core.progress`` callback (the CVODES engine calls it after each touchdown, the compiled
            one once, at the end).

        Returns
        -------
        WalkResult
            The walk up to its end, with its ``status``, ``detail`` and ``message`` (``workbench.core.verdict``).
        """
        return self._integrate(*self.check_inputs(gains, steps, x0, push, options, driver, disturbance),
                               progress=progress)

    def _integrate(self, gains: SurfaceGains, steps: int, x0: np.ndarray, disturbance: Disturbance,
                   options: SimOptions, driver, *, progress=None) -> WalkResult:
        """The engine's walk on checked inputs (``check_inputs``' tuple: the push is in ``disturbance``)."""
        raise NotImplementedError
