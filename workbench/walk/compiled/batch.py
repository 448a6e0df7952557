"""The compiled engine's batch rows: ``WalkBatch``, one summary row per walk of ``FastWalk.walk_many``, and the
helpers that pack a batch's per-walk inputs; ``driver_message``, the one-line message of a driver's walk.

``FastWalk.walk_many`` (``workbench.walk.compiled.fastwalk``) checks and packs a batch once and fills a ``WalkBatch``
from the driver; this module holds what needs no driver.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from workbench.core import layout as L
from workbench.core.errors import ParameterError
from workbench.core.verdict import walk_message

__all__ = ["WalkBatch", "driver_message"]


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

    Attributes
    ----------
    status_code : numpy.ndarray
        (n,) int, the index of each walk's status in ``layout.DRIVER_STATUS`` (0 ``completed``).
    touchdown_time : numpy.ndarray
        (n, steps) walk time of each touchdown (s); NaN after the last one.
    counts, info, stats : numpy.ndarray
        (n, 4), (n, 8), (n, 8): the driver's ``layout.COUNTS``, ``layout.INFO`` and ``layout.STATS`` rows.
    x_end : numpy.ndarray
        (n, 10) the state at the stop (post-impact after the last step).
    min_grf_y, max_abs_torso : numpy.ndarray
        (n,) the smallest vertical ground force (N) and the largest |q0| (rad) over the samples; NaN without samples.
    peak_tau : numpy.ndarray
        (n, 4) the largest |tau| per joint over the samples (N m); NaN without samples.
    options : dict
        The driver's options by name (shared by every walk).
    wall_time : float
        Seconds of the whole ``walk_many`` call.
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
    options: dict
    wall_time: float = 0.0
    x_post: np.ndarray | None = None

    @classmethod
    def empty(cls, n: int, steps: int, plan) -> WalkBatch:
        """Rows for ``n`` walks of ``steps`` steps, to be filled by the driver.

        Parameters
        ----------
        n : int
            Walks.
        steps : int
            Steps per walk.
        plan : fastwalk._Plan
            The batch's options (its ``opts``, the driver's options by name).

        Returns
        -------
        WalkBatch
            Touchdown times and sampled extremes NaN, counters zero.
        """
        nan = np.full
        return cls(np.zeros(n, dtype=np.int8), nan((n, steps), np.nan), np.zeros((n, L.COUNTS.size), dtype=np.intc),
                   np.zeros((n, L.INFO.size)), np.zeros((n, L.STATS.size), dtype=np.int_),
                   np.zeros((n, L.STATE.size)), nan(n, np.nan), nan((n, 4), np.nan), nan(n, np.nan),
                   dict(plan.opts))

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
            ``detail_value``, ``scuffs``, ``accepted``, ``rejected``, ``min_grf_y``, ``max_abs_torso``,
            ``peak_tau_1`` .. ``peak_tau_4``, ``touchdown_time_1`` .. ``touchdown_time_<steps>``.
        """
        inf, sta = L.INFO.split(self.info), L.STATS.split(self.stats)
        cols = {"status": self.status, "detail": self.detail, "status_code": self.status_code.astype(int),
                "steps_completed": self.steps_completed, "t_end": inf["t"], "t_step_end": inf["t_step"],
                "step_end": inf["step"].astype(int), "detail_value": inf["value"],
                "scuffs": self.counts[:, L.COUNTS.index("scuffs")].astype(int), "accepted": sta["accepted"],
                "rejected": sta["rejected"], "min_grf_y": self.min_grf_y, "max_abs_torso": self.max_abs_torso}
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
        inf = L.INFO.split(self.info[i])
        row["message"] = driver_message(dict(row, options=self.options), m, int(inf["samples_dropped"]),
                                        int(inf["scuffs_dropped"]))
        return row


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
