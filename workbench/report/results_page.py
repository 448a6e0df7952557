"""results/README.md: the page ``workbench reproduce`` writes, rendered from its summary through a template.

The template (``templates/results_readme.md``) holds words and placeholders only, so every number on the page is a
value of summary.json; the numbers its explanations quote are measured by :func:`paper_context`.
"""

from __future__ import annotations

import string
from importlib import resources

import numpy as np

from workbench.model.control import SurfaceGains
from workbench.walk.results import WalkResult
from workbench.walk.walker import Walker

__all__ = ["render_readme", "paper_context"]

#: The figures' captions in the generated README (words only: every number comes from the summary).
_FIGURE_CAPTIONS = {
    "fig2_hurwitz.png": ("Fig 2", "h1 and h11 against the torso angle, along the walk and the reference"),
    "fig3_stick_figure.png": ("Fig 3", "four steps, stance leg dotted"),
    "fig4_phase_plots.png": ("Fig 4", "phase plots of q1..q4 over the walk"),
    "fig5_torso.png": ("Fig 5", "torso angle history and phase plot"),
    "fig6_torques.png": ("Fig 6", "the four torques over the first steps"),
    "fig7_grf.png": ("Fig 7", "horizontal and vertical GRF over the first steps"),
    "fig8_reaching_sliding.png": ("Fig 8", "reaching and sliding phases, steps 2-3"),
    "fig9_push_torso.png": ("Fig 9", "torso angle over the push walk"),
    "fig10_push_stick_figure.png": ("Fig 10", "the steps around the push"),
    "fig11_push_measured.png": ("Fig 11", "torso angle and vertical GRF around the push: eq 26 with the model's or "
                                "the measured torso acceleration"),
    "fig12_multipliers.png": ("Fig 12", "the Floquet multipliers of each compared gain set, with the unit circle"),
    "fig13_robustness_correlation.png": ("Fig 13", "frozen-time margin, spectral radius and GSN against the "
                                         "largest recovered push, with their rank correlations"),
}

_SET_NAMES = {"paper": "the paper's", "frozen_tuned": "frozen-time tuned", "orbital_radius": "orbital, spectral radius",
              "orbital_gsn": "orbital, GSN"}


class _SummaryFormatter(string.Formatter):
    """``str.format`` for the README template: a value missing from the summary, or None, is "-"; a list is its
    items formatted with the field's spec and joined by ", "."""

    def get_field(self, field_name, args, kwargs):
        try:
            return super().get_field(field_name, args, kwargs)
        except (KeyError, IndexError, TypeError):
            return None, field_name

    def format_field(self, value, format_spec):
        if value is None:
            return "-"
        if isinstance(value, (list, tuple)):
            return ", ".join(self.format_field(v, format_spec) for v in value)
        if isinstance(value, bool):
            return "yes" if value else "no"
        if isinstance(value, str):
            return value
        return _no_negative_zero(super().format_field(value, format_spec))


def _dash(v) -> str:
    return "-" if v is None else str(v)


def _no_negative_zero(text: str) -> str:
    """"-0" or "-0.00" (a negative value that rounds to zero, as a lift-off's F_y) without its sign."""
    return text[1:] if text.startswith("-") and not text.strip("-0.") else text


def _num(v, spec: str) -> str:
    return "-" if v is None else _no_negative_zero(format(v, spec))


def _push_row(record: dict, step: int) -> dict:
    return next((r for r in record.get("steps") or [] if r.get("step") == step), {})


def _recovered_cell(record: dict) -> str:
    if not record:
        return "-"
    if not record.get("applied", True):
        return "not applied: " + (record.get("push_never_acted") or
                                  f"the walk ended in step {record.get('steps_completed', 0) + 1}, before the push")
    return (f"{record.get('status')}, recovered: {'yes' if record.get('recovered') else 'no'} (steps to recover: "
            f"{_dash(record.get('steps_to_recover'))})")


def _next_touchdown(record: dict, push_step) -> str:
    """What the push step's touchdown and the step after it did, in words, from the step-by-step rows."""
    row, after = _push_row(record, push_step), _push_row(record, (push_step or 0) + 1)
    if not row:
        return "-"
    if not row.get("touchdown"):
        return f"none: the walk ended in the push step ({row.get('ended')})"
    text = (f"at {_num(row.get('step_time_s'), '.4f')} s into the push step, vertical impulse "
            f"{_num(row.get('impulse_vertical_Ns'), '.2f')} N s")
    if after:
        text += (f"; in the step after it F_y falls to {_num(after.get('min_grf_vertical_N'), '.0f')} N at "
                 f"{_num(after.get('min_grf_t_step_s'), '.4f')} s"
                 + (f", where the walk ends ({after['ended']})" if after.get("ended") else ""))
    return text


def _step_table(title: str, record_steps) -> str:
    """A markdown table of ``reproduce.push_step_table``'s rows."""
    if not record_steps:
        return f"{title}: -"
    lines = [f"**{title}**", "",
             "| step | min F_y (N) | at t_step (s) | peak torques (N m) | touchdown: step time (s) | vertical impulse "
             "(N s) | walk ended |", "|---|---|---|---|---|---|---|"]
    for r in record_steps:
        peak = ", ".join(_num(v, ".0f") for v in r.get("peak_torque_Nm") or [])
        if r.get("peak_torque_push_Nm"):
            peak += " (while pushed: " + ", ".join(_num(v, ".0f") for v in r["peak_torque_push_Nm"]) + ")"
        lines.append(f"| {r.get('step')} | {_num(r.get('min_grf_vertical_N'), '.0f')} | "
                     f"{_num(r.get('min_grf_t_step_s'), '.4f')} | {peak} | {_num(r.get('step_time_s'), '.4f')} | "
                     f"{_num(r.get('impulse_vertical_Ns'), '.2f')} | {_dash(r.get('ended'))} |")
    return "\n".join(lines)


def _push_derived(s: dict) -> dict:
    """The README's cells for the measured-acceleration push and the step-by-step tables."""
    push, measured = s.get("push", {}), s.get("push_measured_acceleration", {})
    step = push.get("step")
    out = {}
    for foot in ("pinned", "point_foot", "point_foot_F0_0"):
        rec = measured.get(foot, {})
        out[f"measured_{foot}_cell"] = _recovered_cell(rec)
        out[f"measured_{foot}_touchdown"] = _next_touchdown(rec, step)
        out[f"measured_{foot}_push_torque"] = ", ".join(
            _num(v, ".0f") for v in _push_row(rec, step).get("peak_torque_push_Nm") or []) or "-"
    big, small = measured.get("point_foot", {}), measured.get("point_foot_F0_0", {})
    out["measured_F0_note"] = (
        f"With the measured torso acceleration the large k that F0 = {_num(big.get('F0_Nm'), '.0f')} N m asks for, "
        f"not the push, is what lifts the point foot: it makes the reaching phase after the next touchdown pull on "
        f"the ground." if small.get("recovered") and big and not big.get("recovered") else "")
    largest = s.get("largest_recovered_push_by_variant_Nm") or {}
    names = {"model_pinned": "model, pinned", "model_point_foot": "model, point foot",
             "measured_pinned": "measured, pinned", "measured_point_foot": "measured, point foot",
             "measured_point_foot_F0_0": "measured, point foot, F0 = 0"}
    out["largest_by_variant"] = "; ".join(f"{names.get(k, k)} {_num(v, '.0f')}" for k, v in largest.items()) or "-"
    tables = [("eq 25's (model) torso acceleration, foot pinned", push.get("steps")),
              ("eq 25's (model) torso acceleration, point foot", push.get("steps_point_foot")),
              ("measured torso acceleration, foot pinned", measured.get("pinned", {}).get("steps")),
              ("measured torso acceleration, point foot", measured.get("point_foot", {}).get("steps")),
              ("measured torso acceleration, point foot, F0 = 0 (k = eta)",
               measured.get("point_foot_F0_0", {}).get("steps"))]
    out["push_step_tables"] = "\n\n".join(_step_table(t, r) for t, r in tables)
    return out


def _comparison_derived(s: dict) -> dict:
    """The comparison table, the tuners' lines and the correlation's reading, from ``summary["comparison"]``."""
    c = s.get("comparison")
    if not c:
        return {"comparison_table": "Not run (`--no-compare`).", "tuning_note": "", "correlation_verdict": ""}
    lines = ["| gain set | frozen-time margin (1/s) | spectral radius | GSN (per N m) | 120-step walk | peak \\|tau\\| "
             "(N m) | min F_y (N) | friction needed | largest push, pinned / point foot (N m) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for name, r in c.get("gain_sets", {}).items():
        f, w, lp = r.get("floquet", {}), r.get("walk", {}), r.get("largest_push_Nm", {})
        peak = max(w["peak_torque_Nm"]) if w.get("peak_torque_Nm") else None
        lines.append(f"| {_SET_NAMES.get(name, name)} | {_num(r.get('frozen_margin_reference'), '+.3f')} | "
                     f"{_num(f.get('spectral_radius'), '.4f')} | {_num(f.get('gsn'), '.3g')} | {w.get('status')} "
                     f"({w.get('steps')} steps) | {_num(peak, '.0f')} | {_num(w.get('min_grf_vertical_N'), '.0f')} | "
                     f"{_num(w.get('required_friction'), '.3f')} | {_num(lp.get('pinned'), '.0f')} / "
                     f"{_num(lp.get('point_foot'), '.0f')} |")
    tuning = []
    for name, t in c.get("tuning", {}).items():
        if name in ("paper", "limits"):
            continue
        extra = f", active: {', '.join(t['active']) or 'none'}" if "active" in t else ""
        status = t.get("status") or ("found" if t.get("success") else "nothing found")
        tuning.append(f"- {_SET_NAMES.get(name, name)}: {t.get('source')}; {status} in {_num(t.get('time_s'), '.0f')} s"
                      f"{extra}")
    rho = c.get("correlation", {}).get("spearman", {})
    words = []
    for m, label, sign in (("frozen_margin", "the frozen-time margin", 1),
                           ("spectral_radius", "the spectral radius", -1), ("gsn", "the GSN", -1)):
        v = rho.get(m)
        if v is None or v != v:
            continue
        good = sign * v
        verdict = ("predicts it" if good > 0.5 else "predicts it weakly" if good > 0.2 else
                   "does not predict it" if good > -0.2 else "ranks it the wrong way")
        words.append(f"{label} {verdict}")
    return {"comparison_table": "\n".join(lines), "tuning_note": "\n".join(tuning),
            "correlation_verdict": ("Read by sign and size (|rho| > 0.5 strong, > 0.2 weak): " + "; ".join(words) + ".")
            if words else ""}


def render_readme(summary: dict) -> str:
    """results/README.md from ``summary`` through ``templates/results_readme.md``.

    Parameters
    ----------
    summary : dict
        What ``reproduce`` writes to summary.json; a missing value renders as "-".

    Returns
    -------
    str
        The page: every number on it is a value of ``summary`` (the template holds words and placeholders only).
    """
    template = resources.files("workbench.report").joinpath("templates", "results_readme.md").read_text()
    s = summary
    push, poincare = s.get("push", {}), s.get("poincare", {})
    paper_torso = s.get("paper", {}).get("mean_torso_angle_deg")
    ours = s.get("mean_torso_angle_deg")
    derived = {
        "torso_diff": abs(ours - paper_torso) if ours is not None and paper_torso is not None else None,
        "push_cell": (f"{'yes' if push.get('recovered') else 'no'} (steps to recover: "
                      f"{_dash(push.get('steps_to_recover'))})"
                      if push.get("applied", True) else
                      "not applied: " + (push.get("push_never_acted") or
                                         f"the push walk ended in step {push.get('steps_completed', 0) + 1}, "
                                         "before it")),
        "length_note": ("Same." if s.get("steps_completed") == s.get("paper", {}).get("steps")
                        and s.get("status") == "completed" else
                        "A shorter run (`--steps`)." if s.get("status") == "completed" else
                        f"The walk ended early: {s.get('message')}"),
        "grf_note": ("Same conclusion: the foot stays down." if (s.get("min_grf_vertical_N") or -1) > 0 else
                     "The stance foot would lift off: see the status."),
        "poincare_verdict": ("below 1, so the cycle is locally exponentially stable, which the frozen-time test "
                             "above could not show." if poincare.get("stable") else
                             "not below 1: the cycle is not shown stable." if poincare else "not computed."),
        **_push_derived(s),
        **_comparison_derived(s),
        "figures": "\n".join([f"- {_FIGURE_CAPTIONS[f][0]}: [{f}]({f}) — {_FIGURE_CAPTIONS[f][1]}"
                              for f in s.get("figures", []) if f in _FIGURE_CAPTIONS]
                             + ([f"- the push walk, animated: [{s['animation']}]({s['animation']}) (the steps around "
                                 f"the push at half speed, the measured torso acceleration, foot pinned; "
                                 f"`workbench animate` draws any saved walk)"]
                                if s.get("animation") else [])),
    }
    return _SummaryFormatter().format(template, s=s, paper=s.get("paper", {}), d=derived)


def paper_context(walker: Walker, gains: SurfaceGains, nominal: WalkResult, reference) -> dict:
    """The numbers the README's explanations quote, measured here so none is typed into prose.

    Parameters
    ----------
    walker : Walker
        The nominal walk's walker (plant, gait).
    gains : SurfaceGains
        The nominal gains.
    nominal : WalkResult
        The nominal walk.
    reference : HurwitzResult
        The frozen-time analysis along the reference.

    Returns
    -------
    dict
        ``weight_N``, the gait's ``step_time_s``, ``step_length_m`` and ``reference_speed_m_s``, ``grf_settle_s``
        (median time after a touchdown until F_y is back below the weight), ``eq34_underbudget_max``/``_min`` (how
        many times more a torso couple reaches ds/dt through eqs 25-26 than eq 34's k budgets, along the gait), and
        the ranges along the step of the largest eigenvalue real part of A(t) and of sqrt(g / r_com), the whole robot
        as an inverted pendulum on its point foot.
    """
    b, gait = walker.plant, walker.gait
    p = walker.plant_params
    weight = p.total_mass * p.gravity
    n = 401
    ts = np.linspace(0.0, gait.step_time, n)
    q = np.array(gait.reference.map(n)(ts)[0])
    alpha0 = np.abs(np.asarray(gains.alpha0))
    ratio = []
    for i in range(n):
        D = np.array(b.mass_matrix(q[:, i]))
        Daa, Da0, D00 = D[:4, :4], D[:4, 4], D[4, 4]
        w = np.linalg.solve(Daa, Da0)
        ratio.append(np.abs(np.asarray(gains.alpha0) - w) / (D00 - Da0 @ w) / (alpha0 / D00))
    ratio = np.array(ratio)
    com = np.array(b.kinematics.map(n)(q=q)["com"])
    pendulum = np.sqrt(p.gravity / np.linalg.norm(com, axis=0))
    settle = []
    for k in range(2, nominal.steps_completed + 1):
        sl = nominal.step_slice(k)
        above = nominal.grf[sl, 1] > weight
        if above[0]:
            first_below = int(np.argmin(above)) if not above.all() else len(above) - 1
            settle.append(float(nominal.t_step[sl][first_below]))
    largest = -np.asarray(reference.sigma)
    return {"weight_N": weight, "step_time_s": gait.step_time, "step_length_m": walker.gait_params.step_length,
            "reference_speed_m_s": walker.gait_params.step_length / gait.step_time,
            "grf_settle_s": float(np.median(settle)) if settle else None,
            "eq34_underbudget_max": float(ratio.max()), "eq34_underbudget_min": float(ratio.min()),
            "largest_eigenvalue_range_per_s": [float(largest.min()), float(largest.max())],
            "pendulum_rate_range_per_s": [float(pendulum.min()), float(pendulum.max())]}
