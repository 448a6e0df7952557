"""The independent verification of a gain set against the robust tuning's targets (``workbench tune --verify``).

A tuner checks its scenarios; :func:`verify_gains` checks its result afterwards with instruments the tuner never
saw, every walk on a point foot (the pinned push check besides, for comparison) and judged within the same
``walk.limits.Limits`` (F_y >= grf_min, |F_x| <= mu F_y, |tau_i| <= torque_max at every sample):

(a) the 120-step walk from the reference at t = 0, its limits' margins (``Limits.walk_margins``);
(b) the stability figures of ``workbench stability``: the frozen-time margin along the reference, the cycle's exact
    Floquet multipliers, spectral radius and gait sensitivity norm (``stability.orbit``); not the frozen-time
    margin along the walk, which adds seconds a set and no target;
(c) the paper's push (700 N m for 0.02 s) at every onset of the 18-onset grid (0 to 0.425 s by 0.025 s), both
    directions, point foot and pinned (``push_limits.push_check``), and the largest push recovered within the
    limits at the weakest onset (``push_limits.push_frontier``, whose grid is walked once for every torque limit);
(d) the model-error Monte Carlo: 1,000 plants whose nine masses, COM distances and inertias are each off Table I by
    a factor uniform in [0.7, 1.3], 50 steps from the reference (``montecarlo.robustness_walks``, sampled): the
    fraction that completes within the limits;
(e) the mean first-passage time on random ground (rises ~ N(0, sigma^2), sigma 10 mm by default), 1,000 walks of
    100 steps from the settled cycle, for these gains and for the reference gains (the paper's) in the same run,
    and their ratio.

**The MFPT within the limits.** A walk's first passage is its fall, or the first step in which it breaks a limit,
whichever comes first. The batch rows give each walk's extremes over all its samples, not per step, so the step of
every walk whose extremes break a limit is found by walking it again (the same driver on the same inputs: the walk's
own first steps, bit for bit): its first step, in one batch; a walk that fell, once more to its fall, sampled, its
samples giving the step; a walk that completed, its first 2, 4, 8, ... steps and a bisection, batched. The walk then
counts as fallen after the steps completed before the breaking one (a break only in the step a walk fell in leaves
its fall as it was). Walks that complete every step within the limits are right-censored at ``steps`` (and a
``diverged`` walk, an integrator stop, at the steps it made: ``mfpt.CENSORED_STATUSES``). The estimate is the
constant-hazard one of ``mfpt.mfpt_estimate`` (steps completed / passages, with its 95 % likelihood-ratio interval;
with no passage, an exact one-sided lower bound and no upper one), whose use of the censored walks' steps is what
makes 1,000 walks of 100 steps measure an MFPT of thousands. The falls-only MFPT (limits ignored) is reported beside
it.

The targets (:data:`TARGETS`) are judged on these numbers; ``Verification.targets`` gives each one's value,
threshold, whether it is met and what binds.

The module stays whole: the five instruments, the within-limits MFPT's first-break search and the
``Verification`` that judges the targets read one another's records; split, each would re-derive the others'.
"""

from __future__ import annotations

import math
import time
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from workbench.analysis.mfpt import CENSORED_STATUSES, mfpt_estimate
from workbench.analysis.montecarlo import DisturbanceModel, cycle_state, robustness_walks
from workbench.analysis.push_limits import (
    DEFAULT_LIMITS,
    MAGNITUDES,
    ONSETS,
    TORQUE_LIMITS,
    push_check,
    push_frontier,
)
from workbench.core.errors import ParameterError, WorkbenchError
from workbench.core.progress import notify
from workbench.core.result import Result
from workbench.core.validate import check_choice, check_int, check_real
from workbench.model.control import ControllerOptions, SurfaceGains
from workbench.walk.limits import Limits
from workbench.walk.options import RISE_MAX, DriverOptions, SimOptions

__all__ = ["Verification", "verify_gains", "SCALES", "TARGETS", "WALK_STEPS", "PUSH_TORQUE", "PUSH_DURATION",
           "MC_SPREAD", "MC_STEPS", "MC_SEED", "GROUND_SIGMA", "MFPT_SEED", "PAPER_MFPT_BAND", "first_break_step"]

#: Steps of the undisturbed walk from the reference (the paper's 120).
WALK_STEPS = 120
#: The paper's push: a torso couple of 700 N m ...
PUSH_TORQUE = 700.0
#: ... for 0.02 s.
PUSH_DURATION = 0.02
#: The model-error Monte Carlo's spread: each factor uniform in [1 - spread, 1 + spread].
MC_SPREAD = 0.30
#: Steps of each model-error walk, from the reference.
MC_STEPS = 50
#: The model-error Monte Carlo's seed (the robustness study's, so the paper's figure matches results/robustness).
MC_SEED = 2026
#: The ground's roughness of the MFPT (m): where the paper's gains have an MFPT of 10-100 steps.
GROUND_SIGMA = 0.010
#: The MFPT walks' seed (the robustness study's MFPT curves').
MFPT_SEED = 7
#: The band the reference gains' MFPT should fall in for the ratio to mean what the issue asks (steps).
PAPER_MFPT_BAND = (10.0, 100.0)

#: The instruments' sizes by scale: onsets of the push check and the frontier (None: ``push_limits.ONSETS``),
#: the frontier's push magnitudes (None: ``push_limits.MAGNITUDES``), model-error plants, MFPT walks and steps.
SCALES = {
    "full": {"onsets": None, "magnitudes": None, "plants": 1000, "mfpt_walks": 1000, "mfpt_steps": 100},
    "quick": {"onsets": (0.0, 0.2, 0.4), "magnitudes": tuple(np.arange(0.0, 2001.0, 100.0)), "plants": 100,
              "mfpt_walks": 200, "mfpt_steps": 100},
}

#: The targets of the robust tuning: name -> (what, sense, threshold); a target is met iff ``value sense
#: threshold`` (``None`` thresholds are filled from the run: the push check's walk count).
TARGETS = {
    "nominal_walk": ("the 120-step walk from the reference completes within the limits (smallest margin, as a "
                     "fraction of its limit)", ">=", 0.0),
    "push_700": ("the paper's push (700 N m, 0.02 s) recovered within the limits at every onset, both directions, "
                 "point foot (walks recovered)", ">=", None),
    "model_error": ("plants +-30 % walking 50 steps within the limits (fraction)", ">=", 0.99),
    "mfpt_ratio": ("MFPT within the limits on random ground, this set over the reference (ratio)", ">=", 100.0),
    "spectral_radius": ("the nominal cycle's spectral radius", "<=", 0.5),
}
_PHASES = 7


def first_break_step(result, limits: Limits) -> int | None:
    """The step in which a sampled walk first breaks a limit, by the samples' rule of ``Limits.within_batch``.

    Parameters
    ----------
    result : WalkResult
        A sampled walk.
    limits : Limits
        The limits.

    Returns
    -------
    int or None
        The 1-based step of the first sample with F_y < grf_min, |F_x| > mu F_y (where F_y > 1e-9 N) or some
        |tau_i| > torque_max; None when every sample is within the limits.

    Examples
    --------
    >>> from workbench.walk.walker import Walker
    >>> first_break_step(Walker().walk(2), Limits()) is None, first_break_step(Walker().walk(2), Limits(torque_max=1))
    (True, 1)
    """
    fy, fx = result.grf[:, 1], result.grf[:, 0]
    with np.errstate(invalid="ignore"):
        bad = ((fy < limits.grf_min) | ((fy > 1e-9) & (np.abs(fx) > limits.mu * fy))
               | (np.abs(result.tau).max(axis=1) > limits.torque_max))
    hit = np.flatnonzero(bad)
    return int(result.step[hit[0]]) if hit.size else None


def _breaks(min_grf_y, friction, peak_tau, limits: Limits) -> np.ndarray:
    """(n,) bool: the walk's extremes break a limit (``Limits.within_batch``'s rule without the status)."""
    with np.errstate(invalid="ignore"):
        return ~((np.asarray(min_grf_y) >= limits.grf_min)
                 & (np.nan_to_num(np.asarray(friction, dtype=float), nan=np.inf) <= limits.mu)
                 & (np.max(peak_tau, axis=1) <= limits.torque_max))


def _binding_rows(statuses, min_grf_y, friction, peak_tau, limits: Limits) -> list[str]:
    """What each walk broke first, as ``Limits.binding_batch``: its status, then ``LIMIT_NAMES``; "" if within."""
    out = []
    for s, fy, fr, tau in zip(statuses, min_grf_y, friction, np.max(peak_tau, axis=1)):
        if s != "completed":
            out.append(str(s))
        elif not fy >= limits.grf_min:
            out.append("grf_min")
        elif not np.nan_to_num(fr, nan=np.inf) <= limits.mu:
            out.append("friction")
        elif not tau <= limits.torque_max:
            out.append("torque")
        else:
            out.append("")
    return out


def _counts(names) -> dict:
    """How often each non-empty name occurs, most frequent first."""
    return dict(Counter(n for n in names if n).most_common())


def _fmt(v, spec: str = ".3g") -> str:
    if v is None:
        return "n/a"
    if isinstance(v, float) and math.isinf(v):
        return "inf"
    return format(v, spec)


def _estimate_dict(m) -> dict:
    return {"estimate": m.mfpt, "low": m.mfpt_low, "high": m.mfpt_high, "falls": m.falls, "walks": m.walks,
            "steps_completed": m.steps_completed, "hazard": m.hazard, "interval": m.interval,
            "confidence": m.confidence, "restricted_mean": m.restricted_mean,
            "constant_hazard_p": m.check_p, "constant_hazard": m.constant_hazard}


def _first_break(engine, gains, x0, options, disturbances: list, completed, known, limits: Limits, workers: int):
    """For each walk (its disturbance and the steps it completed), the first step s such that the walk's first s
    steps break a limit, or None when its completed steps stay within the limits; and the walks walked to find out.

    The walks are the Monte Carlo's own, walked again (the same driver on the same inputs: the first s steps of a
    walk are the walk's). First every walk's first step, in one batch: a set that breaks a limit at once costs a
    step a walk. Then a walk not ``known`` to break a limit within its completed steps (one that fell: its extremes
    may come from the step it fell in alone) is walked once more, sampled, to its fall, and its samples give the
    step (:func:`first_break_step`). A walk known to break one (it completed every step) is searched: its first 2,
    4, 8, ... steps, then a bisection, each round's walks batched by their step count on ``walk_many``.
    """
    n = len(disturbances)
    hi = np.asarray(completed, dtype=np.int64)
    known = np.asarray(known, dtype=bool)
    lo = np.zeros(n, dtype=np.int64)            # its first lo steps are within the limits
    up = np.where(known, hi, -1)                # its first up steps break one (-1: not known)
    driver = DriverOptions(samples=True)
    walked = 0

    def batch(idx, steps):
        nonlocal walked
        b = engine.walk_many(gains, int(steps), x0, options=options, driver=driver,
                             disturbance=[disturbances[i] for i in idx], workers=workers)
        walked += idx.size
        ok = limits.within_batch(b)
        lo[idx[ok]] = steps
        up[idx[~ok]] = steps

    one = np.flatnonzero(hi > 0)
    if one.size:
        batch(one, 1)
    for i in np.flatnonzero(~known & (up < 0) & (lo < hi)):
        r = engine.walk(gains, int(hi[i]) + 1, x0, None, options, disturbance=disturbances[i])
        walked += 1
        step = first_break_step(r, limits)
        if step is not None and step <= hi[i]:
            lo[i], up[i] = step - 1, step
        else:
            lo[i] = hi[i]
    active = up > lo + 1                        # known to break, the step not yet found
    while active.any():
        t_exp = 2 * lo
        trial = np.where(t_exp < up, t_exp, (lo + up) // 2)
        for s in np.unique(trial[active]):
            batch(np.flatnonzero(active & (trial == s)), s)
        active = up > lo + 1
    return [None if u < 0 else int(u) for u in up], walked


def _mfpt_within(engine, gains: SurfaceGains, options: SimOptions, limits: Limits, sigma: float, walks: int,
                 steps: int, workers: int, progress) -> tuple:
    """The MFPT on random ground of one gain set: falls only, and within the limits (the module's rule); also the
    run and each walk's first passage (steps completed before it, and whether there was one)."""
    model = DisturbanceModel(ground_sigma=sigma)
    run = robustness_walks(engine, gains, model, walks, steps, seed=MFPT_SEED, options=options, start="cycle",
                           samples=True, workers=workers, progress=progress)
    broke = _breaks(run.min_grf_y, run.required_friction, run.peak_tau, limits)  # whatever the walk's status
    k = run.steps_completed.astype(np.int64).copy()
    fell = ~np.isin(run.statuses.astype(str), sorted(CENSORED_STATUSES))
    x0 = cycle_state(engine, gains, options)
    draws = model.draw(walks, steps, MFPT_SEED, engine.step_time, engine.plant.params)
    again = np.flatnonzero(broke)
    first, searched = _first_break(engine, gains, x0, options, [draws.disturbances[i] for i in again], k[again],
                                   run.statuses[again] == "completed", limits, workers)
    by_limit = 0
    for i, step in zip(again, first):
        before = k[i] if step is None else step - 1   # not within its completed steps: in the step it ended in
        if not fell[i] or before < k[i]:
            by_limit += 1
        k[i], fell[i] = before, True
    within = mfpt_estimate(k, fell)
    return {"walks": int(walks), "steps": int(steps), "seed": MFPT_SEED, "start": "cycle", "sigma_m": sigma,
            "falls_only": _estimate_dict(run.mfpt), "within_limits": _estimate_dict(within),
            "passages_by_limit": int(by_limit), "walks_breaking_a_limit": int(broke.sum()),
            "censored": int((~fell).sum()), "search_walks": int(searched),
            "counts": run.counts(), "wall_time_s": run.wall_time_s}, run, k, fell


@dataclass(frozen=True, eq=False)
class Verification(Result):
    """A gain set checked against the robust tuning's targets by the independent instruments (:func:`verify_gains`).

    ``status`` is ``"met"`` when every target of :data:`TARGETS` is met, else ``"not_met"``; ``success`` says the
    same. An instrument that cannot run (no undisturbed cycle to push from, no fixed point) leaves its part None,
    its error in ``errors`` and its targets not met.

    Attributes
    ----------
    gains, reference : SurfaceGains
        The gains verified and the reference whose MFPT the ratio divides by (default the paper's).
    controller : ControllerOptions
        The controller's variant of every walk.
    limits : Limits
        The limits every walk is judged by.
    scale : str
        A key of :data:`SCALES`.
    sigma : float
        The ground's roughness of the MFPT (m).
    walk : dict
        (a) the 120-step walk: status, message, steps, success, peak_torque_Nm, min_grf_vertical_N,
        required_friction, ``margins`` (``LIMIT_NAMES`` -> slack in N or N m, ``Limits.walk_margins``),
        ``margins_fraction`` (as ``PushCheck.margins``: (min F_y - grf_min) / weight, (mu - friction needed) / mu,
        (torque_max - peak |tau|) / torque_max) and ``within_limits``.
    stability : dict
        (b) frozen_margin_reference (1/s) and ``floquet`` (``FloquetResult.summary()`` or
        ``{"error": ...}``).
    push_point, push_pinned : PushCheck or None
        (c) the 700 N m push check, point foot and pinned.
    frontier : PushFrontier or None
        (c) the largest push recovered within the limits per onset and sign, point foot, at ``push_limits``'s
        torque limits and ``limits.torque_max``.
    monte_carlo : dict or None
        (d) the model-error walks: walks, steps, seed, survival (completed), ``within_limits`` (the fraction),
        ``within_count``, ``binding`` (what the others broke first, counted), the peak torques' quantiles.
    mfpt, mfpt_reference : dict or None
        (e) the MFPT on random ground of the gains and of the reference: ``falls_only`` and ``within_limits``
        (estimate, low, high, falls, ...), passages by a limit, censored walks.
    errors : dict
        Instrument -> the error that stopped it.
    times_s : dict
        Seconds per instrument.
    wall_time_s : float
        Seconds in all.
    monte_carlo_run, mfpt_run, mfpt_reference_run : RobustnessRun or None
        The walks behind ``monte_carlo``, ``mfpt`` and ``mfpt_reference``, a row per walk (not in the summary;
        the reference's is None when its MFPT was reused from another verification).
    """

    gains: SurfaceGains
    reference: SurfaceGains
    controller: ControllerOptions
    limits: Limits
    scale: str
    sigma: float
    walk: dict
    stability: dict
    push_point: object
    push_pinned: object
    frontier: object
    monte_carlo: dict | None
    mfpt: dict | None
    mfpt_reference: dict | None
    errors: dict = field(default_factory=dict)
    times_s: dict = field(default_factory=dict)
    wall_time_s: float = 0.0
    monte_carlo_run: object = None
    mfpt_run: object = None
    mfpt_reference_run: object = None

    kind = "verification"

    # ------------------------------------------------------------------------------------------ the targets

    @property
    def weakest_push(self) -> dict | None:
        """The largest push recovered within the limits at the weakest onset and sign (point foot, torque limit
        ``limits.torque_max``): ``push_Nm``, ``onset_s``, ``sign``, ``binding`` (what fails above it) and
        ``resolution_Nm`` (the grid's step); None without a frontier."""
        f = self.frontier
        if f is None:
            return None
        k = int(np.flatnonzero(np.isclose(f.torque_limits, self.limits.torque_max))[0])
        out = dict(f.weakest_onsets()[k])
        out["resolution_Nm"] = float(np.min(np.diff(f.magnitudes))) if f.magnitudes.size > 1 else None
        return out

    @property
    def targets(self) -> dict:
        """Each target of :data:`TARGETS`: ``what``, ``value``, ``threshold``, ``sense``, ``met`` and ``binds``.

        ``met`` is ``value sense threshold`` (False when the value could not be measured, None); ``binds`` says
        what holds the value where it is (a limit, a failure mode, the dominant multiplier).
        """
        out = {}
        for name, (what, sense, threshold) in TARGETS.items():
            value, binds, extra = getattr(self, f"_target_{name}")()
            if name == "push_700":
                threshold = self.push_point.walks if self.push_point is not None else None
            met = (value is not None and threshold is not None
                   and bool(value >= threshold if sense == ">=" else value <= threshold))
            out[name] = {"what": what, "value": value, "threshold": threshold, "sense": sense, "met": met,
                         "binds": binds, **extra}
        return out

    def _target_nominal_walk(self):
        w = self.walk
        if not w.get("success"):
            return None, f"the walk did not complete: {w.get('status')} ({w.get('message')})", {}
        frac = {k: v for k, v in w["margins_fraction"].items() if v is not None}
        if not frac:
            return None, "no samples to judge the limits by", {}
        name = min(frac, key=lambda k: frac[k])
        return float(frac[name]), f"{name} (slack {w['margins'][name]:.4g} {_UNITS[name]})", {}

    def _target_push_700(self):
        c = self.push_point
        if c is None:
            return None, self.errors.get("push_point", "not run"), {}
        n = int(c.recovered.sum())
        w = c.weakest
        sign = "forward" if w["sign"] > 0 else "backward"
        if c.all_recovered:
            binds = f"smallest margin {w['margin']:.3g} ({w['reason']}) at {w['onset_s']:g} s {sign}"
        else:
            fails = _counts(c.binding[~c.recovered].astype(str).tolist())
            binds = (", ".join(f"{v} {k}" for k, v in fails.items())
                     + f"; first at {w['onset_s']:g} s {sign} ({w['reason']})")
        return n, binds, {}

    def _target_model_error(self):
        m = self.monte_carlo
        if m is None:
            return None, self.errors.get("monte_carlo", "not run"), {}
        fails = m["binding"]
        binds = ", ".join(f"{v} {k}" for k, v in list(fails.items())[:4]) or "none failed"
        return float(m["within_limits"]), binds, {}

    def _target_mfpt_ratio(self):
        a, b = self.mfpt, self.mfpt_reference
        if a is None or b is None:
            err = self.errors.get("mfpt") or self.errors.get("mfpt_reference") or "not run"
            return None, err, {}
        ma, mb = a["within_limits"], b["within_limits"]
        ratio = _ratio(ma["estimate"], mb["estimate"])
        low = _ratio(ma["low"], mb["high"])
        band = PAPER_MFPT_BAND
        ref_in_band = mb["estimate"] is not None and band[0] <= mb["estimate"] <= band[1]
        binds = (f"this set {_fmt(ma['estimate'])} [{_fmt(ma['low'])}, {_fmt(ma['high'])}] steps "
                 f"({ma['falls']} passages, {a['passages_by_limit']} by a limit, {a['censored']} censored), the "
                 f"reference {_fmt(mb['estimate'])} [{_fmt(mb['low'])}, {_fmt(mb['high'])}] steps")
        if not ref_in_band:
            binds += f"; the reference's MFPT is outside {band[0]:g}-{band[1]:g} steps: sigma is not the issue's"
        return ratio, binds, {"ratio_low": low, "reference_in_band": bool(ref_in_band)}

    def _target_spectral_radius(self):
        f = self.stability.get("floquet", {})
        if "error" in f or "spectral_radius" not in f:
            return None, f.get("error", "not run"), {}
        mods = f.get("multipliers_abs") or []
        kind = ""
        im = f.get("multipliers_imag")
        if im is not None and len(im):
            kind = " (a complex pair)" if abs(im[0]) > 1e-9 else " (real)"
        binds = f"the largest multiplier's modulus {mods[0]:.4f}{kind}" if mods else "the dominant multiplier"
        return float(f["spectral_radius"]), binds, {}

    # ------------------------------------------------------------------------------------------ the vocabulary

    @property
    def status(self) -> str:
        """``"met"`` (every target) or ``"not_met"``."""
        return "met" if self.success else "not_met"

    @property
    def success(self) -> bool:
        """Whether every target is met."""
        return all(t["met"] for t in self.targets.values())

    @property
    def message(self) -> str:
        """One line: how many targets are met, and the value of each one missed."""
        t = self.targets
        missed = [f"{k} {_fmt(v['value'])} (needs {v['sense']} {_fmt(v['threshold'])})" for k, v in t.items()
                  if not v["met"]]
        head = f"{sum(v['met'] for v in t.values())}/{len(t)} targets met ({self.scale} scale)"
        return head + (": missed " + "; ".join(missed) if missed else "")

    def summary(self) -> dict:
        """The verification, for strict JSON.

        Returns
        -------
        dict
            The vocabulary, then the gains, the reference, the controller, the limits, scale, sigma_m, ``targets``,
            ``walk``, ``stability``, ``pushes`` (``point_foot`` and ``pinned``: the checks' summaries;
            ``weakest_within_limit``; ``frontier``: its summary), ``monte_carlo``, ``mfpt`` and ``mfpt_reference``,
            errors and times_s.
        """
        pushes = {"point_foot": None if self.push_point is None else self.push_point.summary(),
                  "pinned": None if self.push_pinned is None else self.push_pinned.summary(),
                  "recovered": {k: (None if c is None else int(c.recovered.sum())) for k, c in
                                (("point_foot", self.push_point), ("pinned", self.push_pinned))},
                  "walks": {k: (None if c is None else c.walks) for k, c in
                            (("point_foot", self.push_point), ("pinned", self.push_pinned))},
                  "weakest_within_limit": self.weakest_push,
                  "frontier": None if self.frontier is None else self.frontier.summary()}
        return self._summary({"gains": self.gains.to_dict(), "reference": self.reference.to_dict(),
                              "controller": {"robust_gain": self.controller.robust_gain,
                                             "torso_acceleration": self.controller.torso_acceleration},
                              "limits": {"grf_min_N": self.limits.grf_min, "mu": self.limits.mu,
                                         "torque_max_Nm": self.limits.torque_max},
                              "scale": self.scale, "sigma_m": self.sigma, "targets": self.targets,
                              "walk": self.walk, "stability": self.stability, "pushes": pushes,
                              "monte_carlo": self.monte_carlo, "mfpt": self.mfpt,
                              "mfpt_reference": self.mfpt_reference, "errors": self.errors,
                              "times_s": self.times_s})

    def report(self) -> str:
        """The verification for a person: the headline, one line per target, then the instruments' figures.

        Returns
        -------
        str
            Several lines.
        """
        lines = [f"{self.kind}: {self.status}: {self.message}"]
        for name, t in self.targets.items():
            mark = "met    " if t["met"] else "NOT met"
            lines.append(f"  [{mark}] {name}: {_fmt(t['value'], '.4g')} {t['sense']} {_fmt(t['threshold'], 'g')}"
                         f" -- {t['what']}; binds: {t['binds']}")
        w = self.walk
        if w.get("peak_torque_Nm"):
            lines.append(f"  walk: {w['status']}, peak |tau| {max(w['peak_torque_Nm']):.0f} N m, min F_y "
                         f"{w['min_grf_vertical_N']:.0f} N, friction needed {w['required_friction']:.3f}")
        f = self.stability.get("floquet", {})
        if "spectral_radius" in f:
            lines.append(f"  cycle: spectral radius {f['spectral_radius']:.4f}, GSN {_fmt(f.get('gsn'), '.4g')}; "
                         f"frozen-time margin {self.stability['frozen_margin_reference']:+.4g} 1/s")
        for label, c in (("point foot", self.push_point), ("pinned", self.push_pinned)):
            if c is not None:
                lines.append(f"  push check, {label}: {c.message}")
        wp = self.weakest_push
        if wp is not None:
            lines.append(f"  largest push within |tau| <= {self.limits.torque_max:g} N m at the weakest onset: "
                         f"{wp['push_Nm']:g} N m at {wp['onset_s']:g} s, sign {wp['sign']:+d} (above it: "
                         f"{wp['binding']})")
        if self.monte_carlo is not None:
            m = self.monte_carlo
            lines.append(f"  model error +-{100 * MC_SPREAD:g} %: {m['within_count']}/{m['walks']} within the "
                         f"limits ({m['survival']:.1%} completed)")
        for label, m in (("these gains", self.mfpt), ("reference", self.mfpt_reference)):
            if m is not None:
                e, g = m["within_limits"], m["falls_only"]
                lines.append(f"  MFPT at sigma {1000 * self.sigma:g} mm, {label}: {_fmt(e['estimate'])} "
                             f"[{_fmt(e['low'])}, {_fmt(e['high'])}] steps within the limits, {_fmt(g['estimate'])} "
                             f"counting falls only")
        for k, v in self.errors.items():
            lines.append(f"  error in {k}: {v}")
        lines.append(f"  wall time {self.wall_time_s:.1f} s: " + ", ".join(f"{k} {v:.1f}" for k, v in
                                                                         self.times_s.items()))
        return "\n".join(lines)


_UNITS = {"grf_min": "N", "friction": "N", "torque": "N m"}


def _ratio(a, b):
    """a / b of two MFPTs (inf allowed); None where undefined."""
    if a is None or b is None or b == 0 or (math.isinf(a) and math.isinf(b)):
        return None
    return math.inf if math.isinf(a) else (0.0 if math.isinf(b) else a / b)


def _walk_part(walker, gains: SurfaceGains, limits: Limits) -> dict:
    walk = walker.walk(WALK_STEPS, gains)
    s = walk.summary()
    margins = limits.walk_margins(walk)
    weight = float(walker.plant_params.total_mass * walker.plant_params.gravity)
    # as PushCheck.margins: the ground force's slack by the weight, the friction's and the torque's by their limit
    need = s.get("required_friction")
    frac = {"grf_min": margins["grf_min"] / weight,
            "friction": None if need is None else (limits.mu - need) / limits.mu,
            "torque": margins["torque"] / limits.torque_max}
    frac = {k: (v if v is not None and math.isfinite(v) else None) for k, v in frac.items()}
    ok = bool(walk.success) and all(v is not None and v >= 0 for v in frac.values())
    return {"status": walk.status, "message": walk.message, "steps": int(s.get("steps_completed", 0) or 0),
            "success": bool(walk.success), "peak_torque_Nm": s.get("peak_torque_Nm"),
            "min_grf_vertical_N": s.get("min_grf_vertical_N"), "required_friction": s.get("required_friction"),
            "margins": margins, "margins_fraction": frac, "within_limits": ok}


def verify_gains(gains: SurfaceGains, controller: ControllerOptions | None = None, limits: Limits = DEFAULT_LIMITS,
                 scale: str = "full", progress=None, reference=None, *, sigma: float = GROUND_SIGMA,
                 workers: int = 2) -> Verification:
    """Check ``gains`` against the robust tuning's targets with the independent instruments (a)-(e).

    Parameters
    ----------
    gains : SurfaceGains
        The gains (their F0 is the controller's robustness bound).
    controller : ControllerOptions, optional
        The controller's variant (default ``ControllerOptions()``: eq 25's torso acceleration).
    limits : Limits
        What every walk must stay within (default: F_y >= 0, mu 0.6, |tau| <= 600 N m).
    scale : {"full", "quick"}
        :data:`SCALES`: the issue's sizes (about 70 s on two shared cores), or a few onsets, 100 plants and 200 MFPT
        walks (seconds, for tests).
    progress : callable, optional
        A ``workbench.core.progress`` callback, at each instrument (``done`` of ``total`` phases).
    reference : SurfaceGains or Verification, optional
        The gains whose MFPT the ratio divides by, walked in this run with the same controller (default the
        paper's); or a ``Verification`` of the same scale, sigma, controller and limits, whose own MFPT is reused
        (a study verifying several sets against the paper's walks the paper's once). Equal to ``gains``: the same
        walks serve both.
    sigma : float
        The ground's roughness of the MFPT (m, > 0).
    workers : int
        Threads of the compiled walks.

    Returns
    -------
    Verification
        Every instrument's figures and the targets.

    Raises
    ------
    ParameterError
        A bad argument (named, with the value and the limit), or a reference verification made otherwise.
    """
    from workbench.stability.frozen import hurwitz_margin
    from workbench.stability.orbit import OrbitError, StepMap
    from workbench.walk.walker import Walker

    t_all = time.perf_counter()
    if not isinstance(gains, SurfaceGains):
        raise ParameterError(f"`gains` must be a SurfaceGains, got a {type(gains).__name__}")
    controller = ControllerOptions() if controller is None else controller
    if not isinstance(controller, ControllerOptions):
        raise ParameterError(f"`controller` must be a ControllerOptions, got a {type(controller).__name__}")
    if not isinstance(limits, Limits):
        raise ParameterError(f"`limits` must be a Limits, got a {type(limits).__name__}")
    check_choice("scale", scale, tuple(SCALES))
    sigma = check_real("sigma", sigma, 0.0, RISE_MAX / 4, lo_open=True, unit="m", limit="RISE_MAX / 4")
    workers = check_int("workers", workers, 1, 64)
    reused = None
    if reference is None:
        reference = SurfaceGains.paper()
    if isinstance(reference, Verification):
        same = (reference.scale == scale and reference.sigma == sigma and reference.controller == controller
                and reference.limits == limits)
        if not same:
            raise ParameterError(f"`reference` is a verification of scale {reference.scale!r}, sigma "
                                 f"{reference.sigma:g} m, {reference.controller}, {reference.limits}: it must match "
                                 f"scale {scale!r}, sigma {sigma:g} m, {controller}, {limits}")
        reused, reference = reference, reference.gains
    elif not isinstance(reference, SurfaceGains):
        raise ParameterError(f"`reference` must be a SurfaceGains or a Verification, got a "
                             f"{type(reference).__name__}")
    size = SCALES[scale]
    onsets = ONSETS if size["onsets"] is None else np.asarray(size["onsets"])
    magnitudes = MAGNITUDES if size["magnitudes"] is None else np.asarray(size["magnitudes"])
    errors: dict = {}
    times: dict = {}
    phase = 0

    def say(what: str) -> None:
        nonlocal phase
        phase += 1
        notify(progress, f"verify [{phase}/{_PHASES}] {what}", phase, _PHASES)

    # (a) the 120-step walk
    t0 = time.perf_counter()
    point = Walker(controller=controller)
    walk = _walk_part(point, gains, limits)
    times["walk"] = time.perf_counter() - t0
    say(f"{WALK_STEPS}-step walk: {walk['status']}, within the limits: {walk['within_limits']}")

    # (b) the stability figures
    t0 = time.perf_counter()
    stability = {"frozen_margin_reference": float(hurwitz_margin(gains, gait=point.gait,
                                                                 model=point.controller.model))}
    try:
        stability["floquet"] = StepMap(point).linearise(gains).summary()
    except (OrbitError, WorkbenchError) as err:
        stability["floquet"] = {"error": str(err).splitlines()[0]}
        errors["floquet"] = stability["floquet"]["error"]
    times["stability"] = time.perf_counter() - t0
    f = stability["floquet"]
    say("cycle: " + (f"spectral radius {f['spectral_radius']:.4f}" if "error" not in f else f["error"]))

    # (c) the pushes: the check, point foot and pinned, and the frontier
    t0 = time.perf_counter()
    pinned = Walker(options=SimOptions(pinned=True), controller=controller)
    checks = {}
    for key, w in (("push_point", point), ("push_pinned", pinned)):
        try:
            checks[key] = push_check(w, gains, onsets=onsets, signs=(1, -1), torque=PUSH_TORQUE,
                                     duration=PUSH_DURATION, limits=limits, workers=workers)
        except WorkbenchError as err:
            checks[key] = None
            errors[key] = str(err).splitlines()[0]
    times["push_check"] = time.perf_counter() - t0
    say("push check: " + "; ".join(f"{k[5:]} {'error' if c is None else f'{int(c.recovered.sum())}/{c.walks}'}"
                                   for k, c in checks.items()))
    t0 = time.perf_counter()
    try:
        frontier = push_frontier(point, gains, onsets=onsets, signs=(1, -1),
                                 torque_limits=np.union1d(TORQUE_LIMITS, [limits.torque_max]),
                                 magnitudes=magnitudes, limits=limits, duration=PUSH_DURATION, workers=workers)
    except WorkbenchError as err:
        frontier = None
        errors["frontier"] = str(err).splitlines()[0]
    times["push_frontier"] = time.perf_counter() - t0
    say("push frontier: " + (frontier.message if frontier is not None else errors["frontier"]))

    # (d) the model-error Monte Carlo
    t0 = time.perf_counter()
    engine = point.engine("compiled")
    run = None
    try:
        run = robustness_walks(engine, gains, DisturbanceModel(plant_spread=MC_SPREAD), size["plants"], MC_STEPS,
                               seed=MC_SEED, options=point.options, start="reference", samples=True,
                               workers=workers)
        within = run.within_limits(limits)
        binding = _binding_rows(run.statuses, run.min_grf_y, run.required_friction, run.peak_tau, limits)
        s = run.summary()
        monte_carlo = {"walks": run.walks, "steps": MC_STEPS, "seed": MC_SEED, "spread": MC_SPREAD,
                       "start": "reference", "survival": run.survival, "within_count": int(within.sum()),
                       "within_limits": float(within.mean()), "binding": _counts(binding),
                       "peak_tau_Nm": s.get("peak_tau_Nm"), "wall_time_s": run.wall_time_s}
    except WorkbenchError as err:
        monte_carlo = None
        errors["monte_carlo"] = str(err).splitlines()[0]
    times["monte_carlo"] = time.perf_counter() - t0
    say("model error: " + (f"{monte_carlo['within_count']}/{monte_carlo['walks']} within the limits"
                           if monte_carlo else errors["monte_carlo"]))

    # (e) the MFPT on random ground, these gains and the reference
    t0 = time.perf_counter()
    args = (engine, gains, point.options, limits, sigma, size["mfpt_walks"], size["mfpt_steps"], workers, None)
    mfpt_run = mfpt_ref_run = None
    try:
        mfpt, mfpt_run = _mfpt_within(*args)[:2]
    except WorkbenchError as err:
        mfpt = None
        errors["mfpt"] = str(err).splitlines()[0]
    times["mfpt"] = time.perf_counter() - t0
    say("MFPT, these gains: " + (_fmt(mfpt["within_limits"]["estimate"]) + " steps" if mfpt else errors["mfpt"]))
    t0 = time.perf_counter()
    if reused is not None:
        mfpt_ref = reused.mfpt
        if mfpt_ref is None:
            errors["mfpt_reference"] = reused.errors.get("mfpt", "the reference verification has no MFPT")
    elif reference == gains:
        mfpt_ref, mfpt_ref_run = mfpt, mfpt_run
    else:
        try:
            mfpt_ref, mfpt_ref_run = _mfpt_within(engine, reference, *args[2:])[:2]
        except WorkbenchError as err:
            mfpt_ref = None
            errors["mfpt_reference"] = str(err).splitlines()[0]
    times["mfpt_reference"] = time.perf_counter() - t0
    say("MFPT, reference: " + (_fmt(mfpt_ref["within_limits"]["estimate"]) + " steps" if mfpt_ref
                               else errors["mfpt_reference"]))
    times = {k: round(v, 3) for k, v in times.items()}
    return Verification(gains, reference, controller, limits, scale, sigma, walk, stability, checks["push_point"],
                        checks["push_pinned"], frontier, monte_carlo, mfpt, mfpt_ref, errors, times,
                        time.perf_counter() - t_all, run, mfpt_run, mfpt_ref_run)
