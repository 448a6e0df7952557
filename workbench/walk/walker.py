"""The hybrid walking simulation: single support under the sliding-mode law, rigid impact, relabelling, repeat.

Shaped like ``scipy.integrate.solve_ivp`` with events: a guard with a direction (the swing foot's height crossing
zero going down while the foot is ahead of the stance foot), a result with ``status``, ``message`` and ``success``,
per-step records, and failures returned as data with everything computed up to them. ``Walker`` holds a plant, a
controller and the engines of ``ENGINES``, chosen by ``SimOptions.method`` (``workbench.walk.engine.WalkEngine``
subclasses, like ``solve_ivp``'s ``OdeSolver`` subclasses):

- ``"compiled"`` (the default, ``workbench.walk.compiled.fastwalk``): the whole hybrid loop in C (Rodas5P Rosenbrock
  steps with the exact Jacobian, event location to 1e-13 s, impact in C), built once per plant and controller
  through the hash-keyed build cache. Without a working C compiler the walk falls back to ``"cvodes"`` with one
  warning.
- ``"cvodes"`` (``workbench.walk.cvodes``): CasADi's CVODES from Python, the tight reference (rtol 1e-10).

Both take the same inputs (checked once, in ``WalkEngine.walk``) and ``SimOptions``, return the same ``WalkResult``
and give the same verdict by the rules of ``workbench.core.verdict``; their touchdown times agree to a few 1e-6 s at
the compiled default rtol 3e-7 (tested over 200 gain sets).
"""

from __future__ import annotations

import time
import warnings
from dataclasses import asdict

import numpy as np

from workbench.core.errors import ParameterError
from workbench.model.biped import Biped
from workbench.model.control import Controller, ControllerOptions, SurfaceGains, check_measured_pair
from workbench.model.gait import Gait
from workbench.model.params import BipedParams, GaitParams, to_dict
from workbench.walk.compiled.fastwalk import FastWalk
from workbench.walk.cvodes import CvodesWalk
from workbench.walk.engine import EngineUnavailable, WalkEngine
from workbench.walk.options import ENGINE_NAMES, Disturbance, DriverOptions, PushParams, SimOptions
from workbench.walk.results import STATUSES, StepRecords, WalkResult

__all__ = ["CompiledWalkFallback", "ENGINES", "PushParams", "SimOptions", "DriverOptions", "WalkResult",
           "StepRecords", "Walker", "simulate", "STATUSES"]

#: The walk engines by ``SimOptions.method``, like ``scipy.integrate.solve_ivp``'s ``METHODS``: each a ``WalkEngine``
#: with its ``name`` and ``default_rtol``.
ENGINES: dict[str, type[WalkEngine]] = {"compiled": FastWalk, "cvodes": CvodesWalk}
if tuple(ENGINES) != ENGINE_NAMES or any(cls.name != name for name, cls in ENGINES.items()):
    raise ImportError(f"ENGINES {list(ENGINES)} disagree with options.ENGINE_NAMES {ENGINE_NAMES}")


class Walker:
    """A plant, a controller and their walk engines, built once and walked many times.

    The engine is chosen per walk by ``options.method``, like ``scipy.integrate.solve_ivp``'s ``method``:
    ``ENGINES[options.method]``, "compiled" (``workbench.walk.compiled.fastwalk.FastWalk``, built on first use;
    without a C compiler it falls back to CVODES with one ``CompiledWalkFallback`` warning) or "cvodes"
    (``workbench.walk.cvodes.CvodesWalk``). Both are ``workbench.walk.engine.WalkEngine`` subclasses: the same inputs,
    checked once, the same ``WalkResult`` and the same verdict rules (``workbench.core.verdict``).

    Parameters
    ----------
    plant : BipedParams, optional
        The simulated biped (default: Table I).
    gait : GaitParams, optional
        The reference gait (default: the paper's).
    model : BipedParams, optional
        The controller's estimate of the plant (default: the plant's parameters, an exact model).
    options : SimOptions, optional
        The default options of this walker's walks (each ``walk`` may pass its own).
    passive : bool
        Switch the controller off (zero torques, CVODES only), for checks on the bare plant.
    controller : ControllerOptions, optional
        The controller's variants (default ``ControllerOptions()``): ``robust_gain``, how k is sized from F0
        ("eq34", the paper's, or "coupled"), and ``torso_acceleration``, where eq 26 takes ddq0 from ("model", eq
        25's prediction, or "measured", the plant's own: both engines then solve plant and law together,
        ``control.measured_torso_pair``). With "measured" and a model that differs from the plant, the pair's pivot
        is checked along the gait first (``control.check_measured_pair``, a ``ParameterError`` where it is
        singular).

    Attributes
    ----------
    plant_params, model_params, gait_params : BipedParams, BipedParams, GaitParams
        The parameters, defaults filled in.
    options : SimOptions
        The default options of ``walk``.
    controller_options : ControllerOptions
        As given (default filled in).
    plant : Biped
        The simulated robot's model.
    gait : Gait
        The reference, built for the controller's model.
    controller : Controller
        The sliding-mode law on the controller's model.
    passive : bool
        As given.
    cvodes : CvodesWalk
        The CVODES engine (the compiled one is built on the first compiled walk, ``engine("compiled")``).
    closed_loop, guard : casadi.Function
        The CVODES engine's closed loop and touchdown guard (``CvodesWalk``).

    Examples
    --------
    >>> w = Walker(controller=ControllerOptions(robust_gain="coupled"))
    >>> w.initial_state().shape       # [q, dq] of the reference at t = 0
    (10,)
    """

    def __init__(self, plant: BipedParams | None = None, gait: GaitParams | None = None,
                 model: BipedParams | None = None, options: SimOptions | None = None, passive: bool = False,
                 controller: ControllerOptions | None = None):
        controller = ControllerOptions() if controller is None else controller
        if not isinstance(controller, ControllerOptions):
            raise ParameterError(f"`controller` must be a ControllerOptions, got a {type(controller).__name__} "
                                 f"(ControllerOptions(robust_gain=..., torso_acceleration=...))")
        self.plant_params = plant or BipedParams.paper()
        self.model_params = model or self.plant_params
        self.gait_params = gait or GaitParams.paper()
        self.options = options or SimOptions()
        self.controller_options = controller
        self.plant = Biped(self.plant_params)
        self.gait = Gait(self.gait_params, self.model_params)
        model_biped = self.plant if self.model_params == self.plant_params else Biped(self.model_params)
        self.controller = Controller(self.gait, model_biped, controller.robust_gain, controller.torso_acceleration)
        if controller.torso_acceleration == "measured" and model_biped is not self.plant:
            check_measured_pair(self.plant, model_biped, self.gait)
        self.passive = passive
        self.cvodes = CvodesWalk(self.plant, self.controller, passive=passive)
        self.closed_loop, self.guard = self.cvodes.closed_loop, self.cvodes.guard
        self._engines: dict[str, WalkEngine] = {"cvodes": self.cvodes}  # the others built on first use

    def initial_state(self) -> np.ndarray:
        """The reference's state at t = 0 (the default start of a walk).

        Returns
        -------
        numpy.ndarray
            (10,) [q (rad), dq (rad/s)].
        """
        q_d, dq_d, _ = self.gait.reference(0.0)
        return np.concatenate([np.array(q_d).ravel(), np.array(dq_d).ravel()])

    def walk(self, steps: int = 120, gains: SurfaceGains | None = None, push: PushParams | None = None,
             x0=None, progress=None, options: SimOptions | None = None,
             disturbance: Disturbance | None = None) -> WalkResult:
        """Walk ``steps`` steps from ``x0`` with ``options``; failures come back as the result's ``status``.

        Parameters
        ----------
        steps : int
            Steps to walk (1 to ``validate.MAX_STEPS``).
        gains : SurfaceGains, optional
            The controller's gains (default: the paper's).
        push : PushParams, optional
            A torso couple during one step.
        x0 : array_like, optional
            Start state [q, dq] (10); default: the reference at t = 0.
        progress : callable, optional
            A ``workbench.core.progress`` callback (one ``Progress`` argument; ``print`` works), called after each
            touchdown (the compiled engine: once, at the end).
        options : SimOptions, optional
            This walk's options (default: the walker's ``options``); ``options.method`` picks the engine.
        disturbance : Disturbance, optional
            Torso couples in any steps (with ``push``: both) and the ground (``workbench.walk.options.Ground``).

        Returns
        -------
        WalkResult
            Everything computed up to the end of the walk, with its ``status``, ``detail`` and ``message``: a walk
            that falls is a result, never an exception.
        """
        opt = options or self.options
        # the engine checks every input (a wrong `options` type included: then the walker's method picks it)
        engine = self.engine(opt.method if isinstance(opt, SimOptions) else None)
        started = time.perf_counter()
        result = engine.walk(gains, steps, x0, push, opt, disturbance=disturbance, progress=progress)
        result.wall_time_s = time.perf_counter() - started
        result.meta = {
            "plant": to_dict(self.plant_params), "model": to_dict(self.model_params),
            "gait": to_dict(self.gait_params), "gains": (SurfaceGains.paper() if gains is None else gains).to_dict(),
            "push": asdict(push) if push else None, "options": asdict(opt), "steps_requested": steps,
            **({"disturbance": {"pushes": [asdict(p) for p in disturbance.pushes],
                                "ground": list(disturbance.ground.rise)}} if disturbance is not None else {}),
            **({"ground": result.meta["ground"]} if "ground" in result.meta else {}),
            "method": result.meta.get("method"), "passive": self.passive,
            "robust_gain": self.controller.robust_gain,
            "torso_acceleration": self.controller.torso_acceleration, "detail": result.detail,
        }
        return result

    def engine(self, method: str | None = None) -> WalkEngine:
        """The engine of ``method`` (default: ``options.method``), ``ENGINES[method]`` built on first use and kept.

        Parameters
        ----------
        method : {"compiled", "cvodes"}, optional
            The engine's name.

        Returns
        -------
        WalkEngine
            The engine; the CVODES one, with one ``CompiledWalkFallback`` warning, where the compiled one cannot be
            built (no C compiler).

        Raises
        ------
        ParameterError
            An unknown ``method``, or a ``passive`` walker asked for the compiled engine (the bare plant runs only
            on CVODES).
        """
        method = self.options.method if method is None else method
        engine = self._engines.get(method)
        if engine is None:
            if method not in ENGINES:
                raise ParameterError(f"`method`={method!r} must be one of {list(ENGINES)}")
            if self.passive:
                raise ParameterError("`passive` walks run only with SimOptions(method='cvodes')")
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")  # the one warning is ours, below
                    engine = ENGINES[method](self.plant, self.controller)
            except EngineUnavailable as err:
                warnings.warn(f"compiled walk unavailable, using CVODES instead (slower, same results): {err}",
                              CompiledWalkFallback, stacklevel=3)
                engine = self.cvodes
            self._engines[method] = engine
        return engine

    def check_gains(self, gains: SurfaceGains) -> None:
        """M of eq 31 along the gait, checked once per gain set for all of this walker's engines
        (``WalkEngine.check_gains``; every walk checks it too).

        Parameters
        ----------
        gains : SurfaceGains
            The gains.

        Raises
        ------
        SingularMatrixError
            M is singular or ill-conditioned along the gait.
        """
        self.cvodes.check_gains(gains)

    def _fast_walk(self) -> FastWalk | None:
        """The compiled engine (built on first use), or None (with one warning) when it cannot be built."""
        engine = self.engine("compiled")
        return engine if isinstance(engine, FastWalk) else None


class CompiledWalkFallback(RuntimeWarning):
    """The compiled walk could not be built; the CVODES path runs instead."""


def simulate(steps: int = 120, gains: SurfaceGains | None = None, push: PushParams | None = None,
             plant: BipedParams | None = None, gait: GaitParams | None = None, model: BipedParams | None = None,
             options: SimOptions | None = None, x0=None, progress=None,
             controller: ControllerOptions | None = None) -> WalkResult:
    """Walk the biped ``steps`` steps under the sliding-mode law (see the module docstring for what is guaranteed).

    One ``Walker(plant, gait, model, options, controller=controller).walk(...)``; build a ``Walker`` to walk the
    same robot many times.

    Parameters
    ----------
    steps, gains, push, x0, progress
        As for ``Walker.walk``; with a ``push`` (the torso disturbance of section 6.1) give the controller a bound
        too, ``SurfaceGains(F0=...)``.
    plant, gait, model, options, controller
        As for ``Walker``: the simulated robot, the reference gait, the controller's estimate of the robot (default:
        exact), the walk's options (default: ``SimOptions()``, compiled) and the controller's variants (default:
        ``ControllerOptions()``, "eq34" and "model").

    Returns
    -------
    WalkResult
        Failures come back as its ``status`` with a message and the data up to them, never as exceptions.
    """
    walker = Walker(plant, gait, model, options, controller=controller)
    return walker.walk(steps, gains, push, x0, progress)
