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

import math
import time
import warnings
from dataclasses import asdict, fields

import casadi as ca
import numpy as np

from .closed_loop import closed_loop_function, guard_function
from .control import N_GAIN_PARAMS, Controller, SurfaceGains
from .errors import ParameterError
from .gait import Gait
from .model import Biped
from .options import METHODS, PushParams, SimOptions
from .params import BipedParams, GaitParams, to_dict
from .results import _SERIES, STATUSES, StepRecords, WalkResult

__all__ = ["CompiledWalkFallback", "METHODS", "PushParams", "SimOptions", "WalkResult", "StepRecords", "Walker",
           "simulate", "load_config", "STATUSES"]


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


def load_config(path):
    """See ``workbench.config.load_config``."""
    from .config import load_config as _load

    return _load(path)
