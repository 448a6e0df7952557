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
import json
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
from .model import Biped
from .stability import N_STATES, Stability, charpoly_expr, stability_analysis

__all__ = ["tune", "TuneResult", "TuneStart", "TuneProblem", "TuneBounds", "eta_rule", "save_gains", "load_gains",
           "add_cli"]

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
    """The NLP, built once for a gait, a model and N samples, and reused for every start and call."""

    def __init__(self, stability: Stability, samples: int = 200, frequency_scale: float = 10.0,
                 hessian: str = "exact", max_iter: int = 300, tol: float = 1e-6):
        if not (frequency_scale > 0 and math.isfinite(frequency_scale)):
            raise ParameterError(f"`frequency_scale`={frequency_scale} must be a positive number (1/s)")
        self.stability = S = stability
        self.samples = samples
        self.ts = S.sample_times(samples)
        self.data = S.data(self.ts)
        self.frequency_scale = omega = float(frequency_scale)

        z = ca.SX.sym("z", 12)
        sigma = ca.SX.sym("sigma")
        p = ca.SX.sym("p", S.N_DATA)
        rest = ca.DM(_SAMPLE_GAINS.as_vector()[12:])  # eta, phi, F0 do not enter A
        gains = ca.vertcat(z, rest)
        # One sample: A from the structured path (reverse-mode last row), then the normalised shifted polynomial.
        A = S.A_from_data(p, gains)
        scale = ca.DM([omega ** -(6 - k) for k in (6, 5, 4, 3, 2, 1, 0)])
        b = charpoly_expr(A + sigma * ca.DM.eye(N_STATES)) * scale
        cons = ca.vertcat(b[1:], _hurwitz_determinants(b)[1:])
        self.n_hurwitz = int(cons.numel())
        det_M = S.det_M(p, gains)
        sample = ca.Function("tune_sample", [p, z, sigma], [cons, det_M])
        # The per-sample numbers enter as constants, so CasADi folds every gait-only operation once, here.
        x = ca.SX.sym("x", 13)
        parts, dets = [], []
        for k in range(samples):
            c, d = sample(ca.DM(self.data[:, k]), x[:12], x[12])
            parts.append(c)
            dets.append(d)
        det_sign = ca.SX.sym("det_sign")
        g = ca.vertcat(*parts, det_sign * ca.vertcat(*dets), x[4:8] * x[8:12])
        self._n = {"hurwitz": self.n_hurwitz * samples, "det": samples, "sign": 4}
        opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.max_iter": int(max_iter),
                "ipopt.tol": tol, "ipopt.acceptable_tol": 1e-4, "ipopt.hessian_approximation": hessian}
        self.solver = ca.nlpsol("tune", "ipopt", {"x": x, "p": det_sign, "f": -x[12], "g": g}, opts)
        self.det_fun = ca.Function("det_M_samples", [x], [ca.vertcat(*dets)])

    def bounds_g(self, det_M_min: float | None, same_sign: bool):
        n = self._n
        lbg = np.r_[np.zeros(n["hurwitz"]), np.full(n["det"], det_M_min if det_M_min is not None else -np.inf),
                    np.full(n["sign"], 0.0 if same_sign else -np.inf)]
        return lbg, np.full(lbg.size, np.inf)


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

    def summary(self) -> str:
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
        ``include_record`` ... see ``save_gains`` for the plain gains file that ``simulate --gains`` reads."""
        if self.gains is None:
            raise ParameterError(f"`gains` is None: the search failed ({self.status}); nothing to save")
        save_gains(self.gains, path)


def save_gains(gains: SurfaceGains, path) -> Path:
    """Write ``gains.to_dict()`` as JSON (the file ``workbench simulate --gains FILE`` reads)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(gains.to_dict(), indent=2) + "\n")
    return path


def load_gains(path) -> SurfaceGains:
    return SurfaceGains.from_dict(json.loads(Path(path).read_text()))


def eta_rule(gains: SurfaceGains, gait: Gait | None = None, model: Biped | None = None, reach_fraction: float = 0.2,
             robust_torque_max: float = 200.0, eta_min: float = 5.0, eta_max: float = 400.0, samples: int = 101):
    """eta from the reaching time after the impact jump, capped by the robustness term's peak torque (see module).

    Returns (eta (4,), info dict with s_plus, reach time, peak robust torque).
    """
    if not 0 < reach_fraction <= 1:
        raise ParameterError(f"`reach_fraction`={reach_fraction} must be in (0, 1] (fraction of the step time)")
    gait = gait or Gait()
    model = model or Biped(gait.biped)
    T = gait.step_time
    t = ca.SX.sym("t")
    q = ca.SX.sym("q", 5)
    dq = ca.SX.sym("dq", 5)
    gv = ca.SX.sym("g", 21)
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


def _problem(S: Stability, samples, frequency_scale, hessian, max_iter) -> tuple[TuneProblem, float]:
    key = (id(S), samples, frequency_scale, hessian, max_iter)
    if key in _PROBLEMS:
        return _PROBLEMS[key], 0.0
    t0 = time.perf_counter()
    prob = TuneProblem(S, samples, frequency_scale, hessian, max_iter)
    _PROBLEMS.clear()  # keep one problem: they hold N copies of the sample expression
    _PROBLEMS[key] = prob
    return prob, time.perf_counter() - t0


def _random_start(rng: np.random.Generator, lo: np.ndarray, hi: np.ndarray, same_sign: bool) -> np.ndarray:
    lam_a = np.exp(rng.uniform(np.log(lo[0]), np.log(hi[0]), 4))
    mag0 = np.exp(rng.uniform(np.log(max(1.0, 1e-3 * hi[4])), np.log(hi[4]), 4))
    maga = np.exp(rng.uniform(np.log(max(0.1, 1e-3 * hi[8])), np.log(hi[8]), 4))
    sign0 = rng.choice([-1.0, 1.0], 4)
    signa = sign0 if same_sign else rng.choice([-1.0, 1.0], 4)
    return np.clip(np.r_[lam_a, sign0 * mag0, signa * maga], lo, hi)


def tune(gait: Gait | None = None, model: Biped | None = None, samples: int = 200, starts: int = 4, seed: int = 0,
         same_sign: bool = True, det_M_min: float | None = 0.5, bounds: TuneBounds | None = None,
         dense_samples: int = 2000, frequency_scale: float = 10.0, hessian: str = "exact", max_iter: int = 300,
         eta_options: dict | None = None, verbose: bool = False, progress=None) -> TuneResult:
    """Maximise the minimum frozen-time margin over ``samples`` gait samples (Ipopt), multi-start.

    Starts: the paper's gains (clipped into ``bounds``), the paper's with lam0 and alpha0 negated, then seeded random
    points; ``starts`` counts them all. Switchable constraints: ``same_sign`` (lam0_i alpha0_i >= 0),
    ``det_M_min`` (|det M| >= det_M_min at every sample, on the side of det M's sign at the start; None: off),
    ``bounds`` (every gain). The best converged start is re-checked by eigenvalues on ``dense_samples`` samples.
    """
    if not isinstance(starts, (int, np.integer)) or starts < 1:
        raise ParameterError(f"`starts`={starts!r} must be an integer >= 1")
    if hessian not in ("exact", "limited-memory"):
        raise ParameterError(f"`hessian`={hessian!r} must be 'exact' or 'limited-memory'")
    if det_M_min is not None and not det_M_min >= 0:
        raise ParameterError(f"`det_M_min`={det_M_min} must be >= 0 or None")
    say = progress or ((lambda msg: print(msg, file=sys.stderr, flush=True)) if verbose else (lambda msg: None))
    gait = gait or Gait()
    S = stability_analysis(gait, model)
    bounds = bounds or TuneBounds()
    lo, hi = bounds.arrays()
    say(f"tune: building the NLP for N = {samples} samples ...")
    prob, build_time = _problem(S, samples, frequency_scale, hessian, max_iter)
    say(f"tune: NLP ready ({build_time:.2f} s)")
    margin_N = S.margin_fn(samples)
    margin_dense = S.margin_fn(dense_samples)
    rest = _SAMPLE_GAINS.as_vector()[12:]
    paper = SurfaceGains.paper().as_vector()[:12]
    rng = np.random.default_rng(seed)
    points = [np.clip(paper, lo, hi), np.clip(paper * np.r_[np.ones(4), -np.ones(8)], lo, hi)]
    while len(points) < starts:
        points.append(_random_start(rng, lo, hi, same_sign))
    points = points[:starts]
    lbg, ubg = prob.bounds_g(det_M_min, same_sign)
    records = []
    for i, g0 in enumerate(points):
        gv = np.r_[g0, rest]
        sig0 = margin_N(gv) - 1.0
        dets0 = np.array(prob.det_fun(np.r_[g0, sig0])).ravel()
        det_sign = 1.0 if np.median(dets0) >= 0 else -1.0
        t0 = time.perf_counter()
        sol = prob.solver(x0=np.r_[g0, sig0], p=det_sign, lbx=np.r_[lo, -1e4], ubx=np.r_[hi, 1e4], lbg=lbg, ubg=ubg)
        el = time.perf_counter() - t0
        stats = prob.solver.stats()
        status = stats["return_status"]
        ok = bool(stats["success"]) or status == "Solved_To_Acceptable_Level"
        zz = np.array(sol["x"]).ravel()
        gains = None
        dense = float("nan")
        try:
            gains = SurfaceGains(zz[0:4], zz[4:8], zz[8:12], rest[0:4], rest[4:8], float(rest[8]), check_sign=False)
            dense = margin_dense(gains.as_vector())
        except ParameterError:
            ok = False
        records.append(TuneStart(g0, status, ok, int(stats["iter_count"]), el, float(zz[12]), dense, gains))
        say(f"tune: start {i + 1}/{len(points)}: {status}, {stats['iter_count']} iterations, {el:.2f} s, "
            f"sigma {zz[12]:+.4g}, dense margin {dense:+.4g} 1/s")
    paper_margin = margin_dense(SurfaceGains.paper().as_vector())
    good = [r for r in records if r.success and np.isfinite(r.margin_dense)]
    if not good:
        return TuneResult(None, float("nan"), float("nan"), "failed", False,
                          "no start converged: " + "; ".join(r.status for r in records), 0, records, samples,
                          dense_samples, paper_margin, build_time=build_time)
    best = max(good, key=lambda r: r.margin_dense)
    eta, info = eta_rule(best.gains, gait, S.model, **(eta_options or {}))
    gains = dataclasses.replace(best.gains, eta=tuple(eta))
    dets = np.array(S.det_M.map(dense_samples)(S.data(S.sample_times(dense_samples)), gains.as_vector())).ravel()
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
    p = subparsers.add_parser("tune", help="search surface gains maximising the frozen-time Hurwitz margin (Ipopt)",
                              formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--samples", type=int, default=200, help="gait samples N in the NLP")
    p.add_argument("--starts", type=int, default=4, help="number of starts (paper, paper mirrored, random)")
    p.add_argument("--seed", type=int, default=0, help="seed of the random starts")
    p.add_argument("--out", type=Path, default=Path("results/gains.json"), help="gains JSON written here")
    p.add_argument("--no-same-sign", action="store_true", help="drop the lam0_i alpha0_i >= 0 constraint")
    p.add_argument("--det-min", type=float, default=0.5, help="bound |det M| >= this over the gait (<0: off)")
    p.add_argument("--verify", action="store_true", help="simulate 120 steps with the tuned gains")
    p.set_defaults(func=_run_cli)


def _run_cli(args) -> int:
    res = tune(samples=args.samples, starts=args.starts, seed=args.seed, same_sign=not args.no_same_sign,
               det_M_min=None if args.det_min < 0 else args.det_min, verbose=True)
    print(res.summary())
    if not res.success:
        return 1
    path = save_gains(res.gains, args.out)
    print(f"gains written to {path}")
    if args.verify:
        try:
            from .simulate import simulate
        except ImportError as exc:
            print(f"--verify: the walk simulator is not available ({exc})", file=sys.stderr)
            return 2
        walk = simulate(steps=120, gains=res.gains)
        print(f"verify: walk {walk.status}: {walk.message} (success {walk.success}); "
              f"frozen-time margin {res.margin:+.4g} 1/s")
        print(walk.summary())
        return 0 if walk.success else 3
    return 0
