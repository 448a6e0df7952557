"""The whole hybrid walk (plant, controller, guard, impact, relabelling) stepped in compiled code.

``FastWalk(plant, controller)`` generates C for the closed loop (``closed_loop_function``'s loop, with the reference
gait as a separate function of the step time), its exact Jacobian (CasADi AD), the event quantities and the impact map
(``model_functions``), compiles it once together with the driver ``csrc/fastwalk_driver.c``
into one shared library (cached on disk, keyed by a hash of all sources, the CasADi version, the compiler and its
flags), and then runs any number of walks with different gains, pushes, start states and step counts: those are
runtime inputs. ``workbench.simulate.Walker`` builds one on its first compiled walk and keeps it.

Method. Rodas5P (Steinebach 2023): an 8-stage Rosenbrock method of order 5 with an embedded order-4 solution,
L-stable and stiffly accurate, with the exact Jacobian d xdot / dx and d xdot / dt from CasADi. Being linearly
implicit it takes steps set by accuracy, not by the boundary layer's fast rate k/phi (4e3 1/s nominal, about 2e5 1/s
with F0 = 1500), where an explicit method is stability-bound. Local error control: RMS norm of the embedded
difference with the scale ``atol + rtol max(|x|, |x_new|)`` (defaults 3e-7: touchdown times within about 1.2e-7 s
nominal and 2.6e-7 s for the F0 = 1500 push walk of a scipy Radau rtol 1e-10 reference over 120 steps); the method's
order-4 dense output gives the samples between steps. One generated function gives, at the base point of each
step, xdot, the Jacobian, the event values and the boundary-layer distances (the end point of an accepted step is
the next base point, so the event check costs nothing extra); the reference gait is evaluated once per distinct time
(the stages at c = 1 and the next base point share one) and, on the sample grids, from a per-walk table. Integration
breakpoints (never stepped over): t = T (the reference's continuation joins there and its acceleration jumps; the
step after it evaluates the right limit), the push's start and end, the predicted kinks of sat(s/phi) and the
maximum step time.

Hybrid semantics (the same as the CVODES engine, ``workbench.cvodes``; the rules are ``workbench.verdict``'s):

- each step integrates from t_step = 0 (the step clock, the reference's time) until touchdown: the swing foot
  ``height`` crosses zero going down while ``ahead`` > 0. The crossing is located to ``event_tol`` (1e-13 s): the
  root on the step's dense output, then chord-Newton steps on re-integrations of the step that crossed from the same
  base point (usually two or three, inside a bracket, Illinois as the fallback), so the located state is as accurate
  as an accepted step. Then ``impact`` (eq 7 and the relabelling) gives the next
  step's start state, and the clock restarts.
- a downward crossing with ``ahead`` <= 0 is a scuff: recorded (step, time, depth = the deepest penetration seen at
  the accepted points of the dip, >= 0), not an impact. At t_step = 0 the new swing foot is on the ground: a height
  >= -1e-9 m counts as on it, and the guard is armed as from just above, so a dip from t_step = 0 is always seen
  (whatever the sign of the rounding of the impact's height); a foot starting clearly below the ground behind the
  stance foot (a user's ``x0``) starts a scuff at t_step = 0.
- push (``PushParams``): a couple ``torque`` (N m, + pitches the torso forward) on the torso while t_step is in
  [``start``, ``start`` + ``duration``) of step ``step`` (1-based), and only in that step: if the step ends first,
  the push ends with it (the window of the CVODES engine).
- stop conditions (the rules of ``workbench.verdict``, shared with the CVODES path), located like touchdown
  (crossings at accepted steps; a condition already violated at a step's start stops at once): ``fell`` (hip height
  below ``min_hip_height`` or |q0| above ``max_torso_angle``), ``lift_off`` (vertical ground force below zero, or a
  touchdown impulse whose vertical component is <= 0, unless ``pinned``), ``tripped`` (the swing foot passes the
  stance foot,
  ``ahead`` crossing zero upward, while below the ground: watched only while a scuff is in progress, since passing
  is a slow crossing that cannot hide inside a step, unlike the brief dip below the ground ahead), ``no_touchdown``
  (step clock reaches ``max_step_time``), ``early_touchdown`` (a touchdown before ``min_step_time``; that step is
  recorded, with its impact), ``diverged`` (a NaN in the state or in an event value such as the ground force, the
  step size below ``DriverOptions.h_min``, or more than ``DriverOptions.max_steps`` integration steps in one walking
  step).
- inputs: every option is range-checked here and again by the driver (which returns -1, reported as a
  ``ParameterError`` naming the option), so no value reaches an integer conversion or a division out of range.

Sampling (``SimOptions``, the same as the CVODES engine's): the uniform grid ``dt_out`` = ``chunk`` /
``samples_per_chunk`` (1 ms by default) plus the fine grid ``dt_fine`` = ``impact_window`` / ``samples_per_chunk``
(0.1 ms) over the first ``impact_window`` (5 ms) of every step; each sample costs one evaluation of the outputs
(about 0.5 us). ``DriverOptions(samples=False)`` records only the steps and the verdict.

The driver's output (``FastWalk._execute``: plain numpy arrays; n samples, m recorded steps, k scuffs), which
``FastWalk.walk`` turns into a ``WalkResult`` (the engine's own parts in ``WalkResult.engine``):

samples, on the uniform grid t_step = i dt_out of every step, plus a fine grid j dt_fine in (0, impact_window] after
every step start (the GRF peaks within ~2 ms of an impact), plus the touchdown point (pre-impact state) and the stop
point:

- ``t`` (n,) walk time [s]; ``t_step`` (n,) time since the step's start [s]; ``step`` (n,) int, 1-based;
  ``kind`` (n,) int8: 0 uniform grid, 1 fine grid, 2 touchdown (pre-impact), 3 stop point
- ``x`` (n, 10) state [q1..q4, q0 (rad), dq (rad/s)]; ``tau`` (n, 4) joint torques [N m]; ``s`` (n, 4) sliding
  variables [1/s]; ``grf`` (n, 2) stance-foot force (x, y) [N] (with the push's couple where it acts)

per step (one row per touchdown; step i's post-impact state is step i+1's t_step = 0 sample):

- ``step_index`` (m,) int; ``step_start`` (m,) [s]; ``touchdown_time`` (m,) walk time [s]; ``step_duration`` (m,) [s]
- ``x_pre`` (m, 10), ``x_post`` (m, 10) (after relabelling); ``impulse`` (m, 2) [N s] on the new stance foot
- ``step_length`` (m,) swing-foot x ahead of the stance foot at touchdown [m]
- ``n_accepted`` (m,), ``n_rejected`` (m,) integration steps in that walking step

scuffs: ``scuff_step`` (k,) int, ``scuff_time`` (k,) walk time, ``scuff_t_step`` (k,), ``scuff_depth`` (k,) [m]
(>= 0), ``scuff_ahead`` (k,) [m] (<= 0)

status: ``status`` (str: completed, fell, lift_off, no_touchdown, early_touchdown, diverged, tripped), ``status_code``
(int, index in ``STATUS``), ``success`` (bool), ``message`` (str), ``t_end`` (walk time of the stop or of the last
touchdown), ``t_step_end``, ``step_end`` (int), ``x_end`` (10,) (state at the stop; post-impact after the last
step), ``detail`` (str: hip, torso_forward, torso_backward, grf, impulse, trip, max_step_time, min_step_time, nan,
underflow, max_steps, or ''), ``detail_value`` (float: the hip height, q0, grf_y, the vertical impulse, the swing
foot's height at a trip, the step time or step size concerned),
``stats`` (dict: accepted, rejected, rhs, jacobian, lu, outputs, events, event_iterations), ``wall_time`` [s] of
the compiled run, ``options`` (dict of the options used).

Build: ``workbench.fastwalk_model`` generates the model's Functions (``model_functions``) and hands them with the
driver to ``workbench.codegen.compile_library`` (one library, ``libfastwalk_model.so``, in its cache). Without a C
compiler (codegen's fallback) ``FastWalk`` raises ``FastWalkUnavailable``: the CVODES engine is the fallback.
"""

from __future__ import annotations

import ctypes
import math
import os
import time
from dataclasses import asdict

import casadi as ca
import numpy as np

from . import layout as L
from .control import Controller, SurfaceGains
from .errors import ParameterError, WorkbenchError
from .fastwalk_model import FLAGS, PREFIX, build_library, model_functions
from .model import Biped
from .options import METHODS, DriverOptions, PushParams, SimOptions, check_walk_inputs
from .results import StepRecords, WalkResult
from .validate import validate_allocation, validate_steps
from .verdict import walk_message

__all__ = ["FastWalk", "FastWalkUnavailable", "model_functions", "STATUS", "SAMPLE_KINDS", "FLAGS"]

#: Status names, indexed by the driver's status code.
STATUS = L.DRIVER_STATUS
#: Names of the sample kinds in ``result["kind"]``.
SAMPLE_KINDS = L.SAMPLE_KINDS
_OPTS = L.DRIVER_OPTIONS
#: what the driver must report from ``fastwalk_layout``
_LAYOUT_CHECK = (L.DRIVER_ABI, L.STATE.size, L.REFERENCE.size, L.GAINS.size, L.EVENTS.size, len(L.DRIVER_OPTIONS),
                 L.PUSH.size, L.COUNTS.size, L.SAMPLE.size, L.STEP.size, L.SCUFF.size, L.INFO.size, L.STATS.size,
                 L.TRACE.size)
_INVALID = -1  # the driver's return code for an out-of-range input
_INT_MAX = 2**31 - 1  # the driver's push step is a C int


class FastWalkUnavailable(WorkbenchError, RuntimeError):
    """The compiled walk cannot be built here (no C compiler, or compilation failed)."""


def _push_vector(push: PushParams | None) -> np.ndarray:
    """The driver's push vector (``layout.PUSH``) of a ``PushParams`` (None: no push)."""
    if push is None:
        return np.zeros(L.PUSH.size)
    if not isinstance(push, PushParams):
        raise ParameterError(f"`push` must be a workbench.options.PushParams or None, got a {type(push).__name__}")
    return np.array([float(getattr(push, n)) for n in L.PUSH.names])


def _vp(a: np.ndarray) -> int:
    return a.ctypes.data


def _q(x):
    return L.STATE.part(x, "q")


def _dq(x):
    return L.STATE.part(x, "dq")


class FastWalk:
    """The compiled hybrid walk of one plant and controller; build once, call ``walk`` many times.

    Built with ``workbench.codegen.compile_library``; raises ``FastWalkUnavailable`` when it cannot be built or
    loaded (no C compiler, a failed build, a library of another layout).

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

    Attributes
    ----------
    plant : Biped
        As given.
    step_time : float
        The gait's step time T (s).
    functions : dict
        ``model_functions(plant, controller)``.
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
    """

    def __init__(self, plant: Biped, controller: Controller, *, cache_dir: str | os.PathLike | None = None,
                 compiler: str | None = None, native: bool = True):
        self.plant = plant
        self.step_time = float(controller.gait.step_time)
        self.functions = model_functions(plant, controller)
        flags = FLAGS + (("-march=native",) if native else ())
        self.flags = flags
        self.library = build_library(self.functions, cache_dir=cache_dir, compiler=compiler, flags=flags)
        if self.library.fallback:
            raise FastWalkUnavailable(f"the compiled walk cannot be built: {self.library.message}; "
                                      "use SimOptions(method='cvodes')")
        self.path, self.compile_time, self.built = self.library.path, self.library.compile_time, not self.library.cached
        try:
            self._lib = ctypes.CDLL(str(self.path))
        except OSError as exc:
            raise FastWalkUnavailable(f"loading {self.path} failed ({exc})") from None
        compiled = self.compiled_layout()
        if compiled != _LAYOUT_CHECK:
            raise FastWalkUnavailable(f"{self.path} was built for the layout {compiled}, need {_LAYOUT_CHECK} "
                                      f"(ABI, NX, NR, NG, NEV, N_OPT and the buffer widths of workbench.layout)")
        run = self._lib.fastwalk_run
        run.restype = ctypes.c_int
        run.argtypes = ([ctypes.c_void_p] * 4 + [ctypes.c_int, ctypes.c_void_p, ctypes.c_int, ctypes.c_void_p,
                                                  ctypes.c_void_p, ctypes.c_int] + [ctypes.c_void_p] * 5
                        + [ctypes.c_int, ctypes.c_void_p, ctypes.c_int])
        self._run = run
        q_d, dq_d, _ = controller.gait.reference(0.0)
        self.x_reference = np.concatenate([np.array(q_d, dtype=float).ravel(), np.array(dq_d, dtype=float).ravel()])

    def compiled_layout(self) -> tuple[int, ...]:
        """The ABI version and sizes the loaded driver was compiled with (``fastwalk_layout``).

        Returns
        -------
        tuple of int
            ``layout.DRIVER_ABI``, then the sizes of the state, reference, gains, events, options and buffers.
        """
        fn = self._lib.fastwalk_layout
        fn.restype, fn.argtypes = ctypes.c_int, [ctypes.c_void_p, ctypes.c_int]
        n = fn(None, 0)
        out = np.zeros(n, dtype=np.intc)
        fn(_vp(out), n)
        return tuple(int(v) for v in out)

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

    def walk(self, gains: SurfaceGains, steps: int = 120, x0=None, push: PushParams | None = None,
             options: SimOptions | None = None, driver: DriverOptions | None = None) -> WalkResult:
        """Walk ``steps`` steps from ``x0`` and return the ``WalkResult``.

        Parameters
        ----------
        gains : SurfaceGains
            The controller's gains (runtime inputs: no rebuild).
        steps : int
            Steps to walk (1 to ``validate.MAX_STEPS``).
        x0 : array_like, optional
            Start state [q, dq] (10); default: the reference at t = 0.
        push : PushParams, optional
            A torso couple during one step.
        options : SimOptions, optional
            The walk's options, shared with the CVODES engine (tolerances, sampling, failure thresholds,
            ``pinned``; ``method`` is ignored: this is the compiled method).
        driver : DriverOptions, optional
            The Rosenbrock integrator's own knobs.

        Returns
        -------
        WalkResult
            The walk; ``result.engine`` holds this engine's diagnostics: ``kind`` per sample (0 grid, 1 fine grid,
            2 touchdown, 3 stop point), ``x_end``, ``t_end``, ``t_step_end``, ``step_end``, ``detail_value``,
            ``stats``, ``n_accepted``/``n_rejected`` per step, ``scuff_ahead``, ``trace``, ``options`` (the
            driver's option vector by name) and ``wall_time`` of the C run.
        """
        options = options or SimOptions()
        driver = driver or DriverOptions()
        if not isinstance(gains, SurfaceGains):
            raise ParameterError(f"`gains` must be a SurfaceGains, got a {type(gains).__name__} "
                                 f"(SurfaceGains.from_vector(v) packs a vector)")
        g = np.ascontiguousarray(gains.as_vector(), dtype=float)
        steps = validate_steps(steps)
        x = self.x_reference.copy() if x0 is None else np.array(x0, dtype=float).ravel().copy()
        if x.size != L.STATE.size:
            raise ParameterError(f"`x0` has {x.size} entries, expected {L.STATE.size} ([q (5), dq (5)])")
        check_walk_inputs(options, self.step_time, push)
        tol = METHODS["compiled"]
        n = options.samples_per_chunk
        opts = {"rtol": options.rtol or tol, "atol": options.atol or tol, "h_init": driver.h_init,
                "h_max": driver.h_max, "h_min": driver.h_min, "dt_out": options.chunk / n,
                "impact_window": options.impact_window, "dt_fine": options.impact_window / n,
                "max_step_time": options.max_step_time_factor * self.step_time,
                "min_step_time": options.min_step_time, "min_hip_height": options.min_hip_height,
                "max_torso_angle": options.max_torso_angle, "pinned": float(options.pinned),
                "step_time": self.step_time, "event_tol": driver.event_tol, "max_steps": float(driver.max_steps),
                "samples": float(driver.samples), "velocity_tol": driver.velocity_tol}
        raw = self._execute(x, g, _push_vector(push), opts, steps, driver.trace)
        return self._to_result(raw, push, options)

    def _to_result(self, out: dict, push: PushParams | None, options: SimOptions) -> WalkResult:
        """The ``WalkResult`` of the driver's buffers (``_result``'s dict)."""
        step = out["step"].astype(int)
        x = out["x"]
        lengths = out["step_length"]
        stance = np.concatenate([[0.0], np.cumsum(lengths)])
        couple = np.zeros(len(step))
        if push is not None:
            on = (step == push.step) & (out["t_step"] >= push.start) & (out["t_step"] < push.start + push.duration)
            couple[on] = push.torque
        k = len(out["touchdown_time"])
        x_pre, x_post = out["x_pre"].reshape(k, L.STATE.size), out["x_post"].reshape(k, L.STATE.size)
        trailing = np.zeros((k, 2))
        if k:
            dqc = np.array(self.plant.impact_map.map(k)(q=_q(x_pre).T, dq=_dq(x_pre).T)["dqc_plus"])
            trailing = L.FLOATING.part(dqc.T, "foot")
        steps = StepRecords(out["touchdown_time"], out["step_duration"], lengths, _q(x_pre), _dq(x_pre),
                            _q(x_post), _dq(x_post), out["impulse"].reshape(k, 2), trailing)
        scuffs = [{"step": int(a), "t_start": float(b), "t_step": float(c), "depth": float(d)}
                  for a, b, c, d in zip(out["scuff_step"], out["scuff_time"], out["scuff_t_step"], out["scuff_depth"])]
        engine = {key: out[key] for key in ("kind", "x_end", "t_end", "t_step_end", "step_end", "detail_value",
                                            "status_code", "stats", "n_accepted", "n_rejected", "scuff_ahead",
                                            "options", "wall_time")}
        if "trace" in out:
            engine["trace"] = out["trace"]
        return WalkResult(out["t"], out["t_step"], step, _q(x), _dq(x), out["tau"], out["s"], out["grf"], couple,
                          stance[np.clip(step - 1, 0, len(stance) - 1)], steps, scuffs, out["status"], out["message"],
                          meta={"method": "compiled", "options": asdict(options)}, wall_time=out["wall_time"],
                          detail=out["detail"], engine=engine)

    def _execute(self, x, g, pv, opts: dict, steps: int, trace: int = 0) -> dict:
        """Allocate the buffers and call the driver (inputs already checked; the driver checks them again)."""
        opt = np.array([opts[k] for k in _OPTS], dtype=float)
        samples, tmax, dt_out = bool(opts["samples"]), opts["max_step_time"], opts["dt_out"]
        fine_span, dt_fine = opts["impact_window"], opts["dt_fine"]
        n_fine = int(math.floor(fine_span / dt_fine + 1e-9)) if fine_span > 0 else 0
        per_step = int(math.floor(tmax / dt_out)) + n_fine + 4
        cap = steps * per_step + 4 if samples else 0
        validate_allocation(f"the sample buffer ({steps} steps of up to {tmax:.4g} s every {dt_out:.4g} s)", cap,
                            L.SAMPLE.size * 8, "walk fewer steps, sample less often, or pass samples=False")
        if cap > np.iinfo(np.intc).max:
            raise ParameterError(f"the sample buffer needs {cap} rows, above the driver's C int limit")
        cap_scuffs = 16 * steps + 16
        sample_buf = np.empty((max(cap, 1), L.SAMPLE.size))
        step_buf = np.zeros((steps, L.STEP.size))
        scuff_buf = np.zeros((cap_scuffs, L.SCUFF.size))
        counts = np.zeros(L.COUNTS.size, dtype=np.intc)
        trace_buf = np.zeros((max(int(trace), 1), L.TRACE.size))
        info = np.zeros(L.INFO.size)
        stats = np.zeros(L.STATS.size, dtype=np.int_)
        x_end = np.zeros(L.STATE.size)
        n_table = (int(math.floor(tmax / dt_out + 1e-9)) + 1 + n_fine) if samples else 0
        table = np.empty((max(n_table, 1), L.REFERENCE.size))  # the reference on the sample grids (the driver fills)
        t0 = time.perf_counter()
        code = self._run(_vp(x), _vp(g), _vp(pv), _vp(opt), steps, _vp(sample_buf), cap, _vp(step_buf),
                         _vp(scuff_buf), cap_scuffs, _vp(counts), _vp(info), _vp(stats), _vp(x_end),
                         _vp(trace_buf) if trace else None, int(trace), _vp(table), n_table)
        wall = time.perf_counter() - t0
        if code == _INVALID:  # the driver's own range check (Python checks first, so this is a bug if reached)
            bad = int(L.INFO.part(info, "value"))
            if bad < len(_OPTS):
                what, value = _OPTS[bad], opt[bad]
            else:
                what, value = ("push", pv.tolist()) if bad == len(_OPTS) + 1 else ("steps or a buffer size", steps)
            raise ParameterError(f"the compiled walk refused `{what}`={value!r} (out of the driver's range)")
        out = self._result(code, sample_buf, step_buf, scuff_buf, counts, info, stats, x_end, wall, opts, pv)
        if trace:
            out["trace"] = trace_buf[:int(L.COUNTS.part(counts, "trace"))].copy()
        return out

    def _result(self, code, sample_buf, step_buf, scuff_buf, counts, info, stats, x_end, wall, opts, pv) -> dict:
        c = L.COUNTS.split(counts)
        n, m, k = int(c["samples"]), int(c["steps"]), int(c["scuffs"])
        # one copy of the filled rows (the buffers are sized for the longest possible walk), then views of it
        smp, stp, scf = (L.SAMPLE.split(sample_buf[:n].copy()), L.STEP.split(step_buf[:m].copy()),
                         L.SCUFF.split(scuff_buf[:k].copy()))
        inf = {key: float(v) for key, v in L.INFO.split(info).items()}
        status = STATUS[code] if 0 <= code < len(STATUS) else f"unknown({code})"
        out = {
            "t": smp["t"], "t_step": smp["t_step"], "step": smp["step"].astype(int),
            "kind": smp["kind"].astype(np.int8), "x": smp["x"], "tau": smp["tau"],
            "s": smp["s"], "grf": smp["grf"],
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
            "wall_time": wall, "options": dict(opts, push=pv.tolist()),
        }
        out["message"] = self._message(out, m, int(inf["samples_dropped"]), int(inf["scuffs_dropped"]))
        return out

    @staticmethod
    def _message(r: dict, m: int, dropped: int, scuffs_dropped: int) -> str:
        o = r["options"]
        limits = {k: o[k] for k in ("min_hip_height", "max_torso_angle", "min_step_time", "max_step_time")}
        extra = []
        if dropped:
            extra.append(f"{dropped} samples dropped (buffer full)")
        if scuffs_dropped:
            extra.append(f"{scuffs_dropped} scuffs not recorded (buffer full)")
        return walk_message(r["status"], r["detail"], t=r["t_end"], step=r["step_end"], t_step=r["t_step_end"],
                            steps_done=m, value=r["detail_value"], options=limits, extra="; ".join(extra))
