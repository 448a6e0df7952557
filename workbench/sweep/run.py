"""``workbench sweep SPEC.toml``: many walks over a grid or a seeded random sample of any config fields, in parallel,
one row per walk in a Parquet table; interrupted sweeps resume.

**The spec.** A sweep spec is a walk config (``workbench simulate --config``: ``steps`` and the tables
``[plant]``, ``[model]``, ``[gait]``, ``[gains]``, ``[push]``, ``[options]``, and ``[controller]`` with
``robust_gain`` and ``torso_acceleration``, ``ControllerOptions``), which is the base of every point, plus a
``[sweep]`` table::

    steps = 18                          # steps per walk
    [gains]
    F0 = 1500.0
    [push]                              # the base push; its fields are varied below
    step = 4
    duration = 0.02

    [sweep]
    kind = "grid"                       # "grid": the product of the axes (first axis slowest); "random": draws
    measures = ["walk"]                 # + "floquet" (spectral radius), "margin" (frozen-time margin)
    last = 10                           # steps averaged for mean_torso_deg (default 10)
    series = true                       # false: verdict and step data only (DriverOptions(samples=False))
    [sweep.axes]                        # "table.field" = values
    "push.torque" = {start = 0.0, stop = 1500.0, num = 31}   # grid: numpy.linspace
    "push.start" = [0.0, 0.1, 0.2, 0.3]                      # grid: a list of values
    "push.sign" = [1, -1]               # a pseudo-field of [push]: torque = sign * |torque|
    "options.pinned" = [true, false]
    "controller.torso_acceleration" = ["model", "measured"]

A random sweep (``kind = "random"``) has ``samples`` (the number of points) and ``seed``; each axis is
``{uniform = [a, b]}``, ``{loguniform = [a, b]}``, ``{factor = [a, b]}`` (the base value times a uniform factor:
``"plant.m_torso" = {factor = [0.9, 1.1]}`` is the torso mass off by up to +-10 %) or a list to choose from; the
draws are made axis by axis in the spec's order with ``numpy.random.default_rng(seed)``. With ``[plant]`` axes,
give a ``[model]`` table (even empty: Table I) so the controller keeps its own model; without one the model follows
the plant, as in ``workbench simulate``. ``[sweep]`` also takes ``batch`` (points per task; default chosen from the
sweep's size and the workers) and ``chunk`` (rows per chunk file at most), which do not change the rows.

A sweep has at least one axis. ``push.sign`` is +1 or -1; ``uniform`` and ``loguniform`` draw real numbers (for a
real-valued field or a vector field such as ``gains.lam_a``, one number for the four joints) and ``factor`` scales a
real-valued field's base value (not 0); the values of a vector field are all numbers or all lists of 4. Every key,
type and value is checked before any work (every point's tables are built once; integers beyond 64 bits and float
ranges that overflow are refused too): a bad spec is one line naming the key, exit status 2, and no ``--out`` folder.

**The table.** One row per point (``workbench.sweep.evaluate.COLUMNS``): ``point``, the outcome (``status``,
``detail``, ``message``, ``steps_requested``, ``steps_completed``, ``t_end_s``), the headline figures
(``min_grf_y_N``, ``peak_tau_Nm``, ``mean_torso_deg`` over the last ``last`` steps, ``last_step_torso_deg``, ...),
with a push ``push_applied`` (whether it acted at all: a zero couple, a step never reached or an onset after the
step's touchdown is False) and, when it acted, ``recovered`` and ``steps_to_recover`` (``reproduce.recovery``
against the same walk without the push; empty when it never acted),
``spectral_radius`` and ``frozen_margin`` when measured, ``wall_time_s``, then one column per axis (named by its
key). A point that fails (an unreachable gait, a singular M of eq 31, an exception) is a row with its status and
message. The folder (see ``workbench.sweep.store``) keeps the spec, its identity, the versions and every run's
timing in ``sweep.json``, and ``results.parquet`` carries the same in its metadata (``read_results``).

**Running.** Local worker processes, one per core by default (``--workers N``; 0 runs in this process), each keeping its
``Walker`` and compiled walk between tasks, or an existing Dask cluster (``--scheduler ADDRESS``, the ``dask``
extra): the same tasks (:func:`workbench.sweep.evaluate.evaluate_batch` on batches of points) and the same rows.
Within a task, the points that share a compiled walk and options walk in one ``FastWalk.walk_many`` call (their
gains and pushes per walk) and each row is read from the ``WalkBatch``; CVODES points and specs measuring
``floquet`` or ``margin`` walk one point at a time into a ``WalkResult`` (``run_sweep(batched=False)`` sends every
point that way): the rows are the same either way.
Finished rows are written in atomic chunks every few seconds; a sweep interrupted (Ctrl-C, a kill) and started
again with the same spec and ``--out`` skips its finished points. A progress bar on stderr shows the rate and the
time left.

No process outlives its sweep: local workers die with the ``workbench sweep`` process however it ends (a SIGKILL
too: ``prctl(PR_SET_PDEATHSIG)`` on Linux, a thread watching the parent elsewhere), and multiprocessing's resource
tracker with them; Ctrl-C is exit status 130 and the finished rows are kept. A Dask run that has had no live worker
for ``--no-worker-timeout`` seconds (default ``NO_WORKER_TIMEOUT``) while points are left fails with one line, exit
status 3 (``SweepWorkersLost``), instead of waiting; its finished rows are kept for the next run.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import math
import os
import signal
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

from workbench.core.errors import ConfigError, WorkbenchError
from workbench.core.progress import notify
from workbench.core.result import Result
from workbench.sweep.evaluate import evaluate_batch
from workbench.sweep.spec import SweepSpec, load_spec, parse_spec
from workbench.sweep.store import SweepFolderError, SweepStore, read_results  # noqa: F401 - SweepFolderError re-exported

__all__ = ["SweepReport", "run_sweep", "load_spec", "parse_spec", "read_results", "SweepSpec", "ProgressBar",
           "default_workers", "FLUSH_SECONDS", "NO_WORKER_TIMEOUT", "SweepWorkersLost"]

#: Seconds to wait for a Dask scheduler to answer.
CONNECT_TIMEOUT = 20.0
#: Finished rows are written as a chunk at least this often (s), so a kill loses at most this much work.
FLUSH_SECONDS = 3.0
#: Seconds a Dask run waits with no live worker before it fails (``SweepWorkersLost``; ``--no-worker-timeout``).
NO_WORKER_TIMEOUT = 60.0
#: Seconds between checks that a local worker's parent, or some Dask worker, is still alive.
WATCH_SECONDS = 1.0
#: Seconds a Dask liveness check or cancel may wait for the scheduler's answer.
POLL_TIMEOUT = 5.0
_POLL_SECONDS = 0.05
_PR_SET_PDEATHSIG = 1  # linux/prctl.h


class SweepWorkersLost(WorkbenchError, RuntimeError):
    """A Dask run had no live worker for ``no_worker_timeout`` seconds: the finished rows are written, the rest left
    for the next run (``workbench sweep`` exits 3)."""


def default_workers() -> int:
    """The local workers by default: the cores this process may run on.

    Returns
    -------
    int
        ``len(os.sched_getaffinity(0))`` (``os.cpu_count()`` where that is unavailable), at least 1.
    """
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:
        return max(1, os.cpu_count() or 1)


@dataclass
class SweepReport(Result):
    """What :func:`run_sweep` did (a ``workbench.core.result.Result``; an interrupted sweep raises
    ``KeyboardInterrupt`` after writing its finished rows, and the next run resumes it).

    ``status`` is ``"completed"`` when every point has its row (a point that fails is a row with its own status,
    ``counts``), ``"incomplete"`` without the table.

    Attributes
    ----------
    folder : pathlib.Path
        The results folder.
    table : pathlib.Path or None
        ``results.parquet`` (None when not finished).
    points : int
        Points in the sweep.
    skipped : int
        Points already done by an earlier run.
    walked : int
        Points evaluated by this run.
    wall_time_s : float
        Wall time of this run's evaluation.
    route : str
        ``"local"``, ``"process"`` (workers = 0) or ``"dask"``.
    workers : int
        Worker processes (local) or the cluster's workers (dask).
    batch : int
        Points per task.
    counts : dict
        Status -> number of rows (of the whole table).
    """

    folder: Path
    table: Path | None
    points: int
    skipped: int
    walked: int
    wall_time_s: float
    route: str
    workers: int
    batch: int
    counts: dict = field(default_factory=dict)

    kind = "sweep"

    @property
    def rate(self) -> float:
        """Points per second of this run (NaN when nothing was walked)."""
        return self.walked / self.wall_time_s if self.walked and self.wall_time_s > 0 else math.nan

    @property
    def status(self) -> str:
        """``"completed"`` (the table holds every point) or ``"incomplete"``."""
        return "completed" if self.table is not None else "incomplete"

    @property
    def success(self) -> bool:
        """Whether every point has its row (``status == "completed"``)."""
        return self.status == "completed"

    @property
    def message(self) -> str:
        """One line: the points, those done before, this run's time and rate, and the rows' statuses."""
        rate = f", {self.rate:.1f} walks/s on {self.workers} {self.route} worker(s)" if self.walked else ""
        return (f"{self.points} points ({self.skipped} done before, {self.walked} now in {self.wall_time_s:.1f} s"
                f"{rate}): {self.counts}")

    def summary(self) -> dict:
        """What the run did, for strict JSON.

        Returns
        -------
        dict
            The vocabulary, then folder and table (str or None), points, skipped, walked, rate (points/s),
            route, workers, batch and counts (status -> rows).
        """
        return self._summary({"folder": str(self.folder), "table": None if self.table is None else str(self.table),
                              "points": self.points, "skipped": self.skipped, "walked": self.walked,
                              "rate": self.rate, "route": self.route, "workers": self.workers, "batch": self.batch,
                              "counts": dict(self.counts)})

    def report(self) -> str:
        """The run for a person.

        Returns
        -------
        str
            ``sweep: <status>: <message>``, then the table written.
        """
        return f"sweep: {self.status}: {self.message}\nwrote {self.table}"


def _format_seconds(s: float) -> str:
    if not math.isfinite(s):
        return "?"
    s = int(round(s))
    return f"{s // 3600}h{s % 3600 // 60:02d}m" if s >= 3600 else f"{s // 60}m{s % 60:02d}s"


class ProgressBar:
    """A ``workbench.core.progress`` callback drawing a bar with the rate and the time left.

    On a terminal it redraws one line; otherwise (a log, a pipe) it prints a line every ``every`` seconds and at the
    end.

    Parameters
    ----------
    stream : file, optional
        Where to draw (default ``sys.stderr``).
    width : int, optional
        Characters of the bar.
    every : float, optional
        Seconds between lines when ``stream`` is not a terminal.

    Attributes
    ----------
    stream : file
        Where it draws.
    width, every : int, float
        As given.
    tty : bool
        Whether ``stream`` is a terminal (then one line is redrawn).

    Examples
    --------
    >>> import io
    >>> from workbench.core.progress import Progress
    >>> out = io.StringIO()
    >>> ProgressBar(out, width=10)(Progress("sweep: 5/10 points, 2.0/s, 2s left", 5, 10))
    >>> out.getvalue().strip()
    '[#####.....] sweep: 5/10 points, 2.0/s, 2s left'
    """

    def __init__(self, stream=None, width: int = 30, every: float = 10.0):
        self.stream = stream or sys.stderr
        self.width, self.every = width, every
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._last = -math.inf

    def __call__(self, p) -> None:
        if p.done is None or not p.total:
            print(str(p), file=self.stream, flush=True)
            return
        filled = int(self.width * p.done / p.total)
        line = f"[{'#' * filled}{'.' * (self.width - filled)}] {p}"
        now = time.monotonic()
        if self.tty:
            end = "\n" if p.done >= p.total else ""
            print(f"\r{line}\x1b[K", end=end, file=self.stream, flush=True)
        elif now - self._last >= self.every or p.done >= p.total:
            self._last = now
            print(line, file=self.stream, flush=True)


def _auto_batch(todo: int, workers: int) -> int:
    """Points per task: about 8 tasks per worker, at most 64 points (a few seconds of walking) per task."""
    return max(1, min(64, todo // max(1, 8 * workers)))


def _init_worker(parent: int) -> None:
    """A local worker process ignores Ctrl-C (the parent handles it: it writes what is done, then stops them) and
    dies with its parent however the parent ends (SIGKILL too), so no worker outlives a sweep."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if hasattr(signal, "pthread_sigmask"):  # born with SIGINT blocked (see _sigint_deferred); ignored from now on
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    _die_with_parent(parent)


def _die_with_parent(parent: int) -> None:
    """End this process when ``parent`` ends: at once on Linux (``prctl(PR_SET_PDEATHSIG, SIGKILL)``), and within
    ``WATCH_SECONDS`` elsewhere (a thread watching ``os.getppid()``). The resource tracker of ``multiprocessing``
    ends by itself once the parent and every worker are gone (its pipe is closed)."""
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
        except (OSError, AttributeError):  # no prctl: the thread below does it
            pass
    if os.getppid() != parent:  # the parent died before this process could ask to die with it
        os._exit(1)

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(WATCH_SECONDS)
        os._exit(1)

    threading.Thread(target=watch, name="workbench-parent-watch", daemon=True).start()


@contextlib.contextmanager
def _sigint_deferred():
    """Hold back Ctrl-C (SIGINT blocked, not lost) while worker processes are started: they inherit the mask, so a
    Ctrl-C while one imports its modules cannot give it a KeyboardInterrupt traceback; the parent gets the Ctrl-C
    as soon as the block ends."""
    if not hasattr(signal, "pthread_sigmask"):
        yield
        return
    from multiprocessing import resource_tracker

    resource_tracker.ensure_running()  # first: starting it unblocks SIGINT (it ignores SIGINT itself)
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _error_rows(task, message: str, steps: int) -> list[dict]:
    from workbench.sweep.evaluate import COLUMNS

    rows = []
    for k, values in task:
        row = {name: None for name in COLUMNS}
        row.update(point=k, status="error", detail="worker", message=message, steps_requested=steps,
                   steps_completed=0, wall_time_s=0.0, **values)
        rows.append(row)
    return rows


def _task_function(batched: bool):
    """What a task runs: ``evaluate_batch`` (looked up now), or it on the walk route only."""
    return evaluate_batch if batched else functools.partial(evaluate_batch, batched=False)


def _run_process(payload, tasks, batched: bool = True) -> Iterator[list[dict]]:
    evaluate = _task_function(batched)
    for task in tasks:
        yield evaluate(payload, task)


def _run_local(payload, tasks, workers: int, steps: int, batched: bool = True) -> Iterator[list[dict]]:
    """The tasks on a pool of worker processes, results as they finish. A task whose worker died is split into
    single points and run again once; a point that kills its worker again is an error row."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    rounds = [list(tasks), []]
    for attempt, pending in enumerate(rounds):
        if not pending:
            continue
        pool, procs, futures = None, [], {}
        try:  # a Ctrl-C held back while the workers start arrives as the block ends: inside this try
            with _sigint_deferred():  # the workers are started by submit()
                pool = ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"),
                                           initializer=_init_worker, initargs=(os.getpid(),))
                try:
                    evaluate = _task_function(batched)
                    futures = {pool.submit(evaluate, payload, task): task for task in pending}
                finally:
                    procs = list((getattr(pool, "_processes", None) or {}).values())  # shutdown() forgets them
            for fut in as_completed(futures):
                try:
                    yield fut.result()
                except BrokenProcessPool:
                    task = futures[fut]
                    if attempt == 0:
                        rounds[1].extend([p] for p in task)
                    else:
                        yield _error_rows(task, "the worker process died walking this point", steps)
            pool.shutdown(wait=True)
        finally:
            if pool is not None:
                pool.shutdown(wait=False, cancel_futures=True)
            for proc in procs:
                if proc.is_alive():  # our own workers, mid-task after an interrupt: stop them now
                    proc.terminate()
            for proc in procs:
                proc.join(timeout=10)


def _dask_client(address: str):
    try:
        from distributed import Client
    except ModuleNotFoundError as err:
        raise ConfigError(f"`--scheduler`={address!r} needs Dask distributed: pip install -e '.[dask]' ({err})") \
            from None
    try:
        return Client(address, timeout=CONNECT_TIMEOUT)
    except (OSError, TimeoutError, ValueError) as err:
        raise ConfigError(f"`--scheduler`={address!r}: cannot connect to a Dask scheduler there ({err})") from None


def _live_workers(client) -> int:
    """The workers the Dask scheduler knows now (0 when the scheduler does not answer within ``POLL_TIMEOUT``)."""
    try:
        return len(client.nthreads(callback_timeout=POLL_TIMEOUT))
    except Exception:  # noqa: BLE001 - a scheduler gone or not answering: no worker can walk our points
        return 0


def _run_dask(client, payload, tasks, identity: str, steps: int,
              no_worker_timeout: float = NO_WORKER_TIMEOUT, batched: bool = True) -> Iterator[list[dict]]:
    """The tasks on a Dask cluster, results as they finish; :class:`SweepWorkersLost` once the cluster has had no
    worker for ``no_worker_timeout`` seconds while tasks are left (a Dask cluster would wait for one forever)."""
    from distributed import as_completed

    futures = {}
    evaluate = _task_function(batched)
    for task in tasks:
        fut = client.submit(evaluate, payload, task, pure=False,
                            key=f"sweep-{identity[:12]}-{task[0][0]}-{time.monotonic_ns()}")
        futures[fut] = task
    # with_results: the results are fetched in the background, so a result whose worker left before it was fetched
    # (Dask computes it again) never blocks this loop and its liveness checks
    pending = as_completed(list(futures), with_results=True, raise_errors=False)
    left, points_left = len(futures), sum(len(t) for t in futures.values())
    last_seen = last_check = time.monotonic()
    try:
        while left:
            ready = pending.next_batch(block=False)
            for fut, result in ready:
                if fut.status == "error":  # (type, exception, traceback): the task failed, e.g. it killed workers
                    err = result[1] if isinstance(result, tuple) else result
                    result = _error_rows(futures[fut], f"the Dask task failed: {type(err).__name__}: {err}"[:500],
                                         steps)
                elif fut.cancelled() or isinstance(result, BaseException):  # not walked: never rows
                    raise SweepWorkersLost(
                        f"the Dask cluster dropped the sweep's tasks (the scheduler went away or cancelled them) "
                        f"with {points_left} points left to walk; the finished rows are written: run the sweep "
                        f"again")
                left, points_left = left - 1, points_left - len(futures[fut])
                yield result
            now = time.monotonic()
            if ready:
                last_seen = now  # a task finished: some worker is alive
            elif now - last_check >= WATCH_SECONDS:
                last_check = now
                if _live_workers(client):
                    last_seen = time.monotonic()
                elif time.monotonic() - last_seen >= no_worker_timeout:
                    raise SweepWorkersLost(
                        f"the Dask cluster has had no worker for {no_worker_timeout:g} s with {points_left} points "
                        f"left to walk; the finished rows are written: start workers and run the sweep again "
                        f"(--no-worker-timeout sets how long to wait)")
            if not ready:
                time.sleep(_POLL_SECONDS)
    finally:
        if left:  # interrupted, or no worker: drop what is queued (without hanging on a scheduler that is gone)
            def drop():
                with contextlib.suppress(Exception):  # the scheduler may be gone too
                    client.cancel(list(futures))

            cancel = threading.Thread(target=drop, name="workbench-dask-cancel", daemon=True)
            cancel.start()
            cancel.join(POLL_TIMEOUT)


def run_sweep(spec: SweepSpec | str | os.PathLike, out: str | os.PathLike, workers: int | None = None,
              scheduler: str | None = None, progress=None, client=None,
              no_worker_timeout: float = NO_WORKER_TIMEOUT, batched: bool = True) -> SweepReport:
    """Run a sweep into ``out`` (resuming it if ``out`` holds an unfinished run of the same spec).

    Parameters
    ----------
    spec : SweepSpec or str or os.PathLike
        The spec, or its TOML file.
    out : str or os.PathLike
        The results folder (created if missing).
    workers : int, optional
        Local worker processes (default: one per core, ``default_workers``); 0: in this process.
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:8786``): run there instead.
    progress : callable, optional
        A ``workbench.core.progress`` callback (``ProgressBar()`` draws a bar), after each finished task.
    client : distributed.Client, optional
        A connected Dask client to use instead of ``scheduler``.
    no_worker_timeout : float, optional
        Dask: seconds with no live worker (while points are left) after which the run fails
        (``SweepWorkersLost``) instead of waiting for one; default ``NO_WORKER_TIMEOUT``.
    batched : bool, optional
        True (default): the points that can be batched walk in ``FastWalk.walk_many`` calls
        (``workbench.sweep.evaluate``); False: every point through its own ``WalkResult``, the walk route (the same
        rows, slower; for comparison, ``workbench sweep --bench``). Not part of the spec's identity.

    Returns
    -------
    SweepReport
        What was done; the table is ``report.table`` (``read_results(out)``).

    Raises
    ------
    ConfigError, ParameterError
        A bad spec, before any work.
    SweepFolderError
        ``out`` holds another spec's rows, a file of it is foreign or damaged, or another sweep is running in it.
    SweepWorkersLost
        Dask: no live worker for ``no_worker_timeout`` seconds (the finished rows are written).
    KeyboardInterrupt
        Interrupted: the finished rows are written first, and the workers stopped.
    """
    if not isinstance(spec, SweepSpec):
        spec = load_spec(spec)
    if workers is not None and (not isinstance(workers, int) or isinstance(workers, bool) or workers < 0):
        raise ConfigError(f"`workers`={workers!r} must be an integer >= 0")
    if isinstance(no_worker_timeout, bool) or not isinstance(no_worker_timeout, (int, float)) \
            or not 0 < no_worker_timeout < math.inf:
        raise ConfigError(f"`no_worker_timeout`={no_worker_timeout!r} must be a finite number of seconds > 0")
    if not isinstance(batched, bool):
        raise ConfigError(f"`batched`={batched!r} must be True or False")
    store = SweepStore(out, spec)  # the table's columns checked before anything is created
    with contextlib.ExitStack() as stack:
        if scheduler is not None and client is None:
            client = _dask_client(scheduler)
            stack.callback(_close_quietly, client)
        stack.callback(store.close)
        done = store.open()
        points = spec.points()
        todo = [k for k in range(len(points)) if k not in done]
        if client is not None:
            route, n_workers = "dask", max(1, _live_workers(client))
        else:
            n_workers = default_workers() if workers is None else workers
            route = "process" if n_workers == 0 else "local"
        batch = spec.batch or _auto_batch(len(todo), max(1, n_workers))
        tasks = [[(k, points[k]) for k in todo[i:i + batch]] for i in range(0, len(todo), batch)]
        payload = spec.normalized()
        if route == "dask":
            results = _run_dask(client, payload, tasks, spec.identity(), spec.steps, no_worker_timeout, batched)
        elif route == "process":
            results = _run_process(payload, tasks, batched)
        else:
            results = _run_local(payload, tasks, min(n_workers, max(1, len(tasks))), spec.steps, batched)
        walked = _drain(results, store, spec, len(points), len(done), len(todo), progress)
        wall = walked[1]
        # sweep.json keeps its key "seconds" (folders written before hold it, and resume reads them)
        store.record_run({"route": route, "workers": n_workers, "batch": batch, "batched": batched, "walked": walked[0],
                          "skipped": len(done), "seconds": round(wall, 3), "quarantined": len(store.quarantined),
                          "finished": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())})
        table = store.finish()
        counts = _counts(table)
        return SweepReport(store.folder, table, len(points), len(done), walked[0], wall, route, n_workers, batch,
                           counts)


def _close_quietly(client) -> None:
    """Close our own Dask client without hanging on a scheduler that is gone."""
    with contextlib.suppress(Exception):  # noqa: BLE001 - nothing left to tell: the run's own outcome stands
        client.close(timeout=POLL_TIMEOUT)


def _drain(results, store: SweepStore, spec: SweepSpec, total: int, skipped: int, todo: int, progress):
    """Collect the tasks' rows, write them in chunks, report progress; on an interrupt write what is done first."""
    buffer: list[dict] = []
    walked, last_flush = 0, time.monotonic()
    t0 = time.perf_counter()
    notify(progress, f"sweep: {skipped}/{total} points ({skipped} done before)", skipped, total)
    try:
        for rows in results:
            buffer.extend(rows)
            walked += len(rows)
            now = time.monotonic()
            if len(buffer) >= spec.chunk or now - last_flush >= FLUSH_SECONDS:
                store.write(buffer)
                buffer, last_flush = [], now
            elapsed = time.perf_counter() - t0
            rate = walked / elapsed if elapsed > 0 else math.nan
            left = (todo - walked) / rate if rate > 0 else math.nan
            notify(progress, f"sweep: {skipped + walked}/{total} points, {rate:.1f}/s, "
                             f"{_format_seconds(left)} left", skipped + walked, total)
    finally:
        store.write(buffer)  # an interrupt too: what is finished is kept
    return walked, time.perf_counter() - t0


def _counts(path: Path) -> dict:
    table, _ = read_results(path.parent)
    statuses = table.column("status").to_pylist()
    return {s: statuses.count(s) for s in sorted(set(statuses), key=lambda s: -statuses.count(s))}
