"""The walking cycle's linearisation, one result for both routes that compute it: :class:`FloquetResult`.

``workbench.stability.poincare.floquet`` differences whole simulated steps (the test oracle, ``method`` =
``"finite_differences"``); ``workbench.stability.orbit.StepMap.linearise`` and ``StepMap.multipliers`` integrate the
variational equations (``method`` = ``"variational"``). Both give the fixed point x* = P(x*) of the step-to-step map
(the post-impact state of the period-one cycle), dP/dx there and its eigenvalues, the Floquet multipliers. What a
route does not compute is None: the finite differences give no dP/dg, dP/dd, indicator derivatives or GSN, and
``multipliers`` (the state's columns only) none of those but d y / d x either.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from workbench.core.result import Result

__all__ = ["FloquetResult", "FIXED_POINT_TOL", "METHODS"]

#: A post-impact state counts as the cycle's fixed point when one step moves it less than this (rad, rad/s).
FIXED_POINT_TOL = 1e-6
#: The routes to the linearisation: ``poincare.floquet`` and ``orbit.StepMap``.
METHODS = ("finite_differences", "variational")


@dataclass(frozen=True)
class FloquetResult(Result):
    """The walking cycle's fixed point and the step-to-step map's linearisation there (a ``Result``).

    ``status`` is ``"stable"`` (every multiplier inside the unit circle, at a settled fixed point), ``"unstable"``
    or ``"not_settled"`` (|P(x*) - x*| at least ``FIXED_POINT_TOL``: multipliers away from the cycle say nothing
    about it); ``success`` is ``stable``. A cycle that cannot be found or linearised is an exception of the route
    (``PoincareError``, ``OrbitError``), not a result.

    Attributes
    ----------
    fixed_point : numpy.ndarray
        x* (10): the post-impact state [q, dq] of the cycle, in its step's labelling.
    jacobian : numpy.ndarray
        dP/dx at x* (10, 10).
    multipliers : numpy.ndarray
        Its eigenvalues, the Floquet multipliers (10, complex), by decreasing modulus.
    residual : float or None
        |P(x*) - x*| (2-norm); None where it was not evaluated (``StepMap.multipliers`` accepts Newton's last
        update without walking from it).
    method : str
        ``"finite_differences"`` (``poincare.floquet``) or ``"variational"`` (``StepMap``).
    wall_time_s : float
        Seconds the linearisation took (the settling walk or Newton included).
    settle_steps : int or None
        Steps walked from the reference start to reach x* (finite differences) or Newton's first guess
        (variational); None when the first guess was given.
    newton_iterations : int or None
        Newton steps that found x*; None for the finite differences (x* is where the walk settled).
    step_time, step_length : float or None
        The cycle's step time (s) and length (m).
    d_gains : numpy.ndarray or None
        dP/dg (10, 21), in ``layout.GAINS`` order; variational with every column only.
    d_couple : numpy.ndarray or None
        dP/dd (10,): per N m of torso couple over the disturbance window; variational with every column only.
    indicators_x : numpy.ndarray or None
        (3, 10) d y / d x of the gait indicators (``orbit.INDICATORS``) of a step at its start state; variational.
    indicators_d : numpy.ndarray or None
        (3,) d y / d d of the indicators of the disturbed step itself; variational with every column only.
    indicators_g : numpy.ndarray or None
        (3, 21) d y / d g at fixed start state; variational with every column only.
    disturbance : tuple or None
        (onset, duration) of the couple column's window (s); with ``d_couple``.
    gsn : float or None
        The Gait Sensitivity Norm (``orbit.gait_sensitivity_norm``, per N m of couple over the window; ``inf`` if
        the cycle is unstable); with ``d_couple``.
    """

    fixed_point: np.ndarray
    jacobian: np.ndarray
    multipliers: np.ndarray
    residual: float | None
    method: str
    wall_time_s: float = 0.0
    settle_steps: int | None = None
    newton_iterations: int | None = None
    step_time: float | None = None
    step_length: float | None = None
    d_gains: np.ndarray | None = None
    d_couple: np.ndarray | None = None
    indicators_x: np.ndarray | None = None
    indicators_d: np.ndarray | None = None
    indicators_g: np.ndarray | None = None
    disturbance: tuple | None = None
    gsn: float | None = None

    kind = "floquet"

    @property
    def spectral_radius(self) -> float:
        """The largest |multiplier|: below 1 (at a settled fixed point) the cycle is locally exponentially stable."""
        return float(np.abs(self.multipliers).max())

    @property
    def settled(self) -> bool:
        """Whether x* is the cycle's fixed point: |P(x*) - x*| below ``FIXED_POINT_TOL`` (or Newton converged)."""
        return self.residual is None or float(self.residual) < FIXED_POINT_TOL

    @property
    def stable(self) -> bool:
        """Whether every Floquet multiplier lies inside the unit circle, at a settled fixed point."""
        return self.spectral_radius < 1.0 and self.settled

    @property
    def status(self) -> str:
        """``"stable"``, ``"unstable"`` or ``"not_settled"``."""
        if not self.settled:
            return "not_settled"
        return "stable" if self.stable else "unstable"

    @property
    def success(self) -> bool:
        """Whether the cycle is stable (``stable``)."""
        return self.stable

    @property
    def message(self) -> str:
        """One line: the verdict, the spectral radius and how x* was found."""
        found = (f"{self.newton_iterations} Newton steps" if self.newton_iterations is not None
                 else f"a {self.settle_steps}-step walk")
        residual = "not evaluated" if self.residual is None else f"{float(self.residual):.2e}"
        verdict = {"stable": "stable walking cycle", "unstable": "unstable walking cycle",
                   "not_settled": "the walk had not settled on a cycle"}[self.status]
        return (f"{verdict}: spectral radius {self.spectral_radius:.4f} ({self.method.replace('_', ' ')}; x* by "
                f"{found}, |P(x*) - x*| {residual})")

    @property
    def fixed_point_gains(self) -> np.ndarray | None:
        """dx*/dg (10, 21): how the fixed point moves with the gains, (I - dP/dx)^-1 dP/dg (implicit
        differentiation of x* = P(x*, g)); None without ``d_gains``."""
        if self.d_gains is None:
            return None
        return np.linalg.solve(np.eye(self.jacobian.shape[0]) - self.jacobian, self.d_gains)

    def summary(self) -> dict:
        """The headline numbers, for strict JSON.

        Returns
        -------
        dict
            The vocabulary, then method, spectral_radius, stable, gsn, residual, settle_steps, newton_iterations,
            step_time (s), step_length (m), the multipliers (``multipliers_real``, ``multipliers_imag``,
            ``multipliers_abs``) and disturbance (``start``, ``duration``; s); None where the route does not
            compute it.
        """
        m = self.multipliers
        d = self.disturbance
        return self._summary({
            "method": self.method, "spectral_radius": self.spectral_radius, "stable": self.stable, "gsn": self.gsn,
            "residual": None if self.residual is None else float(self.residual),
            "settle_steps": None if self.settle_steps is None else int(self.settle_steps),
            "newton_iterations": None if self.newton_iterations is None else int(self.newton_iterations),
            "step_time": self.step_time, "step_length": self.step_length,
            "multipliers_real": m.real, "multipliers_imag": m.imag, "multipliers_abs": np.abs(m),
            "disturbance": None if d is None else {"start": d[0], "duration": d[1]}})

    def report(self) -> str:
        """:meth:`summary` as text for a person.

        Returns
        -------
        str
            ``floquet: <status>: <message>``, the moduli of the multipliers, then the step and the GSN where known.
        """
        s = self.summary()
        lines = [f"floquet: {s['status']}: {s['message']}",
                 "  |Floquet multipliers|: " + ", ".join(f"{v:.4f}" for v in s["multipliers_abs"])]
        if s["step_time"] is not None:
            lines.append(f"  step time {s['step_time']:.4f} s, step length {s['step_length']:.4f} m")
        if self.gsn is not None:
            lines.append(f"  gait sensitivity norm {self.gsn:.4g} per N m of torso couple over "
                         f"{self.disturbance[0]:g} s + {self.disturbance[1]:g} s of the step")
        return "\n".join(lines)
