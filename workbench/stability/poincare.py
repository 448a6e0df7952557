"""The step-to-step (Poincare) map of the walk and its Floquet multipliers: the walking cycle's own stability test.

The section is "just after touchdown": P maps the post-impact state x+ of one step (in the new step's labelling) to
the post-impact state of the next. A period-one walking cycle is a fixed point x* = P(x*); it is locally
exponentially stable when every eigenvalue of dP/dx at x* (the Floquet multipliers) lies inside the unit circle.
Unlike the frozen-time Hurwitz test of section 5 this accounts for the time variation and the impacts. dP/dx is
taken by central differences of whole simulated steps (the step's duration moves with the perturbation, which the
map includes); one multiplier is ~0 because every post-impact state lies on the touchdown surface.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from workbench.core.errors import WorkbenchError
from workbench.model.control import SurfaceGains
from workbench.walk.walker import Walker

__all__ = ["PoincareResult", "step_map", "floquet"]


class PoincareError(WorkbenchError, RuntimeError):
    """The walk does not settle, or a perturbed step fails, so the map cannot be linearised."""


def step_map(walker: Walker, gains: SurfaceGains, x_plus: np.ndarray) -> np.ndarray:
    """P(x+): walk one step from the post-impact state ``x_plus`` and return the next post-impact state.

    Parameters
    ----------
    walker : Walker
        The plant, controller and integration options to walk with.
    gains : SurfaceGains
        The gains.
    x_plus : numpy.ndarray
        A post-impact state [q, dq] (10), in the new step's labelling.

    Returns
    -------
    numpy.ndarray
        The state just after the next touchdown (10), in that step's labelling.

    Raises
    ------
    PoincareError
        The step does not end in a touchdown (a fall, a lift-off, ...).
    """
    r = walker.walk(1, gains, x0=x_plus)
    if not r.success:
        raise PoincareError(f"the step from the given state ended with `{r.status}`: {r.message}")
    return np.concatenate([r.steps.q_plus[-1], r.steps.dq_plus[-1]])


#: A post-impact state counts as the cycle's fixed point when one step moves it less than this (rad, rad/s).
FIXED_POINT_TOL = 1e-6

@dataclass
class PoincareResult:
    """The walking cycle's fixed point and the step-to-step map's linearisation there.

    Attributes
    ----------
    fixed_point : numpy.ndarray
        x* (10): the post-impact state [q, dq] of the limit cycle (the state after ``settle_steps`` steps).
    residual : float
        |P(x*) - x*|: how far the walk had settled.
    jacobian : numpy.ndarray
        dP/dx at x* (10, 10), by central differences of whole steps.
    multipliers : numpy.ndarray
        The Jacobian's eigenvalues, the Floquet multipliers (10, complex), by decreasing modulus.
    settle_steps : int
        Steps walked from the default initial state to reach x*.
    """

    fixed_point: np.ndarray  # (10,) post-impact state of the limit cycle
    residual: float  # |P(x*) - x*|
    jacobian: np.ndarray  # (10, 10) dP/dx at x*
    multipliers: np.ndarray  # eigenvalues of the Jacobian, by decreasing modulus
    settle_steps: int

    @property
    def spectral_radius(self) -> float:
        """The largest |multiplier|: below 1, the walking cycle is locally exponentially stable."""
        return float(np.abs(self.multipliers).max())

    @property
    def stable(self) -> bool:
        """Whether every Floquet multiplier lies inside the unit circle, at a settled fixed point (|P(x*) - x*| below
        ``FIXED_POINT_TOL``: multipliers taken away from the cycle say nothing about it)."""
        return self.spectral_radius < 1.0 and float(self.residual) < FIXED_POINT_TOL

    def summary(self) -> dict:
        """The headline numbers, JSON-friendly.

        Returns
        -------
        dict
            ``spectral_radius``, ``stable``, ``residual``, ``settle_steps`` and ``multipliers_abs`` (the moduli).
        """
        return {"spectral_radius": self.spectral_radius, "stable": self.stable, "residual": float(self.residual),
                "settle_steps": int(self.settle_steps),
                "multipliers_abs": [float(v) for v in np.abs(self.multipliers)]}

    def report(self) -> str:
        """:meth:`summary` as text for a person.

        Returns
        -------
        str
            Two lines: the verdict with the spectral radius, then the moduli of the multipliers.
        """
        s = self.summary()
        verdict = "stable" if s["stable"] else "not stable"
        return (f"walking cycle after {s['settle_steps']} steps: {verdict}, spectral radius "
                f"{s['spectral_radius']:.4f} (|P(x*) - x*| = {s['residual']:.2e})\n"
                "  |Floquet multipliers|: " + ", ".join(f"{v:.4f}" for v in s["multipliers_abs"]))


def floquet(gains: SurfaceGains | None = None, walker: Walker | None = None, settle_steps: int = 120,
            eps: float = 1e-6) -> PoincareResult:
    """Walk ``settle_steps`` steps to the limit cycle, then linearise the step-to-step map there.

    Costs 1 + settle_steps + 20 steps of walking (a central difference per state coordinate).

    Parameters
    ----------
    gains : SurfaceGains, optional
        The gains; default the paper's.
    walker : Walker, optional
        The plant, controller and options; default ``Walker()`` (the paper's robot, compiled).
    settle_steps : int, optional
        Steps walked before linearising (default 120, the paper's walk).
    eps : float, optional
        Relative size of the central-difference perturbation of each coordinate (default 1e-6).

    Returns
    -------
    PoincareResult
        The fixed point, the Jacobian and the multipliers.

    Raises
    ------
    PoincareError
        The settling walk or a perturbed step fails.
    """
    walker = walker or Walker()
    gains = gains or SurfaceGains.paper()
    r = walker.walk(settle_steps, gains)
    if not r.success:
        raise PoincareError(f"no limit cycle to linearise: the walk ended with `{r.status}`: {r.message}")
    x_star = np.concatenate([r.steps.q_plus[-1], r.steps.dq_plus[-1]])
    residual = float(np.linalg.norm(step_map(walker, gains, x_star) - x_star))
    J = np.empty((10, 10))
    for i in range(10):
        h = eps * max(1.0, abs(x_star[i]))
        e = np.zeros(10)
        e[i] = h
        J[:, i] = (step_map(walker, gains, x_star + e) - step_map(walker, gains, x_star - e)) / (2 * h)
    mult = np.linalg.eigvals(J)
    return PoincareResult(x_star, residual, J, mult[np.argsort(-np.abs(mult))], settle_steps)
