"""Which stability measure predicts walking robustness? Gain sets side by side, and a rank-correlation study.

``compare_gain_sets`` tunes the frozen-time criterion (``workbench.tune.frozen``) and the orbital one by spectral radius
and by GSN (``workbench.tune.orbital``), and reports every figure of ``stability_report.gain_set_report`` for them
and the paper's gains. ``robustness_correlation`` draws seeded random gain sets around the paper's (each surface
parameter times a log-uniform factor in [1/1.2, 1.2]), adds the given ones, and for each computes the frozen-time
margin, the spectral radius, the GSN and the largest push recovered as a point foot (bisection); then the Spearman
rank correlation of each measure with that push. ``workbench reproduce`` runs both (results/README.md).
"""

from __future__ import annotations

import math
import time

import numpy as np

from workbench.analysis.push import largest_recovered_push
from workbench.analysis.robustness import limit_cycle_torso_deg
from workbench.analysis.stability_report import gain_set_report
from workbench.core import layout as L
from workbench.core.progress import notify
from workbench.core.validate import check_int
from workbench.model.control import SurfaceGains
from workbench.stability.frozen import hurwitz_margin
from workbench.stability.orbit import OrbitError, StepMap
from workbench.walk.options import PushParams
from workbench.walk.walker import Walker

__all__ = ["compare_gain_sets", "robustness_correlation", "spearman", "tuned_gain_sets", "MEASURES", "SPREAD"]

#: the random gain sets: each surface parameter times exp(U(-SPREAD, SPREAD)) (about half of the draws at +-30 %
#: have no stable walking cycle; at +-20 % most do)
SPREAD = math.log(1.2)
#: the measures the correlation study ranks, with the sign that makes "larger = predicted more robust"
MEASURES = {"frozen_margin": 1.0, "spectral_radius": -1.0, "gsn": -1.0}


def spearman(a, b) -> float:
    """Spearman's rank correlation of two samples (average ranks for ties).

    Parameters
    ----------
    a, b : array_like
        Equal-length samples (at least 3).

    Returns
    -------
    float
        The Pearson correlation of their ranks, in [-1, 1] (NaN if either is constant).
    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)

    def ranks(v):
        order = np.argsort(v, kind="stable")
        r = np.empty(len(v))
        r[order] = np.arange(len(v), dtype=float)
        for value in np.unique(v):  # ties share their mean rank
            tie = v == value
            r[tie] = r[tie].mean()
        return r

    ra, rb = ranks(a), ranks(b)
    if np.ptp(ra) == 0 or np.ptp(rb) == 0:
        return math.nan
    return float(np.corrcoef(ra, rb)[0, 1])


def tuned_gain_sets(progress=None, orbital_max_iter: int | None = None) -> tuple[dict, dict]:
    """The paper's gains and the three tuned sets: frozen-time, orbital by spectral radius, orbital by GSN.

    Parameters
    ----------
    progress : callable, optional
        A ``workbench.core.progress`` callback.
    orbital_max_iter : int, optional
        Ipopt iterations per start of the orbital tuner (default its own).

    Returns
    -------
    tuple of dict
        (name -> SurfaceGains, name -> how it was found: status, time and the tuner's own figures, plus
        ``limits``: the orbital tuner's path limits). A tuner that finds nothing leaves its set out (its entry in
        the second dict says why).
    """
    from workbench.tune.frozen import tune
    from workbench.tune.orbital import OrbitalOptions, tune_orbital

    sets, info = {"paper": SurfaceGains.paper()}, {"paper": {"source": "section 6 of the paper"}}
    d = OrbitalOptions()
    info["limits"] = {"grf_min": d.grf_min, "mu": d.mu, "torque_max": d.torque_max, "det_M_min": d.det_M_min}
    notify(progress, "tuning: the frozen-time margin (section 5's criterion)")
    fr = tune()
    info["frozen_tuned"] = {"source": "workbench.tune.frozen (max min frozen-time margin)", "status": fr.status,
                            "margin": float(fr.margin), "time_s": fr.wall_time_s}
    if fr.success:
        sets["frozen_tuned"] = fr.gains
    for name, objective in (("orbital_radius", "radius"), ("orbital_gsn", "gsn")):
        notify(progress, f"tuning: orbital, {objective}")
        kw = {} if orbital_max_iter is None else {"max_iter": orbital_max_iter}
        r = tune_orbital(OrbitalOptions(objective=objective, **kw))
        info[name] = {"source": f"workbench.tune.orbital (objective {objective})", "success": r.success,
                      "time_s": r.wall_time_s, "active": r.active,
                      "starts": [{"status": s.status, "radius": s.radius, "gsn": s.gsn} for s in r.starts]}
        if r.success:
            sets[name] = r.gains
    return sets, info


def compare_gain_sets(sets: dict, steps: int = 120, progress=None) -> dict:
    """Every figure of ``gain_set_report`` for each gain set.

    Parameters
    ----------
    sets : dict
        Name -> SurfaceGains.
    steps : int, optional
        Steps of each undisturbed walk.
    progress : callable, optional
        A ``workbench.core.progress`` callback.

    Returns
    -------
    dict
        Name -> the report (with ``multipliers_real``/``imag`` in its ``floquet`` entry).
    """
    walker = Walker()
    step_map = StepMap(walker)
    out = {}
    for name, g in sets.items():
        notify(progress, f"comparison: {name}")
        out[name] = gain_set_report(g, steps=steps, walker=walker, step_map=step_map)
    return out


def robustness_correlation(samples: int = 40, seed: int = 0, extra: dict | None = None, progress=None) -> dict:
    """Rank correlation of the frozen-time margin, the spectral radius and the GSN with the largest recovered push.

    Parameters
    ----------
    samples : int, optional
        Random gain sets drawn around the paper's (default 40).
    seed : int, optional
        Their seed.
    extra : dict, optional
        Name -> SurfaceGains added to the sample (the tuned sets).
    progress : callable, optional
        A ``workbench.core.progress`` callback.

    Returns
    -------
    dict
        ``points``: one entry per gain set (name, the three measures, ``push_Nm``, ``walks``); ``spearman``:
        measure -> rank correlation with the push over the sets with a stable cycle (sign as computed: a good
        predictor has a positive one for the margin, negative for radius and GSN); ``n_used``, ``n_total``,
        ``time_s``.
    """
    samples = check_int("samples", samples, 0, 100_000)
    rng = np.random.default_rng(seed)
    base = SurfaceGains.paper().as_vector()
    gains = dict(extra or {})
    for k in range(samples):
        v = base.copy()
        v[:L.SURFACE.size] *= np.exp(rng.uniform(-SPREAD, SPREAD, L.SURFACE.size))
        gains[f"random_{k}"] = SurfaceGains.from_vector(v, check_sign=False)
    walker = Walker()
    step_map = StepMap(walker)
    push = PushParams.paper()
    t0 = time.perf_counter()
    points = []
    for n, (name, g) in enumerate(gains.items(), 1):
        p = {"name": name, "frozen_margin": float(hurwitz_margin(g)), "spectral_radius": math.nan,
             "gsn": math.nan, "push_Nm": 0.0, "walks": False}
        try:
            o = step_map.linearise(g)
            p["spectral_radius"], p["gsn"] = o.spectral_radius, o.gsn
        except OrbitError:
            pass
        limit = limit_cycle_torso_deg(walker, g)
        if math.isfinite(limit):
            p["walks"] = True
            p["push_Nm"] = float(largest_recovered_push(walker, g, limit, push)[0])
        points.append(p)
        notify(progress, f"  {name}: margin {p['frozen_margin']:+.3g}, radius {p['spectral_radius']:.3f}, "
                         f"push {p['push_Nm']:.0f} N m", n, len(gains))
    used = [p for p in points if p["walks"] and np.isfinite(p["spectral_radius"]) and p["spectral_radius"] < 1]
    push_v = [p["push_Nm"] for p in used]
    rho = {m: spearman([p[m] for p in used], push_v) if len(used) >= 3 else math.nan for m in MEASURES}
    return {"points": points, "spearman": rho, "n_used": len(used), "n_total": len(points),
            "push": {"duration": push.duration, "step": push.step, "start": push.start, "foot": "point"},
            "time_s": time.perf_counter() - t0}
