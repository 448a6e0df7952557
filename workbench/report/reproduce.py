"""``workbench reproduce``: the paper's walks and figures, and a table of its numbers next to ours.

Runs the nominal 120-step walk (exact model, F0 = 0) and the 50-step push walk (700 N m for 0.02 s in step 4, the
controller told F0 = 1500 N m), finds the largest push the controller recovers from by bisection, and writes Figs 2-10
as PNG, ``summary.json`` and ``README.md`` (paper vs this model) into the output folder. The push walk is repeated
with ``robust_gain="coupled"`` and with ``torso_acceleration="measured"`` (eq 26 with the plant's own torso
acceleration, pinned and as a point foot, step by step: ``push_step_table``; Fig 11).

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

from workbench.analysis.push import (
    STEPS_AFTER_PUSH,
    largest_recovered_push,
    per_step_torso_mean,
    push_applied,
    push_step_table,
    recovery,
)
from workbench.core.errors import ParameterError
from workbench.core.fileio import atomic_write_text, check_writable_dir, json_safe, staged_folder
from workbench.core.layout import Q0
from workbench.core.progress import notify
from workbench.core.validate import MAX_STEPS, is_integer
from workbench.model.control import ControllerOptions, SurfaceGains
from workbench.report.results_page import paper_context, render_readme
from workbench.walk.walker import PushParams, SimOptions, Walker, WalkResult

__all__ = ["reproduce", "recovery", "push_applied", "check_arguments", "largest_recovered_push",
           "per_step_torso_mean", "push_step_table", "render_readme", "paper_context", "write_push_animation", "PAPER",
           "OUTPUT_FILES", "PUSH_ANIMATION", "PUSH_ANIMATION_OPTIONS"]

#: Numbers stated in the paper's text (section 6).
PAPER = {
    "steps": 120, "mean_torso_angle_deg": 5.2, "peak_grf_vertical_N": 1000.0, "peak_grf_horizontal_N": 250.0,
    "required_friction": 0.25, "push_Nm": 700.0, "push_duration_s": 0.02, "push_step": 4, "push_walk_steps": 50,
}

PUSH_F0 = 1500.0

_FIGURE_ORDER = ["fig2_hurwitz.png", "fig3_stick_figure.png", "fig4_phase_plots.png", "fig5_torso.png",
                 "fig6_torques.png", "fig7_grf.png", "fig8_reaching_sliding.png", "fig9_push_torso.png",
                 "fig10_push_stick_figure.png", "fig11_push_measured.png", "fig12_multipliers.png",
                 "fig13_robustness_correlation.png"]
#: The animation of the push walk (``write_push_animation``), for the repository's README: short and small.
PUSH_ANIMATION = "push_walk.gif"
#: Every file a run may write: a figure this run could not draw is removed, never left over from an older run.
OUTPUT_FILES = (*_FIGURE_ORDER, PUSH_ANIMATION, "summary.json", "README.md")
#: How the push walk is animated: 20 frames a second at half speed, 720 x 400 pixels (about 0.2 MB for 1 s of walk).
PUSH_ANIMATION_OPTIONS = {"fps": 20.0, "speed": 0.5, "dpi": 100.0, "figsize": (7.2, 4.0)}


def _recovery_fields(result: WalkResult, push: PushParams, limit_deg: float) -> dict:
    """``applied``, why not (``push_never_acted``, None when it acted), ``recovered`` and ``steps_to_recover``: both
    None for a push that never acted (nothing to recover from), never "recovered"."""
    applied, why = result.push_outcome(push)
    ok, n_rec = recovery(result, push, limit_deg) if applied else (None, None)
    return {"applied": bool(applied), "push_never_acted": why or None, "recovered": ok, "steps_to_recover": n_rec}


def _push_record(result: WalkResult, push: PushParams, limit_deg: float) -> dict:
    """The summary's record of one push walk (status, recovery, GRF and torques, the step-by-step table)."""
    return {"status": result.status, "message": result.message, **_recovery_fields(result, push, limit_deg),
            "steps_completed": result.steps_completed,
            "min_grf_vertical_N": float(result.grf[:, 1].min()) if result.t.size else None,
            "peak_torque_Nm": [float(v) for v in np.abs(result.tau).max(axis=0)] if result.t.size else None,
            "steps": push_step_table(result, push)}


def _measured_push_figure(walks: dict, push: PushParams, limit_deg: float):
    """Fig 11: torso angle and vertical GRF around the push, model vs measured torso acceleration."""
    from workbench.plots import new_figure

    fig, (ax_q, ax_f) = new_figure(2, 1, figsize=(11, 6.5), sharex=True)
    for i, (label, r) in enumerate(walks.items()):
        sl = (r.step >= push.step - 1) & (r.step <= push.step + STEPS_AFTER_PUSH)
        style = {"lw": 0.9 if i != 2 else 1.4, "ls": ":" if i == 2 else "-"}  # the point foot dotted, on top
        ax_q.plot(r.t[sl], np.degrees(r.q[sl, Q0]), label=f"{label}: {r.status}", **style)
        ax_f.plot(r.t[sl], r.grf[sl, 1], label=label, **style)
    first = next(iter(walks.values()))
    on = np.flatnonzero(first.couple != 0)
    for ax in (ax_q, ax_f):
        if on.size:
            ax.axvspan(first.t[on[0]], first.t[on[-1]], color="crimson", alpha=0.3)
        ax.grid(alpha=0.3)
    ax_q.axhline(limit_deg, color="k", ls="--", lw=0.8, label="undisturbed mean")
    ax_f.axhline(0.0, color="k", lw=0.8)
    ax_q.set_ylabel("q0 (deg)")
    ax_f.set_ylabel("vertical GRF F_y (N)")
    ax_f.set_xlabel("t (s)")
    ax_q.set_title(f"Push of {push.torque:.0f} N m in step {push.step} (shaded): eq 26 with the model's (eq 25) or "
                   f"the measured torso acceleration")
    ax_q.legend(fontsize=8)
    ax_f.legend(fontsize=8)
    fig.tight_layout()
    return fig


def write_push_animation(pushed: WalkResult, plant, push: PushParams, path: str | Path, progress=None,
                         variant: str = "model torso acceleration") -> Path:
    """The push walk as a GIF: the step before the push to two after it (or the walk's end), half speed.

    What ``reproduce`` writes as ``PUSH_ANIMATION`` (``plots.animate.animate_walk`` with
    ``PUSH_ANIMATION_OPTIONS``).

    Parameters
    ----------
    pushed : WalkResult
        The push walk (``reproduce``'s with the measured torso acceleration, the foot pinned: the walk that
        recovers).
    plant : Biped
        Its robot, for the kinematics.
    push : PushParams
        The push (its step picks the steps drawn; its couple and length are in the title).
    path : str or pathlib.Path
        The GIF.
    progress : callable, optional
        A ``workbench.core.progress`` callback.
    variant : str
        How the law was run, for the title.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    from workbench.plots.animate import animate_walk

    last = int(pushed.step.max())
    first = min(max(1, push.step - 1), last)
    steps = (first, min(last, push.step + 2))
    title = (f"the paper's push, {push.torque:.0f} N m for {push.duration * 1000:.0f} ms in step {push.step} "
             f"({pushed.status})\nF0 = {PUSH_F0:.0f} N m, {variant}, foot pinned")
    return animate_walk(pushed, path, plant, steps=steps, title=title, progress=progress, **PUSH_ANIMATION_OPTIONS)


def check_arguments(steps, push_steps, push: PushParams | None = None,
                    names: tuple[str, str] = ("`steps`", "`push_steps`")) -> None:
    """Refuse, before any walking, combinations that cannot produce the summary.

    Parameters
    ----------
    steps : int
        Steps of the nominal walk (>= 1).
    push_steps : int
        Steps of the push walk: it must go on past the push step so its recovery can be judged.
    push : PushParams, optional
        The push (default: the paper's).
    names : tuple of str
        How the caller names the two arguments in its messages (the CLI's flags).

    Raises
    ------
    ParameterError
        Naming the argument, its value and the limit.
    """
    push = push or PushParams.paper()
    low = push.step + 1
    if not (is_integer(steps) and 1 <= steps <= MAX_STEPS):
        raise ParameterError(f"{names[0]}={steps!r} must be an integer in [1, {MAX_STEPS}] (MAX_STEPS)")
    if not (is_integer(push_steps) and low <= push_steps <= MAX_STEPS):
        raise ParameterError(f"{names[1]}={push_steps!r} must be an integer in [{low}, {MAX_STEPS}]: the push is due "
                             f"in step {push.step} and its recovery is judged on the steps after it (MAX_STEPS)")


def reproduce(out: str | Path = "results", steps: int = 120, push_steps: int = 50, bisect: bool = True,
              gains: SurfaceGains | None = None, progress=print, compare: bool = True,
              correlation_samples: int = 40) -> dict:
    """Run the paper's walks, write Figs 2-10, ``summary.json`` and ``README.md`` into ``out``; return the summary.

    The arguments and the destination are checked before any walking (``ParameterError``, ``OutputError``). The
    files are written into a staging folder and published into ``out`` as one set (``fileio.staged_folder``, with
    ``MANIFEST.json``): a run killed at any moment leaves ``out`` with the previous complete set or the new one.

    Parameters
    ----------
    out : str or Path
        Output folder (created if missing; the run's files are published into it as one set).
    steps : int
        Steps of the nominal walk (the paper: 120).
    push_steps : int
        Steps of the push walk (the paper: 50); must go on past the push step.
    bisect : bool
        Also search the largest recovered push (about 20 walks).
    gains : SurfaceGains, optional
        The gains of the nominal walk (default: the paper's); the push walks use them with F0 = 1500 N m.
    progress : callable, optional
        A ``workbench.core.progress`` callback (default ``print``).
    compare : bool
        Also tune the frozen-time and the orbital criteria and compare the gain sets (``workbench.analysis.compare``:
        about 6 minutes), with Figs 12-13.
    correlation_samples : int
        Random gain sets of the robustness-correlation study (besides the four compared).

    Returns
    -------
    dict
        The summary written to ``summary.json``.
    """
    from workbench import plots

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
    say(f"nominal walk: {steps} steps, {'the paper' if gains == SurfaceGains.paper() else 'the given'} gains, "
        f"exact model")
    nominal = walker.walk(steps, gains, progress=_progress(say, started))
    say(f"  {nominal.message}")
    summary = nominal.summary()
    limit_deg = float(per_step_torso_mean(nominal)[-1]) if nominal.steps_completed else math.nan

    pinned = Walker(options=SimOptions(pinned=True))
    say(f"push walk: {push_steps} steps, {push.torque:.0f} N m for {push.duration * 1000:.0f} ms in step {push.step}, "
        f"F0 = {PUSH_F0:.0f} N m, stance foot pinned")
    pushed = pinned.walk(push_steps, push_gains, push, progress=_progress(say, started))
    say(f"  {pushed.message}")
    strict = walker.walk(push_steps, push_gains, push)
    neg = np.flatnonzero(pushed.grf[:, 1] < 0)
    summary["push"] = {
        "torque_Nm": push.torque, "duration_s": push.duration, "step": push.step, "start_s": push.start,
        "F0_Nm": PUSH_F0, "status": pushed.status, "message": pushed.message,
        **_recovery_fields(pushed, push, limit_deg), "foot": "pinned", "steps_completed": pushed.steps_completed,
        "status_point_foot": strict.status, "message_point_foot": strict.message,
        "negative_grf_time_s": float(np.ptp(pushed.t[neg])) if neg.size else 0.0,
        "min_grf_vertical_N": float(pushed.grf[:, 1].min()),
        "peak_torque_Nm": [float(v) for v in np.abs(pushed.tau).max(axis=0)],
        "mean_torso_angle_deg": pushed.summary()["mean_torso_angle_deg"] if pushed.t.size else None,
    }
    say("push walk again with robust_gain='coupled' (k sized for how the couple really reaches ds/dt)")
    coupled = Walker(controller=ControllerOptions(robust_gain="coupled")).walk(push_steps, push_gains, push,
                                                                               progress=_progress(say, started))
    summary["push_coupled_gain"] = {
        "status": coupled.status, "message": coupled.message, **_recovery_fields(coupled, push, limit_deg),
        "torso_angle_range_deg": coupled.summary().get("torso_angle_range_deg"),
        "peak_torque_Nm": [float(v) for v in np.abs(coupled.tau).max(axis=0)],
        "min_grf_vertical_N": float(coupled.grf[:, 1].min()) if coupled.t.size else None,
    }
    say(f"  {coupled.message}")
    summary["push"]["steps"] = push_step_table(pushed, push)
    summary["push"]["steps_point_foot"] = push_step_table(strict, push)
    say("push walk again with torso_acceleration='measured' (eq 26 reads the plant's torso acceleration)")
    measured_ddq0 = ControllerOptions(torso_acceleration="measured")
    measured_walkers = {"pinned": Walker(options=SimOptions(pinned=True), controller=measured_ddq0),
                        "point_foot": Walker(controller=measured_ddq0)}
    # the last run: the point foot with k = eta (F0 = 0), since with the measured ddq0 the large k of F0 = 1500 is
    # what makes the reaching phase after the next touchdown pull on the ground
    runs = {"pinned": ("pinned", push_gains), "point_foot": ("point_foot", push_gains),
            "point_foot_F0_0": ("point_foot", replace(push_gains, F0=0.0))}
    measured, measured_walks = {}, {}
    fig11 = {"model, pinned": pushed}
    for label, (foot, g) in runs.items():
        r = measured_walkers[foot].walk(push_steps, g, push, progress=_progress(say, started))
        measured[label] = {**_push_record(r, push, limit_deg), "F0_Nm": g.F0}
        measured_walks[label] = r
        fig11[f"measured, {foot.replace('_', ' ')}, F0 = {g.F0:.0f} N m"] = r
        say(f"  {label}: {r.message}")
    summary["push_measured_acceleration"] = measured
    figures["fig11_push_measured.png"] = _measured_push_figure(fig11, push, limit_deg)
    if bisect:
        say("largest recovered push (bisection, foot pinned):")
        summary["largest_recovered_push_Nm"], walks = largest_recovered_push(pinned, push_gains, limit_deg, push,
                                                                             progress=progress)
        summary["largest_recovered_push_walks"] = walks
        largest = {}
        for label, w, g in (("model_point_foot", walker, push_gains),
                            ("measured_pinned", measured_walkers["pinned"], push_gains),
                            ("measured_point_foot", measured_walkers["point_foot"], push_gains),
                            ("measured_point_foot_F0_0", measured_walkers["point_foot"], runs["point_foot_F0_0"][1])):
            say(f"largest recovered push (bisection, {label.replace('_', ' ')}):")
            largest[label] = largest_recovered_push(w, g, limit_deg, push, progress=progress)[0]
        summary["largest_recovered_push_by_variant_Nm"] = {"model_pinned": summary["largest_recovered_push_Nm"],
                                                           **largest}
    summary["limit_cycle_torso_angle_deg"] = limit_deg
    if nominal.success:
        from workbench.stability.poincare import floquet

        say("step-to-step map at the limit cycle (Floquet multipliers)")
        summary["poincare"] = floquet(gains, walker, settle_steps=steps).summary()
        say(f"  spectral radius {summary['poincare']['spectral_radius']:.4f}")
    if compare:
        from workbench.analysis import compare as cmp
        from workbench.plots.compare import plot_multipliers, plot_robustness_correlation

        say("which gains walk, and how robustly: the tuned gain sets side by side")
        sets, tuning = cmp.tuned_gain_sets(progress=progress)
        reports = cmp.compare_gain_sets(sets, steps=steps, progress=progress)
        say(f"which measure predicts the largest recovered push: {correlation_samples} random gain sets")
        study = cmp.robustness_correlation(correlation_samples, extra=sets, progress=progress)
        summary["comparison"] = {"tuning": tuning, "gain_sets": reports, "correlation": study}
        figures["fig12_multipliers.png"] = plot_multipliers(reports)
        figures["fig13_robustness_correlation.png"] = plot_robustness_correlation(study)
    stab, figures["fig2_hurwitz.png"], ref = _stability_summary(nominal, gains, say)
    summary.update(stab)
    summary["context"] = paper_context(walker, gains, nominal, ref)
    summary["paper"] = dict(PAPER)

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
    summary["animation"] = PUSH_ANIMATION
    with staged_folder(out, owned=OUTPUT_FILES) as stage:
        for name in summary["figures"]:
            plots.save_figure(figures.pop(name), stage / name)
        # the README's animation: the paper's push recovered (with eq 25's model acceleration the pinned walk falls
        # in step 5; with the measured one it walks on, back on the cycle)
        write_push_animation(measured_walks["pinned"], measured_walkers["pinned"].plant, push,
                             stage / PUSH_ANIMATION, variant="measured torso acceleration")
        summary["wall_time_s"] = round(time.perf_counter() - started, 1)
        atomic_write_text(stage / "summary.json", json.dumps(json_safe(summary), indent=2, default=float,
                                                             allow_nan=False) + "\n")
        atomic_write_text(stage / "README.md", render_readme(summary))
    say(f"wrote {out}/ in {summary['wall_time_s']} s")
    return summary


def _stability_summary(nominal: WalkResult, gains: SurfaceGains, say) -> tuple[dict, object, object]:
    """The frozen-time Hurwitz margins along the reference and along the walk, Fig 2 (not yet written) and the
    reference's analysis."""
    from workbench import plots
    from workbench.stability import frozen as stability

    say("stability along the reference and the walk (Fig 2)")
    ref = stability.hurwitz_along_reference(gains, samples=2000)
    walk = stability.hurwitz_of_walk(nominal, gains)
    fig = plots.plot_hurwitz_fig2(reference=ref, walk=walk)
    say(f"  min margin: reference {ref.margin:+.4g} 1/s, walk {walk.margin:+.4g} 1/s")
    return {"hurwitz_margin_reference": float(ref.margin), "hurwitz_margin_walk": float(walk.margin),
            "hurwitz_all_positive_reference": bool(np.all(ref.hurwitz)),
            "hurwitz_all_positive_walk": bool(np.all(walk.hurwitz))}, fig, ref


def _progress(say, started):
    def report(p):
        if p.done is None:
            say(f"  {p}")
        elif p.done % 10 == 0 or p.done == p.total:
            say(f"  step {p.done:4d}/{p.total}  ({time.perf_counter() - started:6.1f} s)")
    return report
