"""The sweep benchmark: ``workbench sweep``'s walks per second on 1 and 2 local workers, per core, against the same
walks called one by one in one process; the overhead per walk and the 1 -> 2 worker scaling; and the push envelope
(``sweeps/envelopes/push.toml``) on 2 workers by the walk route and by the batched route (``workbench.sweep.
evaluate``), their ratio and whether their rows agree: all measured in one run.

Run it with ``workbench sweep --bench [--scale quick] [--out FILE]`` (default ``results/envelopes/
bench_sweep.json``). The first sweep is ten-step walks with the paper's push (700 N m from 0.10 s into step 4)
scaled from 0 to 700 N m, F0 = 1500, pinned and point foot (half each): the kind of walk the push envelope is made
of. The envelope is the whole push envelope (11664 walks of 18 steps, about ten minutes for both routes), or with
``--scale quick`` its quick scale (1296 walks).
"""

from __future__ import annotations

import os
import shutil
import tempfile
import time

from workbench.core.progress import notify

__all__ = ["bench_sweep", "bench_envelope", "sweep_spec", "direct_rate", "direct_parallel", "run_bench"]


def sweep_spec(points: int, steps: int = 10, series: bool = True):
    """The benchmark's sweep: ``points`` push walks of ``steps`` steps (half pinned, half point foot).

    Parameters
    ----------
    points : int
        Walks (even; rounded up).
    steps : int, optional
        Steps per walk.
    series : bool, optional
        Record the time series (the headline figures need them).

    Returns
    -------
    SweepSpec
        The spec.
    """
    from workbench.sweep.spec import parse_spec

    half = max(1, (points + 1) // 2)
    return parse_spec({"steps": steps, "gains": {"F0": 1500.0}, "push": {"step": 4, "start": 0.10},
                       "sweep": {"series": series, "axes": {"push.torque": {"start": 0.0, "stop": 700.0, "num": half},
                                                            "options.pinned": [True, False]}}}, source="bench")


def direct_rate(spec, part: int = 0, parts: int = 1) -> dict:
    """The same walks as ``spec``'s, called one by one in this process (``FastWalk.walk``, no rows, no table).

    Parameters
    ----------
    spec : SweepSpec
        The sweep.
    part, parts : int, optional
        Walk only every ``parts``-th point from ``part`` on (to split the walks between processes).

    Returns
    -------
    dict
        ``walks``, ``seconds`` and ``walks_per_s``.
    """
    from workbench.model.control import SurfaceGains
    from workbench.walk.compiled.fastwalk import FastWalk, FastWalkUnavailable
    from workbench.walk.options import DriverOptions
    from workbench.walk.walker import Walker

    walker = Walker()
    try:
        fast = FastWalk(walker.plant, walker.controller)
    except FastWalkUnavailable:
        fast = None
    configs = [spec.point_config(p) for p in spec.points()[part::parts]]
    driver = DriverOptions(samples=spec.series)
    t0 = time.perf_counter()
    for cfg in configs:
        g = cfg.get("gains") or SurfaceGains.paper()
        if fast is not None:
            fast.walk(g, spec.steps, None, cfg.get("push"), cfg["options"], driver)
        else:
            walker.walk(spec.steps, g, cfg.get("push"), options=cfg["options"])
    seconds = time.perf_counter() - t0
    return {"walks": len(configs), "seconds": seconds, "walks_per_s": len(configs) / seconds}


def direct_parallel(spec, processes: int = 2) -> dict:
    """The machine's own scaling: ``direct_rate`` on ``processes`` spawned processes at once, each a share of the
    walks (no sweep machinery).

    Parameters
    ----------
    spec : SweepSpec
        The sweep.
    processes : int, optional
        Processes side by side.

    Returns
    -------
    dict
        ``processes``, ``walks``, ``seconds`` (the slowest process's walking time) and ``walks_per_s``.
    """
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(processes, mp_context=mp.get_context("spawn")) as pool:
        parts = list(pool.map(direct_rate, [spec] * processes, range(processes), [processes] * processes))
    walks, seconds = sum(p["walks"] for p in parts), max(p["seconds"] for p in parts)
    return {"processes": processes, "walks": walks, "seconds": seconds, "walks_per_s": walks / seconds}


def _cpu_seconds() -> float:
    """CPU seconds of this process and of its finished children (the sweep's worker processes once joined)."""
    import resource

    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def _timed_sweep(spec, workers: int, batched: bool = True, rows: list | None = None) -> dict:
    """One sweep into a temporary folder, timed (``rows``: a list to receive the table's rows)."""
    from workbench.sweep.run import read_results, run_sweep

    marks = []

    def progress(p):
        marks.append((time.perf_counter(), p.done))

    folder = tempfile.mkdtemp(prefix="bench-sweep-")
    try:
        cpu0, t0 = _cpu_seconds(), time.perf_counter()
        report = run_sweep(spec, folder, workers=workers, progress=progress, batched=batched)
        total, cpu = time.perf_counter() - t0, _cpu_seconds() - cpu0
        if rows is not None:
            rows.extend(read_results(folder)[0].to_pylist())
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    first = next(((t, d) for t, d in marks if d), (t0, 0))  # the first finished task: the workers are up
    steady = (report.walked - first[1]) / (marks[-1][0] - first[0]) if marks[-1][0] > first[0] else float("nan")
    cores = max(1, workers)
    return {"workers": workers, "batched": batched, "walks": report.walked, "batch": report.batch, "seconds": total,
            "walks_per_s": report.walked / total, "walks_per_s_per_core": report.walked / total / cores,
            "startup_s": first[0] - t0, "steady_walks_per_s": steady, "steady_walks_per_s_per_core": steady / cores,
            "cpu_s": cpu, "cpu_ms_per_walk": 1e3 * cpu / report.walked if report.walked else float("nan"),
            "counts": report.counts}


def _load() -> list | None:
    return list(os.getloadavg()) if hasattr(os, "getloadavg") else None


def bench_envelope(scale: str = "full", workers: int = 2, progress=None) -> dict:
    """The push envelope (``sweeps/envelopes/push.toml``) as ``workbench sweep`` runs it on ``workers`` local
    workers: by the walk route (every point through its own ``WalkResult``, ``run_sweep(batched=False)``) and by
    the batched route (``FastWalk.walk_many``, the default), one after the other in this run, and their rows
    compared.

    Parameters
    ----------
    scale : {"full", "quick", "tiny"}, optional
        The envelope's scale (``sweep.envelopes.envelope_spec``): full is its 11664 walks of 18 steps.
    workers : int, optional
        Local worker processes.
    progress : callable, optional
        A ``workbench.core.progress`` callback, at each stage.

    Returns
    -------
    dict
        ``spec``, ``scale``, ``points``, ``steps``, ``workers``; ``walk_route`` and ``batched_route`` (each:
        ``seconds``, ``walks_per_s``, ``steady_walks_per_s``, ``startup_s``, ``cpu_s`` and ``cpu_ms_per_walk``
        (the parent's and the workers' CPU time), ``counts``, ...); ``speedup`` (the batched route's walks per
        second over the walk route's), ``steady_speedup`` (after the workers started), ``cpu_speedup`` (CPU time
        per walk, walk route over batched route: the least sensitive to other work on the machine);
        ``rows_equal`` (every column but ``wall_time_s`` the same in both tables), ``rows_differing``;
        ``load_average`` before, between and after.
    """
    from workbench.sweep.envelopes import envelope_spec

    spec = envelope_spec("push", scale)
    res: dict = {"spec": "sweeps/envelopes/push.toml", "scale": scale, "points": len(spec), "steps": spec.steps,
                 "workers": workers, "load_average": {"before": _load()}}
    tables: dict = {}
    for name, batched in (("walk_route", False), ("batched_route", True)):
        notify(progress, f"sweep bench: the push envelope ({len(spec)} walks) on {workers} workers, {name}")
        tables[name] = []
        res[name] = _timed_sweep(spec, workers, batched, tables[name])
        res["load_average"]["after_" + name] = _load()
    walk, fast = res["walk_route"], res["batched_route"]
    res["speedup"] = fast["walks_per_s"] / walk["walks_per_s"]
    res["steady_speedup"] = fast["steady_walks_per_s"] / walk["steady_walks_per_s"]
    res["cpu_speedup"] = walk["cpu_ms_per_walk"] / fast["cpu_ms_per_walk"]
    differing = [a["point"] for a, b in zip(tables["walk_route"], tables["batched_route"])
                 if {k: v for k, v in a.items() if k != "wall_time_s"} != {k: v for k, v in b.items()
                                                                         if k != "wall_time_s"}]
    res["rows_equal"] = not differing and len(tables["walk_route"]) == len(tables["batched_route"])
    res["rows_differing"] = differing[:20]
    return res


def bench_sweep(points: int = 4000, steps: int = 10, series: bool = True, progress=None) -> dict:
    """Walks per second of a sweep on 0 (this process), 1 and 2 local workers, and of the same walks called directly.

    Parameters
    ----------
    points : int, optional
        Walks per run (default 4000).
    steps : int, optional
        Steps per walk (default 10).
    series : bool, optional
        Record the time series (default True, as the envelopes do).
    progress : callable, optional
        A ``workbench.core.progress`` callback, at each stage.

    Returns
    -------
    dict
        ``points``, ``steps``, ``series``; ``direct`` (``direct_rate``), ``direct_2_processes``
        (``direct_parallel``); ``process``, ``workers_1``, ``workers_2``
        (each: ``seconds``, ``walks_per_s``, ``walks_per_s_per_core``, ``startup_s``, ``steady_walks_per_s``, ...);
        ``overhead_ms_per_walk`` (in-process sweep minus direct, per walk; negative where the sweep's batched route
        beats the walks called one by one); ``scaling_1_to_2`` (2 workers' rate over
        1 worker's, whole run), ``steady_scaling_1_to_2`` (after the workers started), ``machine_scaling_1_to_2``
        (the same walks on 2 bare processes over 1: what this machine allows) and ``load_average`` at the end.
    """
    spec = sweep_spec(points, steps, series)
    res: dict = {"points": len(spec), "steps": steps, "series": series}
    notify(progress, f"sweep bench: {len(spec)} direct walks")
    res["direct"] = direct_rate(spec)
    notify(progress, f"sweep bench: {len(spec)} direct walks on 2 processes")
    res["direct_2_processes"] = direct_parallel(spec, 2)
    for name, workers in (("process", 0), ("workers_1", 1), ("workers_2", 2)):
        notify(progress, f"sweep bench: {len(spec)} walks, {name}")
        res[name] = _timed_sweep(spec, workers)
    res["overhead_ms_per_walk"] = 1e3 * (1 / res["process"]["walks_per_s"] - 1 / res["direct"]["walks_per_s"])
    res["scaling_1_to_2"] = res["workers_2"]["walks_per_s"] / res["workers_1"]["walks_per_s"]
    res["steady_scaling_1_to_2"] = res["workers_2"]["steady_walks_per_s"] / res["workers_1"]["steady_walks_per_s"]
    res["machine_scaling_1_to_2"] = res["direct_2_processes"]["walks_per_s"] / res["direct"]["walks_per_s"]
    res["load_average"] = _load()
    return res


def run_bench(out="results/envelopes/bench_sweep.json", quick: bool = False, progress=print) -> dict:
    """``workbench sweep --bench``: :func:`bench_sweep` with the machine's description, written atomically as JSON.

    Parameters
    ----------
    out : str or os.PathLike
        The JSON file (checked before the work).
    quick : bool, optional
        200 walks per run instead of 4000, and the push envelope at its quick scale.
    progress : callable, optional
        A ``workbench.core.progress`` callback.

    Returns
    -------
    dict
        What was written: ``machine``, :func:`bench_sweep`'s keys and ``push_envelope`` (:func:`bench_envelope`).
    """
    from workbench.bench.machine import machine_info
    from workbench.core.fileio import atomic_write_json, check_writable_file

    out = check_writable_file(out)
    res = {"machine": machine_info(), **bench_sweep(200 if quick else 4000, progress=progress),
           "push_envelope": bench_envelope("quick" if quick else "full", progress=progress)}
    atomic_write_json(out, res, default=float)
    notify(progress, f"wrote {out}")
    return res
