"""Search of the surface parameters (lam_a, lam0, alpha0) that maximise the minimum frozen-time margin (Ipopt).

Smooth epigraph form: maximise sigma subject to, at every gait sample t_k, the characteristic polynomial of
A(t_k) + sigma I being Hurwitz, i.e. every eigenvalue of A(t_k) has real part below -sigma. The polynomial is
normalised to s = omega z (coefficients b_k / omega^(6-k), dimensionless, ``frequency_scale`` = omega) and the
constraints are its coefficients b5..b0 >= 0 and its Hurwitz determinants Delta_2..Delta_5 >= 0. These are the
Routh-Hurwitz conditions of the spec written without divisions (the Routh first column is b6, Delta_1 = b5,
Delta_2/Delta_1 = c1, Delta_3/Delta_2 = d1, Delta_4/Delta_3 = e1, Delta_5/Delta_4 = f1, b0): polynomial, so Ipopt
never meets the poles of c1, d1, e1 when it crosses the boundary. No eigenvalue and no min() enter the problem;
eigenvalues are only used to initialise sigma at each start and to check the result on a dense grid afterwards.

eta does not enter A(t). It is chosen after the solve (``eta_rule``): the impact's velocity jump at the end of the
reference step throws the state off the surfaces by s+ (evaluated with the law's own s); the reaching time of eq 29 is
|s_i+| / eta_i, so eta_i = |s_i+| / (``reach_fraction`` T) reaches the surfaces within that fraction of the step.
The robustness term adds torques W k sat(s/phi) with W = -d tau / d(k sat) = d tau / d ddq_a^d (from the law by AD);
eta is then scaled down uniformly if max over the gait of sum_j |W_ij| eta_j exceeds ``robust_torque_max`` and kept
within [``eta_min``, ``eta_max``].
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from .control import SurfaceGains, sliding_mode_law
from .errors import ParameterError
from .gait import Gait
from .layout import GAINS, SURFACE
from .model import Biped
from .progress import notify
from .stability import (
    N_COEF,
    Stability,
    margin_of_matrices,
    stability_analysis,
    structured_charpoly_expr,
    torso_row_expr,
)
from .validate import check_bool, check_choice, check_int, check_real

__all__ = ["tune", "TuneOptions", "EtaRule", "TuneResult", "TuneStart", "TuneProblem", "TuneBounds", "eta_rule",
           "add_cli"]

#: the NLP's decision vector: the surface parameters (the first _NZ gains, SURFACE), then the margin sigma
_NZ = SURFACE.size
_SIGMA = _NZ

_SAMPLE_GAINS = SurfaceGains.paper()


@dataclass(frozen=True)
class TuneBounds:
    """Bounds on every tuned gain (lam_a in 1/s, lam0 in 1/s, alpha0 dimensionless), applied to all four joints."""

    lam_a: tuple = (1.0, 60.0)
    lam0: tuple = (-300.0, 300.0)
    alpha0: tuple = (-40.0, 40.0)

    def __post_init__(self) -> None:
        for name in ("lam_a", "lam0", "alpha0"):
            lo, hi = (float(v) for v in getattr(self, name))
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise ParameterError(f"`bounds.{name}`=({lo}, {hi}) must be finite with lower < upper")
            object.__setattr__(self, name, (lo, hi))
        if self.lam_a[0] <= 0:
            raise ParameterError(f"`bounds.lam_a` lower bound {self.lam_a[0]} must be > 0 (lam_a positive diagonal)")

    def arrays(self):
        lo = np.r_[[self.lam_a[0]] * 4, [self.lam0[0]] * 4, [self.alpha0[0]] * 4]
        hi = np.r_[[self.lam_a[1]] * 4, [self.lam0[1]] * 4, [self.alpha0[1]] * 4]
        return lo, hi


@dataclass(frozen=True)
class EtaRule:
    """How ``eta_rule`` picks eta after the solve (eta does not enter A(t); see the module docstring).

    Attributes
    ----------
    reach_fraction : float
        The surfaces are reached within this fraction of the step time after the impact's jump (0, 1].
    robust_torque_max : float
        eta is scaled down so the robustness term's peak torque over the gait stays below this (N m).
    eta_min, eta_max : float
        eta is kept within these (1/s^2).
    samples : int
        Gait samples for the peak torque.
    """

    reach_fraction: float = 0.2
    robust_torque_max: float = 200.0
    eta_min: float = 5.0
    eta_max: float = 400.0
    samples: int = 101

    def __post_init__(self) -> None:
        _set = object.__setattr__
        _set(self, "reach_fraction", check_real("reach_fraction", self.reach_fraction, 0, 1, lo_open=True,
                                                limit="a fraction of the step time"))
        _set(self, "robust_torque_max", check_real("robust_torque_max", self.robust_torque_max, 0, lo_open=True,
                                                   unit="N m"))
        _set(self, "eta_min", check_real("eta_min", self.eta_min, 0, lo_open=True))
        _set(self, "eta_max", check_real("eta_max", self.eta_max, self.eta_min, limit="`eta_min`"))
        _set(self, "samples", check_int("samples", self.samples, 2, 100_000))


@dataclass(frozen=True)
class TuneOptions:
    """The frozen-time tuner's settings (``tune``).

    Attributes
    ----------
    samples : int
        Gait samples N the margin is maximised over.
    starts : int
        Starts of the multi-start: the paper's gains, the paper's with lam0 and alpha0 negated, then seeded random
        points.
    seed : int
        Seed of the random starts.
    same_sign : bool
        Constrain lam0_i alpha0_i >= 0 (the paper's guideline).
    det_M_min : float or None
        Constrain |det M| >= this at every sample, on the side of det M's sign at the start (None: off).
    bounds : TuneBounds
        Bounds on every tuned gain.
    dense_samples : int
        The best start is re-checked by eigenvalues on this many samples.
    frequency_scale : float
        omega (1/s) scaling the characteristic polynomial's coefficients to O(1).
    hessian : str
        "exact" or "limited-memory" (Ipopt).
    max_iter : int
        Ipopt iterations per solve.
    eta : EtaRule
        How eta is chosen after the solve.
    slots : int
        Sample slots of the NLP solved by sample exchange.
    compiled : bool
        Evaluate the NLP's functions as cached C.
    """

    samples: int = 200
    starts: int = 4
    seed: int = 0
    same_sign: bool = True
    det_M_min: float | None = 0.5
    bounds: TuneBounds = field(default_factory=lambda: TuneBounds())
    dense_samples: int = 2000
    frequency_scale: float = 10.0
    hessian: str = "exact"
    max_iter: int = 300
    eta: EtaRule = field(default_factory=lambda: EtaRule())
    slots: int = 64
    compiled: bool = True

    def __post_init__(self) -> None:
        _set = object.__setattr__
        _set(self, "samples", check_int("samples", self.samples, 2, 100_000, limit="sample times over one step"))
        _set(self, "starts", check_int("starts", self.starts, 1, 10_000))
        _set(self, "seed", check_int("seed", self.seed, 0, 2**63 - 1))
        _set(self, "same_sign", check_bool("same_sign", self.same_sign))
        _set(self, "det_M_min", check_real("det_M_min", self.det_M_min, 0, optional=True))
        _set(self, "dense_samples", check_int("dense_samples", self.dense_samples, 2, 1_000_000))
        _set(self, "frequency_scale", check_real("frequency_scale", self.frequency_scale, 0, lo_open=True,
                                                 unit="1/s"))
        check_choice("hessian", self.hessian, ("exact", "limited-memory"))
        _set(self, "max_iter", check_int("max_iter", self.max_iter, 1, 1_000_000))
        _set(self, "slots", check_int("slots", self.slots, 2, 100_000))
        _set(self, "compiled", check_bool("compiled", self.compiled))
        if not isinstance(self.bounds, TuneBounds):
            raise ParameterError(f"`bounds` must be a TuneBounds, got a {type(self.bounds).__name__}")
        if not isinstance(self.eta, EtaRule):
            raise ParameterError(f"`eta` must be an EtaRule, got a {type(self.eta).__name__}")


def _hurwitz_determinants(b):
    """Delta_1..Delta_5 of the degree-6 polynomial [b6..b0] (the Hurwitz matrix's leading principal minors)."""
    n = 6

    def coef(i):
        return b[i] if 0 <= i <= n else 0

    H = ca.SX.zeros(n, n)
    for r in range(n):
        for c in range(n):
            H[r, c] = coef(2 * c - r + 1)
    return ca.vertcat(*[ca.det(H[:k, :k]) for k in range(1, n)])


class TuneProblem:
    """The NLP with ``slots`` sample slots, built (and compiled, cached) once and reused for every start and call.

    The gait enters only as numbers: the parameter holds, per slot, the ``N_COEF`` closed-form coefficients of a
    sample (``Stability.coefficients``), then the det M side (+-1). A slot's constraints are switched off by an
    infinite lower bound, so the same compiled NLP serves any N: ``tune`` fills the slots with a subset of the N
    samples and exchanges samples until the solution satisfies the constraints at all N of them (``_solve_on_grid``).
    One slot: b5..b0 of the normalised polynomial of A + sigma I (s = omega z) and its Hurwitz determinants
    Delta_2..Delta_5, then det M; and lam0_i alpha0_i (same sign).
    """

    def __init__(self, stability: Stability, slots: int = 64, frequency_scale: float = 10.0,
                 hessian: str = "exact", max_iter: int = 300, tol: float = 1e-6, compiled: bool = True):
        if not (frequency_scale > 0 and math.isfinite(frequency_scale)):
            raise ParameterError(f"`frequency_scale`={frequency_scale} must be a positive number (1/s)")
        self.stability = stability
        self.slots = M = int(slots)
        self.frequency_scale = omega = float(frequency_scale)
        z = ca.SX.sym("z", 12)
        sigma = ca.SX.sym("sigma")
        c = ca.SX.sym("c", N_COEF)
        gains = ca.vertcat(z, ca.DM(_SAMPLE_GAINS.as_vector()[_NZ:]))  # eta, phi, F0 do not enter A
        row, det_M = torso_row_expr(c, gains)
        scale = ca.DM([omega ** -(6 - k) for k in (6, 5, 4, 3, 2, 1, 0)])
        b = structured_charpoly_expr(row, gains, sigma) * scale
        cons = ca.vertcat(b[1:], _hurwitz_determinants(b)[1:], det_M)
        self.n_per_slot = int(cons.numel())
        self.n_hurwitz = self.n_per_slot - 1
        sample = ca.Function("tune_slot", [c, z, sigma], [cons])
        X = ca.MX.sym("x", _NZ + 1)
        P = ca.MX.sym("p", N_COEF * M + 1)
        Cs = ca.reshape(P[:N_COEF * M], N_COEF, M)
        G = sample.map(M, "serial")(Cs, X[:_NZ], X[_SIGMA])
        G = ca.vertcat(G[:self.n_hurwitz, :], P[-1] * G[self.n_hurwitz, :])
        g = ca.vertcat(ca.vec(G), X[SURFACE["lam0"]] * X[SURFACE["alpha0"]])
        opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.max_iter": int(max_iter),
                "ipopt.tol": tol, "ipopt.acceptable_tol": 1e-4, "ipopt.hessian_approximation": hessian,
                "ipopt.mu_strategy": "adaptive"}
        nlp = {"x": X, "p": P, "f": -X[_SIGMA], "g": g}
        solver = ca.nlpsol("tune", "ipopt", nlp, opts)
        self.compiled, self.message = False, "CasADi interpreter"
        if compiled:
            from .codegen import compile_library

            names = ["nlp_f", "nlp_g", "nlp_grad_f", "nlp_jac_g", "nlp_grad"] + (
                ["nlp_hess_l"] if hessian == "exact" else [])
            lib = compile_library([solver.oracle()] + [solver.get_function(n) for n in names],
                                  f"tune_nlp_{M}_{'exact' if hessian == 'exact' else 'lbfgs'}_{_tag(omega)}")
            if not lib.fallback:
                solver = str(lib.path)
                self.compiled, self.message = True, lib.summary()
        # Ipopt with the adaptive barrier update first; the monotone (Fiacco-McCormick) update as the fallback of
        # a failed round (each finds optima the other misses on this nonsmooth max-min problem).
        self.solvers = [ca.nlpsol("tune", "ipopt", solver if isinstance(solver, str) else nlp, opts),
                        ca.nlpsol("tune_monotone", "ipopt", solver if isinstance(solver, str) else nlp,
                                  {**opts, "ipopt.mu_strategy": "monotone"})]
        self.solver = self.solvers[0]

    def parameters(self, coef: np.ndarray, det_sign: float) -> np.ndarray:
        """The NLP parameter for the samples ``coef`` (N_COEF, m <= slots); unused slots repeat the first sample."""
        m = coef.shape[1]
        if m > self.slots:
            raise ParameterError(f"{m} samples do not fit in the NLP's `slots`={self.slots}")
        full = np.concatenate([coef, np.repeat(coef[:, :1], self.slots - m, axis=1)], axis=1)
        return np.r_[full.ravel(order="F"), det_sign]

    def bounds_g(self, m: int, det_M_min: float | None, same_sign: bool):
        """Lower/upper bounds of g with the first ``m`` slots active."""
        per = np.r_[np.zeros(self.n_hurwitz), det_M_min if det_M_min is not None else -np.inf]
        lbg = np.r_[np.tile(per, m), np.full(self.n_per_slot * (self.slots - m), -np.inf),
                    np.full(4, 0.0 if same_sign else -np.inf)]
        return lbg, np.full(lbg.size, np.inf)


def _tag(x: float) -> str:
    return f"{x:g}".replace(".", "p").replace("-", "m")


@dataclass
class TuneStart:
    """One Ipopt run: its start point, status, iterations, wall time (s) and the (sampled) margin it reached."""

    x0: np.ndarray
    status: str
    success: bool
    iterations: int
    time: float
    sigma: float
    margin_dense: float
    gains: SurfaceGains | None
    rounds: int = 1


@dataclass
class TuneResult:
    """The tuned gains and how they were found.

    ``margin`` is re-checked with exact eigenvalues on ``dense_samples`` reference samples (1/s); ``sigma`` is the
    epigraph variable Ipopt reached on the N samples; a failed search has ``success`` False and ``gains`` None.
    """

    gains: SurfaceGains | None
    margin: float
    sigma: float
    status: str
    success: bool
    message: str
    iterations: int
    starts: list = field(default_factory=list)
    samples: int = 0
    dense_samples: int = 0
    paper_margin: float = float("nan")
    det_M_range: tuple = (float("nan"), float("nan"))
    eta_info: dict = field(default_factory=dict)
    build_time: float = 0.0

    @property
    def solve_times(self) -> list:
        return [s.time for s in self.starts]

    def summary(self) -> dict:
        """The headline numbers (JSON-ready); ``report()`` formats them."""
        g = self.gains
        return {"status": self.status, "success": self.success, "message": self.message, "margin": self.margin,
                "sigma": self.sigma, "paper_margin": self.paper_margin, "samples": self.samples,
                "dense_samples": self.dense_samples, "starts": len(self.starts), "build_time_s": self.build_time,
                "solve_time_s": self.solve_times, "det_M_range": list(self.det_M_range),
                "gains": g.to_dict() if g is not None else None, "eta_rule": self.eta_info}

    def report(self) -> str:
        """``summary()`` as text, one line per start."""
        lines = [f"tune: {self.status}: {self.message}",
                 f"  samples N = {self.samples}, starts = {len(self.starts)}, NLP build {self.build_time:.2f} s, "
                 f"solve time per start {np.mean(self.solve_times) if self.starts else float('nan'):.2f} s "
                 f"(max {max(self.solve_times, default=float('nan')):.2f} s)",
                 f"  paper's gains margin (dense eigenvalues): {self.paper_margin:+.4g} 1/s"]
        if self.gains is not None:
            g = self.gains
            lines += [f"  tuned margin (dense eigenvalues, {self.dense_samples} samples): {self.margin:+.4g} 1/s; "
                      f"epigraph sigma on the N samples {self.sigma:+.4g} 1/s",
                      f"  lam_a = {np.round(g.lam_a, 3).tolist()}, lam0 = {np.round(g.lam0, 3).tolist()}, "
                      f"alpha0 = {np.round(g.alpha0, 3).tolist()}, eta = {np.round(g.eta, 2).tolist()}",
                      f"  det M over the gait in [{self.det_M_range[0]:.3g}, {self.det_M_range[1]:.3g}]"]
        for i, s in enumerate(self.starts):
            lines.append(f"  start {i}: {s.status}, {s.iterations} it, {s.time:.2f} s, sigma {s.sigma:+.4g}, "
                         f"dense {s.margin_dense:+.4g}")
        lines.append("  (a frozen-time margin is not a proof of walking stability: check by walking, --verify)")
        return "\n".join(lines)

    def save(self, path) -> None:
        """Write the gains (``SurfaceGains.to_dict``) as JSON; the tuning record goes under the key "tune" only when
        ``include_record`` ... see ``SurfaceGains.save`` for the plain gains file that ``simulate --gains`` reads."""
        if self.gains is None:
            raise ParameterError(f"`gains` is None: the search failed ({self.status}); nothing to save")
        self.gains.save(path)


def eta_rule(gains: SurfaceGains, gait: Gait | None = None, model: Biped | None = None,
             rule: EtaRule | None = None):
    """eta from the reaching time after the impact jump, capped by the robustness term's peak torque (see module).

    Returns (eta (4,), info dict with s_plus, reach time, peak robust torque).
    """
    rule = rule or EtaRule()
    reach_fraction, robust_torque_max = rule.reach_fraction, rule.robust_torque_max
    eta_min, eta_max, samples = rule.eta_min, rule.eta_max, rule.samples
    gait = gait or Gait()
    model = model or Biped(gait.biped)
    T = gait.step_time
    t = ca.SX.sym("t")
    q = ca.SX.sym("q", 5)
    dq = ca.SX.sym("dq", 5)
    gv = ca.SX.sym("g", GAINS.size)
    q_d, dq_d, ddq_d = gait.reference(t)
    D = model.mass_matrix(q)
    f = model.coriolis(q, dq) + model.gravity(q)
    ddq_free = ca.SX.sym("ddq_d", 5)
    law = sliding_mode_law(D, f, q - q_d, dq - dq_d, ddq_free, gv, robust=False)
    s_fun = ca.Function("s", [t, q, dq, gv, ddq_free], [law["s"]])
    W_fun = ca.Function("W", [t, q, dq, gv, ddq_free], [ca.jacobian(law["tau"], ddq_free[:4])])
    gvec = gains.as_vector()
    qT, dqT, _ = gait.reference(T)
    q_plus, dq_plus, _ = model.impact(qT, dqT)
    s_plus = np.abs(np.array(s_fun(0.0, q_plus, dq_plus, gvec, gait.reference(0.0)[2])).ravel())
    eta = np.maximum(s_plus / (reach_fraction * T), eta_min)
    ts = np.linspace(0.0, T, samples)
    ref = gait.reference.map(samples)(ts)
    W = np.array(W_fun.map(samples)(ts, ref[0], ref[1], gvec, ref[2])).reshape(4, samples, 4).transpose(1, 0, 2)
    peak = float(np.max(np.abs(W) @ eta))
    factor = min(1.0, robust_torque_max / peak) if peak > 0 else 1.0
    eta = np.clip(eta * factor, eta_min, eta_max)
    info = {"s_plus": s_plus.tolist(), "reach_time_s": (s_plus / eta).tolist(),
            "peak_robust_torque_Nm": float(np.max(np.abs(W) @ eta)), "torque_cap_factor": factor,
            "reach_fraction": reach_fraction, "robust_torque_max": robust_torque_max}
    return eta, info


_PROBLEMS: dict = {}


def _problem(S: Stability, slots, frequency_scale, hessian, max_iter, compiled=True) -> tuple[TuneProblem, float]:
    key = (slots, frequency_scale, hessian, max_iter, compiled)  # the NLP holds no gait number: one per key
    if key in _PROBLEMS:
        return _PROBLEMS[key], 0.0
    t0 = time.perf_counter()
    prob = TuneProblem(S, slots, frequency_scale, hessian, max_iter, compiled=compiled)
    _PROBLEMS[key] = prob
    return prob, time.perf_counter() - t0


def _random_start(rng: np.random.Generator, lo: np.ndarray, hi: np.ndarray, same_sign: bool) -> np.ndarray:
    lam_a = np.exp(rng.uniform(np.log(lo[0]), np.log(hi[0]), 4))
    mag0 = np.exp(rng.uniform(np.log(max(1.0, 1e-3 * hi[4])), np.log(hi[4]), 4))
    maga = np.exp(rng.uniform(np.log(max(0.1, 1e-3 * hi[8])), np.log(hi[8]), 4))
    sign0 = rng.choice([-1.0, 1.0], 4)
    signa = sign0 if same_sign else rng.choice([-1.0, 1.0], 4)
    return np.clip(np.r_[lam_a, sign0 * mag0, signa * maga], lo, hi)


class _Grid:
    """The N gait samples of a tune call: closed-form coefficients, compiled A and det M over all of them."""

    def __init__(self, S: Stability, samples: int):
        self.S = S
        self.n = samples
        self.coef = S.coefficients(S.sample_times(samples))
        self._coef_dm = ca.DM(self.coef)
        self._A = S.margin_functions(samples)["A"]
        self._det = S.det_M_compact.map(samples)
        self._rest = _SAMPLE_GAINS.as_vector()[_NZ:]

    def sigmas(self, z) -> np.ndarray:
        gv = np.r_[z[:_NZ], self._rest]
        A = np.array(self._A(self._coef_dm, gv)).reshape(6, self.n, 6).transpose(1, 0, 2)
        return margin_of_matrices(A)

    def dets(self, z) -> np.ndarray:
        return np.array(self._det(self._coef_dm, np.r_[z[:_NZ], self._rest])).ravel()


def _solve_on_grid(prob: TuneProblem, grid: _Grid, g0, lo, hi, det_M_min, same_sign, max_rounds: int = 10):
    """Solve the N-sample NLP by sample exchange; returns (x, status, success, iterations, time, rounds).

    Start with a coarse subset of the N samples (all of them if they fit in the slots); after each Ipopt solve,
    check every one of the N samples (eigenvalue margin >= sigma, det M bound); add the violated samples (most
    violated first) and solve again from the solution. The problem with fewer samples is a relaxation, so a solution
    that satisfies all N samples is a KKT point of the full N-sample problem (the added constraints are inactive).
    """
    n, slots = grid.n, prob.slots
    m0 = n if n <= slots else min(slots, 48)
    active = np.unique(np.round(np.linspace(0, n - 1, m0)).astype(int))
    sig = grid.sigmas(g0)
    dets = grid.dets(g0)
    det_sign = 1.0 if np.median(dets) >= 0 else -1.0
    x0 = np.r_[g0, sig[active].min() - 1.0]
    lbx, ubx = np.r_[lo, -1e4], np.r_[hi, 1e4]
    iters, elapsed, status, ok, x = 0, 0.0, "not_run", False, x0
    for rounds in range(1, max_rounds + 1):
        lbg, ubg = prob.bounds_g(active.size, det_M_min, same_sign)
        for solver in prob.solvers:
            t0 = time.perf_counter()
            sol = solver(x0=x0, p=prob.parameters(grid.coef[:, active], det_sign), lbx=lbx, ubx=ubx,
                         lbg=lbg, ubg=ubg)
            elapsed += time.perf_counter() - t0
            stats = solver.stats()
            iters += int(stats["iter_count"])
            status = stats["return_status"]
            ok = bool(stats["success"]) or status == "Solved_To_Acceptable_Level"
            x = np.array(sol["x"]).ravel()
            if ok:
                break
        if not ok:
            return x, status, False, iters, elapsed, rounds
        sig = grid.sigmas(x)
        tol = 1e-4 * (1.0 + abs(x[_SIGMA]))
        bad = sig < x[_SIGMA] - tol
        if det_M_min is not None:
            bad |= det_sign * grid.dets(x) < det_M_min - 1e-6
        bad[active] = False  # active samples are Ipopt's own (feasible to its tolerance)
        if not bad.any():
            return x, status, True, iters, elapsed, rounds
        new = np.flatnonzero(bad)
        new = new[np.argsort(sig[new])][:max(0, min(8, slots - active.size))]
        if new.size == 0:
            return x, "Grid_Not_Satisfied", False, iters, elapsed, rounds
        active = np.union1d(active, new)
        x0 = np.r_[x[:_NZ], min(x[_SIGMA], sig[active].min()) - 1e-3 * (1.0 + abs(x[_SIGMA]))]
    if ok:
        status, ok = "Grid_Not_Satisfied", False
    return x, status, ok, iters, elapsed, max_rounds


def tune(gait: Gait | None = None, model: Biped | None = None, options: TuneOptions | None = None, x0=None,
         progress=None) -> TuneResult:
    """Maximise the minimum frozen-time margin over ``options.samples`` gait samples (Ipopt), multi-start.

    Starts: the paper's gains (clipped into ``options.bounds``), the paper's with lam0 and alpha0 negated, then
    seeded random points; ``options.starts`` counts them all (``x0``, 12 gains, replaces the first). Switchable
    constraints: ``same_sign`` (lam0_i alpha0_i >= 0), ``det_M_min`` (|det M| >= det_M_min at every sample, on the
    side of det M's sign at the start; None: off), ``bounds`` (every gain). Each start solves the N-sample problem by
    sample exchange in an NLP of ``slots`` samples (``_solve_on_grid``; ``compiled``: its functions as cached C). The
    best converged start is re-checked by eigenvalues on ``dense_samples`` samples, and eta is set by ``eta_rule``
    with ``options.eta``. ``progress``: a ``workbench.progress`` callback (``print`` works), after each phase and
    start.
    """
    o = options or TuneOptions()
    if not isinstance(o, TuneOptions):
        raise ParameterError(f"`options` must be a TuneOptions, got a {type(o).__name__}")
    samples, starts, seed, same_sign, det_M_min = o.samples, o.starts, o.seed, o.same_sign, o.det_M_min
    bounds, dense_samples, slots = o.bounds, o.dense_samples, o.slots

    def say(message: str, done: int | None = None, total: int | None = None) -> None:
        notify(progress, message, done, total)

    gait = gait or Gait()
    S = stability_analysis(gait, model)
    lo, hi = bounds.arrays()
    say(f"tune: building the NLP ({slots} sample slots) ...")
    prob, build_time = _problem(S, slots, o.frequency_scale, o.hessian, o.max_iter, o.compiled)
    t0 = time.perf_counter()
    grid = _Grid(S, samples)
    build_time += time.perf_counter() - t0
    say(f"tune: NLP ready ({build_time:.2f} s; {prob.message})")
    margin_dense = S.margin_fn(dense_samples)
    rest = _SAMPLE_GAINS.as_vector()[_NZ:]
    paper = SurfaceGains.paper().as_vector()[:_NZ]
    rng = np.random.default_rng(seed)
    points = [np.clip(paper, lo, hi), np.clip(paper * np.r_[np.ones(4), -np.ones(8)], lo, hi)]
    if x0 is not None:
        points[0] = np.clip(np.asarray(x0, dtype=float).ravel()[:_NZ], lo, hi)
    while len(points) < starts:
        points.append(_random_start(rng, lo, hi, same_sign))
    points = points[:starts]
    records = []
    for i, g0 in enumerate(points):
        zz, status, ok, iters, el, rounds = _solve_on_grid(prob, grid, g0, lo, hi, det_M_min, same_sign)
        gains = None
        dense = float("nan")
        try:
            gains = SurfaceGains.from_vector(np.r_[zz[:_NZ], rest], check_sign=False)
            dense = margin_dense(gains.as_vector())
        except ParameterError:
            ok = False
        records.append(TuneStart(g0, status, ok, iters, el, float(zz[_SIGMA]), dense, gains, rounds))
        say(f"tune: start {i + 1}/{len(points)}: {status}, {iters} iterations in {rounds} exchange round(s), "
            f"{el:.2f} s, sigma {zz[_SIGMA]:+.4g}, dense margin {dense:+.4g} 1/s", i + 1, len(points))
    paper_margin = margin_dense(SurfaceGains.paper().as_vector())
    good = [r for r in records if r.success and np.isfinite(r.margin_dense)]
    if not good:
        return TuneResult(None, float("nan"), float("nan"), "failed", False,
                          "no start converged: " + "; ".join(r.status for r in records), 0, records, samples,
                          dense_samples, paper_margin, build_time=build_time)
    best = max(good, key=lambda r: r.margin_dense)
    eta, info = eta_rule(best.gains, gait, S.model, o.eta)
    gains = dataclasses.replace(best.gains, eta=tuple(eta))
    dets = np.array(S.det_M_compact.map(dense_samples)(S.coefficients(S.sample_times(dense_samples)),
                                                      gains.as_vector())).ravel()
    msg = (f"best of {len(good)} converged start(s): margin {best.margin_dense:+.4g} 1/s by eigenvalues on "
           f"{dense_samples} samples (Ipopt sigma {best.sigma:+.4g} on {samples})")
    if best.margin_dense < best.sigma - 1e-3 * max(1.0, abs(best.sigma)):
        msg += "; the dense grid finds a smaller margin than the N samples: raise `samples`"
    return TuneResult(gains, best.margin_dense, best.sigma, best.status, True, msg, best.iterations, records,
                      samples, dense_samples, paper_margin, (float(dets.min()), float(dets.max())), info, build_time)


# ---------------------------------------------------------------------------------------------------------------
# CLI
# ---------------------------------------------------------------------------------------------------------------

def add_cli(subparsers) -> None:
    from .cli import finite_float, positive_int

    p = subparsers.add_parser("tune", help="search surface gains maximising the frozen-time Hurwitz margin (Ipopt)",
                              formatter_class=argparse.ArgumentDefaultsHelpFormatter,
                              description="Search surface gains maximising the minimum frozen-time Hurwitz margin "
                                          "(Ipopt); write them to the file --out. Exit 0 on success, 3 if no start "
                                          "converged or the --verify walk failed, 2 on a usage error (checked "
                                          "before the search).")
    p.add_argument("--samples", type=positive_int, default=200, help="gait samples N in the NLP")
    p.add_argument("--starts", type=positive_int, default=4, help="number of starts (paper, paper mirrored, random)")
    p.add_argument("--seed", type=int, default=0, help="seed of the random starts")
    p.add_argument("--out", type=Path, default=Path("gains.json"), metavar="FILE",
                   help="gains JSON written to exactly this file name (not a folder)")
    p.add_argument("--no-same-sign", action="store_true", help="drop the lam0_i alpha0_i >= 0 constraint")
    p.add_argument("--det-min", type=finite_float, default=0.5,
                   help="bound |det M| >= this over the gait (<0: off)")
    p.add_argument("--verify", action="store_true", help="simulate 120 steps with the tuned gains")
    p.set_defaults(func=_run_cli)


def _run_cli(args) -> int:
    """The destination is checked before Ipopt runs; the gains file is written atomically."""
    from .cli import EXIT_FAILED, EXIT_OK
    from .fileio import atomic_write_json, check_writable_file

    out = check_writable_file(args.out)
    opts = TuneOptions(samples=args.samples, starts=args.starts, seed=args.seed, same_sign=not args.no_same_sign,
                       det_M_min=None if args.det_min < 0 else args.det_min)
    res = tune(options=opts, progress=lambda p: print(p, file=sys.stderr, flush=True))
    print(res.report())
    if not res.success:
        return EXIT_FAILED
    atomic_write_json(out, res.gains.to_dict())
    print(f"gains written to {out}")
    if args.verify:
        from .simulate import simulate

        walk = simulate(steps=120, gains=res.gains)
        print(f"verify: walk {walk.status}: {walk.message} (success {walk.success}); "
              f"frozen-time margin {res.margin:+.4g} 1/s")
        print(walk.summary())
        return EXIT_OK if walk.success else EXIT_FAILED
    return EXIT_OK
