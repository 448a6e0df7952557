"""Walk-based maps of gain space (``workbench.stability.atlas`` re-exports them): walk outcomes, Floquet spectral radii.

- :func:`walk_outcomes`: how a short walk ends for each gain set (the compiled engine without time series,
  ``DriverOptions(samples=False)``, one C call per walk), with walks per second.
- :func:`spectral_radii`: the walking cycle's spectral radius (``poincare.floquet``) per gain set, NaN where there
  is no cycle; each costs a settling walk and 21 one-step walks, so use a coarser grid than the margin's.
- :func:`compare_criteria`: how the regions of the frozen-time margin, the walk outcome and the spectral radius
  overlap on a slice.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from workbench.core.errors import SingularMatrixError, WorkbenchError
from workbench.core.progress import notify
from workbench.core.result import CompletedResult
from workbench.core.verdict import STATUSES
from workbench.model.control import SurfaceGains
from workbench.walk.options import DriverOptions, PushParams, SimOptions

__all__ = ["OUTCOMES", "WalkOutcomes", "walk_outcomes", "spectral_radii", "compare_criteria"]

#: How a walk of :func:`walk_outcomes` can end: the walk statuses, then ``singular_M`` (det M of eq 31 crosses zero
#: along the gait, or M is too ill-conditioned: the controller refuses the gains before walking).
OUTCOMES = (*STATUSES, "singular_M")


def _gain_rows(gains) -> list:
    """``SurfaceGains`` from a (K, 21) matrix or a sequence of ``SurfaceGains``."""
    if isinstance(gains, SurfaceGains):
        return [gains]
    if isinstance(gains, (list, tuple)) and all(isinstance(g, SurfaceGains) for g in gains):
        return list(gains)
    return [SurfaceGains.from_vector(g, check_sign=False) for g in np.atleast_2d(np.asarray(gains, dtype=float))]


@dataclass
class WalkOutcomes(CompletedResult):
    """How the walks of :func:`walk_outcomes` ended, one entry per gain set (a ``workbench.core.result.Result``
    whose ``status`` is ``"completed"``: every gain set classified; ``statuses`` has each walk's outcome).

    Attributes
    ----------
    statuses : numpy.ndarray
        (K,) str: a key of ``OUTCOMES``.
    details : numpy.ndarray
        (K,) str: the walk's ``detail`` ('' for completed and singular_M).
    steps_completed : numpy.ndarray
        (K,) int.
    steps : int
        Steps requested per walk.
    wall_time_s : float
        Wall time of all the walks (checks of M included).
    engine : str
        "compiled" or "cvodes" (no C compiler).
    """

    statuses: np.ndarray
    details: np.ndarray
    steps_completed: np.ndarray
    steps: int
    wall_time_s: float
    engine: str

    kind = "walk outcomes"

    @property
    def walks_per_second(self) -> float:
        """Walks classified per second of wall time."""
        return self.statuses.size / self.wall_time_s if self.wall_time_s > 0 else float("nan")

    @property
    def message(self) -> str:
        """One line: the walks, their rate and how they ended."""
        return (f"{self.statuses.size} {self.steps}-step walks ({self.engine}, {self.walks_per_second:.0f} walks/s): "
                f"{self.counts()}")

    def summary(self) -> dict:
        """The outcomes' counts, for strict JSON.

        Returns
        -------
        dict
            The vocabulary, then walks, steps, engine, walks_per_second and counts (outcome -> walks).
        """
        return self._summary({"walks": int(self.statuses.size), "steps": int(self.steps), "engine": self.engine,
                              "walks_per_second": self.walks_per_second, "counts": self.counts()})

    def codes(self) -> np.ndarray:
        """Each status as its index in ``OUTCOMES`` (for a categorical colour map).

        Returns
        -------
        numpy.ndarray
            (K,) int.
        """
        return np.array([OUTCOMES.index(s) for s in self.statuses], dtype=int)

    def counts(self) -> dict:
        """How many walks ended each way (only the outcomes that occur, in ``OUTCOMES`` order).

        Returns
        -------
        dict
            Outcome -> count.
        """
        return {o: int(np.sum(self.statuses == o)) for o in OUTCOMES if np.any(self.statuses == o)}


def walk_outcomes(gains, steps: int = 10, walker=None, options: SimOptions | None = None,
                  push: PushParams | None = None, progress=None) -> WalkOutcomes:
    """Walk each gain set ``steps`` steps and record how it ended (a map of walking in gain space).

    The compiled engine without time series (``DriverOptions(samples=False)``: per-step data and the verdict only), one
    C call per walk; without a C compiler ``walker.walk`` (CVODES). M of eq 31 is checked first
    (``Controller.check_gains``, once per distinct alpha0): gains it refuses are ``singular_M``, not walked.

    Parameters
    ----------
    gains : array_like or sequence of SurfaceGains
        (K, 21) packed gain vectors, or ``SurfaceGains``.
    steps : int, optional
        Steps per walk (default 10).
    walker : Walker, optional
        The plant and controller (default ``Walker()``).
    options : SimOptions, optional
        The walks' options (default the walker's).
    push : PushParams, optional
        A push in every walk.
    progress : callable, optional
        A ``workbench.core.progress`` callback, every 1000 walks.

    Returns
    -------
    WalkOutcomes
        Status, detail and steps per gain set, and the time.
    """
    from workbench.walk.compiled.fastwalk import FastWalk, FastWalkUnavailable
    from workbench.walk.walker import Walker

    walker = walker or Walker()
    opt = options or walker.options
    rows = _gain_rows(gains)
    fast = None
    if opt.method == "compiled" and not walker.passive:
        try:
            fast = FastWalk(walker.plant, walker.controller)
        except FastWalkUnavailable:
            fast = None
    driver = DriverOptions(samples=False)
    checked: dict = {}
    status, detail, done = [], [], []
    t0 = time.perf_counter()
    for k, g in enumerate(rows):
        if g.alpha0 not in checked:
            try:
                walker.check_gains(g)  # remembered: the walk below does not check it again
                checked[g.alpha0] = True
            except SingularMatrixError:
                checked[g.alpha0] = False
        if not checked[g.alpha0]:
            status.append("singular_M")
            detail.append("")
            done.append(0)
            continue
        r = (fast.walk(g, steps, None, push, opt, driver) if fast is not None
             else walker.walk(steps, g, push, options=opt))
        status.append(r.status)
        detail.append(r.detail)
        done.append(r.steps_completed)
        if (k + 1) % 1000 == 0:
            notify(progress, f"walk outcomes: {k + 1}/{len(rows)}", k + 1, len(rows))
    return WalkOutcomes(np.array(status, dtype=object), np.array(detail, dtype=object), np.array(done, dtype=int),
                        steps, time.perf_counter() - t0, "compiled" if fast is not None else "cvodes")


def spectral_radii(gains, walker=None, settle_steps: int = 120, progress=None) -> np.ndarray:
    """The spectral radius of the walking cycle's step-to-step map (``poincare.floquet``) per gain set.

    Parameters
    ----------
    gains : array_like or sequence of SurfaceGains
        (K, 21) packed gain vectors, or ``SurfaceGains``.
    walker : Walker, optional
        The plant, controller and options (default ``Walker()``).
    settle_steps : int, optional
        Steps walked to the cycle before linearising (default 120).
    progress : callable, optional
        A ``workbench.core.progress`` callback, after every 50 gain sets.

    Returns
    -------
    numpy.ndarray
        (K,) the largest |Floquet multiplier|; NaN where the walk has no cycle (it fails, or M is singular).
    """
    from workbench.stability.poincare import floquet
    from workbench.walk.walker import Walker

    walker = walker or Walker()
    rows = _gain_rows(gains)
    out = np.full(len(rows), np.nan)
    for k, g in enumerate(rows):
        try:
            out[k] = floquet(g, walker, settle_steps=settle_steps).spectral_radius
        except WorkbenchError:  # no cycle (PoincareError) or M singular along the gait (SingularMatrixError)
            pass
        if (k + 1) % 50 == 0:
            notify(progress, f"spectral radii: {k + 1}/{len(rows)}", k + 1, len(rows))
    return out


def compare_criteria(maps, outcomes: WalkOutcomes, radii=None) -> dict:
    """How the regions of the three criteria overlap on one slice: which holds the gains that walk.

    Parameters
    ----------
    maps : atlas.SliceMaps
        The frozen-time maps of the slice.
    outcomes : WalkOutcomes
        The walk outcomes at the same points.
    radii : array_like, optional
        Spectral radii on a (coarser) grid of the same plane (NaN: no cycle).

    Returns
    -------
    dict
        ``points``; ``walks`` (completed), ``frozen_hurwitz`` (margin > 0), ``walks_and_frozen_hurwitz``,
        ``walks_outside_frozen`` (completed with margin <= 0), ``frozen_but_fails`` (margin > 0, not completed);
        with ``radii``: ``radius_points``, ``cycles`` (finite radius: 120 steps walked), ``stable_cycles``
        (radius < 1).
    """
    walks = (outcomes.statuses == "completed").reshape(maps.margin.shape)
    frozen = maps.margin > 0
    out = {"points": maps.points, "walks": int(walks.sum()), "frozen_hurwitz": int(frozen.sum()),
           "walks_and_frozen_hurwitz": int((walks & frozen).sum()),
           "walks_outside_frozen": int((walks & ~frozen).sum()),
           "frozen_but_fails": int((frozen & ~walks).sum())}
    if radii is not None:
        r = np.asarray(radii, dtype=float)
        out.update(radius_points=int(r.size), cycles=int(np.isfinite(r).sum()), stable_cycles=int(np.sum(r < 1.0)))
    return out
