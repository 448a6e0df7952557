"""What a walk computed: time series, per-step records, scuffs and the verdict (``WalkResult``), saved and loaded
with a content hash."""

from __future__ import annotations

import hashlib
import zipfile
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from workbench._version import __version__
from workbench.core.errors import ParameterError, WorkbenchError
from workbench.core.layout import Q0
from workbench.core.result import Result
from workbench.core.verdict import STATUSES

__all__ = ["STATUSES", "StepRecords", "WalkResult", "ResultFileError", "OnDemand", "ON_DEMAND", "push_outcome_of",
           "sample_figures", "step_torso_means"]




class OnDemand:
    """A ``WalkResult`` series that an engine may give as a pending computation, resolved when first read.

    The value stored is an array, or an object with ``resolve()`` returning a dict of arrays by series name (one
    computation gives ``tau``, ``s`` and ``grf`` together: the compiled walk's one vectorised pass over its samples).
    A reader always sees the array; pickling and saving resolve first.
    """

    __slots__ = ("name", "slot")

    def __set_name__(self, owner, name):
        self.name, self.slot = name, "_" + name

    def __get__(self, obj, owner=None):
        if obj is None:  # a dataclass field without a default
            raise AttributeError(self.name)
        try:
            value = obj.__dict__[self.slot]
        except KeyError:
            raise AttributeError(self.name) from None
        if not hasattr(value, "resolve"):
            return value
        for key, arr in value.resolve().items():
            if hasattr(obj.__dict__.get("_" + key), "resolve"):  # still pending: an assigned value is kept
                obj.__dict__["_" + key] = arr
        return obj.__dict__[self.slot]

    def __set__(self, obj, value):
        obj.__dict__[self.slot] = value


@dataclass
class StepRecords:
    """What each touchdown recorded: one row per completed step (K of them), numpy arrays.

    Attributes
    ----------
    touchdown_time : numpy.ndarray
        (K,) walk time of the touchdown (s).
    step_time : numpy.ndarray
        (K,) the step's duration (s).
    step_length : numpy.ndarray
        (K,) the swing foot's x relative to the stance foot at touchdown (m).
    q_minus, dq_minus : numpy.ndarray
        (K, 5) the state just before the impact, in the old labelling.
    q_plus, dq_plus : numpy.ndarray
        (K, 5) the state just after the impact, in the new labelling (the next step's initial state).
    impulse : numpy.ndarray
        (K, 2) the impact's impulse on the new stance foot (x, y; N s).
    trailing_foot_velocity : numpy.ndarray
        (K, 2) the old stance foot's velocity just after the impact (m/s); y < 0 would push it into the ground
        (the compiled engine computes it when first read, ``OnDemand``).
    """

    touchdown_time: np.ndarray  # walk time of the touchdown (s)
    step_time: np.ndarray  # duration of the step (s)
    step_length: np.ndarray  # swing foot x relative to the stance foot at touchdown (m)
    q_minus: np.ndarray  # (K, 5) pre-impact, old labelling
    dq_minus: np.ndarray
    q_plus: np.ndarray  # (K, 5) post-impact, new labelling
    dq_plus: np.ndarray
    impulse: np.ndarray  # (K, 2) on the new stance foot (N s)
    trailing_foot_velocity: np.ndarray = OnDemand()  # (K, 2) old stance foot's velocity after the impact (m/s)

    @classmethod
    def empty(cls) -> StepRecords:
        """Records of no step (K = 0), with the right shapes.

        Returns
        -------
        StepRecords
            Every array with zero rows.
        """
        return cls(np.zeros(0), np.zeros(0), np.zeros(0), *(np.zeros((0, 5)),) * 4, np.zeros((0, 2)),
                   np.zeros((0, 2)))

    def __len__(self) -> int:
        return len(self.touchdown_time)

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_trailing_foot_velocity"] = self.trailing_foot_velocity  # resolved, never pickled pending
        return state


_SERIES = ("t", "t_step", "step", "q", "dq", "tau", "s", "grf", "couple", "stance_x")
#: the series an engine may hand over pending: computed when first read (``OnDemand``)
ON_DEMAND = ("tau", "s", "grf")



#: The vertical force (N) above which a sample counts for the friction needed in single support.
FRICTION_FY_MIN = 1e-9


def sample_figures(t, step, q0, tau, grf, steps_completed: int, last: int) -> dict[str, Any]:
    """The headline figures of a walk's samples (``WalkResult.summary``'s, and ``WalkBatch.record``'s of the
    driver's buffers: one function, so the same values).

    Parameters
    ----------
    t, step, q0 : numpy.ndarray
        (N,) the samples' walk time (s), step (1-based) and torso angle (rad); N >= 1.
    tau, grf : numpy.ndarray
        (N, 4) the torques (N m) and (N, 2) the ground force (x, y; N).
    steps_completed : int
        Touchdowns made.
    last : int
        The torso angle's figures are over the samples of the last ``last`` complete steps (of step 1 when none is
        complete).

    Returns
    -------
    dict
        ``averaged_over_steps``, ``mean_torso_angle_deg`` (the time average, trapezoids), ``torso_angle_range_deg``
        ([min, max]), ``peak_torque_Nm`` (4, max |tau| per joint), ``peak_grf_vertical_N``,
        ``min_grf_vertical_N``, ``peak_grf_horizontal_N`` (max |F_x|), ``required_friction`` (max |F_x| / F_y
        over the samples with F_y > ``FRICTION_FY_MIN``; None without one) and ``lift_off_samples`` (F_y < 0);
        plain floats and ints.
    """
    n = steps_completed
    first = max(1, n - last + 1)
    sel = (step >= first) & (step <= max(n, 1))
    deg, ts = np.degrees(q0[sel]), t[sel]
    span = np.ptp(ts)
    fy, fx = grf[:, 1], grf[:, 0]
    pos = fy > FRICTION_FY_MIN
    return {"averaged_over_steps": n - first + 1 if n else 0,
            "mean_torso_angle_deg": float(np.trapezoid(deg, ts) / span) if span > 0 else float(deg.mean()),
            "torso_angle_range_deg": [float(deg.min()), float(deg.max())],
            "peak_torque_Nm": [float(v) for v in np.abs(tau).max(axis=0)],
            "peak_grf_vertical_N": float(fy.max()), "min_grf_vertical_N": float(fy.min()),
            "peak_grf_horizontal_N": float(np.abs(fx).max()),
            "required_friction": float(np.max(np.abs(fx[pos]) / fy[pos])) if pos.any() else None,
            "lift_off_samples": int(np.sum(fy < 0))}


def step_torso_means(t, step, q0, steps_completed: int) -> np.ndarray:
    """The time-averaged torso angle (deg) of each complete step, over its samples (trapezoids; the plain mean of
    a step whose samples span no time): ``analysis.push.per_step_torso_mean``'s and ``WalkBatch.record``'s.

    Parameters
    ----------
    t, step, q0 : numpy.ndarray
        (N,) the samples' walk time (s), step (1-based) and torso angle (rad).
    steps_completed : int
        Touchdowns made: steps 1 .. ``steps_completed`` are averaged.

    Returns
    -------
    numpy.ndarray
        (steps_completed,) the means (deg).

    Raises
    ------
    ParameterError
        A complete step without a sample.
    """
    n = int(steps_completed)
    out = np.empty(n)
    if not n:
        return out
    deg = np.degrees(q0)
    ks = np.arange(1, n + 1)
    if np.all(step[1:] >= step[:-1]):  # in time order (always): each step's samples are one run
        lo, hi = np.searchsorted(step, ks, "left"), np.searchsorted(step, ks, "right")
    else:  # each step from its first sample to its last
        runs = [np.flatnonzero(step == k) for k in ks]
        lo = [r[0] if r.size else 0 for r in runs]
        hi = [r[-1] + 1 if r.size else 0 for r in runs]
    for j in range(n):
        a, b = int(lo[j]), int(hi[j])
        if b <= a:
            raise ParameterError(f"`k`={j + 1} is not a step of this walk (steps 1..{int(step.max(initial=0))})")
        ts, d = t[a:b], deg[a:b]
        out[j] = np.trapezoid(d, ts) / (ts[-1] - ts[0]) if ts[-1] > ts[0] else d.mean()
    return out


def push_outcome_of(push, steps_completed: int, success: bool, status: str, step_time, end_elapsed: float):
    """Whether a push acted on a walk, and why not, from the walk's figures (``WalkResult.push_outcome``'s rule, for
    a walk known by its figures only, e.g. a ``WalkBatch`` row).

    A push acted when its couple is at least ``PUSH_TORQUE_MIN`` and the walk was still in step ``push.step``
    strictly after ``push.start`` into it.

    Parameters
    ----------
    push : PushParams
        The push.
    steps_completed : int
        Touchdowns the walk made.
    success : bool
        Whether it walked every step asked for.
    status : str
        How it ended (for the reason).
    step_time : array_like
        (steps_completed,) each step's duration (s).
    end_elapsed : float
        Time into step ``steps_completed + 1`` when the walk ended (s; read only when it ended in the push step).

    Returns
    -------
    tuple
        (applied, reason): a bool, and why the push never acted ('' when it did).
    """
    from workbench.walk.options import PUSH_TORQUE_MIN

    if not push.acts:
        return False, f"its couple {push.torque:g} N m is below PUSH_TORQUE_MIN = {PUSH_TORQUE_MIN:g} N m"
    n, k = steps_completed, push.step
    if n >= k:
        elapsed = float(step_time[k - 1])
    elif n == k - 1 and not success:  # the walk ended in the push step
        elapsed = float(end_elapsed)
    elif success:
        return False, f"it was due in step {k}, beyond the {n} step{'s' if n != 1 else ''} walked"
    else:
        return False, f"it was due in step {k} but the walk ended early, in step {n + 1} ({status})"
    if not elapsed > push.start:
        how = "touched down" if n >= k else "ended"
        return False, (f"it was due {push.start:g} s into step {k} but that step {how} {elapsed:g} s into it")
    return True, ""


@dataclass
class WalkResult(Result):
    """What a walk computed, up to its end (numpy only): a ``workbench.core.result.Result``.

    A failure is a status with the data up to it, never an exception. The time series have one row per sample (N);
    samples at a touchdown appear twice: pre-impact (the end of a step) and post-impact (the start of the next).

    Attributes
    ----------
    t : numpy.ndarray
        (N,) walk time (s).
    t_step : numpy.ndarray
        (N,) time since the last touchdown (s), the reference's clock.
    step : numpy.ndarray
        (N,) the step each sample belongs to (1-based).
    q, dq : numpy.ndarray
        (N, 5) the state, each in its step's own labelling (rad, rad/s).
    tau : numpy.ndarray
        (N, 4) the torques (N m).
    s : numpy.ndarray
        (N, 4) the sliding variables.
    grf : numpy.ndarray
        (N, 2) the stance-foot force (x, y) on the robot (N). The compiled engine computes ``tau``, ``s`` and
        ``grf`` when one of them is first read, in one pass over the samples (``OnDemand``): a walk read only for
        its verdict and steps never pays for them.
    couple : numpy.ndarray
        (N,) the external couple on the torso (N m; the push).
    stance_x : numpy.ndarray
        (N,) world x of the stance foot (m).
    steps : StepRecords
        One row per touchdown.
    scuffs : list of dict
        Each time the swing foot dipped below the ground behind the stance foot: ``step``, ``t_start`` (walk time,
        s), ``t_step`` (into the step, s) and ``depth`` (m, the deepest point); the same keys on both engines (the
        CVODES engine sees a dip at its output samples, the compiled one where it crosses).
    status : str
        How the walk ended: a key of ``STATUSES`` (``"completed"`` when every step requested was walked).
    message : str
        One line saying how and when it ended, naming the limit crossed.
    meta : dict
        The inputs: parameters of the plant, model, gait, gains, push and options, the engine used, ...
    wall_time_s : float
        Seconds the walk took.
    detail : str
        The status's cause, a key of ``verdict.DETAILS`` ('' when completed).
    engine : dict
        What the walk engine reports besides (the compiled driver's counters, and its trace when asked for).
    """

    t: np.ndarray
    t_step: np.ndarray
    step: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    tau: np.ndarray = OnDemand()
    s: np.ndarray = OnDemand()
    grf: np.ndarray = OnDemand()
    couple: np.ndarray
    stance_x: np.ndarray
    steps: StepRecords
    scuffs: list = field(default_factory=list)
    status: str = "completed"
    message: str = ""
    meta: dict = field(default_factory=dict)
    wall_time_s: float = 0.0
    detail: str = ""
    engine: dict = field(default_factory=dict)

    kind = "walk"

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        for name in ON_DEMAND:  # a pending computation holds the engine's buffers: resolved, never pickled
            state["_" + name] = getattr(self, name)
        return state

    @property
    def success(self) -> bool:
        """Whether every step requested was walked (``status == "completed"``)."""
        return self.status == "completed"

    @property
    def steps_completed(self) -> int:
        """How many touchdowns the walk made."""
        return len(self.steps)

    @property
    def stance_y(self) -> np.ndarray:
        """(N,) world height of the stance foot (m): the rises of ``meta["ground"]`` up to each sample's step (0 on
        flat ground)."""
        rise = np.asarray(self.meta.get("ground") or [], dtype=float)
        heights = np.concatenate([[0.0], np.cumsum(rise)])
        return heights[np.clip(np.asarray(self.step, dtype=int) - 1, 0, len(heights) - 1)]

    def step_slice(self, k: int) -> slice:
        """The samples of one step.

        Parameters
        ----------
        k : int
            The step (1-based).

        Returns
        -------
        slice
            Into the time series (``walk.q[walk.step_slice(3)]``).

        Raises
        ------
        ParameterError
            The walk has no sample of step ``k``.
        """
        idx = np.flatnonzero(self.step == k)
        if idx.size == 0:
            raise ParameterError(f"`k`={k} is not a step of this walk (steps 1..{int(self.step.max(initial=0))})")
        return slice(int(idx[0]), int(idx[-1]) + 1)

    def push_outcome(self, push=None) -> tuple[bool | None, str]:
        """Whether the push acted on this walk, and why not.

        A push acted when its couple is at least ``PUSH_TORQUE_MIN`` and the walk was still in step ``push.step``
        strictly after ``push.start`` into it. It never acted when it is (nearly) zero, due in a step the walk never
        reached (beyond the steps asked for, or after the walk ended early), or due after that step's touchdown.
        Judged from the step records and the end of the walk, so a walk without samples is judged too.

        Parameters
        ----------
        push : PushParams, optional
            The push (default: the one in ``meta``, as ``Walker.walk`` records it).

        Returns
        -------
        tuple
            (applied, reason): ``applied`` None when the walk had no push (``reason`` ''), else a bool; ``reason``
            says why a push never acted ('' when it did).
        """
        from workbench.walk.options import PushParams

        if push is None:
            given = self.meta.get("push")
            if not given:
                return None, ""
            push = PushParams(**given)
        n = self.steps_completed
        if self.t.size:  # the time into step n + 1 at the end
            end_elapsed = float(self.t_step[-1]) if self.step[-1] == n + 1 else 0.0
        else:
            end = self.engine.get("t_end")
            begin = float(self.steps.touchdown_time[n - 1]) if n else 0.0
            end_elapsed = float(end) - begin if end is not None else 0.0
        return push_outcome_of(push, n, self.success, self.status, self.steps.step_time, end_elapsed)

    def summary(self, last: int = 20) -> dict[str, Any]:
        """Headline numbers of the walk, JSON-friendly.

        Parameters
        ----------
        last : int, optional
            Averages (torso angle, speed) are over the last ``last`` complete steps (default 20).

        Returns
        -------
        dict
            Strict-JSON-safe: ``status``, ``success``, ``message``, ``wall_time_s`` (s), ``steps_completed`` and,
            when there are samples: the mean and range of the torso angle (deg), the last step's time (s) and length
            (m), the mean speed (m/s), peak torques (N m), vertical and horizontal ground forces (N), the friction
            needed in single support and at the impacts, the smallest vertical impulse (N s), scuffs and lift-off
            samples. A walk with a push (in ``meta``) also has ``push_applied`` (see :meth:`push_outcome`) and, when
            the push never acted, ``push_never_acted`` saying why.
        """
        n = self.steps_completed
        out: dict[str, Any] = {"steps_completed": n}
        applied, why = self.push_outcome()
        if applied is not None:
            out["push_applied"] = applied
            if not applied:
                out["push_never_acted"] = why
        if self.t.size == 0:
            return self._summary(out)
        fig = sample_figures(self.t, self.step, self.q[:, Q0], self.tau, self.grf, n, last)
        out.update({k: fig[k] for k in ("averaged_over_steps", "mean_torso_angle_deg", "torso_angle_range_deg")})
        out["step_time_s"] = float(self.steps.step_time[-1]) if n else None
        out["step_length_m"] = float(self.steps.step_length[-1]) if n else None
        out["mean_speed_m_s"] = float(self.steps.step_length[-last:].sum() / self.steps.step_time[-last:].sum()) \
            if n else None
        out.update({k: fig[k] for k in ("peak_torque_Nm", "peak_grf_vertical_N", "min_grf_vertical_N",
                                        "peak_grf_horizontal_N", "required_friction")})
        if n:
            out["impulse_vertical_min_Ns"] = float(self.steps.impulse[:, 1].min())
            out["required_friction_impact"] = float(np.max(np.abs(self.steps.impulse[:, 0]) / self.steps.impulse[:, 1]))
            out["trailing_foot_down_at_impact"] = int(np.sum(self.steps.trailing_foot_velocity[:, 1] < 0))
        out["scuffs"] = len(self.scuffs)
        out["pinned"] = bool(self.meta.get("options", {}).get("pinned", False))
        out["lift_off_samples"] = fig["lift_off_samples"]
        return self._summary(out)

    def report(self, last: int = 20) -> str:
        """The walk for a person: the verdict, then the headline numbers of :meth:`summary`.

        Parameters
        ----------
        last : int, optional
            As in :meth:`summary`.

        Returns
        -------
        str
            ``walk: <status>: <message>``, then a few lines.
        """
        s = self.summary(last)

        def f(key, spec=".4f"):
            return "n/a" if s.get(key) is None else format(s[key], spec)

        lines = [f"walk: {s['status']}: {s['message']}",
                 f"  {s['steps_completed']} steps in {f('wall_time_s', '.2f')} s (engine {self.meta.get('method')})"]
        if s["steps_completed"]:
            lines.append(f"  last step {f('step_time_s')} s, {f('step_length_m')} m; mean speed {f('mean_speed_m_s')} "
                         f"m/s; mean torso angle {f('mean_torso_angle_deg', '.3f')} deg (last "
                         f"{s['averaged_over_steps']} steps)")
        if "peak_torque_Nm" in s:
            lines.append(f"  peak |tau| {', '.join(f'{v:.1f}' for v in s['peak_torque_Nm'])} N m; vertical GRF in "
                         f"[{f('min_grf_vertical_N', '.1f')}, {f('peak_grf_vertical_N', '.1f')}] N; scuffs "
                         f"{s['scuffs']}")
        if s.get("push_applied") is False:
            lines.append(f"  the push never acted: {s['push_never_acted']}")
        return "\n".join(lines)

    def save(self, path: str | Path) -> Path:
        """Write the arrays to ``path`` and the rest (parameters, versions, status, summary, the arrays' sha256) to the
        same name with ``.json`` for ``.npz``; returns the .npz path.

        ``path`` is a file name, never a stem: ``.npz`` is appended unless the name already ends with it, so no text is
        dropped (``run.1`` -> ``run.1.npz`` + ``run.1.json``; ``run.json`` names the same pair as ``run.npz``).
        Each file is written atomically, the .npz first; a kill between the two leaves a pair whose hash disagrees,
        which :meth:`load` refuses.

        Parameters
        ----------
        path : str or pathlib.Path
            The file name (folders are created if missing).

        Returns
        -------
        pathlib.Path
            The ``.npz`` written (the ``.json`` is beside it).
        """
        from workbench.core.fileio import atomic_write_bytes, atomic_write_json, npz_bytes

        npz, js = _pair(path)
        arrays = self._arrays()
        meta = {"status": self.status, "detail": self.detail, "message": self.message, "scuffs": self.scuffs,
                "wall_time_s": self.wall_time_s, "engine": self.engine,
                "meta": self.meta, "sha256": _arrays_sha256(arrays), "summary": self.summary(),
                "versions": {"workbench": __version__, "casadi": ca.__version__, "numpy": np.__version__}}
        npz.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(npz, npz_bytes(arrays))
        atomic_write_json(js, meta, default=_jsonable)
        return npz

    def _arrays(self) -> dict[str, np.ndarray]:
        arrays = {k: getattr(self, k) for k in _SERIES}
        arrays.update({f"steps_{f.name}": getattr(self.steps, f.name) for f in fields(StepRecords)})
        return arrays

    @classmethod
    def load(cls, path: str | Path) -> WalkResult:
        """Read a walk written by :meth:`save` (``path``: its .npz or .json, or the name given to ``save``).

        The arrays' sha256 is recomputed and compared with the one in the .json: a pair from two different walks (a
        copy gone wrong, a run killed between its two writes) raises ``ResultFileError``, as do missing or unreadable
        files.

        Parameters
        ----------
        path : str or pathlib.Path
            The ``.npz``, the ``.json``, or the name given to ``save``.

        Returns
        -------
        WalkResult
            The walk as saved.

        Raises
        ------
        ResultFileError
            A file is missing or unreadable, or the arrays do not match the hash in the ``.json``.
        """
        from workbench.core.fileio import loads_json

        npz, js = _pair(path, loading=True)
        try:
            with np.load(npz, allow_pickle=False) as data:
                arrays = {k: data[k] for k in data.files}
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
            raise ResultFileError(f"walk arrays `{npz}` cannot be read ({type(exc).__name__}: {exc})") from None
        try:
            meta = loads_json(js.read_text())
            digest = meta["sha256"]
            if "wall_time_s" not in meta and "wall_time" in meta:  # saved before `wall_time` became `wall_time_s`
                meta["wall_time_s"] = meta["wall_time"]
            missing = [k for k in ("scuffs", "status", "message", "meta", "wall_time_s") if k not in meta]
            if missing:
                raise KeyError(f"no {missing}")
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise ResultFileError(f"walk metadata `{js}` cannot be read ({type(exc).__name__}: {exc})") from None
        names = set(_SERIES) | {f"steps_{f.name}" for f in fields(StepRecords)}
        if set(arrays) != names:
            raise ResultFileError(f"`{npz}` does not hold a walk: arrays {sorted(set(arrays) ^ names)} differ")
        if _arrays_sha256(arrays) != digest:
            raise ResultFileError(f"`{npz}` does not match `{js}`: the arrays' sha256 differs from the one stored "
                                  "(files from different walks, or a save that was interrupted)")
        steps = StepRecords(**{f.name: arrays[f"steps_{f.name}"] for f in fields(StepRecords)})
        return cls(**{k: arrays[k] for k in _SERIES}, steps=steps, scuffs=meta["scuffs"], status=meta["status"],
                   message=meta["message"], meta=meta["meta"], wall_time_s=meta["wall_time_s"],
                   detail=meta.get("detail", ""), engine=meta.get("engine", {}))


class ResultFileError(WorkbenchError, ValueError):
    """A saved walk cannot be read back: a file is missing or unreadable, or the arrays do not match their hash."""


def _pair(path: str | Path, loading: bool = False) -> tuple[Path, Path]:
    """(.npz, .json) of a saved walk: ``.npz`` appended unless already there (``load`` also takes the .json)."""
    path = Path(path)
    if path.suffix == ".json":  # the pair's other name: save("a.json") and load("a.json") both mean a.npz + a.json
        path = path.with_suffix(".npz")
    if path.suffix != ".npz":
        path = path.with_name(path.name + ".npz")
    return path, path.with_suffix(".json")


def _arrays_sha256(arrays: dict[str, np.ndarray]) -> str:
    """sha256 over the arrays' names and raw bytes in name order (independent of the zip container's timestamps)."""
    digest = hashlib.sha256()
    for k in sorted(arrays):
        digest.update(k.encode())
        digest.update(np.ascontiguousarray(arrays[k]).tobytes())
    return digest.hexdigest()


def _jsonable(x):
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    raise TypeError(f"not JSON serialisable: {type(x)}")
