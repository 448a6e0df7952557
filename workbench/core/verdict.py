"""How a walk ends: the statuses, what each detail means, and the one message both walk engines give.

The rules (the order of the checks, how a crossing is located, the touchdown guard, scuffs, trips, what ``pinned``
changes) are written once, in docs/verdicts.md. This module is their vocabulary, shared by both engines
(``workbench.walk.compiled.fastwalk`` and ``workbench.walk.cvodes``).
"""

from __future__ import annotations

__all__ = ["STATUSES", "DETAILS", "COMPILED_ONLY", "CVODES_ONLY", "GROUND_TOL", "walk_message"]

#: At t_step = 0 the new swing foot is on the ground if within this height (m): the impact's rounding.
GROUND_TOL = 1e-9

#: Every status a walk can end with, and what it means.
STATUSES = {
    "completed": "all requested steps were walked",
    "fell": "the hip dropped below `min_hip_height` or the torso passed `max_torso_angle`",
    "lift_off": "the stance foot would have to pull on the ground (vertical GRF or touchdown impulse below zero)",
    "early_touchdown": "the swing foot touched down before `min_step_time`",
    "no_touchdown": "the swing foot did not reach the ground ahead within `max_step_time`",
    "tripped": "the swing foot passed the stance foot below the ground ahead (after a scuff, or at a step up's riser)",
    "diverged": "the integrator failed or the state became non-finite",
}

#: Details of a status (the cause); '' for completed. The one list: the compiled driver's detail codes
#: (``layout.DRIVER_DETAILS``) are these minus ``CVODES_ONLY``, in this order.
DETAILS = {
    "hip": "fell: hip height crossed `min_hip_height`",
    "torso_forward": "fell: q0 crossed +`max_torso_angle`",
    "torso_backward": "fell: q0 crossed -`max_torso_angle`",
    "grf": "lift_off: the vertical ground force crossed zero in single support",
    "impulse": "lift_off: the touchdown impulse's vertical component is <= 0",
    "trip": "tripped: the swing foot passed the stance foot below the ground",
    "max_step_time": "no_touchdown: the step clock reached `max_step_time`",
    "min_step_time": "early_touchdown: touchdown before `min_step_time`",
    "nan": "diverged: a NaN in the state or an event value",
    "underflow": "diverged: the step size fell below the engine's minimum",
    "max_steps": "diverged: too many integration steps in one walking step",
    "integrator": "diverged: the integrator reported a failure",
    "samples_truncated": "completed, but the sample buffer was full",
    "invalid": "an input out of the compiled driver's range (reported as a ParameterError, never as a walk)",
}

#: Details only the compiled engine gives. ``underflow`` and ``max_steps`` are its own Rosenbrock integrator's
#: step-size and step-budget limits (``DriverOptions.h_min``, ``max_steps``; CVODES reports its own as
#: ``integrator``); ``samples_truncated``: only the driver writes into a preallocated sample buffer (CVODES appends);
#: ``invalid``: the driver's own range check of its inputs (never a walk's detail: a ``ParameterError``).
COMPILED_ONLY = frozenset({"underflow", "max_steps", "samples_truncated", "invalid"})
#: Details only the CVODES engine gives: ``integrator``, CasADi's CVODES raising an error (too many steps, an
#: error test failing repeatedly); the compiled driver's failures of that kind are ``underflow`` and ``max_steps``.
CVODES_ONLY = frozenset({"integrator"})


def walk_message(status: str, detail: str, *, t: float, step: int, t_step: float, steps_done: int,
                 value: float = float("nan"), options: dict | None = None, extra: str = "") -> str:
    """The one-line message of a walk that ended with ``status``; both walk engines call it.

    Parameters
    ----------
    status : str
        A key of ``STATUSES``.
    detail : str
        Its cause, a key of ``DETAILS`` ('' for ``completed``).
    t : float
        Walk time of the end (s), the located crossing.
    step : int
        The step it happened in (1-based).
    t_step : float
        Time into that step (s).
    steps_done : int
        Steps completed.
    value : float, optional
        The quantity that carries information, by status: the touchdown impulse's vertical component (N s) for
        ``lift_off``/``impulse``, the step's duration (s) for ``early_touchdown``, the swing foot's height (m,
        negative: its height above the ground ahead of the stance foot) for ``tripped``.
    options : dict, optional
        The limits by their ``SimOptions`` names: ``min_hip_height`` (m), ``max_torso_angle`` (rad),
        ``min_step_time`` and ``max_step_time`` (s).
    extra : str, optional
        Appended after "; ".

    Returns
    -------
    str
        The message.

    Examples
    --------
    >>> walk_message("fell", "hip", t=1.2, step=3, t_step=0.3, steps_done=2, options={"min_hip_height": 0.5})
    'fell: the hip dropped below min_hip_height = 0.5 m at t = 1.2000 s, step 3 (t_step = 0.3000 s)'
    """
    o = options or {}
    at = f"at t = {t:.4f} s, step {step} (t_step = {t_step:.4f} s)"
    if status == "completed":
        return f"walked {steps_done} steps in {t:.4f} s" + (f"; {extra}" if extra else "")
    if status == "fell":
        if detail == "hip":
            text = f"fell: the hip dropped below min_hip_height = {o.get('min_hip_height')} m {at}"
        else:
            sign = "+" if detail == "torso_forward" else "-"
            text = f"fell: the torso passed {sign}max_torso_angle = {sign}{o.get('max_torso_angle')} rad {at}"
    elif status == "lift_off":
        if detail == "impulse":
            text = (f"lift_off: the touchdown impulse would pull the new stance foot down (vertical {value:.3f} N s) "
                    f"{at}")
        else:
            text = (f"lift_off: the vertical ground force fell to zero {at}; a point foot cannot pull on the ground "
                    f"(SimOptions(pinned=True) continues as if pinned)")
    elif status == "tripped":
        text = f"tripped: the swing foot passed the stance foot {-1000 * value:.1f} mm below the ground {at}"
    elif status == "no_touchdown":
        text = (f"no_touchdown: the swing foot did not reach the ground ahead of the stance foot within "
                f"max_step_time = {o.get('max_step_time', float('nan')):.4f} s {at}")
    elif status == "early_touchdown":
        text = f"early_touchdown: touchdown after {value:.4f} s < min_step_time = {o.get('min_step_time')} s {at}"
    elif status == "diverged":
        why = {"nan": "a NaN in the state", "underflow": "the step size fell below h_min",
               "max_steps": "too many integration steps in one walking step",
               "integrator": "the integrator failed"}.get(detail, detail)
        text = f"diverged: {why} {at}"
    else:
        text = f"{status} {at}"
    return text + (f"; {extra}" if extra else "")
