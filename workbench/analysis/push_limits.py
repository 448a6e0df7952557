"""Push recovery within the actuators' and the ground's limits: the verification instruments of the robust tuning.

Two instruments, both walked on the compiled engine's lean path (``FastWalk.walk_many``, sampled) from the settled
undisturbed cycle (``montecarlo.cycle_state``), with the push in the first step:

- :func:`push_check`: one push (the paper's 700 N m for 0.02 s) at every onset of a grid over the step and in both
  directions; each walk recovered *within limits* or not, and what binds.
- :func:`push_frontier`: the largest push recovered within limits at each onset and sign, for each of a list of
  torque limits (the ground's limits kept), from one grid of push magnitudes walked once.

A walk is *recovered within limits* when

1. it completes all its steps (``1 + settle_steps``),
2. the push acted (``walk.results.push_outcome_of``: an onset after the step's own touchdown never acts, and is
   reported as ``"never acted"``, never counted as recovered; a zero push is the undisturbed cycle itself and needs
   no acting),
3. it stays within the limits at every sample (``Limits.within_batch``: F_y >= grf_min, |F_x| <= mu F_y and
   |tau_i| <= torque_max), and
4. it returns to the cycle by the rule of the existing push recovery (``analysis.push.recovery_of``): from some
   step on, every step's mean torso angle is within ``push.RECOVERY_TOL_DEG`` of the cycle's, the cycle's being the
   last step's mean of the unpushed walk walked in the same batch.

What binds (a walk's ``binding``) is, in this order: the walk's status when it did not complete (``"fell"``,
``"lift_off"``, ...), ``"never acted"``, then ``Limits.binding_batch``'s ``"grf_min"``, ``"friction"`` and
``"torque"``, then ``"not recovered"`` (within every limit but not back on the cycle); "" for a recovered walk.
The engines never clip a torque, so a limit is a verdict on a walk, never a change to it: that is what lets the
frontier walk its grid once for every torque limit.

The module stays whole: both instruments are one walk (``_walk``) and one verdict (``_verdict``) read two ways, and
their results' long docstrings are most of its length.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from workbench.analysis.montecarlo import cycle_state
from workbench.analysis.push import RECOVERY_TOL_DEG, recovery_of
from workbench.core.errors import ParameterError
from workbench.core.progress import notify
from workbench.core.result import CompletedResult, Result
from workbench.core.validate import MAX_STEPS, TORQUE_MAX, check_int, check_real
from workbench.model.control import SurfaceGains
from workbench.walk.compiled.fastwalk import FastWalkUnavailable
from workbench.walk.limits import Limits
from workbench.walk.options import DriverOptions, PushParams
from workbench.walk.results import push_outcome_of

__all__ = ["ONSETS", "MAGNITUDES", "TORQUE_LIMITS", "PUSH_STEP", "DEFAULT_LIMITS", "NEVER_ACTED", "NOT_RECOVERED",
           "GRID_END", "PushCheck", "push_check", "PushFrontier", "push_frontier"]

#: The onsets of the push after the start of its step (s): 0 to 0.425 by 0.025, the issue's grid (18 onsets; the
#: paper's cycle steps last 0.4497 s, so the last push, 0.425 to 0.445 s, still ends before touchdown).
ONSETS = np.round(np.arange(0.0, 0.425 + 1e-9, 0.025), 9)
#: The frontier's default push magnitudes (N m): 0 to 2000 by 25 (81 values; 25 N m is a few per cent of the
#: paper's 700, and nothing the paper's gains recover reaches 2000).
MAGNITUDES = np.arange(0.0, 2000.0 + 1e-9, 25.0)
#: The frontier's default torque limits (N m): 300 to 1500 by 100.
TORQUE_LIMITS = np.arange(300.0, 1501.0, 100.0)
#: The step the push acts in: the first, from the settled cycle's post-impact state.
PUSH_STEP = 1
#: ``binding`` of a walk whose push never acted (an onset after the step's touchdown, a walk ended before it).
NEVER_ACTED = "never acted"
#: ``binding`` of a walk within every limit that did not return to the cycle.
NOT_RECOVERED = "not recovered"
#: ``PushFrontier.binding`` where every magnitude of the grid is recovered: the frontier is the grid's end.
GRID_END = "grid end"
#: The default limits of both instruments: ``Limits()`` (F_y >= 0, mu 0.6, |tau| <= 600 N m).
DEFAULT_LIMITS = Limits()
#: Walks per ``walk_many`` call of the frontier (one progress report each).
_CHUNK = 600


# --------------------------------------------------------------------------------------------- input checks


def _grid(name: str, values, lo: float, hi: float | None = None, lo_open: bool = False, unit: str = "",
          limit: str = "") -> np.ndarray:
    """``values`` as a non-empty, sorted array of distinct finite numbers in range (``ParameterError`` naming
    ``name``)."""
    if isinstance(values, (str, bytes, dict)) or values is None:
        raise ParameterError(f"`{name}`={values!r} must be one or more numbers")
    items = np.atleast_1d(np.asarray(values, dtype=object)).ravel().tolist()
    if not items:
        raise ParameterError(f"`{name}` is empty: give one or more numbers")
    out = [check_real(f"{name}[{i}]", v, lo, hi, lo_open=lo_open, unit=unit, limit=limit) for i, v in enumerate(items)]
    return np.unique(np.array(out, dtype=float))


def _check_signs(signs) -> tuple[int, ...]:
    """``signs`` as a tuple of distinct +1 / -1 (``ParameterError`` naming ``signs``)."""
    if isinstance(signs, (str, bytes, dict)) or signs is None or not hasattr(signs, "__iter__"):
        raise ParameterError(f"`signs`={signs!r} must be a sequence of +1 (forward) and -1 (backward)")
    items = list(signs)
    if not items:
        raise ParameterError("`signs` is empty: give (1,), (-1,) or (1, -1)")
    out = []
    for i, s in enumerate(items):
        if isinstance(s, bool) or s not in (1, -1):
            raise ParameterError(f"`signs[{i}]`={s!r} must be +1 (forward) or -1 (backward); signs={items!r}")
        out.append(int(s))
    if len(set(out)) != len(out):
        raise ParameterError(f"`signs`={items!r} repeats a sign")
    return tuple(out)


def _common(walker, gains, onsets, signs, duration, limits, settle_steps, workers):
    """The checked inputs shared by both instruments, and the compiled engine."""
    from workbench.walk.walker import Walker

    if not isinstance(walker, Walker):
        raise ParameterError(f"`walker` must be a Walker, got a {type(walker).__name__}")
    gains = SurfaceGains.paper() if gains is None else gains
    if not isinstance(gains, SurfaceGains):
        raise ParameterError(f"`gains` must be a SurfaceGains, got a {type(gains).__name__}")
    if not isinstance(limits, Limits):
        raise ParameterError(f"`limits` must be a Limits, got a {type(limits).__name__}")
    onsets = _grid("onsets", onsets, 0.0, unit="s")
    signs = _check_signs(signs)
    duration = check_real("duration", duration, 0.0, 1.0, lo_open=True, unit="s")
    settle_steps = check_int("settle_steps", settle_steps, 1, MAX_STEPS - PUSH_STEP, limit="MAX_STEPS")
    workers = check_int("workers", workers, 1, 64)
    engine = walker._fast_walk()
    if engine is None:
        raise FastWalkUnavailable("the push instruments walk on the compiled engine, which cannot be built here")
    return engine, gains, onsets, signs, duration, settle_steps, workers


# --------------------------------------------------------------------------------------------- the walks


@dataclass
class _Walks:
    """The verdicts of a batch's walks (all but the trailing unpushed one), each as an (n,) column."""

    status: np.ndarray  # object: the walk's status
    acted: np.ndarray  # bool: the push acted, or it is zero (the cycle itself)
    on_cycle: np.ndarray  # bool: completed and back on the cycle (recovery_of)
    steps_to_recover: np.ndarray  # float, NaN when not back
    peak_tau: np.ndarray  # max over the joints of max |tau| (N m)
    min_grf_y: np.ndarray
    required_friction: np.ndarray
    limit_deg: float
    step_time: float  # the unpushed walk's first step (s)
    batch: list  # the WalkBatch of each chunk, unpushed walk last in the last


def _walk(engine, gains, walker, pushes: list, settle_steps: int, workers: int, progress, what: str) -> _Walks:
    """Walk ``pushes`` (one walk each, pushed in step ``PUSH_STEP``) and one unpushed walk from the settled cycle, in
    ``_CHUNK``-walk batches, sampled; their verdicts but the limits'."""
    options = walker.options
    x0 = cycle_state(engine, gains, options)
    steps = PUSH_STEP + settle_steps
    todo = pushes + [None]
    driver = DriverOptions(samples=True)
    batches = []
    for lo in range(0, len(todo), _CHUNK):
        part = todo[lo:lo + _CHUNK]
        batches.append(engine.walk_many(gains, steps, x0, push=part, options=options, driver=driver,
                                        workers=workers))
        done = lo + len(part)
        notify(progress, f"{what}: {done}/{len(todo)} walks", done, len(todo))
    cat = {k: np.concatenate([getattr(b, k) for b in batches]) for k in
           ("status_code", "step_torso_deg", "step_time", "end_elapsed", "peak_tau", "min_grf_y",
            "required_friction")}
    status = np.concatenate([b.status for b in batches])
    done_steps = np.concatenate([b.steps_completed for b in batches])
    if status[-1] != "completed":
        raise ParameterError(f"the unpushed walk from the cycle does not complete {steps} steps "
                             f"({batches[-1].message(len(batches[-1]) - 1)}): no cycle to recover to")
    limit_deg = float(cat["step_torso_deg"][-1, steps - 1])
    n = len(pushes)
    acted = np.zeros(n, dtype=bool)
    on = np.zeros(n, dtype=bool)
    after = np.full(n, np.nan)
    rule = PushParams(torque=1.0, step=PUSH_STEP)  # recovery_of reads only the step
    for i, push in enumerate(pushes):
        m, ok = int(done_steps[i]), bool(cat["status_code"][i] == 0)
        acted[i] = (not push.acts) or push_outcome_of(push, m, ok, str(status[i]), cat["step_time"][i, :m],
                                                      float(cat["end_elapsed"][i]))[0]
        good, k = recovery_of(cat["step_torso_deg"][i, :m], ok, True, rule, limit_deg)
        on[i] = good
        after[i] = np.nan if k is None else k
    return _Walks(status[:n], acted, on, after, cat["peak_tau"][:n].max(axis=1), cat["min_grf_y"][:n],
                  cat["required_friction"][:n], limit_deg, float(cat["step_time"][-1, 0]), batches)


def _limit_verdicts(walks: _Walks, limits: Limits) -> tuple[np.ndarray, np.ndarray]:
    """(within, binding) of the walks under ``limits`` (``Limits.within_batch`` and ``binding_batch`` of each chunk,
    the unpushed walk dropped)."""
    within = np.concatenate([limits.within_batch(b) for b in walks.batch])[:-1]
    binding = np.array(sum((limits.binding_batch(b) for b in walks.batch), [])[:-1], dtype=object)
    return within, binding


def _verdict(walks: _Walks, limits: Limits) -> tuple[np.ndarray, np.ndarray]:
    """(recovered, binding) of the walks under ``limits``: the module's rule and order."""
    within, lim = _limit_verdicts(walks, limits)
    recovered = within & walks.acted & walks.on_cycle
    completed = walks.status == "completed"
    binding = np.where(~completed, walks.status,
                       np.where(~walks.acted, NEVER_ACTED,
                                np.where(~within, lim, np.where(~walks.on_cycle, NOT_RECOVERED, ""))))
    return recovered, binding.astype(object)


def _sign_name(s: int) -> str:
    return "forward" if s > 0 else "backward"


# --------------------------------------------------------------------------------------------- the push check


@dataclass(frozen=True, eq=False)
class PushCheck(Result):
    """One push at every onset and sign, each walk recovered within limits or not (:func:`push_check`).

    ``status`` is ``"recovered"`` when every walk is recovered within limits, else ``"not_recovered"``;
    ``success`` is :attr:`all_recovered`. The per-walk arrays are (onsets, signs).

    Attributes
    ----------
    onsets : numpy.ndarray
        (n,) the push's onsets after the start of its step (s).
    signs : tuple of int
        The couple's signs (+1 pitches the torso forward).
    torque, duration : float
        The push's magnitude (N m) and duration (s).
    limits : Limits
        The limits the walks are judged by.
    settle_steps : int
        Steps walked after the push step.
    gains : SurfaceGains
        The gains walked.
    pinned : bool
        Whether the stance foot was pinned (``walker.options.pinned``).
    limit_deg : float
        The cycle's mean torso angle per step (deg), from the unpushed walk of the batch.
    step_time_s : float
        The cycle's step time (s): an onset at or beyond it never acts.
    recovered : numpy.ndarray
        (n, s) bool, recovered within limits.
    binding : numpy.ndarray
        (n, s) str, what binds (the module's order; "" when recovered).
    peak_tau : numpy.ndarray
        (n, s) the largest |tau_i| over the walk (N m).
    min_grf_y : numpy.ndarray
        (n, s) the smallest vertical ground force (N).
    required_friction : numpy.ndarray
        (n, s) the largest |F_x| / F_y (NaN without a sample of positive F_y).
    walk_status : numpy.ndarray
        (n, s) str, each walk's status.
    acted : numpy.ndarray
        (n, s) bool, whether the push acted.
    steps_to_recover : numpy.ndarray
        (n, s) steps after the push step until the walk stays on the cycle (NaN when it does not).
    weight : float
        The robot's weight (N), which :attr:`weakest` measures the ground force's slack by.
    wall_time_s : float
        Seconds.
    walk_time_s : float
        Seconds inside ``walk_many``.
    """

    onsets: np.ndarray
    signs: tuple
    torque: float
    duration: float
    limits: Limits
    settle_steps: int
    gains: SurfaceGains
    pinned: bool
    limit_deg: float
    step_time_s: float
    recovered: np.ndarray
    binding: np.ndarray
    peak_tau: np.ndarray
    min_grf_y: np.ndarray
    required_friction: np.ndarray
    walk_status: np.ndarray
    acted: np.ndarray
    steps_to_recover: np.ndarray
    weight: float
    wall_time_s: float
    walk_time_s: float = field(default=0.0)

    kind = "push check"

    @property
    def all_recovered(self) -> bool:
        """Whether every walk is recovered within limits."""
        return bool(self.recovered.all())

    @property
    def status(self) -> str:
        """``"recovered"`` (every walk) or ``"not_recovered"``."""
        return "recovered" if self.all_recovered else "not_recovered"

    @property
    def success(self) -> bool:
        """:attr:`all_recovered`."""
        return self.all_recovered

    @property
    def walks(self) -> int:
        """Pushed walks (onsets x signs)."""
        return int(self.recovered.size)

    def margins(self) -> np.ndarray:
        """Each walk's slack on each limit, as a fraction (``walk.limits.LIMIT_NAMES`` order, last axis).

        Returns
        -------
        numpy.ndarray
            (n, s, 3): (min F_y - grf_min) / weight, (mu - friction needed) / mu and
            (torque_max - peak |tau|) / torque_max; >= 0 within the limit.
        """
        lim = self.limits
        fr = np.nan_to_num(self.required_friction, nan=np.inf)
        return np.stack([(self.min_grf_y - lim.grf_min) / self.weight, (lim.mu - fr) / lim.mu,
                         (lim.torque_max - self.peak_tau) / lim.torque_max], axis=-1)

    @property
    def weakest(self) -> dict:
        """The weakest walk: the first failure (by onset, then sign) if any, else the smallest margin.

        Returns
        -------
        dict
            ``onset_s``, ``sign``, ``reason`` (what binds for a failure; the limit with the smallest margin
            otherwise: ``"grf_min"``, ``"friction"`` or ``"torque"``) and ``margin`` (that fraction, None for a
            failure).
        """
        from workbench.walk.limits import LIMIT_NAMES

        bad = np.argwhere(~self.recovered)
        if bad.size:
            i, j = (int(v) for v in bad[0])
            return {"onset_s": float(self.onsets[i]), "sign": int(self.signs[j]), "reason": str(self.binding[i, j]),
                    "margin": None}
        m = self.margins()
        i, j, k = np.unravel_index(int(np.argmin(m)), m.shape)
        return {"onset_s": float(self.onsets[i]), "sign": int(self.signs[j]), "reason": LIMIT_NAMES[k],
                "margin": float(m[i, j, k])}

    def rows(self) -> list[dict]:
        """One row per walk.

        Returns
        -------
        list of dict
            ``onset_s``, ``sign``, ``direction``, ``recovered``, ``binding``, ``peak_tau_Nm``, ``min_grf_y_N``,
            ``required_friction``, ``status``, ``acted`` and ``steps_to_recover``, by onset then sign.
        """
        out = []
        for i, t in enumerate(self.onsets):
            for j, s in enumerate(self.signs):
                k = self.steps_to_recover[i, j]
                out.append({"onset_s": float(t), "sign": int(s), "direction": _sign_name(s),
                            "recovered": bool(self.recovered[i, j]), "binding": str(self.binding[i, j]),
                            "peak_tau_Nm": float(self.peak_tau[i, j]), "min_grf_y_N": float(self.min_grf_y[i, j]),
                            "required_friction": float(self.required_friction[i, j]),
                            "status": str(self.walk_status[i, j]), "acted": bool(self.acted[i, j]),
                            "steps_to_recover": None if math.isnan(k) else int(k)})
        return out

    @property
    def message(self) -> str:
        """One line: the push, how many walks are recovered within limits, what binds and the weakest."""
        foot = "pinned" if self.pinned else "point"
        head = (f"{self.torque:g} N m for {1000 * self.duration:g} ms at {self.onsets.size} onsets x {len(self.signs)} "
                f"sign(s) ({foot} foot, |tau| <= {self.limits.torque_max:g} N m, mu {self.limits.mu:g}, "
                f"F_y >= {self.limits.grf_min:g} N): {int(self.recovered.sum())}/{self.walks} recovered within limits")
        w = self.weakest
        if self.all_recovered:
            return head + (f"; smallest margin {w['margin']:.3g} ({w['reason']}) at {w['onset_s']:g} s, sign "
                           f"{w['sign']:+d}")
        kinds, counts = np.unique(self.binding[~self.recovered].astype(str), return_counts=True)
        never = int((~self.acted).sum())
        tail = f"; {never} never acted (onset after the {self.step_time_s:.3f} s step)" if never else ""
        return (head + "; " + ", ".join(f"{c} {k}" for k, c in zip(kinds, counts))
                + f"; first failure at {w['onset_s']:g} s, sign {w['sign']:+d} ({w['reason']})" + tail)

    def report(self) -> str:
        """The check as text: the message, then one line per walk.

        Returns
        -------
        str
            ``push check: <status>: <message>``, then onset, direction, verdict, peak |tau|, min F_y and the friction
            needed of each walk.
        """
        lines = [f"{self.kind}: {self.status}: {self.message}"]
        for r in self.rows():
            verdict = "recovered" if r["recovered"] else f"not recovered ({r['binding']})"
            lines.append(f"  {r['onset_s']:6.3f} s {r['direction']:>8}: {verdict:<28} peak |tau| "
                         f"{r['peak_tau_Nm']:7.1f} N m, min F_y {r['min_grf_y_N']:7.1f} N, friction "
                         f"{r['required_friction']:.3g}")
        return "\n".join(lines)

    def summary(self) -> dict:
        """The check, for strict JSON.

        Returns
        -------
        dict
            The vocabulary, then the push, the limits, pinned, settle_steps, gains, limit_deg, step_time_s,
            all_recovered, weakest, walks, walks_per_second and ``rows`` (one per walk, :meth:`rows`).
        """
        return self._summary({"torque_Nm": self.torque, "duration_s": self.duration, "push_step": PUSH_STEP,
                              "limits": {"grf_min_N": self.limits.grf_min, "mu": self.limits.mu,
                                         "torque_max_Nm": self.limits.torque_max},
                              "pinned": bool(self.pinned), "settle_steps": int(self.settle_steps),
                              "gains": self.gains.to_dict(),
                              "limit_deg": self.limit_deg, "recovery_tol_deg": RECOVERY_TOL_DEG,
                              "step_time_s": self.step_time_s, "all_recovered": self.all_recovered,
                              "weakest": self.weakest, "walks": self.walks,
                              "walks_per_second": self.walks / self.walk_time_s if self.walk_time_s > 0 else None,
                              "rows": self.rows()})


def push_check(walker, gains: SurfaceGains | None, onsets=ONSETS, signs=(1, -1), torque: float = 700.0,
               duration: float = 0.02, limits: Limits = DEFAULT_LIMITS, settle_steps: int = 10, workers: int = 2,
               progress=None) -> PushCheck:
    """Push the settled cycle at every onset and sign with ``sign * torque`` for ``duration``, and judge each walk.

    Each walk starts from the cycle's post-impact state (``montecarlo.cycle_state``), is pushed in step 1 at the
    onset and walks ``settle_steps`` more steps; all of them, and one unpushed walk (the cycle's mean torso angle),
    in one sampled ``walk_many`` batch. A walk is recovered within limits by the module's rule; an onset after the
    step's touchdown never acts and is reported (``binding`` ``"never acted"``, not recovered).

    Parameters
    ----------
    walker : Walker
        The plant, the controller and the options (``options.pinned``: the stance foot pinned).
    gains : SurfaceGains or None
        The gains (None: the paper's).
    onsets : array_like
        Onsets after the start of the step (s, >= 0; sorted, duplicates dropped). Default ``ONSETS``.
    signs : sequence of int
        +1 (forward: pitches the torso forward) and/or -1 (backward).
    torque : float
        The push's magnitude (N m, 0 to ``TORQUE_MAX``; 0: the undisturbed cycle at every onset).
    duration : float
        How long it acts (s, in (0, 1]).
    limits : Limits
        The limits each walk must stay within.
    settle_steps : int
        Steps walked after the push step (>= 1).
    workers : int
        Threads of ``walk_many``.
    progress : callable, optional
        A ``workbench.core.progress`` callback, after the batch.

    Returns
    -------
    PushCheck
        Per walk: recovered, binding, peak |tau|, min F_y, friction needed, status; ``all_recovered``, ``weakest``.

    Raises
    ------
    ParameterError
        A bad value (named), or no cycle to start from.
    """
    t0 = time.perf_counter()
    engine, gains, onsets, signs, duration, settle_steps, workers = _common(walker, gains, onsets, signs, duration,
                                                                            limits, settle_steps, workers)
    torque = check_real("torque", torque, 0.0, TORQUE_MAX, unit="N m", limit="TORQUE_MAX")
    pushes = [PushParams(torque=s * torque, duration=duration, step=PUSH_STEP, start=float(t))
              for t in onsets for s in signs]
    walks = _walk(engine, gains, walker, pushes, settle_steps, workers, progress, "push check")
    recovered, binding = _verdict(walks, limits)
    shape = (onsets.size, len(signs))
    p = walker.plant_params
    return PushCheck(onsets, signs, torque, duration, limits, settle_steps, gains, bool(walker.options.pinned),
                     walks.limit_deg, walks.step_time, recovered.reshape(shape), binding.reshape(shape),
                     walks.peak_tau.reshape(shape), walks.min_grf_y.reshape(shape),
                     walks.required_friction.reshape(shape), walks.status.reshape(shape),
                     walks.acted.reshape(shape), walks.steps_to_recover.reshape(shape),
                     float(p.total_mass * p.gravity), time.perf_counter() - t0,
                     float(sum(b.wall_time for b in walks.batch)))


# --------------------------------------------------------------------------------------------- the frontier


@dataclass(frozen=True, eq=False)
class PushFrontier(CompletedResult):
    """The largest push recovered within limits at each onset and sign, per torque limit (:func:`push_frontier`).

    The frontier at a limit L is the largest grid magnitude P such that every grid magnitude <= P is recovered
    within limits with the torque limit L (the other limits kept): monotone in L by construction (a walk within L is
    within every larger limit) and 0 where not even the smallest magnitude is recovered (``count`` 0).

    Attributes
    ----------
    onsets : numpy.ndarray
        (n,) onsets (s).
    signs : tuple of int
        The signs (+1 forward).
    magnitudes : numpy.ndarray
        (m,) the push magnitudes walked (N m), increasing.
    torque_limits : numpy.ndarray
        (k,) the torque limits (N m), increasing.
    duration : float
        The push's duration (s).
    limits : Limits
        The limits; its ``torque_max`` is replaced by each of ``torque_limits``.
    settle_steps : int
        Steps walked after the push step.
    gains : SurfaceGains
        The gains walked.
    pinned : bool
        Whether the stance foot was pinned.
    limit_deg : float
        The cycle's mean torso angle per step (deg).
    step_time_s : float
        The cycle's step time (s).
    walk_status : numpy.ndarray
        (n, s, m) str, each walk's status.
    acted : numpy.ndarray
        (n, s, m) bool, the push acted (True for a zero push: the cycle itself).
    on_cycle : numpy.ndarray
        (n, s, m) bool, completed and back on the cycle (any limits aside).
    peak_tau : numpy.ndarray
        (n, s, m) the largest |tau_i| (N m).
    min_grf_y, required_friction : numpy.ndarray
        (n, s, m) the smallest F_y (N) and the largest |F_x| / F_y.
    ground_ok : numpy.ndarray
        (n, s, m) bool, recovered within every limit but the torque's (what the torque limit is added to).
    frontier : numpy.ndarray
        (k, n, s) the largest recovered magnitude (N m).
    count : numpy.ndarray
        (k, n, s) int, how many grid magnitudes from the smallest up are recovered (the frontier is
        ``magnitudes[count - 1]``; 0: none).
    binding : numpy.ndarray
        (k, n, s) str, what binds at the first magnitude above the frontier (the module's order: a status,
        ``"never acted"``, ``"grf_min"``, ``"friction"``, ``"torque"``, ``"not recovered"``), ``GRID_END`` where
        every magnitude is recovered.
    walks : int
        Walks walked (the unpushed one included).
    wall_time_s, walk_time_s : float
        Seconds, in all and inside ``walk_many``.
    """

    onsets: np.ndarray
    signs: tuple
    magnitudes: np.ndarray
    torque_limits: np.ndarray
    duration: float
    limits: Limits
    settle_steps: int
    gains: SurfaceGains
    pinned: bool
    limit_deg: float
    step_time_s: float
    walk_status: np.ndarray
    acted: np.ndarray
    on_cycle: np.ndarray
    peak_tau: np.ndarray
    min_grf_y: np.ndarray
    required_friction: np.ndarray
    ground_ok: np.ndarray
    frontier: np.ndarray
    count: np.ndarray
    binding: np.ndarray
    walks: int
    wall_time_s: float
    walk_time_s: float

    kind = "push frontier"

    @property
    def walks_per_second(self) -> float:
        """Walks per second inside ``walk_many``."""
        return self.walks / self.walk_time_s if self.walk_time_s > 0 else math.nan

    @property
    def weakest_by_limit(self) -> np.ndarray:
        """(k,) the smallest frontier over the onsets and signs, per torque limit (N m)."""
        return self.frontier.reshape(self.torque_limits.size, -1).min(axis=1)

    def weakest_onsets(self) -> list[dict]:
        """Where the frontier is smallest, per torque limit.

        Returns
        -------
        list of dict
            One per torque limit: ``torque_limit_Nm``, ``push_Nm`` (the weakest frontier), ``onset_s``, ``sign``
            (the first onset, then sign, where it is reached) and ``binding`` there.
        """
        out = []
        for k, lim in enumerate(self.torque_limits):
            i, j = np.unravel_index(int(np.argmin(self.frontier[k])), self.frontier[k].shape)
            out.append({"torque_limit_Nm": float(lim), "push_Nm": float(self.frontier[k, i, j]),
                        "onset_s": float(self.onsets[i]), "sign": int(self.signs[j]),
                        "binding": str(self.binding[k, i, j])})
        return out

    def at(self, torque_limit: float) -> np.ndarray:
        """The frontier at one of the torque limits.

        Parameters
        ----------
        torque_limit : float
            One of ``torque_limits`` (N m).

        Returns
        -------
        numpy.ndarray
            (n, s) the largest recovered magnitude (N m).

        Raises
        ------
        ParameterError
            ``torque_limit`` is not one of ``torque_limits``.
        """
        return self.frontier[self._limit_index(torque_limit)]

    def _limit_index(self, torque_limit) -> int:
        v = check_real("torque_limit", torque_limit, 0.0, lo_open=True, unit="N m")
        hit = np.flatnonzero(np.isclose(self.torque_limits, v, rtol=0, atol=1e-9))
        if not hit.size:
            raise ParameterError(f"`torque_limit`={v:g} N m is not one of the frontier's torque limits "
                                 f"{self.torque_limits.tolist()}")
        return int(hit[0])

    def _through(self, push: float) -> int:
        """How many grid magnitudes a push of ``push`` is judged over: those up to the first >= push."""
        hi = float(self.magnitudes[-1])
        p = check_real("push", push, 0.0, hi, unit="N m", limit="the grid's largest magnitude")
        return int(np.searchsorted(self.magnitudes, p - 1e-9)) + 1

    def torque_needed_by_onset(self, push: float) -> np.ndarray:
        """The torque limit each onset and sign needs to recover a push of ``push`` (and every grid magnitude below
        it): the largest peak |tau| over the grid magnitudes up to the first >= ``push``.

        Parameters
        ----------
        push : float
            The push (N m, 0 to the grid's largest; between grid magnitudes it is judged at the next one up).

        Returns
        -------
        numpy.ndarray
            (n, s) N m; NaN where some magnitude up to it fails for another reason (no torque limit recovers it).
        """
        m = self._through(push)
        peak = self.peak_tau[..., :m].max(axis=-1)
        return np.where(self.ground_ok[..., :m].all(axis=-1), peak, np.nan)

    def torque_needed(self, push: float) -> float | None:
        """The smallest of ``torque_limits`` at which a push of ``push`` is recovered at every onset and sign.

        Parameters
        ----------
        push : float
            The push (N m, 0 to the grid's largest; between grid magnitudes it is judged at the next one up).

        Returns
        -------
        float or None
            The limit (N m): the smallest of the grid >= ``torque_needed_by_onset(push).max()``; None when no limit of
            the grid is enough.
        """
        m = self._through(push)
        ok = np.all(self.count >= m, axis=(1, 2))
        return float(self.torque_limits[int(np.argmax(ok))]) if ok.any() else None

    @property
    def message(self) -> str:
        """One line: the grid, the weakest onset's frontier at the smallest and largest limits and the walks/s."""
        w = self.weakest_by_limit
        foot = "pinned" if self.pinned else "point"
        return (f"largest push recovered within limits at the weakest of {self.onsets.size} onsets x "
                f"{len(self.signs)} sign(s) ({foot} foot, {1000 * self.duration:g} ms): {w[0]:g} N m at |tau| <= "
                f"{self.torque_limits[0]:g} N m to {w[-1]:g} N m at {self.torque_limits[-1]:g} N m "
                f"({self.walks} walks, {self.walks_per_second:.0f} walks/s)")

    def summary(self) -> dict:
        """The frontier, for strict JSON.

        Returns
        -------
        dict
            The vocabulary, then the grids (onsets_s, signs, magnitudes_Nm, torque_limits_Nm), the push's
            duration, the other limits, pinned, settle_steps, gains, limit_deg, step_time_s, ``weakest_by_limit_Nm``,
            ``weakest`` (:meth:`weakest_onsets`), ``frontier_Nm`` and ``binding`` (limit x onset x sign),
            ``torque_needed_700Nm`` (when 700 is on the grid), walks, walk_time_s and walks_per_second.
        """
        out = {"onsets_s": self.onsets, "signs": list(self.signs), "magnitudes_Nm": self.magnitudes,
               "torque_limits_Nm": self.torque_limits, "duration_s": self.duration, "push_step": PUSH_STEP,
               "limits": {"grf_min_N": self.limits.grf_min, "mu": self.limits.mu}, "pinned": bool(self.pinned),
               "settle_steps": int(self.settle_steps), "gains": self.gains.to_dict(), "limit_deg": self.limit_deg,
               "recovery_tol_deg": RECOVERY_TOL_DEG, "step_time_s": self.step_time_s,
               "weakest_by_limit_Nm": self.weakest_by_limit, "weakest": self.weakest_onsets(),
               "frontier_Nm": self.frontier, "binding": self.binding.astype(str).tolist()}
        if self.magnitudes[0] <= 700.0 <= self.magnitudes[-1]:
            out["torque_needed_700Nm"] = self.torque_needed(700.0)
        out.update(walks=int(self.walks), walk_time_s=self.walk_time_s, walks_per_second=self.walks_per_second)
        return self._summary(out)


def push_frontier(walker, gains: SurfaceGains | None, onsets=ONSETS, signs=(1, -1), torque_limits=TORQUE_LIMITS,
                  magnitudes=None, limits: Limits = DEFAULT_LIMITS, settle_steps: int = 10, workers: int = 2,
                  progress=None, *, duration: float = 0.02) -> PushFrontier:
    """The largest push recovered within limits at each onset and sign, for each torque limit.

    One grid of magnitudes is walked once (every onset x sign x magnitude, and one unpushed walk for the cycle's
    mean torso angle), in sampled ``walk_many`` batches of ``_CHUNK`` walks, with no torque limit: the engines never
    clip a torque, so the walks do not depend on the limit. Each walk's peak |tau| and its other verdicts (status,
    whether the push acted, the ground's limits, back on the cycle) are recorded; then, for each limit L, the
    frontier is the largest grid magnitude P such that every grid magnitude <= P is recovered with peak |tau| <= L.
    The frontier is monotone in L by construction; it does not claim that magnitudes between grid points, or a
    magnitude above a failing one, behave alike.

    Parameters
    ----------
    walker : Walker
        The plant, the controller and the options (``options.pinned``).
    gains : SurfaceGains or None
        The gains (None: the paper's).
    onsets : array_like
        Onsets after the start of the step (s, >= 0). Default ``ONSETS``.
    signs : sequence of int
        +1 (forward) and/or -1 (backward).
    torque_limits : array_like
        Torque limits (N m, > 0; sorted, duplicates dropped). Default ``TORQUE_LIMITS`` (300 to 1500 by 100).
    magnitudes : array_like, optional
        The push magnitudes (N m, 0 to ``TORQUE_MAX``; sorted, duplicates dropped). Default ``MAGNITUDES`` (0 to 2000
        by 25: 2916 walks with the default onsets and signs).
    limits : Limits
        The ground's limits (``grf_min``, ``mu``); its ``torque_max`` is replaced by each torque limit.
    settle_steps : int
        Steps walked after the push step.
    workers : int
        Threads of ``walk_many``.
    progress : callable, optional
        A ``workbench.core.progress`` callback, after each batch.
    duration : float
        How long each push acts (s; keyword only).

    Returns
    -------
    PushFrontier
        The frontier per torque limit, onset and sign, what binds above it, and every walk's figures.

    Raises
    ------
    ParameterError
        A bad value (named), or no cycle to start from.
    """
    t0 = time.perf_counter()
    engine, gains, onsets, signs, duration, settle_steps, workers = _common(walker, gains, onsets, signs, duration,
                                                                            limits, settle_steps, workers)
    torque_limits = _grid("torque_limits", torque_limits, 0.0, lo_open=True, unit="N m")
    magnitudes = _grid("magnitudes", MAGNITUDES if magnitudes is None else magnitudes, 0.0, TORQUE_MAX,
                       unit="N m", limit="TORQUE_MAX")
    pushes = [PushParams(torque=s * float(p), duration=duration, step=PUSH_STEP, start=float(t))
              for t in onsets for s in signs for p in magnitudes]
    walks = _walk(engine, gains, walker, pushes, settle_steps, workers, progress, "push frontier")
    shape = (onsets.size, len(signs), magnitudes.size)
    # within every limit but the torque's (Limits takes a finite torque_max: one no walk reaches)
    ground_ok = _verdict(walks, replace(limits, torque_max=1e300))[0].reshape(shape)
    frontier = np.zeros((torque_limits.size,) + shape[:2])
    count = np.zeros((torque_limits.size,) + shape[:2], dtype=int)
    binding = np.empty((torque_limits.size,) + shape[:2], dtype=object)
    for k, lim in enumerate(torque_limits):
        ok, why = _verdict(walks, replace(limits, torque_max=float(lim)))
        ok, why = ok.reshape(shape), why.reshape(shape)
        c = np.cumprod(ok, axis=-1).sum(axis=-1)
        count[k] = c
        frontier[k] = np.where(c > 0, magnitudes[np.maximum(c - 1, 0)], 0.0)
        binding[k] = np.where(c < magnitudes.size,
                              np.take_along_axis(why, np.minimum(c, magnitudes.size - 1)[..., None], -1)[..., 0],
                              GRID_END)
    walk_time = float(sum(b.wall_time for b in walks.batch))
    out = PushFrontier(onsets, signs, magnitudes, torque_limits, duration, limits, settle_steps, gains,
                       bool(walker.options.pinned), walks.limit_deg, walks.step_time,
                       walks.status.reshape(shape), walks.acted.reshape(shape), walks.on_cycle.reshape(shape),
                       walks.peak_tau.reshape(shape), walks.min_grf_y.reshape(shape),
                       walks.required_friction.reshape(shape), ground_ok, frontier, count, binding,
                       len(pushes) + 1, time.perf_counter() - t0, walk_time)
    notify(progress, out.message)
    return out
