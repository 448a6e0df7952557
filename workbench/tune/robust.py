"""The robust tuner: Ipopt over all 21 gains for the largest torso push every scenario survives within the limits.

Criterion: maximise the push magnitude P (N m) such that every scenario's walk stays inside the physical limits at
every sample (stance F_y >= ``grf_min``, |F_x| <= ``mu`` F_y, |tau_i| <= ``torque_max``, |det M| >= ``det_M_min``,
the swing foot ``clearance`` above the ground as it passes the stance foot, and coming down to its foothold with a
``landing`` margin) and at every touchdown (a vertical
impulse >= ``impulse_min``), with the nominal cycle's multipliers inside ``max_radius``. Why this and not an
expected value: a builder sizes actuators for the worst case they must survive, and a push magnitude is a number
they can read against their robot (the frontier figure turns it into the torque an actuator needs). The scenarios:

- ``cycle``: one step of the nominal cycle from its fixed point x*(g); ``start``: the first ``start_steps`` steps
  from the reference start (the largest reaching phases of an undisturbed walk).
- ``push``: from x*(g), the first step pushed by sign * P for ``push_duration`` at each of ``onsets``, then
  ``steps_after`` steps: the push, the reaching phase it causes and the touchdowns after it.
- ``plant``: from the reference start (as the model-error Monte Carlo), ``plant_steps`` steps of ``plants`` seeded
  plants, each of the nine masses, COM distances
  and central inertias off the controller's model by a factor uniform in [1 - ``plant_spread``, 1 + spread].
- ``ground``: from x*(g), the first foothold ``ground_rises`` higher (or lower), then ``ground_steps`` - 1 steps.

Derivatives (no finite differences of whole walks): every scenario is walked by the variational driver
(``StepMap.walk`` with its disturbance, couple window and plant), which gives Phi(t) = dx(t)/d[x(0), gains,
couple] at every sample. The start state's dependence on the gains, dx*/dg = (I - P_x)^-1 P_g, is exact; across
touchdowns the steps' exact Jacobians are chained; the push's own column gives d/dP. A constraint's gradient at a
sample is c_x dx/dw + c_g (+ c_couple inside the push), c_x, c_g and c_couple by CasADi AD of the law's torques and
forces on the scenario's plant. The multipliers' moduli are differenced along the cycle's tangent (as the orbital
tuner, ``workbench.tune.orbital``).

What is not smooth and how it is handled:

- the max over scenarios: none is formed; each scenario's limits are separate constraints (an epigraph in P);
- the max over a walk's samples: each (scenario, limit) pair is the Kreisselmeier-Steinhauser bound of its
  samples (``RobustOptions.smoothing``), a smooth function below the worst sample whose gradient is the
  softmax-weighted sum of the samples' exact gradients (the worst sample's alone jumps where the worst sample
  does, and an L-BFGS Ipopt stalls on those kinks);
- the boundary layer sat(s/phi) is C0 at |s| = phi: its one-sided derivatives are exact on either side and the
  kinks are measure-zero along a walk, so the worst-sample values stay piecewise smooth;
- a walk that falls has no value: the constraint callback refuses the point (an evaluation error, which Ipopt's
  line search answers by cutting the step back). A start at which any scenario falls is skipped with the reason; a
  stage whose start has a falling plant is not solved, and the spread's step is halved towards the last stage
  reached (twice at most).

The module stays whole: the scenarios, the cached evaluation and the multi-start search share one set of walks per
iterate, and the options and results are the search's interface.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import casadi as ca
import numpy as np

from workbench.core import layout as L
from workbench.core.errors import ParameterError
from workbench.core.progress import notify
from workbench.core.result import Result
from workbench.core.validate import check_choice, check_int, check_real
from workbench.model.control import SurfaceGains, surface_coupling
from workbench.stability.orbit import FloquetResult, OrbitError, StepMap
from workbench.tune.gains_result import GainsResult
from workbench.tune.options import SEED_MAX, STARTS_MAX, TuneBounds
from workbench.tune.orbital import _IterationCallback, _walker_spec
from workbench.walk.walker import Walker

__all__ = ["RobustOptions", "RobustStart", "RobustResult", "Scenario", "scenarios", "tune_robust", "CONSTRAINTS"]

#: the path constraints of every scenario (c >= 0), in order, and the scale each is divided by for Ipopt
CONSTRAINTS = ("grf_min", "friction", "torque_1", "torque_2", "torque_3", "torque_4", "det_M", "clearance",
               "landing", "impulse")
_SCALE = np.array([100.0, 100.0, 100.0, 100.0, 100.0, 100.0, 1.0, 0.01, 0.01, 1.0])
#: the half-width (m of ``ahead``) of the bump over which the swing foot must clear the ground as it passes the
#: stance foot (where a foot still below the ground trips)
_PASSING = 0.05
#: the width (m of ``ahead``) of the smooth step that turns the landing margin on once the swing foot is ahead
_AHEAD = 0.01
_NLIMITS = 8  # the limits' vector of the compiled constraints (``_path_functions``)
_NPATH = len(CONSTRAINTS) - 1  # the limits at the samples; the last, the touchdown impulse, at the touchdowns
_NG = L.GAINS.size
_NW = _NG + 1  # the gains and p = P / P_UNIT
#: the push variable's unit (N m): Ipopt sees P / P_UNIT ~ 1
P_UNIT = 100.0
#: the constraints of a scenario that falls (and every constraint of a point without a cycle), in scaled units, in
#: the records; Ipopt never sees them (its callback refuses such a point: a NaN reaching Ipopt outside a line
#: search stops it with Invalid_Number_Detected)
FAILED = -10.0
#: samples whose KS weight is below this (for every limit) are left out of the gradient
_KS_NEGLIGIBLE = 1e-9
_T_TOL = 1e-9  # s: a sample's time within this of a push's end is at that end (the grid's rounding)
_CHUNK = 32  # samples per mapped call of the constraints' Jacobians
#: the largest total violation (scaled) that counts as feasible
_FEASIBLE = 1e-6


def _violation(c) -> float:
    """The total violation of c >= 0."""
    return float(np.sum(np.maximum(0.0, -np.asarray(c))))


#: a multiplier above this (per unit of P / P_UNIT) marks a constraint or bound as active
_ACTIVE = 1e-3
#: ... and its value (scaled) below this: 5 N, 5 N m, 0.5 mm, 0.05 N s, 0.05 of a multiplier's modulus
_NEAR = 0.05
#: Ipopt's statuses that count as converged
_CONVERGED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
_TOP = 4  # the largest multipliers kept inside max_radius
#: a random start multiplies each gain by exp(U(-RANDOM_SPREAD, RANDOM_SPREAD)), redrawn up to DRAWS times
RANDOM_SPREAD, DRAWS = math.log(1.3), 20


@dataclass(frozen=True)
class RobustOptions:
    """The robust tuner's settings, checked at construction (``ParameterError``).

    Attributes
    ----------
    onsets : tuple of float
        The push scenarios' onsets in the step (s), each pushed forward and backward (``signs``).
    signs : tuple of int
        +1 (pitching the torso forward) and/or -1.
    push_duration : float
        How long each push acts (s).
    push_max : float
        Upper bound of P (N m).
    steps_after : int
        Steps walked after the pushed one.
    plants : int
        Plant scenarios (0: none).
    plant_spread : float
        Their factors' spread, in [0, 0.5].
    plant_steps : int
        Steps each plant walks from the reference start.
    stages : int
        The plants' spread is reached in this many equal stages after a first solve at spread 0 (the plants equal
        to the model), each solve warm-started from the last: a plant that falls has no gradient, and the paper's
        gains lose most plants at +-30 %. The search stops at the last stage whose start walks every scenario, and
        the result says which spread it reached.
    ground_rises : tuple of float
        One scenario per rise of the first foothold (m).
    ground_steps : int
        Steps of each ground scenario.
    start_steps : int
        Steps of the walk from the reference start held to the limits (0: none).
    grf_min, mu, torque_max, det_M_min : float
        The limits at the samples (N, -, N m, -).
    impulse_min : float
        Lower bound on the vertical impulse at every touchdown (N s): below 0 the impact would pull the new stance
        foot down, a lift-off no sample sees.
    clearance : float
        The swing foot clears the ground by this (m) as it passes the stance foot, where a foot still below the
        ground trips: height - level >= clearance b - 5 cm (1 - b) at every sample, b = exp(-(ahead / 5 cm)^2).
    landing, landing_time : float
        Once ahead of the stance foot, the swing foot comes down to its foothold with a margin: height - foothold -
        landing_time * v_y >= landing (m, s) at every sample. At the touchdown this asks for a descent of at least
        landing / landing_time (0.1 m/s by default), and it keeps any dip of the foot before the touchdown this
        far above the foothold: a foot that grazes its foothold and rises again touches down or not by a hair,
        the next walk of the same gains with other rounding lands early and lifts off (the claim of a tune
        without this limit failed so: 0.56 N s pulling the foot down, a touchdown its tuning walk grazed past).
    max_radius : float
        The nominal cycle's largest multipliers' moduli are kept below this.
    variables : str
        ``"all"``: the 21 gains (surface parameters, eta, phi and F0); ``"surface"``: the 12 surface parameters.
    eta_bounds, phi_bounds, F0_bounds : (float, float)
        Bounds of eta (1/s^2), phi and F0 (N m) when tuned.
    bounds : TuneBounds
        Bounds of the surface parameters.
    base : SurfaceGains
        The first start, and the scale of the variables.
    starts : int
        Starts: ``base``, then seeded random ones around it at which every scenario walks.
    seed : int
        Seed of the random starts and of the plant scenarios.
    max_iter : int
        Ipopt iterations per start.
    tol : float
        Ipopt's tolerance (``acceptable_tol`` is 10 times it).
    step : float
        Relative step of the multipliers' differences along the cycle's tangent.
    rtol : float
        The variational walks' tolerance.
    samples_per_chunk : int
        The constraints' sample grid per 50 ms chunk (10: every 5 ms, every 0.5 ms for 5 ms after each touchdown).
    same_sign : bool
        Constrain lam0_i alpha0_i >= 0.
    print_level : int
        Ipopt's own output (0: none, 5: its iteration table).
    trust : float
        Half-width of the first box each solve is confined to around its start (in the scaled variables: 0.25 is
        25 % of each gain and 25 N m of P). A solve whose end the box bounds is accepted and the box doubled (at
        most ``trust_max``); a solve that ends worse (more violation, or less P when feasible) or where a scenario
        falls is refused and the box quartered (the search ends below ``trust_min``); a solve that ends inside its
        box with Ipopt's ``Solve_Succeeded`` or ``Solved_To_Acceptable_Level`` at a feasible point is a local
        solution of the problem: the stage has converged.
    trust_min, trust_max : float
        The box's smallest and largest half-widths.
    rounds : int
        Most solves per stage.
    smoothing : float
        rho of the Kreisselmeier-Steinhauser bound that replaces each limit's worst sample in a scenario,
        min_i c_i - log(sum_i exp(-rho (c_i - min c))) / rho, in the scaled units (100 N, 100 N m): smooth, never
        above the worst sample, and below it by at most log(samples near the worst) / rho.
    """

    onsets: tuple = (0.0, 0.1, 0.2, 0.3, 0.4)
    signs: tuple = (1, -1)
    push_duration: float = 0.02
    push_max: float = 2000.0
    steps_after: int = 1
    plants: int = 4
    plant_spread: float = 0.3
    plant_steps: int = 3
    stages: int = 3
    ground_rises: tuple = (0.01, -0.01)
    ground_steps: int = 3
    start_steps: int = 3
    grf_min: float = 50.0
    mu: float = 0.6
    torque_max: float = 600.0
    det_M_min: float = 0.5
    impulse_min: float = 1.0
    clearance: float = 0.01
    landing: float = 0.005
    landing_time: float = 0.05
    max_radius: float = 0.5
    variables: str = "all"
    eta_bounds: tuple = (1.0, 400.0)
    phi_bounds: tuple = (0.002, 0.2)
    F0_bounds: tuple = (0.0, 3000.0)
    bounds: TuneBounds = field(default_factory=TuneBounds)
    base: SurfaceGains = field(default_factory=lambda: replace(SurfaceGains.paper(), F0=0.0))
    starts: int = 2
    seed: int = 0
    max_iter: int = 15
    tol: float = 1e-3
    step: float = 1e-4
    rtol: float = 1e-8
    samples_per_chunk: int = 10
    same_sign: bool = True
    print_level: int = 0
    smoothing: float = 30.0
    trust: float = 0.25
    trust_min: float = 0.01
    trust_max: float = 2.0
    rounds: int = 5

    def __post_init__(self) -> None:
        s = object.__setattr__
        s(self, "print_level", check_int("print_level", self.print_level, 0, 12))
        s(self, "smoothing", check_real("smoothing", self.smoothing, 0.0, 1e6, lo_open=True))
        s(self, "trust_min", check_real("trust_min", self.trust_min, 0.0, 10.0, lo_open=True))
        s(self, "trust_max", check_real("trust_max", self.trust_max, self.trust_min, 1e3, limit="`trust_min`"))
        s(self, "trust", check_real("trust", self.trust, self.trust_min, self.trust_max,
                                    limit="`trust_min`, `trust_max`"))
        s(self, "rounds", check_int("rounds", self.rounds, 1, 1000))
        try:
            on = tuple(check_real("onsets", v, 0.0, 10.0, unit="s") for v in self.onsets)
            rises = tuple(self.ground_rises)
            signs = tuple(self.signs)
        except TypeError:
            raise ParameterError("`onsets`, `signs` and `ground_rises` must be sequences of numbers") from None
        if not on:
            raise ParameterError("`onsets` is empty: P is the push of the onsets' scenarios, so no scenario would "
                                 "bound it")
        if len(set(on)) != len(on) or len(set(rises)) != len(rises) or len(set(signs)) != len(signs):
            raise ParameterError("`onsets`, `signs` and `ground_rises` must not repeat a value (a scenario twice)")
        s(self, "onsets", on)
        if not set(self.signs) <= {1, -1} or not self.signs:
            raise ParameterError(f"`signs`={self.signs!r} must be a non-empty choice of +1 and -1")
        s(self, "signs", tuple(int(v) for v in self.signs))
        s(self, "push_duration", check_real("push_duration", self.push_duration, 0.0, 1.0, lo_open=True, unit="s"))
        s(self, "push_max", check_real("push_max", self.push_max, 0.0, 1e5, lo_open=True, unit="N m"))
        s(self, "steps_after", check_int("steps_after", self.steps_after, 0, 50))
        s(self, "plants", check_int("plants", self.plants, 0, 1000))
        s(self, "plant_spread", check_real("plant_spread", self.plant_spread, 0.0, 0.5))
        s(self, "plant_steps", check_int("plant_steps", self.plant_steps, 1, 50))
        s(self, "stages", check_int("stages", self.stages, 1, 20))
        s(self, "ground_rises", tuple(check_real("ground_rises", v, -0.25, 0.25, unit="m")
                                      for v in self.ground_rises))
        s(self, "ground_steps", check_int("ground_steps", self.ground_steps, 1, 50))
        s(self, "start_steps", check_int("start_steps", self.start_steps, 0, 50))
        s(self, "grf_min", check_real("grf_min", self.grf_min, 0.0, unit="N"))
        s(self, "mu", check_real("mu", self.mu, 0.0, 10.0, lo_open=True))
        s(self, "torque_max", check_real("torque_max", self.torque_max, 0.0, lo_open=True, unit="N m"))
        s(self, "det_M_min", check_real("det_M_min", self.det_M_min, 0.0))
        s(self, "impulse_min", check_real("impulse_min", self.impulse_min, 0.0, unit="N s"))
        s(self, "clearance", check_real("clearance", self.clearance, 0.0, 1.0, unit="m"))
        s(self, "landing", check_real("landing", self.landing, 0.0, 1.0, unit="m"))
        s(self, "landing_time", check_real("landing_time", self.landing_time, 0.0, 1.0, unit="s"))
        s(self, "max_radius", check_real("max_radius", self.max_radius, 0.0, 1.0, lo_open=True))
        check_choice("variables", self.variables, ("all", "surface"))
        for name in ("eta_bounds", "phi_bounds", "F0_bounds"):
            lo, hi = (float(v) for v in getattr(self, name))
            if not (math.isfinite(lo) and math.isfinite(hi) and 0 <= lo < hi):
                raise ParameterError(f"`{name}`=({lo}, {hi}) must be finite with 0 <= lower < upper")
            s(self, name, (lo, hi))
        if self.phi_bounds[0] <= 0 or self.eta_bounds[0] <= 0:
            raise ParameterError("`phi_bounds` and `eta_bounds` lower bounds must be > 0")
        if not isinstance(self.bounds, TuneBounds):
            raise ParameterError(f"`bounds` must be a TuneBounds, got a {type(self.bounds).__name__}")
        if not isinstance(self.base, SurfaceGains):
            raise ParameterError(f"`base` must be a SurfaceGains, got a {type(self.base).__name__}")
        s(self, "starts", check_int("starts", self.starts, 1, STARTS_MAX, limit="STARTS_MAX"))
        s(self, "seed", check_int("seed", self.seed, 0, SEED_MAX, limit="SEED_MAX"))
        s(self, "max_iter", check_int("max_iter", self.max_iter, 1, 100_000))
        s(self, "tol", check_real("tol", self.tol, 0.0, 1.0, lo_open=True))
        s(self, "step", check_real("step", self.step, 0.0, 0.1, lo_open=True))
        s(self, "rtol", check_real("rtol", self.rtol, 1e-12, 1e-4))
        s(self, "samples_per_chunk", check_int("samples_per_chunk", self.samples_per_chunk, 1, 1000))

    def box(self) -> tuple[np.ndarray, np.ndarray]:
        """Bounds of the 21 gains (``layout.GAINS``); the untuned ones pinned at ``base``.

        Returns
        -------
        lo, hi : numpy.ndarray
            (21,) each.
        """
        lo_s, hi_s = self.bounds.arrays()
        lo = np.r_[lo_s, [self.eta_bounds[0]] * 4, [self.phi_bounds[0]] * 4, self.F0_bounds[0]]
        hi = np.r_[hi_s, [self.eta_bounds[1]] * 4, [self.phi_bounds[1]] * 4, self.F0_bounds[1]]
        if self.variables == "surface":
            v = self.base.as_vector()
            lo[L.SURFACE.size:], hi[L.SURFACE.size:] = v[L.SURFACE.size:], v[L.SURFACE.size:]
        return lo, hi


@dataclass(frozen=True)
class Scenario:
    """One walk the tuned gains must survive within the limits.

    Attributes
    ----------
    name : str
        ``cycle``, ``start``, ``push +1 at 0.100 s``, ``plant 3``, ``ground +10 mm``.
    kind : str
        ``"cycle"``, ``"start"``, ``"push"``, ``"plant"`` or ``"ground"``.
    steps : int
        Steps walked.
    sign : int
        The push's sign (0: no push).
    onset : float
        The push's onset in its step (s).
    rise : float
        The first foothold's rise (m).
    plant : numpy.ndarray or None
        The plant's parameters (``layout.PLANT``); None: the controller's model.
    """

    name: str
    kind: str
    steps: int
    sign: int = 0
    onset: float = 0.0
    rise: float = 0.0
    plant: np.ndarray | None = None


def scenarios(options: RobustOptions, model=None, spread: float | None = None) -> list[Scenario]:
    """The tuner's scenarios (see the module docstring), plants drawn from ``options.seed``.

    Parameters
    ----------
    options : RobustOptions
        The settings.
    model : BipedParams, optional
        The controller's model (default Table I), which the plants are drawn around.
    spread : float, optional
        The plants' spread (default ``options.plant_spread``): each plant's factors are 1 + spread * delta with the
        same seeded delta in [-1, 1]^9, so a smaller spread moves the same plants towards the model.

    Returns
    -------
    list of Scenario
        cycle, start, the pushes (onset by onset, both signs), the plants, the ground steps.
    """
    from workbench.model.params import PERTURBED, BipedParams, perturbed_params

    model = model or BipedParams.paper()
    o = options
    spread = o.plant_spread if spread is None else check_real("spread", spread, 0.0, 0.5)
    factors = 1.0 + spread * np.random.default_rng([o.seed, 7]).uniform(-1.0, 1.0, (o.plants, len(PERTURBED)))
    out = [Scenario("cycle", "cycle", 1)]
    if o.start_steps:
        out.append(Scenario("start", "start", o.start_steps))
    out += [Scenario(f"push {s * 1:+d} at {t:.3f} s", "push", 1 + o.steps_after, sign=s, onset=t)
            for t in o.onsets for s in o.signs]
    for k, f in enumerate(factors):
        out.append(Scenario(f"plant {k}", "plant", o.plant_steps, plant=perturbed_params(model, f).as_vector()))
    out += [Scenario(f"ground {h * 1000:+.0f} mm", "ground", o.ground_steps, rise=h) for h in o.ground_rises]
    return out


#: (gait, law options, the law's model) -> the compiled constraint Functions, once per process
_PATH_FUNCTIONS: dict = {}


def _path_functions(walker: Walker) -> tuple[ca.Function, ca.Function, ca.Function]:
    """The scenarios' limits at one sample and their Jacobians, compiled to C (``codegen.compile_library``, cached
    on disk by the hash of their source): c(x, r, gains, couple, theta, limits, level) / scale (9) with
    limits = [grf_min, mu, torque_max, det_M_min, impulse_min, clearance, landing, landing_time] and level = the
    ground's height under the passing swing foot and at its foothold, and (c_x, c_gains, c_couple); and the touchdown
    impulse's margin with its gradient in the pre-impact state. The plant is theta's first half, the law's model
    its second: one library for every plant and every limit."""
    from workbench.codegen.cache import compile_library

    fast = walker._fast_walk()
    key = (walker.gait_params, walker.controller_options, walker.model_params)
    hit = _PATH_FUNCTIONS.get(key)
    if hit is not None:
        return hit
    x, r, g = ca.SX.sym("x", L.STATE.size), ca.SX.sym("r", L.REFERENCE.size), ca.SX.sym("gains", _NG)
    c, th, lim = ca.SX.sym("couple"), ca.SX.sym("theta", L.THETA.size), ca.SX.sym("limits", _NLIMITS)
    level = ca.SX.sym("level", 2)
    tau, _, grf = fast.functions["out_p"](x, r, g, c, th)
    ev = fast.functions["evt_p"](x, r, g, c, th)
    height, ahead, vy = (ev[L.EVENTS.index(k)] for k in ("height", "ahead", "foot_vy"))
    D = walker.controller.model.mass_matrix(L.STATE.part(x, "q"))
    _, det = surface_coupling(D, L.GAINS.part(g, "alpha0"))
    # the swing foot clears the ground (`level` above the stance foot) by lim[5] as it passes the stance foot: a
    # bump in `ahead`; away from the passing the bound relaxes to 5 cm below the ground (the scuffs right after
    # each impact, a few mm deep, are the walk's, not a trip)
    bump = ca.exp(-(ahead / _PASSING) ** 2)
    clear = height - level[0] - lim[5] * bump + (1 - bump) * _PASSING
    # once ahead (a smooth step in `ahead`), the foot comes down to its foothold (level[1]) with a margin: behind,
    # where it has just left the ground, the bound relaxes as the clearance's does
    step = 0.5 * (1 + ca.tanh(ahead / _AHEAD))
    land = step * (height - level[1] - lim[7] * vy - lim[6]) + (1 - step) * _PASSING
    cv = ca.vertcat(grf[1] - lim[0], lim[1] * grf[1] - ca.fabs(grf[0]), lim[2] - ca.fabs(tau),
                    ca.fabs(det) - lim[3], clear, land) / _SCALE[:_NPATH]
    ins, names = [x, r, g, c, th, lim, level], ["x", "r", "gains", "couple", "theta", "limits", "level"]
    opts = {"cse": True}
    fns = [ca.Function("robust_path", ins, [cv], names, ["c"], opts),
           ca.Function("robust_path_jac", ins, [ca.densify(ca.jacobian(cv, x)), ca.densify(ca.jacobian(cv, g)),
                                                 ca.densify(ca.jacobian(cv, c))], names,
                       ["c_x", "c_gains", "c_couple"], opts)]
    # the vertical impulse at a touchdown (pre-impact state): < 0 would pull the new stance foot down (a lift-off
    # verdict the samples never see)
    _, impulse = fast.functions["impact"](x, th)
    iy = impulse[1] - lim[4]
    fns += [ca.Function("robust_impulse", [x, th, lim], [iy, ca.densify(ca.jacobian(iy, x))],
                        ["x", "theta", "limits"], ["impulse", "impulse_x"], opts)]
    lib = compile_library(fns, "robust_path")
    out = _PATH_FUNCTIONS[key] = (lib.functions["robust_path"], lib.functions["robust_path_jac"],
                                  lib.functions["robust_impulse"])
    return out


def _levels(sc: Scenario, step: int) -> tuple[float, float]:
    """(passing level, foothold) of ``step``: the ground's height above the stance foot under the passing swing foot
    (:func:`_passing_level`) and at the foothold it comes down to (r_k)."""
    return _passing_level(sc, step), (sc.rise if sc.kind == "ground" and step == 1 else 0.0)


def _passing_level(sc: Scenario, step: int) -> float:
    """The ground's height above the stance foot that the swing foot passes over in ``step`` (docs/verdicts.md,
    rough ground: behind at -r_prev, ahead at r_k): max(r_k, -r_prev)."""
    if sc.kind != "ground":
        return 0.0
    r_k = sc.rise if step == 1 else 0.0
    r_prev = sc.rise if step == 2 else 0.0
    return max(r_k, -r_prev)


def _push_points(t_step: np.ndarray, onset: float, duration: float) -> tuple[np.ndarray, np.ndarray]:
    """(on, ends) of the pushed step's samples: whether the couple acts at each (the right limit at the push's
    ends), and the samples at either end, each evaluated once more with the other side's couple."""
    end = onset + duration
    on = (t_step >= onset - _T_TOL) & (t_step < end - _T_TOL)
    ends = np.flatnonzero((np.abs(t_step - onset) <= _T_TOL) | (np.abs(t_step - end) <= _T_TOL))
    return on, ends


class _Problem:
    """Values and exact first derivatives of every scenario's limits and of the cycle's multipliers at w, cached."""

    def __init__(self, walker: Walker, options: RobustOptions):
        o = self.o = options
        self.map = StepMap(walker, options=replace(walker.options, rtol=o.rtol, atol=o.rtol,
                                                   samples_per_chunk=o.samples_per_chunk))
        self.model_params = walker.model_params
        self.spread = o.plant_spread
        self.scenarios = scenarios(o, walker.model_params)
        base = o.base.as_vector()
        self.scale = np.where(np.abs(base) > 0, np.abs(base), 1.0)
        self.scale[L.GAINS["F0"]] = max(abs(base[L.GAINS.index("F0")]), 100.0)
        self.base = base
        self.theta0 = self.map.fast.theta.copy()
        self.x_star = None
        self.cache: dict = {}
        self.last_fall = -1
        self.stop_on_fall = False  # the search's callbacks set it: a falling point is refused whole
        self.internal_error: Exception | None = None  # an exception in a callback that is not a fall
        self.falls: dict = {}  # "<scenario kind> <status>" -> evaluations that fell so, for the report
        self.limits = np.array([o.grf_min, o.mu, o.torque_max, o.det_M_min, o.impulse_min, o.clearance, o.landing,
                                o.landing_time])
        path, path_jac, self.impulse = _path_functions(walker)
        self.path = lambda x, r, g, c, th, level: path(x, r, g, c, th, self.limits, level)
        self.path_jac_map = path_jac.map(_CHUNK)
        self.ref = self.map.fast.functions["ref"]
        n_s = len(self.scenarios)
        self.n_path = n_s * len(CONSTRAINTS)

    def set_spread(self, spread: float) -> None:
        """Walk the plants at ``spread`` (the continuation's stages); the cache is dropped."""
        self.spread = spread
        self.scenarios = scenarios(self.o, self.model_params, spread)
        self.cache = {}

    def gains(self, w) -> SurfaceGains:
        return SurfaceGains.from_vector(self.scale * np.asarray(w, dtype=float)[:_NG], check_sign=False)

    def _walk_inputs(self, sc: Scenario, P: float):
        """(theta, disturbance table, couple column's window) of a scenario's walk."""
        theta = self.theta0.copy()
        if sc.plant is not None:
            theta[L.THETA["plant"]] = sc.plant
        table = np.zeros((sc.steps, L.DISTURBANCE.size))
        window = None
        if sc.kind == "push":
            table[0, :3] = sc.sign * P, sc.onset, self.o.push_duration
            window = (sc.onset, self.o.push_duration)
        if sc.kind == "ground":
            table[0, L.DISTURBANCE.index("rise")] = sc.rise
        return theta, table, window

    def _signature(self, sc: Scenario, P: float) -> tuple:
        """What a scenario's values depend on besides the gains: scenarios that agree on it walk the same walk (the
        plants at spread 0 are the model, walked from the reference as the start scenario is)."""
        theta, table, window = self._walk_inputs(sc, P)
        return (sc.kind in ("start", "plant"), sc.steps, theta.tobytes(), table.tobytes(), window,
                _levels(sc, 1), _levels(sc, 2))

    def _scenario(self, sc: Scenario, g: SurfaceGains, P: float, x_star: np.ndarray, xw: np.ndarray,
                  derivatives: bool):
        """(c (10,), dc (10, NW), message or None) of one scenario's walk: each limit's smoothed worst value."""
        o = self.o
        theta, table, window = self._walk_inputs(sc, P)
        x0, S = (self.map.fast.x_reference.copy(), np.zeros((L.STATE.size, _NW))) \
            if sc.kind in ("start", "plant") else (x_star, xw)
        # the values alone need no sensitivity columns beyond the state's (the same walk, half the cost)
        walk = self.map.walk(g, sc.steps, x0=x0, mesh=True, disturbance=table, window=window, theta=theta,
                             state_only=not derivatives)
        if not walk.success:
            return None, None, walk.message
        m = walk.mesh
        rows = [np.flatnonzero(m["step"] == k)[:-1] for k in range(1, sc.steps + 1)]  # touchdown rows left out
        idx = np.concatenate(rows)
        n_mesh = idx.size
        # per sample: the ground the passing swing foot must clear (the higher of the foothold it left and the one it
        # heads for) and the foothold it comes down to
        levels = np.concatenate([np.tile(_levels(sc, k + 1), (r.size, 1)) for k, r in enumerate(rows)])  # (n, 2)
        on = np.zeros(n_mesh, dtype=bool)
        src = np.arange(n_mesh)  # the mesh sample each evaluated point is
        if sc.kind == "push":
            # The couple jumps at the push's ends while the state does not, so the limits jump there: the sample at
            # each end (on the grid: tune_robust checks it) is evaluated on both sides. With only the side the
            # samples' times fall on, the ground force's right limit at the push's end, its worst value (friction
            # 0.99 where 1 ms later it is 0.8), was never seen.
            on1, ends = _push_points(m["t_step"][idx[:rows[0].size]], sc.onset, o.push_duration)
            on[:rows[0].size] = on1
            src = np.r_[src, ends]
            on = np.r_[on, ~on[ends]]
        X, T, levels = m["x"][idx[src]], m["t_step"][idx[src]], levels[src]
        cs = np.where(on, sc.sign * P, 0.0)
        R = np.array(self.ref(T[None, :]))
        gv = g.as_vector()
        C = np.array(self.path(X.T, R, gv, cs[None, :], theta, levels.T))
        # the smooth lower bound of each limit's worst sample (Kreisselmeier-Steinhauser): min - log(sum w) / rho
        rho = self.o.smoothing
        low = C.min(axis=1, keepdims=True)
        wts = np.exp(-rho * (C - low))
        total = wts.sum(axis=1)
        c = low.ravel() - np.log(total) / rho
        # the touchdown impulses (each step's pre-impact state), smoothed the same way
        xm = walk.x_minus[:sc.steps]
        imp, imp_x = (np.array(v) for v in self.impulse(xm.T, theta, self.limits))
        imp, imp_x = imp.ravel(), imp_x.reshape(1, sc.steps, L.STATE.size)[0]
        iw = np.exp(-rho * (imp - imp.min()))
        c = np.r_[c, imp.min() - np.log(iw.sum()) / rho]
        if not derivatives:
            return c, None, None
        iw /= iw.sum()
        wts /= total[:, None]
        # dx/dw at the samples that carry weight: Phi chained from each step's start (dx_k(0)/dw, through the
        # steps' exact Jacobians), the push's own column in the pushed step
        keep = wts.max(axis=0) > _KS_NEGLIGIBLE
        need = np.zeros(n_mesh, dtype=bool)  # the mesh samples whose dx/dw a kept point needs
        need[src[keep]] = True
        D = np.zeros((n_mesh, L.STATE.size, _NW))
        start, pos = S, 0
        for k, r in enumerate(rows):
            n = r.size
            sel = np.flatnonzero(need[pos:pos + n])
            if sel.size:
                phi = m["phi"][r[sel]]
                Dk = phi[:, :, L.SENS_COLUMNS["x"]] @ start
                Dk[:, :, :_NG] += phi[:, :, L.SENS_COLUMNS["gains"]]
                if sc.kind == "push" and k == 0:
                    Dk[:, :, _NG] += sc.sign * phi[:, :, L.SENS_COLUMNS["couple"]][:, :, 0]
                D[pos + sel] = Dk
            J = walk.dx_plus[k]
            nxt = J[:, L.SENS_COLUMNS["x"]] @ start
            nxt[:, :_NG] += J[:, L.SENS_COLUMNS["gains"]]
            if sc.kind == "push" and k == 0:
                nxt[:, _NG] += sc.sign * J[:, L.SENS_COLUMNS["couple"]].ravel()
            start, pos = nxt, pos + n
        d_imp = np.zeros(_NW)
        start = S
        for k in range(sc.steps):  # d x_pre,k / dw: dx_minus (the touchdown time's variation included)
            J = walk.dx_minus[k]
            dk = J[:, L.SENS_COLUMNS["x"]] @ start
            dk[:, :_NG] += J[:, L.SENS_COLUMNS["gains"]]
            if sc.kind == "push" and k == 0:
                dk[:, _NG] += sc.sign * J[:, L.SENS_COLUMNS["couple"]].ravel()
            d_imp += iw[k] * (imp_x[k] @ dk)
            Jp = walk.dx_plus[k]
            nxt = Jp[:, L.SENS_COLUMNS["x"]] @ start
            nxt[:, :_NG] += Jp[:, L.SENS_COLUMNS["gains"]]
            if sc.kind == "push" and k == 0:
                nxt[:, _NG] += sc.sign * Jp[:, L.SENS_COLUMNS["couple"]].ravel()
            start = nxt
        p = np.flatnonzero(keep)
        cx, cg, cc = self._path_jacobians(X[p], R[:, p], gv, cs[p], theta, levels[p])
        rows_w = np.einsum("pcx,pxw->pcw", cx, D[src[p]])  # (points, 9, NW)
        rows_w[:, :, :_NG] += cg
        rows_w[:, :, _NG] += np.where(on[p], sc.sign, 0.0)[:, None] * cc
        dc = np.vstack([np.einsum("cp,pcw->cw", wts[:, p], rows_w), d_imp / _SCALE[-1]])
        return c, dc, None

    def _path_jacobians(self, X, R, gv, cs, theta, levels):
        """c_x (n, 9, 10), c_g (n, 9, 21) and c_couple (n, 9) at n samples: one mapped call per CHUNK samples."""
        n = X.shape[0]
        nc = _NPATH
        cx, cg, cc = np.empty((n, nc, L.STATE.size)), np.empty((n, nc, _NG)), np.empty((n, nc))
        for a in range(0, n, _CHUNK):
            b = min(a + _CHUNK, n)
            pad = _CHUNK - (b - a)
            xs = np.hstack([X[a:b].T, np.repeat(X[b - 1:b].T, pad, axis=1)])
            rs = np.hstack([R[:, a:b], np.repeat(R[:, b - 1:b], pad, axis=1)])
            cv = np.r_[cs[a:b], np.repeat(cs[b - 1:b], pad)][None, :]
            lv = np.vstack([levels[a:b], np.repeat(levels[b - 1:b], pad, axis=0)]).T
            jx, jg, jc = (np.array(v) for v in self.path_jac_map(xs, rs, gv, cv, theta, self.limits, lv))
            k = b - a
            # a mapped output is the samples' blocks side by side: (_NPATH, CHUNK * columns)
            cx[a:b] = jx.reshape(nc, _CHUNK, L.STATE.size)[:, :k].transpose(1, 0, 2)
            cg[a:b] = jg.reshape(nc, _CHUNK, _NG)[:, :k].transpose(1, 0, 2)
            cc[a:b] = jc.reshape(nc, _CHUNK)[:, :k].T
        return cx, cg, cc

    def evaluate(self, w, derivatives: bool) -> dict:
        key = np.asarray(w, dtype=float).tobytes()
        hit = self.cache.get(key)
        if hit is not None and (hit["d"] or not derivatives):
            return hit
        n_c = self.n_path + _TOP
        failed = {"c": np.full(n_c, FAILED), "dc": np.zeros((n_c, _NW)), "d": True, "orbit": None,
                  "values": None}
        g = self.gains(w)
        P = float(w[_NG]) * P_UNIT
        try:
            try:
                orbit = self.map.linearise(g, x0=self.x_star)
            except OrbitError:
                orbit = None
            if orbit is None or not orbit.stable:
                # Newton from the last point's cycle failed, or found another (unstable) periodic walk: the cycle
                # the walk from the reference settles on, so a point's value never depends on the points before it
                orbit = self.map.linearise(g)
        except (OrbitError, ParameterError) as exc:
            self.cache = {key: {**failed, "error": f"no cycle: {exc}"}}
            return self.cache[key]
        self.x_star = orbit.fixed_point
        xw = np.zeros((L.STATE.size, _NW))
        xw[:, :_NG] = orbit.fixed_point_gains
        n = len(self.scenarios)
        cs, dcs, values, errors = [None] * n, [None] * n, {}, []
        # the scenario that fell last is walked first: a point Ipopt's line search tries beyond the fall costs one
        # walk when the search only needs to know that it falls (``stop_on_fall``)
        order = sorted(range(n), key=lambda i: i != self.last_fall)
        walked: dict = {}  # signature -> (c, dc, err): a scenario the same as one walked is not walked again
        for i in order:
            sc = self.scenarios[i]
            sig = self._signature(sc, P)
            if sig not in walked:
                walked[sig] = self._scenario(sc, g, P, orbit.fixed_point, xw, derivatives)
            c, dc, err = walked[sig]
            if c is None:  # this scenario falls: its limits FAILED (finite, no slope), the others as they are
                errors.append(f"{sc.name}: {err}")
                kind = err.split(":", 1)[0]
                self.falls[f"{sc.kind} {kind}"] = self.falls.get(f"{sc.kind} {kind}", 0) + 1
                self.last_fall = i
                c, dc = np.full(len(CONSTRAINTS), FAILED), np.zeros((len(CONSTRAINTS), _NW))
                if self.stop_on_fall:
                    cs = [np.full(len(CONSTRAINTS), FAILED) if v is None else v for v in cs]
                    dcs = [np.zeros((len(CONSTRAINTS), _NW)) if v is None else v for v in dcs]
                    cs[i], dcs[i] = c, dc
                    break
            cs[i], dcs[i] = c, dc
        for i, sc in enumerate(self.scenarios):
            if cs[i] is not None:
                values[sc.name] = cs[i] * _SCALE
        mods = np.abs(orbit.multipliers[:_TOP])
        out = {"c": np.r_[np.concatenate(cs), self.o.max_radius - mods], "orbit": orbit, "d": derivatives,
               "error": "; ".join(errors) or None, "values": values}
        if derivatives:
            dm = self._multiplier_gradients(g, orbit)
            dc = np.vstack(dcs + [-dm])
            dc[:, :_NG] *= self.scale  # d / d w = d / d gains * scale
            dc[:, _NG] *= P_UNIT
            out["dc"] = dc
        self.cache = {key: out}
        return out

    def _multiplier_gradients(self, g: SurfaceGains, orbit: FloquetResult) -> np.ndarray:
        """d |mu_i| / d gains (TOP x NW, per unit gain): central differences of the exact linearisation along the
        cycle's tangent (x* +- h s_j dx*/dg_j, g +- h s_j e_j), no Newton."""
        h = self.o.step
        dm = np.zeros((_TOP, _NW))
        lo, hi = self.o.box()
        xg = orbit.fixed_point_gains
        for j in range(_NG):
            if lo[j] == hi[j]:  # not tuned
                continue
            d = h * self.scale[j]
            mods = {}
            for sgn in (1.0, -1.0):
                v = g.as_vector()
                v[j] += sgn * d
                xj = orbit.fixed_point + sgn * d * xg[:, j]
                try:
                    s = self.map.step(SurfaceGains.from_vector(v, check_sign=False), xj, state_only=True)
                except (OrbitError, ParameterError):  # a neighbour without a step (or F0 < 0 at its bound)
                    continue
                mods[sgn] = np.abs(self.map.orbit_at(xj, s, state_only=True).multipliers[:_TOP])
            centre = np.abs(orbit.multipliers[:_TOP])
            if len(mods) == 2:
                dm[:, j] = (mods[1.0] - mods[-1.0]) / (2 * d)
            elif mods:  # one-sided where the other side has no step
                (sgn, m), = mods.items()
                dm[:, j] = sgn * (m - centre) / d
        return dm


@dataclass(frozen=True)
class RobustStart(Result):
    """One start: where it began, each stage's Ipopt status, and what it reached (a ``Result``).

    Attributes
    ----------
    w0 : numpy.ndarray
        (22,) the start: the gains over their scale, then P / ``P_UNIT``.
    status : str
        Ipopt's return status of the last stage solved, or why the start was skipped.
    success : bool
        The start ended at a feasible point of the last stage it solved (every scenario within the limits), with
        P > 0; whether that stage converged is in ``converged``.
    converged : bool
        The last stage solved converged: its last solve ended inside its box with ``Solve_Succeeded`` or
        ``Solved_To_Acceptable_Level``, a local solution of the problem.
    iterations : int
        Ipopt iterations over every stage.
    wall_time_s : float
        Seconds.
    push_Nm : float
        The push P reached (N m); NaN if none.
    spread : float
        The plants' spread of the last stage solved (0 without plants).
    stages : list of dict
        Per stage: spread, status, iterations, P, the smallest constraint value.
    radius : float
        The nominal cycle's spectral radius at the end.
    active : list of str
        The constraints and bounds with an Ipopt multiplier above 1e-3 and a value within ``_NEAR`` (scaled) of
        their bound at the end, largest multiplier first: what limits P.
    gains : SurfaceGains or None
        The gains reached.
    """

    w0: np.ndarray
    status: str
    success: bool
    converged: bool
    iterations: int
    wall_time_s: float
    push_Nm: float
    spread: float
    stages: list
    radius: float
    active: list
    gains: SurfaceGains | None

    kind = "robust start"

    @property
    def message(self) -> str:
        """One line: the status and what it reached."""
        if self.status.startswith("skipped"):
            return self.status
        return (f"{self.status} after {self.iterations} iterations: push {self.push_Nm:.0f} N m at plant spread "
                f"+-{100 * self.spread:.0f} %, spectral radius {self.radius:.4f}"
                + ("" if self.success else " (not accepted)")
                + (", converged" if self.converged else (", not converged" if self.success else "")))

    def summary(self) -> dict:
        """The start's record.

        Returns
        -------
        dict
            Strict-JSON-safe: the vocabulary, then w0, converged, iterations, push_Nm, spread, stages, radius, active
            and gains.
        """
        return self._summary({"w0": self.w0, "converged": self.converged, "iterations": int(self.iterations),
                              "push_Nm": self.push_Nm,
                              "spread": self.spread, "stages": list(self.stages), "radius": self.radius,
                              "active": list(self.active),
                              "gains": self.gains.to_dict() if self.gains is not None else None})


@dataclass
class RobustResult(GainsResult):
    """What ``tune_robust`` found; a failed search is a result (``success`` False), not an exception.

    Attributes
    ----------
    gains : SurfaceGains or None
        The best start's gains (the largest P among the starts that succeeded).
    success : bool
        Some start succeeded.
    starts : list of RobustStart
        Every start, in order.
    options : RobustOptions
        The settings.
    orbit : FloquetResult or None
        The best gains' nominal cycle.
    push_Nm : float
        The best start's P (N m): the tuner's own number, to be checked by ``workbench.analysis.verify``.
    active : list of str
        The best point's active constraints and bounds.
    scenario_values : dict
        The best point's smoothed worst value of each limit per scenario, in ``CONSTRAINTS`` order (unscaled: N, N,
        N m x 4, -, m, N s).
    wall_time_s : float
        Seconds for the whole search.
    status : str
        Ipopt's status of the best start, or ``"failed"``.
    message : str
        One line: what was found, or why not.
    """

    gains: SurfaceGains | None
    success: bool
    starts: list
    options: RobustOptions
    orbit: FloquetResult | None
    push_Nm: float
    active: list
    scenario_values: dict
    wall_time_s: float
    status: str
    message: str

    kind = "robust tune"

    def summary(self) -> dict:
        """The headline numbers; ``report()`` formats them.

        Returns
        -------
        dict
            Strict-JSON-safe: the vocabulary, then push_Nm, starts (their summaries), spectral_radius, active,
            scenario_values, gains and the options that define the problem.
        """
        o = self.options
        return self._summary({
            "push_Nm": self.push_Nm, "starts": [s.summary() for s in self.starts],
            "spectral_radius": self.orbit.spectral_radius if self.orbit is not None else None,
            "active": list(self.active), "scenario_values": {k: list(v) for k, v in self.scenario_values.items()},
            "gains": self.gains.to_dict() if self.gains is not None else None,
            "problem": {"onsets": list(o.onsets), "signs": list(o.signs), "push_duration": o.push_duration,
                        "push_max": o.push_max, "steps_after": o.steps_after, "plants": o.plants,
                        "plant_spread": o.plant_spread, "plant_steps": o.plant_steps, "stages": o.stages,
                        "ground_rises": list(o.ground_rises), "ground_steps": o.ground_steps,
                        "start_steps": o.start_steps, "grf_min": o.grf_min, "mu": o.mu, "torque_max": o.torque_max,
                        "det_M_min": o.det_M_min, "impulse_min": o.impulse_min, "clearance": o.clearance,
                        "landing": o.landing, "landing_time": o.landing_time,
                        "max_radius": o.max_radius, "variables": o.variables, "same_sign": o.same_sign,
                        "smoothing": o.smoothing, "trust": o.trust, "rounds": o.rounds, "max_iter": o.max_iter,
                        "tol": o.tol, "seed": o.seed, "starts": o.starts}})

    def report(self) -> str:
        """Every start and the result, for a person.

        Returns
        -------
        str
            ``robust tune: <status>: <message>``, a line per start, then the active constraints.
        """
        lines = [f"robust tune: {self.status}: {self.message}",
                 f"  {len(self.starts)} starts in {self.wall_time_s:.1f} s"]
        for i, s in enumerate(self.starts):
            lines.append(f"  start {i}: {s.message}, {s.wall_time_s:.1f} s"
                         + (" (best)" if s.gains is not None and s.gains is self.gains else ""))
            for st in s.stages:
                lines.append(f"    stage spread +-{100 * st['spread']:.0f} %: {st['status']}, {st['iterations']} "
                             f"iterations, P {st['push_Nm']:.0f} N m")
        if self.active:
            lines.append("  active: " + ", ".join(self.active))
        return "\n".join(lines)


class _QuietStream:
    """sys.stderr during a solve: passes every line but CasADi's report of a callback that raised ``_Falls`` (a
    traceback, then the function's inputs up to ``Input 1 (p)``), which it counts."""

    def __init__(self, target):
        self.target, self.buffer, self.skipping, self.counts = target, "", False, {"steps": 0}

    def write(self, text: str) -> int:
        self.buffer += text
        while "\n" in self.buffer:
            line, self.buffer = self.buffer.split("\n", 1)
            if line.startswith("Traceback (most recent call last)"):
                self.skipping = True
                self.counts["steps"] += 1
            elif self.skipping:
                if line.startswith("Input 1 (p)"):
                    self.skipping = False
            else:
                self.target.write(line + "\n")
        return len(text)

    def flush(self) -> None:
        self.target.flush()


class _quiet_stderr:
    """Context: sys.stderr through ``_QuietStream``; gives its counts (``steps``: evaluations refused)."""

    def __enter__(self):
        import sys

        self.saved = sys.stderr
        self.stream = _QuietStream(self.saved)
        sys.stderr = self.stream
        return self.stream.counts

    def __exit__(self, *exc):
        import sys

        if self.stream.buffer and not self.stream.skipping:
            self.saved.write(self.stream.buffer)
        sys.stderr = self.saved
        return False


class _Falls(RuntimeError):
    """A scenario falls (or the cycle is lost) at the point asked: no value there."""


class _Values(ca.Callback):
    """The constraints c(w) for Ipopt, with the exact Jacobian callback."""

    def __init__(self, problem: _Problem, n_c: int):
        ca.Callback.__init__(self)
        self.problem, self.n_c = problem, n_c
        self.construct("robust_values", {"enable_fd": False})

    def get_n_in(self):
        return 1

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(_NW, 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(self.n_c, 1)

    def eval(self, arg):
        self.problem.stop_on_fall = True
        try:
            e = self.problem.evaluate(np.array(arg[0]).ravel(), derivatives=False)
        except Exception as exc:  # a bug, not a fall: kept, and raised again once Ipopt returns (_Search.run)
            self.problem.internal_error = self.problem.internal_error or exc
            raise
        finally:
            self.problem.stop_on_fall = False
        if e["error"] is not None:  # an evaluation error: Ipopt's line search cuts the step back
            raise _Falls(e["error"])
        return [e["c"]]

    def has_jacobian(self, *args):
        return True

    def get_jacobian(self, name, inames, onames, opts):
        self._jac = _Jacobian(self.problem, self.n_c, name, opts)
        return self._jac


class _Jacobian(ca.Callback):
    def __init__(self, problem: _Problem, n_c: int, name: str, opts: dict):
        ca.Callback.__init__(self)
        self.problem, self.n_c = problem, n_c
        self.construct(name, opts)

    def get_n_in(self):
        return 2

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return [ca.Sparsity.dense(_NW, 1), ca.Sparsity.dense(self.n_c, 1)][i]

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(self.n_c, _NW)

    def eval(self, arg):
        try:
            e = self.problem.evaluate(np.array(arg[0]).ravel(), derivatives=True)
        except Exception as exc:
            self.problem.internal_error = self.problem.internal_error or exc
            raise
        if e["error"] is not None:
            raise _Falls(e["error"])
        return [e["dc"]]


def _merge(a: dict, b: dict) -> dict:
    """Counts of two dicts added."""
    return {k: a.get(k, 0) + b.get(k, 0) for k in {**a, **b}}


def _falls_text(falls: dict) -> str:
    """``"push lift_off 12, plant tripped 3"``: the refused evaluations by scenario kind and status, most first."""
    return ", ".join(f"{k} {v}" for k, v in sorted(falls.items(), key=lambda kv: -kv[1]))


def _names(problem: _Problem) -> list[str]:
    """The name of each constraint row of ``_Problem.evaluate``'s c."""
    return [f"{sc.name}: {c}" for sc in problem.scenarios for c in CONSTRAINTS] + \
        [f"multiplier {i + 1} <= max_radius" for i in range(_TOP)]


class _Search:
    """One Ipopt problem over w = [gains / scale, P / P_UNIT], reused across the starts and stages of a process."""

    def __init__(self, o: RobustOptions, walker: Walker, progress=None):
        self.o, self.progress = o, progress
        self.problem = problem = _Problem(walker, o)
        lo, hi = o.box()
        sc = problem.scale
        self.wlo = np.r_[np.minimum(lo / sc, hi / sc), 0.0]
        self.whi = np.r_[np.maximum(lo / sc, hi / sc), o.push_max / P_UNIT]
        self.n_c = problem.n_path + _TOP
        self.p0 = min(0.2, 0.5 * o.push_max / P_UNIT)  # the first P: 20 N m, inside its bound
        self._values = _Values(problem, self.n_c)
        w = ca.MX.sym("w", _NW)
        g = [self._values(w)]
        if o.same_sign:
            v = w[:_NG] * sc
            g.append(L.GAINS.part(v, "lam0") * L.GAINS.part(v, "alpha0"))
        self.n_g = self.n_c + (4 if o.same_sign else 0)
        self.iteration = {"n": 0, "start": 0, "stage": 0}
        search = self

        def report(out):
            it = search.iteration
            it["n"] += 1
            notify(search.progress, f"  start {it['start']} stage {it['stage']} iteration {it['n']}: P "
                                    f"{out['x'][_NG] * P_UNIT:.1f} N m, worst constraint {out['g'].min():+.3g}")

        self._iter = _IterationCallback("robust_progress", _NW, self.n_g, report)
        nlp = {"x": w, "f": -w[_NG], "g": ca.vertcat(*g)}
        opts = {"ipopt.hessian_approximation": "limited-memory", "ipopt.limited_memory_initialization": "constant",
                "ipopt.limited_memory_init_val": 20.0, "ipopt.max_iter": o.max_iter, "ipopt.tol": o.tol,
                "ipopt.acceptable_tol": 10 * o.tol, "ipopt.acceptable_iter": 3, "ipopt.print_level": o.print_level,
                "print_time": False, "iteration_callback": self._iter, "ipopt.sb": "yes",
                "ipopt.nlp_scaling_method": "none", "show_eval_warnings": False}
        self.solver = ca.nlpsol("robust", "ipopt", nlp, opts)
        # the later solves of a stage start from the last one's point and multipliers, close to the bounds and with
        # a small barrier: a cold start would first push the point back into the interior
        self.warm = ca.nlpsol("robust_warm", "ipopt", nlp, {
            **opts, "ipopt.warm_start_init_point": "yes", "ipopt.mu_init": 1e-3, "ipopt.warm_start_bound_push": 1e-6,
            "ipopt.warm_start_mult_bound_push": 1e-6, "ipopt.warm_start_slack_bound_push": 1e-6,
            "ipopt.warm_start_bound_frac": 1e-6, "ipopt.warm_start_slack_bound_frac": 1e-6})

    def _stage_spreads(self) -> list[float]:
        o = self.o
        if not o.plants or o.plant_spread == 0:
            return [0.0]
        return [o.plant_spread * i / o.stages for i in range(o.stages + 1)]

    def run(self, k: int, w0: np.ndarray | None) -> tuple[RobustStart, dict]:
        """Start k from w0 (None: a seeded random start at which every scenario of the first stage walks)."""
        o, problem = self.o, self.problem
        t0 = time.perf_counter()
        self.iteration.update(n=0, start=k, stage=0)
        spreads = self._stage_spreads()
        problem.set_spread(spreads[0])
        rng = np.random.default_rng([o.seed, k])
        first = None
        for _ in range(DRAWS if w0 is None else 1):
            w = w0 if w0 is not None else np.clip(
                np.r_[np.ones(_NG) * np.exp(rng.uniform(-RANDOM_SPREAD, RANDOM_SPREAD, _NG)), self.p0],
                self.wlo, self.whi)
            if w0 is None:
                w[:_NG] = np.where(self.wlo[:_NG] == self.whi[:_NG], self.wlo[:_NG], w[:_NG])
            problem.x_star = None
            first = problem.evaluate(w, derivatives=False)
            if first["error"] is None:
                break
        w0 = w
        if first["error"] is not None:
            return RobustStart(w0, f"skipped: {first['error']}", False, False, 0, time.perf_counter() - t0, math.nan,
                               spreads[0], [], math.nan, [], None), {}
        stages, best, status, iters = [], None, "skipped", 0
        queue, reached, i = list(spreads), None, -1
        while queue:
            spread = queue.pop(0)
            i += 1
            self.iteration["stage"] = i
            problem.set_spread(spread)
            start = problem.evaluate(w, derivatives=False)
            if start["error"] is not None:
                # this stage's plants fall at the last stage's result: halve the step towards it (twice at most),
                # then stop there
                stages.append({"spread": spread, "status": f"not started: {start['error']}", "iterations": 0,
                               "rounds": 0, "converged": False, "push_Nm": math.nan, "worst": math.nan})
                if reached is not None and spread - reached > 0.3 * (spreads[1] - spreads[0] if len(spreads) > 1
                                                                      else spread):
                    queue.insert(0, spread)
                    queue.insert(0, 0.5 * (reached + spread))
                    continue
                break
            n, status, e, converged, radius = 0, "not solved", start, False, o.trust
            accepted_any = False
            refused: dict = {}
            problem.falls = {}
            lam_g, lam_x = np.zeros(self.n_g), np.zeros(_NW)
            rounds = 0
            for rounds in range(1, o.rounds + 1):
                # Ipopt on the whole problem inside a box of half-width `radius` around w: the true functions,
                # not a model, so a solve that ends inside its box is a local solution of the problem itself
                lo = np.maximum(self.wlo, w - radius)
                hi = np.minimum(self.whi, w + radius)
                solver = self.warm if accepted_any else self.solver  # warm only from an accepted solve
                problem.internal_error = None
                with _quiet_stderr() as cut:
                    sol = solver(x0=w, lbx=lo, ubx=hi, lbg=np.zeros(self.n_g), ubg=np.full(self.n_g, np.inf),
                                 lam_g0=lam_g, lam_x0=np.where((w - lo < 1e-9) | (hi - w < 1e-9), lam_x, 0.0))
                if problem.internal_error is not None:  # CasADi reported it to Ipopt as a failed evaluation
                    raise problem.internal_error
                st = solver.stats()
                wk = np.array(sol["x"]).ravel()
                ek = problem.evaluate(wk, derivatives=False)
                n += int(st["iter_count"])
                status = st["return_status"]
                v0, vk = _violation(e["c"]), _violation(ek["c"])
                accept = ek["error"] is None and (vk < v0 - 1e-9 or (vk <= max(v0, _FEASIBLE) and
                                                                     wk[_NG] >= w[_NG] - 1e-12))
                # the variables the box stops (an interior-point end lies a little inside its bounds: judged by the
                # bound's multiplier and a distance of a hundredth of the box)
                lx = np.array(sol["lam_x"]).ravel()
                near = 1e-2 * radius
                inner = [j for j in range(_NW) if self.wlo[j] < self.whi[j] and abs(lx[j]) > _ACTIVE
                         and ((lo[j] > self.wlo[j] and wk[j] - lo[j] < near)
                              or (hi[j] < self.whi[j] and hi[j] - wk[j] < near))]
                notify(self.progress, f"  start {k} stage {i} round {rounds}: {status}, P {wk[_NG] * P_UNIT:.1f} N m, "
                                      f"violation {vk:.3g}, box {radius:.3g}, {len(inner)} at the box, "
                                      f"{cut['steps']} evaluations refused"
                                      + (f" ({_falls_text(problem.falls)})" if problem.falls else "")
                                      + (", accepted" if accept else ", rejected"))
                refused = _merge(refused, problem.falls)
                problem.falls = {}
                if not accept:
                    radius /= 4
                    if radius < o.trust_min:
                        break
                    continue
                w, e, accepted_any = wk, ek, True
                lam_g, lam_x = np.array(sol["lam_g"]).ravel(), np.array(sol["lam_x"]).ravel()
                if not inner and status in _CONVERGED and vk <= _FEASIBLE:
                    converged = True
                    break
                if inner:
                    radius = min(2 * radius, o.trust_max)
            iters += n
            stages.append({"spread": spread, "status": status, "iterations": n, "rounds": rounds,
                           "converged": converged, "box": radius, "push_Nm": float(w[_NG] * P_UNIT),
                           "worst": float(e["c"].min()), "refused": refused})
            if _violation(e["c"]) > _FEASIBLE:  # this stage ends outside a limit: the last feasible one stands
                stages[-1]["status"] += " (infeasible: the previous stage's result kept)"
                break
            mults = (lam_g, lam_x, converged)
            reached = spread
            best = (w, e, spread, status if converged else f"{status} (not converged: the box of half-width "
                                                            f"{radius:.2g} binds or the last solve was refused)")
        if best is None:
            return RobustStart(w0, stages[-1]["status"] if stages else "failed", False, False, iters,
                               time.perf_counter() - t0, math.nan, spreads[0], stages, math.nan, [], None), {}
        wk, e, spread, status = best
        same = not o.same_sign or bool(np.all(L.GAINS.part(problem.gains(wk).as_vector(), "lam0")
                                              * L.GAINS.part(problem.gains(wk).as_vector(), "alpha0") >= -1e-9))
        feasible = bool(np.all(e["c"] >= -1e-6)) and same
        # a feasible end is a result even when the last stage's solves ran out (its status says so, and
        # ``converged`` is False): every scenario it was tuned for walks within the limits there
        ok = feasible and bool(stages) and wk[_NG] * P_UNIT > 0
        # what limits P: the constraints and bounds with a multiplier, largest first (Ipopt's lam_g <= 0 for an
        # active lower bound g >= 0)
        lam_g, lam_x, _ = mults
        names = _names(problem) + [f"same sign {i}" for i in range(self.n_g - self.n_c)]
        labels = [f"{b}[{i}]" if n > 1 else b for b, n in L.GAINS.blocks for i in range(n)] + ["P"]
        gv_end = np.r_[e["c"], np.zeros(self.n_g - self.n_c)]
        pairs = [(abs(v), names[i]) for i, v in enumerate(lam_g) if abs(v) > _ACTIVE and gv_end[i] < _NEAR]
        pairs += [(abs(v), f"bound {labels[j]}") for j, v in enumerate(lam_x) if abs(v) > _ACTIVE
                  and min(wk[j] - self.wlo[j], self.whi[j] - wk[j]) < 1e-3]
        active = [name for _, name in sorted(pairs, reverse=True)]
        stx = RobustStart(w0, status, ok, mults[2], iters,
                          time.perf_counter() - t0, float(wk[_NG] * P_UNIT), spread, stages,
                          e["orbit"].spectral_radius, active, problem.gains(wk))
        return stx, {"w": wk, "values": e["values"], "orbit": e["orbit"]}


def _worker_run(spec: dict, o: RobustOptions, k: int, w0):
    search = _WORKER.get("search")
    if search is None:  # a forked worker inherits the caller's progress callback (set before the pool starts)
        search = _WORKER["search"] = _Search(o, Walker(**spec), _WORKER.get("progress"))
    return search.run(k, w0)


_WORKER: dict = {}


def tune_robust(options: RobustOptions | None = None, walker: Walker | None = None, progress=None,
                workers: int | None = None) -> RobustResult:
    """Search all the gains for the largest push every scenario survives within the limits, with Ipopt.

    Parameters
    ----------
    options : RobustOptions, optional
        The settings (defaults: 5 onsets x 2 signs, 4 plants at +-30 % in 3 stages, +-1 cm footholds; F_y >= 50 N,
        mu = 0.6, |tau| <= 600 N m, spectral radius <= 0.5; 2 starts).
    walker : Walker, optional
        The plant, the controller (its ``torso_acceleration`` reading) and the walk options (default ``Walker()``).
    progress : callable, optional
        A ``workbench.core.progress`` callback: one report per start, per solve and per Ipopt iteration (from the
        workers too where they are forked, as on Linux).
    workers : int, optional
        Processes running the starts side by side (default: the cores, at most the starts; 1: this process).

    Returns
    -------
    RobustResult
        Every start and the best gains; ``success`` False if no start succeeded.
    """
    import os
    from concurrent.futures import ProcessPoolExecutor, as_completed

    o = options or RobustOptions()
    if not isinstance(o, RobustOptions):
        raise ParameterError(f"`options` must be a RobustOptions, got a {type(o).__name__}")
    workers = min(o.starts, os.cpu_count() or 1) if workers is None else check_int("workers", workers, 1, 1024)
    t_all = time.perf_counter()
    walker = walker or Walker()
    step_time = walker.gait_params.step_time
    late = [t for t in o.onsets if t + o.push_duration >= step_time]
    if late:
        raise ParameterError(f"`onsets` {late} end at or after the gait's step time {step_time:g} s (with "
                             f"push_duration {o.push_duration:g} s): such a push never acts within its step")
    dt = walker.options.chunk / o.samples_per_chunk
    off = [t for t in o.onsets for e in (t, t + o.push_duration) if abs(e / dt - round(e / dt)) * dt > _T_TOL]
    if off:  # the limits jump at the push's ends, so a sample must lie at each (see _Problem._scenario)
        raise ParameterError(f"`onsets` {sorted(set(off))} (with push_duration {o.push_duration:g} s) start or end "
                             f"off the sample grid of {dt * 1e3:g} ms (SimOptions.chunk / samples_per_chunk): every "
                             f"push must start and end on it")
    base_w = np.r_[np.ones(_NG), min(0.2, 0.5 * o.push_max / P_UNIT)]  # P starts at 20 N m, inside its bound
    v = o.base.as_vector()
    base_w[L.GAINS.index("F0")] = v[L.GAINS.index("F0")] / max(abs(v[L.GAINS.index("F0")]), 100.0)
    w0s = [base_w] + [None] * (o.starts - 1)
    results = [None] * o.starts

    def report(k, n):
        st = results[k][0]
        notify(progress, f"start {k}: {st.message}, {st.wall_time_s:.1f} s", n, o.starts)

    if workers == 1:
        search = _Search(o, walker, progress)
        for k, w0 in enumerate(w0s):
            results[k] = search.run(k, w0)
            report(k, k + 1)
    else:
        import multiprocessing as mp


        method = "fork" if "fork" in mp.get_all_start_methods() else "spawn"
        _WORKER["progress"] = progress  # each forked worker reports its own rounds (not picklable: not sent)
        try:
            with ProcessPoolExecutor(workers, mp_context=mp.get_context(method)) as pool:
                futures = {pool.submit(_worker_run, _walker_spec(walker), o, k, w0): k for k, w0 in enumerate(w0s)}
                for n, fut in enumerate(as_completed(futures), 1):
                    k = futures[fut]
                    results[k] = fut.result()
                    report(k, n)
        finally:
            _WORKER.pop("progress", None)
    starts = [r[0] for r in results]
    good = [k for k, st in enumerate(starts) if st.success]
    if not good:
        return RobustResult(None, False, starts, o, None, math.nan, [], {}, time.perf_counter() - t_all, "failed",
                            "no start succeeded: " + "; ".join(st.message for st in starts))
    kb = max(good, key=lambda k: (starts[k].spread, starts[k].push_Nm))
    st, extra = results[kb]
    msg = (f"best of {len(good)} succeeded start(s): push {st.push_Nm:.0f} N m survived by every scenario at plant "
           f"spread +-{100 * st.spread:.0f} %, spectral radius {st.radius:.4f}, "
           + ("converged" if st.converged else "not converged (the last stage's solves ran out)")
           + f"; active: {', '.join(st.active[:6]) or 'none'}" + (" ..." if len(st.active) > 6 else ""))
    return RobustResult(st.gains, True, starts, o, extra["orbit"], st.push_Nm, list(st.active),
                        {k: [float(x) for x in v] for k, v in extra["values"].items()}, time.perf_counter() - t_all,
                        st.status, msg)
