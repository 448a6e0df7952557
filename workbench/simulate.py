"""The hybrid walking simulation: single support under the sliding-mode law, rigid impact, relabelling, repeat.

Shaped like ``scipy.integrate.solve_ivp`` with events: a guard with a direction (the swing foot's height crossing
zero going down while the foot is ahead of the stance foot), a result with ``status``, ``message`` and ``success``,
per-step records, and failures returned as data with everything computed up to them.

Two integration paths give the same walk (their touchdown times agree to ~1e-8 s, tested):

``method="compiled"`` (the default): the whole hybrid loop in C (``workbench.fastwalk``: Rodas5P Rosenbrock steps
with the exact Jacobian, event location to 1e-13 s, impact in C), built once per plant and controller through the
hash-keyed build cache. Without a working C compiler the walk falls back to ``"cvodes"`` with one warning.

``method="cvodes"``: CasADi's CVODES (variable-order BDF with the exact Jacobian from AD, suited to
the stiff boundary layer, k/phi ~ 4e3 to 1e5 1/s) over chunks of at most ``chunk`` seconds, each sampled on a
uniform output grid of ``samples_per_chunk`` points. Push start and end, and the step time T (where the reference's
acceleration jumps), are chunk breakpoints, so no discontinuity sits inside an integration interval. The touchdown
is located by safeguarded Newton iterations on the swing foot height (its derivative is the foot's vertical
velocity), re-integrating from the last sample before the crossing, to |dt| < 1e-12 s. Guarantee: CVODES controls
the local error to ``rtol``/``atol`` per step; the impact times converge as the tolerances shrink (tested), and at
the default 1e-10 they agree with a 1e-12 run to 4e-9 s over 10 steps. The guard is checked on the output samples: a
foot that dips below the ground and back up between two samples (1 ms apart, 0.1 ms after touchdown) is missed.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
import warnings
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from . import __version__
from .closed_loop import closed_loop_function, guard_function
from .control import N_GAIN_PARAMS, Controller, SurfaceGains
from .errors import ParameterError
from .gait import Gait
from .model import Biped
from .params import BipedParams, GaitParams, to_dict

__all__ = ["CompiledWalkFallback", "METHODS", "PushParams", "SimOptions", "WalkResult", "StepRecords", "Walker",
           "simulate", "load_config", "STATUSES"]

STATUSES = {
    "completed": "all requested steps were walked",
    "fell": "the hip dropped below `min_hip_height` or the torso passed `max_torso_angle`",
    "lift_off": "the stance foot would have to pull on the ground (vertical GRF or impulse below zero)",
    "early_touchdown": "the swing foot touched down before `min_step_time`",
    "no_touchdown": "the swing foot did not reach the ground ahead within `max_step_time`",
    "tripped": "the swing foot is below the ground ahead of the stance foot without having come down onto it",
    "diverged": "the integrator failed or the state became non-finite",
}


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


@dataclass
class StepRecords:
    """One row per touchdown (numpy arrays)."""

    touchdown_time: np.ndarray  # walk time of the touchdown (s)
    step_time: np.ndarray  # duration of the step (s)
    step_length: np.ndarray  # swing foot x relative to the stance foot at touchdown (m)
    q_minus: np.ndarray  # (K, 5) pre-impact, old labelling
    dq_minus: np.ndarray
    q_plus: np.ndarray  # (K, 5) post-impact, new labelling
    dq_plus: np.ndarray
    impulse: np.ndarray  # (K, 2) on the new stance foot (N s)
    trailing_foot_velocity: np.ndarray  # (K, 2) old stance foot's velocity just after the impact (m/s)

    @classmethod
    def empty(cls) -> StepRecords:
        return cls(np.zeros(0), np.zeros(0), np.zeros(0), *(np.zeros((0, 5)),) * 4, np.zeros((0, 2)),
                   np.zeros((0, 2)))

    def __len__(self) -> int:
        return len(self.touchdown_time)


_SERIES = ("t", "t_step", "step", "q", "dq", "tau", "s", "grf", "couple", "stance_x")


@dataclass
class WalkResult:
    """What a walk computed, up to its end (numpy only).

    Time series (one row per sample): ``t`` walk time, ``t_step`` time since the last touchdown, ``step`` (1-based),
    ``q``/``dq`` (N, 5) in the step's own labelling, ``tau`` (N, 4), ``s`` (N, 4) sliding variables, ``grf`` (N, 2)
    stance-foot force (x, y) on the robot, ``couple`` the torso disturbance, ``stance_x`` world x of the stance foot.
    Samples at a touchdown appear twice: pre-impact (end of a step) and post-impact (start of the next).
    """

    t: np.ndarray
    t_step: np.ndarray
    step: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    tau: np.ndarray
    s: np.ndarray
    grf: np.ndarray
    couple: np.ndarray
    stance_x: np.ndarray
    steps: StepRecords
    scuffs: list = field(default_factory=list)
    status: str = "completed"
    message: str = ""
    meta: dict = field(default_factory=dict)
    wall_time: float = 0.0

    @property
    def success(self) -> bool:
        return self.status == "completed"

    @property
    def steps_completed(self) -> int:
        return len(self.steps)

    def step_slice(self, k: int) -> slice:
        """Samples of step k (1-based)."""
        idx = np.flatnonzero(self.step == k)
        if idx.size == 0:
            raise ParameterError(f"`k`={k} is not a step of this walk (steps 1..{int(self.step.max(initial=0))})")
        return slice(int(idx[0]), int(idx[-1]) + 1)

    def summary(self, last: int = 20) -> dict[str, Any]:
        """Headline numbers; averages over the last ``last`` complete steps."""
        n = self.steps_completed
        out: dict[str, Any] = {"steps_completed": n, "status": self.status, "message": self.message}
        if self.t.size == 0:
            return out
        first = max(1, n - last + 1)
        sel = (self.step >= first) & (self.step <= max(n, 1))
        q0 = np.degrees(self.q[sel, 4])
        out["mean_torso_angle_deg"] = float(np.trapezoid(q0, self.t[sel]) / np.ptp(self.t[sel])) \
            if np.ptp(self.t[sel]) > 0 else float(q0.mean())
        out["torso_angle_range_deg"] = [float(q0.min()), float(q0.max())]
        out["step_time_s"] = float(self.steps.step_time[-1]) if n else None
        out["step_length_m"] = float(self.steps.step_length[-1]) if n else None
        out["mean_speed_m_s"] = float(self.steps.step_length[-last:].sum() / self.steps.step_time[-last:].sum()) \
            if n else None
        out["peak_torque_Nm"] = [float(v) for v in np.abs(self.tau).max(axis=0)]
        fy, fx = self.grf[:, 1], self.grf[:, 0]
        out["peak_grf_vertical_N"] = float(fy.max())
        out["min_grf_vertical_N"] = float(fy.min())
        out["peak_grf_horizontal_N"] = float(np.abs(fx).max())
        pos = fy > 1e-9
        out["required_friction"] = float(np.max(np.abs(fx[pos]) / fy[pos])) if pos.any() else None
        if n:
            out["impulse_vertical_min_Ns"] = float(self.steps.impulse[:, 1].min())
            out["required_friction_impact"] = float(np.max(np.abs(self.steps.impulse[:, 0]) / self.steps.impulse[:, 1]))
            out["trailing_foot_down_at_impact"] = int(np.sum(self.steps.trailing_foot_velocity[:, 1] < 0))
        out["scuffs"] = len(self.scuffs)
        out["pinned"] = bool(self.meta.get("options", {}).get("pinned", False))
        out["lift_off_samples"] = int(np.sum(fy < 0))
        out["wall_time_s"] = round(self.wall_time, 3)
        return out

    def save(self, path: str | Path) -> Path:
        """Write ``path`` (.npz: arrays) and ``path`` with .json (parameters, versions, status, a hash)."""
        path = Path(path).with_suffix(".npz")
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays = {k: getattr(self, k) for k in _SERIES}
        arrays.update({f"steps_{f.name}": getattr(self.steps, f.name) for f in fields(StepRecords)})
        np.savez_compressed(path, **arrays)
        digest = hashlib.sha256()
        for k in sorted(arrays):
            digest.update(k.encode())
            digest.update(np.ascontiguousarray(arrays[k]).tobytes())
        meta = {"status": self.status, "message": self.message, "scuffs": self.scuffs, "wall_time": self.wall_time,
                "meta": self.meta, "sha256": digest.hexdigest(),
                "versions": {"workbench": __version__, "casadi": ca.__version__, "numpy": np.__version__}}
        path.with_suffix(".json").write_text(json.dumps(meta, indent=2, default=_jsonable))
        return path

    @classmethod
    def load(cls, path: str | Path) -> WalkResult:
        path = Path(path).with_suffix(".npz")
        with np.load(path) as data:
            arrays = {k: data[k] for k in data.files}
        meta = json.loads(path.with_suffix(".json").read_text())
        steps = StepRecords(**{f.name: arrays[f"steps_{f.name}"] for f in fields(StepRecords)})
        return cls(**{k: arrays[k] for k in _SERIES}, steps=steps, scuffs=meta["scuffs"], status=meta["status"],
                   message=meta["message"], meta=meta["meta"], wall_time=meta["wall_time"])


def _jsonable(x):
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    raise TypeError(f"not JSON serialisable: {type(x)}")


class Walker:
    """A plant, a controller and compiled integrators, built once and walked many times.

    ``plant``: the simulated biped; ``model``: the controller's estimate (defaults to the plant's parameters);
    ``passive=True`` switches the controller off (zero torques), for checks on the bare plant; ``robust_gain``
    chooses how k is sized from F0 (``Controller``: "eq34", the paper's, or "coupled").
    """

    def __init__(self, plant: BipedParams | None = None, gait: GaitParams | None = None,
                 model: BipedParams | None = None, options: SimOptions | None = None, passive: bool = False,
                 robust_gain: str = "eq34"):
        self.plant_params = plant or BipedParams.paper()
        self.model_params = model or self.plant_params
        self.gait_params = gait or GaitParams.paper()
        self.options = opt = options or SimOptions()
        self.plant = Biped(self.plant_params)
        self.gait = Gait(self.gait_params, self.model_params)
        model_biped = self.plant if self.model_params == self.plant_params else Biped(self.model_params)
        self.controller = Controller(self.gait, model_biped, robust_gain)
        self.passive = passive
        self._fast = None  # the compiled walk, built on first use; False when unavailable
        self.closed_loop = closed_loop_function(self.plant, self.controller, passive)
        self.guard = guard_function(self.plant)
        self._build_integrators(opt)

    def _build_integrators(self, opt: SimOptions) -> None:
        # Time-scaled so one integrator serves any interval: x' = h f(t_a + tau h, x), tau in [0, 1].
        x = ca.SX.sym("x", 10)
        p = ca.SX.sym("p", N_GAIN_PARAMS + 3)  # gains, couple, t_a, h
        tau = ca.SX.sym("tau")
        h = p[N_GAIN_PARAMS + 2]
        xdot = self.closed_loop(p[N_GAIN_PARAMS + 1] + tau * h, x, p[:N_GAIN_PARAMS], p[N_GAIN_PARAMS])[0]
        dae = {"t": tau, "x": x, "p": p, "ode": h * xdot}
        tol = METHODS["cvodes"]
        iopts = {"abstol": opt.atol or tol, "reltol": opt.rtol or tol, "max_num_steps": 200000}
        n = opt.samples_per_chunk
        self._chunk = ca.integrator("walk_chunk", "cvodes", dae, 0.0, np.linspace(0, 1, n + 1)[1:], iopts)
        self._single = ca.integrator("walk_point", "cvodes", dae, 0.0, 1.0, iopts)
        self._outputs = self.closed_loop.map(n)

    # ------------------------------------------------------------------ one walk
    def initial_state(self) -> np.ndarray:
        q_d, dq_d, _ = self.gait.reference(0.0)
        return np.concatenate([np.array(q_d).ravel(), np.array(dq_d).ravel()])

    def walk(self, steps: int = 120, gains: SurfaceGains | None = None, push: PushParams | None = None,
             x0=None, progress=None) -> WalkResult:
        """Walk ``steps`` steps from ``x0`` (default: on the reference at t = 0). ``progress(k, steps)`` is called
        after each touchdown."""
        if not (isinstance(steps, int) and steps >= 1):
            raise ParameterError(f"`steps`={steps!r} must be an integer >= 1")
        gains = gains or SurfaceGains.paper()
        self.controller.check_gains(gains)
        x = self.initial_state() if x0 is None else np.asarray(x0, dtype=float).ravel().copy()
        if x.shape != (10,) or not np.all(np.isfinite(x)):
            raise ParameterError(f"`x0` must be 10 finite numbers [q, dq], got shape {x.shape}")
        started = time.perf_counter()
        method = self.options.method
        fast = self._fast_walk() if method == "compiled" else None
        if fast is not None:
            result = self._compiled_walk(fast, steps, gains, push, x)
            if progress:
                progress(result.steps_completed, steps)
        else:
            method = "cvodes"
            run = _Run(self, gains, push)
            run.go(x, steps, progress)
            result = run.result()
        result.wall_time = time.perf_counter() - started
        result.meta = {
            "plant": to_dict(self.plant_params), "model": to_dict(self.model_params),
            "gait": to_dict(self.gait_params), "gains": gains.to_dict(),
            "push": asdict(push) if push else None, "options": asdict(self.options), "steps_requested": steps,
            "method": method, "passive": self.passive, "robust_gain": self.controller.robust_gain,
        }
        return result


    # ------------------------------------------------------------------ the compiled path
    def _fast_walk(self):
        """The compiled walk (built on first use), or None with one warning when it cannot be built."""
        if self._fast is None:
            from .fastwalk import FastWalk, FastWalkUnavailable

            if self.passive:
                raise ParameterError("`passive` walks run only with SimOptions(method='cvodes')")
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")  # the one warning is ours, below
                    self._fast = FastWalk(self.plant, self.controller)
            except FastWalkUnavailable as err:
                warnings.warn(f"compiled walk unavailable, using CVODES instead (slower, same results): {err}",
                              CompiledWalkFallback, stacklevel=3)
                self._fast = False
        return self._fast or None

    def _compiled_walk(self, fast, steps, gains, push, x) -> WalkResult:
        opt = self.options
        tol = METHODS["compiled"]
        dt_out = opt.chunk / opt.samples_per_chunk
        out = fast.walk(gains, steps, x, push, rtol=opt.rtol or tol, atol=opt.atol or tol, dt_out=dt_out,
                        fine_span=opt.impact_window, dt_fine=opt.impact_window / opt.samples_per_chunk,
                        max_step_time=opt.max_step_time_factor * self.gait.step_time,
                        min_step_time=opt.min_step_time, hip_min=opt.min_hip_height, q0_max=opt.max_torso_angle,
                        pinned=opt.pinned)
        return _result_from_compiled(out, self.plant, push)


class CompiledWalkFallback(RuntimeWarning):
    """The compiled walk could not be built; the CVODES path runs instead."""


def _result_from_compiled(out: dict, plant: Biped, push: PushParams | None) -> WalkResult:
    """WalkResult from ``FastWalk.walk``'s dict (see ``workbench.fastwalk``)."""
    step = out["step"].astype(int)
    x = out["x"]
    lengths = out["step_length"]
    stance = np.concatenate([[0.0], np.cumsum(lengths)])
    couple = np.zeros(len(step))
    if push is not None:
        on = (step == push.step) & (out["t_step"] >= push.start) & (out["t_step"] < push.start + push.duration)
        couple[on] = push.torque
    k = len(out["touchdown_time"])
    x_pre, x_post = out["x_pre"].reshape(k, 10), out["x_post"].reshape(k, 10)
    trailing = np.zeros((k, 2))
    if k:
        dqc = np.array(plant.impact_map.map(k)(x_pre[:, :5].T, x_pre[:, 5:].T)[0])
        trailing = dqc[5:].T
    steps = StepRecords(out["touchdown_time"], out["step_duration"], lengths, x_pre[:, :5], x_pre[:, 5:],
                        x_post[:, :5], x_post[:, 5:], out["impulse"].reshape(k, 2), trailing)
    scuffs = [{"step": int(a), "t_start": float(b), "depth": float(c)}
              for a, b, c in zip(out["scuff_step"], out["scuff_time"], out["scuff_depth"])]
    return WalkResult(out["t"], out["t_step"], step, x[:, :5], x[:, 5:], out["tau"], out["s"], out["grf"], couple,
                      stance[np.clip(step - 1, 0, len(stance) - 1)], steps, scuffs, out["status"], out["message"])


class _Run:
    """The mutable state of one walk (kept out of Walker so walks never share hidden state)."""

    def __init__(self, walker: Walker, gains: SurfaceGains, push: PushParams | None):
        self.w = walker
        self.g = gains.as_vector()
        self.push = push
        self.series: dict[str, list] = {k: [] for k in _SERIES}
        self.steps: dict[str, list] = {f.name: [] for f in fields(StepRecords)}
        self.scuffs: list[dict] = []
        self.status, self.message = "completed", ""
        self.t_walk0 = 0.0
        self.stance_x = 0.0

    # helpers ---------------------------------------------------------------
    def couple_at(self, k: int, t: float) -> float:
        p = self.push
        if p and k == p.step and p.start <= t < p.start + p.duration:
            return p.torque
        return 0.0

    def breakpoints(self, k: int, t_max: float) -> list[float]:
        opt = self.w.options
        # T is a breakpoint: the reference's continuation joins there and its acceleration jumps.
        pts = {0.0, min(opt.impact_window, t_max), t_max, min(self.w.gait.step_time, t_max)}
        pts.update(np.arange(opt.impact_window, t_max, opt.chunk).tolist())
        p = self.push
        if p and k == p.step:
            pts.update(v for v in (p.start, p.start + p.duration) if v < t_max)
        return sorted(pts)

    def integrate(self, x, k, t_a, h, single=False):
        p = np.concatenate([self.g, [self.couple_at(k, t_a), t_a, h]])
        integ = self.w._single if single else self.w._chunk
        return np.array(integ(x0=x, p=p)["xf"])

    def record(self, k, ts, X, couple):
        n = len(ts)
        xdot, tau, s, grf, _ = (np.array(v) for v in self.w.closed_loop.map(n)(ts, X.T, self.g, couple))
        S = self.series
        S["t"].append(self.t_walk0 + ts)
        S["t_step"].append(ts)
        S["step"].append(np.full(n, k))
        S["q"].append(X[:, :5])
        S["dq"].append(X[:, 5:])
        S["tau"].append(tau.T)
        S["s"].append(s.T)
        S["grf"].append(grf.T)
        S["couple"].append(np.full(n, couple))
        S["stance_x"].append(np.full(n, self.stance_x))
        return grf.T

    def fail(self, status, message):
        self.status, self.message = status, message

    # the walk ---------------------------------------------------------------
    def go(self, x, steps, progress):
        for k in range(1, steps + 1):
            x = self.one_step(k, x)
            if x is None:
                return
            if progress:
                progress(k, steps)
        self.message = f"walked {steps} steps in {self.t_walk0:.3f} s"

    def one_step(self, k: int, x: np.ndarray):
        w, opt = self.w, self.w.options
        t_max = opt.max_step_time_factor * w.gait.step_time
        self.record(k, np.array([0.0]), x[None, :], self.couple_at(k, 0.0))
        if self.check_samples(k, np.array([0.0]), x[None, :], self.series["grf"][-1]):
            return None
        bps = self.breakpoints(k, t_max)
        prev_x = x
        scuff = None
        for t_a, t_b in zip(bps[:-1], bps[1:]):
            h = t_b - t_a
            try:
                X = self.integrate(prev_x, k, t_a, h).T
            except RuntimeError as err:
                self.fail("diverged", f"integrator failed in step {k} after t = {t_a:.4f} s: {err}".splitlines()[0])
                return None
            ts = t_a + h * np.linspace(0, 1, opt.samples_per_chunk + 1)[1:]
            height, ahead, _ = (np.array(v).ravel() for v in w.guard.map(len(ts))(X.T))
            ph, pa, _ = (float(v) for v in w.guard(prev_x))
            hs = np.concatenate([[ph], height])
            ah = np.concatenate([[pa], ahead])
            # earliest event among the samples of this chunk
            cross = np.flatnonzero((hs[:-1] > 0) & (hs[1:] <= 0) & (ah[1:] > 0))
            tripped = np.flatnonzero((hs[:-1] <= 0) & (ah[:-1] <= 0) & (hs[1:] < 0) & (ah[1:] > 0))
            i_td = int(cross[0]) if cross.size else None
            i_trip = int(tripped[0]) if tripped.size else None
            n_keep = len(ts) if i_td is None else i_td  # samples strictly before the crossing
            if i_trip is not None and (i_td is None or i_trip < i_td):
                n_keep = i_trip + 1
            couple = self.couple_at(k, t_a)
            if n_keep:
                grf = self.record(k, ts[:n_keep], X[:n_keep], couple)
                scuff = self.track_scuffs(k, ts[:n_keep], height[:n_keep], ahead[:n_keep], scuff)
                if self.check_samples(k, ts[:n_keep], X[:n_keep], grf):
                    return None
            if i_trip is not None and (i_td is None or i_trip < i_td):
                self.fail("tripped", f"step {k}: the swing foot passed the stance foot below the ground "
                          f"(height {height[i_trip]:.4f} m) at t = {self.t_walk0 + ts[i_trip]:.4f} s")
                return None
            if i_td is not None:
                t_lo = t_a if i_td == 0 else ts[i_td - 1]
                x_lo = prev_x if i_td == 0 else X[i_td - 1]
                return self.touchdown(k, t_lo, x_lo, ts[i_td], hs[i_td], hs[i_td + 1])
            prev_x = X[-1]
        self.fail("no_touchdown", f"step {k}: the swing foot did not reach the ground ahead of the stance foot "
                  f"within {t_max:.3f} s (max_step_time_factor = {opt.max_step_time_factor} x T)")
        return None

    def track_scuffs(self, k, ts, height, ahead, scuff):
        for t, hgt, a in zip(ts, height, ahead):
            if hgt < 0 and a <= 0:
                if scuff is None:
                    scuff = {"step": k, "t_start": float(self.t_walk0 + t), "depth": 0.0}
                    self.scuffs.append(scuff)
                scuff["t_end"] = float(self.t_walk0 + t)
                scuff["depth"] = max(scuff["depth"], float(-hgt))
            else:
                scuff = None
        return scuff

    def check_samples(self, k, ts, X, grf) -> bool:
        opt = self.w.options
        bad = ~np.all(np.isfinite(X), axis=1)
        hip_y = self.hip_heights(X[~bad]) if (~bad).any() else np.zeros(0)
        checks = []
        if bad.any():
            i = int(np.argmax(bad))
            checks.append((i, "diverged", f"non-finite state in step {k} at t = {self.t_walk0 + ts[i]:.4f} s"))
        low = np.flatnonzero(hip_y < opt.min_hip_height)
        if low.size:
            i = int(low[0])
            checks.append((i, "fell", f"hip below {opt.min_hip_height} m ({hip_y[i]:.3f} m) at t = "
                           f"{self.t_walk0 + ts[i]:.4f} s, step {k}"))
        tilt = np.flatnonzero(np.abs(X[:, 4]) > opt.max_torso_angle)
        if tilt.size:
            i = int(tilt[0])
            checks.append((i, "fell", f"torso at {math.degrees(X[i, 4]):.1f} deg, beyond +-"
                           f"{math.degrees(opt.max_torso_angle):.0f} deg, at t = {self.t_walk0 + ts[i]:.4f} s, "
                           f"step {k}"))
        if not opt.pinned:
            lift = np.flatnonzero(grf[:, 1] < 0)
            if lift.size:
                i = int(lift[0])
                checks.append((i, "lift_off", f"vertical GRF {grf[i, 1]:.1f} N < 0 at t = {self.t_walk0 + ts[i]:.4f}"
                               f" s, step {k}: a point foot cannot pull on the ground (SimOptions(pinned=True) "
                               f"continues as if pinned)"))
        if not checks:
            return False
        i, status, message = min(checks, key=lambda c: c[0])
        self.truncate_last(len(ts) - 1 - i)
        self.fail(status, message)
        return True

    def hip_heights(self, X):
        hip = self.w.plant.kinematics.map(len(X))(X[:, :5].T)[1]
        return np.array(hip)[1]

    def truncate_last(self, n_drop: int) -> None:
        if n_drop <= 0:
            return
        for key in _SERIES:
            self.series[key][-1] = self.series[key][-1][:-n_drop]

    def locate(self, k, t_lo, x_lo, t_hi, h_lo, h_hi):
        """Touchdown time and state: safeguarded Newton on the foot height, bracket [t_lo, t_hi]."""
        a, b = 0.0, t_hi - t_lo
        ha, hb = h_lo, h_hi
        dt = b * ha / (ha - hb)
        x = x_lo
        for _ in range(40):
            x = self.integrate(x_lo, k, t_lo, dt, single=True).ravel() if dt > 0 else x_lo
            height, _, vy = (float(v) for v in self.w.guard(x))
            if height > 0:
                a, ha = dt, height
            else:
                b, hb = dt, height
            step = -height / vy if vy < 0 else np.inf
            new = dt + step
            if not (a < new < b):
                new = a + (b - a) * ha / (ha - hb)  # regula falsi inside the bracket
            if abs(new - dt) < 1e-13 or b - a < 1e-13:
                break
            dt = new
        return t_lo + dt, x

    def touchdown(self, k, t_lo, x_lo, t_hi, h_lo, h_hi):
        w, opt = self.w, self.w.options
        t_td, x_minus = self.locate(k, t_lo, x_lo, t_hi, h_lo, h_hi)
        grf = self.record(k, np.array([t_td]), x_minus[None, :], self.couple_at(k, t_td))
        if self.check_samples(k, np.array([t_td]), x_minus[None, :], grf):
            return None
        q, dq = x_minus[:5], x_minus[5:]
        q_plus, dq_plus, impulse = (np.array(v).ravel() for v in w.plant.impact(q, dq))
        dqc_plus = np.array(w.plant.impact_map(q, dq)[0]).ravel()
        foot = np.array(w.plant.swing_foot(q, dq)[0]).ravel()
        rec = self.steps
        rec["touchdown_time"].append(self.t_walk0 + t_td)
        rec["step_time"].append(t_td)
        rec["step_length"].append(foot[0])
        rec["q_minus"].append(q)
        rec["dq_minus"].append(dq)
        rec["q_plus"].append(q_plus)
        rec["dq_plus"].append(dq_plus)
        rec["impulse"].append(impulse)
        rec["trailing_foot_velocity"].append(dqc_plus[5:])
        self.t_walk0 += t_td
        self.stance_x += foot[0]
        if t_td < opt.min_step_time:
            self.fail("early_touchdown", f"step {k}: touchdown after only {t_td:.4f} s (< min_step_time = "
                      f"{opt.min_step_time} s) at t = {self.t_walk0:.4f} s")
            return None
        if impulse[1] <= 0 and not opt.pinned:
            self.fail("lift_off", f"step {k}: the impact impulse would pull the new stance foot down "
                      f"(vertical {impulse[1]:.3f} N s) at t = {self.t_walk0:.4f} s")
            return None
        return np.concatenate([q_plus, dq_plus])

    def result(self) -> WalkResult:
        S = {k: (np.concatenate(v) if v else np.zeros((0,))) for k, v in self.series.items()}
        for key, width in (("q", 5), ("dq", 5), ("tau", 4), ("s", 4), ("grf", 2)):
            if S[key].size == 0:
                S[key] = np.zeros((0, width))
        S["step"] = S["step"].astype(int)
        if self.steps["touchdown_time"]:
            steps = StepRecords(**{k: np.array(v) for k, v in self.steps.items()})
        else:
            steps = StepRecords.empty()
        return WalkResult(**S, steps=steps, scuffs=self.scuffs, status=self.status, message=self.message)


def simulate(steps: int = 120, gains: SurfaceGains | None = None, push: PushParams | None = None,
             plant: BipedParams | None = None, gait: GaitParams | None = None, model: BipedParams | None = None,
             options: SimOptions | None = None, x0=None, progress=None) -> WalkResult:
    """Walk the biped ``steps`` steps under the sliding-mode law (see the module docstring for what is guaranteed).

    ``plant`` is the simulated robot, ``model`` the controller's estimate of it (default: exact). ``push`` adds the
    torso disturbance of section 6.1; remember to give the controller a bound, ``SurfaceGains(F0=...)``.
    Failures come back as ``WalkResult.status`` with a message and the data up to them, never as exceptions.
    """
    walker = Walker(plant, gait, model, options)
    return walker.walk(steps, gains, push, x0, progress)


# ---------------------------------------------------------------------- configuration files and the CLI
_CONFIG_SECTIONS = {"plant": BipedParams, "model": BipedParams, "gait": GaitParams, "gains": SurfaceGains,
                    "push": PushParams, "options": SimOptions}


def load_config(path: str | Path) -> dict[str, Any]:
    """Read a TOML walk configuration: top-level ``steps`` and the sections plant, model, gait, gains, push, options
    (each field of the dataclass of that name). Unknown sections or keys are an error."""
    from .errors import ConfigError
    from .params import from_dict

    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        import tomli as tomllib
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as err:
        raise ConfigError(f"cannot read config `{path}`: {err}") from None
    unknown = sorted(set(data) - set(_CONFIG_SECTIONS) - {"steps"})
    if unknown:
        raise ConfigError(f"unknown key(s) {unknown} in `{path}`; known: steps, {', '.join(_CONFIG_SECTIONS)}")
    cfg: dict[str, Any] = {"steps": data.get("steps", 120)}
    for name, cls in _CONFIG_SECTIONS.items():
        if name in data:
            if not isinstance(data[name], dict):
                raise ConfigError(f"`{name}` in `{path}` must be a table ([{name}]), got {data[name]!r}")
            cfg[name] = from_dict(cls, data[name], where=f"[{name}] of {path}")
    return cfg


def add_cli(sub) -> None:
    p = sub.add_parser("simulate", help="walk the biped and print the summary",
                       description="Walk the biped under the sliding-mode law; write the result (npz + json).")
    p.add_argument("--config", help="TOML file: steps and [plant], [model], [gait], [gains], [push], [options]")
    p.add_argument("--steps", type=int, help="number of steps (overrides the config; default 120)")
    p.add_argument("--gains", help="gains JSON (SurfaceGains.to_dict format, e.g. from `workbench tune`)")
    p.add_argument("--push", type=float, metavar="NM", help="push the torso with this couple (N m) in step 4")
    p.add_argument("--F0", type=float, help="the controller's disturbance bound F0 (N m)")
    p.add_argument("--pinned", action="store_true", help="continue as if the stance foot were pinned")
    p.add_argument("--out", default="walk", help="output path stem (default: walk -> walk.npz, walk.json)")
    p.set_defaults(func=_run_cli)


def _run_cli(args) -> int:
    cfg = load_config(args.config) if args.config else {"steps": 120}
    if args.steps is not None:
        cfg["steps"] = args.steps
    if args.gains:
        cfg["gains"] = SurfaceGains.load(args.gains)
    if args.F0 is not None:
        cfg["gains"] = replace(cfg.get("gains") or SurfaceGains.paper(), F0=args.F0)
    if args.push is not None:
        cfg["push"] = replace(cfg.get("push") or PushParams.paper(), torque=args.push)
    if args.pinned:
        cfg["options"] = replace(cfg.get("options") or SimOptions(), pinned=True)

    def progress(k, n):
        if k % 10 == 0 or k == n:
            print(f"  step {k}/{n}", flush=True)

    result = simulate(cfg["steps"], cfg.get("gains"), cfg.get("push"), cfg.get("plant"), cfg.get("gait"),
                      cfg.get("model"), cfg.get("options"), progress=progress)
    path = result.save(args.out)
    print(json.dumps(result.summary(), indent=2))
    print(f"wrote {path} and {path.with_suffix('.json')}")
    return 0 if result.success else 1
