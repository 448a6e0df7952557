"""Robustness measured at speed: walks on plants off the model, on rough ground and under random pushes, drawn per
walk from a seeded :class:`DisturbanceModel` and walked on the compiled engine's lean path (``FastWalk.walk_many``:
one library for every plant, the plant's numbers a run-time input).

:func:`robustness_walks` gives a :class:`RobustnessRun`: a row per walk (status, detail, steps completed, peak
torques and the smallest vertical ground force when sampled, the plant's factors) and the mean first-passage time
(``workbench.analysis.mfpt``: the steps completed before a fall) with its interval, by survival of the censored
walks and, where asked, by Saglam and Byl's Markov chain on a mesh of the post-impact states reached.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass

import numpy as np

from workbench.analysis.mfpt import (
    CENSORED_STATUSES,
    MarkovMfpt,
    MfptEstimate,
    markov_mfpt,
    mfpt_estimate,
    transitions_from_walks,
)
from workbench.analysis.robustness import PERTURBED, perturbed_params
from workbench.core.errors import ParameterError
from workbench.core.progress import notify
from workbench.core.result import CompletedResult
from workbench.core.validate import MAX_STEPS, check_choice, check_int, check_real
from workbench.model.control import SurfaceGains
from workbench.model.params import BipedParams
from workbench.walk.options import (
    RISE_MAX,
    Disturbance,
    DriverOptions,
    Ground,
    PushParams,
    SimOptions,
    normal_rises,
)

__all__ = ["DisturbanceModel", "Draws", "RobustnessRun", "robustness_walks", "cycle_state", "START_SETTLE_STEPS"]

#: Undisturbed steps walked from the reference to reach the cycle a ``start="cycle"`` run starts from.
START_SETTLE_STEPS = 30
#: Walks per ``walk_many`` call (one progress report each).
_CHUNK = 2000


@dataclass(frozen=True)
class DisturbanceModel:
    """What each walk of a Monte Carlo meets, drawn per walk from one seed (:meth:`draw`).

    Parameters
    ----------
    plant_spread : float
        Each of the plant's nine masses, COM distances and central inertias (``robustness.PERTURBED``) times a
        factor uniform in [1 - spread, 1 + spread], independently, once per walk; the controller keeps its model.
        In [0, 0.5].
    ground_sigma : float
        Each foothold's rise over the last ~ N(0, sigma^2) (m; ``Ground.random``), from ``first_step`` on.
    push_sigma : float
        Each disturbed step's torso couple has magnitude |N(0, sigma^2)| (N m; 0: no pushes).
    push_probability : float
        The chance that a step (from ``first_step`` on) is pushed, in [0, 1].
    push_duration : float
        How long each couple acts (s); its onset is uniform over [0, T - duration] of the step.
    push_sign : {"both", "forward", "backward"}
        The couple's sign: either at random, or always forward (+, pitching the torso forward) or backward.
    first_step : int
        The first disturbed step (1-based).

    Raises
    ------
    ParameterError
        A value out of its range.

    Examples
    --------
    >>> m = DisturbanceModel(ground_sigma=0.005)
    >>> d = m.draw(walks=3, steps=4, seed=7, step_time=0.45)
    >>> len(d.disturbances), len(d.disturbances[0].ground.rise)
    (3, 4)
    >>> d.disturbances[1] == m.draw(walks=3, steps=4, seed=7, step_time=0.45).disturbances[1]   # seeded
    True
    """

    plant_spread: float = 0.0
    ground_sigma: float = 0.0
    push_sigma: float = 0.0
    push_probability: float = 1.0
    push_duration: float = 0.02
    push_sign: str = "both"
    first_step: int = 1

    def __post_init__(self) -> None:
        s = object.__setattr__
        s(self, "plant_spread", check_real("plant_spread", self.plant_spread, 0.0, 0.5))
        s(self, "ground_sigma", check_real("ground_sigma", self.ground_sigma, 0.0, RISE_MAX / 4, unit="m",
                                          limit="RISE_MAX / 4"))
        s(self, "push_sigma", check_real("push_sigma", self.push_sigma, 0.0, 1e5, unit="N m"))
        s(self, "push_probability", check_real("push_probability", self.push_probability, 0.0, 1.0))
        s(self, "push_duration", check_real("push_duration", self.push_duration, 0.0, 1.0, lo_open=True, unit="s"))
        check_choice("push_sign", self.push_sign, ("both", "forward", "backward"))
        s(self, "first_step", check_int("first_step", self.first_step, 1, MAX_STEPS, limit="MAX_STEPS"))

    @property
    def label(self) -> str:
        """A short description: the spread, the ground's sigma and the pushes'."""
        parts = []
        if self.plant_spread:
            parts.append(f"plants +-{100 * self.plant_spread:g} %")
        if self.ground_sigma:
            parts.append(f"ground sigma {1000 * self.ground_sigma:g} mm")
        if self.push_sigma and self.push_probability:
            parts.append(f"pushes sigma {self.push_sigma:g} N m ({self.push_sign}, p {self.push_probability:g})")
        return ", ".join(parts) or "undisturbed"

    def draw(self, walks: int, steps: int, seed: int, step_time: float, model: BipedParams | None = None) -> Draws:
        """The disturbances of ``walks`` walks of ``steps`` steps, from ``seed`` (the same seed, the same walks).

        The plants, the ground and the pushes come from three independent streams of the seed
        (``numpy.random.SeedSequence.spawn``), so the plants drawn do not change when the pushes are switched on.

        Parameters
        ----------
        walks : int
            How many walks (>= 1).
        steps : int
            Steps per walk.
        seed : int
            The seed (>= 0).
        step_time : float
            The gait's step time T (s): the pushes' onsets are uniform over [0, T - duration].
        model : BipedParams, optional
            The nominal plant the factors multiply (default Table I).

        Returns
        -------
        Draws
            Per walk: the factors, the plant and the ``Disturbance``.
        """
        walks = check_int("walks", walks, 1, 10**7)
        steps = check_int("steps", steps, 1, MAX_STEPS, limit="MAX_STEPS")
        seed = check_int("seed", seed, 0)
        step_time = check_real("step_time", step_time, 0.0, lo_open=True, unit="s")
        model = model or BipedParams.paper()
        plant_rng, ground_rng, push_rng = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(3))
        s = self.plant_spread
        factors = plant_rng.uniform(1.0 - s, 1.0 + s, (walks, len(PERTURBED))) if s else np.ones((walks, 9))
        plants = [perturbed_params(model, f) for f in factors] if s else [model] * walks
        first = min(self.first_step, steps + 1)
        n_dist = steps - first + 1
        rises = np.zeros((walks, steps))
        if self.ground_sigma and n_dist > 0:
            rises[:, first - 1:] = normal_rises(ground_rng, self.ground_sigma, (walks, n_dist))
        pushed = np.zeros((walks, steps), dtype=bool)
        torque = np.zeros((walks, steps))
        onset = np.zeros((walks, steps))
        if self.push_sigma and self.push_probability and n_dist > 0:
            pushed[:, first - 1:] = push_rng.uniform(size=(walks, n_dist)) < self.push_probability
            mag = np.abs(push_rng.normal(0.0, self.push_sigma, (walks, steps)))
            sign = {"forward": np.ones((walks, steps)), "backward": -np.ones((walks, steps)),
                    "both": push_rng.choice([-1.0, 1.0], (walks, steps))}[self.push_sign]
            torque = np.where(pushed, sign * mag, 0.0)
            onset = push_rng.uniform(0.0, max(step_time - self.push_duration, 0.0), (walks, steps))
        disturbances = []
        for i in range(walks):
            pushes = tuple(PushParams(torque=float(torque[i, k]), duration=self.push_duration, step=k + 1,
                                      start=float(onset[i, k])) for k in np.flatnonzero(pushed[i]))
            disturbances.append(Disturbance(pushes, Ground(tuple(rises[i])) if self.ground_sigma else Ground()))
        return Draws(factors, plants, disturbances, rises, torque)


@dataclass(frozen=True)
class Draws:
    """The per-walk draws of a :class:`DisturbanceModel` (``DisturbanceModel.draw``).

    Attributes
    ----------
    factors : numpy.ndarray
        (n, 9) the plant's multipliers (columns ``robustness.PERTURBED``).
    plants : list of BipedParams
        Each walk's plant.
    disturbances : list of Disturbance
        Each walk's couples and ground.
    rises : numpy.ndarray
        (n, steps) each foothold's rise (m).
    torques : numpy.ndarray
        (n, steps) each step's couple (N m; 0 where none).
    """

    factors: np.ndarray
    plants: list
    disturbances: list
    rises: np.ndarray
    torques: np.ndarray


@dataclass
class RobustnessRun(CompletedResult):
    """The walks of :func:`robustness_walks`, a row per walk, and their mean first-passage time.

    Attributes
    ----------
    statuses, details : numpy.ndarray
        (n,) how each walk ended (``workbench.core.verdict``).
    steps_completed : numpy.ndarray
        (n,) touchdowns made.
    peak_tau : numpy.ndarray
        (n, 4) the largest |tau| per joint (N m); NaN without samples.
    min_grf_y : numpy.ndarray
        (n,) the smallest vertical ground force (N); NaN without samples.
    factors : numpy.ndarray
        (n, 9) the plants' multipliers.
    steps : int
        Steps requested per walk.
    disturbance : DisturbanceModel
        What the walks met.
    seed : int
        The seed of the draws.
    start : str
        ``"cycle"`` (from the settled undisturbed cycle's post-impact state) or ``"reference"`` (the reference at
        t = 0).
    gains : SurfaceGains
        The gains walked.
    options : SimOptions
        The walks' options.
    mfpt : MfptEstimate
        Steps completed before a fall, under a constant hazard, with its interval (``analysis.mfpt``).
    markov : MarkovMfpt or None
        The Markov chain's estimate on a mesh of the post-impact states (only with ``markov_cells``).
    wall_time_s : float
        Seconds.
    walk_time_s : float
        Seconds inside ``walk_many`` (the walks themselves).
    required_friction : numpy.ndarray or None
        (n,) max |F_x| / F_y over each walk's samples (NaN without samples or where F_y never exceeds 1e-9 N);
        None for a run built without it.
    """

    statuses: np.ndarray
    details: np.ndarray
    steps_completed: np.ndarray
    peak_tau: np.ndarray
    min_grf_y: np.ndarray
    factors: np.ndarray
    steps: int
    disturbance: DisturbanceModel
    seed: int
    start: str
    gains: SurfaceGains
    options: SimOptions
    mfpt: MfptEstimate
    markov: MarkovMfpt | None
    wall_time_s: float
    walk_time_s: float
    required_friction: np.ndarray | None = None

    kind = "robustness walks"

    @property
    def walks(self) -> int:
        """How many walks."""
        return int(self.statuses.size)

    @property
    def survival(self) -> float:
        """The fraction that walked every step."""
        return float(np.mean(self.statuses == "completed"))

    @property
    def walks_per_second(self) -> float:
        """Walks per second inside ``walk_many``."""
        return self.walks / self.walk_time_s if self.walk_time_s > 0 else math.nan

    def counts(self) -> dict:
        """How many walks ended each way, by ``status/detail``, most frequent first.

        Returns
        -------
        dict
            ``"completed"`` or ``"status/detail"`` -> count.
        """
        keys = np.array([s if s == "completed" else f"{s}/{d}" for s, d in zip(self.statuses, self.details)])
        values, n = np.unique(keys, return_counts=True)
        return {str(v): int(c) for v, c in sorted(zip(values, n), key=lambda p: -p[1])}

    def within_torque(self, limit: float) -> np.ndarray:
        """Which walks completed with every joint's |tau| within ``limit`` (needs samples).

        Parameters
        ----------
        limit : float
            The actuators' limit (N m).

        Returns
        -------
        numpy.ndarray
            (n,) bool.
        """
        return (self.statuses == "completed") & np.all(self.peak_tau <= limit, axis=1)

    def within_limits(self, limits) -> np.ndarray:
        """Which walks completed within ``limits`` at every sample, as ``Limits.within_batch`` judges a batch.

        Parameters
        ----------
        limits : Limits
            The ground force, friction and torque limits (``workbench.walk.limits``).

        Returns
        -------
        numpy.ndarray
            (n,) bool: completed, min F_y >= grf_min, friction needed <= mu and every peak |tau| <= torque_max.

        Raises
        ------
        ParameterError
            The run was walked without samples (no peak torques, ground forces or friction).
        """
        if self.required_friction is None or not np.isfinite(self.peak_tau).any():
            raise ParameterError("the run has no samples: walk it with robustness_walks(..., samples=True)")
        with np.errstate(invalid="ignore"):
            return ((self.statuses == "completed") & (self.min_grf_y >= limits.grf_min)
                    & (np.nan_to_num(self.required_friction, nan=np.inf) <= limits.mu)
                    & (self.peak_tau.max(axis=1) <= limits.torque_max))

    @property
    def message(self) -> str:
        """One line: walks, what they met, survival and the MFPT with its interval."""
        m = self.mfpt
        hi = "inf" if math.isinf(m.mfpt_high) else f"{m.mfpt_high:.3g}"
        est = "inf" if math.isinf(m.mfpt) else f"{m.mfpt:.3g}"
        return (f"{self.walks} walks of {self.steps} steps ({self.disturbance.label}): {self.survival:.1%} walk every "
                f"step; MFPT {est} steps [{m.mfpt_low:.3g}, {hi}] ({100 * m.confidence:g} %, {m.falls} falls)")

    def summary(self) -> dict:
        """The run's figures, for strict JSON.

        Returns
        -------
        dict
            The vocabulary, then walks, steps, seed, start, the disturbance model, survival, counts, the MFPT
            (estimate, interval, hazard, falls, restricted mean, the constant-hazard check), the Markov estimate
            (when made), the peak torques' quantiles (when sampled) and walks_per_second.
        """
        m = self.mfpt
        out = {"walks": self.walks, "steps": int(self.steps), "seed": int(self.seed), "start": self.start,
               "disturbance": asdict(self.disturbance), "gains": self.gains.to_dict(),
               "survival": self.survival, "counts": self.counts(),
               "mfpt": {"estimate": m.mfpt, "low": m.mfpt_low, "high": m.mfpt_high, "confidence": m.confidence,
                        "interval": m.interval, "hazard": m.hazard, "falls": m.falls,
                        "restricted_mean": m.restricted_mean, "hazard_early": m.hazard_early,
                        "hazard_late": m.hazard_late, "constant_hazard_p": m.check_p,
                        "constant_hazard": m.constant_hazard},
               "walks_per_second": self.walks_per_second}
        if self.markov is not None:
            ch = self.markov.chain
            out["markov"] = {"mfpt": float(ch.mfpt_start), "lambda2": float(ch.lambda2),
                             "byl_tedrake_mfpt": float(ch.byl_tedrake_mfpt), "cells": int(len(self.markov.mesh))}
        tau = np.max(self.peak_tau, axis=1)
        if np.isfinite(tau).any():
            done = self.statuses == "completed"
            out["peak_tau_Nm"] = {q: float(np.nanquantile(tau[done], v)) if done.any() else None
                                  for q, v in (("median", 0.5), ("p95", 0.95), ("max", 1.0))}
            out["within_600Nm"] = float(np.mean(self.within_torque(600.0)))
        return self._summary(out)


def cycle_state(engine, gains: SurfaceGains, options: SimOptions, settle: int = START_SETTLE_STEPS) -> np.ndarray:
    """The post-impact state of the settled undisturbed cycle: the end of ``settle`` steps from the reference.

    Parameters
    ----------
    engine : FastWalk
        The compiled walk (its plant and model).
    gains : SurfaceGains
        The gains.
    options : SimOptions
        The walk's options.
    settle : int
        Steps walked.

    Returns
    -------
    numpy.ndarray
        (10,) the state after the last touchdown.

    Raises
    ------
    ParameterError
        The undisturbed walk does not complete ``settle`` steps: there is no cycle to start from.
    """
    batch = engine.walk_many(gains, settle, options=options)
    if not batch.success[0]:
        raise ParameterError(f"the undisturbed walk does not complete {settle} steps ({batch.row(0)['message']}): "
                             "no cycle to start from; use start='reference'")
    return batch.x_end[0].copy()


def robustness_walks(engine, gains: SurfaceGains | None = None, disturbance: DisturbanceModel | None = None,
                     walks: int = 1000, steps: int = 50, seed: int = 0, *, options: SimOptions | None = None,
                     start: str = "cycle", samples: bool = False, markov_cells: int = 0, workers: int = 2,
                     progress=None) -> RobustnessRun:
    """Walk ``walks`` seeded walks, each meeting its own draw of ``disturbance``, and estimate the MFPT.

    Parameters
    ----------
    engine : FastWalk
        The compiled walk of the nominal plant and the controller (``Walker.engine("compiled")``): its library
        walks every plant drawn.
    gains : SurfaceGains, optional
        The gains (default: the paper's).
    disturbance : DisturbanceModel, optional
        What each walk meets (default: nothing).
    walks : int
        How many walks.
    steps : int
        Steps per walk: walks that complete them are censored at ``steps`` in the MFPT.
    seed : int
        The draws' seed.
    options : SimOptions, optional
        The walks' options (default ``SimOptions()``: a point foot).
    start : {"cycle", "reference"}
        Where each walk starts: the nominal plant's settled cycle (its post-impact state after
        ``START_SETTLE_STEPS`` undisturbed steps), or the reference at t = 0 (as ``model_error_monte_carlo``).
    samples : bool
        Sample the walks (peak torques, smallest ground force; about a fifth slower).
    markov_cells : int
        With > 0, also the Markov chain's MFPT on a k-means mesh of that many cells of the post-impact states.
    workers : int
        Threads of ``walk_many`` (the C driver runs without the GIL).
    progress : callable, optional
        A ``workbench.core.progress`` callback after each chunk of walks.

    Returns
    -------
    RobustnessRun
        A row per walk and the MFPT.

    Raises
    ------
    ParameterError
        A value out of range, or no cycle to start from.
    """
    t0 = time.perf_counter()
    gains = gains or SurfaceGains.paper()
    disturbance = disturbance or DisturbanceModel()
    options = options or SimOptions()
    if not isinstance(disturbance, DisturbanceModel):
        raise ParameterError(f"`disturbance` must be a DisturbanceModel, got a {type(disturbance).__name__}")
    check_choice("start", start, ("cycle", "reference"))
    markov_cells = check_int("markov_cells", markov_cells, 0, 2000)
    x0 = cycle_state(engine, gains, options) if start == "cycle" else engine.x_reference.copy()
    draws = disturbance.draw(walks, steps, seed, engine.step_time, engine.plant.params)
    walks = len(draws.plants)
    status = np.empty(walks, dtype=object)
    detail = np.empty(walks, dtype=object)
    done = np.zeros(walks, dtype=int)
    peak = np.full((walks, 4), np.nan)
    fy = np.full(walks, np.nan)
    friction = np.full(walks, np.nan)
    x_post = np.full((walks, steps, 10), np.nan) if markov_cells else None
    driver = DriverOptions(samples=samples)
    walk_time = 0.0
    same = disturbance.plant_spread == 0  # every walk on the engine's own plant
    for lo in range(0, walks, _CHUNK):
        hi = min(lo + _CHUNK, walks)
        b = engine.walk_many(gains, steps, x0, options=options, driver=driver,
                             disturbance=draws.disturbances[lo:hi],
                             plants=None if same else draws.plants[lo:hi], post_impact=bool(markov_cells),
                             workers=workers)
        walk_time += b.wall_time
        status[lo:hi], detail[lo:hi], done[lo:hi] = b.status, b.detail, b.steps_completed
        peak[lo:hi], fy[lo:hi], friction[lo:hi] = b.peak_tau, b.min_grf_y, b.required_friction
        if x_post is not None:
            x_post[lo:hi] = b.x_post
        notify(progress, f"{hi}/{walks} walks ({np.mean(status[:hi] == 'completed'):.1%} walked every step)", hi,
               walks)
    # a diverged walk (an integrator stop) is censored at the steps it made, not a fall: mfpt.CENSORED_STATUSES
    fell = ~np.isin(status.astype(str), sorted(CENSORED_STATUSES))
    estimate = mfpt_estimate(done, fell)
    chain = None
    if markov_cells:
        tr = transitions_from_walks(x_post, status, np.broadcast_to(x0, (walks, 10)))
        chain = markov_mfpt(tr.pre, tr.post, start=tr.start, cells=markov_cells, seed=seed)
    return RobustnessRun(status, detail, done, peak, fy, draws.factors, steps, disturbance, seed, start, gains,
                         options, estimate, chain, time.perf_counter() - t0, walk_time, friction)
