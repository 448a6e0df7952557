"""Frozen-time stability of the sliding phase (paper section 5, as pinned in ``docs/conventions.md``).

A(t) is the Jacobian of the closed loop reduced to the sliding surfaces s = 0 (the 6-state field of eqs 36-37,
``workbench.model.reduced``), at x = 0 along the reference or at the error state of a simulated walk (the paper's Fig.
2). Its characteristic polynomial gives the 13 Hurwitz quantities h1..h13 and sigma(t) = -max Re eig A(t) is the
eigenvalue margin (``workbench.stability.hurwitz``). :class:`Stability` holds these as ``casadi.Function`` objects for
one gait and model, with the fast paths: the gait-only numbers of each sample are computed once (``Stability.data``,
``Stability.coefficients``) and every later evaluation (margins, Ipopt) only touches a small expression in the gains.

What this proves, and what not: eigenvalues of A(t) with negative real parts at every frozen t do not by themselves
prove stability of the time-varying, hybrid closed loop; the step-to-step (Poincare) map is the real test.

The names of ``workbench.model.reduced`` and ``workbench.stability.hurwitz`` that this module always offered are
re-exported here. """

from __future__ import annotations

import functools
import time

import casadi as ca
import numpy as np

from workbench.core.errors import ParameterError
from workbench.core.layout import Q0
from workbench.core.validate import check_choice, check_int
from workbench.model import reduced
from workbench.model.biped import Biped
from workbench.model.control import N_GAIN_PARAMS, SurfaceGains
from workbench.model.gait import Gait
from workbench.model.reduced import (
    N_COEF,
    N_STATES,
    TAYLOR,
    as_gains,
    gain_vector,
    structured_charpoly_expr,
    torso_row_expr,
)
from workbench.stability.hurwitz import (
    HURWITZ_DEGREES,
    HURWITZ_LABELS,
    MARGIN_METHODS,
    N_HURWITZ,
    ROUTH_FIRST_COLUMN,
    HurwitzResult,
    charpoly_expr,
    hurwitz_verdict,
    margin_function,
    margin_of_matrices,
    polynomial_functions,
    routh_expr,
)

__all__ = [
    "Stability", "HurwitzResult", "N_STATES", "N_HURWITZ", "HURWITZ_LABELS", "HURWITZ_DEGREES",
    "charpoly_expr", "routh_expr", "hurwitz_verdict", "stability_analysis", "hurwitz_margin",
    "hurwitz_along_reference", "hurwitz_along_walk", "hurwitz_of_walk", "margin_of_matrices",
    "torso_row_expr", "structured_charpoly_expr", "N_COEF",
]


class Stability:
    """A(t), its characteristic polynomial and the Hurwitz quantities as ``casadi.Function`` objects.

    Build it with :func:`stability_analysis` (cached per parameter set). In every Function ``gains`` is the packed
    21-vector of ``SurfaceGains.as_vector()`` (only lam_a, lam0, alpha0 enter), t the time in the step (s), x the
    reduced state [e_a (4), e0, de0] (6) and A the 6x6 Jacobian of the reduced field.

    Parameters
    ----------
    gait : Gait, optional
        The reference; default ``Gait()``.
    model : Biped, optional
        The controller's model (A(t) is computed with the plant equal to it); default ``Biped(gait.biped)``.

    Attributes
    ----------
    gait : Gait
        The reference.
    model : Biped
        The controller's model.
    field : casadi.Function
        ``field(t, x, gains) -> dx``: the reduced field on s = 0 (eqs 36-37).
    jacobian : casadi.Function
        ``jacobian(t, x, gains) -> A``: its Jacobian at any x.
    A_reference : casadi.Function
        ``A_reference(t, gains) -> A``: at x = 0, along the reference.
    A_state : casadi.Function
        ``A_state(t, q, dq, gains) -> A``: at the error state of a walk's (q, dq) (the walk's de_a is not used: on
        s = 0 it is fixed by eq 36).
    error_state : casadi.Function
        ``error_state(t, q, dq) -> x``: that error state, [q_a - q_a^d, q0 - q0^d, dq0 - dq0^d].
    N_DATA : int
        How many gait-only numbers one sample has (``TAYLOR`` layout: D, dD/dq, f, df/dq, df/ddq, ddq_d, q0_d).
    data_fun : casadi.Function
        ``data_fun(t) -> p``: those numbers at time t (``N_DATA``); :meth:`data` maps it over many times.
    A_from_data : casadi.Function
        ``A_from_data(p, gains) -> A``: the same A as ``A_reference`` from those numbers (the fast path).
    det_M : casadi.Function
        ``det_M(p, gains) -> det_M``: det M of eq 31 at the sample.
    scale : casadi.Function
        ``scale(p, gains) -> scale``: |D00 det M| > 0, the factor that clears A's denominator; multiply b and h by
        it to see the paper's configuration-dependent b6.
    charpoly : casadi.Function
        ``charpoly(A) -> b``: [b6..b0], monic (``charpoly_expr``).
    routh : casadi.Function
        ``routh(b) -> h``: h1..h13 (``routh_expr``).
    hurwitz : casadi.Function
        ``hurwitz(p, gains, sigma) -> (b, h)``: polynomial and Hurwitz quantities of A + sigma I (sigma = 0: A).
    coef_fun : casadi.Function
        ``coef_fun(t) -> c``: the ``N_COEF`` gait numbers of the closed form (``GAIT_NUMBERS``) at time t.
    A_compact : casadi.Function
        ``A_compact(c, gains) -> A``: A in closed form from those numbers (``torso_row_expr``).
    det_M_compact : casadi.Function
        ``det_M_compact(c, gains) -> det_M``: det M of eq 31 from the same numbers.
    charpoly_compact : casadi.Function
        ``charpoly_compact(c, gains, sigma) -> b``: the polynomial of A + sigma I (``structured_charpoly_expr``).
    routh_column : casadi.Function
        ``routh_column(c, gains, sigma) -> r``: the Routh array's first column (b5, c1, d1, e1, f1, b0) of
        A + sigma I: all > 0 exactly when every eigenvalue of A has Re < -sigma.

    Examples
    --------
    >>> from workbench.model.control import SurfaceGains
    >>> stab = stability_analysis()
    >>> g = SurfaceGains.paper().as_vector()
    >>> A = np.array(stab.A_reference(0.2, g))
    >>> A.shape
    (6, 6)
    >>> bool(np.allclose(stab.matrices(stab.data(0.2), g)[0], A))   # the fast path gives the same A
    True
    """

    def __init__(self, gait: Gait | None = None, model: Biped | None = None):
        self.gait = gait or Gait()
        self.model = model or Biped(self.gait.biped)
        t = ca.SX.sym("t")
        x = ca.SX.sym("x", N_STATES)
        g = ca.SX.sym("gains", N_GAIN_PARAMS)
        q = ca.SX.sym("q", 5)
        dq = ca.SX.sym("dq", 5)
        sigma = ca.SX.sym("sigma")
        q_d, dq_d, ddq_d = self.gait.reference(t)

        F, _ = reduced.field_expr(self.model, x, g, q_d, dq_d, ddq_d)
        J = reduced.jacobian_expr(F, x)
        self.field = ca.Function("reduced_field", [t, x, g], [F], ["t", "x", "gains"], ["dx"])
        self.jacobian = ca.Function("reduced_jacobian", [t, x, g], [J], ["t", "x", "gains"], ["A"])
        self.A_reference = ca.Function(
            "A_reference", [t, g], [ca.substitute(J, x, ca.DM.zeros(N_STATES))], ["t", "gains"], ["A"])
        x_walk = ca.vertcat(q[:Q0] - q_d[:Q0], q[Q0] - q_d[Q0], dq[Q0] - dq_d[Q0])
        self.A_state = ca.Function(
            "A_state", [t, q, dq, g], [self.jacobian(t, x_walk, g)], ["t", "q", "dq", "gains"], ["A"])
        self.error_state = ca.Function("error_state", [t, q, dq], [x_walk], ["t", "q", "dq"], ["x"])

        # The fast path: gait-only numbers of a sample (D, f and their derivatives at the reference point, ddq_d).
        data = reduced.taylor_data_expr(self.model, q_d, dq_d, ddq_d)
        self.N_DATA = int(data.numel())
        if self.N_DATA != TAYLOR.size:
            raise ParameterError(f"stability data has {self.N_DATA} numbers, TAYLOR lays out {TAYLOR.size}")
        self.data_fun = ca.Function("stability_data", [t], [data], ["t"], ["p"])
        p = ca.SX.sym("p", self.N_DATA)
        A_lin, det_M, D00 = reduced.data_route_expr(p, g)
        self.A_from_data = ca.Function("A_from_data", [p, g], [A_lin], ["p", "gains"], ["A"])
        self.det_M = ca.Function("det_M", [p, g], [det_M], ["p", "gains"], ["det_M"])
        self.scale = ca.Function("hurwitz_scale", [p, g], [ca.fabs(D00 * det_M)], ["p", "gains"], ["scale"])

        self.charpoly, self.routh = polynomial_functions()
        b_shift = self.charpoly(A_lin + sigma * ca.DM.eye(N_STATES))
        self.hurwitz = ca.Function(
            "hurwitz", [p, g, sigma], [b_shift, self.routh(b_shift)], ["p", "gains", "sigma"], ["b", "h"])
        # Closed form (``torso_row_expr``): N_COEF gait numbers per sample, A and its shifted polynomial from them.
        self.coef_fun = ca.Function(
            "stability_coef", [t], [reduced.gait_numbers_expr(self.model, q_d, dq_d, ddq_d)], ["t"], ["c"])
        c = ca.SX.sym("c", N_COEF)
        row, det_c = torso_row_expr(c, g)
        b_c = structured_charpoly_expr(row, g, sigma)
        self.A_compact = ca.Function("A_compact", [c, g], [reduced.structured_A_expr(row, g)], ["c", "gains"], ["A"])
        self.det_M_compact = ca.Function("det_M_compact", [c, g], [det_c], ["c", "gains"], ["det_M"])
        self.charpoly_compact = ca.Function("charpoly_compact", [c, g, sigma], [b_c], ["c", "gains", "sigma"], ["b"])
        # Routh first column of A + sigma I but its b6 = 1: all > 0 iff every Re eig A < -sigma.
        h_c = routh_expr(b_c)
        first = ca.vertcat(*[h_c[i] for i in ROUTH_FIRST_COLUMN[1:]])
        self.routh_column = ca.Function("routh_column", [c, g, sigma], [first], ["c", "gains", "sigma"], ["r"])
        self._maps: dict = {}
        self._margin_libs: dict = {}

    # ---- numeric helpers -------------------------------------------------------------------------------------
    def sample_times(self, samples: int) -> np.ndarray:
        """Equally spaced times over one step of the reference, both ends included.

        Parameters
        ----------
        samples : int
            How many (>= 2).

        Returns
        -------
        numpy.ndarray
            ``samples`` times in [0, T] (s).

        Raises
        ------
        ParameterError
            ``samples`` is not an integer >= 2.
        """
        return np.linspace(0.0, self.gait.step_time, check_int("samples", samples, 2))

    def _mapped(self, fun: ca.Function, n: int) -> ca.Function:
        key = (fun.name(), n)
        if key not in self._maps:
            self._maps[key] = fun.map(n)
        return self._maps[key]

    def data(self, ts) -> np.ndarray:
        """The gait-only numbers of the fast path at each time (``data_fun`` mapped).

        Parameters
        ----------
        ts : float or array_like
            Times in the step (s).

        Returns
        -------
        numpy.ndarray
            Shape (N_DATA, len(ts)); column k for ts[k].
        """
        ts = np.atleast_1d(np.asarray(ts, dtype=float))
        return np.array(self._mapped(self.data_fun, ts.size)(ts))

    def matrices(self, data: np.ndarray, gains) -> np.ndarray:
        """A at each sample of ``data`` for the given gains (``A_from_data`` mapped).

        Parameters
        ----------
        data : numpy.ndarray
            (N_DATA, N) from :meth:`data`.
        gains : SurfaceGains or array_like
            The gains, or their packed 21-vector.

        Returns
        -------
        numpy.ndarray
            Shape (N, 6, 6).
        """
        n = data.shape[1]
        A = np.array(self._mapped(self.A_from_data, n)(data, gain_vector(gains)))
        return A.reshape(N_STATES, n, N_STATES).transpose(1, 0, 2)

    def coefficients(self, ts) -> np.ndarray:
        """The ``N_COEF`` gait numbers of the closed form at each time (``coef_fun`` mapped).

        Parameters
        ----------
        ts : float or array_like
            Times in the step (s).

        Returns
        -------
        numpy.ndarray
            Shape (N_COEF, len(ts)).
        """
        ts = np.atleast_1d(np.asarray(ts, dtype=float))
        return np.array(self._mapped(self.coef_fun, ts.size)(ts))

    def margin_functions(self, n: int) -> dict:
        """Compiled (``codegen.compile_library``, cached) maps over n samples: ``A_compact``, ``routh_column``.

        The generated code holds no number of the model or the gait (those come in as the ``c`` input), so one build
        serves every gait with n samples. Without a compiler the CasADi maps are used (one warning says so).

        Parameters
        ----------
        n : int
            The number of samples the maps run over.

        Returns
        -------
        dict
            ``"A"``: ``A_compact`` mapped over n samples; ``"routh"``: ``routh_column`` mapped; ``"library"``: the
            compiled library holding both.
        """
        if n not in self._margin_libs:
            from workbench.codegen.cache import compile_library

            fns = [self.A_compact.map(f"A_compact_{n}", "serial", n, [1], []),
                   self.routh_column.map(f"routh_column_{n}", "serial", n, [1, 2], [])]
            lib = compile_library(fns, f"stability_margin_{n}")
            self._margin_libs[n] = {"A": lib[f"A_compact_{n}"], "routh": lib[f"routh_column_{n}"], "library": lib}
        return self._margin_libs[n]

    def margin_fn(self, samples: int = 200, method: str = "certified", ts=None):
        """A fast ``margin(gains) -> float``: min over ``samples`` reference samples of sigma = -max Re eig A(t).

        The gait numbers are computed once, then ``hurwitz.margin_function`` on the compiled maps of
        :meth:`margin_functions`: ``method="eig"`` takes the eigenvalues of all matrices, ``"certified"`` (same value)
        only those a Routh test cannot rule out of the minimum.

        Parameters
        ----------
        samples : int, optional
            Equally spaced reference samples over the step (default 200).
        method : {"certified", "eig"}, optional
            How the minimum is found (``hurwitz.margin_function``); the same value.
        ts : array_like, optional
            The sample times (s) instead of ``samples`` equally spaced ones.

        Returns
        -------
        callable
            ``margin(gains) -> float``: the minimum eigenvalue margin (1/s) for ``SurfaceGains`` or a packed
            21-vector.

        Raises
        ------
        ParameterError
            An unknown ``method``.
        """
        check_choice("method", method, MARGIN_METHODS)
        ts = self.sample_times(samples) if ts is None else np.asarray(ts, dtype=float).ravel()
        maps = self.margin_functions(ts.size)
        return margin_function(maps["A"], maps["routh"], self.coefficients(ts), method)

    def along_reference(self, gains=None, samples: int = 200, ts=None) -> HurwitzResult:
        """A(t), b, h and eigenvalues along the reference (x = 0).

        Parameters
        ----------
        gains : SurfaceGains or array_like, optional
            The gains (or their packed 21-vector); default the paper's.
        samples : int, optional
            Equally spaced times over the step (default 200).
        ts : array_like, optional
            The times (s) instead of ``samples`` equally spaced ones.

        Returns
        -------
        HurwitzResult
            With ``source="reference"``.
        """
        started = time.perf_counter()
        ts = self.sample_times(samples) if ts is None else np.asarray(ts, dtype=float).ravel()
        gains = SurfaceGains.paper() if gains is None else gains
        data = self.data(ts)
        A = self.matrices(data, gains)
        scale = np.array(self._mapped(self.scale, ts.size)(data, gain_vector(gains))).ravel()
        return HurwitzResult.of_matrices(A, ts, TAYLOR.part(data.T, "q0_d"), gains, "reference", scale=scale,
                                         started=started)

    def along_walk(self, t, q, dq, step, gains=None, t_step=None) -> HurwitzResult:
        """A, b, h and eigenvalues at the states of a simulated walk (the paper's Fig. 2).

        Parameters
        ----------
        t : array_like
            Walk time of each sample (N, s).
        q, dq : array_like
            The states (N, 5 each), each in its step's labelling.
        step : array_like
            The step of each sample (N, int).
        gains : SurfaceGains or array_like, optional
            The gains the walk used; default the paper's.
        t_step : array_like, optional
            Time in the step of each sample (N, s); default the time since the first sample of each step.

        Returns
        -------
        HurwitzResult
            With ``source="walk"``, ``step`` and ``t_step`` filled.

        Raises
        ------
        ParameterError
            Arrays of inconsistent shapes, or no sample.
        """
        started = time.perf_counter()
        t = np.asarray(t, dtype=float).ravel()
        q = np.asarray(q, dtype=float)
        dq = np.asarray(dq, dtype=float)
        step = np.asarray(step).ravel().astype(int)
        n = t.size
        for name, arr, shape in (("q", q, (n, 5)), ("dq", dq, (n, 5)), ("step", step, (n,))):
            if arr.shape != shape:
                raise ParameterError(f"`{name}` has shape {arr.shape}, expected {shape} (one row per time in `t`)")
        if n == 0:
            raise ParameterError("`t` is empty: a walk needs at least one sample")
        if t_step is None:
            t_step = _time_in_step(t, step)
        t_step = np.asarray(t_step, dtype=float).ravel()
        if t_step.shape != (n,):
            raise ParameterError(f"`t_step` has shape {t_step.shape}, expected {(n,)}")
        gains = SurfaceGains.paper() if gains is None else gains
        A = np.array(self._mapped(self.A_state, n)(t_step, q.T, dq.T, gain_vector(gains)))
        A = A.reshape(N_STATES, n, N_STATES).transpose(1, 0, 2)
        D = np.array(self._mapped(self.model.mass_matrix, n)(q.T)).reshape(5, n, 5)
        D00, Da0 = D[Q0, :, Q0], D[:Q0, :, Q0]
        alpha0 = as_gains(gains).alpha0
        scale = np.abs(D00 - np.asarray(alpha0) @ Da0)
        return HurwitzResult.of_matrices(A, t, q[:, Q0], gains, "walk", step=step, scale=scale, t_step=t_step,
                                         started=started)


def _time_in_step(t: np.ndarray, step: np.ndarray) -> np.ndarray:
    """Time since the first sample of each step (the reference clock restarts at each touchdown)."""
    starts = np.r_[True, step[1:] != step[:-1]]
    idx = np.maximum.accumulate(np.where(starts, np.arange(t.size), 0))
    return t - t[idx]


@functools.lru_cache(maxsize=4)
def _cached(gait_params, biped_params, model_params) -> Stability:
    gait = Gait(gait_params, biped_params)
    return Stability(gait, Biped(model_params))


def stability_analysis(gait: Gait | None = None, model: Biped | None = None) -> Stability:
    """The ``Stability`` Functions for a gait and controller model, built once per parameter set, then reused.

    Parameters
    ----------
    gait : Gait, optional
        The reference; default ``Gait()``.
    model : Biped, optional
        The controller's model; default one with the gait's ``BipedParams``.

    Returns
    -------
    Stability
        Shared between calls with equal parameters (the last 4 sets are kept).
    """
    gait = gait or Gait()
    model_params = model.params if model is not None else gait.biped
    return _cached(gait.params, gait.biped, model_params)


def hurwitz_along_reference(gains=None, samples: int = 200, gait=None, model=None) -> HurwitzResult:
    """A(t), b, h and eigenvalues at ``samples`` times of one step along the reference (x = 0).

    Parameters
    ----------
    gains : SurfaceGains or array_like, optional
        The gains (or their packed 21-vector); default the paper's.
    samples : int, optional
        Equally spaced times over the step (default 200).
    gait : Gait, optional
        The reference; default ``Gait()``.
    model : Biped, optional
        The controller's model; default the gait's robot.

    Returns
    -------
    HurwitzResult
        With ``source="reference"``.
    """
    return stability_analysis(gait, model).along_reference(gains, samples)


def hurwitz_margin(gains=None, samples: int = 200, gait=None, model=None) -> float:
    """The frozen-time margin: the minimum over the step of sigma(t) = -max Re eig A(t) along the reference.

    Parameters
    ----------
    gains : SurfaceGains or array_like, optional
        The gains (or their packed 21-vector); default the paper's.
    samples : int, optional
        Equally spaced times over the step (default 200).
    gait : Gait, optional
        The reference; default ``Gait()``.
    model : Biped, optional
        The controller's model; default the gait's robot.

    Returns
    -------
    float
        The margin (1/s); > 0 means every frozen A(t) is Hurwitz.

    Examples
    --------
    >>> round(hurwitz_margin(), 2)     # the paper's gains: some frozen A(t) has an eigenvalue with Re > 0
    -3.45
    """
    return stability_analysis(gait, model).along_reference(gains, samples).margin


def hurwitz_along_walk(t, q, dq, step, gains=None, t_step=None, gait=None, model=None) -> HurwitzResult:
    """A, b, h and eigenvalues at the states of a simulated walk (the arrays of a ``WalkResult``).

    Parameters
    ----------
    t : array_like
        Walk time of each sample (N, s).
    q, dq : array_like
        The states (N, 5 each).
    step : array_like
        The step of each sample (N, int).
    gains : SurfaceGains or array_like, optional
        The gains the walk used; default the paper's.
    t_step : array_like, optional
        Time in the step (N, s); default the time since the first sample of each step.
    gait : Gait, optional
        The reference; default ``Gait()``.
    model : Biped, optional
        The controller's model; default the gait's robot.

    Returns
    -------
    HurwitzResult
        With ``source="walk"``.
    """
    return stability_analysis(gait, model).along_walk(t, q, dq, step, gains, t_step)


def hurwitz_of_walk(walk, gains=None, gait=None, model=None) -> HurwitzResult:
    """:func:`hurwitz_along_walk` on a ``WalkResult`` (its ``t_step`` is used when it has one).

    Parameters
    ----------
    walk : WalkResult
        The walk.
    gains : SurfaceGains or array_like, optional
        The gains the walk used; default the paper's.
    gait : Gait, optional
        The reference; default ``Gait()``.
    model : Biped, optional
        The controller's model; default the gait's robot.

    Returns
    -------
    HurwitzResult
        With ``source="walk"``.
    """
    return hurwitz_along_walk(walk.t, walk.q, walk.dq, walk.step, gains, getattr(walk, "t_step", None), gait, model)
