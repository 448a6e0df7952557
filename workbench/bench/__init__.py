"""``workbench bench``: speed figures measured side by side in one run, with repeats and medians.

(a) the 120-step walk on the compiled path (``workbench.walk.compiled.fastwalk``), nominal and with F0 = 1500, and the
workbench's CVODES path, with where its time goes (each piece of the integration, the samples, the outputs read on
demand) and the compiler flags measured (``bench_flags``); (b) the same closed loop with
``scipy.integrate.solve_ivp`` (LSODA, the CasADi Functions called from Python, events for the guard: what a user
would write without the workbench) and the ratio (both ``bench.walk``);
(c) one evaluation of the dynamics, compiled vs CasADi's interpreter; (e) compile times (both ``bench.dynamics``);
(d) the tuner at N = 50, 100, 200 and one margin evaluation (``bench.tuner``); (f) the batch throughput of
``FastWalk.walk_many``: 10,000 ten-step push walks on 1 and 2 threads and processes (``bench.walk``); (g) the
cycle's fixed point + Floquet multipliers by finite differences of whole steps vs the exact linearisation, and the
orbital tuner with its default settings (``bench.orbit``); (h) model-error walks with a new plant each on the lean
path against CVODES, and the MFPT of 10,000 walks (``bench.robustness``).
``bench.export`` times the C export (not part of the run). Speed targets are ratios and figures in this file, never
assertions in the tests.

``bench(out, quick, repeats)`` returns the figures as one dict and writes it atomically as JSON to ``out``:
``machine``, ``quick``, ``repeats``, ``walk_steps``, ``compile_fastwalk_cold_s``, ``walk`` (per gain set
"nominal" / "F0_1500"), ``throughput``, ``dynamics``, ``compile`` and ``tune``; each section's function documents its
keys.
"""

from __future__ import annotations

from functools import partial
from pathlib import Path

from workbench.bench.dynamics import bench_compile, bench_dynamics
from workbench.bench.export import bench_export
from workbench.bench.machine import machine_info
from workbench.bench.orbit import bench_floquet, bench_orbital_tune
from workbench.bench.robustness import bench_robustness
from workbench.bench.tuner import bench_tune
from workbench.bench.walk import (
    bench_fastwalk_compile,
    bench_flags,
    bench_throughput,
    bench_walk,
    lsoda_walk,
    reference_walker,
)
from workbench.core.fileio import atomic_write_json
from workbench.core.progress import notify

__all__ = ["bench", "lsoda_walk", "bench_walk", "bench_throughput", "bench_fastwalk_compile", "bench_flags",
           "bench_dynamics",
           "bench_compile",
           "bench_tune", "bench_export", "bench_floquet", "bench_orbital_tune", "bench_robustness", "machine_info"]


#: Most repeats of one timing (each repeat of the section (a) walk costs about 0.1 s).
MAX_REPEATS = 1000

def bench(out: str | Path | None = "results/bench.json", quick: bool = False, repeats: int | None = None,
          progress=print) -> dict:
    """Run every section and write the figures as JSON.

    Parameters
    ----------
    out : str or os.PathLike or None
        The JSON file, written atomically (a kill leaves the old file or the new one); None: not written.
    quick : bool
        10-step walks (not 120) and single repeats.
    repeats : int, optional
        Repeats per timing (default 3, quick 1).
    progress : callable, optional
        A ``workbench.core.progress`` callback (one ``Progress`` argument), called at each stage (default ``print``;
        None: silent).

    Returns
    -------
    dict
        ``machine``, ``quick``, ``repeats``, ``walk_steps``, ``compile_fastwalk_cold_s``, ``walk``
        (``bench_walk``), ``flags`` (``bench_flags``), ``throughput`` (``bench_throughput``: 200 walks when
        ``quick``, else 10,000),
        ``dynamics`` (``bench_dynamics``), ``compile`` (``bench_compile``), ``tune``
        (``bench_tune``), ``floquet`` (``bench_floquet``), ``orbital_tune`` (``bench_orbital_tune``),
        ``robustness`` (``bench_robustness``: 40 plants and 400 MFPT walks when ``quick``).
    """
    say = partial(notify, progress)
    repeats = repeats or (1 if quick else 3)
    steps = 10 if quick else 120
    res: dict = {"machine": machine_info(), "quick": quick, "repeats": repeats, "walk_steps": steps}
    walker = reference_walker()
    res["compile_fastwalk_cold_s"] = bench_fastwalk_compile(walker)
    res["walk"] = bench_walk(steps, repeats, walker, progress=progress)
    res["flags"] = bench_flags(steps=steps, repeats=1 if quick else max(repeats, 5), progress=progress)
    res["throughput"] = bench_throughput(200 if quick else 10_000, progress=progress)
    say("(c) one forward_dynamics evaluation, compiled vs interpreter")
    res["dynamics"] = bench_dynamics(repeats=3 if quick else max(repeats, 3))
    say("(e) compile times (cold cache)")
    res["compile"] = bench_compile()
    say("(d) tuner at N = 50, 100, 200 and one margin evaluation over 200 samples")
    res["tune"] = bench_tune(quick=quick, progress=progress, repeats=repeats)
    res["floquet"] = bench_floquet(repeats=repeats, progress=progress)  # the compiled walker, as poincare.floquet
    res["orbital_tune"] = bench_orbital_tune(quick=quick, progress=progress)
    res["robustness"] = bench_robustness(*((40, 1, 400) if quick else (400, 3, 10_000)), progress=progress)
    if out:
        atomic_write_json(out, res, default=float)
        say(f"wrote {out}")
    return res
