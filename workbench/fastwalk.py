"""The whole hybrid walk (plant, controller, guard, impact, relabelling) stepped in compiled code.

``FastWalk(plant, controller)`` generates C for the closed loop (``closed_loop_function``'s loop, with the reference
gait as a separate function of the step time), its exact Jacobian (CasADi AD), the event quantities and the impact map
(``model_functions``), compiles it once together with the driver ``csrc/fastwalk_driver.c``
into one shared library (cached on disk, keyed by a hash of all sources, the CasADi version, the compiler and its
flags), and then runs any number of walks with different gains, pushes, start states and step counts: those are
runtime inputs. ``fast_walk(plant, controller, gains, steps, ...)`` does the same with an in-process cache of the
built object per (plant, controller) pair.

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

Hybrid semantics (the same as ``workbench.simulate``):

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
- push: a couple ``magnitude`` (N m, + pitches the torso forward) on the torso while t_step is in [``offset``,
  ``offset`` + ``duration``) of step ``step`` (1-based), and only in that step: if the step ends first, the push
  ends with it (the window of ``workbench.simulate``).
- stop conditions (the rules of ``workbench.verdict``, shared with the CVODES path), located like touchdown
  (crossings at accepted steps; a condition already violated at a step's start stops at once): ``fell`` (hip height
  below ``hip_min`` or |q0| above ``q0_max``), ``lift_off`` (vertical ground force below zero, or a touchdown
  impulse whose vertical component is <= 0, unless ``pinned``), ``tripped`` (the swing foot passes the stance foot,
  ``ahead`` crossing zero upward, while below the ground: watched only while a scuff is in progress, since passing
  is a slow crossing that cannot hide inside a step, unlike the brief dip below the ground ahead), ``no_touchdown``
  (step clock reaches ``max_step_time``), ``early_touchdown`` (a touchdown before ``min_step_time``; that step is
  recorded, with its impact), ``diverged`` (a NaN in the state or in an event value such as the ground force, the
  step size below ``h_min``, or more than ``max_steps`` integration steps in one walking step).
- inputs: every option is range-checked here and again by the driver (which returns -1, reported as a
  ``ParameterError`` naming the option), so no value reaches an integer conversion or a division out of range.

Sampling default: ``dt_out`` = 2 ms (the uniform grid) plus the fine grid ``dt_fine`` = 50 us over the first
``fine_span`` = 3 ms of every step; each sample costs one evaluation of the outputs (about 0.5 us).

Returned dict (plain numpy arrays; n samples, m recorded steps, k scuffs):

samples, on the uniform grid t_step = i dt_out of every step, plus a fine grid j dt_fine in (0, fine_span] after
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

Build: ``_build_library`` hands the generated model and the driver to ``workbench.codegen.compile_library`` (one
library, ``libfastwalk_model.so``, in its cache). Without a C compiler (codegen's fallback) ``FastWalk`` raises
``FastWalkUnavailable``: the Python simulator is the fallback.
"""

from __future__ import annotations

import ctypes
import hashlib
import math
import os
import platform
import time
import warnings
from dataclasses import asdict
from importlib import resources
from pathlib import Path

import casadi as ca
import numpy as np

from . import layout as L
from .closed_loop import closed_loop_expressions
from .codegen import DEFAULT_FLAGS, CodegenFallbackWarning, CompiledLibrary, compile_library
from .control import N_GAIN_PARAMS, Controller, SurfaceGains
from .errors import ParameterError, WorkbenchError
from .model import Biped
from .options import METHODS, DriverOptions, PushParams, SimOptions
from .results import StepRecords, WalkResult
from .validate import validate_allocation, validate_steps
from .verdict import walk_message

__all__ = ["FastWalk", "FastWalkUnavailable", "model_functions", "STATUS", "SAMPLE_KINDS", "FLAGS"]

#: Status names, indexed by the driver's status code.
STATUS = L.DRIVER_STATUS
#: Names of the sample kinds in ``result["kind"]``.
SAMPLE_KINDS = L.SAMPLE_KINDS
#: Compiler flags (``-march=native`` is added when ``native=True``; the CPU then enters the cache key).
FLAGS = DEFAULT_FLAGS + ("-std=c99", "-Wall", "-fno-semantic-interposition", "-fno-math-errno")
_OPTS = L.DRIVER_OPTIONS
#: what the driver must report from ``fastwalk_layout``
_LAYOUT_CHECK = (L.DRIVER_ABI, L.STATE.size, L.REFERENCE.size, L.GAINS.size, L.EVENTS.size, len(L.DRIVER_OPTIONS),
                 L.PUSH.size, L.COUNTS.size, L.SAMPLE.size, L.STEP.size, L.SCUFF.size, L.INFO.size, L.STATS.size,
                 L.TRACE.size)
_PREFIX = "fastwalk_"
_INVALID = -1  # the driver's return code for an out-of-range input
_INT_MAX = 2**31 - 1  # the driver's push step is a C int


class FastWalkUnavailable(WorkbenchError, RuntimeError):
    """The compiled walk cannot be built here (no C compiler, or compilation failed)."""


def model_functions(plant: Biped, controller: Controller) -> dict[str, ca.Function]:
    """The casadi Functions the driver calls (names carry the ``fastwalk_`` prefix), built with common-subexpression
    elimination. The reference gait (eqs 8-22 and their time derivatives: about a third of one evaluation of the
    loop) is a separate Function of the step time; the loop takes its value ``r`` = [q_d, dq_d, ddq_d] (15), so the
    driver evaluates it once per distinct time (the Rosenbrock stages at c = 1 and the next step's base point share
    one) and from a per-walk table on the sample grids (the same times in every step).

    - ``ref(t) -> r`` and ``refd(t) -> (r, rdot)``: rdot = dr/dt = [dq_d, ddq_d, dddq_d]
    - ``rhs(x, r, gains, torso_couple) -> xdot``
    - ``jac(x, r, rdot, gains, torso_couple) -> (xdot, jab, ft, ev, sigma, dsigma)``: everything the driver needs at
      the base point of an integration step, from one evaluation: jab = d ddq / d[q, dq] (5x10), ft = d ddq / dt (the
      top half of d xdot / dx is [0 I], checked here, which the driver's linear solve relies on); ``ev`` as ``evt``;
      sigma = |s| - phi (4) and its rate along xdot (4): the driver ends a step at the predicted zero of sigma, so no
      step straddles a kink of sat(s / phi)
    - ``evt(x, r, gains, torso_couple) -> ev`` = [swing-foot height, ahead, hip height, vertical grf, swing-foot
      vertical velocity]
    - ``out(x, r, gains, torso_couple) -> (tau, s, grf)``
    - ``impact(x) -> (x_plus, impulse)``
    - ``rhs0``, ``jac0``, ``evt0``, ``out0``: the same with the couple fixed at zero (its input ignored), which the
      driver calls whenever the couple is zero. When the plant is the controller's model, ddq is the controller's
      own accelerations [u, ddq0] (+ c D^-1 e5), not the plant's 5x5 solve of [tau, c] - C - G: the same values,
      with about half the Jacobian's and the RHS's operations (a mismatched plant keeps its forward dynamics).
    """
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", 10)
    r = ca.SX.sym("r", 15)
    rd = ca.SX.sym("rdot", 15)
    g = ca.SX.sym("gains", N_GAIN_PARAMS)
    c = ca.SX.sym("torso_couple")
    q_d, dq_d, ddq_d = controller.gait.reference(t)
    ref = ca.vertcat(q_d, dq_d, ddq_d)
    refdot = ca.vertcat(dq_d, ddq_d, ca.jacobian(ddq_d, t))
    xdot, tau, s, grf, foot = closed_loop_expressions(plant, controller, x, r, g, c)
    # couple-free variants (the driver calls them whenever the push's couple is zero: nearly always)
    xdot0, tau0, s0, grf0, foot0 = closed_loop_expressions(plant, controller, x, r, g, None)
    top = ca.jacobian(L.STATE.part(xdot, "q"), x)
    if not (top.is_constant() and np.array_equal(np.array(ca.DM(top)), np.hstack([np.zeros((5, 5)), np.eye(5)]))):
        raise WorkbenchError("closed_loop's xdot[:5] is not dq: the fast walk's linear algebra needs xdot = [dq, ddq]")
    q, dq = L.STATE.part(x, "q"), L.STATE.part(x, "dq")
    hip, _ = plant.hip(q, dq)
    phi = L.GAINS.part(g, "phi")
    ins, names, opts = [x, r, g, c], ["x", "r", "gains", "torso_couple"], {"cse": True}
    q_plus, dq_plus, impulse = plant.impact(q, dq)
    ref, refdot, impulse = (ca.densify(v) for v in (ref, refdot, impulse))
    x_plus = ca.densify(ca.vertcat(q_plus, dq_plus))
    fns = {
        "ref": ca.Function(_PREFIX + "ref", [t], [ref], ["t"], ["r"], opts),
        "refd": ca.Function(_PREFIX + "refd", [t], [ref, refdot], ["t"], ["r", "rdot"], opts),
        "impact": ca.Function(_PREFIX + "impact", [x], [x_plus, impulse], ["x"],
                              ["x_plus", "impulse"], opts),
    }
    for suffix, (xd, tau_, s_, grf_, foot_) in (("", (xdot, tau, s, grf, foot)),
                                                 ("0", (xdot0, tau0, s0, grf0, foot0))):
        ddq = L.STATE.part(xd, "dq")
        jab = ca.densify(ca.jacobian(ddq, x))
        ft = ca.densify(ca.jtimes(ddq, r, rd))
        values = {"height": foot_[1], "ahead": foot_[0], "hip_y": hip[1], "grf_y": grf_[1], "foot_vy": foot_[3]}
        ev = ca.vertcat(*(values[n] for n in L.EVENTS.names))
        # distance of each |s_i| from its boundary layer, and its rate along xdot: predicts the kinks of sat(s/phi)
        sigma = ca.fabs(s_) - phi
        dsigma = ca.sign(s_) * (ca.jtimes(s_, x, xd) + ca.jtimes(s_, r, rd))
        # dense outputs: the driver reads every output as a dense array (the reference has structural zeros)
        xd, tau_, s_, grf_, ev, sigma, dsigma = (ca.densify(v) for v in (xd, tau_, s_, grf_, ev, sigma, dsigma))
        fns["rhs" + suffix] = ca.Function(_PREFIX + "rhs" + suffix, ins, [xd], names, ["xdot"], opts)
        fns["jac" + suffix] = ca.Function(_PREFIX + "jac" + suffix, [x, r, rd, g, c],
                                          [xd, jab, ft, ev, sigma, dsigma],
                                          ["x", "r", "rdot", "gains", "torso_couple"],
                                          ["xdot", "jab", "ft", "ev", "sigma", "dsigma"], opts)
        fns["evt" + suffix] = ca.Function(_PREFIX + "evt" + suffix, ins, [ev], names, ["ev"], opts)
        fns["out" + suffix] = ca.Function(_PREFIX + "out" + suffix, ins, [tau_, s_, grf_], names,
                                          ["tau", "s", "grf"], opts)
    return fns


def _cpu_fingerprint() -> str:
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return platform.processor()
    keep = [ln for ln in text.splitlines() if ln.startswith(("model name", "flags"))][:2]
    return hashlib.sha256("\n".join(keep).encode()).hexdigest()[:16]


def _build_library(functions: dict[str, ca.Function], driver: str, *, cache_dir, compiler: str | None,
                   flags: tuple) -> CompiledLibrary:
    """Generate and compile the model Functions with the driver into one library through ``workbench.codegen``'s
    build cache (keyed by every source, the CasADi version, the compiler and the flags; with ``-march=native`` the
    CPU's fingerprint enters the driver's text, hence the key). Raises ``FastWalkUnavailable`` on a fallback."""
    if "-march=native" in flags:
        driver = f"/* built for cpu {_cpu_fingerprint()} */\n" + driver
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CodegenFallbackWarning)  # the exception below says it once
        lib = compile_library(list(functions.values()), "fastwalk_model",
                              extra_sources=[("fastwalk_driver.c", driver)],
                              extra_headers=[("fastwalk_layout.h", L.driver_header())], cache_dir=cache_dir,
                              compiler=compiler,
                              flags=flags)
    if lib.fallback:
        raise FastWalkUnavailable(f"the compiled walk cannot be built: {lib.message}; use the Python simulator")
    return lib


def _driver_source() -> str:
    return resources.files("workbench").joinpath("csrc", "fastwalk_driver.c").read_text()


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

    Built with ``workbench.codegen.compile_library`` (``cache_dir``, ``compiler``: see there); ``native`` adds
    ``-march=native``. Attributes: ``library`` (the ``CompiledLibrary``), ``path`` (the shared library),
    ``compile_time`` (s, 0 when loaded from the cache), ``built`` (compiled now), ``functions`` (the Functions).
    """

    def __init__(self, plant: Biped, controller: Controller, *, cache_dir: str | os.PathLike | None = None,
                 compiler: str | None = None, native: bool = True):
        self.plant = plant
        self.step_time = float(controller.gait.step_time)
        self.functions = model_functions(plant, controller)
        flags = FLAGS + (("-march=native",) if native else ())
        self.flags = flags
        self.library = _build_library(self.functions, _driver_source(), cache_dir=cache_dir, compiler=compiler,
                                      flags=flags)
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
        """The ABI version and sizes the loaded driver was compiled with (``fastwalk_layout``)."""
        fn = self._lib.fastwalk_layout
        fn.restype, fn.argtypes = ctypes.c_int, [ctypes.c_void_p, ctypes.c_int]
        n = fn(None, 0)
        out = np.zeros(n, dtype=np.intc)
        fn(_vp(out), n)
        return tuple(int(v) for v in out)

    def external(self, name: str) -> ca.Function:
        """One of the compiled model Functions (``rhs``, ``jac``, ``evt``, ``out``, ``impact``), loaded with
        ``casadi.external`` from the walk's library."""
        return self.library.functions[_PREFIX + name]

    def walk(self, gains: SurfaceGains, steps: int = 120, x0=None, push: PushParams | None = None,
             options: SimOptions | None = None, driver: DriverOptions | None = None) -> WalkResult:
        """Walk ``steps`` steps from ``x0`` (default: the reference at t = 0) and return the ``WalkResult``.

        ``options`` are the walk's options, shared with the CVODES engine (tolerances, sampling, failure
        thresholds, ``pinned``; ``method`` is ignored: this is the compiled method); ``driver`` the Rosenbrock
        integrator's own knobs. ``result.engine`` holds this engine's diagnostics: ``kind`` per sample (0 grid,
        1 fine grid, 2 touchdown, 3 stop point), ``x_end``, ``t_end``, ``t_step_end``, ``step_end``,
        ``detail_value``, ``stats``, ``n_accepted``/``n_rejected`` per step, ``scuff_ahead``, ``trace``, ``options``
        (the driver's option vector by name) and ``wall_time`` of the C run.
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
            dqc = np.array(self.plant.impact_map.map(k)(_q(x_pre).T, _dq(x_pre).T)[0])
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
        smp, stp, scf = (L.SAMPLE.split(sample_buf[:n]), L.STEP.split(step_buf[:m]), L.SCUFF.split(scuff_buf[:k]))
        inf = {key: float(v) for key, v in L.INFO.split(info).items()}
        status = STATUS[code] if 0 <= code < len(STATUS) else f"unknown({code})"
        out = {
            "t": smp["t"].copy(), "t_step": smp["t_step"].copy(), "step": smp["step"].astype(int),
            "kind": smp["kind"].astype(np.int8), "x": smp["x"].copy(), "tau": smp["tau"].copy(),
            "s": smp["s"].copy(), "grf": smp["grf"].copy(),
            "step_index": stp["step"].astype(int), "step_start": stp["t_start"].copy(),
            "touchdown_time": stp["t_touchdown"].copy(), "step_duration": stp["duration"].copy(),
            "x_pre": stp["x_pre"].copy(), "x_post": stp["x_post"].copy(), "impulse": stp["impulse"].copy(),
            "step_length": stp["length"].copy(), "n_accepted": stp["n_accepted"].astype(int),
            "n_rejected": stp["n_rejected"].astype(int),
            "scuff_step": scf["step"].astype(int), "scuff_time": scf["t"].copy(), "scuff_t_step": scf["t_step"].copy(),
            "scuff_depth": scf["depth"].copy(), "scuff_ahead": scf["ahead"].copy(),
            "status": status, "status_code": int(code), "success": code == 0,
            "t_end": inf["t"], "t_step_end": inf["t_step"], "step_end": int(inf["step"]), "x_end": x_end.copy(),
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
