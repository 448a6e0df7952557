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
the default 1e-10 they agree with a 1e-12 run to 4e-9 s over 10 steps. The guard and the stop conditions
(``workbench.verdict``) are checked on the output samples and each crossing is then located the same way (Illinois
on re-integrations, to 1e-12 s), so both paths report the same status at the same time: a foot that dips below the
ground and back up between two samples (1 ms apart, 0.1 ms after touchdown) is missed.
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
from .layout import FLOATING, Q0, STATE
from .model import Biped
from .options import METHODS, PushParams, SimOptions
from .params import BipedParams, GaitParams, to_dict
from .results import _SERIES, STATUSES, StepRecords, WalkResult
from .validate import validate_steps
from .verdict import GROUND_TOL, walk_message

#: Stop conditions checked as a step starts, in this order (a trip needs a scuff first).
_START_CHECKS = ("hip", "torso_forward", "torso_backward", "grf")
#: (status, detail) of each stop event.
_STOP = {"hip": ("fell", "hip"), "torso_forward": ("fell", "torso_forward"),
         "torso_backward": ("fell", "torso_backward"), "grf": ("lift_off", "grf"), "trip": ("tripped", "trip")}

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
        steps = validate_steps(steps)
        gains = gains or SurfaceGains.paper()
        self.controller.check_gains(gains)
        x = self.initial_state() if x0 is None else np.asarray(x0, dtype=float).ravel().copy()
        if x.shape != (10,) or not np.all(np.isfinite(x)):
            raise ParameterError(f"`x0` must be 10 finite numbers [q, dq], got shape {x.shape}")
        started = time.perf_counter()
        method = self.options.method
        fast = self._fast_walk() if method == "compiled" else None
        if fast is not None:
            result, detail = self._compiled_walk(fast, steps, gains, push, x)
            if progress:
                progress(result.steps_completed, steps)
        else:
            method = "cvodes"
            run = _Run(self, gains, push)
            run.go(x, steps, progress)
            result, detail = run.result(), run.detail
        result.wall_time = time.perf_counter() - started
        result.meta = {
            "plant": to_dict(self.plant_params), "model": to_dict(self.model_params),
            "gait": to_dict(self.gait_params), "gains": gains.to_dict(),
            "push": asdict(push) if push else None, "options": asdict(self.options), "steps_requested": steps,
            "method": method, "passive": self.passive, "robust_gain": self.controller.robust_gain,
            "detail": detail,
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
        return _result_from_compiled(out, self.plant, push), out["detail"]


class CompiledWalkFallback(RuntimeWarning):
    """The compiled walk could not be built; the CVODES path runs instead."""


def _q(x):
    return STATE.part(x, "q")


def _dq(x):
    return STATE.part(x, "dq")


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
        dqc = np.array(plant.impact_map.map(k)(_q(x_pre).T, _dq(x_pre).T)[0])
        trailing = FLOATING.part(dqc.T, "foot")
    steps = StepRecords(out["touchdown_time"], out["step_duration"], lengths, _q(x_pre), _dq(x_pre),
                        _q(x_post), _dq(x_post), out["impulse"].reshape(k, 2), trailing)
    scuffs = [{"step": int(a), "t_start": float(b), "depth": float(c)}
              for a, b, c in zip(out["scuff_step"], out["scuff_time"], out["scuff_depth"])]
    return WalkResult(out["t"], out["t_step"], step, _q(x), _dq(x), out["tau"], out["s"], out["grf"], couple,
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
        self.status, self.detail, self.message = "completed", "", ""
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

    def outputs(self, ts, X, couple):
        """tau, s, grf (arrays, one row per sample) of the closed loop at the samples."""
        _, tau, s, grf, _ = (np.array(v).T for v in self.w.closed_loop.map(len(ts))(ts, X.T, self.g, couple))
        return tau, s, grf

    def record(self, k, ts, X, couple, outs=None):
        n = len(ts)
        if n == 0:
            return
        tau, s, grf = outs if outs is not None else self.outputs(ts, X, couple)
        S = self.series
        S["t"].append(self.t_walk0 + ts)
        S["t_step"].append(ts)
        S["step"].append(np.full(n, k))
        S["q"].append(_q(X))
        S["dq"].append(_dq(X))
        S["tau"].append(tau)
        S["s"].append(s)
        S["grf"].append(grf)
        S["couple"].append(np.full(n, couple))
        S["stance_x"].append(np.full(n, self.stance_x))

    def fail(self, status, detail, k, t_step, value=math.nan):
        self.status, self.detail = status, detail
        self.message = walk_message(status, detail, t=self.t_walk0 + t_step, step=k, t_step=t_step,
                                    steps_done=len(self.steps["touchdown_time"]), value=value,
                                    options=self.limits())

    def limits(self) -> dict:
        opt = self.w.options
        return {"min_hip_height": opt.min_hip_height, "max_torso_angle": opt.max_torso_angle,
                "min_step_time": opt.min_step_time,
                "max_step_time": opt.max_step_time_factor * self.w.gait.step_time}

    # the walk ---------------------------------------------------------------
    def go(self, x, steps, progress):
        for k in range(1, steps + 1):
            x = self.one_step(k, x)
            if x is None:
                return
            if progress:
                progress(k, steps)
        self.message = walk_message("completed", "", t=self.t_walk0, step=steps, t_step=0.0, steps_done=steps)

    def events(self, ts, X, couple, grf):
        """Event functions at the samples (rows), each crossing from > 0 to <= 0 when its condition starts:
        height, ahead, hip, torso_forward, torso_backward, grf, trip (-ahead: the swing foot passing the stance
        foot, a trip if below the ground there; see ``workbench.verdict``)."""
        opt = self.w.options
        height, ahead, _ = (np.array(v).ravel() for v in self.w.guard.map(len(ts))(X.T))
        hip = self.hip_heights(X)
        return {"height": height, "ahead": ahead, "hip": hip - opt.min_hip_height,
                "torso_forward": opt.max_torso_angle - _q(X)[:, Q0],
                "torso_backward": opt.max_torso_angle + _q(X)[:, Q0],
                "grf": grf[:, 1], "trip": -ahead}

    def event_at(self, kind, k, t, x, couple):
        """One event function at one state (for locating its crossing)."""
        grf = self.outputs(np.array([t]), x[None, :], couple)[2]
        return float(self.events(np.array([t]), x[None, :], couple, grf)[kind][0])

    def one_step(self, k: int, x: np.ndarray):
        w, opt = self.w, self.w.options
        t_max = opt.max_step_time_factor * w.gait.step_time
        couple0 = self.couple_at(k, 0.0)
        x0 = x[None, :]
        outs = self.outputs(np.array([0.0]), x0, couple0)
        if not (np.all(np.isfinite(x)) and all(np.all(np.isfinite(o)) for o in outs)):
            self.record(k, np.array([0.0]), x0, couple0, outs)
            self.fail("diverged", "nan", k, 0.0)
            return None
        self.record(k, np.array([0.0]), x0, couple0, outs)
        ev0 = self.events(np.array([0.0]), x0, couple0, outs[2])
        for kind in _START_CHECKS:
            if kind == "grf" and opt.pinned:
                continue
            if not ev0[kind][0] > 0:  # already violated as the step starts
                self.fail(*_STOP[kind], k, 0.0, self._value(kind, ev0, x0, 0))
                return None
        # the new swing foot starts on the ground: armed as from just above (a dip from t_step = 0 is seen)
        prev = {key: v[0] for key, v in ev0.items()}
        if prev["height"] >= -GROUND_TOL:
            prev["height"] = max(prev["height"], np.finfo(float).tiny)
            prev["trip"] = max(prev["height"], -prev["ahead"])
        bps = self.breakpoints(k, t_max)
        prev_x, prev_t = x, 0.0
        scuff = None
        for t_a, t_b in zip(bps[:-1], bps[1:]):
            h = t_b - t_a
            couple = self.couple_at(k, t_a)
            try:
                X = self.integrate(prev_x, k, t_a, h).T
            except RuntimeError as err:
                self.fail("diverged", "integrator", k, t_a)
                self.message += f": {str(err).splitlines()[0]}"
                return None
            ts = t_a + h * np.linspace(0, 1, opt.samples_per_chunk + 1)[1:]
            finite = np.all(np.isfinite(X), axis=1)
            n_ok = int(np.argmin(finite)) if not finite.all() else len(ts)
            outs = self.outputs(ts[:n_ok], X[:n_ok], couple)
            bad_out = ~np.all(np.isfinite(np.hstack(outs)), axis=1) if n_ok else np.zeros(0, bool)
            if bad_out.any():
                n_ok = int(np.argmax(bad_out))
                outs = tuple(o[:n_ok] for o in outs)
            ev = self.events(ts[:n_ok], X[:n_ok], couple, outs[2]) if n_ok else None
            skip: set = set()
            while True:
                first, kinds = self.first_crossing(prev, ev, n_ok, skip)
                if first is None:
                    break
                t_lo = prev_t if first == 0 else ts[first - 1]
                x_lo = prev_x if first == 0 else X[first - 1]
                g_lo = {key: (prev[key] if first == 0 else ev[key][first - 1]) for key in prev}
                g_hi = {key: ev[key][first] for key in ev}
                located = self.locate_all(k, kinds, t_lo, x_lo, ts[first], g_lo, g_hi, couple)
                if located:
                    break
                skip.add(first)  # the foot passed the stance foot above the ground
            if first is None and n_ok < len(ts):  # a NaN before any crossing
                self.record(k, ts[:n_ok], X[:n_ok], couple, outs)
                self.fail("diverged", "nan", k, float(ts[n_ok]))
                return None
            n_keep = n_ok if first is None else first
            self.record(k, ts[:n_keep], X[:n_keep], couple, tuple(o[:n_keep] for o in outs))
            if n_keep:
                scuff = self.track_scuffs(k, ts[:n_keep], ev["height"][:n_keep], ev["ahead"][:n_keep], scuff)
            if first is not None:
                return self.stop_or_touchdown(k, located, couple)
            prev = {key: ev[key][-1] for key in ev}
            prev_x, prev_t = X[-1], ts[-1]
        self.record(k, np.array([t_max]), prev_x[None, :], couple)
        self.fail("no_touchdown", "max_step_time", k, t_max, t_max)
        return None

    def first_crossing(self, prev, ev, n, skip=()):
        """Index of the first sample at which some event has crossed, and the kinds crossing there (``skip``:
        sample indices whose trip candidate was found above the ground)."""
        if not n:
            return None, []
        pinned = self.w.options.pinned
        cross = {}
        for kind in ("hip", "torso_forward", "torso_backward", "grf", "trip"):
            if kind == "grf" and pinned:
                continue
            g = np.concatenate([[prev[kind]], ev[kind]])
            cross[kind] = (g[:-1] > 0) & (g[1:] <= 0)
        h = np.concatenate([[prev["height"]], ev["height"]])
        # touchdown (a crossing behind the stance foot is a scuff, tracked on the samples)
        cross["height"] = (h[:-1] > 0) & (h[1:] <= 0) & (ev["ahead"] > 0)
        if "trip" in cross:  # passing the stance foot is a trip candidate only next to a sample below the ground
            below = h < 0
            cross["trip"] &= below[:-1] | below[1:]
            cross["trip"][list(skip)] = False
        idx = {kind: np.flatnonzero(c) for kind, c in cross.items()}
        firsts = {kind: int(i[0]) for kind, i in idx.items() if i.size}
        if not firsts:
            return None, []
        j = min(firsts.values())
        return j, [kind for kind, i in firsts.items() if i == j]

    def locate_event(self, kind, k, t_lo, x_lo, t_hi, g_lo, g_hi, couple):
        """Time and state where event ``kind`` crosses zero in (t_lo, t_hi]: Illinois on re-integrations from the
        last sample before it, to 1e-12 s (the touchdown uses Newton with the foot's vertical velocity)."""
        a, b, ga, gb = 0.0, t_hi - t_lo, g_lo, g_hi
        x_b = None
        side = 0
        for _ in range(80):
            dt = (ga * b - gb * a) / (ga - gb) if ga != gb else 0.5 * (a + b)
            if not a < dt < b:
                dt = 0.5 * (a + b)
            x = self.integrate(x_lo, k, t_lo, dt, single=True).ravel()
            g = self.event_at(kind, k, t_lo + dt, x, couple)
            if g > 0:
                a, ga = dt, g
                if side == -1:
                    gb *= 0.5
                side = -1
            else:
                b, gb, x_b = dt, g, x
                if side == 1:
                    ga *= 0.5
                side = 1
            if b - a < 1e-12 or g == 0:
                break
        if x_b is None:
            x_b = self.integrate(x_lo, k, t_lo, b, single=True).ravel()
        return t_lo + b, x_b

    def locate_all(self, k, kinds, t_lo, x_lo, t_hi, g_lo, g_hi, couple):
        """Every event crossing in (t_lo, t_hi], located: a list of (t, kind, x); a trip candidate found above the
        ground is dropped."""
        found = []
        for kind in kinds:
            if kind == "height":
                t_e, x_e = self.locate(k, t_lo, x_lo, t_hi, g_lo["height"], g_hi["height"])
            else:
                t_e, x_e = self.locate_event(kind, k, t_lo, x_lo, t_hi, g_lo[kind], g_hi[kind], couple)
                if kind == "trip" and not float(self.w.guard(x_e)[0]) < 0:
                    continue
            found.append((t_e, kind, x_e))
        return found

    def stop_or_touchdown(self, k, found, couple):
        """Act on the earliest located crossing."""
        t_e, kind, x_e = min(found, key=lambda f: f[0])
        if kind == "height":
            return self.touchdown(k, t_e, x_e)
        outs = self.outputs(np.array([t_e]), x_e[None, :], couple)
        self.record(k, np.array([t_e]), x_e[None, :], couple, outs)
        ev = self.events(np.array([t_e]), x_e[None, :], couple, outs[2])
        self.fail(*_STOP[kind], k, t_e, self._value(kind, ev, x_e[None, :], 0))
        return None

    @staticmethod
    def _value(kind, ev, X, i):
        return {"hip": ev["hip"][i], "torso_forward": X[i, 4], "torso_backward": X[i, 4], "grf": ev["grf"][i],
                "trip": ev["height"][i]}[kind]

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

    def hip_heights(self, X):
        hip = self.w.plant.kinematics.map(len(X))(_q(X).T)[1]
        return np.array(hip)[1]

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

    def touchdown(self, k, t_td, x_minus):
        w, opt = self.w, self.w.options
        couple = self.couple_at(k, t_td)
        outs = self.outputs(np.array([t_td]), x_minus[None, :], couple)
        self.record(k, np.array([t_td]), x_minus[None, :], couple, outs)
        q, dq = _q(x_minus), _dq(x_minus)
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
        rec["trailing_foot_velocity"].append(FLOATING.part(dqc_plus, "foot"))
        if t_td < opt.min_step_time:
            self.fail("early_touchdown", "min_step_time", k, t_td, t_td)
        elif not np.all(np.isfinite(impulse)):
            self.fail("diverged", "nan", k, t_td)
        elif impulse[1] <= 0 and not opt.pinned:
            self.fail("lift_off", "impulse", k, t_td, impulse[1])
        self.t_walk0 += t_td
        self.stance_x += foot[0]
        if self.status != "completed":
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
