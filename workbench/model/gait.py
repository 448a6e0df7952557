"""The time-based reference gait of section 3 (eqs 8-22), with the errata of docs/conventions.md applied.

Task space: the swing foot's x_e(t) is the quintic of eqs 8-9 solved from its six boundary conditions; y_e is the
parabola through (+-L, 0) with apex H (eq 11 corrected to c2e = -H/L^2); the hip is at x_h = x_e/2 (eq 12) on the
parabola y_h(x_h) through ``hip_height_mid`` at x_h = 0 and ``hip_height_end`` at x_h = +-L/2 (eq 13, pinned). The
torso angle is constant (eq 14). Joint space: the inverse kinematics of eqs 19-22 with atan2 (eq 21's denominator
corrected). Velocities and accelerations come from CasADi's AD.

Beyond t = T (a late touchdown) the reference continues in joint space with the position and velocity it had at T:
q_d(t) = q_d(T) + dq_d(T) (t - T); it is C1 at T and never NaN.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from workbench.core.errors import GaitError, ParameterError
from workbench.model.params import BipedParams, GaitParams

__all__ = ["Gait", "quintic_coefficients", "leg_inverse_kinematics"]

_CHECK_SAMPLES = 2001


def quintic_coefficients(t0, tf, x0, v0, a0, xf, vf, af) -> np.ndarray:
    """The quintic x(t) = sum c_i t^i meeting a position, velocity and acceleration at t0 and at tf (eqs 8-9).

    Parameters
    ----------
    t0, tf : float
        The two times (s), t0 != tf.
    x0, v0, a0 : float
        Position, velocity and acceleration at t0.
    xf, vf, af : float
        Position, velocity and acceleration at tf.

    Returns
    -------
    numpy.ndarray
        The six coefficients c_0..c_5, lowest power first.

    Examples
    --------
    >>> c = quintic_coefficients(0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0)   # rest to rest over [0, 1]
    >>> [round(float(v), 9) + 0.0 for v in c]
    [0.0, 0.0, 0.0, 10.0, -15.0, 6.0]
    """
    rows = []
    for t in (t0, tf):
        rows.append([t**i for i in range(6)])
        rows.append([i * t ** (i - 1) if i >= 1 else 0.0 for i in range(6)])
        rows.append([i * (i - 1) * t ** (i - 2) if i >= 2 else 0.0 for i in range(6)])
    A = np.array([rows[0], rows[1], rows[2], rows[3], rows[4], rows[5]], dtype=float)
    b = np.array([x0, v0, a0, xf, vf, af], dtype=float)
    return np.linalg.solve(A, b)


def leg_inverse_kinematics(x, y, L1, L2, swing: bool):
    """Knee and femur angles of a two-link leg reaching (x, y) (eqs 19-22), the knee flexed the human way.

    Parameters
    ----------
    x, y : float or casadi.SX
        Stance leg (eqs 19-20): the hip relative to the foot. Swing leg (eqs 21-22): the foot relative to the hip (m).
    L1, L2 : float
        Tibia and femur lengths (m).
    swing : bool
        Which leg: eq 21's atan2 (its denominator's sign corrected, docs/conventions.md) for the swing leg, eq 20's
        for the stance leg.

    Returns
    -------
    knee : float or casadi.SX
        q1 (stance) or q4 (swing), in [0, pi] (rad).
    femur : float or casadi.SX
        The femur's absolute angle: q0 + q2 (stance, "up" from the knee) or q3 - q0 (swing, "down" from the hip).
    cos_knee : float or casadi.SX
        The knee's cosine before ``acos``: within [-1, 1] exactly when (x, y) is within reach (``Gait`` checks this
        before it builds the reference).

    Examples
    --------
    >>> knee, femur, cos_knee = leg_inverse_kinematics(0.1, 0.75, 0.40, 0.41, swing=False)
    >>> round(float(knee), 4), round(float(femur), 4)   # q1, and q0 + q2: the femur leans back
    (0.7301, -0.2278)
    """
    cos_knee = (x * x + y * y - L1**2 - L2**2) / (2 * L1 * L2)
    knee = ca.acos(cos_knee)
    A = L2 + L1 * ca.cos(knee)
    B = L1 * ca.sin(knee)
    if swing:
        femur = ca.atan2(A * x - B * y, -B * x - A * y)  # eq 21 with the denominator's sign corrected
    else:
        femur = ca.atan2(A * x - B * y, B * x + A * y)  # eq 20
    return knee, femur, cos_knee


class _FiniteInputFunction(ca.Function):
    """A ``casadi.Function`` whose numeric inputs must be finite.

    ``reference(inf)`` would be q_d(T) + dq_d(T) (inf - T), inf or NaN; here it raises ``ParameterError`` naming
    the input. Symbolic inputs (SX, MX) pass unchanged, and so does everything casadi does with the Function itself
    (codegen, composition); ``map`` keeps the check.
    """

    def __init__(self, fn: ca.Function):
        super().__init__(fn)

    def __call__(self, *args, **kwargs):
        for i, value in enumerate(args):
            self._check(self.name_in(i) if i < self.n_in() else f"input {i}", value)
        for name, value in kwargs.items():
            self._check(name, value)
        return super().__call__(*args, **kwargs)

    def map(self, *args, **kwargs):
        return _FiniteInputFunction(super().map(*args, **kwargs))

    @staticmethod
    def _check(name: str, value) -> None:
        if isinstance(value, (ca.SX, ca.MX)):
            return
        try:
            v = np.asarray(value.full() if isinstance(value, ca.DM) else value, dtype=float)
        except (TypeError, ValueError):
            return  # not numeric: casadi gives its own error
        if v.size == 1 and not math.isfinite(float(v.ravel()[0])):
            raise ParameterError(f"`{name}`={float(v.ravel()[0])!r} s must be a finite time (the reference is "
                                 f"continued beyond T, not to infinity or NaN)")
        if not np.all(np.isfinite(v)):
            k = int(np.flatnonzero(~np.isfinite(v.ravel()))[0])
            raise ParameterError(f"`{name}` must be finite times (s): entry {k} of {v.size} is {float(v.ravel()[k])!r}")


class Gait:
    """Reference trajectories q_d(t), dq_d(t), ddq_d(t) for one step (the clock restarts at each touchdown).

    Checked at construction: the gait must be one the biped can follow over the whole step.

    Parameters
    ----------
    params : GaitParams, optional
        The gait; default section 3's (``GaitParams.paper()``).
    biped : BipedParams, optional
        The robot the gait is planned for (its leg lengths L1, L2); default Table I.

    Attributes
    ----------
    params : GaitParams
        The gait's parameters.
    biped : BipedParams
        The robot's parameters the gait was planned with.
    coefficients : numpy.ndarray
        The quintic x_e(t) of eqs 8-9: six coefficients, lowest power first (``quintic_coefficients``).
    task_space : casadi.Function
        ``task_space(t) -> (x_e, y_e, x_h, y_h)`` for t in [0, T]: the swing foot (eqs 8-11) and the hip (eqs 12-13)
        relative to the stance foot (m).
    inverse_kinematics : casadi.Function
        ``inverse_kinematics(x_h, y_h, x_e, y_e) -> q``: eqs 19-22 at the gait's torso angle (q, 5).
    reference : casadi.Function
        ``reference(t) -> (q_d, dq_d, ddq_d)``: rad, rad/s, rad/s^2 (5 each), valid for every finite t >= 0
        (beyond T continued with the position and velocity at T; C1 and never NaN). A NaN or infinite numeric t
        raises ``ParameterError``; symbolic t passes, so the Function composes and generates code as any other.

    Raises
    ------
    GaitError
        The gait cannot be followed: the hip or the swing foot out of the leg's reach, a knee that would have to
        hyperextend, the swing foot below the ground during the step or at or above the hip.

    Examples
    --------
    >>> gait = Gait()
    >>> q_d, dq_d, ddq_d = gait.reference(0.2)
    >>> q_d.shape
    (5, 1)
    >>> [round(float(v), 6) for v in gait.task_space(0.0)]    # starts: swing foot at -L, hip at -L/2, 0.74 m high
    [-0.45, 0.0, -0.225, 0.74]
    >>> gait.reference(float("nan"))
    Traceback (most recent call last):
    ...
    workbench.core.errors.ParameterError: `t`=nan s must be a finite time (the reference is continued beyond T, ...)
    >>> Gait(GaitParams(hip_height_mid=0.9))
    Traceback (most recent call last):
    ...
    workbench.core.errors.GaitError: `hip_height_mid`=0.9 m is out of reach: the stance leg spans at most 0.81 m ...
    """

    def __init__(self, params: GaitParams | None = None, biped: BipedParams | None = None):
        self.params = g = params or GaitParams.paper()
        self.biped = b = biped or BipedParams.paper()
        L, H, T = g.step_length, g.step_height, g.step_time
        L1, L2 = b.len_tibia, b.len_femur
        try:
            self.coefficients = quintic_coefficients(0.0, T, -L, g.foot_speed, 0.0, L, g.foot_speed, 0.0)
        except np.linalg.LinAlgError as exc:
            raise GaitError(f"the swing foot's quintic (eqs 8-9) has no solution for `step_time`={T!r} s and "
                            f"`foot_speed`={g.foot_speed!r} m/s ({exc})") from None
        if not np.all(np.isfinite(self.coefficients)):
            raise GaitError(f"the swing foot's quintic (eqs 8-9) is not finite for `step_time`={T!r} s and "
                            f"`foot_speed`={g.foot_speed!r} m/s")

        t = ca.SX.sym("t")
        x_e = sum(float(a) * t**i for i, a in enumerate(self.coefficients))
        y_e = -H / L**2 * x_e**2 + H
        x_h = x_e / 2
        c2h = (g.hip_height_end - g.hip_height_mid) / (L / 2) ** 2
        y_h = c2h * x_h**2 + g.hip_height_mid
        self.task_space = ca.Function("task_space", [t], [x_e, y_e, x_h, y_h], ["t"], ["x_e", "y_e", "x_h", "y_h"])
        self._check_reachable(L1, L2)

        xs = ca.SX.sym("x", 4)
        q_ik = self._ik_expr(xs[0], xs[1], xs[2], xs[3], L1, L2)
        self.inverse_kinematics = ca.Function(
            "inverse_kinematics", [xs[0], xs[1], xs[2], xs[3]], [q_ik], ["x_h", "y_h", "x_e", "y_e"], ["q"])

        # Inside the step, evaluate at t clamped to [0, T] so no branch ever sees acos of a value above 1 (if_else,
        # not fmin: fmin's derivative at the tie t = T is 1/2).
        tc = ca.if_else(t <= T, ca.if_else(t >= 0, t, 0), T)
        x_e_c, y_e_c, x_h_c, y_h_c = self.task_space(tc)
        q_in = self._ik_expr(x_h_c, y_h_c, x_e_c, y_e_c, L1, L2)
        dq_in = ca.jacobian(q_in, t)
        q_T_fun = ca.Function("q_T", [t], [q_in, dq_in])
        q_T, dq_T = (np.array(v, dtype=float).ravel() for v in q_T_fun(T))
        q_d = ca.if_else(t <= T, q_in, ca.DM(q_T) + ca.DM(dq_T) * (t - T))
        dq_d = ca.jacobian(q_d, t)
        ddq_d = ca.jacobian(dq_d, t)
        self.reference = _FiniteInputFunction(
            ca.Function("reference", [t], [q_d, dq_d, ddq_d], ["t"], ["q_d", "dq_d", "ddq_d"]))

    def _ik_expr(self, x_h, y_h, x_e, y_e, L1, L2):
        q0 = self.params.torso_angle
        q1, th_f, _ = leg_inverse_kinematics(x_h, y_h, L1, L2, swing=False)
        q4, ps_f, _ = leg_inverse_kinematics(x_e - x_h, y_e - y_h, L1, L2, swing=True)
        return ca.vertcat(q1, th_f - q0, ps_f + q0, q4, q0)

    def _check_reachable(self, L1: float, L2: float) -> None:
        g = self.params
        L, T = g.step_length, g.step_time
        ts = np.linspace(0.0, T, _CHECK_SAMPLES)
        x_e, y_e, x_h, y_h = (np.array(v).ravel() for v in self.task_space.map(_CHECK_SAMPLES)(ts))
        reach, fold = L1 + L2, abs(L1 - L2)
        interior = slice(1, -1)
        if np.any(y_e[interior] < 0):
            k = 1 + int(np.argmin(y_e[interior]))
            raise GaitError(
                f"the swing foot goes below the ground: y_e = {y_e[k]:.4g} m at t = {ts[k]:.4g} s (x_e = "
                f"{x_e[k]:.4g} m, beyond the step end +-L = +-{L} m); `foot_speed`={g.foot_speed} m/s overshoots "
                f"with `step_time`={T} s; 2L/T = {2 * L / T:.4g} m/s keeps x_e within [-L, L]")
        for leg, dx, dy in (("stance", x_h, y_h), ("swing", x_e - x_h, y_e - y_h)):
            dist = np.hypot(dx, dy)
            k = int(np.argmax(dist))
            end_or_mid = "hip_height_end" if abs(x_h[k]) > L / 4 else "hip_height_mid"
            if dist[k] >= reach:
                raise GaitError(
                    f"`{end_or_mid}`={getattr(g, end_or_mid)} m is out of reach: the {leg} leg spans at most "
                    f"{reach:.4g} m but must span {dist[k]:.4g} m at t = {ts[k]:.4g} s (x_h = {x_h[k]:.4g} m); the "
                    f"knee would have to hyperextend; lower `{end_or_mid}` or shorten `step_length`={L} m")
            k = int(np.argmin(dist))
            if dist[k] <= fold:
                raise GaitError(
                    f"the {leg} leg must fold to {dist[k]:.4g} m at t = {ts[k]:.4g} s, below its minimum span "
                    f"|L1 - L2| = {fold:.4g} m; raise `hip_height_mid`={g.hip_height_mid} m")
        if np.any(y_h <= 0):
            raise GaitError(f"the hip goes below the ground: min y_h = {y_h.min():.4g} m")
        if np.any(y_e >= y_h):
            # not a walking gait; and once the swing femur swings past straight up, eq 21's atan2 wraps by 2 pi and
            # q3_d jumps (seen with `step_height`=0.9)
            k = int(np.argmax(y_e - y_h))
            raise GaitError(
                f"`step_height`={g.step_height} m lifts the swing foot to y_e = {y_e[k]:.4g} m at t = {ts[k]:.4g} s, "
                f"at or above the hip (y_h = {y_h[k]:.4g} m); the swing foot must stay below the hip; lower "
                f"`step_height`")

    @property
    def step_time(self) -> float:
        """T (s), the duration of one step: ``params.step_time``."""
        return self.params.step_time

    def __repr__(self) -> str:
        return f"Gait({self.params!r})"
