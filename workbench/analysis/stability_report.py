"""``workbench stability``: every stability and robustness figure of one gain set, side by side.

The frozen-time margin (section 5's criterion) along the reference and along the walk, the walking cycle's exact
Floquet multipliers, spectral radius and Gait Sensitivity Norm (``workbench.stability.orbit``), the 120-step walk's
outcome with the torques and ground forces it needed, and the largest recovered push (the paper's push: a 0.02 s torso
couple from 0.10 s into step 4; bisection on its magnitude) with the stance foot pinned and as a point foot.
``gain_set_report`` computes them for scripts (and ``workbench reproduce``'s comparison); the command prints one
line per figure, or JSON.
"""

from __future__ import annotations

import math
import time

from workbench.analysis.push import largest_recovered_push
from workbench.analysis.robustness import limit_cycle_torso_deg
from workbench.core.errors import WorkbenchError
from workbench.core.progress import notify
from workbench.core.validate import check_int
from workbench.model.control import SurfaceGains
from workbench.stability.frozen import hurwitz_margin, hurwitz_of_walk
from workbench.stability.orbit import OrbitError, StepMap
from workbench.walk.options import PushParams, SimOptions
from workbench.walk.walker import Walker

__all__ = ["gain_set_report", "report_lines"]


def gain_set_report(gains: SurfaceGains | None = None, steps: int = 120, pushes: bool = True,
                    walker: Walker | None = None, step_map: StepMap | None = None, progress=None) -> dict:
    """The stability and robustness figures of one gain set.

    Parameters
    ----------
    gains : SurfaceGains, optional
        The gains (default the paper's); their F0 is the controller's push budget.
    steps : int, optional
        Steps of the undisturbed walk from the reference start (default 120, the paper's).
    pushes : bool, optional
        Also bisect for the largest recovered push, pinned and point foot (about 30 walks of 18 steps each).
    walker : Walker, optional
        The point-foot walker (default ``Walker()``); the pinned one shares its plant and gait.
    step_map : StepMap, optional
        The exact linearisation (default ``StepMap(walker)``).
    progress : callable, optional
        A ``workbench.core.progress`` callback.

    Returns
    -------
    dict
        JSON-friendly: ``gains``, ``frozen_margin_reference`` and ``frozen_margin_walk`` (1/s), ``floquet``
        (``FloquetResult.summary()`` or ``{"error": ...}``), ``walk`` (status, message, steps, peak torques, min
        vertical ground force, friction needed), ``largest_push_Nm`` (``pinned``, ``point_foot``; None when not
        searched or the walk fails) and ``times_s``.
    """
    gains = gains or SurfaceGains.paper()
    if not isinstance(gains, SurfaceGains):
        raise WorkbenchError(f"`gains` must be a SurfaceGains, got a {type(gains).__name__}")
    steps = check_int("steps", steps, 1, 100_000)
    walker = walker or Walker()
    times = {}
    t0 = time.perf_counter()
    out: dict = {"gains": gains.to_dict()}
    out["frozen_margin_reference"] = float(hurwitz_margin(gains, gait=walker.gait, model=walker.controller.model))
    times["frozen"] = time.perf_counter() - t0
    notify(progress, f"frozen-time margin along the reference: {out['frozen_margin_reference']:+.4g} 1/s")

    t0 = time.perf_counter()
    walk = walker.walk(steps, gains)
    s = walk.summary()
    out["walk"] = {"status": walk.status, "message": walk.message, "steps": int(s.get("steps_completed", 0) or 0),
                   "success": bool(walk.success), "peak_torque_Nm": s.get("peak_torque_Nm"),
                   "min_grf_vertical_N": s.get("min_grf_vertical_N"), "required_friction": s.get("required_friction"),
                   "mean_torso_angle_deg": s.get("mean_torso_angle_deg")}
    out["frozen_margin_walk"] = float(hurwitz_of_walk(walk, gains, gait=walker.gait,
                                                      model=walker.controller.model).margin) if walk.t.size else None
    times["walk"] = time.perf_counter() - t0
    notify(progress, f"{steps}-step walk: {walk.status}")

    t0 = time.perf_counter()
    try:
        step_map = step_map or StepMap(walker)
        out["floquet"] = step_map.linearise(gains).summary()
    except OrbitError as exc:
        out["floquet"] = {"error": str(exc)}
    times["floquet"] = time.perf_counter() - t0
    notify(progress, "Floquet multipliers: " + (f"spectral radius {out['floquet']['spectral_radius']:.4f}"
                                                if "error" not in out["floquet"] else out["floquet"]["error"]))

    out["largest_push_Nm"] = {"pinned": None, "point_foot": None}
    push = PushParams.paper()
    out["push"] = {"duration": push.duration, "step": push.step, "start": push.start, "F0": gains.F0}
    if pushes and walk.success:
        t0 = time.perf_counter()
        pinned = Walker(walker.plant_params, walker.gait_params, walker.model_params,
                        SimOptions(pinned=True), controller=walker.controller_options)
        for label, w in (("pinned", pinned), ("point_foot", walker)):
            limit = limit_cycle_torso_deg(w, gains)
            if math.isfinite(limit):
                out["largest_push_Nm"][label] = float(largest_recovered_push(w, gains, limit, push)[0])
            notify(progress, f"largest recovered push, {label.replace('_', ' ')}: {out['largest_push_Nm'][label]}")
        times["pushes"] = time.perf_counter() - t0
    out["times_s"] = {k: round(v, 3) for k, v in times.items()}
    return out


def report_lines(report: dict) -> list[str]:
    """``gain_set_report``'s figures as text, one line each.

    Parameters
    ----------
    report : dict
        ``gain_set_report``'s result.

    Returns
    -------
    list of str
        One line per figure.
    """
    fr, fw = report["frozen_margin_reference"], report["frozen_margin_walk"]
    lines = [f"frozen-time margin along the reference: {fr:+.4g} 1/s "
             f"({'every frozen A(t) Hurwitz' if fr > 0 else 'some frozen A(t) not Hurwitz'})",
             "frozen-time margin along the walk: " + ("n/a (no samples)" if fw is None else f"{fw:+.4g} 1/s")]
    f = report["floquet"]
    if "error" in f:
        lines += [f"Floquet multipliers: none ({f['error']})", "gait sensitivity norm: n/a"]
    else:
        lines.append(f"Floquet multipliers: spectral radius {f['spectral_radius']:.4f} "
                     f"({'stable' if f['stable'] else 'NOT stable'} cycle, step {f['step_time']:.4f} s, "
                     f"{f['step_length']:.4f} m); |mu| = " + ", ".join(f"{v:.4f}" for v in f["multipliers_abs"][:6]))
        d = f["disturbance"]
        # the summary is strict JSON: an infinite GSN (an unstable cycle) is None there
        gsn = "inf (the cycle is not stable)" if f["gsn"] is None or not math.isfinite(f["gsn"]) \
            else f"{f['gsn']:.4g} per N m"
        lines.append(f"gait sensitivity norm: {gsn} (torso couple {d['start']:g}-"
                     f"{d['start'] + d['duration']:g} s into a step; step time, step length, torso angle at touchdown)")
    w = report["walk"]
    extra = ""
    if w["peak_torque_Nm"]:
        extra = (f"; peak |tau| {max(w['peak_torque_Nm']):.0f} N m, min F_y {w['min_grf_vertical_N']:.0f} N, "
                 f"friction needed {w['required_friction']:.3f}")
    lines.append(f"walk: {w['status']} ({w['message']}){extra}")
    p, lp = report["push"], report["largest_push_Nm"]

    def fmt(v):
        return "not searched" if v is None else f"{v:.0f} N m"

    lines.append(f"largest recovered push ({p['duration']:g} s couple from {p['start']:g} s into step {p['step']}, "
                 f"F0 = {p['F0']:g} N m): pinned {fmt(lp['pinned'])}, point foot {fmt(lp['point_foot'])}")
    return lines
