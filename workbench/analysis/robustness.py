"""Robustness sweeps built on ``Walker``: the push envelope over the push's onset, and a model-error Monte Carlo.

A stopgap until the sweep API (another issue) exists; both are plain loops over ``Walker.walk``.

- :func:`push_envelope`: for each onset of the push within its step, the largest torso couple the walk recovers from
  (``reproduce.largest_recovered_push``: bisection on the magnitude; "recovered" as ``reproduce.recovery``).
- :func:`model_error_monte_carlo`: seeded plants whose masses, COM distances and central inertias are off by up to
  ``spread`` (uniform, each independently) while the controller keeps the nominal model; the fraction that walks
  the requested steps and the shift of the limit cycle's mean torso angle, one ``Walker.walk`` per plant (with the
  time series; the compiled engine's one library walks every plant, its numbers a run-time input). For thousands of
  plants without time series, ``workbench.analysis.montecarlo.robustness_walks`` walks them in batches.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import numpy as np

from workbench.analysis.push import largest_recovered_push, per_step_torso_mean
from workbench.core.errors import ParameterError
from workbench.core.progress import notify
from workbench.core.result import CompletedResult
from workbench.core.validate import check_int, check_real
from workbench.model.control import SurfaceGains
from workbench.model.params import LINKS, PERTURBED, BipedParams, perturbed_params
from workbench.walk.options import PushParams, SimOptions

__all__ = ["LINKS", "PERTURBED", "PushEnvelope", "push_envelope", "limit_cycle_torso_deg", "perturbed_params",
           "MonteCarlo", "model_error_monte_carlo"]

# LINKS, PERTURBED and perturbed_params live in workbench.model.params (the robust tuner draws plants too) and are
# re-exported here, where the Monte Carlo has always named them.


def limit_cycle_torso_deg(walker, gains: SurfaceGains | None = None, steps: int = 20) -> float:
    """The mean torso angle (deg) of the last of ``steps`` undisturbed steps: the limit cycle's, once settled.

    Parameters
    ----------
    walker : Walker
        The plant, controller and options.
    gains : SurfaceGains, optional
        The gains (default: the paper's).
    steps : int, optional
        Steps walked (default 20: the paper's walk settles to 1e-4 deg in about 20).

    Returns
    -------
    float
        The mean q0 of the last step (deg); NaN when the walk fails.
    """
    r = walker.walk(steps, gains or SurfaceGains.paper())
    return float(per_step_torso_mean(r)[-1]) if r.success else math.nan


@dataclass
class PushEnvelope(CompletedResult):
    """The largest recovered push per onset (``push_envelope``; a ``workbench.core.result.Result`` whose ``status``
    is ``"completed"``: every onset searched).

    Attributes
    ----------
    onsets : numpy.ndarray
        (n,) when the push starts after the start of its step (s).
    torque : numpy.ndarray
        (n,) the largest couple recovered from (N m), to ``resolution``; 0 when not even the smallest is.
    walks : numpy.ndarray
        (n,) walks simulated per onset.
    push : PushParams
        The push searched (its torque is the first guess; duration and step as used).
    pinned : bool
        Whether the stance foot was held down (``SimOptions.pinned``).
    limit_deg : float
        The undisturbed limit cycle's mean torso angle (deg) the recovery is judged against.
    wall_time_s : float
        Wall time.
    """

    onsets: np.ndarray
    torque: np.ndarray
    walks: np.ndarray
    push: PushParams
    pinned: bool
    limit_deg: float
    wall_time_s: float

    kind = "push envelope"

    @property
    def message(self) -> str:
        """One line: the onsets searched, the range of the largest recovered couples and the walks it took."""
        return (f"largest recovered {1000 * self.push.duration:.0f} ms push {self.torque.min():.0f} to "
                f"{self.torque.max():.0f} N m over {self.onsets.size} onset(s) of step {self.push.step} "
                f"({'pinned' if self.pinned else 'point'} foot, {int(self.walks.sum())} walks)")

    def summary(self) -> dict:
        """The envelope, for strict JSON.

        Returns
        -------
        dict
            The vocabulary, then onsets_s, torque_Nm, walks (per onset), the push (duration_s, step), pinned and
            limit_deg.
        """
        return self._summary({"onsets_s": self.onsets, "torque_Nm": self.torque, "walks": self.walks,
                              "push": {"duration_s": self.push.duration, "step": self.push.step},
                              "pinned": bool(self.pinned), "limit_deg": self.limit_deg})


def push_envelope(walker, gains: SurfaceGains, onsets, push: PushParams | None = None, limit_deg: float | None = None,
                  settle_steps: int = 14, resolution: float = 10.0, upper: float = 20000.0,
                  progress=None) -> PushEnvelope:
    """The largest torso couple the walk recovers from, for each onset of the push within its step.

    Parameters
    ----------
    walker : Walker
        The walker; its options decide pinned or point foot.
    gains : SurfaceGains
        The controller's gains, with the bound F0 it is told.
    onsets : array_like
        Push onsets after the start of the push's step (s, >= 0).
    push : PushParams, optional
        Duration and step of the push, and its torque as the first guess of each search (default: the paper's).
    limit_deg : float, optional
        The undisturbed limit cycle's mean torso angle (deg); default :func:`limit_cycle_torso_deg` with ``gains``.
    settle_steps : int, optional
        Each trial walks ``push.step + settle_steps`` steps.
    resolution : float, optional
        Bisection stops when the bracket is narrower than this (N m).
    upper : float, optional
        The search gives up doubling here (N m).
    progress : callable, optional
        A ``workbench.core.progress`` callback, after each onset.

    Returns
    -------
    PushEnvelope
        One largest recovered torque per onset.
    """
    push = push or PushParams.paper()
    onsets = np.asarray(onsets, dtype=float).ravel()
    if onsets.size == 0 or not np.all(np.isfinite(onsets) & (onsets >= 0)):
        raise ParameterError("`onsets` must be one or more finite times >= 0 (s after the start of the push's step)")
    t0 = time.perf_counter()
    if limit_deg is None:
        limit_deg = limit_cycle_torso_deg(walker, gains)
    torque, walks = np.zeros(onsets.size), np.zeros(onsets.size, dtype=int)
    for k, start in enumerate(onsets):
        torque[k], walks[k] = largest_recovered_push(walker, gains, limit_deg, replace(push, start=float(start)),
                                                     settle_steps, resolution, upper)
        notify(progress, f"push onset {start:.3f} s: {torque[k]:.0f} N m recovered ({walks[k]} walks)", k + 1,
               onsets.size)
    return PushEnvelope(onsets, torque, walks, push, walker.options.pinned, float(limit_deg),
                        time.perf_counter() - t0)




@dataclass
class MonteCarlo(CompletedResult):
    """The outcome of :func:`model_error_monte_carlo`, one row per sampled plant (a ``workbench.core.result.Result``
    whose ``status`` is ``"completed"``: every plant walked, however its walk ended; ``statuses`` has each walk's).

    Attributes
    ----------
    factors : numpy.ndarray
        (n, 9) the multipliers of each plant (columns ``PERTURBED``).
    statuses : numpy.ndarray
        (n,) str: how each walk ended.
    steps_completed : numpy.ndarray
        (n,) int.
    torso_shift_deg : numpy.ndarray
        (n,) mean torso angle of the last step minus the nominal limit cycle's (deg); NaN where the walk failed.
    steps : int
        Steps requested per walk.
    nominal_deg : float
        The nominal plant's limit-cycle mean torso angle (deg).
    spread : float
        The relative spread of the factors.
    seed : int
        The random seed.
    wall_time_s : float
        Wall time.
    """

    factors: np.ndarray
    statuses: np.ndarray
    steps_completed: np.ndarray
    torso_shift_deg: np.ndarray
    steps: int
    nominal_deg: float
    spread: float
    seed: int
    wall_time_s: float

    kind = "model-error Monte Carlo"

    @property
    def message(self) -> str:
        """One line: the plants, the fraction that walked, how the walks ended."""
        return (f"{self.statuses.size} plants off the model by up to {100 * self.spread:g} %: "
                f"{self.walked_fraction:.0%} walk {self.steps} steps; {self.counts()}")

    def summary(self) -> dict:
        """The sample's figures, for strict JSON.

        Returns
        -------
        dict
            The vocabulary, then plants, steps, spread, seed, walked_fraction, counts (status -> walks),
            nominal_deg and the torso shift (deg) of the walks that completed: torso_shift_deg_mean, _min, _max.
        """
        shift = self.torso_shift_deg[np.isfinite(self.torso_shift_deg)]
        return self._summary({"plants": int(self.statuses.size), "steps": int(self.steps), "spread": self.spread,
                              "seed": int(self.seed), "walked_fraction": self.walked_fraction,
                              "counts": self.counts(), "nominal_deg": self.nominal_deg,
                              "torso_shift_deg_mean": float(shift.mean()) if shift.size else None,
                              "torso_shift_deg_min": float(shift.min()) if shift.size else None,
                              "torso_shift_deg_max": float(shift.max()) if shift.size else None})

    def factor(self, name: str) -> np.ndarray:
        """One column of :attr:`factors` by its name in ``PERTURBED`` (e.g. ``"m_torso"``).

        Parameters
        ----------
        name : str
            The quantity.

        Returns
        -------
        numpy.ndarray
            (n,) its multipliers.
        """
        if name not in PERTURBED:
            raise ParameterError(f"`name`={name!r} must be one of {list(PERTURBED)}")
        return self.factors[:, PERTURBED.index(name)]

    @property
    def walked_fraction(self) -> float:
        """The fraction of the plants that walked all ``steps`` steps."""
        return float(np.mean(self.statuses == "completed")) if self.statuses.size else math.nan

    def counts(self) -> dict:
        """How many walks ended each way.

        Returns
        -------
        dict
            Status -> count, most frequent first.
        """
        values, n = np.unique(self.statuses.astype(str), return_counts=True)
        return {str(v): int(c) for v, c in sorted(zip(values, n), key=lambda p: -p[1])}


def model_error_monte_carlo(samples: int, steps: int = 20, spread: float = 0.10, seed: int = 0,
                            gains: SurfaceGains | None = None, options: SimOptions | None = None,
                            model: BipedParams | None = None, progress=None) -> MonteCarlo:
    """Walk ``samples`` seeded plants off the controller's model by up to ``spread`` in mass, COM and inertia.

    Each of the nine factors (``PERTURBED``) is drawn uniformly in [1 - spread, 1 + spread], independently; the
    controller keeps ``model`` (``Walker(plant=perturbed, model=model)``).

    Parameters
    ----------
    samples : int
        How many plants (>= 1).
    steps : int, optional
        Steps per walk (default 20).
    spread : float, optional
        The relative spread, in [0, 0.5] (default 0.10: +-10 %).
    seed : int, optional
        Seed of ``numpy.random.default_rng`` (default 0).
    gains : SurfaceGains, optional
        The gains (default: the paper's).
    options : SimOptions, optional
        The walks' options (default ``SimOptions()``: the compiled engine).
    model : BipedParams, optional
        The controller's model and the nominal plant (default: Table I).
    progress : callable, optional
        A ``workbench.core.progress`` callback, after each walk.

    Returns
    -------
    MonteCarlo
        Factors, statuses and torso-angle shifts.
    """
    from workbench.walk.walker import Walker

    samples = check_int("samples", samples, 1, 100_000)
    spread = check_real("spread", spread, 0.0, 0.5)
    options = options or SimOptions()
    model = model or BipedParams.paper()
    gains = gains or SurfaceGains.paper()
    t0 = time.perf_counter()
    nominal = limit_cycle_torso_deg(Walker(model, options=options), gains, steps)
    rng = np.random.default_rng(seed)
    factors = rng.uniform(1.0 - spread, 1.0 + spread, (samples, len(PERTURBED)))
    status, done, shift = [], np.zeros(samples, dtype=int), np.full(samples, np.nan)
    for k, f in enumerate(factors):
        r = Walker(perturbed_params(model, f), model=model, options=options).walk(steps, gains)
        status.append(r.status)
        done[k] = r.steps_completed
        if r.success:
            shift[k] = float(per_step_torso_mean(r)[-1]) - nominal
        notify(progress, f"plant {k + 1}/{samples}: {r.status}", k + 1, samples)
    return MonteCarlo(factors, np.array(status, dtype=object), done, shift, steps, nominal, spread, seed,
                      time.perf_counter() - t0)
