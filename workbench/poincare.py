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

from .control import SurfaceGains
from .errors import WorkbenchError
from .simulate import Walker

__all__ = ["PoincareResult", "step_map", "floquet"]


class PoincareError(WorkbenchError, RuntimeError):
    """The walk does not settle, or a perturbed step fails, so the map cannot be linearised."""


def step_map(walker: Walker, gains: SurfaceGains, x_plus: np.ndarray) -> np.ndarray:
    """P(x+): walk one step from the post-impact state ``x_plus`` and return the next post-impact state."""
    r = walker.walk(1, gains, x0=x_plus)
    if not r.success:
        raise PoincareError(f"the step from the given state ended with `{r.status}`: {r.message}")
    return np.concatenate([r.steps.q_plus[-1], r.steps.dq_plus[-1]])


@dataclass
class PoincareResult:
    fixed_point: np.ndarray  # (10,) post-impact state of the limit cycle
    residual: float  # |P(x*) - x*|
    jacobian: np.ndarray  # (10, 10) dP/dx at x*
    multipliers: np.ndarray  # eigenvalues of the Jacobian, by decreasing modulus
    settle_steps: int

    @property
    def spectral_radius(self) -> float:
        return float(np.abs(self.multipliers).max())

    @property
    def stable(self) -> bool:
        return self.spectral_radius < 1.0

    def summary(self) -> dict:
        return {"spectral_radius": self.spectral_radius, "stable": self.stable, "residual": self.residual,
                "settle_steps": self.settle_steps,
                "multipliers_abs": [float(v) for v in np.abs(self.multipliers)]}


def floquet(gains: SurfaceGains | None = None, walker: Walker | None = None, settle_steps: int = 120,
            eps: float = 1e-6) -> PoincareResult:
    """Walk ``settle_steps`` steps to the limit cycle, then linearise the step-to-step map there."""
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
