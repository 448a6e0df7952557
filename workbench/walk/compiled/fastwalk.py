"""The compiled walk engine: the whole hybrid walk (plant, controller, guard, impact, relabelling) stepped in C.

``FastWalk(plant, controller)`` generates C for the closed loop, its exact Jacobian, the event quantities and the
impact map (``fastwalk_model.model_functions``), compiles them with the driver ``csrc/fastwalk_driver.c`` into one
shared library (``workbench.codegen.cache``: cached on disk, keyed by a hash of every source, the CasADi version, the
compiler and its flags) and runs any number of walks on it: gains, pushes, start states and step counts are runtime
inputs. The driver integrates with Rodas5P (an 8-stage Rosenbrock method of order 5, L-stable, with the exact
Jacobian: steps set by accuracy, not by the boundary layer's fast rate k/phi), never steps over a breakpoint (t = T,
the push's start and end, the kinks of sat(s/phi)) and locates touchdown and every stop condition to
``DriverOptions.event_tol`` (1e-13 s). ``FastWalk.walk`` (``WalkEngine.walk``) gives a ``WalkResult``;
``FastWalk.walk_many`` gives one ``WalkBatch`` row per walk of a batch, on ``workers`` threads (the driver is
re-entrant and runs without the GIL), with the same verdicts and touchdown times as ``walk``, bit for bit. Without a C
compiler ``FastWalk`` raises ``FastWalkUnavailable`` and ``Walker`` falls back to CVODES.

How a walk ends (the guard, scuffs, the push's window, the stop conditions and their order, every status and detail)
is written once, in docs/verdicts.md, and coded in ``workbench.core.verdict``; the driver's buffers are laid out in
``workbench.core.layout``.

The module stays whole: the engine, its batch route and their shared packing of the driver's inputs are one
contract with the C driver (a split would put one ctypes call's buffers in two places).
"""

from __future__ import annotations

import ctypes
import itertools
import math
import os
import threading
import time
from dataclasses import asdict

import casadi as ca
import numpy as np

from workbench.codegen.cache import default_cache_dir
from workbench.codegen.csource import find_compiler
from workbench.core import layout as L
from workbench.core.errors import ParameterError, WorkbenchError
from workbench.core.progress import notify
from workbench.core.validate import MAX_STEPS, check_int, validate_allocation, validate_steps
from workbench.model.biped import Biped
from workbench.model.control import Controller, SurfaceGains
from workbench.model.params import BipedParams
from workbench.walk.compiled.abi import LAYOUT_CHECK as _LAYOUT_CHECK
from workbench.walk.compiled.abi import CallBuffers, Driver
from workbench.walk.compiled.batch import WalkBatch, _as_list, _pack, driver_message
from workbench.walk.compiled.fastwalk_model import FLAGS, PREFIX, build_library, model_functions
from workbench.walk.engine import EngineUnavailable, WalkEngine
from workbench.walk.options import (
    Disturbance,
    DriverOptions,
    PushParams,
    SimOptions,
    as_disturbance,
    check_walk_inputs,
    disturbance_table,
)
from workbench.walk.results import ON_DEMAND, StepRecords, WalkResult

__all__ = ["FastWalk", "FastWalkUnavailable", "WalkBatch", "model_functions", "STATUS", "SAMPLE_KINDS", "FLAGS",
           "MAX_WORKERS"]

#: Status names, indexed by the driver's status code.
STATUS = L.DRIVER_STATUS
#: Names of the sample kinds in ``result["kind"]``.
SAMPLE_KINDS = L.SAMPLE_KINDS
_OPTS = L.DRIVER_OPTIONS
_INVALID = -1  # the driver's return code for an out-of-range input
_INT_MAX = 2**31 - 1  # the driver's push step is a C int


class FastWalkUnavailable(EngineUnavailable):
    """The compiled walk cannot be built here (no C compiler, or compilation failed)."""


def theta_vector(plant: BipedParams, model: BipedParams) -> np.ndarray:
    """The driver's run-time parameters (``layout.THETA``): the plant's and the controller's model's.

    Parameters
    ----------
    plant, model : BipedParams
        The simulated robot and the controller's model of it.

    Returns
    -------
    numpy.ndarray
        (26,) ``[plant.as_vector(), model.as_vector()]``.

    Raises
    ------
    ParameterError
        Either is not a ``BipedParams``.
    """
    for name, p in (("plant", plant), ("model", model)):
        if not isinstance(p, BipedParams):
            raise ParameterError(f"`{name}` must be a BipedParams, got a {type(p).__name__}")
    return np.concatenate([plant.as_vector(), model.as_vector()])


#: (gait, robust_gain, torso_acceleration, flags, cache_dir, compiler) -> (functions, library): a process builds
#: (or loads) one library per gait and law, whatever the plants walked on it
_LIBRARIES: dict = {}
_MAX_LIBRARIES = 16


def _vp(a: np.ndarray) -> int:
    return a.ctypes.data


def _q(x):
    return L.STATE.part(x, "q")


def _dq(x):
    return L.STATE.part(x, "dq")


class FastWalk(WalkEngine):
    """The compiled hybrid walk of one plant and controller; build once, call ``walk`` many times.

    A ``WalkEngine`` (``walk`` checks the inputs, ``_integrate`` runs the driver) with the default rtol = atol = 3e-7
    and its own integrator knobs, ``DriverOptions``. Built with ``workbench.codegen.cache.compile_library``; raises
    ``FastWalkUnavailable`` when it cannot be built or loaded (no C compiler, a failed build, a library of another
    layout).

    Parameters
    ----------
    plant : Biped
        The simulated robot.
    controller : Controller
        The sliding-mode law (its model may differ from the plant) and its reference gait.
    cache_dir : str or os.PathLike, optional
        The build cache (default: ``codegen.default_cache_dir()``).
    compiler : str, optional
        The C compiler (default: ``codegen.find_compiler()``'s choice).
    native : bool
        Add ``-march=native`` (the CPU then enters the cache key).
    flags : tuple of str, optional
        The compiler flags before ``-march=native`` (default ``fastwalk_model.FLAGS``; ``workbench bench`` builds
        variants to measure a flag).

    Attributes
    ----------
    plant, controller : Biped, Controller
        As given.
    step_time : float
        The gait's step time T (s).
    functions : dict
        ``model_functions(controller)``: built once per gait and law in a process, whatever the plant.
    flags : tuple of str
        The compiler flags of the build.
    library : CompiledLibrary
        The built (or cached) library.
    path : pathlib.Path
        The shared library.
    compile_time : float
        Seconds compiling now (0 when loaded from the cache).
    built : bool
        Compiled now (not a cache hit).
    x_reference : numpy.ndarray
        (10,) the reference's state at t = 0, the default start.
    theta : numpy.ndarray
        (26,) the run-time parameters of the plant and the controller's model (``theta_vector``).
    """

    name = "compiled"
    default_rtol = 3e-7
    driver_options = DriverOptions

    def __init__(self, plant: Biped, controller: Controller, *, cache_dir: str | os.PathLike | None = None,
                 compiler: str | None = None, native: bool = True, flags: tuple | None = None):
        super().__init__(plant, controller)
        if plant.params is None or controller.model.params is None:
            raise ParameterError("the compiled walk takes a plant and a controller's model with fixed parameters "
                                 "(Biped(BipedParams)); their numbers are its run-time input `theta`")
        self.theta = theta_vector(plant.params, controller.model.params)
        flags = tuple(FLAGS if flags is None else flags) + (("-march=native",) if native else ())
        self.flags = flags
        gait = controller.gait
        # the cache folder and the compiler as resolved now (WORKBENCH_CACHE_DIR, WORKBENCH_CC may change)
        key = (repr(gait.params), repr(gait.biped), controller.robust_gain, controller.torso_acceleration, flags,
               str(default_cache_dir() if cache_dir is None else cache_dir), find_compiler(compiler))
        built = _LIBRARIES.get(key)
        fresh = built is None or not built[1].path.exists()
        if fresh:
            # the Functions depend on the gait and the law only: those of another build (other flags) serve
            functions = next((f for k, (f, _) in _LIBRARIES.items() if k[:4] == key[:4]), None)
            functions = functions or model_functions(controller)
            library = build_library(functions, cache_dir=cache_dir, compiler=compiler, flags=flags)
            built = (functions, library)
            if not library.fallback:
                if len(_LIBRARIES) >= _MAX_LIBRARIES:
                    _LIBRARIES.clear()
                _LIBRARIES[key] = built
        self.functions, self.library = built
        if self.library.fallback:
            raise FastWalkUnavailable(f"the compiled walk cannot be built: {self.library.message}; "
                                      "use SimOptions(method='cvodes')")
        self.path = self.library.path
        # taken from the process's own cache: nothing was compiled for this engine
        self.compile_time = self.library.compile_time if fresh else 0.0
        self.built = fresh and not self.library.cached
        try:
            self._lib = ctypes.CDLL(str(self.path))
        except OSError as exc:
            raise FastWalkUnavailable(f"loading {self.path} failed ({exc})") from None
        try:
            self._driver = Driver(self._lib)
        except AttributeError as exc:
            raise FastWalkUnavailable(f"{self.path} lacks a driver entry point ({exc})") from None
        compiled = self.compiled_layout()
        if compiled != _LAYOUT_CHECK:
            raise FastWalkUnavailable(f"{self.path} was built for the layout {compiled}, need {_LAYOUT_CHECK} "
                                      f"(ABI, NX, NR, NG, NEV, N_OPT, the buffer widths of workbench.core.layout "
                                      f"and the size of its call struct)")
        self._plans: dict = {}  # (SimOptions, DriverOptions) -> _Plan: options checked and packed once
        self._impact_maps: dict = {}  # k -> the impact map over k touchdowns

    def compiled_layout(self) -> tuple[int, ...]:
        """The ABI version and sizes the loaded driver was compiled with (``fastwalk_layout``).

        Returns
        -------
        tuple of int
            ``layout.DRIVER_ABI``, then the sizes of the state, reference, gains, events, options and buffers, and
            of the call struct (``abi.LAYOUT_CHECK``'s order).
        """
        return self._driver.compiled_layout()

    def part_times(self, gains: SurfaceGains | None = None, reps: int = 2000) -> dict[str, float]:
        """Seconds per call of each piece of an integration step, timed in C over ``reps`` calls each.

        The pieces (``layout.PART_TIMES``): the right-hand side, the base point's fused call (xdot, the Jacobian,
        the event values, the boundary-layer distances), the event values alone, the outputs, the reference (alone
        and with its rate), and one LU of the Schur complement with the 8 stage solves of a step, each evaluated at
        the reference's start state as the walk calls it. Times a walk's counters (``engine["stats"]``), they say
        where its time goes (``workbench bench``).

        Parameters
        ----------
        gains : SurfaceGains, optional
            The gains (default: the paper's).
        reps : int
            Calls of each piece (1 to 10^7).

        Returns
        -------
        dict
            Piece name -> seconds per call.
        """
        reps = check_int("reps", reps, 1, 10**7)
        gains = gains or SurfaceGains.paper()
        g = np.ascontiguousarray(gains.as_vector(), dtype=float)
        plan = self._plan(SimOptions(), DriverOptions(samples=False))
        x0 = np.ascontiguousarray(self.x_reference, dtype=float)
        dist = np.zeros(L.DISTURBANCE.size)  # kept alive while the call points at it
        buf = CallBuffers(1).inputs(x0, g, dist, self.theta, plan.opt)
        out = np.zeros(L.PART_TIMES.size)
        if self._driver.time_parts(buf.ref, reps, out.ctypes.data) != 0:
            raise WorkbenchError("fastwalk_time_parts refused its call (a driver bug: report it)")
        return {k: float(v) for k, v in L.PART_TIMES.split(out).items()}

    def external(self, name: str) -> ca.Function:
        """One of the compiled model Functions, loaded with ``casadi.external`` from the walk's library.

        Parameters
        ----------
        name : str
            A key of ``functions``: ``ref``, ``refd``, ``rhs``, ``jac``, ``evt``, ``out``, ``impact`` (or the ``0``
            variants).

        Returns
        -------
        casadi.Function
            The compiled ``fastwalk_<name>``, with the original's inputs and outputs.
        """
        return self.library.functions[PREFIX + name]

    def _integrate(self, gains: SurfaceGains, steps: int, x0: np.ndarray, disturbance: Disturbance,
                   options: SimOptions, driver: DriverOptions | None = None, *, progress=None) -> WalkResult:
        """The walk on checked inputs (``WalkEngine.walk``; many walks of one set of options: ``walk_many``).

        ``driver`` defaults to ``DriverOptions()``; ``progress`` is called once, at the end. The result's ``engine``
        holds this engine's diagnostics: ``kind`` per sample (0 grid, 1 fine grid, 2 touchdown, 3 stop point),
        ``x_end``, ``t_end``, ``t_step_end``, ``step_end``, ``detail_value``, ``stats``, ``n_accepted``/``n_rejected``
        per step, ``scuff_ahead``, ``trace``, ``options`` (the driver's option vector by name) and ``wall_time`` of
        the C run.
        """
        driver = driver or DriverOptions()
        g = np.ascontiguousarray(gains.as_vector(), dtype=float)
        plan = self._plan(options, driver)
        raw = self._execute(x0, g, disturbance_table(disturbance, steps), self.theta, plan.opts, steps, driver.trace,
                            plan=plan)
        result = self._to_result(raw, disturbance, options, steps)
        notify(progress, result.message, result.steps_completed, steps)
        return result

    def walk_many(self, gains: SurfaceGains | list, steps: int = 10, x0=None, push=None,
                  options: SimOptions | None = None, driver: DriverOptions | None = None, *,
                  disturbance=None, plants=None, models=None, post_impact: bool = False,
                  workers: int = 1, last: int = 20) -> WalkBatch:
        """Walk a batch of walks with one set of options and return one summary row per walk (no ``WalkResult``).

        The lean path for sweeps: the inputs are checked and packed once per batch, the driver's buffers are
        allocated once per worker and reused, and each walk costs one C call plus a few array writes. The walks are
        the same as ``walk``'s (the same driver on the same inputs: identical statuses, details and touchdown times,
        bit for bit). Without samples (the default here, ``DriverOptions(samples=False)``) the rows hold the
        verdict and the per-step figures; with ``driver=DriverOptions(samples=True)`` they also hold the figures of
        the samples (``WalkBatch.record``: the extremes, the torso angle's means, the friction needed, lift-offs),
        equal to those of the walk's ``WalkResult``.

        Parameters
        ----------
        gains : SurfaceGains or sequence of SurfaceGains
            One gain set for every walk, or one per walk.
        steps : int
            Steps of every walk (1 to ``validate.MAX_STEPS``).
        x0 : array_like, optional
            Start states: (10,) for every walk or (n, 10), one per walk; default: the reference at t = 0.
        push : PushParams or None or sequence of them, optional
            One push for every walk, or one per walk (None: no push).
        disturbance : Disturbance or None or sequence of them, optional
            Couples in any steps and the ground (``Disturbance``), for every walk or one per walk; with ``push``,
            both (at most one couple per step).
        plants, models : BipedParams or sequence of BipedParams, optional
            The simulated plant and the controller's model, for every walk or one per walk (default: this engine's
            plant and the controller's model): run-time inputs of the one library, no rebuild.
        post_impact : bool
            Also keep every step's post-impact state (``WalkBatch.x_post``, n x steps x 10): the step-to-step map's
            samples (a Markov chain of the post-impact states, ``workbench.analysis.mfpt``).
        options : SimOptions, optional
            The options of every walk (as ``walk``).
        driver : DriverOptions, optional
            The integrator's knobs (default ``DriverOptions(samples=False)``); ``trace`` is refused (use ``walk``).
        workers : int
            Threads running walks side by side (1 to ``MAX_WORKERS``): the C driver is re-entrant and runs without
            the GIL, so two workers use two cores from one process.
        last : int
            Complete steps the torso figures average over (as ``WalkResult.summary(last)``; 1 to
            ``validate.MAX_STEPS``).

        Returns
        -------
        WalkBatch
            One row per walk, in input order.

        Raises
        ------
        ParameterError
            A wrong type, sequences of different lengths, a start state of the wrong shape or not finite, a trace
            asked for, ``workers`` or ``last`` out of range, or outputs beyond ``validate.MAX_ALLOCATION_BYTES``.
        """
        started = time.perf_counter()
        options = options or SimOptions()
        driver = driver or DriverOptions(samples=False)
        steps = validate_steps(steps)
        workers = check_int("workers", workers, 1, MAX_WORKERS, limit="MAX_WORKERS")
        last = check_int("last", last, 1, MAX_STEPS, limit="MAX_STEPS")
        if not isinstance(driver, DriverOptions):
            raise ParameterError(f"`driver` must be a DriverOptions, got a {type(driver).__name__}")
        if driver.trace:
            raise ParameterError(f"`driver.trace`={driver.trace} is not recorded by walk_many; trace one walk with "
                                 "FastWalk.walk")
        plan = self._plan(options, driver)
        gain_list = _as_list("gains", gains, SurfaceGains, "SurfaceGains.from_vector(v) packs a vector")
        push_list = _as_list("push", push, PushParams, "or None", optional=True)
        dist_list = _as_list("disturbance", disturbance, Disturbance, "or None", optional=True)
        plant_list = _as_list("plants", self.plant.params if plants is None else plants, BipedParams,
                              "BipedParams.from_vector(v) packs a vector")
        model_list = _as_list("models", self.controller.model.params if models is None else models, BipedParams,
                              "BipedParams.from_vector(v) packs a vector")
        x_arr = None if x0 is None else np.asarray(x0, dtype=float)
        n_x = None if x_arr is None or x_arr.ndim == 1 else len(x_arr)
        lengths = {k: v for k, v in (("gains", None if isinstance(gains, SurfaceGains) else len(gain_list)),
                                     ("push", None if push is None or isinstance(push, PushParams)
                                      else len(push_list)),
                                     ("disturbance", None if disturbance is None or isinstance(disturbance, Disturbance)
                                      else len(dist_list)),
                                     ("plants", None if plants is None or isinstance(plants, BipedParams)
                                      else len(plant_list)),
                                     ("models", None if models is None or isinstance(models, BipedParams)
                                      else len(model_list)),
                                     ("x0", n_x)) if v is not None}
        if len(set(lengths.values())) > 1:
            raise ParameterError("the per-walk inputs have different lengths ("
                                 + ", ".join(f"`{k}` {v}" for k, v in lengths.items())
                                 + "): give one value for every walk or sequences of one length")
        n = next(iter(lengths.values())) if lengths else 1
        if n == 0:
            raise ParameterError("the batch is empty: " + ", ".join(f"`{k}` has no entries" for k in lengths))
        validate_allocation(f"the batch's summary rows ({n} walks of {steps} steps)", n,
                            WalkBatch.bytes_per_walk(steps), "walk fewer or shorter walks per batch")
        if x_arr is None:
            xs = np.broadcast_to(self.x_reference, (n, L.STATE.size))
        elif x_arr.shape == (L.STATE.size,) or x_arr.shape == (n, L.STATE.size):
            xs = np.broadcast_to(x_arr, (n, L.STATE.size))
        else:
            raise ParameterError(f"`x0` must have shape ({L.STATE.size},) or ({n}, {L.STATE.size}) "
                                 f"([q (5), dq (5)] per walk), got {x_arr.shape}")
        if not np.all(np.isfinite(xs)):
            bad = int(np.flatnonzero(~np.all(np.isfinite(xs), axis=1))[0])
            raise ParameterError(f"`x0` of walk {bad} is not finite: {xs[bad].tolist()}")
        xs = np.ascontiguousarray(xs, dtype=float)
        gs = _pack(gain_list, n, lambda v: v.as_vector(), L.GAINS.size)
        ds = _pack_tables(push_list, dist_list, n, steps)
        plant_v = _pack(plant_list, n, lambda p: p.as_vector(), L.PLANT.size)
        model_v = _pack(model_list, n, lambda p: p.as_vector(), L.PLANT.size)
        ts = np.ascontiguousarray(np.hstack([plant_v, model_v]))
        batch = WalkBatch.empty(n, steps, plan, last)
        if post_impact:
            validate_allocation(f"the post-impact states ({n} walks of {steps} steps)", n * steps, 8 * L.STATE.size,
                                "walk fewer or shorter walks per batch")
            batch.x_post = np.full((n, steps, L.STATE.size), np.nan)
        if n < 2 * _BLOCK:
            workers = 1
        blocks = itertools.count(0, _BLOCK)  # next() on a count is atomic under the GIL: the workers share it
        errors: list = []
        if workers == 1:
            self._run_blocks(plan, steps, xs, gs, ds, ts, batch, blocks, errors)
        else:
            threads = [threading.Thread(target=self._run_blocks, args=(plan, steps, xs, gs, ds, ts, batch, blocks,
                                                                        errors), daemon=True)
                       for _ in range(workers)]
            for th in threads:
                th.start()
            for th in threads:
                th.join()
        if errors:
            raise errors[0]
        batch.wall_time = time.perf_counter() - started
        return batch

    def _run_blocks(self, plan: _Plan, steps: int, xs, gs, ds, ts, batch: WalkBatch, blocks, errors: list) -> None:
        """One worker of ``walk_many``: its own buffers, then blocks of walks until none is left."""
        try:
            n = len(batch)
            buf = CallBuffers(steps, plan.capacity(steps), plan.n_table)
            call, ref, run, step_buf, sample_buf = buf.call, buf.ref, self._driver.run, buf.steps, buf.samples
            outputs = self._driver.outputs
            call.opt = _vp(plan.opt)
            bx, bg, bd, bt = (_vp(a) for a in (xs, gs, ds, ts))
            cnt, inf, sta, xend = batch.counts, batch.info, batch.stats, batch.x_end
            bc, bi, bs, be = (_vp(a) for a in (cnt, inf, sta, xend))
            sx, sg, st = 8 * L.STATE.size, 8 * L.GAINS.size, 8 * L.THETA.size
            sd = ds.strides[0]  # 0: one table for every walk
            sc, si, ss = cnt.strides[0], inf.strides[0], sta.strides[0]
            codes, record = batch.status_code, batch.record
            samples = sample_buf if plan.samples else None
            x_post, col_xp = batch.x_post, L.STEP["x_post"]
            while True:
                lo = next(blocks)
                if lo >= n:
                    return
                for i in range(lo, min(lo + _BLOCK, n)):
                    # the walk's inputs and its rows of the batch; the work buffers are the worker's
                    call.x0, call.gains, call.dist, call.theta = bx + i * sx, bg + i * sg, bd + i * sd, bt + i * st
                    call.counts, call.info, call.stats, call.x_end = bc + i * sc, bi + i * si, bs + i * ss, be + i * sx
                    code = run(ref)
                    if code == _INVALID:
                        raise self._invalid(inf[i], plan.opt, ds[i], steps)
                    codes[i] = code
                    if samples is not None:  # the figures read the samples' outputs: computed now, in one pass
                        sta[i, _OUTPUTS] += outputs(ref)
                    record(i, step_buf, samples)  # the walk's figures from the buffers (batch.WalkBatch.record)
                    if x_post is not None and cnt[i, 1]:
                        x_post[i, :cnt[i, 1]] = step_buf[:cnt[i, 1], col_xp]
        except BaseException as err:  # noqa: BLE001 - handed to walk_many's thread, which raises it
            errors.append(err)

    def _plan(self, options: SimOptions, driver: DriverOptions) -> _Plan:
        """The option vector and buffer sizes of (options, driver), checked once and cached per pair."""
        if not isinstance(options, SimOptions):
            raise ParameterError(f"`options` must be a SimOptions, got a {type(options).__name__}")
        if not isinstance(driver, DriverOptions):
            raise ParameterError(f"`driver` must be a DriverOptions, got a {type(driver).__name__}")
        if options.control_period is not None:
            raise ParameterError(
                f"`control_period`={options.control_period!r} s: the compiled engine runs only the continuous law; "
                "the sampled controller (a zero-order hold) runs on SimOptions(method='cvodes', control_period=...)")
        key = (options, driver)
        plan = self._plans.get(key)
        if plan is None:
            check_walk_inputs(options, self.step_time)
            rtol, atol = self.tolerances(options)
            n = options.samples_per_chunk
            opts = {"rtol": rtol, "atol": atol, "h_init": driver.h_init,
                    "h_max": driver.h_max, "h_min": driver.h_min, "dt_out": options.chunk / n,
                    "impact_window": options.impact_window, "dt_fine": options.impact_window / n,
                    "max_step_time": options.max_step_time_factor * self.step_time,
                    "min_step_time": options.min_step_time, "min_hip_height": options.min_hip_height,
                    "max_torso_angle": options.max_torso_angle, "pinned": float(options.pinned),
                    "step_time": self.step_time, "event_tol": driver.event_tol,
                    "max_steps": float(driver.max_steps), "samples": float(driver.samples),
                    "velocity_tol": driver.velocity_tol}
            plan = _Plan(opts)
            if len(self._plans) >= _MAX_PLANS:
                self._plans.clear()
            self._plans[key] = plan
        return plan

    def _impact_map(self, k: int) -> ca.Function:
        """The plant's impact map over ``k`` touchdowns (built once per ``k``)."""
        fn = self._impact_maps.get(k)
        if fn is None:
            if len(self._impact_maps) >= _MAX_PLANS:
                self._impact_maps.clear()
            fn = self._impact_maps[k] = self.plant.impact_map.map(k)
        return fn

    def _to_result(self, out: dict, disturbance: Disturbance, options: SimOptions, n_steps: int) -> WalkResult:
        """The ``WalkResult`` of the driver's buffers (``_result``'s dict)."""
        step = out["step"]
        x = out["x"]
        lengths = out["step_length"]
        stance = np.concatenate([[0.0], np.cumsum(lengths)])
        couple = np.zeros(len(step))
        for push in disturbance.pushes:
            on = (step == push.step) & (out["t_step"] >= push.start) & (out["t_step"] < push.start + push.duration)
            couple[on] = push.torque
        k = len(out["touchdown_time"])
        x_pre, x_post = out["x_pre"].reshape(k, L.STATE.size), out["x_post"].reshape(k, L.STATE.size)
        trailing = _TrailingVelocity(self, x_pre) if k else np.zeros((0, 2))
        steps = StepRecords(out["touchdown_time"], out["step_duration"], lengths, _q(x_pre), _dq(x_pre),
                            _q(x_post), _dq(x_post), out["impulse"].reshape(k, 2), trailing)
        scuffs = [{"step": int(a), "t_start": float(b), "t_step": float(c), "depth": float(d)}
                  for a, b, c, d in zip(out["scuff_step"], out["scuff_time"], out["scuff_t_step"], out["scuff_depth"])]
        engine = {key: out[key] for key in ("kind", "x_end", "t_end", "t_step_end", "step_end", "detail_value",
                                            "status_code", "stats", "n_accepted", "n_rejected", "scuff_ahead",
                                            "options", "wall_time")}
        if "trace" in out:
            engine["trace"] = out["trace"]
        pending = out["outputs"]
        return WalkResult(out["t"], out["t_step"], step, _q(x), _dq(x), pending, pending, pending, couple,
                          stance[np.clip(step - 1, 0, len(stance) - 1)], steps, scuffs, out["status"], out["message"],
                          meta={"method": "compiled", "options": asdict(options),
                                **({"ground": list(rise)} if any(rise := disturbance.ground.rise[:n_steps]) else {})},
                          wall_time_s=out["wall_time"],
                          detail=out["detail"], engine=engine)

    def _execute(self, x, g, dist, theta, opts: dict, steps: int, trace: int = 0, plan: _Plan | None = None) -> dict:
        """Allocate the buffers and call the driver (inputs already checked; the driver checks them again).

        ``plan`` (from ``_plan``) carries ``opts`` already packed; without it ``opts`` (a dict by option name) is
        packed here.
        """
        plan = plan or _Plan(opts)
        opt = plan.opt
        # fresh buffers, never copied: the result's arrays are views of them (the sample buffer is sized for the
        # longest possible walk, but its pages beyond the filled rows are never touched, so never resident)
        dist = np.ascontiguousarray(dist, dtype=float)
        theta = np.ascontiguousarray(theta, dtype=float)
        buf = CallBuffers(steps, plan.capacity(steps), plan.n_table, int(trace)).inputs(x, g, dist, theta, opt)
        t0 = time.perf_counter()
        code = self._driver.run(buf.ref)
        wall = time.perf_counter() - t0
        if code == _INVALID:  # the driver's own range check (Python checks first, so this is a bug if reached)
            raise self._invalid(buf.info, opt, dist, steps)
        out = self._result(code, buf.samples, buf.steps, buf.scuffs, buf.counts, buf.info, buf.stats, buf.x_end,
                           wall, plan.opts, dist)
        # tau, s, grf: on demand, from the same buffers and inputs (kept alive by the pending computation)
        out["outputs"] = SampleOutputs(self._driver, buf, (x, g, dist, theta, opt), out["stats"])
        if trace:
            out["trace"] = buf.trace[:int(L.COUNTS.part(buf.counts, "trace"))]
        return out

    @staticmethod
    def _invalid(info, opt, dist, steps) -> ParameterError:
        """The error of the driver's refusal (its return code -1, the refused input's index in ``info``)."""
        bad = int(L.INFO.part(info, "value"))
        if bad < len(_OPTS):
            what, value = _OPTS[bad], opt[bad]
        elif bad == len(_OPTS) + 1:
            what, value = "disturbance table", np.asarray(dist).tolist()
        elif bad == len(_OPTS) + 4:
            what, value = "theta (the plant's and model's parameters)", "not all finite and > 0"
        else:
            what, value = "steps or a buffer size", steps
        return ParameterError(f"the compiled walk refused `{what}`={value!r} (out of the driver's range)")

    def _result(self, code, sample_buf, step_buf, scuff_buf, counts, info, stats, x_end, wall, opts, dist) -> dict:
        c = L.COUNTS.split(counts)
        n, m, k = int(c["samples"]), int(c["steps"]), int(c["scuffs"])
        # views of the filled rows of the (fresh, walk-owned) buffers
        smp, stp, scf = L.SAMPLE.split(sample_buf[:n]), L.STEP.split(step_buf[:m]), L.SCUFF.split(scuff_buf[:k])
        inf = {key: float(v) for key, v in L.INFO.split(info).items()}
        status = STATUS[code] if 0 <= code < len(STATUS) else f"unknown({code})"
        out = {
            "t": smp["t"], "t_step": smp["t_step"], "step": smp["step"].astype(int),
            "kind": smp["kind"].astype(np.int8), "x": smp["x"],
            "step_index": stp["step"].astype(int), "step_start": stp["t_start"],
            "touchdown_time": stp["t_touchdown"], "step_duration": stp["duration"],
            "x_pre": stp["x_pre"], "x_post": stp["x_post"], "impulse": stp["impulse"],
            "step_length": stp["length"], "n_accepted": stp["n_accepted"].astype(int),
            "n_rejected": stp["n_rejected"].astype(int),
            "scuff_step": scf["step"].astype(int), "scuff_time": scf["t"], "scuff_t_step": scf["t_step"],
            "scuff_depth": scf["depth"], "scuff_ahead": scf["ahead"],
            "status": status, "status_code": int(code), "success": code == 0,
            "t_end": inf["t"], "t_step_end": inf["t_step"], "step_end": int(inf["step"]), "x_end": x_end,
            "detail": L.DRIVER_DETAILS[int(inf["detail"])], "detail_value": inf["value"],
            "stats": {key: int(v) for key, v in L.STATS.split(stats).items()},
            "wall_time": wall, "options": dict(opts),
        }
        out["message"] = self._message(out, m, int(inf["samples_dropped"]), int(inf["scuffs_dropped"]))
        return out

    _message = staticmethod(driver_message)  # batch.driver_message: the message of a walk, or of a batch row


class SampleOutputs:
    """The outputs (tau, s, grf) of one compiled walk's samples, pending: one ``fastwalk_outputs`` call on the walk's
    own buffers when ``resolve`` is first called (``WalkResult``'s ``OnDemand`` series), the same values the law
    gives at each sample's state, step time and couple.

    Parameters
    ----------
    driver : abi.Driver
        The loaded driver.
    buf : abi.CallBuffers
        The walk's buffers (its samples and reference table), pointing at the walk's inputs.
    keep : tuple
        The input arrays the call points at, kept alive until resolved.
    stats : dict
        The walk's counters: ``outputs`` is incremented by the rows computed.
    """

    __slots__ = ("_driver", "_buf", "_keep", "_stats", "_arrays", "_lock")

    def __init__(self, driver: Driver, buf: CallBuffers, keep: tuple, stats: dict):
        self._driver, self._buf, self._keep, self._stats = driver, buf, keep, stats
        self._arrays = None
        self._lock = threading.Lock()

    def resolve(self) -> dict[str, np.ndarray]:
        """The outputs by name, computed on the first call.

        Returns
        -------
        dict
            ``tau`` (N, 4), ``s`` (N, 4), ``grf`` (N, 2): views of the walk's sample buffer.
        """
        with self._lock:
            if self._arrays is None:
                code = self._driver.outputs(self._buf.ref)
                if code < 0:
                    raise WorkbenchError("fastwalk_outputs refused the walk's buffers (a driver bug: report it)")
                self._stats["outputs"] = self._stats.get("outputs", 0) + int(code)
                n = int(L.COUNTS.part(self._buf.counts, "samples"))
                smp = L.SAMPLE.split(self._buf.samples[:n])
                self._arrays = {k: smp[k] for k in ON_DEMAND}
                self._buf = self._keep = None
            return self._arrays


class _TrailingVelocity:
    """``StepRecords.trailing_foot_velocity`` of a compiled walk, pending: the plant's impact map over the
    pre-impact states, evaluated when first read (``OnDemand``)."""

    __slots__ = ("_engine", "_x_pre")

    def __init__(self, engine: FastWalk, x_pre: np.ndarray):
        self._engine, self._x_pre = engine, x_pre

    def resolve(self) -> dict[str, np.ndarray]:
        x = self._x_pre
        dqc = np.array(self._engine._impact_map(len(x))(q=_q(x).T, dq=_dq(x).T)["dqc_plus"])
        return {"trailing_foot_velocity": L.FLOATING.part(dqc.T, "foot")}


def _pack_tables(push_list: list, dist_list: list, n: int, steps: int) -> np.ndarray:
    """(n, steps * DISTURBANCE.size) disturbance tables, one per walk (a shared one broadcast: row stride 0)."""
    if len(push_list) == 1 and len(dist_list) == 1:
        one = disturbance_table(as_disturbance(push_list[0], dist_list[0]), steps).reshape(1, -1)
        return np.broadcast_to(one, (n, one.shape[1]))
    out = np.empty((n, steps * L.DISTURBANCE.size))
    seen: dict = {}
    for i in range(n):
        p, d = push_list[i if len(push_list) > 1 else 0], dist_list[i if len(dist_list) > 1 else 0]
        key = (id(p), id(d))
        row = seen.get(key)
        if row is None:
            row = seen[key] = disturbance_table(as_disturbance(p, d), steps).ravel()
        out[i] = row
    return out


#: Most threads of one ``walk_many`` call.
MAX_WORKERS = 256
_BLOCK = 8  # walks a worker takes at a time
_OUTPUTS = L.STATS.index("outputs")
_MAX_PLANS = 64  # cached option plans / impact maps per FastWalk


class _Plan:
    """The driver's option vector of one (SimOptions, DriverOptions) pair and the buffer sizes it implies."""

    __slots__ = ("opts", "opt", "samples", "n_fine", "per_step", "n_table")

    def __init__(self, opts: dict):
        self.opts = opts
        self.opt = np.array([opts[k] for k in _OPTS], dtype=float)
        self.samples = bool(opts["samples"])
        tmax, dt_out, fine_span, dt_fine = opts["max_step_time"], opts["dt_out"], opts["impact_window"], opts["dt_fine"]
        self.n_fine = int(math.floor(fine_span / dt_fine + 1e-9)) if fine_span > 0 else 0
        self.per_step = int(math.floor(tmax / dt_out)) + self.n_fine + 4
        self.n_table = (int(math.floor(tmax / dt_out + 1e-9)) + 1 + self.n_fine) if self.samples else 0

    def capacity(self, steps: int) -> int:
        """Rows of the sample buffer for ``steps`` steps (checked against the allocation and C int limits)."""
        if not self.samples:
            return 0
        cap = steps * self.per_step + 4
        validate_allocation(f"the sample buffer ({steps} steps of up to {self.opts['max_step_time']:.4g} s every "
                            f"{self.opts['dt_out']:.4g} s)", cap, L.SAMPLE.size * 8,
                            "walk fewer steps, sample less often, or pass samples=False")
        if cap > np.iinfo(np.intc).max:
            raise ParameterError(f"the sample buffer needs {cap} rows, above the driver's C int limit")
        return cap
