"""Figures of the gain-set comparison (``workbench.analysis.compare``): Floquet multipliers in the complex plane, and
each stability measure against the largest recovered push."""

from __future__ import annotations

import numpy as np

from workbench.plots.figure import new_figure

__all__ = ["plot_multipliers", "plot_robustness_correlation"]

_LABELS = {"paper": "paper's gains", "frozen_tuned": "frozen-time tuned", "orbital_radius": "orbital, spectral radius",
           "orbital_gsn": "orbital, GSN"}
_MARKERS = {"paper": "o", "frozen_tuned": "s", "orbital_radius": "^", "orbital_gsn": "D"}
_COLORS = {"paper": "tab:blue", "frozen_tuned": "tab:orange", "orbital_radius": "tab:green", "orbital_gsn": "tab:red"}


def plot_multipliers(reports: dict):
    """The Floquet multipliers of each gain set in the complex plane, with the unit circle.

    Parameters
    ----------
    reports : dict
        Name -> ``gain_set_report`` (its ``floquet`` entry; sets without a cycle are listed in the legend).

    Returns
    -------
    matplotlib.figure.Figure
        One panel (the whole plane) and a zoom on the largest multipliers.
    """
    fig, (ax, zoom) = new_figure(1, 2, figsize=(13.0, 6.2))
    t = np.linspace(0, 2 * np.pi, 400)
    for a in (ax, zoom):
        a.plot(np.cos(t), np.sin(t), color="0.4", lw=1.0, label="unit circle")
        a.axhline(0, color="0.85", lw=0.8)
        a.axvline(0, color="0.85", lw=0.8)
        a.set_aspect("equal")
        a.set_xlabel("Re mu")
        a.set_ylabel("Im mu")
    pts = []
    for name, rep in reports.items():
        f = rep["floquet"]
        label = _LABELS.get(name, name)
        if "error" in f:
            ax.plot([], [], " ", label=f"{label}: no walking cycle")
            continue
        re, im = np.asarray(f["multipliers_real"]), np.asarray(f["multipliers_imag"])
        pts += [complex(a, b) for a, b in zip(re, im)]
        lab = f"{label}: radius {f['spectral_radius']:.3f}"
        for a in (ax, zoom):
            a.plot(re, im, _MARKERS.get(name, "x"), ms=8, mfc="none", mew=1.6, color=_COLORS.get(name),
                   label=lab)
    big = max([abs(p) for p in pts] + [1.0]) * 1.15  # the unit circle, and any multiplier outside it
    ax.set_xlim(-big, big)
    ax.set_ylim(-big, big)
    ax.set_title("Floquet multipliers of the walking cycle (|mu| < 1: stable)")
    inside = [abs(p) for p in pts if abs(p) < 1.0]
    r = max(inside + [0.1]) * 1.1
    zoom.set_xlim(-r, r)
    zoom.set_ylim(-r, r)
    zoom.set_title("zoom (one multiplier is 0: the touchdown surface)")
    ax.legend(loc="lower left", fontsize=8)
    return fig


def plot_robustness_correlation(study: dict):
    """Each stability measure against the largest push recovered as a point foot, with Spearman's rank correlation.

    Parameters
    ----------
    study : dict
        ``compare.robustness_correlation``'s result.

    Returns
    -------
    matplotlib.figure.Figure
        Three panels: frozen-time margin, spectral radius, GSN.
    """
    pts = [p for p in study["points"] if p["walks"] and np.isfinite(p["spectral_radius"])
           and p["spectral_radius"] < 1]
    fig, axes = new_figure(1, 3, figsize=(16.0, 5.2))
    labels = {"frozen_margin": "frozen-time margin min sigma (1/s)", "spectral_radius": "spectral radius of dP/dx",
              "gsn": "gait sensitivity norm (per N m)"}
    push = np.array([p["push_Nm"] for p in pts], dtype=float)
    for ax, (m, xl) in zip(axes, labels.items()):
        x = np.array([p[m] for p in pts], dtype=float)
        random = np.array([p["name"].startswith("random_") for p in pts], dtype=bool)
        ax.plot(x[random], push[random], "o", color="0.45", ms=5, label="random around the paper's")
        for p in pts:
            if not p["name"].startswith("random_"):
                ax.plot(p[m], p["push_Nm"], _MARKERS.get(p["name"], "x"), ms=10, mfc="none", mew=2,
                        color=_COLORS.get(p["name"]), label=_LABELS.get(p["name"], p["name"]))
        ax.set_xlabel(xl)
        ax.set_ylabel("largest recovered push (N m, point foot)")
        ax.set_title(f"Spearman rank correlation {study['spearman'][m]:+.2f}")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, loc="best")
    p = study["push"]
    fig.suptitle(f"Which measure predicts the push a gain set recovers from? ({study['n_used']} gain sets with a "
                 f"stable cycle; a {p['duration'] * 1000:.0f} ms torso couple from {p['start']:g} s into step "
                 f"{p['step']}, F0 of each set)")
    return fig
