"""The orbital tuner: Ipopt over the surface parameters for a walking cycle that is stable and physically walkable.

Criterion (``OrbitalOptions.objective``): the spectral radius of dP/dx at the cycle's fixed point (``"radius"``, how
fast the cycle forgets a perturbation) or the Gait Sensitivity Norm (``"gsn"``, how much a torso push moves the
gait indicators), both from ``workbench.stability.orbit``'s exact linearisation. Subject to what makes the walk real
along the whole cycle, the post-impact reaching phase included: stance-foot F_y >= ``grf_min``, |F_x| <= ``mu`` F_y,
|tau_i| <= ``torque_max`` and |det M| >= ``det_M_min`` (eq 31 invertible), and lam0_i alpha0_i >= 0 (the paper's
guideline).

Formulation and derivatives (issue: first derivatives from the exact linearisation, never from differences of
whole walks):

- Variables: u = the 12 surface parameters [lam_a, lam0, alpha0] divided by the paper's values (so u ~ 1 and the
  bounds of ``TuneBounds`` become bounds on u); eta, phi and F0 stay those of ``base``.
- The fixed point enters by implicit differentiation: x*(g) solves P(x*, g) = x* (Newton, warm-started from the
  last iterate's x*), and dx*/dg = (I - P_x)^-1 P_g exactly.
- Path constraints: each is the worst value over the cycle's sample grid (``samples_per_chunk``: every 5 ms, every
  0.5 ms over the first 5 ms after the impact) and its touchdown, and over the samples of the first
  ``transient_steps`` steps from the reference start, where the state's sensitivity Phi(t) is recorded by the
  variational equations; its gradient is c_x (Phi_x(t) dx*/dg + Phi_g(t)) + c_g at the worst point (with the
  touchdown time's and the reference's variation at the touchdown), c_x and c_g by CasADi AD. A max over points
  is not smooth where the worst point jumps; Ipopt's line search copes. ``workbench tune`` walks the result 120
  steps and prints the limits on the finer 1 ms grid.
- Objective gradient: the objective is a function of dP/dx (and, for the GSN, dP/dd and the indicators) at
  (x*(g), g); its total derivative along gain j is a central difference of the exact linearisation along the
  cycle's tangent (x* +- h dx*/dg_j, g +- h e_j): "differencing the exact sensitivities" (two extra
  linearised steps per gain, no Newton). The spectral radius is not smooth where the two largest multipliers
  swap; in practice the largest is a simple real multiplier or a complex pair, where it is smooth.
- Hessian: Ipopt's limited-memory (L-BFGS) approximation: second derivatives of the step map would need the
  variational equations' own variations (a 10 x 32 x 32 tensor per step), and the objective is not smooth
  enough for them to pay.

The module stays whole: the problem, its two CasADi callbacks and the multi-start search share one linearised cycle
per iterate (``_Problem``'s cache), and the options and results are the search's own interface.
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
from workbench.core.validate import (
    SAMPLES_PER_CHUNK_MAX,
    SAMPLES_PER_CHUNK_MIN,
    TOL_MIN,
    check_bool,
    check_choice,
    check_int,
    check_real,
)
from workbench.model.closed_loop import closed_loop_expressions
from workbench.model.control import SurfaceGains, surface_coupling
from workbench.stability.orbit import FloquetResult, OrbitError, StepMap, smoothed_spectral_radius
from workbench.tune.gains_result import GainsResult
from workbench.tune.options import SEED_MAX, STARTS_MAX, TuneBounds
from workbench.walk.walker import Walker

__all__ = ["OrbitalOptions", "OrbitalStart", "OrbitalResult", "tune_orbital", "CONSTRAINTS"]

#: the path constraints (c >= 0), in order
CONSTRAINTS = ("grf_min", "friction", "torque_1", "torque_2", "torque_3", "torque_4", "det_M")
_S = L.SURFACE.size
_FAILED_F, _FAILED_C = 10.0, -1e4  # a point without a walking cycle
#: a random start multiplies each surface parameter by exp(U(-RANDOM_SPREAD, RANDOM_SPREAD)), redrawn up to DRAWS
#: times until it walks a stable cycle (most factors of 2 do not walk at all)
RANDOM_SPREAD, DRAWS = math.log(1.3), 20
_TOP = 4  # the largest multipliers bounded by the epigraph variable of the "radius" objective
#: Loosest ``OrbitalOptions.rtol``, tighter than a walk's ``validate.TOL_MAX``: the tuner differences the exact
#: sensitivities with the relative ``step`` (1e-4), which amplifies the integration error by 1/step, so a looser
#: linearisation gives gradients of noise.
LINEARISATION_RTOL_MAX = 1e-4


@dataclass(frozen=True)
class OrbitalOptions:
    """The orbital tuner's settings, checked at construction (``ParameterError``).

    Attributes
    ----------
    objective : str
        ``"radius"`` (spectral radius of dP/dx), ``"smoothed_radius"`` (its smooth upper bound of Diehl, Mombaur
        and Noll) or ``"gsn"`` (Gait Sensitivity Norm).
    grf_min : float
        Lower bound on the stance foot's vertical force along the cycle (N).
    mu : float
        Friction coefficient: |F_x| <= mu F_y along the cycle.
    torque_max : float
        Bound on every |tau_i| along the cycle (N m).
    det_M_min : float
        Lower bound on |det M| (eq 31) along the cycle.
    starts : int
        Starts: the paper's surface parameters, then seeded random ones that walk a stable cycle (each parameter
        times a log-uniform factor in [1/1.3, 1.3], redrawn until the cycle exists and is stable).
    seed : int
        Seed of the random starts.
    max_iter : int
        Ipopt iterations per start.
    tol : float
        Ipopt's tolerance.
    same_sign : bool
        Constrain lam0_i alpha0_i >= 0.
    bounds : TuneBounds
        Bounds on the surface parameters.
    base : SurfaceGains
        eta, phi and F0 (kept), and the scale of u (its lam_a, lam0 and alpha0; none may be zero).
    step : float
        Relative step of the differences of the exact sensitivities.
    max_radius : float
        With the ``"gsn"`` objective, the largest multipliers' moduli are kept below this: the GSN alone pulls
        towards a barely stable cycle (it fell below the paper's at radius 0.9997), where it is not defined.
    transient_steps : int
        The path constraints also hold over this many steps of the walk from the reference start (the transient
        before the cycle, where the reaching phases are largest), so the result walks inside its limits from there.
    rtol : float
        The linearisation's integration tolerance (rtol = atol), in [``validate.TOL_MIN``,
        ``LINEARISATION_RTOL_MAX``]: the differences above amplify its noise by 1/step.
    samples_per_chunk : int
        The path constraints' grid: samples per 50 ms chunk (10: every 5 ms, every 0.5 ms over the first 5 ms
        after touchdown, where the reaching phase's peaks are); the accepted gains' 120-step walk re-checks them
        every 1 ms.
    trace_bound : float
        1/eps of the ``"smoothed_radius"`` objective (``orbit.smoothed_spectral_radius``).
    """

    objective: str = "radius"
    grf_min: float = 100.0
    mu: float = 0.6
    torque_max: float = 600.0
    det_M_min: float = 0.5
    starts: int = 4
    seed: int = 0
    max_iter: int = 60
    tol: float = 1e-4
    same_sign: bool = True
    bounds: TuneBounds = field(default_factory=lambda: TuneBounds())
    base: SurfaceGains = field(default_factory=SurfaceGains.paper)
    step: float = 1e-4
    transient_steps: int = 6
    max_radius: float = 0.95
    rtol: float = 1e-8
    samples_per_chunk: int = 10
    trace_bound: float = 1000.0

    def __post_init__(self) -> None:
        _set = object.__setattr__
        check_choice("objective", self.objective, ("radius", "smoothed_radius", "gsn"))
        _set(self, "grf_min", check_real("grf_min", self.grf_min, 0.0, unit="N"))
        _set(self, "mu", check_real("mu", self.mu, 0.0, 10.0, lo_open=True))
        _set(self, "torque_max", check_real("torque_max", self.torque_max, 0.0, lo_open=True, unit="N m"))
        _set(self, "det_M_min", check_real("det_M_min", self.det_M_min, 0.0))
        _set(self, "starts", check_int("starts", self.starts, 1, STARTS_MAX, limit="STARTS_MAX"))
        _set(self, "seed", check_int("seed", self.seed, 0, SEED_MAX, limit="SEED_MAX"))
        _set(self, "max_iter", check_int("max_iter", self.max_iter, 1, 100_000))
        _set(self, "tol", check_real("tol", self.tol, 0.0, 1.0, lo_open=True))
        _set(self, "same_sign", check_bool("same_sign", self.same_sign))
        _set(self, "step", check_real("step", self.step, 0.0, 0.1, lo_open=True))
        _set(self, "rtol", check_real("rtol", self.rtol, TOL_MIN, LINEARISATION_RTOL_MAX,
                                      limit="validate.TOL_MIN, LINEARISATION_RTOL_MAX"))
        _set(self, "transient_steps", check_int("transient_steps", self.transient_steps, 0, 1000))
        _set(self, "max_radius", check_real("max_radius", self.max_radius, 0.0, 1.0, lo_open=True))
        _set(self, "samples_per_chunk", check_int("samples_per_chunk", self.samples_per_chunk, SAMPLES_PER_CHUNK_MIN,
                                                  SAMPLES_PER_CHUNK_MAX, limit="SAMPLES_PER_CHUNK_MAX"))
        _set(self, "trace_bound", check_real("trace_bound", self.trace_bound, L.STATE.size, lo_open=True))
        if not isinstance(self.bounds, TuneBounds):
            raise ParameterError(f"`bounds` must be a TuneBounds, got a {type(self.bounds).__name__}")
        if not isinstance(self.base, SurfaceGains):
            raise ParameterError(f"`base` must be a SurfaceGains, got a {type(self.base).__name__}")
        if np.any(L.SURFACE.part(self.base.as_vector(), "lam0") == 0) or np.any(
                L.SURFACE.part(self.base.as_vector(), "alpha0") == 0):
            raise ParameterError("`base` lam0 and alpha0 must be nonzero: they scale the tuner's variables")


@dataclass(frozen=True)
class OrbitalStart(Result):
    """One start: where it began, how Ipopt ended, and what it reached (a ``Result``).

    Attributes
    ----------
    u0 : numpy.ndarray
        (12,) the start (factors of the base's surface parameters).
    status : str
        Ipopt's return status, or why the start was skipped (no walking cycle there).
    success : bool
        Ipopt converged, reached its acceptable level or its iteration limit, at a feasible point (path limits,
        same sign) with a stable cycle that improves on the start.
    iterations : int
        Ipopt iterations.
    wall_time_s : float
        Seconds.
    objective : float
        The criterion reached (spectral radius, or GSN per N m); NaN if none.
    radius : float
        The spectral radius reached.
    gsn : float
        The GSN reached (per N m).
    constraints : dict
        The path constraints' values c (>= 0 satisfied) at the end: name -> value.
    gains : SurfaceGains or None
        The gains reached.
    """

    u0: np.ndarray
    status: str
    success: bool
    iterations: int
    wall_time_s: float
    objective: float
    radius: float
    gsn: float
    constraints: dict
    gains: SurfaceGains | None

    kind = "orbital start"

    @property
    def message(self) -> str:
        """One line: Ipopt's status (or why the start was skipped) and what it reached."""
        if self.status.startswith("skipped"):
            return self.status
        return (f"{self.status} after {self.iterations} iterations: spectral radius {self.radius:.4f}, GSN "
                f"{self.gsn:.3g} per N m" + ("" if self.success else " (not accepted)"))

    def summary(self) -> dict:
        """The start's record.

        Returns
        -------
        dict
            Strict-JSON-safe: the vocabulary, then u0, iterations, objective, radius, gsn (per N m), constraints
            and gains (``to_dict``, or None).
        """
        return self._summary({"u0": self.u0, "iterations": int(self.iterations), "objective": self.objective,
                              "radius": self.radius, "gsn": self.gsn, "constraints": dict(self.constraints),
                              "gains": self.gains.to_dict() if self.gains is not None else None})


@dataclass
class OrbitalResult(GainsResult):
    """What ``tune_orbital`` found (a ``workbench.core.result.Result``); a failed search is a result (``success``
    False), not an exception.

    Attributes
    ----------
    gains : SurfaceGains or None
        The best start's gains.
    success : bool
        Some start succeeded.
    starts : list of OrbitalStart
        Every start, in order.
    options : OrbitalOptions
        The settings.
    orbit : FloquetResult or None
        The best gains' cycle (``StepMap.linearise``).
    active : list of str
        The constraints (and bounds) active at the best point: what limits the criterion.
    wall_time_s : float
        Seconds for the whole search.
    status : str
        Ipopt's return status of the best start, or ``"failed"``.
    message : str
        One line: what was found, or why not.
    """

    gains: SurfaceGains | None
    success: bool
    starts: list
    options: OrbitalOptions
    orbit: FloquetResult | None
    active: list
    wall_time_s: float
    status: str
    message: str

    kind = "orbital tune"

    def summary(self) -> dict:
        """The headline numbers; ``report()`` formats them.

        Returns
        -------
        dict
            Strict-JSON-safe: the vocabulary, then objective, starts (count), solve_time_s (per start),
            spectral_radius and gsn (per N m) of the best cycle (None on failure), active, gains (``to_dict``, or
            None) and orbit (the best cycle's ``FloquetResult.summary()``, or None).
        """
        o = self.orbit
        return self._summary({"objective": self.options.objective, "starts": len(self.starts),
                              "solve_time_s": [s.wall_time_s for s in self.starts],
                              "spectral_radius": o.spectral_radius if o is not None else None,
                              "gsn": o.gsn if o is not None else None, "active": list(self.active),
                              "gains": self.gains.to_dict() if self.gains is not None else None,
                              "orbit": o.summary() if o is not None else None})

    def report(self) -> str:
        """Every start and the result, for a person.

        Returns
        -------
        str
            ``orbital tune: <status>: <message>``, one line per start, then the best.
        """
        lines = [f"orbital tune: {self.status}: {self.message}",
                 f"  objective {self.options.objective}: {len(self.starts)} starts in {self.wall_time_s:.1f} s"]
        for i, s in enumerate(self.starts):
            lines.append(f"  start {i}: {s.status}, {s.iterations} iterations, {s.wall_time_s:.1f} s, radius "
                         f"{s.radius:.4f}, GSN {s.gsn:.3g}" + (" (best)" if s.gains is self.gains and s.gains else ""))
        return "\n".join(lines)


class _Problem:
    """Values and exact first derivatives of the objective and the path constraints at u, cached by u."""

    def __init__(self, step_map: StepMap, options: OrbitalOptions):
        self.map, self.o = step_map, options
        v = options.base.as_vector()
        self.scale = np.asarray(v[:_S], dtype=float)
        self.base = v.copy()
        self.x_star = None
        self.f_scale = 1.0  # the objective Ipopt sees is f / f_scale (the GSN's start value: O(1))
        self.cache: dict = {}
        w = step_map.walker
        x, r, g = ca.SX.sym("x", L.STATE.size), ca.SX.sym("r", L.REFERENCE.size), ca.SX.sym("g", L.GAINS.size)
        _, tau, _, grf, _ = closed_loop_expressions(w.plant, w.controller, x, r, g, None)
        D = w.controller.model.mass_matrix(L.STATE.part(x, "q"))
        _, det = surface_coupling(D, L.GAINS.part(g, "alpha0"))
        c = ca.vertcat(grf[1] - options.grf_min, options.mu * grf[1] - ca.fabs(grf[0]),
                       options.torque_max - ca.fabs(tau), ca.fabs(det) - options.det_M_min)
        # the values at every point, the Jacobians at the worst ones only (a seventh of the points' cost)
        self.path = ca.Function("orbital_path", [x, r, g], [c], ["x", "r", "gains"], ["c"])
        self.path_jac = ca.Function("orbital_path_jac", [x, r, g], [ca.jacobian(c, x), ca.jacobian(c, g)],
                                    ["x", "r", "gains"], ["c_x", "c_g"])
        self.path_r = ca.Function("orbital_path_r", [x, r, g], [ca.jacobian(c, r)], ["x", "r", "gains"], ["c_r"])
        self.ref = step_map.fast.functions["ref"]
        self.refd = step_map.fast.functions["refd"]

    def gains(self, u) -> SurfaceGains:
        v = self.base.copy()
        v[:_S] = self.scale * np.asarray(u, dtype=float)
        return SurfaceGains.from_vector(v, check_sign=False)

    def _objective(self, orbit: FloquetResult) -> float:
        if self.o.objective == "gsn":
            return orbit.gsn
        if self.o.objective == "smoothed_radius":
            return smoothed_spectral_radius(orbit.jacobian, self.o.trace_bound)
        return orbit.spectral_radius

    def _rows(self, g: SurfaceGains, orbit: FloquetResult, xg: np.ndarray):
        """The points the path constraints are checked at, with dx/dg there: every sample of the cycle's step (and
        its touchdown, whose time moves: dt_d/dg), and every sample of the first ``transient_steps`` steps of the
        walk from the reference start (the start does not depend on the gains; each step's start state does,
        chained through the steps' exact Jacobians). None if that walk does not complete them."""
        xs, ts, dx, dt = [], [], [], []
        cyc = self.map.walk(g, 1, x0=orbit.fixed_point, mesh=True)
        m = cyc.mesh
        for i in range(len(m["t_step"])):
            last = i == len(m["t_step"]) - 1
            phi = cyc.dx_minus[0] if last else m["phi"][i]
            xs.append(m["x"][i])
            ts.append(m["t_step"][i])
            dx.append(phi[:, L.SENS_COLUMNS["x"]] @ xg + phi[:, L.SENS_COLUMNS["gains"]][:, :_S])
            d = cyc.d_duration[0]
            dt.append(d[L.SENS_COLUMNS["x"]] @ xg + d[L.SENS_COLUMNS["gains"]][:_S] if last else None)
        K = self.o.transient_steps
        if K:
            tr = self.map.walk(g, K, mesh=True)
            if not tr.success:
                return None
            m = tr.mesh
            start = np.zeros((L.STATE.size, _S))  # d x_k(0) / dg
            for k in range(1, K + 1):
                sel = np.flatnonzero(m["step"] == k)[:-1]  # the samples (the touchdown row left out)
                for i in sel:
                    phi = m["phi"][i]
                    xs.append(m["x"][i])
                    ts.append(m["t_step"][i])
                    dx.append(phi[:, L.SENS_COLUMNS["x"]] @ start + phi[:, L.SENS_COLUMNS["gains"]][:, :_S])
                    dt.append(None)
                J = tr.dx_plus[k - 1]
                start = J[:, L.SENS_COLUMNS["x"]] @ start + J[:, L.SENS_COLUMNS["gains"]][:, :_S]
        return np.array(xs), np.array(ts), dx, dt

    def evaluate(self, u, derivatives: bool):
        key = np.asarray(u, dtype=float).tobytes()
        hit = self.cache.get(key)
        if hit is not None and (hit["d"] or not derivatives):
            return hit
        try:
            g = self.gains(u)
            try:
                orbit = self.map.linearise(g, x0=self.x_star)
            except OrbitError:  # Newton from the last cycle failed: start from a walk
                orbit = self.map.linearise(g)
            if self.o.objective == "gsn" and not orbit.stable:
                raise OrbitError(f"unstable cycle (spectral radius {orbit.spectral_radius:.3f}): no GSN")
        except (OrbitError, ParameterError) as exc:
            # finite but worse than anything walkable in both the objective and the constraints, so Ipopt's filter
            # line search rejects the point and backtracks (an inf reaching Ipopt outside a line search aborts it)
            out = {"f": _FAILED_F, "c": np.full(len(CONSTRAINTS), _FAILED_C), "d": True, "error": str(exc),
                   "m": np.full(_TOP, _FAILED_F), "dm": np.zeros((_TOP, _S)),
                   "df": np.zeros(_S), "dc": np.zeros((len(CONSTRAINTS), _S)), "orbit": None}
            self.cache = {key: out}
            return out
        self.x_star = orbit.fixed_point
        xg = orbit.fixed_point_gains[:, :_S]  # dx*/dg (10, 12), implicit differentiation
        rows = self._rows(g, orbit, xg)
        if rows is None:
            out = {"f": _FAILED_F, "c": np.full(len(CONSTRAINTS), _FAILED_C), "d": True, "orbit": None,
                   "error": "the walk from the reference start does not complete the transient steps",
                   "m": np.full(_TOP, _FAILED_F), "dm": np.zeros((_TOP, _S)), "df": np.zeros(_S),
                   "dc": np.zeros((len(CONSTRAINTS), _S))}
            self.cache = {key: out}
            return out
        x, t, dxdg, dtdg = rows
        r = np.array(self.ref(t[None, :]))
        c = np.array(self.path(x.T, r, g.as_vector()))
        worst = np.argmin(c, axis=1)
        out = {"f": self._objective(orbit), "c": c[np.arange(c.shape[0]), worst], "orbit": orbit, "d": derivatives,
               "m": np.abs(orbit.multipliers[:_TOP]), "error": None}
        if derivatives:
            dc = np.empty((c.shape[0], _S))
            for k, p in enumerate(worst):
                cx, cg = (np.array(v)[k] for v in self.path_jac(x[p], r[:, p], g.as_vector()))
                extra = 0.0
                if dtdg[p] is not None:  # a touchdown: its time moves, and the reference with it
                    _, rdot = self.refd(t[p])
                    cr = np.array(self.path_r(x[p], r[:, p], g.as_vector()))
                    extra = (cr[k] @ np.array(rdot).ravel()) * dtdg[p]
                dc[k] = (cx @ dxdg[p] + cg[:_S] + extra) * self.scale
            df = np.empty(_S)
            dm = np.empty((_TOP, _S))
            h = self.o.step
            state_only = self.o.objective == "radius"
            for j in range(_S):
                dv = np.zeros(L.GAINS.size)
                dv[j] = h * self.scale[j]
                vals, mods = [], []
                for sgn in (1.0, -1.0):
                    gj = SurfaceGains.from_vector(g.as_vector() + sgn * dv, check_sign=False)
                    xj = orbit.fixed_point + sgn * h * self.scale[j] * xg[:, j]
                    s = self.map.step(gj, xj, state_only=state_only)
                    oj = self.map.orbit_at(xj, s, state_only=state_only)
                    vals.append(self._objective(oj))
                    mods.append(np.abs(oj.multipliers[:_TOP]))
                if not all(math.isfinite(v) for v in vals):  # a neighbour crossed radius 1: one-sided, or none
                    finite = [k for k, v in enumerate(vals) if math.isfinite(v)]
                    vals = [out["f"] if not math.isfinite(v) else v for v in vals]
                    df[j] = 0.0 if not finite else (vals[0] - vals[1]) / h
                else:
                    df[j] = (vals[0] - vals[1]) / (2 * h)
                dm[:, j] = (mods[0] - mods[1]) / (2 * h)
            out["df"], out["dc"], out["dm"] = df, dc, dm
        self.cache = {key: out}
        return out


class _Values(ca.Callback):
    """[f, c](u) for Ipopt, with the exact Jacobian callback."""

    def __init__(self, problem: _Problem, n_c: int):
        ca.Callback.__init__(self)
        self.problem, self.n_c = problem, n_c
        self.construct("orbital_values", {"enable_fd": False})

    def get_n_in(self):
        return 1

    def get_n_out(self):
        return 3

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(_S, 1)

    def get_sparsity_out(self, i):
        return [ca.Sparsity.dense(1, 1), ca.Sparsity.dense(self.n_c, 1), ca.Sparsity.dense(_TOP, 1)][i]

    def eval(self, arg):
        e = self.problem.evaluate(np.array(arg[0]).ravel(), derivatives=False)
        return [e["f"] / self.problem.f_scale, e["c"], e["m"]]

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
        return 4

    def get_n_out(self):
        return 3

    def get_sparsity_in(self, i):
        return [ca.Sparsity.dense(_S, 1), ca.Sparsity.dense(1, 1), ca.Sparsity.dense(self.n_c, 1),
                ca.Sparsity.dense(_TOP, 1)][i]

    def get_sparsity_out(self, i):
        return [ca.Sparsity.dense(1, _S), ca.Sparsity.dense(self.n_c, _S), ca.Sparsity.dense(_TOP, _S)][i]

    def eval(self, arg):
        e = self.problem.evaluate(np.array(arg[0]).ravel(), derivatives=True)
        return [e["df"][None, :] / self.problem.f_scale, e["dc"], e["dm"]]


class _IterationCallback(ca.Callback):
    """Ipopt's ``iteration_callback`` for ``casadi.nlpsol``: calls ``report`` with the iterate's outputs by name
    (``x``, ``f``, ``g``, ``lam_x``, ``lam_g`` as numpy arrays), for the tuners' progress lines.

    Parameters
    ----------
    name : str
        The Callback's name.
    n_x, n_g : int
        The NLP's variables and constraints.
    report : callable
        ``report(outputs)`` once per iteration.
    """

    def __init__(self, name: str, n_x: int, n_g: int, report):
        ca.Callback.__init__(self)
        self.n_x, self.n_g, self.report = n_x, n_g, report
        self.construct(name, {})

    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ca.nlpsol_out(i)

    def get_sparsity_in(self, i):
        name = ca.nlpsol_out(i)
        if name in ("x", "lam_x"):
            return ca.Sparsity.dense(self.n_x, 1)
        if name in ("g", "lam_g"):
            return ca.Sparsity.dense(self.n_g, 1)
        return ca.Sparsity.dense(1, 1) if name == "f" else ca.Sparsity(0, 0)

    def eval(self, arg):
        self.report({n: np.array(arg[i]).ravel() for i, n in enumerate(ca.nlpsol_out())
                     if n in ("x", "f", "g", "lam_x", "lam_g")})
        return [0]


def _walker_spec(walker: Walker) -> dict:
    """What rebuilds ``walker`` in a worker process."""
    return {"plant": walker.plant_params, "gait": walker.gait_params, "model": walker.model_params,
            "options": walker.options, "controller": walker.controller_options}


class _Search:
    """One Ipopt problem over u (and t for the epigraph), reused across the starts of one process."""

    def __init__(self, o: OrbitalOptions, walker: Walker, progress=None):
        self.o, self.progress = o, progress
        step_map = StepMap(walker, options=replace(walker.options, rtol=o.rtol, atol=o.rtol,
                                                   samples_per_chunk=o.samples_per_chunk))
        self.problem = problem = _Problem(step_map, o)
        lo, hi = o.bounds.arrays()
        sc = problem.scale
        self.ulo, self.uhi = np.minimum(lo / sc, hi / sc), np.maximum(lo / sc, hi / sc)
        self.epigraph = o.objective == "radius"
        self.n_c = len(CONSTRAINTS) + (4 if o.same_sign else 0) + _TOP
        n_w = _S + (1 if self.epigraph else 0)
        self._values = _Values(problem, len(CONSTRAINTS))
        u = ca.MX.sym("u", _S)
        f, c, m = self._values(u)
        g = [c]
        w = u
        if self.epigraph:  # min t s.t. t >= |mu_i| for the largest multipliers: smooth pieces instead of a max
            t = ca.MX.sym("t")
            w, f = ca.vertcat(u, t), t
            g.append(t - m)
        else:  # the GSN is defined, and meaningful, only well inside the unit circle
            g.append(o.max_radius - m)
        if o.same_sign:
            g.append(L.SURFACE.part(u, "lam0") * L.SURFACE.part(u, "alpha0")
                     * (L.SURFACE.part(sc, "lam0") * L.SURFACE.part(sc, "alpha0")))
        self.iteration = {"n": 0, "start": 0}
        search = self

        def report(out):
            it = search.iteration
            it["n"] += 1
            notify(search.progress, f"  start {it['start']} iteration {it['n']}: {o.objective} {out['f'][0]:.5g}")

        self._iter = _IterationCallback("orbital_progress", n_w, self.n_c, report)
        # L-BFGS started from a constant curvature (20 in the scaled u), so its first steps stay local: with the
        # default scalar start the first quasi-Newton steps leave the region where the cycle exists
        self.solver = ca.nlpsol("orbital", "ipopt", {"x": w, "f": f, "g": ca.vertcat(*g)},
                                {"ipopt.hessian_approximation": "limited-memory",
                                 "ipopt.limited_memory_initialization": "constant",
                                 "ipopt.limited_memory_init_val": 20.0, "ipopt.max_iter": o.max_iter,
                                 "ipopt.tol": o.tol, "ipopt.acceptable_tol": 10 * o.tol, "ipopt.print_level": 0,
                                 "print_time": False, "iteration_callback": self._iter, "ipopt.sb": "yes",
                                 "ipopt.nlp_scaling_method": "gradient-based", "show_eval_warnings": False})

    def run(self, k: int, u0: np.ndarray | None) -> tuple[OrbitalStart, dict]:
        """Start k from u0 (None: a seeded random start that walks a stable cycle, drawn up to ``DRAWS`` times)."""
        o, problem = self.o, self.problem
        self.iteration.update(n=0, start=k)
        t0 = time.perf_counter()
        rng = np.random.default_rng([o.seed, k])
        for _ in range(DRAWS if u0 is None else 1):
            u = u0 if u0 is not None else np.clip(np.exp(rng.uniform(-RANDOM_SPREAD, RANDOM_SPREAD, _S)),
                                                  self.ulo, self.uhi)
            problem.x_star = None
            first = problem.evaluate(u, derivatives=False)
            if first["orbit"] is not None and first["orbit"].stable:
                break
        u0 = u
        if first["orbit"] is None or not first["orbit"].stable:
            why = first["error"] or f"unstable cycle (radius {first['orbit'].spectral_radius:.3f})"
            return OrbitalStart(u0, f"skipped: {why}", False, 0, time.perf_counter() - t0, math.nan, math.nan,
                                math.nan, {}, None), {}
        problem.f_scale = 1.0 if self.epigraph else max(abs(first["f"]), 1e-300)
        w0, wlo, whi = u0, self.ulo, self.uhi
        if self.epigraph:
            w0 = np.r_[u0, first["orbit"].spectral_radius * 1.01]
            wlo, whi = np.r_[self.ulo, 0.0], np.r_[self.uhi, _FAILED_F]
        sol = self.solver(x0=w0, lbx=wlo, ubx=whi, lbg=np.zeros(self.n_c), ubg=np.full(self.n_c, np.inf))
        stats = self.solver.stats()
        uk = np.array(sol["x"]).ravel()[:_S]
        e = problem.evaluate(uk, derivatives=False)
        orb = e["orbit"]
        g_end = problem.gains(uk).as_vector()
        same_sign = not o.same_sign or bool(np.all(L.GAINS.part(g_end, "lam0") * L.GAINS.part(g_end, "alpha0")
                                                   >= -1e-9))
        feasible = orb is not None and orb.stable and bool(np.all(e["c"] >= -1e-6)) and same_sign
        start_value = first["orbit"].spectral_radius if self.epigraph else first["f"]
        end_value = (orb.spectral_radius if self.epigraph else e["f"]) if orb else math.inf
        # a feasible, stable end point is a result even when Ipopt stopped at its iteration limit (the status says
        # so), provided it improves on its start
        ok = feasible and end_value < start_value and stats["return_status"] in (
            "Solve_Succeeded", "Solved_To_Acceptable_Level", "Maximum_Iterations_Exceeded")
        st = OrbitalStart(u0, stats["return_status"], ok, int(stats["iter_count"]), time.perf_counter() - t0,
                          (orb.spectral_radius if self.epigraph else e["f"]) if orb else math.nan,
                          orb.spectral_radius if orb else math.nan, orb.gsn if orb else math.nan,
                          dict(zip(CONSTRAINTS, (float(v) for v in e["c"]))), problem.gains(uk) if orb else None)
        return st, {"u": uk, "c": e["c"], "orbit": orb}


def _worker_run(spec: dict, o: OrbitalOptions, k: int, u0: np.ndarray):
    search = _WORKER.get("search")
    if search is None:
        search = _WORKER["search"] = _Search(o, Walker(**spec))
    return search.run(k, u0)


_WORKER: dict = {}


def tune_orbital(options: OrbitalOptions | None = None, walker: Walker | None = None, progress=None,
                 workers: int | None = None) -> OrbitalResult:
    """Search the surface parameters for the most stable (or least sensitive) walkable cycle with Ipopt.

    Parameters
    ----------
    options : OrbitalOptions, optional
        The settings (defaults: spectral radius, F_y >= 100 N, mu = 0.6, |tau| <= 600 N m, |det M| >= 0.5, 4
        starts).
    walker : Walker, optional
        The plant, controller and walk options (default ``Walker()``).
    progress : callable, optional
        A ``workbench.core.progress`` callback: one report per start (and per Ipopt iteration when serial).
    workers : int, optional
        Processes running the starts side by side (default: the cores, at most the starts; 1: in this process).

    Returns
    -------
    OrbitalResult
        Every start and the best gains; ``success`` False if no start succeeded.
    """
    import os
    from concurrent.futures import ProcessPoolExecutor

    o = options or OrbitalOptions()
    if not isinstance(o, OrbitalOptions):
        raise ParameterError(f"`options` must be an OrbitalOptions, got a {type(o).__name__}")
    workers = min(o.starts, os.cpu_count() or 1) if workers is None else check_int("workers", workers, 1, 1024)
    t_all = time.perf_counter()
    walker = walker or Walker()
    lo, hi = o.bounds.arrays()
    sc = o.base.as_vector()[:_S]
    ulo, uhi = np.minimum(lo / sc, hi / sc), np.maximum(lo / sc, hi / sc)
    u0s = [np.clip(np.ones(_S), ulo, uhi)] + [None] * (o.starts - 1)
    results = [None] * o.starts
    if workers == 1:
        search = _Search(o, walker, progress)
        for k, u0 in enumerate(u0s):
            results[k] = search.run(k, u0)
            st = results[k][0]
            notify(progress, f"start {k}: {st.status}, radius {st.radius:.4f}, GSN {st.gsn:.3g}, "
                             f"{st.wall_time_s:.1f} s", k + 1, o.starts)
    else:
        import multiprocessing as mp

        # fork: the workers inherit the loaded library and need no importable __main__ (spawn would re-run it)
        method = "fork" if "fork" in mp.get_all_start_methods() else "spawn"
        with ProcessPoolExecutor(workers, mp_context=mp.get_context(method)) as pool:
            futures = {pool.submit(_worker_run, _walker_spec(walker), o, k, u0): k for k, u0 in enumerate(u0s)}
            from concurrent.futures import as_completed

            for n, fut in enumerate(as_completed(futures), 1):
                k = futures[fut]
                results[k] = fut.result()
                st = results[k][0]
                notify(progress, f"start {k}: {st.status}, radius {st.radius:.4f}, GSN {st.gsn:.3g}, "
                                 f"{st.wall_time_s:.1f} s", n, o.starts)
    starts = [r[0] for r in results]
    good = [k for k, st in enumerate(starts) if st.success]
    if not good:
        return OrbitalResult(None, False, starts, o, None, [], time.perf_counter() - t_all, "failed",
                             "no start succeeded: " + "; ".join(st.status for st in starts))
    kb = min(good, key=lambda k: starts[k].objective)
    st, extra = results[kb]
    uk, cv = extra["u"], extra["c"]
    active = [name for name, v in zip(CONSTRAINTS, cv) if v < 1e-3 * max(1.0, abs(v) + 1.0)]
    active += [f"bound {L.SURFACE.names[i // 4]}[{i % 4}]" for i in range(_S)
               if min(uk[i] - ulo[i], uhi[i] - uk[i]) < 1e-6]
    orb = extra["orbit"]
    msg = (f"best of {len(good)} succeeded start(s): spectral radius {orb.spectral_radius:.4f}, GSN {orb.gsn:.3g} "
           f"per N m; active: {', '.join(active) or 'none'}")
    return OrbitalResult(st.gains, True, starts, o, orb, active, time.perf_counter() - t_all, st.status, msg)
