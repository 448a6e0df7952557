"""The tuner's NLP: maximise the minimum frozen-time margin over gait samples, solved by sample exchange (Ipopt).

Smooth epigraph form: maximise sigma subject to, at every gait sample t_k, the characteristic polynomial of
A(t_k) + sigma I being Hurwitz, i.e. every eigenvalue of A(t_k) has real part below -sigma. The polynomial is
normalised to s = omega z (coefficients b_k / omega^(6-k), dimensionless, ``frequency_scale`` = omega) and the
constraints are its coefficients b5..b0 >= 0 and its Hurwitz determinants Delta_2..Delta_5 >= 0. These are the
Routh-Hurwitz conditions (docs/conventions.md) written without divisions (the Routh first column is b6, Delta_1 = b5,
Delta_2/Delta_1 = c1, Delta_3/Delta_2 = d1, Delta_4/Delta_3 = e1, Delta_5/Delta_4 = f1, b0): polynomial, so Ipopt
never meets the poles of c1, d1, e1 when it crosses the boundary. No eigenvalue and no min() enter the problem;
eigenvalues are only used to initialise sigma at each start and to check the result on a dense grid afterwards.

:class:`TuneProblem` is the NLP with a fixed number of sample slots, built once per setting (:func:`cached_problem`);
:class:`SampleGrid` holds the N samples of one call, and :func:`solve_on_grid` solves one start over all N of them by
exchanging samples into the slots. ``workbench.tune.frozen.tune`` drives the multi-start.
"""

from __future__ import annotations

import math
import time

import casadi as ca
import numpy as np

from workbench.core.errors import ParameterError
from workbench.core.layout import SURFACE
from workbench.model.control import SurfaceGains
from workbench.stability.frozen import N_COEF, Stability, margin_of_matrices, structured_charpoly_expr, torso_row_expr

__all__ = ["hurwitz_determinants", "TuneProblem", "cached_problem", "SampleGrid", "solve_on_grid"]

#: the NLP's decision vector: the surface parameters (the first _NZ gains, SURFACE), then the margin sigma
_NZ = SURFACE.size
_SIGMA = _NZ
#: eta, phi and F0 do not enter A(t): fixed at the paper's values inside the NLP
_REST = SurfaceGains.paper().as_vector()[_NZ:]


def hurwitz_determinants(b):
    """Delta_1..Delta_5 of the degree-6 polynomial b6 s^6 + ... + b0: the Hurwitz matrix's leading principal minors.

    With b6 > 0 the polynomial is Hurwitz if and only if b5..b0 > 0 and Delta_2..Delta_5 > 0 (Delta_1 = b5).

    Parameters
    ----------
    b : casadi.SX
        (7,) coefficients [b6, b5, ..., b0].

    Returns
    -------
    casadi.SX
        (5,) [Delta_1, ..., Delta_5], polynomials in b (no division).

    Examples
    --------
    >>> import numpy as np
    >>> b = ca.SX.sym("b", 7)
    >>> f = ca.Function("d", [b], [hurwitz_determinants(b)])
    >>> bool(np.all(np.array(f(np.poly([-1, -2, -3, -4, -5, -6]))) > 0))   # all roots in the left half-plane
    True
    """
    n = 6

    def coef(i):
        return b[i] if 0 <= i <= n else 0

    H = ca.SX.zeros(n, n)
    for r in range(n):
        for c in range(n):
            H[r, c] = coef(2 * c - r + 1)
    return ca.vertcat(*[ca.det(H[:k, :k]) for k in range(1, n)])


def _nlp(slots: int, omega: float) -> tuple[dict, int]:
    """The NLP's expressions {x, p, f, g} with ``slots`` sample slots, and the number of constraints per slot."""
    z = ca.SX.sym("z", _NZ)
    sigma = ca.SX.sym("sigma")
    c = ca.SX.sym("c", N_COEF)
    gains = ca.vertcat(z, ca.DM(_REST))
    row, det_M = torso_row_expr(c, gains)
    scale = ca.DM([omega ** -(6 - k) for k in (6, 5, 4, 3, 2, 1, 0)])
    b = structured_charpoly_expr(row, gains, sigma) * scale
    cons = ca.vertcat(b[1:], hurwitz_determinants(b)[1:], det_M)
    per_slot = int(cons.numel())
    sample = ca.Function("tune_slot", [c, z, sigma], [cons])
    X = ca.MX.sym("x", _NZ + 1)
    P = ca.MX.sym("p", N_COEF * slots + 1)
    G = sample.map(slots, "serial")(ca.reshape(P[:N_COEF * slots], N_COEF, slots), X[:_NZ], X[_SIGMA])
    G = ca.vertcat(G[:per_slot - 1, :], P[-1] * G[per_slot - 1, :])
    g = ca.vertcat(ca.vec(G), X[SURFACE["lam0"]] * X[SURFACE["alpha0"]])
    return {"x": X, "p": P, "f": -X[_SIGMA], "g": g}, per_slot


class TuneProblem:
    """The NLP with ``slots`` sample slots, built (and compiled, cached) once and reused for every start and call.

    The gait enters only as numbers: the parameter holds, per slot, the ``N_COEF`` closed-form coefficients of a
    sample (``Stability.coefficients``), then the det M side (+-1). A slot's constraints are switched off by an
    infinite lower bound, so the same compiled NLP serves any N: :func:`solve_on_grid` fills the slots with a subset
    of the N samples and exchanges samples until the solution satisfies the constraints at all N of them. One slot:
    b5..b0 of the normalised polynomial of A + sigma I (s = omega z) and its Hurwitz determinants Delta_2..Delta_5,
    then det M; after the slots, lam0_i alpha0_i (same sign). The decision vector is [lam_a, lam0, alpha0, sigma]
    (13).

    Parameters
    ----------
    stability : Stability
        The closed-form stability quantities (only kept; the NLP holds no gait number).
    slots : int
        Sample slots.
    frequency_scale : float
        omega (1/s) normalising the polynomial, > 0.
    hessian : str
        Ipopt's ``hessian_approximation``: "exact" or "limited-memory".
    max_iter : int
        Ipopt iterations per solve.
    tol : float
        Ipopt's ``tol``.
    compiled : bool
        Compile the NLP's functions to C through ``workbench.codegen.cache`` (falls back to CasADi's interpreter).

    Attributes
    ----------
    stability : Stability
        As given.
    slots : int
        Sample slots.
    frequency_scale : float
        omega (1/s).
    n_per_slot : int
        Constraints per slot (the Hurwitz conditions, then det M).
    n_hurwitz : int
        Hurwitz conditions per slot (``n_per_slot - 1``).
    compiled : bool
        Whether the NLP runs as compiled C.
    message : str
        How it runs: "CasADi interpreter", or the compiled library's ``report()``.
    solvers : list of casadi.Function
        Ipopt with the adaptive barrier update, then the monotone one (the fallback of a failed round: each finds
        optima the other misses on this nonsmooth max-min problem).
    solver : casadi.Function
        ``solvers[0]``.
    """

    def __init__(self, stability: Stability, slots: int = 64, frequency_scale: float = 10.0,
                 hessian: str = "exact", max_iter: int = 300, tol: float = 1e-6, compiled: bool = True):
        if not (frequency_scale > 0 and math.isfinite(frequency_scale)):
            raise ParameterError(f"`frequency_scale`={frequency_scale} must be a positive number (1/s)")
        self.stability = stability
        self.slots = M = int(slots)
        self.frequency_scale = omega = float(frequency_scale)
        nlp, self.n_per_slot = _nlp(M, omega)
        self.n_hurwitz = self.n_per_slot - 1
        opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.max_iter": int(max_iter),
                "ipopt.tol": tol, "ipopt.acceptable_tol": 1e-4, "ipopt.hessian_approximation": hessian,
                "ipopt.mu_strategy": "adaptive"}
        solver = ca.nlpsol("tune", "ipopt", nlp, opts)
        self.compiled, self.message = False, "CasADi interpreter"
        if compiled:
            from workbench.codegen.cache import compile_library

            names = ["nlp_f", "nlp_g", "nlp_grad_f", "nlp_jac_g", "nlp_grad"] + (
                ["nlp_hess_l"] if hessian == "exact" else [])
            lib = compile_library([solver.oracle()] + [solver.get_function(n) for n in names],
                                  f"tune_nlp_{M}_{'exact' if hessian == 'exact' else 'lbfgs'}_{_tag(omega)}")
            if not lib.fallback:
                solver = str(lib.path)
                self.compiled, self.message = True, lib.report()
        self.solvers = [ca.nlpsol("tune", "ipopt", solver if isinstance(solver, str) else nlp, opts),
                        ca.nlpsol("tune_monotone", "ipopt", solver if isinstance(solver, str) else nlp,
                                  {**opts, "ipopt.mu_strategy": "monotone"})]
        self.solver = self.solvers[0]

    def parameters(self, coef: np.ndarray, det_sign: float) -> np.ndarray:
        """The NLP parameter for the samples ``coef``; unused slots repeat the first sample.

        Parameters
        ----------
        coef : numpy.ndarray
            (N_COEF, m) closed-form coefficients of m <= ``slots`` samples.
        det_sign : float
            +1 or -1: the side of det M to keep.

        Returns
        -------
        numpy.ndarray
            (N_COEF slots + 1,) the NLP's ``p``.
        """
        m = coef.shape[1]
        if m > self.slots:
            raise ParameterError(f"{m} samples do not fit in the NLP's `slots`={self.slots}")
        full = np.concatenate([coef, np.repeat(coef[:, :1], self.slots - m, axis=1)], axis=1)
        return np.r_[full.ravel(order="F"), det_sign]

    def bounds_g(self, m: int, det_M_min: float | None, same_sign: bool) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper bounds of the constraints with the first ``m`` slots active.

        Parameters
        ----------
        m : int
            Active slots.
        det_M_min : float or None
            Lower bound of det_sign det M (None: off).
        same_sign : bool
            Constrain lam0_i alpha0_i >= 0.

        Returns
        -------
        lbg, ubg : numpy.ndarray
            The bounds of g (``ubg`` is +inf throughout).
        """
        per = np.r_[np.zeros(self.n_hurwitz), det_M_min if det_M_min is not None else -np.inf]
        lbg = np.r_[np.tile(per, m), np.full(self.n_per_slot * (self.slots - m), -np.inf),
                    np.full(4, 0.0 if same_sign else -np.inf)]
        return lbg, np.full(lbg.size, np.inf)


def _tag(x: float) -> str:
    return f"{x:g}".replace(".", "p").replace("-", "m")


_PROBLEMS: dict = {}


def cached_problem(stability: Stability, slots: int, frequency_scale: float, hessian: str, max_iter: int,
                   compiled: bool = True) -> tuple[TuneProblem, float]:
    """The :class:`TuneProblem` of these settings, built on first use and kept for the process's lifetime.

    Parameters
    ----------
    stability : Stability
        Passed to a new problem (the NLP holds no gait number, so it is not part of the key).
    slots, frequency_scale, hessian, max_iter, compiled
        As for :class:`TuneProblem`; together the cache key.

    Returns
    -------
    problem : TuneProblem
        The problem.
    build_time : float
        Seconds spent building it now (0 when it was cached).
    """
    key = (slots, frequency_scale, hessian, max_iter, compiled)
    if key in _PROBLEMS:
        return _PROBLEMS[key], 0.0
    t0 = time.perf_counter()
    prob = TuneProblem(stability, slots, frequency_scale, hessian, max_iter, compiled=compiled)
    _PROBLEMS[key] = prob
    return prob, time.perf_counter() - t0


class SampleGrid:
    """The N gait samples of one tune call: closed-form coefficients, compiled A and det M over all of them.

    Parameters
    ----------
    stability : Stability
        The closed-form stability quantities.
    samples : int
        N, the samples over one step (``Stability.sample_times``).

    Attributes
    ----------
    stability : Stability
        As given.
    n : int
        N.
    coef : numpy.ndarray
        (N_COEF, N) closed-form coefficients of the samples.
    """

    def __init__(self, stability: Stability, samples: int):
        self.stability = stability
        self.n = samples
        self.coef = stability.coefficients(stability.sample_times(samples))
        self._coef_dm = ca.DM(self.coef)
        self._A = stability.margin_functions(samples)["A"]
        self._det = stability.det_M_compact.map(samples)

    def sigmas(self, z) -> np.ndarray:
        """Eigenvalue margin at every sample.

        Parameters
        ----------
        z : array_like
            The surface parameters [lam_a, lam0, alpha0] (12; a longer vector's tail is ignored).

        Returns
        -------
        numpy.ndarray
            (N,) -max Re(eig A(t_k)) (1/s).
        """
        gv = np.r_[z[:_NZ], _REST]
        A = np.array(self._A(self._coef_dm, gv)).reshape(6, self.n, 6).transpose(1, 0, 2)
        return margin_of_matrices(A)

    def dets(self, z) -> np.ndarray:
        """det M of eq 31 at every sample.

        Parameters
        ----------
        z : array_like
            As for :meth:`sigmas`.

        Returns
        -------
        numpy.ndarray
            (N,) det M.
        """
        return np.array(self._det(self._coef_dm, np.r_[z[:_NZ], _REST])).ravel()


def solve_on_grid(prob: TuneProblem, grid: SampleGrid, g0, lo, hi, det_M_min: float | None, same_sign: bool,
                  max_rounds: int = 10) -> tuple[np.ndarray, str, bool, int, float, int]:
    """Solve the N-sample NLP from one start by sample exchange.

    Start with a coarse subset of the N samples (all of them if they fit in the slots); after each Ipopt solve,
    check every one of the N samples (eigenvalue margin >= sigma, det M bound); add the violated samples (most
    violated first) and solve again from the solution. The problem with fewer samples is a relaxation, so a solution
    that satisfies all N samples is a KKT point of the full N-sample problem (the added constraints are inactive).

    Parameters
    ----------
    prob : TuneProblem
        The NLP.
    grid : SampleGrid
        The N samples.
    g0 : array_like
        (12,) start point [lam_a, lam0, alpha0]; sigma starts just below its eigenvalue margin.
    lo, hi : array_like
        (12,) bounds of the gains (``TuneBounds.arrays``).
    det_M_min : float or None
        Bound of |det M| on the side of its sign at the start (None: off).
    same_sign : bool
        Constrain lam0_i alpha0_i >= 0.
    max_rounds : int
        Exchange rounds before giving up ("Grid_Not_Satisfied").

    Returns
    -------
    x : numpy.ndarray
        (13,) the last solution [lam_a, lam0, alpha0, sigma].
    status : str
        Ipopt's return status, or "Grid_Not_Satisfied".
    success : bool
        Converged and feasible at all N samples.
    iterations : int
        Ipopt iterations over all rounds.
    time : float
        Seconds in Ipopt.
    rounds : int
        Exchange rounds run.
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
