"""The compiled engine's batch rows: ``WalkBatch``, one summary row per walk of ``FastWalk.walk_many``, and the
helpers that pack a batch's per-walk inputs; ``driver_message``, the one-line message of a driver's walk.

``FastWalk.walk_many`` (``workbench.walk.compiled.fastwalk``) checks and packs a batch once and runs the driver;
after each walk, :meth:`WalkBatch.record` reads the driver's filled buffers into the walk's row: its touchdowns and
step figures and, with samples, the figures ``WalkResult.summary`` and ``analysis.push.per_step_torso_mean`` give
(the same functions, ``walk.results.sample_figures`` and ``step_torso_means``, on the same numbers, so the same
values, bit for bit). This module holds what needs no driver.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from workbench.core import layout as L
from workbench.core.errors import ParameterError
from workbench.core.verdict import walk_message
from workbench.walk.results import sample_figures, step_torso_means

__all__ = ["WalkBatch", "driver_message"]

# the columns of the driver's buffers read by WalkBatch.record
_TD, _DUR, _LEN = L.STEP["t_touchdown"].start, L.STEP["duration"].start, L.STEP["length"].start
_IMPULSE_Y = L.STEP["impulse"].start + 1
_T, _T_STEP, _STEP = L.SAMPLE["t"].start, L.SAMPLE["t_step"].start, L.SAMPLE["step"].start
_GRF, _TAU, _TORSO = L.SAMPLE["grf"], L.SAMPLE["tau"], L.SAMPLE["x"].start + L.Q0
_N_SAMPLES, _N_STEPS = L.COUNTS.index("samples"), L.COUNTS.index("steps")


def driver_message(r: dict, m: int, dropped: int, scuffs_dropped: int) -> str:
    """The one-line message (``verdict.walk_message``) of one walk of the driver, ``FastWalk.walk``'s or a batch row's.

    Parameters
    ----------
    r : dict
        The walk's ``status``, ``detail``, ``t_end``, ``step_end``, ``t_step_end``, ``detail_value`` and
        ``options`` (the driver's options by name).
    m : int
        Steps completed.
    dropped, scuffs_dropped : int
        Samples and scuffs the full buffers could not hold (the driver's ``INFO`` counts).

    Returns
    -------
    str
        The message.
    """
    o = r["options"]
    limits = {k: o[k] for k in ("min_hip_height", "max_torso_angle", "min_step_time", "max_step_time")}
    extra = []
    if dropped:
        extra.append(f"{dropped} samples dropped (buffer full)")
    if scuffs_dropped:
        extra.append(f"{scuffs_dropped} scuffs not recorded (buffer full)")
    return walk_message(r["status"], r["detail"], t=r["t_end"], step=r["step_end"], t_step=r["t_step_end"],
                        steps_done=m, value=r["detail_value"], options=limits, extra="; ".join(extra))


@dataclass
class WalkBatch:
    """One summary row per walk of ``FastWalk.walk_many``, as numpy columns (n walks, each of ``steps`` steps).

    Filled walk by walk by :meth:`record`. The figures "over the samples" are NaN (``lift_off_samples`` -1) for a
    walk without samples (``DriverOptions(samples=False)``, the default of ``walk_many``); the per-step columns are
    NaN after the walk's last touchdown.

    Attributes
    ----------
    status_code : numpy.ndarray
        (n,) int, the index of each walk's status in ``layout.DRIVER_STATUS`` (0 ``completed``).
    touchdown_time : numpy.ndarray
        (n, steps) walk time of each touchdown (s); NaN after the last one.
    counts, info, stats : numpy.ndarray
        One row per walk of the driver's ``layout.COUNTS``, ``layout.INFO`` and ``layout.STATS`` (``outputs``
        counts the samples' outputs computed for the figures, with ``samples=True``).
    x_end : numpy.ndarray
        (n, 10) the state at the stop (post-impact after the last step).
    min_grf_y, max_abs_torso : numpy.ndarray
        (n,) the smallest vertical ground force (N) and the largest |q0| (rad) over the samples.
    peak_tau : numpy.ndarray
        (n, 4) the largest |tau| per joint over the samples (N m).
    peak_grf_y : numpy.ndarray
        (n,) the largest vertical ground force over the samples (N).
    required_friction : numpy.ndarray
        (n,) max |F_x| / F_y over the samples with F_y > 1e-9 N (NaN where there is none), as
        ``WalkResult.summary``.
    lift_off_samples : numpy.ndarray
        (n,) int, samples with F_y < 0 (-1 without samples).
    mean_torso_deg, torso_min_deg, torso_max_deg : numpy.ndarray
        (n,) the torso angle q0 (deg) over the samples of the last ``last`` complete steps (of step 1 when none is
        complete): its time average (trapezoids) and its range, as ``WalkResult.summary(last)``.
    step_torso_deg : numpy.ndarray
        (n, steps) each complete step's time-averaged torso angle (deg), as ``analysis.push.per_step_torso_mean``.
    step_time, step_length : numpy.ndarray
        (n, steps) each complete step's duration (s) and length (m), as ``WalkResult.steps``.
    impulse_y_min : numpy.ndarray
        (n,) the smallest vertical touchdown impulse (N s); NaN without a touchdown.
    end_time : numpy.ndarray
        (n,) walk time at the end (s): the last sample's (``WalkResult.t[-1]``), or the stop's (``INFO`` t) for a
        walk without samples.
    end_elapsed : numpy.ndarray
        (n,) time into step ``steps_completed + 1`` at the end (s), as ``WalkResult.push_outcome`` reads it: the
        last sample's ``t_step`` if that sample is in that step (else 0); without samples, the stop's time minus the
        last touchdown's.
    options : dict
        The driver's options by name (shared by every walk).
    wall_time : float
        Seconds of the whole ``walk_many`` call.
    last : int
        Complete steps the torso figures average over (``walk_many``'s ``last``).
    x_post : numpy.ndarray or None
        (n, steps, 10) each step's post-impact state (NaN after the last touchdown); only with
        ``walk_many(post_impact=True)``.
    """

    status_code: np.ndarray
    touchdown_time: np.ndarray
    counts: np.ndarray
    info: np.ndarray
    stats: np.ndarray
    x_end: np.ndarray
    min_grf_y: np.ndarray
    peak_tau: np.ndarray
    max_abs_torso: np.ndarray
    peak_grf_y: np.ndarray
    required_friction: np.ndarray
    lift_off_samples: np.ndarray
    mean_torso_deg: np.ndarray
    torso_min_deg: np.ndarray
    torso_max_deg: np.ndarray
    step_torso_deg: np.ndarray
    step_time: np.ndarray
    step_length: np.ndarray
    impulse_y_min: np.ndarray
    end_time: np.ndarray
    end_elapsed: np.ndarray
    options: dict
    wall_time: float = 0.0
    last: int = 20
    x_post: np.ndarray | None = None

    @classmethod
    def empty(cls, n: int, steps: int, plan, last: int = 20) -> WalkBatch:
        """Rows for ``n`` walks of ``steps`` steps, to be filled by the driver and :meth:`record`.

        Parameters
        ----------
        n : int
            Walks.
        steps : int
            Steps per walk.
        plan : fastwalk._Plan
            The batch's options (its ``opts``, the driver's options by name).
        last : int, optional
            Complete steps the torso figures average over.

        Returns
        -------
        WalkBatch
            Touchdown times, step and sampled figures NaN (``lift_off_samples`` -1), counters zero.
        """
        def nan(*shape):
            return np.full(shape, np.nan)

        return cls(np.zeros(n, dtype=np.int8), nan(n, steps), np.zeros((n, L.COUNTS.size), dtype=np.intc),
                   np.zeros((n, L.INFO.size)), np.zeros((n, L.STATS.size), dtype=np.int_),
                   np.zeros((n, L.STATE.size)), nan(n), nan(n, 4), nan(n), nan(n), nan(n),
                   np.full(n, -1, dtype=np.int64), nan(n), nan(n), nan(n), nan(n, steps), nan(n, steps),
                   nan(n, steps), nan(n), nan(n), nan(n), dict(plan.opts), last=int(last))

    @staticmethod
    def bytes_per_walk(steps: int) -> int:
        """The memory of one walk's row (for ``validate.validate_allocation``).

        Parameters
        ----------
        steps : int
            Steps per walk.

        Returns
        -------
        int
            Bytes.
        """
        return 8 * (4 * steps + 2 * L.STATE.size + L.INFO.size + L.STATS.size + L.COUNTS.size + 16)

    def record(self, i: int, step_buf: np.ndarray, sample_buf: np.ndarray | None) -> None:
        """Read walk ``i``'s figures from the driver's buffers into its row (after the driver filled them and
        ``counts[i]``, ``info[i]``).

        The figures of the samples come from ``results.sample_figures`` and ``results.step_torso_means``, the
        functions ``WalkResult.summary`` and ``analysis.push.per_step_torso_mean`` call, on the same numbers as the
        ``WalkResult`` of this walk (``FastWalk.walk``), so they are the same values; ``end_elapsed`` is read as
        ``WalkResult.push_outcome`` reads it. Called by each ``walk_many`` worker thread, each on its own walks'
        rows.

        Parameters
        ----------
        i : int
            The walk.
        step_buf : numpy.ndarray
            The step buffer (``layout.STEP`` rows), at least ``counts[i]`` steps filled.
        sample_buf : numpy.ndarray or None
            The sample buffer (``layout.SAMPLE`` rows), at least ``counts[i]`` samples filled; None without samples.
        """
        k, m = int(self.counts[i, _N_SAMPLES]), int(self.counts[i, _N_STEPS])
        if m:
            done = step_buf[:m]
            self.touchdown_time[i, :m] = done[:, _TD]
            self.step_time[i, :m] = done[:, _DUR]
            self.step_length[i, :m] = done[:, _LEN]
            self.impulse_y_min[i] = done[:, _IMPULSE_Y].min()
        if not k or sample_buf is None:
            t_end = float(L.INFO.part(self.info[i], "t"))
            self.end_time[i] = t_end
            self.end_elapsed[i] = t_end - (float(self.touchdown_time[i, m - 1]) if m else 0.0)
            return
        rows = sample_buf[:k]
        t, q0 = rows[:, _T], rows[:, _TORSO]
        step = rows[:, _STEP].astype(int)  # as WalkResult.step
        self.end_time[i] = t[-1]
        self.end_elapsed[i] = float(rows[-1, _T_STEP]) if step[-1] == m + 1 else 0.0
        fig = sample_figures(t, step, q0, rows[:, _TAU], rows[:, _GRF], m, self.last)
        self.min_grf_y[i], self.peak_grf_y[i] = fig["min_grf_vertical_N"], fig["peak_grf_vertical_N"]
        self.peak_tau[i] = fig["peak_torque_Nm"]
        self.max_abs_torso[i] = np.abs(q0).max()
        if fig["required_friction"] is not None:
            self.required_friction[i] = fig["required_friction"]
        self.lift_off_samples[i] = fig["lift_off_samples"]
        self.mean_torso_deg[i] = fig["mean_torso_angle_deg"]
        self.torso_min_deg[i], self.torso_max_deg[i] = fig["torso_angle_range_deg"]
        self.step_torso_deg[i, :m] = step_torso_means(t, step, q0, m)

    def __len__(self) -> int:
        return len(self.status_code)

    @property
    def status(self) -> np.ndarray:
        """(n,) each walk's status name (``layout.DRIVER_STATUS``)."""
        return np.array(L.DRIVER_STATUS, dtype=object)[self.status_code]

    @property
    def detail(self) -> np.ndarray:
        """(n,) each walk's detail name (``layout.DRIVER_DETAILS``; '' when completed)."""
        return np.array(L.DRIVER_DETAILS, dtype=object)[self.info[:, L.INFO.index("detail")].astype(int)]

    @property
    def success(self) -> np.ndarray:
        """(n,) bool, every step walked."""
        return self.status_code == 0

    @property
    def steps_completed(self) -> np.ndarray:
        """(n,) touchdowns each walk made."""
        return self.counts[:, L.COUNTS.index("steps")].astype(int)

    @property
    def walks_per_second(self) -> float:
        """Walks of the batch per second of ``wall_time``."""
        return len(self) / self.wall_time if self.wall_time > 0 else float("nan")

    def columns(self) -> dict[str, np.ndarray]:
        """The rows as flat columns (one value per walk), for a table (pandas, polars, Parquet).

        Returns
        -------
        dict
            ``status``, ``detail``, ``status_code``, ``steps_completed``, ``t_end``, ``t_step_end``, ``step_end``,
            ``detail_value``, ``scuffs``, ``accepted``, ``rejected``, the per-walk figures (``min_grf_y``,
            ``max_abs_torso``, ``peak_grf_y``, ``required_friction``, ``lift_off_samples``, ``mean_torso_deg``,
            ``torso_min_deg``, ``torso_max_deg``, ``impulse_y_min``, ``end_time``, ``end_elapsed``),
            ``peak_tau_1`` .. ``peak_tau_4``, ``touchdown_time_1`` .. ``touchdown_time_<steps>``.
        """
        inf, sta = L.INFO.split(self.info), L.STATS.split(self.stats)
        cols = {"status": self.status, "detail": self.detail, "status_code": self.status_code.astype(int),
                "steps_completed": self.steps_completed, "t_end": inf["t"], "t_step_end": inf["t_step"],
                "step_end": inf["step"].astype(int), "detail_value": inf["value"],
                "scuffs": self.counts[:, L.COUNTS.index("scuffs")].astype(int), "accepted": sta["accepted"],
                "rejected": sta["rejected"]}
        cols.update({k: getattr(self, k) for k in _FIGURES})
        cols.update({f"peak_tau_{j + 1}": self.peak_tau[:, j] for j in range(self.peak_tau.shape[1])})
        cols.update({f"touchdown_time_{j + 1}": self.touchdown_time[:, j] for j in range(self.touchdown_time.shape[1])})
        return cols

    def row(self, i: int) -> dict:
        """Walk ``i``'s row, JSON-friendly, with its one-line message.

        Parameters
        ----------
        i : int
            The walk (0-based, in input order).

        Returns
        -------
        dict
            ``columns()``'s values for walk ``i`` (touchdown times as one list, NaN-free) and ``message``.

        Raises
        ------
        ParameterError
            ``i`` outside the batch.
        """
        n = len(self)
        if not (isinstance(i, (int, np.integer)) and -n <= i < n):
            raise ParameterError(f"`i`={i!r} is not a walk of this batch (0..{n - 1})")
        i = int(i) % n
        cols = self.columns()
        row = {k: (v[i].item() if hasattr(v[i], "item") else v[i]) for k, v in cols.items()
               if not k.startswith("touchdown_time_")}
        m = row["steps_completed"]
        row["touchdown_time"] = self.touchdown_time[i, :m].tolist()
        row["message"] = self.message(i)
        return row

    def message(self, i: int) -> str:
        """Walk ``i``'s one-line message (``driver_message``: the ``WalkResult.message`` of the same walk).

        Parameters
        ----------
        i : int
            The walk (0-based, in input order).

        Returns
        -------
        str
            The message.
        """
        inf = {k: float(v) for k, v in L.INFO.split(self.info[i]).items()}
        code = int(self.status_code[i])
        m = int(self.counts[i, _N_STEPS])
        walk = {"status": L.DRIVER_STATUS[code], "detail": L.DRIVER_DETAILS[int(inf["detail"])], "t_end": inf["t"],
                "step_end": int(inf["step"]), "t_step_end": inf["t_step"], "detail_value": inf["value"],
                "options": self.options}
        return driver_message(walk, m, int(inf["samples_dropped"]), int(inf["scuffs_dropped"]))


#: The per-walk figures of ``WalkBatch.columns`` (one value per walk each).
_FIGURES = ("min_grf_y", "max_abs_torso", "peak_grf_y", "required_friction", "lift_off_samples", "mean_torso_deg",
            "torso_min_deg", "torso_max_deg", "impulse_y_min", "end_time", "end_elapsed")


def _as_list(name: str, value, kind: type, hint: str, optional: bool = False) -> list:
    """``value`` as a list of ``kind`` (a single ``kind`` (or None if ``optional``) is a list of one)."""
    if value is None and optional:
        return [None]
    if isinstance(value, kind):
        return [value]
    if isinstance(value, (str, bytes, dict)) or not hasattr(value, "__len__"):
        raise ParameterError(f"`{name}` must be a {kind.__name__} or a sequence of them, got a {type(value).__name__}"
                             f" ({hint})")
    items = list(value)
    for i, v in enumerate(items):
        if not (isinstance(v, kind) or (optional and v is None)):
            raise ParameterError(f"`{name}[{i}]` must be a {kind.__name__}{' or None' if optional else ''}, got a "
                                 f"{type(v).__name__} ({hint})")
    return items


def _pack(items: list, n: int, vector, width: int) -> np.ndarray:
    """(n, width) rows of ``vector(item)``, a single item broadcast; each distinct object packed once."""
    if len(items) == 1:
        return np.ascontiguousarray(np.broadcast_to(np.asarray(vector(items[0]), dtype=float), (n, width)))
    out = np.empty((n, width))
    seen: dict = {}
    for i, item in enumerate(items):
        v = seen.get(id(item))
        if v is None:
            v = seen[id(item)] = np.asarray(vector(item), dtype=float)
        out[i] = v
    return out
