"""The worker side of ``workbench sweep``: a batch of points in, one row per point out.

:func:`evaluate_batch` is what a local worker process or a Dask worker runs: it takes the spec's plain form
(``SweepSpec.normalized()``) and a list of ``(point, axis values)``, walks each point and returns its row
(``COLUMNS`` plus the axis values). A point that fails in any way (a gait it cannot reach, gains whose M of eq 31 is
singular, an exception) is a row with its ``status`` and ``message``, never an exception out of the batch. Each
process keeps its ``Walker`` and compiled walk per plant, model, gait and controller between batches (a few, least
recently used dropped), so a batch costs its walks and little else.

Two routes to a row, with the same values. The batched route (the default) serves the points on the compiled
engine when the spec measures only the walk: their inputs are checked point by point (``WalkEngine.check_inputs``),
then the points of the batch that share a plant, model, gait, controller and options walk in one
``FastWalk.walk_many`` call (their gains and pushes per walk) and each row is read from its ``WalkBatch`` row
(:func:`row_of_batch`: the figures ``WalkBatch.record`` took from the driver's buffers). The walk route walks one
point at a time into a ``WalkResult`` (``FastWalk.walk``, or ``Walker.walk`` on CVODES) and reads its row from it
(:func:`row_of_walk`); it serves the points on CVODES, the specs that measure ``floquet`` or ``margin``, a group
whose ``walk_many`` call fails, and every point with ``batched=False``. Both run the same driver on the same
inputs and read the same numbers with the same operations, so their rows agree column for column (``wall_time_s``
aside); the undisturbed walk that ``recovered`` is judged against is walked by the walk route in both, once per
process and walker.

Every column is a deterministic function of the spec and the point (the routes, local and Dask, and the batch
sizes give the same rows) except ``wall_time_s``.
"""

from __future__ import annotations

import json
import math
import time
import warnings
from collections import OrderedDict

import numpy as np

from workbench.core.errors import SingularMatrixError, WorkbenchError

__all__ = ["COLUMNS", "evaluate_batch", "row_of_walk", "row_of_batch"]

#: The fixed columns of a sweep's table: name -> (pyarrow type name, meaning); the axis columns follow.
COLUMNS = {
    "point": ("int64", "the point's index in the sweep's order"),
    "status": ("string", "how the walk ended (workbench.core.verdict), or singular_M, invalid (a point the robot "
                         "or gait cannot take, e.g. an unreachable gait), error (an exception)"),
    "detail": ("string", "the status's cause (hip, grf, impulse, ...; the exception's class for error)"),
    "message": ("string", "one line saying how and when the walk ended"),
    "steps_requested": ("int64", "steps asked for"),
    "steps_completed": ("int64", "touchdowns made"),
    "t_end_s": ("float64", "walk time at the end (s)"),
    "min_grf_y_N": ("float64", "smallest vertical ground force (N); < 0 a point foot lifts off"),
    "peak_grf_y_N": ("float64", "largest vertical ground force (N)"),
    "peak_tau_Nm": ("float64", "largest |torque| of the four joints (N m)"),
    "required_friction": ("float64", "max |F_x| / F_y in single support"),
    "impulse_y_min_Ns": ("float64", "smallest vertical touchdown impulse (N s)"),
    "mean_torso_deg": ("float64", "mean torso angle over the last `last` steps (deg)"),
    "last_step_torso_deg": ("float64", "mean torso angle of the last complete step (deg): the limit cycle's"),
    "torso_min_deg": ("float64", "smallest torso angle (deg)"),
    "torso_max_deg": ("float64", "largest torso angle (deg)"),
    "step_time_s": ("float64", "the last step's duration (s)"),
    "step_length_m": ("float64", "the last step's length (m)"),
    "lift_off_samples": ("int64", "samples with F_y < 0 (a pinned walk goes on through them)"),
    "push_applied": ("bool", "with a push: whether it acted (analysis.push.push_applied; False for a couple below "
                             "PUSH_TORQUE_MIN, a step never reached or an onset after that step's touchdown)"),
    "recovered": ("bool", "with a push that acted: the walk completed and settled back within 0.05 deg of the "
                          "undisturbed cycle's mean torso angle (reproduce.recovery); empty when it never acted"),
    "steps_to_recover": ("int64", "steps after the push until it stays settled"),
    "limit_torso_deg": ("float64", "the undisturbed walk's last-step mean torso angle (deg), for `recovered`"),
    "spectral_radius": ("float64", "measures floquet: the walking cycle's largest |Floquet multiplier|"),
    "frozen_margin": ("float64", "measures margin: the frozen-time margin min_t -max Re eig A(t) (1/s)"),
    "wall_time_s": ("float64", "seconds this point took (the only column that varies between runs)"),
}

#: Most walks of one ``walk_many`` call (a larger group is walked in several: the batch's rows stay small).
WALKS_PER_CALL = 1024
_CACHE_SIZE = 8
_walkers: OrderedDict = OrderedDict()
_fast: OrderedDict = OrderedDict()
_limits: OrderedDict = OrderedDict()
_margins: OrderedDict = OrderedDict()
_specs: OrderedDict = OrderedDict()
_tables: OrderedDict = OrderedDict()
_maps: OrderedDict = OrderedDict()


def _cached(cache: OrderedDict, key, build):
    if key in cache:
        cache.move_to_end(key)
        return cache[key]
    value = build()
    cache[key] = value
    while len(cache) > _CACHE_SIZE:
        cache.popitem(last=False)
    return value


def _empty_row(k: int, steps: int) -> dict:
    row = {name: None for name in COLUMNS}
    row.update(point=int(k), steps_requested=int(steps), steps_completed=0, detail="", message="")
    return row


def _one_line(err: BaseException) -> str:
    text = (str(err) or type(err).__name__).strip().splitlines()
    return text[0] if text else type(err).__name__


def _finite(x) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def row_of_walk(row: dict, r, push, last: int, limit_deg: float | None) -> dict:
    """Fill a row's outcome and headline columns from a ``WalkResult``.

    Parameters
    ----------
    row : dict
        The row (its ``point`` and ``steps_requested`` set).
    r : WalkResult
        The walk.
    push : PushParams or None
        Its push.
    last : int
        Steps averaged for ``mean_torso_deg``.
    limit_deg : float or None
        The undisturbed cycle's last-step mean torso angle (deg); None: ``recovered`` is not judged.

    Returns
    -------
    dict
        ``row``, filled.
    """
    from workbench.analysis.push import per_step_torso_mean, push_applied, recovery

    n = r.steps_completed
    row.update(status=r.status, detail=r.detail or "", message=r.message, steps_completed=int(n))
    applied = None if push is None else push_applied(r, push)
    row["push_applied"] = applied
    if n:
        row.update(step_time_s=_finite(r.steps.step_time[-1]), step_length_m=_finite(r.steps.step_length[-1]),
                   impulse_y_min_Ns=_finite(r.steps.impulse[:, 1].min()), t_end_s=_finite(r.steps.touchdown_time[-1]))
    if r.t.size == 0:  # no time series (DriverOptions(samples=False))
        end = r.engine.get("t_end")
        if end is not None:
            row["t_end_s"] = _finite(end)
        return row
    s = r.summary(last)
    row.update(t_end_s=_finite(r.t[-1]), min_grf_y_N=s["min_grf_vertical_N"], peak_grf_y_N=s["peak_grf_vertical_N"],
               peak_tau_Nm=float(max(s["peak_torque_Nm"])), required_friction=s["required_friction"],
               mean_torso_deg=s["mean_torso_angle_deg"], torso_min_deg=s["torso_angle_range_deg"][0],
               torso_max_deg=s["torso_angle_range_deg"][1], lift_off_samples=s["lift_off_samples"])
    if n:
        row["last_step_torso_deg"] = _finite(per_step_torso_mean(r)[-1])
    if push is not None and limit_deg is not None:
        row["limit_torso_deg"] = float(limit_deg)
        if applied:  # a push that never acted has nothing to recover from: `recovered` stays empty (None)
            ok, after = recovery(r, push, limit_deg)
            row.update(recovered=bool(ok), steps_to_recover=None if after is None else int(after))
    return row


def row_of_batch(row: dict, batch, i: int, push, limit_deg: float | None) -> dict:
    """Fill a row's outcome and headline columns from walk ``i`` of a ``WalkBatch`` (:func:`row_of_walk`'s values).

    Parameters
    ----------
    row : dict
        The row (its ``point`` and ``steps_requested`` set).
    batch : WalkBatch
        The batch (``FastWalk.walk_many``, its ``last`` the spec's).
    i : int
        The walk in the batch.
    push : PushParams or None
        Its push.
    limit_deg : float or None
        The undisturbed cycle's last-step mean torso angle (deg); None: ``recovered`` is not judged.

    Returns
    -------
    dict
        ``row``, filled.
    """
    from workbench.analysis.push import recovery_of
    from workbench.core.layout import COUNTS
    from workbench.walk.results import push_outcome_of

    n = int(batch.steps_completed[i])
    status, success = str(batch.status[i]), bool(batch.success[i])
    row.update(status=status, detail=str(batch.detail[i]) or "", message=batch.message(i), steps_completed=n)
    applied = None if push is None else bool(
        push_outcome_of(push, n, success, status, batch.step_time[i, :n], batch.end_elapsed[i])[0])
    row["push_applied"] = applied
    if n:
        row.update(step_time_s=_finite(batch.step_time[i, n - 1]), step_length_m=_finite(batch.step_length[i, n - 1]),
                   impulse_y_min_Ns=_finite(batch.impulse_y_min[i]))
    row["t_end_s"] = _finite(batch.end_time[i])
    if not batch.counts[i, COUNTS.index("samples")]:  # no time series
        return row
    lift_offs = int(batch.lift_off_samples[i])
    row.update(min_grf_y_N=_finite(batch.min_grf_y[i]), peak_grf_y_N=_finite(batch.peak_grf_y[i]),
               peak_tau_Nm=_finite(batch.peak_tau[i].max()), required_friction=_finite(batch.required_friction[i]),
               mean_torso_deg=_finite(batch.mean_torso_deg[i]), torso_min_deg=_finite(batch.torso_min_deg[i]),
               torso_max_deg=_finite(batch.torso_max_deg[i]), lift_off_samples=lift_offs)
    if n:
        row["last_step_torso_deg"] = _finite(batch.step_torso_deg[i, n - 1])
    if push is not None and limit_deg is not None:
        row["limit_torso_deg"] = float(limit_deg)
        if applied:
            ok, after = recovery_of(batch.step_torso_deg[i, :n], success, applied, push, limit_deg)
            row.update(recovered=bool(ok), steps_to_recover=None if after is None else int(after))
    return row


def _key(*parts) -> str:
    return json.dumps(parts, sort_keys=True, default=str)


class _Entry:
    """A cached walker and its cache key."""

    def __init__(self, key: str, walker):
        self.key, self.walker = key, walker


def _walker(cfg: dict) -> _Entry:
    from dataclasses import asdict

    from workbench.walk.walker import Walker

    keys = cfg.get("_keys", {})
    key = _key([keys.get(k, "") for k in ("plant", "model", "gait", "options", "controller")]) if keys else \
        _key({k: asdict(cfg[k]) if k in cfg else None for k in ("plant", "model", "gait", "options", "controller")})
    return _cached(_walkers, key, lambda: _Entry(key, Walker(cfg.get("plant"), cfg.get("gait"), cfg.get("model"),
                                                             cfg.get("options"), controller=cfg.get("controller"))))


def _fast_walk(walker):
    """The compiled walk of a walker's plant and controller (None where it cannot be built: CVODES then)."""
    from dataclasses import asdict

    from workbench.walk.compiled.fastwalk import FastWalk, FastWalkUnavailable

    key = _key(asdict(walker.plant_params), asdict(walker.model_params), asdict(walker.gait_params),
               getattr(walker.controller, "robust_gain", None), getattr(walker.controller, "torso_acceleration", None))

    def build():
        try:
            return FastWalk(walker.plant, walker.controller)
        except FastWalkUnavailable:
            return None

    return _cached(_fast, key, build)


def _walk(walker, gains, steps: int, push, options, series: bool):
    from workbench.walk.options import DriverOptions

    fast = _fast_walk(walker) if options.method == "compiled" else None
    if fast is None:
        return walker.walk(steps, gains, push, options=options)
    return fast.walk(gains, steps, None, push, options, DriverOptions(samples=series))


def _limit_deg(entry: _Entry, gains, options, series: bool, gains_key: str = ""):
    """The undisturbed walk's last-step mean torso angle (deg), 20 steps (``robustness.limit_cycle_torso_deg``)."""
    from dataclasses import asdict

    from workbench.analysis.push import per_step_torso_mean

    if not series:
        return None
    # the walker's key holds its options' table (the walk's options are the walker's)
    key = _key(entry.key, gains_key) if gains_key else _key(entry.key, gains.to_dict(), asdict(options))

    def build():
        r = _walk(entry.walker, gains, 20, None, options, True)
        return float(per_step_torso_mean(r)[-1]) if r.success else math.nan

    value = _cached(_limits, key, build)
    return None if math.isnan(value) else value


def _spectral_radius(entry: _Entry, gains, options, settle_steps: int) -> float | None:
    """The walking cycle's spectral radius: ``orbit.StepMap`` (exact, Newton on the fixed point) where the workbench
    has it, else ``poincare.floquet`` (central differences); None where there is no cycle."""
    from dataclasses import replace

    try:
        from workbench.stability.orbit import LINEARISE_TOL, StepMap
    except ImportError:
        StepMap = None
    try:
        if StepMap is not None and options.method == "compiled":
            opt = options if options.rtol is not None else replace(options, rtol=LINEARISE_TOL, atol=LINEARISE_TOL)
            key = _key(entry.key, "stepmap", str(opt))
            step_map = _cached(_maps, key, lambda: StepMap(entry.walker, options=opt))
            return _finite(step_map.linearise(gains, settle_steps=settle_steps).spectral_radius)
        from workbench.stability.poincare import floquet

        return _finite(floquet(gains, entry.walker, settle_steps=settle_steps).spectral_radius)
    except WorkbenchError:
        return None  # no cycle (the walk fails, Newton does not converge)


def _margin(walker, vectors: np.ndarray) -> np.ndarray:
    from dataclasses import asdict

    from workbench.stability.atlas import MarginBatch
    from workbench.stability.frozen import stability_analysis

    key = _key(asdict(walker.gait_params), asdict(walker.model_params))
    batch = _cached(_margins, key, lambda: MarginBatch(stability_analysis(walker.gait)))
    return np.asarray(batch(vectors), dtype=float)


def _point_config(spec, values: dict) -> dict:
    """``spec.point_config(values)`` with each distinct table built once per process (a grid repeats them); the
    tables' cache keys are under ``"_keys"`` (the walker's and the limit cycle's keys are made of them)."""
    from workbench.sweep.spec import build_table

    out, keys = {}, {}
    for name, data in spec.point_tables(values).items():
        key = keys[name] = _key(name, data)
        if key in _tables:
            out[name] = _tables[key]
            continue
        out[name] = _tables[key] = build_table(name, data, f"[{name}]")
        while len(_tables) > 64:
            _tables.popitem(last=False)
    out["_keys"] = keys
    return out


def _spec(payload: dict):
    from workbench.sweep.spec import SweepSpec

    def build():
        p = dict(payload)
        return SweepSpec(steps=p["steps"], base=p["base"], kind=p["kind"], axes=[tuple(a) for a in p["axes"]],
                         samples=p["samples"], seed=p["seed"], measures=tuple(p["measures"]), last=p["last"],
                         series=p["series"], floquet_steps=p["floquet_steps"])

    return _cached(_specs, _key(payload), build)


def evaluate_batch(payload: dict, points: list, batched: bool = True) -> list[dict]:
    """Walk a batch of points and return one row per point (never raises for a failing point).

    Parameters
    ----------
    payload : dict
        The spec's plain form, ``SweepSpec.normalized()``.
    points : list of tuple
        ``(point index, {axis key: value})`` pairs.
    batched : bool, optional
        Walk the points that can be batched (compiled engine, no ``floquet`` or ``margin`` measure) with
        ``FastWalk.walk_many`` (default); False: every point through its own ``WalkResult`` (the same rows, slower;
        kept for comparison).

    Returns
    -------
    list of dict
        One row per point, in the order given: ``COLUMNS`` and the axis values.
    """
    from workbench.model.control import SurfaceGains

    spec = _spec(payload)
    rows, margin_rows, groups = [], [], {}
    lean = batched and not {"floquet", "margin"} & set(spec.measures)
    with warnings.catch_warnings():  # a sweep crossing lam0 alpha0 < 0 would warn at every point: the rows say it
        warnings.simplefilter("ignore", UserWarning)
        for k, values in points:
            job = _batch_job(spec, k, values, SurfaceGains) if lean else None
            if job is None:  # the walk route
                rows.append(_evaluate_point(spec, k, values, margin_rows, SurfaceGains))
            elif isinstance(job, dict):  # refused before walking: its row
                rows.append(job)
            else:
                rows.append(job.row)
                groups.setdefault((id(job.fast), job.options), []).append(job)
        for jobs in groups.values():
            for i in range(0, len(jobs), WALKS_PER_CALL):
                _walk_group(spec, jobs[i:i + WALKS_PER_CALL], rows, SurfaceGains)
    _margins_of(margin_rows)
    return rows


class _Job:
    """A point of the batched route, checked and waiting for its group's ``walk_many`` call."""

    __slots__ = ("k", "values", "row", "entry", "fast", "gains", "gains_key", "push", "options", "seconds")

    def __init__(self, k, values, row, entry, fast, gains, gains_key, push, options, seconds):
        self.k, self.values, self.row, self.entry, self.fast = k, values, row, entry, fast
        self.gains, self.gains_key, self.push, self.options, self.seconds = gains, gains_key, push, options, seconds


def _failed(row: dict, err: BaseException) -> None:
    """A point that failed: its status, detail and message (both routes)."""
    if isinstance(err, SingularMatrixError):
        row.update(status="singular_M", detail="", message=_one_line(err))
    elif isinstance(err, WorkbenchError):  # a point the robot, gait or controller refuses (an unreachable gait, ...)
        row.update(status="invalid", detail=type(err).__name__, message=_one_line(err))
    else:
        row.update(status="error", detail=type(err).__name__, message=_one_line(err))


def _batch_job(spec, k: int, values: dict, SurfaceGains):
    """A point for the batched route, its inputs checked as ``FastWalk.walk`` checks them: a ``_Job``; the row of a
    point refused by the checks (the walk route's row); None for a point on CVODES (the walk route)."""
    from workbench.walk.options import DriverOptions

    t0 = time.perf_counter()
    row = _empty_row(k, spec.steps)
    try:
        cfg = _point_config(spec, values)
        entry = _walker(cfg)
        gains = cfg.get("gains") or SurfaceGains.paper()
        push, options = cfg.get("push"), cfg.get("options") or entry.walker.options
        fast = _fast_walk(entry.walker) if options.method == "compiled" else None
        if fast is None:
            return None
        fast.check_inputs(gains, spec.steps, None, push, options, DriverOptions(samples=spec.series))
    except Exception as err:  # noqa: BLE001 - a failed point is a row, never a crashed sweep
        _failed(row, err)
        row.update(values)
        row["wall_time_s"] = time.perf_counter() - t0
        return row
    return _Job(k, values, row, entry, fast, gains, cfg["_keys"].get("gains", "paper"), push, options,
                time.perf_counter() - t0)


def _walk_group(spec, jobs: list, rows: list, SurfaceGains) -> None:
    """One ``walk_many`` call for the points of one compiled walk and one set of options, then their rows; if the
    call fails, each of its points takes the walk route (which gives each its own row)."""
    from workbench.walk.options import DriverOptions

    t0 = time.perf_counter()
    try:
        batch = jobs[0].fast.walk_many([j.gains for j in jobs], spec.steps, None, [j.push for j in jobs],
                                       jobs[0].options, DriverOptions(samples=spec.series), last=spec.last)
    except Exception:  # noqa: BLE001 - e.g. the driver refusing one walk's input: that point's row says it
        index = {id(row): n for n, row in enumerate(rows)}
        for j in jobs:
            rows[index[id(j.row)]] = _evaluate_point(spec, j.k, j.values, [], SurfaceGains)
        return
    share = (time.perf_counter() - t0) / len(jobs)
    for i, j in enumerate(jobs):
        t1 = time.perf_counter()
        try:
            limit = (_limit_deg(j.entry, j.gains, j.options, spec.series, j.gains_key)
                     if j.push is not None else None)
            row_of_batch(j.row, batch, i, j.push, limit)
        except Exception as err:  # noqa: BLE001 - a failed point is a row, never a crashed sweep
            _failed(j.row, err)
        j.row.update(j.values)
        j.row["wall_time_s"] = j.seconds + share + time.perf_counter() - t1


def _evaluate_point(spec, k: int, values: dict, margin_rows: list, SurfaceGains) -> dict:
    """One point's row by the walk route (see ``evaluate_batch``); a margin to compute is queued on
    ``margin_rows``."""
    t0 = time.perf_counter()
    row = _empty_row(k, spec.steps)
    try:
        cfg = _point_config(spec, values)
        entry = _walker(cfg)
        walker = entry.walker
        gains = cfg.get("gains") or SurfaceGains.paper()
        push, options = cfg.get("push"), cfg.get("options") or walker.options
        # the walk checks M of eq 31 along the gait, once per gain set (WalkEngine.check_gains)
        r = _walk(walker, gains, spec.steps, push, options, spec.series)
        limit = (_limit_deg(entry, gains, options, spec.series, cfg["_keys"].get("gains", "paper"))
                 if push is not None else None)
        row_of_walk(row, r, push, spec.last, limit)
        if "floquet" in spec.measures:
            row["spectral_radius"] = _spectral_radius(entry, gains, options, spec.floquet_steps)
        if "margin" in spec.measures:
            margin_rows.append((row, walker, gains.as_vector()))
    except Exception as err:  # noqa: BLE001 - a failed point is a row, never a crashed sweep
        _failed(row, err)
    row.update(values)
    row["wall_time_s"] = time.perf_counter() - t0
    return row


def _margins_of(margin_rows: list) -> None:
    """The frozen-time margins of a batch's points, one mapped call per walker."""
    groups: dict = {}
    for row, walker, vector in margin_rows:
        groups.setdefault(id(walker), (walker, []))[1].append((row, vector))
    for walker, items in groups.values():
        t0 = time.perf_counter()
        try:
            values = _margin(walker, np.array([v for _, v in items]))
        except Exception:  # noqa: BLE001 - a margin that cannot be computed is null, the walk's row stands
            values = [math.nan] * len(items)
        share = (time.perf_counter() - t0) / len(items)
        for (row, _), value in zip(items, values):
            row["frozen_margin"] = _finite(value)
            row["wall_time_s"] += share
