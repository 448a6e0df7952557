"""The sliding-mode law in the loop with MuJoCo at a fixed rate: sampled states, held torques, compliant contact.

Every h = 1/``rate`` seconds the loop reads MuJoCo's state, maps it to the workbench's coordinates in the current
labelling (``state.StateMap``), adds the optional sensor noise, evaluates the controller's own law
(``Controller.law``, the CasADi Function the rigid engines integrate, or with ``law_library`` the exported C library
through ctypes, ``law``) at the time since the last touchdown, clips the
torques to +-``torque_max`` (the motors' ``ctrlrange``) and holds them for h (with ``delay``, the torques of the
sample before). MuJoCo steps h in ``ceil(h / timestep)`` equal physics steps; the push (a pure couple on the torso,
``PushParams``) acts on the physics steps inside its window.

A touchdown is the swing foot's contact normal force above ``touchdown_force`` at a sample, with the foot ahead of
the stance foot and armed: its force has been at or below the threshold at some sample of the step (the new swing
foot leaves the ground loaded). Then the legs are relabelled and the reference's clock restarts, as in the rigid
engines, but nothing jumps: the impact is the contact's compliance, spread over the following samples. The walk ends
with the rigid engines' statuses (``workbench.core.verdict``) where they apply, checked at the samples (so located
to within h): ``fell`` (hip below ``min_hip_height``, |q0| beyond ``max_torso_angle``), ``early_touchdown``,
``no_touchdown``, ``diverged`` (a non-finite state, or MuJoCo's own instability warning), and ``lift_off`` (detail
``grf``) when the stance foot has carried no normal force for ``lift_off_time``. ``tripped`` does not apply: the foot
cannot pass below MuJoCo's ground; a swing foot that loads the ground behind the stance foot is a scuff.

The result is a ``WalkResult`` (the same fields, ``summary`` and ``save``): the samples (every
``rate / record_rate``-th, and both sides of every touchdown) in the workbench's coordinates, the applied torques in
the step's labelling, the sliding variables the law computed, the stance foot's contact force (x, y) on the robot,
the push's couple and the stance foot's world x. Per step: ``q_plus`` is ``q_minus`` relabelled (the state does not
jump) and ``impulse`` the new stance foot's contact force integrated over the samples from its arming to
``impact_window`` after the touchdown.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field, fields

import numpy as np

from workbench.core.errors import ParameterError
from workbench.core.layout import Q0, STATE
from workbench.core.progress import notify
from workbench.core.validate import check_bool, check_choice, check_int, check_real, validate_steps
from workbench.core.verdict import walk_message
from workbench.model.biped import Biped
from workbench.model.control import Controller, ControllerOptions, SurfaceGains
from workbench.model.gait import Gait
from workbench.model.params import BipedParams, GaitParams, to_dict
from workbench.walk.mujoco.law import ExportedLaw, FunctionLaw
from workbench.walk.mujoco.mjcf import FEET, INTEGRATORS, ContactParams, biped_mjcf
from workbench.walk.mujoco.state import StateMap, permutation
from workbench.walk.options import PushParams, SimOptions, check_walk_inputs
from workbench.walk.results import StepRecords, WalkResult

__all__ = ["LoopOptions", "MujocoWalk", "simulate_mujoco", "foot_forces", "RATE_MAX"]

#: Fastest control rate (Hz) and smallest physics time step (s) the loop accepts.
RATE_MAX = 1e6
TIMESTEP_MIN = 1e-7


@dataclass(frozen=True)
class LoopOptions:
    """The sampled loop's options; frozen and checked at construction (``ParameterError``).

    Parameters
    ----------
    rate : float
        The control rate 1/h (Hz, in (0, ``RATE_MAX``]): 1000.
    timestep : float
        The longest physics time step (s): MuJoCo steps h in ``ceil(h / timestep)`` equal steps. 1e-4.
    integrator : {"Euler", "RK4", "implicit", "implicitfast"}
        MuJoCo's integrator: ``"implicitfast"``.
    torque_max : float or None
        The motors' limit (N m, > 0): every torque is clipped to +-``torque_max``; None (default): unlimited.
    touchdown_force : float
        The swing foot's contact normal force (N, > 0) above which a sample counts as a touchdown: 50.
    lift_off_time : float
        How long the stance foot may carry no normal force before the walk ends as ``lift_off`` (s, > 0): 0.02.
    noise_q, noise_dq : float
        Standard deviations (rad, rad/s, >= 0) of Gaussian noise added to the measured q and dq: 0.
    seed : int
        The noise's seed (>= 0): 0.
    delay : bool
        Apply each sample's torques one sample late (the first sample's at once): False.
    record_rate : float
        Samples recorded per second (Hz, > 0): every ``round(rate / record_rate)``-th sample (all at lower rates),
        and both sides of every touchdown. 1000.
    contact : ContactParams
        The feet's contact (``mjcf.ContactParams``).
    limits : SimOptions
        Where the walk fails: its ``min_hip_height``, ``max_torso_angle``, ``min_step_time``,
        ``max_step_time_factor`` and ``impact_window`` are read, the rest (the rigid engines' integration options)
        not; ``pinned`` is refused (a MuJoCo foot is never pinned).

    Examples
    --------
    >>> LoopOptions(rate=2000).substeps
    5
    >>> LoopOptions(rate=0)
    Traceback (most recent call last):
    ...
    workbench.core.errors.ParameterError: `rate`=0 Hz must be a finite number in (0, 1e+06] (RATE_MAX)
    """

    rate: float = 1000.0
    timestep: float = 1e-4
    integrator: str = "implicitfast"
    torque_max: float | None = None
    touchdown_force: float = 50.0
    lift_off_time: float = 0.02
    noise_q: float = 0.0
    noise_dq: float = 0.0
    seed: int = 0
    delay: bool = False
    record_rate: float = 1000.0
    contact: ContactParams = field(default_factory=ContactParams)
    limits: SimOptions = field(default_factory=SimOptions)

    def __post_init__(self) -> None:
        s = object.__setattr__
        s(self, "rate", check_real("rate", self.rate, 0.0, RATE_MAX, lo_open=True, unit="Hz", limit="RATE_MAX"))
        s(self, "timestep", check_real("timestep", self.timestep, TIMESTEP_MIN, 0.01, unit="s",
                                       limit="TIMESTEP_MIN"))
        s(self, "integrator", check_choice("integrator", self.integrator, INTEGRATORS))
        s(self, "torque_max", check_real("torque_max", self.torque_max, 0.0, lo_open=True, optional=True,
                                         unit="N m"))
        s(self, "touchdown_force", check_real("touchdown_force", self.touchdown_force, 0.0, lo_open=True, unit="N"))
        s(self, "lift_off_time", check_real("lift_off_time", self.lift_off_time, 0.0, lo_open=True, unit="s"))
        s(self, "noise_q", check_real("noise_q", self.noise_q, 0.0, unit="rad"))
        s(self, "noise_dq", check_real("noise_dq", self.noise_dq, 0.0, unit="rad/s"))
        s(self, "seed", check_int("seed", self.seed, 0))
        s(self, "delay", check_bool("delay", self.delay))
        s(self, "record_rate", check_real("record_rate", self.record_rate, 0.0, lo_open=True, unit="Hz"))
        if not isinstance(self.contact, ContactParams):
            raise ParameterError(f"`contact` must be a ContactParams, got a {type(self.contact).__name__}")
        if not isinstance(self.limits, SimOptions):
            raise ParameterError(f"`limits` must be a SimOptions, got a {type(self.limits).__name__}")
        if self.limits.pinned:
            raise ParameterError("`limits.pinned`=True: a MuJoCo foot is never pinned (it is a point contact); "
                                 "walk it with SimOptions(pinned=False)")

    @property
    def period(self) -> float:
        """h = 1/``rate`` (s)."""
        return 1.0 / self.rate

    @property
    def substeps(self) -> int:
        """Physics steps per sample: ``ceil(h / timestep)``."""
        return max(1, math.ceil(self.period / self.timestep * (1 - 1e-12)))

    @property
    def physics_timestep(self) -> float:
        """MuJoCo's time step: h / ``substeps`` (s)."""
        return self.period / self.substeps


def foot_forces(model, data, foot_geoms) -> np.ndarray:
    """The ground's contact force on each foot, in the world's (x, z), summed over the foot's contacts.

    Parameters
    ----------
    model, data : mujoco.MjModel, mujoco.MjData
        The model and its state (after a step or ``mj_forward``).
    foot_geoms : sequence of int
        The feet's geom ids (leg a, leg b).

    Returns
    -------
    numpy.ndarray
        (2, 3): per foot, [F_x, F_z, normal force] (N); F_z and the normal force >= 0 on flat ground.
    """
    import mujoco

    out = np.zeros((2, 3))
    f6 = np.zeros(6)
    for i in range(data.ncon):
        con = data.contact[i]
        for leg, g in enumerate(foot_geoms):
            if g in (con.geom1, con.geom2):
                mujoco.mj_contactForce(model, data, i, f6)
                frame = np.asarray(con.frame).reshape(3, 3)
                world = frame.T @ f6[:3]  # the force geom1 exerts on geom2, along the frame's rows (normal first)
                sign = 1.0 if g == con.geom2 else -1.0
                out[leg, 0] += sign * world[0]
                out[leg, 1] += sign * world[2]
                out[leg, 2] += f6[0]
    return out


class MujocoWalk:
    """A plant as a MuJoCo model, a controller on its own model, and the sampled loop between them.

    Parameters
    ----------
    plant : BipedParams, optional
        The simulated robot (default: Table I): the MJCF is built from it.
    gait : GaitParams, optional
        The reference gait (default: the paper's).
    model : BipedParams, optional
        The controller's estimate of the plant (default: the plant's).
    controller : ControllerOptions, optional
        The law's variants; ``torso_acceleration="measured"`` is refused (the loop has no accelerometer).
    law_library : str or pathlib.Path, optional
        Evaluate the law with the C library of ``workbench export`` (its folder, built with ``make``) through ctypes
        (``law.ExportedLaw``) instead of the CasADi Function; the controller's model is its run-time input.

    Attributes
    ----------
    plant_params, model_params, gait_params : BipedParams, BipedParams, GaitParams
        As given, defaults filled in.
    controller_options : ControllerOptions
        As given (default filled in).
    controller : Controller
        The sliding-mode law (its ``law`` Function is what the loop evaluates).
    law_library : str, pathlib.Path or None
        As given.
    state_map : StateMap
        The coordinates' maps of the plant.

    Examples
    --------
    >>> w = MujocoWalk()
    >>> r = w.walk(steps=1, options=LoopOptions(rate=500))      # doctest: +SKIP
    """

    def __init__(self, plant: BipedParams | None = None, gait: GaitParams | None = None,
                 model: BipedParams | None = None, controller: ControllerOptions | None = None,
                 law_library=None):
        controller = ControllerOptions() if controller is None else controller
        if not isinstance(controller, ControllerOptions):
            raise ParameterError(f"`controller` must be a ControllerOptions, got a {type(controller).__name__}")
        if controller.torso_acceleration != "model":
            raise ParameterError(f"`torso_acceleration`={controller.torso_acceleration!r}: the MuJoCo loop "
                                 "evaluates the law on sampled states only; use 'model'")
        self.plant_params = plant or BipedParams.paper()
        self.model_params = model or self.plant_params
        self.gait_params = gait or GaitParams.paper()
        self.controller_options = controller
        gait_ = Gait(self.gait_params, self.model_params)
        self.controller = Controller(gait_, Biped(self.model_params), controller.robust_gain, "model")
        self.state_map = StateMap(self.plant_params)
        self.law_library = law_library
        if law_library is not None:  # refused here (missing, another gait) rather than at the first walk
            ExportedLaw(law_library, SurfaceGains.paper().as_vector(), self.model_params, self.gait_params)
        self._models: dict = {}

    def initial_state(self) -> np.ndarray:
        """The reference's state at t = 0 (the rigid engines' default start).

        Returns
        -------
        numpy.ndarray
            (10,) [q, dq].
        """
        q_d, dq_d, _ = self.controller.gait.reference(0.0)
        return np.concatenate([np.array(q_d).ravel(), np.array(dq_d).ravel()])

    def mujoco_model(self, options: LoopOptions):
        """The ``mujoco.MjModel`` of the plant for ``options`` (built once per contact, time step, integrator and
        torque limit).

        Parameters
        ----------
        options : LoopOptions
            The loop's options.

        Returns
        -------
        mujoco.MjModel
            The model.
        """
        from workbench.walk.mujoco import require_mujoco

        mujoco = require_mujoco()
        key = (options.contact, options.physics_timestep, options.integrator, options.torque_max)
        if key not in self._models:
            self._models[key] = mujoco.MjModel.from_xml_string(biped_mjcf(
                self.plant_params, options.contact, timestep=options.physics_timestep,
                integrator=options.integrator, torque_max=options.torque_max))
        return self._models[key]

    def walk(self, steps: int = 120, gains: SurfaceGains | None = None, push: PushParams | None = None,
             x0=None, options: LoopOptions | None = None, progress=None, frames=None) -> WalkResult:
        """Walk ``steps`` steps on MuJoCo from ``x0`` (stance leg a, its foot at the origin).

        Parameters
        ----------
        steps : int
            Steps to walk (1 to ``validate.MAX_STEPS``).
        gains : SurfaceGains, optional
            The law's gains (default: the paper's).
        push : PushParams, optional
            A couple on the torso in one step.
        x0 : array_like, optional
            The start [q, dq] (10); default: the reference at t = 0.
        options : LoopOptions, optional
            The loop's options (default ``LoopOptions()``).
        progress : callable, optional
            A ``workbench.core.progress`` callback, called after each touchdown.
        frames : callable, optional
            ``frames(model, data, t)``, called at each recorded sample (a video's renderer).

        Returns
        -------
        WalkResult
            The walk up to its end, with its ``status``, ``detail`` and ``message``; ``meta["method"]`` is
            ``"mujoco"`` and ``engine`` holds the loop's figures (rate, physics step, law evaluations).

        Raises
        ------
        ParameterError
            An input of the wrong type or out of range.
        SingularMatrixError
            M of eq 31 is singular along the gait for these gains.
        """
        steps = validate_steps(steps)
        gains = SurfaceGains.paper() if gains is None else gains
        if not isinstance(gains, SurfaceGains):
            raise ParameterError(f"`gains` must be a SurfaceGains, got a {type(gains).__name__}")
        options = LoopOptions() if options is None else options
        if not isinstance(options, LoopOptions):
            raise ParameterError(f"`options` must be a LoopOptions, got a {type(options).__name__}")
        check_walk_inputs(options.limits, float(self.controller.gait.step_time), push)
        x = self.initial_state() if x0 is None else np.array(x0, dtype=float).ravel()
        if x.shape != (STATE.size,) or not np.all(np.isfinite(x)):
            raise ParameterError(f"`x0` must be 10 finite numbers [q (5), dq (5)], got shape {x.shape}")
        self.controller.check_gains(gains)
        started = time.perf_counter()
        run = _Run(self, gains, push, options, self.mujoco_model(options))
        run.go(x, steps, progress, frames)
        result = run.result()
        result.wall_time_s = time.perf_counter() - started
        result.meta = {
            "plant": to_dict(self.plant_params), "model": to_dict(self.model_params),
            "gait": to_dict(self.gait_params), "gains": gains.to_dict(), "push": asdict(push) if push else None,
            "options": asdict(options.limits), "loop": _jsonable_options(options), "steps_requested": steps,
            "method": "mujoco", "passive": False, "robust_gain": self.controller.robust_gain,
            "torso_acceleration": "model", "detail": result.detail,
            "law": "casadi" if self.law_library is None else f"C library {self.law_library}"}
        return result


def _jsonable_options(options: LoopOptions) -> dict:
    out = {f.name: getattr(options, f.name) for f in fields(options) if f.name not in ("contact", "limits")}
    out["contact"] = asdict(options.contact)
    out["physics_timestep"] = options.physics_timestep
    out["substeps"] = options.substeps
    return out


def simulate_mujoco(steps: int = 120, gains: SurfaceGains | None = None, push: PushParams | None = None,
                    plant: BipedParams | None = None, gait: GaitParams | None = None,
                    model: BipedParams | None = None, options: LoopOptions | None = None, x0=None, progress=None,
                    controller: ControllerOptions | None = None) -> WalkResult:
    """Walk the biped on MuJoCo under the sampled law: one ``MujocoWalk(...).walk(...)``.

    Parameters
    ----------
    steps, gains, push, x0, options, progress
        As for ``MujocoWalk.walk``.
    plant, gait, model, controller
        As for ``MujocoWalk``.

    Returns
    -------
    WalkResult
        Failures come back as its ``status``, with the samples up to them.
    """
    return MujocoWalk(plant, gait, model, controller).walk(steps, gains, push, x0, options, progress)


class _Run:
    """The mutable state of one MuJoCo walk."""

    def __init__(self, w: MujocoWalk, gains: SurfaceGains, push: PushParams | None, options: LoopOptions, model):
        import mujoco

        self.mj = mujoco
        self.w, self.opt, self.m = w, options, model
        self.d = mujoco.MjData(model)
        self.push = push if push is not None and push.acts else None
        if w.law_library is None:
            self.law = FunctionLaw(w.controller.law, gains.as_vector())
        else:
            self.law = ExportedLaw(w.law_library, gains.as_vector(), w.model_params, w.gait_params)
        self.step_time = float(w.controller.gait.step_time)
        self.rng = np.random.default_rng(options.seed)
        name2id = mujoco.mj_name2id
        self.foot_geom = [name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f) for f in FEET]
        self.foot_site = [name2id(model, mujoco.mjtObj.mjOBJ_SITE, f) for f in FEET]
        self.torso_body = name2id(model, mujoco.mjtObj.mjOBJ_BODY, "torso")
        self.every = max(1, round(options.rate / options.record_rate))
        self.series: dict[str, list] = {k: [] for k in ("t", "t_step", "step", "q", "dq", "tau", "s", "grf",
                                                        "couple", "stance_x")}
        self.steps: dict[str, list] = {f.name: [] for f in fields(StepRecords)}
        self.scuffs: list[dict] = []
        self.status, self.detail, self.message = "completed", "", ""
        self.evaluations = 0

    # --- helpers
    def couple_at(self, k: int, t_step: float) -> float:
        p = self.push
        if p is not None and k == p.step and p.start <= t_step < p.start + p.duration:
            return p.torque
        return 0.0

    def foot_positions(self) -> np.ndarray:
        return self.d.site_xpos[self.foot_site][:, [0, 2]].copy()

    def record(self, t, t_step, k, q, dq, tau, s, grf, couple, stance_x) -> None:
        for key, v in zip(self.series, (t, t_step, k, q, dq, tau, s, grf, couple, stance_x)):
            self.series[key].append(np.array(v, dtype=float))

    def fail(self, status, detail, k, t, t_step, value=math.nan) -> None:
        lim, extra = self.opt.limits, f"MuJoCo loop at {self.opt.rate:g} Hz (checked at the samples)"
        self.status, self.detail = status, detail
        if status == "lift_off":  # the rigid engines' wording hints at `pinned`, which a MuJoCo foot cannot be
            self.message = (f"lift_off: the stance foot carried no normal force for lift_off_time = "
                            f"{self.opt.lift_off_time:g} s at t = {t:.4f} s, step {k} (t_step = {t_step:.4f} s); "
                            f"{extra}")
            return
        self.message = walk_message(
            status, detail, t=t, step=k, t_step=t_step, steps_done=len(self.steps["touchdown_time"]), value=value,
            options={"min_hip_height": lim.min_hip_height, "max_torso_angle": lim.max_torso_angle,
                     "min_step_time": lim.min_step_time,
                     "max_step_time": lim.max_step_time_factor * self.step_time}, extra=extra)

    def evaluate(self, t_step, q, dq):
        """The law at one sample on the measured state: (tau, s)."""
        opt = self.opt
        if opt.noise_q or opt.noise_dq:
            q = q + opt.noise_q * self.rng.standard_normal(5)
            dq = dq + opt.noise_dq * self.rng.standard_normal(5)
        self.evaluations += 1
        return self.law(t_step, q, dq)

    def advance(self, k: int, t_step: float) -> None:
        """MuJoCo over one sample period, the push on the physics steps inside its window."""
        mj, m, d, opt = self.mj, self.m, self.d, self.opt
        n, dt = opt.substeps, opt.physics_timestep
        p = self.push
        if p is None or k != p.step or t_step + opt.period <= p.start or t_step >= p.start + p.duration:
            d.xfrc_applied[self.torso_body, 4] = 0.0
            mj.mj_step(m, d, n)
            return
        for i in range(n):
            d.xfrc_applied[self.torso_body, 4] = self.couple_at(k, t_step + i * dt)
            mj.mj_step(m, d)

    # --- the walk
    def go(self, x0, steps: int, progress, frames) -> None:
        mj, m, d, opt, sm = self.mj, self.m, self.d, self.opt, self.w.state_map
        lim = opt.limits
        h = opt.period
        stance = 0
        d.qpos[:], d.qvel[:] = sm.to_mujoco(STATE.part(x0, "q"), STATE.part(x0, "dq"), stance)
        mj.mj_forward(m, d)
        t, t_step, k, tick = 0.0, 0.0, 1, 0
        armed, off_since, impulse_until = False, None, -1.0
        accum = np.zeros(2)  # the swing foot's force integral since arming
        ctrl_held = None
        tau_rec, s_rec = np.zeros(4), np.zeros(4)
        t_max = lim.max_step_time_factor * self.step_time
        while True:
            P = permutation(stance)
            angles, rates = d.qpos[2:7], d.qvel[2:7]
            q, dq = P @ angles, P @ rates
            feet = self.foot_positions()
            forces = foot_forces(m, d, self.foot_geom)
            swing = 1 - stance
            grf = forces[stance, :2]
            stance_x = feet[stance, 0]
            couple = self.couple_at(k, t_step)
            if not (np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))) or d.warning[
                    mj.mjtWarning.mjWARN_BADQACC].number > 0:
                self.record(t, t_step, k, q, dq, tau_rec, s_rec, grf, couple, stance_x)
                self.fail("diverged", "nan", k, t, t_step)
                return
            hip_z = d.qpos[1] - feet[stance, 1]
            stop = None
            if hip_z < lim.min_hip_height:
                stop = ("fell", "hip", hip_z)
            elif q[Q0] > lim.max_torso_angle:
                stop = ("fell", "torso_forward", q[Q0])
            elif q[Q0] < -lim.max_torso_angle:
                stop = ("fell", "torso_backward", q[Q0])
            if forces[stance, 2] > 0:
                off_since = None
            elif off_since is None:
                off_since = t
            if stop is None and off_since is not None and t - off_since >= opt.lift_off_time:
                stop = ("lift_off", "grf", 0.0)
            if stop is None and t_step >= t_max:
                stop = ("no_touchdown", "max_step_time", t_max)
            if stop is not None:
                self.record(t, t_step, k, q, dq, tau_rec, s_rec, grf, couple, stance_x)
                self.fail(*stop[:2], k, t, t_step, stop[2])
                return
            if t <= impulse_until and len(self.steps["impulse"]):  # the last touchdown's impact window
                self.steps["impulse"][-1] = self.steps["impulse"][-1] + grf * h
            swing_n = forces[swing, 2]
            ahead = feet[swing, 0] - stance_x
            if armed:
                accum = accum + forces[swing, :2] * h
            elif swing_n <= opt.touchdown_force:
                armed = True
            if armed and swing_n > opt.touchdown_force and ahead <= 0:
                self.scuff(k, t, t_step, feet[swing, 1] - feet[stance, 1])
            elif armed and swing_n > opt.touchdown_force:
                self.record(t, t_step, k, q, dq, tau_rec, s_rec, grf, couple, stance_x)
                self.touchdown(k, t, t_step, q, dq, ahead, accum, stance)
                impulse_until = t + lim.impact_window
                if t_step < lim.min_step_time:
                    self.fail("early_touchdown", "min_step_time", k, t, t_step, t_step)
                    return
                notify(progress, f"step {k}/{steps} ({t:.3f} s)", k, steps)
                if k == steps:
                    self.message = walk_message("completed", "", t=t, step=k, t_step=0.0, steps_done=k,
                                                extra=f"MuJoCo loop at {opt.rate:g} Hz")
                    return
                stance, k, t_step, armed, accum, off_since = swing, k + 1, 0.0, False, np.zeros(2), None
                P = permutation(stance)
                q, dq = P @ angles, P @ rates
                grf, stance_x = forces[stance, :2], feet[stance, 0]
                couple = self.couple_at(k, t_step)
            tau, s_rec = self.evaluate(t_step, q, dq)
            ctrl = np.clip(self.w.state_map.controls(tau, stance), *self._range())
            applied = ctrl if (ctrl_held is None or not opt.delay) else ctrl_held
            ctrl_held = ctrl
            d.ctrl[:] = applied
            tau_rec = P[:4, 1:] @ applied  # the controls as tau1..tau4 of this labelling (P [0, ctrl])
            if tick % self.every == 0 or t_step == 0.0:
                self.record(t, t_step, k, q, dq, tau_rec, s_rec, grf, couple, stance_x)
                if frames is not None:
                    frames(m, d, t)
            self.advance(k, t_step)
            tick += 1
            t = tick * h
            t_step += h

    def _range(self) -> tuple[float, float]:
        tm = self.opt.torque_max
        return (-np.inf, np.inf) if tm is None else (-tm, tm)

    def scuff(self, k, t, t_step, depth) -> None:
        last = self.scuffs[-1] if self.scuffs else None
        if last is not None and last["step"] == k and t - last["_t_last"] <= 1.5 * self.opt.period:
            last["depth"] = max(last["depth"], float(-depth))
            last["_t_last"] = t
            return
        self.scuffs.append({"step": k, "t_start": float(t), "t_step": float(t_step), "depth": float(max(-depth, 0.0)),
                            "_t_last": t})

    def touchdown(self, k, t, t_step, q, dq, ahead, accum, stance) -> None:
        import mujoco

        rec = self.steps
        q_plus, dq_plus = (permutation(1 - stance) @ permutation(stance).T @ v for v in (q, dq))
        vel = np.zeros(6)
        mujoco.mj_objectVelocity(self.m, self.d, mujoco.mjtObj.mjOBJ_SITE, self.foot_site[stance], vel, 0)
        rec["touchdown_time"].append(t)
        rec["step_time"].append(t_step)
        rec["step_length"].append(ahead)
        rec["q_minus"].append(q)
        rec["dq_minus"].append(dq)
        rec["q_plus"].append(q_plus)
        rec["dq_plus"].append(dq_plus)
        rec["impulse"].append(accum.copy())
        rec["trailing_foot_velocity"].append(vel[[3, 5]])

    def result(self) -> WalkResult:
        # one row per sample (step); the shapes of an empty walk's arrays from the rows' widths
        widths = {"q": (5,), "dq": (5,), "tau": (4,), "s": (4,), "grf": (2,)}
        S = {k: np.asarray(v, dtype=float).reshape((len(v), *widths.get(k, ()))) for k, v in self.series.items()}
        S["step"] = S["step"].astype(int)
        empty = StepRecords.empty()
        steps = StepRecords(**{k: np.asarray(v, dtype=float).reshape((len(v), *getattr(empty, k).shape[1:]))
                               for k, v in self.steps.items()})
        scuffs = [{k: v for k, v in s.items() if not k.startswith("_")} for s in self.scuffs]
        return WalkResult(**S, steps=steps, scuffs=scuffs, status=self.status, message=self.message,
                          detail=self.detail, engine={"rate_hz": self.opt.rate, "physics_timestep_s":
                                                      self.opt.physics_timestep, "substeps": self.opt.substeps,
                                                      "law_evaluations": self.evaluations, "t_end": float(
                                                          self.series["t"][-1]) if self.series["t"] else 0.0})
