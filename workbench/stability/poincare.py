"""The step-to-step (Poincare) map of the walk and its Floquet multipliers: the walking cycle's own stability test.

The section is "just after touchdown": P maps the post-impact state x+ of one step (in the new step's labelling) to
the post-impact state of the next. A period-one walking cycle is a fixed point x* = P(x*); it is locally
exponentially stable when every eigenvalue of dP/dx at x* (the Floquet multipliers) lies inside the unit circle.
Unlike the frozen-time Hurwitz test of section 5 this accounts for the time variation and the impacts. dP/dx is
taken by central differences of whole simulated steps (the step's duration moves with the perturbation, which the
map includes); one multiplier is ~0 because every post-impact state lies on the touchdown surface. The result is a
``FloquetResult`` (``workbench.stability.cycle``), the class the exact route (``orbit.StepMap``) returns too.
"""

from __future__ import annotations

import time

import numpy as np

from workbench.core.errors import WorkbenchError
from workbench.model.control import SurfaceGains
from workbench.stability.cycle import FIXED_POINT_TOL, FloquetResult  # noqa: F401 - FIXED_POINT_TOL re-exported
from workbench.walk.walker import Walker

__all__ = ["FloquetResult", "PoincareError", "step_map", "floquet"]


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


def floquet(gains: SurfaceGains | None = None, walker: Walker | None = None, settle_steps: int = 120,
            eps: float = 1e-6) -> FloquetResult:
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
    FloquetResult
        The fixed point (the state after ``settle_steps`` steps), its residual, the Jacobian by central differences
        of whole steps, the multipliers and the cycle's step time and length (``method`` ``"finite_differences"``;
        no dP/dg, dP/dd or GSN: None).

    Raises
    ------
    PoincareError
        The settling walk or a perturbed step fails.
    """
    started = time.perf_counter()
    walker = walker or Walker()
    gains = gains or SurfaceGains.paper()
    r = walker.walk(settle_steps, gains)
    if not r.success:
        raise PoincareError(f"no limit cycle to linearise: the walk ended with `{r.status}`: {r.message}")
    x_star = np.concatenate([r.steps.q_plus[-1], r.steps.dq_plus[-1]])
    one = walker.walk(1, gains, x0=x_star)
    if not one.success:
        raise PoincareError(f"the step from the settled state ended with `{one.status}`: {one.message}")
    residual = float(np.linalg.norm(np.concatenate([one.steps.q_plus[-1], one.steps.dq_plus[-1]]) - x_star))
    J = np.empty((10, 10))
    for i in range(10):
        h = eps * max(1.0, abs(x_star[i]))
        e = np.zeros(10)
        e[i] = h
        J[:, i] = (step_map(walker, gains, x_star + e) - step_map(walker, gains, x_star - e)) / (2 * h)
    mult = np.linalg.eigvals(J)
    return FloquetResult(x_star, J, mult[np.argsort(-np.abs(mult))], residual, "finite_differences",
                         time.perf_counter() - started, settle_steps=settle_steps,
                         step_time=float(one.steps.step_time[-1]), step_length=float(one.steps.step_length[-1]))
