"""The verification's figures (``workbench.analysis.verify``, ``workbench.report.robust_study``), drawn from
``Verification.summary()`` dicts.

- :func:`targets_figure`: every gain set against the robust tuning's targets, one panel per target: the cycle's
  spectral radius, the 700 N m pushes recovered within the limits (point foot and pinned), the model-error plants
  walking within the limits and the MFPT within the limits on random ground (log scale, with its interval), each
  with the target's threshold drawn.
"""

from __future__ import annotations

import math

import numpy as np

from workbench.plots.figure import new_figure

__all__ = ["targets_figure", "SET_COLORS"]

#: One colour per gain set of the study (others cycle through matplotlib's defaults).
SET_COLORS = {"paper": "tab:gray", "orbital_radius": "tab:blue", "orbital_gsn": "tab:green", "robust": "tab:red"}


def _colors(names) -> list:
    spare = iter(["tab:purple", "tab:brown", "tab:pink", "tab:olive", "tab:cyan", "tab:orange"])
    return [SET_COLORS.get(n) or next(spare, "k") for n in names]


def _num(v) -> float:
    return np.nan if v is None else float(v)


def targets_figure(verifications: dict, labels: dict | None = None):
    """Each gain set's value of each target, beside the threshold.

    Parameters
    ----------
    verifications : dict
        Gain-set name -> ``Verification.summary()`` (the study's ``gain_sets``), in the order drawn; the names
        pick the colours (``SET_COLORS``).
    labels : dict, optional
        Gain-set name -> the label drawn under its bars (default the name); a space before "tuned" words may be
        broken onto a second line.

    Returns
    -------
    matplotlib.figure.Figure
        Four panels: spectral radius (threshold 0.5), 700 N m pushes recovered within the limits of the walks
        pushed (point foot solid, pinned hatched), the fraction of model-error plants within the limits (completed:
        hatched outline) and the MFPT within the limits (log scale; its 95 % interval; falls-only as a marker; a
        triangle where no walk failed, at the lower bound), with the 100x-the-reference line.
    """
    names = list(verifications)
    s = [verifications[n] for n in names]
    colors = _colors(names)
    labels = labels or {}
    ticks = [str(labels.get(n, n)).replace(", ", ",\n") for n in names]
    x = np.arange(len(names))
    fig, axes = new_figure(2, 2, figsize=(12.0, 8.2))
    (ax_r, ax_p), (ax_m, ax_f) = axes
    first = s[0] if s else {}
    t0 = first.get("targets", {})

    # the spectral radius
    rho = [_num(v["targets"]["spectral_radius"]["value"]) for v in s]
    ax_r.bar(x, rho, 0.6, color=colors)
    thr = t0.get("spectral_radius", {}).get("threshold", 0.5)
    ax_r.axhline(thr, color="k", ls="--", lw=0.9, label=f"target: <= {thr:g}")
    ax_r.legend(loc="upper left", fontsize=8)
    for i, r in enumerate(rho):
        ax_r.text(i, 0 if math.isnan(r) else r, "none" if math.isnan(r) else f"{r:.3f}", ha="center",
                  va="bottom", fontsize=8)
    ax_r.set_ylim(0, max(1.15, np.nanmax(rho + [0]) * 1.15))
    ax_r.set_ylabel("spectral radius of the nominal cycle")
    ax_r.set_title("cycle's spectral radius (lower is better)")

    # the 700 N m pushes
    w = 0.38
    for i, v in enumerate(s):
        p = v["pushes"]
        for key, off, hatch in (("point_foot", -w / 2, None), ("pinned", w / 2, "//")):
            n, of = p["recovered"][key], p["walks"][key]
            frac = np.nan if n is None or not of else n / of
            ax_p.bar(i + off, frac, w, color=colors[i], hatch=hatch, edgecolor="k", linewidth=0.5,
                     alpha=1.0 if hatch is None else 0.55)
            ax_p.text(i + off, 0 if math.isnan(frac) else frac, "n/a" if n is None else f"{n}/{of}", ha="center",
                      va="bottom", fontsize=7)
    if all((v["pushes"]["recovered"][k] or 0) == 0 for v in s for k in ("point_foot", "pinned")):
        ax_p.text(0.5, 0.45, "no set recovers any of these pushes within the limits", transform=ax_p.transAxes,
                  ha="center", fontsize=9, color="0.3")
    ax_p.axhline(1.0, color="k", ls="--", lw=0.9, label="target: every walk, point foot")
    ax_p.legend(loc="upper left", fontsize=8)
    ax_p.set_ylim(0, 1.25)
    push = (first.get("pushes", {}).get("point_foot") or {})
    ax_p.set_ylabel("fraction of the pushed walks recovered within the limits")
    ax_p.set_title(f"{push.get('torque_Nm', 700):g} N m for {1000 * push.get('duration_s', 0.02):g} ms at every "
                   "onset and sign\n(solid: point foot, the target; hatched: pinned)", fontsize=10)

    # the model error
    within = [_num((v.get("monte_carlo") or {}).get("within_limits")) for v in s]
    done = [_num((v.get("monte_carlo") or {}).get("survival")) for v in s]
    ax_m.bar(x, within, 0.6, color=colors)
    # the walks that completed but broke a limit, stacked on those within the limits
    ax_m.bar(x, np.array(done) - np.array(within), 0.6, bottom=within, fill=False, hatch="//", edgecolor="k",
             linewidth=0.5)
    for i, (f, d) in enumerate(zip(within, done)):
        ax_m.text(i, 0 if math.isnan(d) else d, "n/a" if math.isnan(f) else f"{f:.1%}\n(completed {d:.0%})",
                  ha="center", va="bottom", fontsize=8)
    thr = t0.get("model_error", {}).get("threshold", 0.99)
    ax_m.axhline(thr, color="k", ls="--", lw=0.9, label=f"target: {thr:.0%} within the limits")
    ax_m.legend(loc="upper left", fontsize=8)
    ax_m.set_ylim(0, 1.25)
    mc = first.get("monte_carlo") or {}
    ax_m.set_ylabel("fraction of plants")
    ax_m.set_title(f"model error +-{100 * mc.get('spread', 0.3):g} %: {mc.get('walks', '?')} plants, "
                   f"{mc.get('steps', 50)} steps\n(solid: completed within the limits; hatched: completed "
                   "beyond a limit)", fontsize=10)

    # the MFPT
    ref_line = None
    for i, v in enumerate(s):
        m = v.get("mfpt")
        if m is None:
            continue
        e = m["within_limits"]
        est, lo, hi = e["estimate"], _num(e["low"]), e["high"]
        if est is None:   # no passage: infinite estimate, a lower bound only
            ax_f.plot(i, lo, "^", color=colors[i], ms=11)
            ax_f.annotate(f">= {lo:.3g}\n(no failure)", (i, lo), textcoords="offset points", xytext=(0, 9),
                          ha="center", fontsize=8)
        elif est < 1:     # below the log axis: every walk failed (nearly) at once
            ax_f.plot(i, 1, "v", color=colors[i], ms=11, clip_on=False)
            ax_f.annotate(f"{est:.2g}: failed in\nits first steps", (i, 1), textcoords="offset points",
                          xytext=(0, 10), ha="center", fontsize=8)
        else:
            top = (hi if hi is not None else est * 10) - est
            ax_f.bar(i, est, 0.6, color=colors[i])
            ax_f.errorbar(i, est, yerr=[[est - lo], [top]], color="k", capsize=4, lw=1)
            ax_f.text(i + 0.32, est, f"{est:.3g}", va="center", fontsize=8)
        g = m["falls_only"]["estimate"]
        if g is not None:
            ax_f.plot(i, g, "o", mfc="none", mec="k", ms=7)
        r = v.get("mfpt_reference")
        if ref_line is None and r is not None and r["within_limits"]["estimate"]:
            ref_line = float(r["within_limits"]["estimate"])
    thr = t0.get("mfpt_ratio", {}).get("threshold", 100.0)
    if ref_line:
        ax_f.axhline(thr * ref_line, color="k", ls="--", lw=0.9,
                     label=f"target: {thr:g} x the reference's {ref_line:.3g} steps")
        ax_f.legend(loc="upper left", fontsize=8)
    ax_f.set_yscale("log")
    top = ax_f.get_ylim()[1]
    ax_f.set_ylim(1, max(top, 3 * thr * (ref_line or 1)))
    sigma = first.get("sigma_m", 0.01)
    walks = (first.get("mfpt") or {}).get("walks", "?")
    steps = (first.get("mfpt") or {}).get("steps", "?")
    ax_f.set_ylabel("MFPT within the limits (steps)")
    ax_f.set_title(f"random ground, sigma {1000 * sigma:g} mm: {walks} walks of {steps} steps\n(bar: MFPT, "
                   "95 % interval; circle: counting falls only)", fontsize=10)
    for ax in (ax_r, ax_p, ax_m, ax_f):
        ax.set_xticks(x, ticks, fontsize=9)
        ax.set_xlim(-0.6, len(names) - 0.4)
    fig.tight_layout()
    return fig
