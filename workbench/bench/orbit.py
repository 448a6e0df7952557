"""``workbench bench`` section (g): the walking cycle's linearisation and the orbital tuner.

- ``floquet``: fixed point + multipliers of the paper's gains by the finite-difference route
  (``poincare.floquet``: 120 settling steps, then 20 perturbed steps) against the exact route
  (``orbit.StepMap.multipliers``), cold (settling walk + Newton) and warm-started (Newton from the fixed point of a
  nearby gain set, the case of a tuner or an atlas); ratios in the same run.
- ``tune``: ``tune_orbital`` with its default settings (4 starts, spectral radius, the default limits): wall time,
  the radius reached, every start's status and the active constraints.
"""

from __future__ import annotations

import statistics
import time

from workbench.core.progress import notify
from workbench.model.control import SurfaceGains
from workbench.stability.orbit import StepMap
from workbench.stability.poincare import floquet
from workbench.walk.walker import Walker

__all__ = ["bench_floquet", "bench_orbital_tune", "WARM_TARGET_S"]

#: the target of section (g): the exact multipliers, warm-started (s)
WARM_TARGET_S = 0.005


def bench_floquet(repeats: int = 3, walker: Walker | None = None, progress=None) -> dict:
    """Time the fixed point + multipliers of a gain set by both routes.

    Parameters
    ----------
    repeats : int, optional
        Repeats of each timing (the median is reported).
    walker : Walker, optional
        The walker (default ``Walker()``, compiled; its library built before timing).
    progress : callable, optional
        A ``workbench.core.progress`` callback.

    Returns
    -------
    dict
        ``finite_differences_s``, ``exact_cold_s``, ``exact_warm_s`` (medians), their ratios
        ``fd_over_exact_warm`` and ``fd_over_exact_cold``, the spectral radius by each route and their difference,
        ``warm_newton_from`` (the gain set the warm start's fixed point belongs to), ``warm_newton_iterations``
        (each one step with its variational equations), ``step_with_sensitivity_s`` (one such step, the state's
        columns) against ``step_alone_s`` (the same step without them), ``warm_target_s`` and
        ``meets_warm_target``.
    """
    walker = walker or Walker()
    step_map = StepMap(walker)
    paper = SurfaceGains.paper()
    nearby = SurfaceGains(lam0=150.0)  # the warm start: the fixed point of a neighbouring gain set
    x_nearby = step_map.multipliers(nearby).fixed_point
    notify(progress, "(g) Floquet multipliers: finite differences of whole steps vs the exact linearisation")

    def timed(fn):
        times, out = [], None
        for _ in range(repeats):
            t0 = time.perf_counter()
            out = fn()
            times.append(time.perf_counter() - t0)
        return statistics.median(times), out

    step_map.step(paper, x_nearby, state_only=True)  # warm the caches of the step's call
    t_step, _ = timed(lambda: step_map.step(paper, x_nearby, state_only=True))
    t_plain, _ = timed(lambda: step_map.fast.walk(paper, 1, x0=x_nearby, options=step_map.options,
                                                  driver=step_map.driver))
    t_fd, fd = timed(lambda: floquet(paper, walker))
    t_cold, cold = timed(lambda: step_map.multipliers(paper))
    t_warm, warm = timed(lambda: step_map.multipliers(paper, x0=x_nearby))
    r_fd, r_exact = fd.spectral_radius, warm.spectral_radius
    return {"finite_differences_s": t_fd, "exact_cold_s": t_cold, "exact_warm_s": t_warm,
            "fd_over_exact_warm": t_fd / t_warm, "fd_over_exact_cold": t_fd / t_cold,
            "spectral_radius_fd": r_fd, "spectral_radius_exact": r_exact,
            "spectral_radius_difference": abs(r_fd - r_exact), "warm_newton_from": nearby.to_dict(),
            "warm_newton_iterations": warm.newton_iterations, "step_with_sensitivity_s": t_step,
            "step_alone_s": t_plain, "warm_target_s": WARM_TARGET_S, "meets_warm_target": t_warm <= WARM_TARGET_S}


def bench_orbital_tune(quick: bool = False, progress=None) -> dict:
    """Run the orbital tuner with its default settings (``quick``: 1 start, 5 iterations) and time it.

    Parameters
    ----------
    quick : bool, optional
        A short run (for the tests), not the target's settings.
    progress : callable, optional
        A ``workbench.core.progress`` callback.

    Returns
    -------
    dict
        ``time_s``, ``starts``, ``max_iter``, ``spectral_radius``, ``gsn``, ``active`` (constraints at the best
        point), ``success`` and per start ``status``, ``iterations``, ``time_s``, ``radius``.
    """
    from workbench.tune.orbital import OrbitalOptions, tune_orbital

    opts = OrbitalOptions(starts=1, max_iter=5) if quick else OrbitalOptions()
    notify(progress, f"(g) orbital tune: {opts.starts} starts, {opts.max_iter} Ipopt iterations each")
    r = tune_orbital(opts, workers=1 if quick else None)
    return {"time_s": r.wall_time_s, "starts": opts.starts, "max_iter": opts.max_iter, "success": r.success,
            "spectral_radius": r.orbit.spectral_radius if r.success else None,
            "gsn": r.orbit.gsn if r.success else None, "active": r.active,
            "gains": r.gains.to_dict() if r.gains else None,
            "per_start": [{"status": s.status, "iterations": s.iterations, "time_s": s.wall_time_s, "radius": s.radius}
                          for s in r.starts]}
