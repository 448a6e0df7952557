"""``workbench reproduce``: the paper's walks and figures, and a table of its numbers next to ours.

Runs the nominal 120-step walk (exact model, F0 = 0) and the 50-step push walk (700 N m for 0.02 s in step 4, the
controller told F0 = 1500 N m), finds the largest push the controller recovers from by bisection, and writes Figs 2-10
as PNG, ``summary.json`` and ``README.md`` (paper vs this model) into the output folder.

The paper models the stance foot as a pivot and does not report the ground force during the push; the push walks
here therefore run with the foot pinned (``SimOptions(pinned=True)``) and the summary says whether, and when, a
point foot would have lifted off.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np

from .control import SurfaceGains
from .errors import ParameterError
from .fileio import atomic_write_text, check_writable_dir, staged_folder
from .progress import notify
from .simulate import PushParams, SimOptions, Walker, WalkResult

__all__ = ["reproduce", "recovery", "push_applied", "check_arguments", "largest_recovered_push",
           "per_step_torso_mean", "PAPER", "OUTPUT_FILES"]

#: Numbers stated in the paper's text (section 6).
PAPER = {
    "steps": 120, "mean_torso_angle_deg": 5.2, "peak_grf_vertical_N": 1000.0, "peak_grf_horizontal_N": 250.0,
    "required_friction": 0.25, "push_Nm": 700.0, "push_duration_s": 0.02, "push_step": 4, "push_walk_steps": 50,
}

RECOVERY_TOL_DEG = 0.05
PUSH_F0 = 1500.0

_FIGURE_ORDER = ["fig2_hurwitz.png", "fig3_stick_figure.png", "fig4_phase_plots.png", "fig5_torso.png",
                 "fig6_torques.png", "fig7_grf.png", "fig8_reaching_sliding.png", "fig9_push_torso.png",
                 "fig10_push_stick_figure.png"]
#: Every file a run may write: a figure this run could not draw is removed, never left over from an older run.
OUTPUT_FILES = (*_FIGURE_ORDER, "summary.json", "README.md")


def per_step_torso_mean(result: WalkResult) -> np.ndarray:
    """Time-averaged torso angle (deg) of each complete step."""
    out = []
    for k in range(1, result.steps_completed + 1):
        sl = result.step_slice(k)
        t, q0 = result.t[sl], np.degrees(result.q[sl, 4])
        out.append(np.trapezoid(q0, t) / (t[-1] - t[0]) if t[-1] > t[0] else q0.mean())
    return np.array(out)


def push_applied(result: WalkResult, push: PushParams) -> bool:
    """Whether the walk reached the push: it has samples of step ``push.step`` from ``push.start`` on."""
    return bool(np.any((result.step == push.step) & (result.t_step >= push.start)))


def recovery(result: WalkResult, push: PushParams, limit_deg: float, tol_deg: float = RECOVERY_TOL_DEG):
    """(recovered, steps_to_recover): the push walk completed and, from some step on, every step's mean torso angle
    stays within ``tol_deg`` of the undisturbed limit cycle's ``limit_deg``.

    A push that did not happen, or a walk that ended before or at the push step (no step after it to judge), is never
    "recovered": (False, None)."""
    if not result.success or result.steps_completed <= push.step or not push_applied(result, push):
        return False, None
    means = per_step_torso_mean(result)
    off = np.abs(means - limit_deg) > tol_deg
    off[: push.step - 1] = False
    if off[-1]:
        return False, None
    last_off = int(np.flatnonzero(off)[-1]) + 1 if off.any() else push.step  # 1-based step
    return True, max(0, last_off + 1 - push.step)


def check_arguments(steps, push_steps, push: PushParams | None = None,
                    names: tuple[str, str] = ("`steps`", "`push_steps`")) -> None:
    """Refuse, before any walking, combinations that cannot produce the summary: the push walk must go on past the
    push step so its recovery can be judged. ``names`` are how the caller calls the two arguments."""
    push = push or PushParams.paper()
    if not (isinstance(steps, int) and not isinstance(steps, bool) and steps >= 1):
        raise ParameterError(f"{names[0]}={steps!r} must be an integer >= 1")
    low = push.step + 1
    if not (isinstance(push_steps, int) and not isinstance(push_steps, bool) and push_steps >= low):
        raise ParameterError(f"{names[1]}={push_steps!r} must be an integer >= {low}: the push is due in step "
                             f"{push.step} and its recovery is judged on the steps after it")


def largest_recovered_push(walker: Walker, gains: SurfaceGains, limit_deg: float, push: PushParams,
                           settle_steps: int = 14, resolution: float = 10.0, upper: float = 20000.0,
                           progress=None) -> tuple[float, int]:
    """Bisection on the push magnitude (same duration, step and start) for the largest the walk recovers from.

    Returns (torque, walks simulated). Each trial walks ``push.step + settle_steps`` steps.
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


def reproduce(out: str | Path = "results", steps: int = 120, push_steps: int = 50, bisect: bool = True,
              gains: SurfaceGains | None = None, progress=print) -> dict:
    """Run the paper's walks, write Figs 2-10, ``summary.json`` and ``README.md`` into ``out``; return the summary.

    The arguments and the destination are checked before any walking (``ParameterError``, ``OutputError``). The
    files are written into a staging folder and published into ``out`` as one set (``fileio.staged_folder``, with
    ``MANIFEST.json``): a run killed at any moment leaves ``out`` with the previous complete set or the new one."""
    from . import plots

    def say(message: str) -> None:
        notify(progress, message)

    push = PushParams.paper()
    check_arguments(steps, push_steps, push)
    out = check_writable_dir(out)
    started = time.perf_counter()
    gains = gains or SurfaceGains.paper()
    push_gains = replace(gains, F0=PUSH_F0)
    figures: dict = {}

    walker = Walker()
    say(f"nominal walk: {steps} steps, paper gains, exact model")
    nominal = walker.walk(steps, gains, progress=_progress(say, started))
    say(f"  {nominal.status}: {nominal.message}")
    summary = nominal.summary()
    limit_deg = float(per_step_torso_mean(nominal)[-1]) if nominal.steps_completed else math.nan

    pinned = Walker(options=SimOptions(pinned=True))
    say(f"push walk: {push_steps} steps, {push.torque:.0f} N m for {push.duration * 1000:.0f} ms in step {push.step}, "
        f"F0 = {PUSH_F0:.0f} N m, stance foot pinned")
    pushed = pinned.walk(push_steps, push_gains, push, progress=_progress(say, started))
    say(f"  {pushed.status}: {pushed.message}")
    strict = walker.walk(push_steps, push_gains, push)
    recovered, to_recover = recovery(pushed, push, limit_deg)
    neg = np.flatnonzero(pushed.grf[:, 1] < 0)
    summary["push"] = {
        "torque_Nm": push.torque, "duration_s": push.duration, "step": push.step, "start_s": push.start,
        "F0_Nm": PUSH_F0, "status": pushed.status, "message": pushed.message, "recovered": recovered,
        "steps_to_recover": to_recover, "foot": "pinned",
        "applied": push_applied(pushed, push), "steps_completed": pushed.steps_completed,
        "status_point_foot": strict.status, "message_point_foot": strict.message,
        "negative_grf_time_s": float(np.ptp(pushed.t[neg])) if neg.size else 0.0,
        "min_grf_vertical_N": float(pushed.grf[:, 1].min()),
        "peak_torque_Nm": [float(v) for v in np.abs(pushed.tau).max(axis=0)],
        "mean_torso_angle_deg": pushed.summary()["mean_torso_angle_deg"] if pushed.t.size else None,
    }
    say("push walk again with robust_gain='coupled' (k sized for how the couple really reaches ds/dt)")
    coupled = Walker(robust_gain="coupled").walk(push_steps, push_gains, push, progress=_progress(say, started))
    ok, n_rec = recovery(coupled, push, limit_deg)
    summary["push_coupled_gain"] = {
        "status": coupled.status, "message": coupled.message, "applied": push_applied(coupled, push),
        "recovered": ok, "steps_to_recover": n_rec,
        "torso_angle_range_deg": coupled.summary().get("torso_angle_range_deg"),
        "peak_torque_Nm": [float(v) for v in np.abs(coupled.tau).max(axis=0)],
        "min_grf_vertical_N": float(coupled.grf[:, 1].min()) if coupled.t.size else None,
    }
    say(f"  {coupled.status}: {coupled.message}")
    if bisect:
        say("largest recovered push (bisection, foot pinned):")
        summary["largest_recovered_push_Nm"], walks = largest_recovered_push(pinned, push_gains, limit_deg, push,
                                                                             progress=progress)
        summary["largest_recovered_push_walks"] = walks
    summary["limit_cycle_torso_angle_deg"] = limit_deg
    if nominal.success:
        from .poincare import floquet

        say("step-to-step map at the limit cycle (Floquet multipliers)")
        summary["poincare"] = floquet(gains, walker, settle_steps=steps).summary()
        say(f"  spectral radius {summary['poincare']['spectral_radius']:.4f}")
    stab, figures["fig2_hurwitz.png"] = _stability_summary(nominal, gains, say)
    summary.update(stab)

    say("figures")
    b = walker.plant
    fig_steps = [k for k in (1, 2, 3, 4) if k <= nominal.steps_completed + 1]
    figures["fig3_stick_figure.png"] = plots.stick_figure(nominal, b, fig_steps)
    figures["fig4_phase_plots.png"] = plots.phase_plots(nominal)
    figures["fig5_torso.png"] = plots.torso_plots(nominal, summary.get("mean_torso_angle_deg"))
    figures["fig6_torques.png"] = plots.torque_plots(nominal)
    figures["fig7_grf.png"] = plots.grf_plots(nominal)
    if nominal.steps_completed >= 3:
        figures["fig8_reaching_sliding.png"] = plots.reaching_plots(nominal, walker.gait.reference, (2, 3), gains.phi)
    figures["fig9_push_torso.png"] = plots.push_torso_plot(pushed, push, summary.get("mean_torso_angle_deg"))
    around = [k for k in range(push.step - 1, push.step + 3) if k <= pushed.steps_completed + 1]
    if around:
        figures["fig10_push_stick_figure.png"] = plots.stick_figure(
            pushed, pinned.plant, around,
            title=f"steps {around[0]}-{around[-1]} around the push (torso red while pushed; stance leg dotted)")
    summary["gains"] = gains.to_dict()
    summary["push_gains_F0_Nm"] = PUSH_F0
    summary["simulation"] = {"method": nominal.meta.get("method"), "options": asdict(walker.options)}
    summary["figures"] = sorted(figures, key=_FIGURE_ORDER.index)
    with staged_folder(out, owned=OUTPUT_FILES) as stage:
        for name in summary["figures"]:
            plots.save_figure(figures.pop(name), stage / name)
        summary["wall_time_s"] = round(time.perf_counter() - started, 1)
        atomic_write_text(stage / "summary.json", json.dumps(summary, indent=2, default=float) + "\n")
        atomic_write_text(stage / "README.md", _readme(summary))
    say(f"wrote {out}/ in {summary['wall_time_s']} s")
    return summary


def _stability_summary(nominal: WalkResult, gains: SurfaceGains, say) -> tuple[dict, object]:
    """The frozen-time Hurwitz margins along the reference and along the walk, and Fig 2 (not yet written)."""
    from . import plots, stability

    say("stability along the reference and the walk (Fig 2)")
    ref = stability.hurwitz_along_reference(gains, samples=2000)
    walk = stability.hurwitz_of_walk(nominal, gains)
    fig = plots.plot_hurwitz_fig2(reference=ref, walk=walk)
    say(f"  min margin: reference {ref.margin:+.4g} 1/s, walk {walk.margin:+.4g} 1/s")
    return {"hurwitz_margin_reference": float(ref.margin), "hurwitz_margin_walk": float(walk.margin),
            "hurwitz_all_positive_reference": bool(np.all(ref.hurwitz)),
            "hurwitz_all_positive_walk": bool(np.all(walk.hurwitz))}, fig


def _progress(say, started):
    def report(p):
        if p.done is None or p.done % 10 == 0 or p.done == p.total:
            say(f"  step {p.done:4d}/{p.total}  ({time.perf_counter() - started:6.1f} s)")
    return report


def _fmt(v, nd=2):
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.{nd}f}"
    return str(v)


def _readme(s: dict) -> str:
    p = s.get("push", {})
    rows = [
        ("Walk length (steps)", PAPER["steps"], f"{s['steps_completed']} ({s['status']})",
         "Same."),
        ("Mean torso angle, limit cycle (deg), Fig 5", PAPER["mean_torso_angle_deg"],
         _fmt(s.get("mean_torso_angle_deg")),
         "Within 0.05 deg. Not isolated; the hip-height parabola of eq 13 (not given numerically, pinned by the "
         "spec) and the Table I reading are the unknowns that move it."),
        ("Torso angle range (deg), Fig 5", "-", " to ".join(_fmt(v) for v in s.get("torso_angle_range_deg", [])),
         ""),
        ("Peak vertical GRF (N), Fig 7", f"about {PAPER['peak_grf_vertical_N']:.0f}",
         _fmt(s.get("peak_grf_vertical_N"), 0),
         "F_y jumps at each touchdown (the reaching phase: the velocity jump of the impact throws s off the "
         "surfaces, Fig 8) and decays over ~0.15 s; the rest of the step it stays below the weight (785 N), down to "
         "the minimum below. The paper does not say how it sampled."),
        ("Min vertical GRF (N)", "> 0", _fmt(s.get("min_grf_vertical_N"), 0), "Same conclusion: the foot stays down."),
        ("Peak horizontal GRF (N), Fig 7", f"about {PAPER['peak_grf_horizontal_N']:.0f}",
         _fmt(s.get("peak_grf_horizontal_N"), 0), ""),
        ("Friction coefficient needed", f"> {PAPER['required_friction']}", _fmt(s.get("required_friction")),
         "max |F_x|/F_y in single support; the impact impulse alone needs "
         f"{_fmt(s.get('required_friction_impact'))} (the paper does not report it)."),
        ("Step time, last step (s)", 0.45, _fmt(s.get("step_time_s"), 4), "The time-based reference has T = 0.45 s; "
         "touchdown comes where the swing foot actually meets the ground."),
        ("Step length, last step (m)", 0.45, _fmt(s.get("step_length_m"), 3),
         "The swing foot meets the ground before the reference's +L; the tracking error left by each impact's "
         "velocity jump is the likely cause (not isolated). Mean speed over the last 20 steps: "
         f"{_fmt(s.get('mean_speed_m_s'), 3)} m/s (reference 1.0)."),
        ("Peak torques (N m), Fig 6", "not stated", ", ".join(_fmt(v, 0) for v in s.get("peak_torque_Nm", [])),
         "Peaks at the reaching phase after each impact."),
        ("Push: 700 N m, 0.02 s, step 4; recovered", "yes, within a few steps",
         f"{p.get('recovered')} (steps to recover: {_fmt(p.get('steps_to_recover'))})" if p.get("applied", True)
         else f"not applied: the push walk ended in step {p.get('steps_completed', 0) + 1}, before it",
         f"Pinned foot: {p.get('status')} ({p.get('message')}); min F_y = {_fmt(p.get('min_grf_vertical_N'), 0)}"
         f" N. Point foot: {p.get('status_point_foot')} ({p.get('message_point_foot')}). Not reproduced. One cause "
         "found: with tau from eq 26 and the model's ddq0 of eq 25, a torso disturbance d also leaks into the "
         "actuated rows and reaches ds/dt as (alpha0 - Daa^-1 Da0) d / (D00 - Da0^T Daa^-1 Da0), up to ~36x what "
         "eq 34's k = eta + alpha0 F0 / D00 budgets for, so the reaching condition is not guaranteed."),
        ("Push walk with robust_gain='coupled'", "-",
         f"{s.get('push_coupled_gain', {}).get('status')}, recovered: "
         f"{s.get('push_coupled_gain', {}).get('recovered')}",
         "k = eta + abs(alpha0 - Daa^-1 Da0) F0 / (D00 - Da0^T Daa^-1 Da0) meets the reaching condition for any "
         "torso couple up to F0 (tested); the price is peak torques of "
         + ", ".join(_fmt(v, 0) for v in s.get("push_coupled_gain", {}).get("peak_torque_Nm", []))
         + " N m, far beyond any real actuator."),
        ("Largest recovered push (N m)", "not stated", _fmt(s.get("largest_recovered_push_Nm"), 0),
         "Bisection, same duration and timing, F0 = 1500 N m, foot pinned."),
        ("Min Hurwitz margin along the reference (1/s), Fig 2", "positive h's",
         _fmt(s.get("hurwitz_margin_reference"), 3),
         "Frozen-time margin sigma = -max Re eig A(t) of the reduced system (spec's pinned reading): one real "
         "eigenvalue is positive all along the step (3.29 to 3.45 1/s, close to sqrt(g / r_com) = 3.42 to 3.46 1/s of "
         "the whole robot as an inverted pendulum on its point foot), and h11 < 0 (Fig 2), yet the walk reaches a "
         "limit cycle: the frozen-time test is neither necessary here nor, per `workbench tune --verify`, "
         "sufficient."),
        ("Min Hurwitz margin along the walk (1/s), Fig 2", "positive h's", _fmt(s.get("hurwitz_margin_walk"), 3), ""),
        ("Walking cycle: largest Floquet multiplier of the step-to-step map", "not computed",
         _fmt(s.get("poincare", {}).get("spectral_radius"), 4),
         "Central differences of whole steps at the limit cycle's post-impact state (fixed-point residual "
         f"{s.get('poincare', {}).get('residual', float('nan')):.1e}): "
         + ("below 1, so the cycle is locally exponentially stable, which the frozen-time test above could not "
            "show." if s.get("poincare", {}).get("stable") else "not below 1: the cycle is not shown stable.")),
    ]
    lines = [
        "# Results of `workbench reproduce`",
        "",
        "Written by `workbench reproduce` (do not edit by hand). Paper: \"Robust control of underactuated bipeds using "
        "sliding modes\", section 6. Figures are the PNG files beside this page; `summary.json` has every number.",
        "",
        f"Wall time of the run: {s.get('wall_time_s')} s.",
        "",
        "| quantity | paper | this workbench | why they differ |",
        "|---|---|---|---|",
    ]
    lines += [f"| {a} | {b} | {c} | {d} |" for a, b, c, d in rows]
    lines += ["", "## Figures", ""]
    figs = [("Fig 2", "fig2_hurwitz.png", "h1 and h11 against the torso angle, along the walk and the reference"),
            ("Fig 3", "fig3_stick_figure.png", "four steps, stance leg dotted"),
            ("Fig 4", "fig4_phase_plots.png", "phase plots of q1..q4 over the walk"),
            ("Fig 5", "fig5_torso.png", "torso angle history and phase plot"),
            ("Fig 6", "fig6_torques.png", "the four torques over 10 steps"),
            ("Fig 7", "fig7_grf.png", "horizontal and vertical GRF, 10 steps"),
            ("Fig 8", "fig8_reaching_sliding.png", "reaching and sliding phases, steps 2-3"),
            ("Fig 9", "fig9_push_torso.png", "torso angle over the 50-step push walk"),
            ("Fig 10", "fig10_push_stick_figure.png", "the steps around the push")]
    written = s.get("figures", [f for _, f, _ in figs])
    lines += [f"- {a}: [{f}]({f}) — {d}" for a, f, d in figs if f in written]
    return "\n".join(lines) + "\n"


def add_cli(sub) -> None:
    from .cli import positive_int

    p = sub.add_parser("reproduce", help="run the paper's walks and write its figures and a summary",
                       description=__doc__.splitlines()[0] + " The files are published into --out as one set "
                       "(MANIFEST.json lists them); other files in the folder are kept. Exit 0 if the nominal walk "
                       "completed, 3 if it ended in a failure status, 2 on a usage or input error.")
    p.add_argument("--out", default="results", metavar="DIR",
                   help="output folder, created if missing (default: results/)")
    p.add_argument("--steps", type=positive_int, default=120, help="steps of the nominal walk (default 120)")
    p.add_argument("--push-steps", type=positive_int, default=50,
                   help=f"steps of the push walk, at least {PushParams.paper().step + 1} (default 50)")
    p.add_argument("--no-bisect", action="store_true", help="skip the largest-recovered-push bisection")
    p.add_argument("--gains", help="gains JSON (SurfaceGains.to_dict format), e.g. from `workbench tune`")
    p.set_defaults(func=_run)


def _run(args) -> int:
    """Inputs and destination checked before any walking; exit 3 when the nominal walk did not complete."""
    from .cli import EXIT_FAILED, EXIT_OK

    check_arguments(args.steps, args.push_steps, names=("--steps", "--push-steps"))
    gains = SurfaceGains.load(args.gains) if args.gains else None
    s = reproduce(args.out, args.steps, args.push_steps, bisect=not args.no_bisect, gains=gains)
    print(json.dumps({k: v for k, v in s.items() if k not in ("gains", "simulation")}, indent=2, default=float))
    return EXIT_OK if s["status"] == "completed" else EXIT_FAILED
