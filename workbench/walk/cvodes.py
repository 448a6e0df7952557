"""The CVODES walk engine: CasADi's CVODES over sampled chunks, every crossing located by re-integration.

CVODES (variable-order BDF with the exact Jacobian from AD, suited to the stiff boundary layer, k/phi ~ 4e3 to 1e5
1/s) runs over chunks of at most ``SimOptions.chunk`` seconds, each sampled on a uniform output grid of
``samples_per_chunk`` points (the first ``impact_window`` after a touchdown 10x finer). The start and end of each
step's push (``Disturbance.push_in``), and the step time T (where the reference's acceleration jumps), are chunk
breakpoints, so no discontinuity sits inside an integration interval. The guard and the stop conditions of
``workbench.core.verdict`` are checked on the samples and each crossing is then located (the touchdown by
safeguarded Newton on the swing foot's height, the others by Illinois on re-integrations from the last sample before
it, to 1e-12 s), so this engine reports the same status, at the same time, as the compiled one. CVODES controls the
local error to ``rtol``/``atol`` per step; at the default 1e-10 the touchdown times agree with a 1e-12 run to 4e-9 s
over 10 steps. A foot that dips below the ground and back up between two samples (1 ms apart, 0.1 ms after
touchdown) is looked for on its vertical velocity (``_Run.hidden_dip``). On rough ground (``Ground``) the foot's
height is measured from the ground under it, and where that ground jumps at the stance foot the passing is located
first (``_Run.passing``; docs/verdicts.md, "Rough ground").

The sampled controller (``SimOptions.control_period`` h): the law is evaluated at the sample instants t = j h of the
step's clock, on the state there and the reference at that time (with the push's couple acting then, which the
measured torso acceleration sees), and its torques are held constant until the next sample: a zero-order hold, the
plant integrated under ``held_loop_function``'s torques. Every sample instant is a breakpoint, so each integration
interval lies inside one hold and the crossings are located exactly as for the continuous law, by re-integration
under the same held torques. At a touchdown the reference's clock resets and the hold restarts: the post-impact
state is sampled at once (t = 0 of the new step) and the grid j h runs from there. The sample phase is thus reset at
every impact, as a controller whose contact switch interrupts it would do, and for two reasons: the torques held
before the impact belong to the old labelling of the legs (the stance and the swing leg exchange), so holding them
across would drive each joint with the other leg's torque; and with the grid tied to the touchdown the step map stays
a function of the post-impact state alone (a free-running grid would add the phase of the samples at the impact as a
state, and the walk would have no periodic orbit in the paper's sense). The recorded ``tau`` is the held torque, the
one applied; ``s`` is the sliding variables of the state at each output sample (between the control samples too).
With ``SimOptions.control_delay`` each sample's torques are applied from the next sample on (``_Run.sample``,
``_Run.restart_hold``).

The module stays whole: the continuous and the sampled law share every breakpoint, crossing search and
re-integration of one walk (``_Run``), which only the integrand and the torques' source tell apart.
"""

from __future__ import annotations

import math
from dataclasses import fields

import casadi as ca
import numpy as np

from workbench.core.layout import FLOATING, GAINS, Q0, STATE
from workbench.core.progress import notify
from workbench.core.verdict import GROUND_TOL, walk_message
from workbench.model.biped import Biped
from workbench.model.closed_loop import closed_loop_function, guard_function, held_loop_function
from workbench.model.control import Controller, SurfaceGains
from workbench.model.impact import RELABEL
from workbench.walk.engine import WalkEngine
from workbench.walk.options import Disturbance, SimOptions
from workbench.walk.results import _SERIES, StepRecords, WalkResult

__all__ = ["CvodesWalk"]

#: Stop conditions checked as a step starts, in this order (a trip needs a scuff first).
_START_CHECKS = ("hip", "torso_forward", "torso_backward", "grf")
#: (status, detail) of each stop event.
_STOP = {"hip": ("fell", "hip"), "torso_forward": ("fell", "torso_forward"),
         "torso_backward": ("fell", "torso_backward"), "grf": ("lift_off", "grf"), "trip": ("tripped", "trip")}


class CvodesWalk(WalkEngine):
    """The CVODES engine of one plant and controller: a ``WalkEngine`` (``walk`` checks the inputs, ``_integrate``
    walks), the tight reference (default rtol = atol = 1e-10); it takes no ``driver``.

    The integrators depend on the tolerances and the samples per chunk; they are built on first use for each
    combination and kept.

    Parameters
    ----------
    plant : Biped
        The simulated robot.
    controller : Controller
        The sliding-mode controller (on its own model of the robot) and its reference gait.
    passive : bool
        Zero torques (the bare plant), for checks of the model.

    Attributes
    ----------
    plant, controller, passive
        As given.
    gait : Gait
        The controller's reference gait.
    closed_loop : casadi.Function
        ``closed_loop(t, x, gains, torso_couple) -> (xdot, tau, s, grf, foot)`` (``workbench.model.closed_loop``).
    guard : casadi.Function
        ``guard(x) -> (height, ahead, descent)``: the swing foot's height, how far it is ahead of the stance foot,
        and its vertical velocity.
    """

    name = "cvodes"
    default_rtol = 1e-10

    def __init__(self, plant: Biped, controller: Controller, *, passive: bool = False):
        super().__init__(plant, controller)
        self.passive = passive
        self.closed_loop = closed_loop_function(plant, controller, passive)
        self.guard = guard_function(plant)
        self._integrators: dict = {}
        self._held: dict = {}
        self._held_loop = None

    def integrators(self, opt: SimOptions):
        """The CVODES integrators for ``opt``'s tolerances and sampling (built once per combination).

        Parameters
        ----------
        opt : SimOptions
            The walk's options.

        Returns
        -------
        tuple
            (chunk integrator with ``samples_per_chunk`` outputs over [0, 1], single-interval integrator), both
            time-scaled: x' = h f(t_a + tau h, x) with p = [gains, couple, t_a, h].
        """
        key = (*self.tolerances(opt), opt.samples_per_chunk)
        if key not in self._integrators:
            # Time-scaled so one integrator serves any interval: x' = h f(t_a + tau h, x), tau in [0, 1].
            x = ca.SX.sym("x", STATE.size)
            p = ca.SX.sym("p", GAINS.size + 3)  # gains, couple, t_a, h
            tau = ca.SX.sym("tau")
            h = p[GAINS.size + 2]
            xdot = self.closed_loop(t=p[GAINS.size + 1] + tau * h, x=x, gains=p[:GAINS.size],
                                    torso_couple=p[GAINS.size])["xdot"]
            dae = {"t": tau, "x": x, "p": p, "ode": h * xdot}
            iopts = {"abstol": key[1], "reltol": key[0], "max_num_steps": 200000}
            n = opt.samples_per_chunk
            self._integrators[key] = (
                ca.integrator("walk_chunk", "cvodes", dae, 0.0, np.linspace(0, 1, n + 1)[1:], iopts),
                ca.integrator("walk_point", "cvodes", dae, 0.0, 1.0, iopts))
        return self._integrators[key]

    @property
    def held_loop(self) -> ca.Function:
        """``held_loop(t, x, gains, torso_couple, tau)``: the plant under held torques (the sampled controller's),
        built on first use (``workbench.model.closed_loop.held_loop_function``)."""
        if self._held_loop is None:
            self._held_loop = held_loop_function(self.plant, self.controller)
        return self._held_loop

    def held_integrator(self, opt: SimOptions, n: int):
        """The CVODES integrator of the sampled controller's hold: the plant under torques held constant.

        Parameters
        ----------
        opt : SimOptions
            The walk's options (the tolerances).
        n : int
            Output samples, uniform over the interval (the last at its end).

        Returns
        -------
        casadi.Function
            Time-scaled as ``integrators``' with p = [gains, couple, t_a, h, tau (4)]; built once per (tolerances,
            n).
        """
        key = (*self.tolerances(opt), n)
        if key not in self._held:
            x = ca.SX.sym("x", STATE.size)
            p = ca.SX.sym("p", GAINS.size + 7)  # gains, couple, t_a, h, tau
            tau = ca.SX.sym("tau")
            h = p[GAINS.size + 2]
            xdot = self.held_loop(t=p[GAINS.size + 1] + tau * h, x=x, gains=p[:GAINS.size],
                                  torso_couple=p[GAINS.size], tau=p[GAINS.size + 3:])["xdot"]
            dae = {"t": tau, "x": x, "p": p, "ode": h * xdot}
            # under held torques the plant is not stiff (the law's k/phi acts only through the samples): Adams with
            # functional iteration, no Jacobian, about 5x cheaper per hold than BDF at the same tolerances
            iopts = {"abstol": key[1], "reltol": key[0], "max_num_steps": 200000,
                     "linear_multistep_method": "adams", "nonlinear_solver_iteration": "functional"}
            self._held[key] = ca.integrator(f"walk_held_{n}", "cvodes", dae, 0.0, np.linspace(0, 1, n + 1)[1:], iopts)
        return self._held[key]

    def _integrate(self, gains: SurfaceGains, steps: int, x0: np.ndarray, disturbance: Disturbance,
                   options: SimOptions, driver=None, *, progress=None) -> WalkResult:
        """The walk on checked inputs (``WalkEngine.walk``); ``progress`` after each touchdown."""
        run = _Run(self, gains, disturbance, options)
        run.go(x0, steps, progress)
        result = run.result()
        result.detail = run.detail
        result.meta = {"method": self.name}
        if options.control_period is not None:
            result.meta["control_period"] = options.control_period
        rise = disturbance.ground.rise[:steps]
        if any(rise):  # rough ground: the rises walked on (``WalkResult.stance_y``); nothing on flat ground
            result.meta["ground"] = list(rise)
        return result


def _q(x):
    return STATE.part(x, "q")


def _dq(x):
    return STATE.part(x, "dq")


class _Run:
    """The mutable state of one walk (kept out of Walker so walks never share hidden state)."""

    def __init__(self, engine: CvodesWalk, gains: SurfaceGains, disturbance: Disturbance, options: SimOptions):
        self.w = engine
        self.opt = options
        self._chunk, self._single = engine.integrators(options)
        self.g = gains.as_vector()
        self.disturbance = disturbance
        self.ground = disturbance.ground
        self.series: dict[str, list] = {k: [] for k in _SERIES}
        self.steps: dict[str, list] = {f.name: [] for f in fields(StepRecords)}
        self.scuffs: list[dict] = []
        self.status, self.detail, self.message = "completed", "", ""
        self.t_walk0 = 0.0
        self.stance_x = 0.0
        self.period = options.control_period  # None: the continuous law
        self.tau_hold = np.zeros(4)  # the sampled controller's held torques (N m)
        self.delay = options.control_delay  # a one-sample delay: each sample's torques applied from the next
        self.tau_next = np.zeros(4)  # with the delay: the command computed at the last sample, applied at the next
        self.sample_times: set = set()  # the current step's sample instants (exact breakpoints)

    # helpers ---------------------------------------------------------------
    def couple_at(self, k: int, t: float) -> float:
        p = self.disturbance.push_in(k)
        if p is not None and p.start <= t < p.start + p.duration:
            return p.torque
        return 0.0

    def levels(self, k: int) -> tuple[float, float]:
        """The ground under step k's swing foot above its stance foot (m): behind, the foothold it left (-rise of step
        k - 1); ahead, the one it is heading for (rise of step k). docs/verdicts.md, "Rough ground"."""
        return -self.ground.at(k - 1), self.ground.at(k)

    def riser(self, k: int) -> bool:
        """Whether the ground jumps where the swing foot passes the stance foot in step k (the levels differ)."""
        return self.levels(k)[0] != self.levels(k)[1]

    def level(self, k: int, ahead):
        """The ground's height under the swing foot at ``ahead`` (m, scalar or array) in step k."""
        behind, front = self.levels(k)
        return front if behind == front else np.where(np.asarray(ahead) > 0, front, behind)

    def breakpoints(self, k: int, t_max: float) -> list[float]:
        opt = self.opt
        # T is a breakpoint: the reference's continuation joins there and its acceleration jumps.
        pts = {0.0, min(opt.impact_window, t_max), t_max, min(self.w.gait.step_time, t_max)}
        pts.update(np.arange(opt.impact_window, t_max, opt.chunk).tolist())
        p = self.disturbance.push_in(k)
        if p is not None:
            pts.update(v for v in (p.start, p.start + p.duration) if v < t_max)
        if self.period is None:
            return sorted(pts)
        # the sampled controller: every sample instant j h a breakpoint (another breakpoint within 1e-12 s of one
        # is dropped, no sliver of an interval)
        samples = self.period * np.arange(int(math.ceil(t_max / self.period)))
        samples = samples[samples < t_max]
        self.sample_times = set(samples.tolist())
        near = np.searchsorted(samples, sorted(pts))
        keep = [v for v, j in zip(sorted(pts), near)
                if not ((j < len(samples) and abs(samples[j] - v) < 1e-12)
                        or (j > 0 and abs(samples[j - 1] - v) < 1e-12))]
        return sorted(set(keep) | self.sample_times | {t_max})

    def outputs_in(self, t_a, h):
        """How many output samples the interval [t_a, t_a + h] gets: ``samples_per_chunk`` for the continuous law;
        for the sampled controller's holds (shorter than a chunk) enough for the output spacing of a chunk (of the
        impact window, inside it), at least one."""
        opt = self.opt
        if self.period is None:
            return opt.samples_per_chunk
        spacing = (opt.impact_window if t_a < opt.impact_window else opt.chunk) / opt.samples_per_chunk
        return int(min(opt.samples_per_chunk, max(1, math.ceil(h / spacing - 1e-9))))

    def law_torques(self, t, x, couple):
        """The sampled controller's command: the law at (t, x), with the couple acting at t.

        The reference is read just after t (``nextafter``): the value that holds over the hold it starts. It differs
        from the value at t only at T, where the reference's acceleration jumps and a sample at T holds the
        continuation's, as the continuous law integrates it from T on."""
        t_ref = np.nextafter(t, np.inf)
        return np.array(self.w.closed_loop(t=t_ref, x=x, gains=self.g, torso_couple=couple)["tau"]).ravel()

    def sample(self, t, x, couple):
        """A sample inside a step: the law's command held from now on (with the delay: the last sample's, and this
        one's kept for the next)."""
        command = self.law_torques(t, x, couple)
        if self.delay:
            self.tau_hold, self.tau_next = self.tau_next, command
        else:
            self.tau_hold = command

    def restart_hold(self, k, x, couple):
        """The hold restarted at the start of step k: the post-impact state sampled at once. With the delay, the
        motors keep the torques they apply through the first period (relabelled to the new legs, as the joints are;
        the first step: the start state's command) and the pending command of the old labelling is dropped."""
        command = self.law_torques(0.0, x, couple)
        self.tau_hold = RELABEL[:4, :4] @ self.tau_hold if (self.delay and k > 1) else command
        self.tau_next = command

    def integrate(self, x, k, t_a, h, single=False, n=None):
        if self.period is not None:  # the sampled controller: the plant under the held torques
            p = np.concatenate([self.g, [self.couple_at(k, t_a), t_a, h], self.tau_hold])
            integ = self.w.held_integrator(self.opt, 1 if single else (n or self.opt.samples_per_chunk))
            return np.array(integ(x0=x, p=p)["xf"])
        p = np.concatenate([self.g, [self.couple_at(k, t_a), t_a, h]])
        integ = self._single if single else self._chunk
        return np.array(integ(x0=x, p=p)["xf"])

    def outputs(self, ts, X, couple):
        """tau, s, grf (arrays, one row per sample) of the closed loop at the samples (the sampled controller's:
        the plant under the held torques)."""
        if self.period is not None:
            out = self.w.held_loop.map(len(ts))(t=ts, x=X.T, gains=self.g, torso_couple=couple, tau=self.tau_hold)
            return tuple(np.array(out[k]).T for k in ("tau", "s", "grf"))
        out = self.w.closed_loop.map(len(ts))(t=ts, x=X.T, gains=self.g, torso_couple=couple)
        tau, s, grf = (np.array(out[k]).T for k in ("tau", "s", "grf"))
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
        opt = self.opt
        return {"min_hip_height": opt.min_hip_height, "max_torso_angle": opt.max_torso_angle,
                "min_step_time": opt.min_step_time,
                "max_step_time": opt.max_step_time_factor * self.w.gait.step_time}

    # the walk ---------------------------------------------------------------
    def go(self, x, steps, progress):
        for k in range(1, steps + 1):
            x = self.one_step(k, x)
            if x is None:
                return
            notify(progress, f"step {k}/{steps} ({self.t_walk0:.3f} s)", k, steps)
        self.message = walk_message("completed", "", t=self.t_walk0, step=steps, t_step=0.0, steps_done=steps)

    def events(self, k, ts, X, couple, grf):
        """Event functions of step k at the samples (rows), each crossing from > 0 to <= 0 when its condition
        starts: height (above the ground under the foot, ``level``), ahead, hip, torso_forward, torso_backward, grf,
        trip (-ahead: passing the stance foot, a trip if below the ground ahead); and foot_y, foot_vy (the foot's
        height above the stance foot and its vertical velocity). See ``workbench.core.verdict``."""
        opt = self.opt
        g = self.w.guard.map(len(ts))(x=X.T)
        foot_y, ahead, descent = (np.array(g[key]).ravel() for key in ("height", "ahead", "descent"))
        hip = self.hip_heights(X)
        return {"height": foot_y - self.level(k, ahead), "foot_y": foot_y, "ahead": ahead,
                "hip": hip - opt.min_hip_height,
                "torso_forward": opt.max_torso_angle - _q(X)[:, Q0],
                "torso_backward": opt.max_torso_angle + _q(X)[:, Q0],
                "grf": grf[:, 1], "trip": -ahead, "foot_vy": descent}

    def event_at(self, kind, k, t, x, couple):
        """One event function at one state (for locating its crossing)."""
        grf = self.outputs(np.array([t]), x[None, :], couple)[2]
        return float(self.events(k, np.array([t]), x[None, :], couple, grf)[kind][0])

    def one_step(self, k: int, x: np.ndarray):
        w, opt = self.w, self.opt
        t_max = opt.max_step_time_factor * w.gait.step_time
        couple0 = self.couple_at(k, 0.0)
        x0 = x[None, :]
        if self.period is not None:  # the hold restarts at the touchdown: the post-impact state sampled at once
            self.restart_hold(k, x, couple0)
        outs = self.outputs(np.array([0.0]), x0, couple0)
        if not (np.all(np.isfinite(x)) and all(np.all(np.isfinite(o)) for o in outs)):
            self.record(k, np.array([0.0]), x0, couple0, outs)
            self.fail("diverged", "nan", k, 0.0)
            return None
        self.record(k, np.array([0.0]), x0, couple0, outs)
        ev0 = self.events(k, np.array([0.0]), x0, couple0, outs[2])
        for kind in _START_CHECKS:
            if kind == "grf" and opt.pinned:
                continue
            if not ev0[kind][0] > 0:  # already violated as the step starts
                self.fail(*_STOP[kind], k, 0.0, self._value(kind, k, ev0, x0, 0))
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
            if t_a > 0 and t_a in self.sample_times:
                self.sample(t_a, prev_x, couple)
            n_out = self.outputs_in(t_a, h)
            try:
                X = self.integrate(prev_x, k, t_a, h, n=n_out).T
            except RuntimeError as err:
                self.fail("diverged", "integrator", k, t_a)
                self.message += f": {str(err).splitlines()[0]}"
                return None
            ts = t_a + h * np.linspace(0, 1, n_out + 1)[1:]
            finite = np.all(np.isfinite(X), axis=1)
            n_ok = int(np.argmin(finite)) if not finite.all() else len(ts)
            outs = self.outputs(ts[:n_ok], X[:n_ok], couple)
            bad_out = ~np.all(np.isfinite(np.hstack(outs)), axis=1) if n_ok else np.zeros(0, bool)
            if bad_out.any():
                n_ok = int(np.argmax(bad_out))
                outs = tuple(o[:n_ok] for o in outs)
            ev = self.events(k, ts[:n_ok], X[:n_ok], couple, outs[2]) if n_ok else None
            skip: set = set()
            while True:
                first, kinds = self.first_crossing(k, prev, ev, n_ok, skip)
                dip = self.hidden_dip(k, prev, ev, ts, X, prev_t, prev_x, n_ok if first is None else first + 1)
                if dip is not None and (first is None or dip[0] <= first):
                    first, kinds, dip_found = dip[0], (kinds if dip[0] == first else []), [dip[1]]
                else:
                    dip_found = []
                if first is None:
                    break
                t_lo = prev_t if first == 0 else ts[first - 1]
                x_lo = prev_x if first == 0 else X[first - 1]
                g_lo = {key: (prev[key] if first == 0 else ev[key][first - 1]) for key in prev}
                g_hi = {key: ev[key][first] for key in ev}
                located = self.locate_all(k, kinds, t_lo, x_lo, ts[first], g_lo, g_hi, couple) + dip_found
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

    def hidden_dip(self, k, prev, ev, ts, X, prev_t, prev_x, n):
        """The first crossing between two samples that the samples do not show (``docs/verdicts.md``): the foot's
        height (or the torso's margin) positive at both but its rate turning from negative to positive between
        them. The minimum is found by Illinois on the rate over re-integrations from the earlier sample; where the
        value there (or on the way) is <= 0, the crossing is located in (t_lo, t_min]. Where the ground jumps at the
        stance foot, an interval in which the foot passes it is left to ``passing``. Returns (sample index,
        (t, kind, x)) or None."""
        if not n:
            return None
        dq0 = np.concatenate([[_dq(prev_x[None, :])[0, Q0]], _dq(X[:n])[:, Q0]])
        rates = {"height": np.concatenate([[prev["foot_vy"]], ev["foot_vy"][:n]]), "torso_forward": -dq0,
                 "torso_backward": dq0}
        best = None
        for kind, rate in rates.items():
            g = np.concatenate([[prev[kind]], ev[kind][:n]])
            dt = np.diff(np.concatenate([[prev_t], ts[:n]]))
            # as the compiled driver's dip_is_shallow: only where an end is within twice its rate's travel of zero
            near = ~((g[:-1] > 2 * np.abs(rate[:-1]) * dt) & (g[1:] > 2 * np.abs(rate[1:]) * dt))
            dips = (g[:-1] > 0) & (g[1:] > 0) & (rate[:-1] < 0) & (rate[1:] > 0) & near
            if kind == "height" and self.riser(k):  # where the ground jumps, the passing's own search (``passing``)
                ahead = np.concatenate([[prev["ahead"]], ev["ahead"][:n]])
                dips &= ~((ahead[:-1] < 0) & (ahead[1:] >= 0))
            cand = np.flatnonzero(dips)
            for j in cand:
                if best is not None and j > best[0]:
                    break
                t_lo, x_lo = (prev_t, prev_x) if j == 0 else (ts[j - 1], X[j - 1])
                found = self._dip_crossing(kind, k, t_lo, x_lo, ts[j] - t_lo, g[j], rate[j], rate[j + 1])
                if found is not None:
                    if best is None or (j, found[0]) < (best[0], best[1][0]):
                        best = (int(j), found)
                    break
        return best

    def _dip_crossing(self, kind, k, t_lo, x_lo, h, g_lo, r_lo, r_hi, a0=0.0):
        """Illinois on the rate of ``kind``'s g over (a0, h] from (t_lo, x_lo) (g_lo, r_lo: at a0); the located
        crossing or None."""
        a, b, side = a0, h, 0
        for _ in range(80):
            dt = (r_lo * b - r_hi * a) / (r_lo - r_hi)
            if not a < dt < b:
                dt = 0.5 * (a + b)
            x = self.integrate(x_lo, k, t_lo, dt, single=True).ravel()
            guard = self.w.guard(x=x)
            if kind == "height":
                g = float(guard["height"]) - float(self.level(k, float(guard["ahead"])))
                r = float(guard["descent"])
            else:
                sign = -1.0 if kind == "torso_forward" else 1.0
                g = self.opt.max_torso_angle + sign * float(x[Q0])
                r = sign * float(_dq(x[None, :])[0, Q0])
            if not g > 0:
                if kind == "height":
                    if not float(guard["ahead"]) > 0:
                        return None  # behind the stance foot: a scuff, not a touchdown
                    t_e, x_e = self.locate(k, t_lo, x_lo, t_lo + dt, g_lo, g, a0=a0)
                else:
                    t_e, x_e = self.locate_event(kind, k, t_lo, x_lo, t_lo + dt, g_lo, g, self.couple_at(k, t_lo))
                return (t_e, kind, x_e)
            if r < 0:
                a, r_lo = dt, r
                if side == -1:
                    r_hi *= 0.5
                side = -1
            else:
                b, r_hi = dt, r
                if side == 1:
                    r_lo *= 0.5
                side = 1
            if b - a < 1e-12:
                return None
        return None

    def first_crossing(self, k, prev, ev, n, skip=()):
        """Index of the first sample at which some event has crossed, and the kinds crossing there (``skip``:
        sample indices whose trip candidate was found above the ground ahead). Where the ground jumps at the
        stance foot (``riser``), every passing is a trip candidate."""
        if not n:
            return None, []
        pinned = self.opt.pinned
        cross = {}
        for kind in ("hip", "torso_forward", "torso_backward", "grf", "trip"):
            if kind == "grf" and pinned:
                continue
            g = np.concatenate([[prev[kind]], ev[kind]])
            cross[kind] = (g[:-1] > 0) & (g[1:] <= 0)
        h = np.concatenate([[prev["height"]], ev["height"]])
        # touchdown (a crossing behind the stance foot is a scuff, tracked on the samples)
        cross["height"] = (h[:-1] > 0) & (h[1:] <= 0) & (ev["ahead"] > 0)
        if "trip" in cross:
            if not self.riser(k):  # on level ground a passing is a trip candidate only next to a sample below it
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
        ground ahead is dropped. Where the ground jumps at the stance foot, the passing is located first
        (``passing``), and a touchdown in the same interval only after it."""
        found = []
        riser = self.riser(k) and "trip" in kinds
        for kind in kinds:
            if riser and kind in ("trip", "height"):
                continue
            if kind == "height":
                t_e, x_e = self.locate(k, t_lo, x_lo, t_hi, g_lo["height"], g_hi["height"])
            else:
                t_e, x_e = self.locate_event(kind, k, t_lo, x_lo, t_hi, g_lo[kind], g_hi[kind], couple)
                if kind == "trip" and not float(self.w.guard(x=x_e)["height"]) < self.levels(k)[1]:
                    continue
            found.append((t_e, kind, x_e))
        if riser:
            found += self.passing(k, t_lo, x_lo, t_hi, g_lo, g_hi, couple)
        return found

    def passing(self, k, t_lo, x_lo, t_hi, g_lo, g_hi, couple):
        """The swing foot passing the stance foot in (t_lo, t_hi] where the ground jumps there (docs/verdicts.md,
        "Rough ground"): located by Illinois on -ahead; below the level ahead it is a trip; above it, the rest of the
        interval is searched for the touchdown (the height's sign change against the level ahead, by ``locate``
        from the passing on) and for a dip below that level (``_dip_crossing``). A list of (t, kind, x), empty when
        the foot passes above the ground ahead and stays above it to t_hi."""
        t_p, x_p = self.locate_event("trip", k, t_lo, x_lo, t_hi, g_lo["trip"], g_hi["trip"], couple)
        guard, front = self.w.guard(x=x_p), self.levels(k)[1]
        foot_y, vy = float(guard["height"]), float(guard["descent"])
        if foot_y < front:
            return [(t_p, "trip", x_p)]
        g_p, a0 = foot_y - front, t_p - t_lo
        if g_hi["height"] <= 0 and g_hi["ahead"] > 0:
            t_e, x_e = self.locate(k, t_lo, x_lo, t_hi, g_p, g_hi["height"], a0=a0)
            return [(t_e, "height", x_e)]
        if g_p > 0 and g_hi["height"] > 0 and vy < 0 < g_hi["foot_vy"]:
            found = self._dip_crossing("height", k, t_lo, x_lo, t_hi - t_lo, g_p, vy, g_hi["foot_vy"], a0=a0)
            return [] if found is None else [found]
        return []

    def stop_or_touchdown(self, k, found, couple):
        """Act on the earliest located crossing."""
        t_e, kind, x_e = min(found, key=lambda f: f[0])
        if kind == "height":
            return self.touchdown(k, t_e, x_e)
        outs = self.outputs(np.array([t_e]), x_e[None, :], couple)
        self.record(k, np.array([t_e]), x_e[None, :], couple, outs)
        ev = self.events(k, np.array([t_e]), x_e[None, :], couple, outs[2])
        self.fail(*_STOP[kind], k, t_e, self._value(kind, k, ev, x_e[None, :], 0))
        return None

    def _value(self, kind, k, ev, X, i):
        """The quantity a stop's message gives (a trip: the foot's height above the ground ahead, negative)."""
        return {"hip": ev["hip"][i], "torso_forward": X[i, Q0], "torso_backward": X[i, Q0], "grf": ev["grf"][i],
                "trip": ev["foot_y"][i] - self.levels(k)[1]}[kind]

    def track_scuffs(self, k, ts, height, ahead, scuff):
        for t, hgt, a in zip(ts, height, ahead):
            if hgt < 0 and a <= 0:
                if scuff is None:
                    scuff = {"step": k, "t_start": float(self.t_walk0 + t), "t_step": float(t), "depth": 0.0}
                    self.scuffs.append(scuff)
                scuff["depth"] = max(scuff["depth"], float(-hgt))
            else:
                scuff = None
        return scuff

    def hip_heights(self, X):
        return np.array(self.w.plant.kinematics.map(len(X))(q=_q(X).T)["hip"])[1]

    def locate(self, k, t_lo, x_lo, t_hi, h_lo, h_hi, a0=0.0):
        """Touchdown time and state: safeguarded Newton on the foot's height above the ground ahead, bracket
        [t_lo + a0, t_hi] (re-integrated from t_lo; h_lo is the height at t_lo + a0)."""
        a, b = a0, t_hi - t_lo
        ha, hb = h_lo, h_hi
        dt = b * ha / (ha - hb) if a == 0 else a + (b - a) * ha / (ha - hb)
        x = x_lo
        front = self.levels(k)[1]
        for _ in range(40):
            x = self.integrate(x_lo, k, t_lo, dt, single=True).ravel() if dt > 0 else x_lo
            g = self.w.guard(x=x)
            height, vy = float(g["height"]) - front, float(g["descent"])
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
        w, opt = self.w, self.opt
        couple = self.couple_at(k, t_td)
        outs = self.outputs(np.array([t_td]), x_minus[None, :], couple)
        self.record(k, np.array([t_td]), x_minus[None, :], couple, outs)
        q, dq = _q(x_minus), _dq(x_minus)
        q_plus, dq_plus, impulse = (np.array(v).ravel() for v in w.plant.impact(q, dq))
        dqc_plus = np.array(w.plant.impact_map(q=q, dq=dq)["dqc_plus"]).ravel()
        foot = np.array(w.plant.swing_foot(q=q, dq=dq)["p"]).ravel()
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
