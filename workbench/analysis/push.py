"""Push recovery judged from walks: the per-step torso mean, whether a push acted, whether and when the walk
recovered, the push step's table and the largest recovered push by bisection.

Used by ``workbench reproduce``, the robustness envelopes, the gain-set reports and the sweep's rows alike.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from workbench.core.layout import Q0
from workbench.core.progress import notify
from workbench.model.control import SurfaceGains
from workbench.walk.options import PushParams
from workbench.walk.results import WalkResult, step_torso_means
from workbench.walk.walker import Walker

__all__ = ["RECOVERY_TOL_DEG", "STEPS_AFTER_PUSH", "per_step_torso_mean", "push_applied", "recovery",
           "recovery_of", "push_step_table", "largest_recovered_push"]

#: A step is back on the limit cycle when its mean torso angle is within this of the cycle's (deg).
RECOVERY_TOL_DEG = 0.05
#: Steps after the push step that ``push_step_table`` reports.
STEPS_AFTER_PUSH = 3


def per_step_torso_mean(result: WalkResult) -> np.ndarray:
    """Time-averaged torso angle (deg) of each complete step.

    Parameters
    ----------
    result : WalkResult
        A walk.

    Returns
    -------
    numpy.ndarray
        (steps_completed,) mean q0 over each step, in degrees.
    """
    return step_torso_means(result.t, result.step, result.q[:, Q0], result.steps_completed)


def push_applied(result: WalkResult, push: PushParams) -> bool:
    """Whether the push acted on the walk (``WalkResult.push_outcome``): its couple is at least ``PUSH_TORQUE_MIN``
    and the walk was still in step ``push.step`` after ``push.start`` into it.

    Parameters
    ----------
    result : WalkResult
        The push walk.
    push : PushParams
        Its push.

    Returns
    -------
    bool
        True when the couple acted; False for a (nearly) zero couple, a step the walk never reached (beyond its steps
        or after it ended early) or an onset after that step's touchdown.
    """
    return bool(result.push_outcome(push)[0])


def recovery(result: WalkResult, push: PushParams, limit_deg: float, tol_deg: float = RECOVERY_TOL_DEG):
    """Whether the push walk recovered: it completed and, from some step on, every step's mean torso angle stays
    within ``tol_deg`` of the undisturbed limit cycle's ``limit_deg``.

    A push that never acted (``push_applied`` False: a couple below ``PUSH_TORQUE_MIN``, a step never reached, an onset
    after the step's touchdown), or a walk that ended before or at the push step (no step after it to judge), is
    never "recovered": (False, None). Callers that report it say ``push_applied`` beside it.

    Parameters
    ----------
    result : WalkResult
        The push walk.
    push : PushParams
        Its push.
    limit_deg : float
        Mean torso angle (deg) of a step of the undisturbed limit cycle.
    tol_deg : float
        How close (deg) a recovered step's mean must be.

    Returns
    -------
    tuple
        (recovered, steps_to_recover): a bool, and the steps after the push until the walk stays within
        ``tol_deg`` (None when not recovered).
    """
    if not result.success or result.steps_completed <= push.step or not push_applied(result, push):
        return False, None  # what recovery_of says, without the step means
    return recovery_of(per_step_torso_mean(result), True, True, push, limit_deg, tol_deg)


def recovery_of(step_means, success: bool, applied: bool, push: PushParams, limit_deg: float,
                tol_deg: float = RECOVERY_TOL_DEG):
    """:func:`recovery` from a walk's figures: its per-step torso means, whether it completed and whether the push
    acted (for a walk known by its figures only, e.g. a ``WalkBatch`` row).

    Parameters
    ----------
    step_means : array_like
        (steps_completed,) the mean torso angle (deg) of each complete step (``per_step_torso_mean``).
    success : bool
        Whether the walk walked every step asked for.
    applied : bool
        Whether the push acted (``push_applied``).
    push : PushParams
        The push.
    limit_deg : float
        Mean torso angle (deg) of a step of the undisturbed limit cycle.
    tol_deg : float
        How close (deg) a recovered step's mean must be.

    Returns
    -------
    tuple
        (recovered, steps_to_recover), as :func:`recovery`.
    """
    means = np.asarray(step_means, dtype=float)
    if not success or len(means) <= push.step or not applied:
        return False, None
    off = np.abs(means - limit_deg) > tol_deg
    off[: push.step - 1] = False
    if off[-1]:
        return False, None
    last_off = int(np.flatnonzero(off)[-1]) + 1 if off.any() else push.step  # 1-based step
    return True, max(0, last_off + 1 - push.step)


def push_step_table(result: WalkResult, push: PushParams, after: int = STEPS_AFTER_PUSH) -> list[dict]:
    """The push walk step by step, from the step before the push to ``after`` steps after it (those walked).

    Parameters
    ----------
    result : WalkResult
        The push walk.
    push : PushParams
        Its push.
    after : int, optional
        Steps after the push step to report (default ``STEPS_AFTER_PUSH``).

    Returns
    -------
    list of dict
        One per step: ``step``; ``min_grf_vertical_N`` and the time into the step where it occurs
        (``min_grf_t_step_s``); ``peak_torque_Nm`` (4, max |tau| over the step); ``touchdown`` (whether the step
        ended in one), then ``step_time_s`` and ``impulse_vertical_Ns`` of that touchdown (None without one);
        ``ended`` the walk's status if it ended in this step, else None. The push step's row also has
        ``peak_torque_push_Nm``, max |tau| while the couple acts.
    """
    rows = []
    last = int(result.step.max()) if result.step.size else 0
    for k in range(max(1, push.step - 1), min(push.step + after, last) + 1):
        sl = result.step == k
        if not sl.any():
            continue
        fy, ts = result.grf[sl, 1], result.t_step[sl]
        i = int(np.argmin(fy))
        td = k <= result.steps_completed
        row = {"step": k, "min_grf_vertical_N": float(fy[i]), "min_grf_t_step_s": float(ts[i]),
               "peak_torque_Nm": [float(v) for v in np.abs(result.tau[sl]).max(axis=0)], "touchdown": td,
               "step_time_s": float(result.steps.step_time[k - 1]) if td else None,
               "impulse_vertical_Ns": float(result.steps.impulse[k - 1][1]) if td else None,
               "ended": None if td or k < last else result.status}
        if k == push.step:
            on = sl & (result.couple != 0)
            row["peak_torque_push_Nm"] = [float(v) for v in np.abs(result.tau[on]).max(axis=0)] if on.any() else None
        rows.append(row)
    return rows


def largest_recovered_push(walker: Walker, gains: SurfaceGains, limit_deg: float, push: PushParams,
                           settle_steps: int = 14, resolution: float = 10.0, upper: float = 20000.0,
                           progress=None) -> tuple[float, int]:
    """Bisection on the push magnitude (same duration, step and start) for the largest the walk recovers from.

    Parameters
    ----------
    walker : Walker
        The walker (its options decide pinned or point foot).
    gains : SurfaceGains
        The controller's gains (with the F0 it is told).
    limit_deg : float
        The undisturbed limit cycle's mean torso angle per step (deg), for ``recovery``.
    push : PushParams
        The push whose torque is searched (its duration, step and start are kept).
    settle_steps : int
        Each trial walks ``push.step + settle_steps`` steps.
    resolution : float
        Bisection stops when the bracket is narrower than this (N m).
    upper : float
        The search gives up doubling here (N m).
    progress : callable, optional
        A ``workbench.core.progress`` callback, after each trial.

    Returns
    -------
    tuple
        (largest recovered torque in N m, walks simulated).
    """
    steps = push.step + settle_steps

    def ok(torque):
        r = walker.walk(steps, gains, replace(push, torque=torque))
        good = recovery(r, push, limit_deg)[0]
        if progress:
            notify(progress, f"  push {torque:8.1f} N m: {'recovered' if good else r.status}")
        return good

    walks = 0
    lo, hi = 0.0, max(push.torque, 1.0)
    while hi < upper:
        walks += 1
        if not ok(hi):
            break
        lo, hi = hi, 2 * hi
    else:
        return upper, walks
    while hi - lo > resolution:
        mid = 0.5 * (lo + hi)
        walks += 1
        if ok(mid):
            lo = mid
        else:
            hi = mid
    return lo, walks
