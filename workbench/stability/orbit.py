"""The walking cycle's exact linearisation: fixed point, Floquet multipliers and gait sensitivity, from the variational
equations integrated alongside the compiled step.

The step-to-step map P(x, g, d) takes the post-impact state x of one step (its labelling, step clock 0), the
gains g (``layout.GAINS``) and the amplitude d (N m) of a torso couple acting over a window of the step
(``disturbance``, default 0.10-0.12 s into it) to the next post-impact state. ``StepMap`` evaluates it with the
compiled walk's ``fastwalk_run_sens``, which integrates the variational equations d/dt Phi = A Phi + B over every
accepted step (3-stage Radau IA on the walk's own mesh) and applies the touchdown-time correction and the impact map's
Jacobian at touchdown (the C driver's comment derives it, and says why the boundary layer's kinks need no jump
correction). One walking step with its 32 sensitivity columns costs about as much as a few plain steps.

``StepMap.linearise`` finds the cycle's fixed point x* = P(x*) by Newton (warm-started from a short walk or a given
state) and returns a ``FloquetResult`` (``workbench.stability.cycle``): dP/dx (the multipliers), dP/dg, dP/dd, the
gait indicators' derivatives and the Gait Sensitivity Norm of Hobbelen and Wisse (IEEE T-RO 23(6), 2007).
``workbench.stability.poincare`` keeps the route by central differences of whole steps, the test oracle, and returns
the same class.

Gait indicators (the GSN's y): the step time, the step length and the torso angle at touchdown. The step time and
length are what a stride measures; the torso angle at touchdown is the unactuated coordinate the controller can
only hold through the coupling of eq 31, where a torso push shows first. All three come from the step's own
record (the touchdown state's sensitivity, with the touchdown time's variation), so their derivatives are exact.

The module stays whole: the step map, its linearisation and the scores made from it (the GSN, the smoothed
radius) share one call of the driver's variational route and its buffers.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import numpy as np

from workbench.core import layout as L
from workbench.core.errors import ParameterError, SingularMatrixError, WorkbenchError
from workbench.core.result import Result
from workbench.core.validate import check_int, check_real, validate_steps
from workbench.core.verdict import walk_message
from workbench.model.control import SurfaceGains
from workbench.stability.cycle import FloquetResult
from workbench.walk.compiled.abi import CallBuffers
from workbench.walk.options import DriverOptions, SimOptions
from workbench.walk.walker import Walker

__all__ = ["OrbitError", "StepMap", "SensitivityWalk", "FloquetResult", "INDICATORS", "DISTURBANCE", "LINEARISE_TOL",
           "gait_sensitivity_norm", "smoothed_spectral_radius", "MULTIPLIER_STEP_TOL"]

#: the disturbance window of the d column: (onset, duration) in step time (s), the push of ``workbench stability``
DISTURBANCE = (0.10, 0.02)
#: the integration tolerance of the linearisation (rtol = atol): the Jacobians' accuracy follows it
LINEARISE_TOL = 1e-9
#: the gait indicators of the GSN, in order, with their units
INDICATORS = (("step_time", "s"), ("step_length", "m"), ("torso_touchdown", "rad"))
_NX, _NP = L.STATE.size, L.SENS_COLUMNS.size
_XC, _GC, _DC = L.SENS_COLUMNS["x"], L.SENS_COLUMNS["gains"], L.SENS_COLUMNS["couple"]


class OrbitError(WorkbenchError, RuntimeError):
    """The step map cannot be evaluated or linearised: a step that does not end in a touchdown, a Newton iteration
    that does not converge, a non-transversal touchdown."""


@dataclass(frozen=True)
class SensitivityWalk(Result):
    """A walk with its per-step linearisation (``StepMap.walk``), m = the steps recorded (a ``Result``).

    Attributes
    ----------
    status, message : str
        The walk's verdict (``workbench.core.verdict``) and its one-line message.
    x_plus, x_minus : numpy.ndarray
        (m, 10) post- and pre-impact states.
    duration, length : numpy.ndarray
        (m,) step times (s) and step lengths (m).
    dx_plus, dx_minus : numpy.ndarray
        (m, 10, 32) d x+ / d p and d x- / d p of each step, p = [its start state (10), gains (21), couple
        amplitude over the disturbance window (1)] (``layout.SENS_COLUMNS``); d x- includes the touchdown time's
        variation.
    d_duration, d_length : numpy.ndarray
        (m, 32) d step time / d p and d step length / d p.
    mesh : dict or None
        With ``mesh=True``: ``step``, ``t_step``, ``x`` (n, 10) and ``phi`` (n, 10, 32), Phi = d x(t) / d p at the
        walk's sample times (``SimOptions``' grids: every 1 ms, every 0.1 ms over the first 5 ms of a step) and at
        each touchdown (before the touchdown-time correction); at a sample, Phi comes from a partial Radau step from
        the integration step's start, as accurate as at the steps' ends.
    wall_time_s : float
        The C run's time (s).
    """

    status: str
    message: str
    x_plus: np.ndarray
    x_minus: np.ndarray
    duration: np.ndarray
    length: np.ndarray
    dx_plus: np.ndarray
    dx_minus: np.ndarray
    d_duration: np.ndarray
    d_length: np.ndarray
    mesh: dict | None
    wall_time_s: float

    kind = "sensitivity walk"

    @property
    def success(self) -> bool:
        """Whether the walk completed its steps."""
        return self.status == "completed"

    def summary(self) -> dict:
        """The walk's headline numbers, for strict JSON.

        Returns
        -------
        dict
            The vocabulary, then ``steps_completed``, the step times (s) and lengths (m), and ``mesh_samples`` (0
            without a mesh).
        """
        return self._summary({"steps_completed": int(len(self.duration)), "step_time_s": self.duration,
                              "step_length_m": self.length,
                              "mesh_samples": 0 if self.mesh is None else int(len(self.mesh["t_step"]))})


def gait_sensitivity_norm(jacobian, d_couple, indicators_x, indicators_d) -> float:
    """The Gait Sensitivity Norm: the 2-norm of the gait indicators' linearised response to a unit disturbance.

    The disturbance (a unit torso couple over the disturbance window of step 0) changes step 0's indicators by
    ``indicators_d`` and its end state by e = ``d_couple``; step k >= 1 then starts off the cycle by
    dP/dx^(k-1) e and its indicators change by ``indicators_x`` times that. GSN = sqrt(sum_k |dy_k|^2) over
    k = 0, 1, ... (Hobbelen and Wisse 2007, eq 4), summed exactly: sum_{k>=1} |Y J^(k-1) e|^2 = e^T X e with X the
    solution of the Stein equation X = J^T X J + Y^T Y (no truncation, however close to 1 the spectral radius).

    Parameters
    ----------
    jacobian : array_like
        dP/dx (n, n).
    d_couple : array_like
        dP/dd (n,).
    indicators_x : array_like
        (n_y, n) d y / d x.
    indicators_d : array_like
        (n_y,) d y / d d of the disturbed step.

    Returns
    -------
    float
        The GSN (indicator units per N m); ``inf`` if the cycle is not stable (the response does not decay).
    """
    J = np.asarray(jacobian, dtype=float)
    n = J.shape[0]
    if np.abs(np.linalg.eigvals(J)).max() >= 1.0:
        return math.inf
    e = np.asarray(d_couple, dtype=float)
    Y = np.asarray(indicators_x, dtype=float)
    # vec(X) = (I - J^T kron J^T)^-1 vec(Y^T Y) (column-major vec; X symmetric)
    X = np.linalg.solve(np.eye(n * n) - np.kron(J.T, J.T), (Y.T @ Y).ravel(order="F")).reshape((n, n), order="F")
    total = float(np.sum(np.asarray(indicators_d, dtype=float) ** 2)) + float(e @ X @ e)
    return math.sqrt(max(total, 0.0))


def smoothed_spectral_radius(jacobian, trace_bound: float = 1000.0) -> float:
    """The smoothed spectral radius of Diehl, Mombaur and Noll (IEEE TAC 54(8), 2009): a smooth upper bound of rho.

    rho_eps(J) is the rho > rho(J) at which the solution P of the Stein equation (J/rho)^T P (J/rho) - P = -I
    has trace(P) = sum_k |(J/rho)^k|_F^2 = ``trace_bound`` (= 1/eps). It is smooth in J where the spectral radius is
    not (at multiplicities, when the largest multipliers swap) and tends to rho(J) as the bound grows; it also
    penalises transient growth (a non-normal J). Computed from the eigendecomposition J = V diag(l) V^-1:
    trace P(rho) = sum_ij G_ij H_ji / (1 - conj(l_i) l_j / rho^2), G = V^H V, H = V^-1 V^-H, and a scalar Newton
    iteration on rho.

    Parameters
    ----------
    jacobian : array_like
        dP/dx (n, n).
    trace_bound : float, optional
        1/eps, above n (default 1000).

    Returns
    -------
    float
        rho_eps >= rho(J).

    Raises
    ------
    ParameterError
        A bound not above n.
    """
    J = np.asarray(jacobian, dtype=float)
    n = J.shape[0]
    trace_bound = check_real("trace_bound", trace_bound, n, lo_open=True, limit="the matrix size")
    lam, V = np.linalg.eig(J)
    if not np.abs(lam).max() > 0 or np.linalg.cond(V) > 1e10:  # nilpotent or (nearly) defective: no eigenbasis
        return _smoothed_radius_by_bisection(J, trace_bound)
    Vi = np.linalg.inv(V)
    G, H = V.conj().T @ V, Vi @ Vi.conj().T
    W = (G * H.T).real, (G * H.T).imag
    mu = np.conj(lam)[:, None] * lam[None, :]
    Wc = W[0] + 1j * W[1]

    def trace(r):  # trace P(r) and its derivative in s = 1/r^2
        d = 1.0 - mu / (r * r)
        return float((Wc / d).sum().real), float((Wc * mu / d**2).sum().real)

    r = max(float(np.abs(lam).max()), 1e-300)
    # trace P decreases from +inf (r -> rho+) to n (r -> inf): bracket, then Newton in s = 1/r^2 (safeguarded)
    lo, hi = r, 2.0 * r + 1.0
    while trace(hi)[0] > trace_bound:
        lo, hi = hi, 2.0 * hi
    x = hi
    for _ in range(100):
        t, dt = trace(x)
        if abs(t - trace_bound) < 1e-12 * trace_bound:
            break
        if t > trace_bound:
            lo = x
        else:
            hi = x
        s = 1.0 / (x * x) - (t - trace_bound) / dt if dt != 0 else -1.0  # Newton in s
        x_new = 1.0 / math.sqrt(s) if s > 0 else math.inf
        x = x_new if lo < x_new < hi else 0.5 * (lo + hi)
    return float(x)


def _smoothed_radius_by_bisection(J: np.ndarray, trace_bound: float) -> float:
    """``smoothed_spectral_radius`` with the Stein equation solved directly (Kronecker form) and bisection on rho."""
    n = J.shape[0]
    if not np.any(J):  # trace P = n for every rho > 0: the bound is never reached, rho_eps = rho = 0
        return 0.0

    def trace(r):
        A = J / r
        return float(np.trace(np.linalg.solve(np.eye(n * n) - np.kron(A.T, A.T), np.eye(n).ravel()).reshape(n, n)))

    lo = float(np.abs(np.linalg.eigvals(J)).max())
    hi = 2.0 * lo + 1.0
    while trace(hi) > trace_bound:
        lo, hi = hi, 2.0 * hi
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mid in (lo, hi):
            break
        try:
            t = trace(mid)
        except np.linalg.LinAlgError:
            t = math.inf
        lo, hi = (mid, hi) if t > trace_bound else (lo, mid)
    return float(hi)


class StepMap:
    """P(x, g, d) of a walker's compiled walk, with its exact Jacobians.

    Parameters
    ----------
    walker : Walker, optional
        Plant, controller and options (``Walker()``: the paper's robot); its compiled engine is used (built on
        first use, cached on disk).
    options : SimOptions, optional
        The walk's options (failure thresholds, ``pinned``); default the walker's, with tolerances
        ``LINEARISE_TOL``.
    driver : DriverOptions, optional
        The integrator's own knobs.
    disturbance : tuple of float, optional
        (onset, duration) in step time (s) of the couple column's window (``DISTURBANCE``).

    Attributes
    ----------
    walker : Walker
        The walker.
    fast : FastWalk
        Its compiled engine, whose library holds ``fastwalk_run_sens``.
    options : SimOptions
        The walk's options.
    driver : DriverOptions
        The integrator's knobs.
    disturbance : tuple of float
        (onset, duration) of the couple column's window (s).

    Raises
    ------
    OrbitError
        The compiled walk is not available here.
    ParameterError
        A disturbance window out of range.

    Examples
    --------
    >>> m = StepMap()                                       # doctest: +SKIP
    >>> orbit = m.linearise(SurfaceGains.paper())           # doctest: +SKIP
    >>> round(orbit.spectral_radius, 4)                     # doctest: +SKIP
    0.7285
    """

    def __init__(self, walker: Walker | None = None, options: SimOptions | None = None,
                 driver: DriverOptions | None = None, disturbance: tuple = DISTURBANCE):
        self.walker = walker or Walker()
        self.options = options or replace(self.walker.options, rtol=LINEARISE_TOL, atol=LINEARISE_TOL)
        self.driver = driver or DriverOptions(samples=False)
        if not isinstance(self.options, SimOptions):
            raise ParameterError(f"`options` must be a SimOptions, got a {type(self.options).__name__}")
        if not isinstance(self.driver, DriverOptions):
            raise ParameterError(f"`driver` must be a DriverOptions, got a {type(self.driver).__name__}")
        try:
            onset, duration = disturbance
        except (TypeError, ValueError):
            raise ParameterError(f"`disturbance`={disturbance!r} must be (onset, duration) in seconds") from None
        onset = check_real("disturbance onset", onset, 0.0, 100.0, unit="s")
        duration = check_real("disturbance duration", duration, 0.0, 100.0, lo_open=True, unit="s")
        self.disturbance = (onset, duration)
        fast = self.walker._fast_walk()
        if fast is None:
            raise OrbitError("the exact linearisation needs the compiled walk, which cannot be built here")
        self.fast = fast
        self._run_sens = fast._driver.run_sens  # typed once, in workbench.walk.compiled.abi
        # the compiled walk's own option vector and buffer sizes: one packing of (options, driver) for both
        self._plan = fast._plan(self.options, replace(self.driver, samples=False))
        self._plan_sampled = fast._plan(self.options, replace(self.driver, samples=True))

    def walk(self, gains: SurfaceGains, steps: int = 1, x0=None, mesh: bool = False, state_only: bool = False,
             mesh_capacity: int = 1024, *, disturbance=None, window: tuple | None = None,
             theta=None) -> SensitivityWalk:
        """Walk ``steps`` steps from ``x0`` with the variational equations.

        Parameters
        ----------
        gains : SurfaceGains
            The gains.
        steps : int, optional
            Steps to walk.
        x0 : array_like, optional
            The start state (10); default the reference at t = 0.
        mesh : bool, optional
            Also record Phi along the walk (``SensitivityWalk.mesh``).
        state_only : bool, optional
            Only the state's columns (d / d x0): about half the cost; the gains' and the couple's are left zero.
        mesh_capacity : int, optional
            Rows of the mesh record per step to allocate first (grown and rerun if short: never truncated).
            The samples' Phi costs about 10 times the walk's own integration.
        disturbance : Disturbance or array_like, optional
            What the walk meets: a ``Disturbance`` (couples and ground) or its table (steps x ``DISTURBANCE``, as
            ``walk.options.disturbance_table``); default nothing. The sensitivities are those of the disturbed walk.
        window : (float, float), optional
            (onset, duration) in step time (s) of the couple column, in every step; default the map's
            ``disturbance``. With a couple of the table in the same window of a step, that step's couple column is
            d x / d (the couple's amplitude) along the pushed walk.
        theta : array_like, optional
            The run-time parameters (``layout.THETA``: plant and model); default the walker's.

        Returns
        -------
        SensitivityWalk
            The steps and their linearisations.
        """
        if not isinstance(gains, SurfaceGains):
            raise ParameterError(f"`gains` must be a SurfaceGains, got a {type(gains).__name__}")
        steps = validate_steps(steps)
        mesh_capacity = check_int("mesh_capacity", mesh_capacity, 1, 10**6)
        g = np.ascontiguousarray(gains.as_vector(), dtype=float)
        x = self.fast.x_reference.copy() if x0 is None else np.array(x0, dtype=float).ravel().copy()
        if x.size != _NX or not np.all(np.isfinite(x)):
            raise ParameterError(f"`x0` must be {_NX} finite numbers ([q (5), dq (5)]), got {x0!r}")
        dist = self._table(disturbance, steps)
        if window is not None:
            try:
                onset, duration = (float(v) for v in window)
            except (TypeError, ValueError):
                raise ParameterError(f"`window`={window!r} must be (onset, duration) in seconds") from None
            window = (check_real("window onset", onset, 0.0, 100.0, unit="s"),
                      check_real("window duration", duration, 0.0, 100.0, lo_open=True, unit="s"))
        th = self.fast.theta if theta is None else np.ascontiguousarray(theta, dtype=float).ravel()
        if th.size != L.THETA.size or not np.all(np.isfinite(th)):
            raise ParameterError(f"`theta` must be {L.THETA.size} finite numbers (layout.THETA), got {th.size}")
        while True:
            out = self._call(x, g, steps, mesh_capacity * steps if mesh else 0,
                             L.STATE.size if state_only else L.SENS_COLUMNS.size, dist, window or self.disturbance,
                             th)
            if out["n_mesh"] <= out["cap_mesh"]:
                break
            mesh_capacity = out["n_mesh"] // steps + 16
        return out["walk"]

    @staticmethod
    def _table(disturbance, steps: int) -> np.ndarray:
        """The driver's disturbance table for ``steps`` steps (zeros: no couple, flat ground)."""
        from workbench.walk.options import Disturbance, disturbance_table

        if disturbance is None:
            return np.zeros((steps, L.DISTURBANCE.size))
        if isinstance(disturbance, Disturbance):
            return disturbance_table(disturbance, steps)
        t = np.array(disturbance, dtype=float)
        if t.ndim != 2 or t.shape[1] != L.DISTURBANCE.size or t.shape[0] < steps or not np.all(np.isfinite(t)):
            raise ParameterError(f"`disturbance` must be a Disturbance or a finite table of >= {steps} rows of "
                                 f"{L.DISTURBANCE.size} (layout.DISTURBANCE), got shape {t.shape}")
        return np.ascontiguousarray(t[:steps])

    def _call(self, x, g, steps, cap_mesh, columns, dist=None, window=None, theta=None):
        plan = self._plan
        if cap_mesh:  # Phi is recorded at the walk's sample times (the grid of SimOptions), so samples are on
            plan = self._plan_sampled
        n_samples, n_table = plan.capacity(steps), plan.n_table
        sens_opt = np.array([*(window or self.disturbance), columns], dtype=float)
        buf = CallBuffers(steps, n_samples, n_table, sens_opt=sens_opt, cap_mesh=cap_mesh)
        if dist is None:  # no couple (the couple column is the sensitivity's), flat
            dist = np.zeros((steps, L.DISTURBANCE.size))
        buf.inputs(x, g, dist, self.fast.theta if theta is None else theta, plan.opt)
        t0 = time.perf_counter()
        code = self._run_sens(buf.ref)
        wall = time.perf_counter() - t0
        info, counts, step_buf, sens, mesh = buf.info, buf.counts, buf.steps, buf.sens, buf.mesh
        n_mesh = int(buf.n_mesh[0])
        if code == -1:
            raise ParameterError(f"the compiled walk refused an input (index {int(L.INFO.part(info, 'value'))})")
        m = int(L.COUNTS.part(counts, "steps"))
        inf = L.INFO.split(info)
        status = L.DRIVER_STATUS[code]
        detail = L.DRIVER_DETAILS[int(inf["detail"])]
        message = walk_message(status, detail, t=float(inf["t"]), step=int(inf["step"]),
                               t_step=float(inf["t_step"]), steps_done=m, value=float(inf["value"]),
                               options={"min_hip_height": self.options.min_hip_height,
                                        "max_torso_angle": self.options.max_torso_angle,
                                        "min_step_time": self.options.min_step_time,
                                        "max_step_time": self.options.max_step_time_factor * self.fast.step_time})
        stp = L.STEP.split(step_buf[:m])
        sn = L.SENS_STEP.split(sens[:m])
        shape = (m, _NP, _NX)  # column-major 10 x 32 blocks
        rec = None
        if cap_mesh:
            k = min(n_mesh, cap_mesh)
            mm = L.SENS_MESH.split(mesh[:k].copy())
            rec = {"step": mm["step"].astype(int), "t_step": mm["t_step"], "x": mm["x"],
                   "phi": mm["phi"].reshape(k, _NP, _NX).transpose(0, 2, 1)}
        walk = SensitivityWalk(status, message, stp["x_post"].copy(), stp["x_pre"].copy(), stp["duration"].copy(),
                               stp["length"].copy(), sn["dx_plus"].reshape(shape).transpose(0, 2, 1).copy(),
                               sn["dx_minus"].reshape(shape).transpose(0, 2, 1).copy(), sn["duration"].copy(),
                               sn["length"].copy(), rec, wall)
        return {"walk": walk, "n_mesh": n_mesh, "cap_mesh": cap_mesh}

    def step(self, gains: SurfaceGains, x, state_only: bool = False) -> SensitivityWalk:
        """P at ``x``: one step with its linearisation; raises if the step does not end in a touchdown.

        Parameters
        ----------
        gains : SurfaceGains
            The gains.
        x : array_like
            A post-impact state (10).
        state_only : bool, optional
            Only d / d x0 (see ``walk``).

        Returns
        -------
        SensitivityWalk
            One recorded step.

        Raises
        ------
        OrbitError
            The step ended otherwise (a fall, a lift-off, ...) or its linearisation is not finite.
        """
        r = self.walk(gains, 1, x0=x, state_only=state_only)
        if not r.success:
            raise OrbitError(f"the step from the given state ended with `{r.status}`: {r.message}")
        if not (np.all(np.isfinite(r.dx_plus)) and np.all(np.isfinite(r.d_duration))):
            raise OrbitError("the step's linearisation is not finite (a singular Radau system or a touchdown "
                             "that does not cross the ground transversally)")
        return r

    def fixed_point(self, gains: SurfaceGains, x0=None, settle_steps: int = 30, tol: float = 1e-10,
                    max_iter: int = 20, state_only: bool = False,
                    step_tol: float | None = None) -> tuple[np.ndarray, SensitivityWalk, int]:
        """x* = P(x*) by Newton on x - P(x) = 0, with the exact dP/dx.

        Parameters
        ----------
        gains : SurfaceGains
            The gains.
        x0 : array_like, optional
            The first guess (a previous gain set's x*); default: the post-impact state after ``settle_steps``
            steps from the reference start.
        settle_steps : int, optional
            Steps walked for the default guess.
        tol : float, optional
            Stop at the first point x with |P(x) - x| below this (2-norm).
        max_iter : int, optional
            At most this many Newton steps.
        state_only : bool, optional
            The returned step's linearisation with the state's columns only (enough for the multipliers).
        step_tol : float, optional
            Also stop when a Newton step is below this: x* is then the updated point (its residual, quadratic in
            the step, is not evaluated) and the linearisation is that of the last evaluated point, within the step
            of x*. Saves the last evaluation (the fast route of ``multipliers``).

        Returns
        -------
        tuple
            (x*, the step from x* with its linearisation, Newton steps taken).

        Raises
        ------
        OrbitError
            The settling walk fails, or Newton does not converge.
        """
        settle_steps = check_int("settle_steps", settle_steps, 1, L_MAX_SETTLE)
        max_iter = check_int("max_iter", max_iter, 0, 10_000)
        tol = check_real("tol", tol, 0.0, 1.0, lo_open=True)
        if x0 is None:
            try:  # the walk checks M of eq 31 along the gait first
                r = self.fast.walk(gains, settle_steps, options=self.options,
                                   driver=replace(self.driver, samples=False))
            except SingularMatrixError as err:
                raise OrbitError(f"no walking cycle to start from: {err}") from None
            if not r.success:
                raise OrbitError(f"no walking cycle to start from: the walk ended with `{r.status}`: {r.message}")
            x = np.concatenate([r.steps.q_plus[-1], r.steps.dq_plus[-1]])
        else:
            x = np.array(x0, dtype=float).ravel().copy()
        # Newton on F(x) = P(x) - x, F' = dP/dx - I; each evaluation of P gives its exact Jacobian, so the loop
        # stops at the first evaluated point whose residual is below tol (its Jacobian is the one returned)
        for it in range(max_iter + 1):
            s = self.step(gains, x, state_only=True)
            residual = s.x_plus[0] - x
            if np.linalg.norm(residual) < tol:
                if not state_only:
                    s = self.step(gains, x)
                return x, s, it
            try:
                dx = np.linalg.solve(np.eye(_NX) - s.dx_plus[0][:, _XC], residual)
            except np.linalg.LinAlgError:
                raise OrbitError("a Floquet multiplier is 1 at the Newton iterate (I - dP/dx is singular): no "
                                 "isolated fixed point") from None
            if step_tol is not None and state_only and np.linalg.norm(dx) < step_tol:
                return x + dx, s, it + 1
            x = x + dx
        raise OrbitError(f"Newton on the fixed point did not converge in {max_iter} steps (last residual "
                         f"{np.linalg.norm(residual):.2e})")

    def multipliers(self, gains: SurfaceGains, x0=None, settle_steps: int = 30) -> FloquetResult:
        """The fixed point and the Floquet multipliers alone (the state's columns only: the fastest route).

        Newton stops once its step is below ``MULTIPLIER_STEP_TOL``; the multipliers are those of the last evaluated
        point, that close to x* (an error of that order in the multipliers).

        Parameters
        ----------
        gains : SurfaceGains
            The gains.
        x0 : array_like, optional
            Newton's first guess (see ``fixed_point``).
        settle_steps : int, optional
            Steps walked for the default guess.

        Returns
        -------
        FloquetResult
            x*, dP/dx, the multipliers (by decreasing modulus), the indicators' d y / d x, the step time and length;
            ``residual`` None (not evaluated at x*), and None for what needs the gains' and the couple's columns
            (dP/dg, dP/dd, the GSN).
        """
        started = time.perf_counter()
        x, s, iters = self.fixed_point(gains, x0, settle_steps, state_only=True, step_tol=MULTIPLIER_STEP_TOL)
        orbit = self.orbit_at(x, s, iters, state_only=True, settle_steps=settle_steps if x0 is None else None)
        return replace(orbit, residual=None, wall_time_s=time.perf_counter() - started)

    def linearise(self, gains: SurfaceGains, x0=None, settle_steps: int = 30) -> FloquetResult:
        """The cycle's fixed point and the exact linearisation there.

        Parameters
        ----------
        gains : SurfaceGains
            The gains.
        x0 : array_like, optional
            Newton's first guess (see ``fixed_point``).
        settle_steps : int, optional
            Steps walked for the default guess.

        Returns
        -------
        FloquetResult
            Fixed point, Jacobians, multipliers, indicator derivatives and the GSN (``method`` ``"variational"``).
        """
        started = time.perf_counter()
        x, s, iters = self.fixed_point(gains, x0, settle_steps)
        orbit = self.orbit_at(x, s, iters, settle_steps=settle_steps if x0 is None else None)
        return replace(orbit, wall_time_s=time.perf_counter() - started)

    def orbit_at(self, x, s: SensitivityWalk, iterations: int = 0, state_only: bool = False,
                 settle_steps: int | None = None) -> FloquetResult:
        """The ``FloquetResult`` of a one-step ``SensitivityWalk`` from ``x`` (x taken as the fixed point).

        Parameters
        ----------
        x : numpy.ndarray
            The step's start state.
        s : SensitivityWalk
            ``step(gains, x)``.
        iterations : int, optional
            Newton steps that found ``x``.
        state_only : bool, optional
            ``s`` has the state's columns only (``step(..., state_only=True)``): dP/dg, dP/dd, the indicators'
            d y / d g and d y / d d and the GSN are None.
        settle_steps : int, optional
            Steps walked for Newton's first guess (None: it was given).

        Returns
        -------
        FloquetResult
            As ``linearise``; ``wall_time_s`` is the step's.
        """
        if not state_only and self.disturbance[0] >= s.duration[0]:
            raise OrbitError(f"the disturbance window starts at {self.disturbance[0]:g} s, after the step's "
                             f"touchdown at {s.duration[0]:.4f} s: dP/dd and the GSN would be 0 (give an onset "
                             f"within the step)")
        J = s.dx_plus[0]
        Y = np.vstack([s.d_duration[0], s.d_length[0], s.dx_minus[0][L.Q0]])
        jx, yx = J[:, _XC].copy(), Y[:, _XC].copy()
        full = {} if state_only else {
            "d_gains": J[:, _GC].copy(), "d_couple": J[:, _DC].ravel().copy(), "indicators_d": Y[:, _DC].ravel().copy(),
            "indicators_g": Y[:, _GC].copy(), "disturbance": self.disturbance,
            "gsn": gait_sensitivity_norm(jx, J[:, _DC].ravel(), yx, Y[:, _DC].ravel())}
        return FloquetResult(x, jx, _multipliers(jx), float(np.linalg.norm(s.x_plus[0] - x)), "variational",
                             s.wall_time_s, settle_steps=settle_steps, newton_iterations=iterations,
                             step_time=float(s.duration[0]), step_length=float(s.length[0]), indicators_x=yx, **full)


def _multipliers(jacobian: np.ndarray) -> np.ndarray:
    """The eigenvalues of dP/dx by decreasing modulus."""
    mult = np.linalg.eigvals(jacobian)
    return mult[np.argsort(-np.abs(mult))]


#: ``StepMap.multipliers`` accepts the Newton update below this step (rad, rad/s) without evaluating it
MULTIPLIER_STEP_TOL = 1e-8
#: at most this many settling steps for Newton's first guess
L_MAX_SETTLE = 10_000
