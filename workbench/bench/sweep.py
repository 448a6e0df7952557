"""The sweep benchmark: ``workbench sweep``'s walks per second on 1 and 2 local workers, per core, against the same
walks called one by one in one process; the overhead per walk and the 1 -> 2 worker scaling, measured in one run.

Run it with ``python -m workbench.bench.sweep [--quick] [--out FILE]`` (default ``results/envelopes/
bench_sweep.json``). The sweep is ten-step walks with the paper's push (700 N m from 0.10 s into step 4) scaled
from 0 to 700 N m, F0 = 1500, pinned and point foot (half each): the kind of walk the push envelope is made of.
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time

from ..progress import notify

__all__ = ["bench_sweep", "sweep_spec", "direct_rate", "main"]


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
    from ..sweep_spec import parse_spec

    half = max(1, (points + 1) // 2)
    return parse_spec({"steps": steps, "gains": {"F0": 1500.0}, "push": {"step": 4, "start": 0.10},
                       "sweep": {"series": series, "axes": {"push.torque": {"start": 0.0, "stop": 700.0, "num": half},
                                                            "options.pinned": [True, False]}}}, source="bench")


def direct_rate(spec) -> dict:
    """The same walks as ``spec``'s, called one by one in this process (``FastWalk.walk``, no rows, no table).

    Parameters
    ----------
    spec : SweepSpec
        The sweep.

    Returns
    -------
    dict
        ``walks``, ``seconds`` and ``walks_per_s``.
    """
    from ..control import SurfaceGains
    from ..fastwalk import FastWalk, FastWalkUnavailable
    from ..options import DriverOptions
    from ..simulate import Walker

    walker = Walker()
    try:
        fast = FastWalk(walker.plant, walker.controller)
    except FastWalkUnavailable:
        fast = None
    configs = [spec.point_config(p) for p in spec.points()]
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


def _timed_sweep(spec, workers: int) -> dict:
    from ..sweep import run_sweep

    marks = []

    def progress(p):
        marks.append((time.perf_counter(), p.done))

    folder = tempfile.mkdtemp(prefix="bench-sweep-")
    try:
        t0 = time.perf_counter()
        report = run_sweep(spec, folder, workers=workers, progress=progress)
        total = time.perf_counter() - t0
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    first = next(((t, d) for t, d in marks if d), (t0, 0))  # the first finished task: the workers are up
    steady = (report.walked - first[1]) / (marks[-1][0] - first[0]) if marks[-1][0] > first[0] else float("nan")
    cores = max(1, workers)
    return {"workers": workers, "walks": report.walked, "batch": report.batch, "seconds": total,
            "walks_per_s": report.walked / total, "walks_per_s_per_core": report.walked / total / cores,
            "startup_s": first[0] - t0, "steady_walks_per_s": steady, "steady_walks_per_s_per_core": steady / cores,
            "counts": report.counts}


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
        A ``workbench.progress`` callback, at each stage.

    Returns
    -------
    dict
        ``points``, ``steps``, ``series``; ``direct`` (``direct_rate``); ``process``, ``workers_1``, ``workers_2``
        (each: ``seconds``, ``walks_per_s``, ``walks_per_s_per_core``, ``startup_s``, ``steady_walks_per_s``, ...);
        ``overhead_ms_per_walk`` (in-process sweep minus direct, per walk); ``scaling_1_to_2`` (2 workers' rate over
        1 worker's, whole run) and ``steady_scaling_1_to_2`` (after the workers started).
    """
    spec = sweep_spec(points, steps, series)
    res: dict = {"points": len(spec), "steps": steps, "series": series}
    notify(progress, f"sweep bench: {len(spec)} direct walks")
    res["direct"] = direct_rate(spec)
    for name, workers in (("process", 0), ("workers_1", 1), ("workers_2", 2)):
        notify(progress, f"sweep bench: {len(spec)} walks, {name}")
        res[name] = _timed_sweep(spec, workers)
    res["overhead_ms_per_walk"] = 1e3 * (1 / res["process"]["walks_per_s"] - 1 / res["direct"]["walks_per_s"])
    res["scaling_1_to_2"] = res["workers_2"]["walks_per_s"] / res["workers_1"]["walks_per_s"]
    res["steady_scaling_1_to_2"] = res["workers_2"]["steady_walks_per_s"] / res["workers_1"]["steady_walks_per_s"]
    return res


def main(argv: list[str] | None = None) -> int:
    """``python -m workbench.bench.sweep``: run :func:`bench_sweep` and write its JSON atomically.

    Parameters
    ----------
    argv : list of str, optional
        ``[--quick] [--points N] [--out FILE]``.

    Returns
    -------
    int
        0.
    """
    from .. import bench as wb_bench
    from ..fileio import atomic_write_json, check_writable_file

    p = argparse.ArgumentParser(prog="python -m workbench.bench.sweep", description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="200 walks per run")
    p.add_argument("--points", type=int, default=None, help="walks per run (default 4000)")
    p.add_argument("--out", default="results/envelopes/bench_sweep.json", metavar="FILE")
    args = p.parse_args(argv)
    out = check_writable_file(args.out)
    res = {"machine": wb_bench.machine_info(),
           **bench_sweep(args.points or (200 if args.quick else 4000), progress=print)}
    atomic_write_json(out, res, default=float)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
