"""``workbench bench``: speed figures measured side by side in one run, with repeats and medians.

(a) the 120-step walk on the compiled path (``workbench.fastwalk``), nominal and with F0 = 1500, and the workbench's
CVODES path; (b) the same closed loop with ``scipy.integrate.solve_ivp`` (LSODA, the CasADi Functions called from
Python, events for the guard: what a user would write without the workbench) and the ratio (both ``bench.walk``);
(c) one evaluation of the dynamics, compiled vs CasADi's interpreter; (e) compile times (both ``bench.dynamics``);
(d) the tuner at N = 50, 100, 200 and one margin evaluation (``bench.tuner``); (f) the batch throughput of
``FastWalk.walk_many``: 10,000 ten-step push walks on 1 and 2 threads and processes (``bench.walk``); (g) the
cycle's fixed point + Floquet multipliers by finite differences of whole steps vs the exact linearisation, and the
orbital tuner with its default settings (``bench.orbit``).
``bench.export`` times the C export (not part of the run). Speed targets are ratios and figures in this file, never
assertions in the tests.

``bench(out, quick, repeats)`` returns the figures as one dict and writes it atomically as JSON to ``out``:
``machine``, ``quick``, ``repeats``, ``walk_steps``, ``compile_fastwalk_cold_s``, ``walk`` (per gain set
"nominal" / "F0_1500"), ``throughput``, ``dynamics``, ``compile`` and ``tune``; each section's function documents its
keys.
"""

from __future__ import annotations

import os
import platform
from functools import partial
from pathlib import Path

import casadi as ca
import numpy as np

from .._version import __version__
from ..fileio import atomic_write_json
from ..progress import notify
from . import sweep  # noqa: F401 - the sweep benchmark (workbench sweep --bench)
from .dynamics import bench_compile, bench_dynamics
from .export import bench_export
from .orbit import bench_floquet, bench_orbital_tune
from .tuner import bench_tune
from .walk import bench_fastwalk_compile, bench_throughput, bench_walk, lsoda_walk, reference_walker

__all__ = ["bench", "lsoda_walk", "bench_walk", "bench_throughput", "bench_fastwalk_compile", "bench_dynamics",
           "bench_compile",
           "bench_tune", "bench_export", "bench_floquet", "bench_orbital_tune", "machine_info", "add_cli"]


def machine_info() -> dict:
    """Where the figures were measured.

    Returns
    -------
    dict
        ``platform``, ``machine``, ``processor``, ``cpus``, ``python``, ``numpy``, ``casadi``, ``workbench``,
        ``compiler`` and (where /proc/cpuinfo says) ``cpu_model``.
    """
    from ..codegen import find_compiler

    info = {"platform": platform.platform(), "machine": platform.machine(), "processor": platform.processor(),
            "cpus": os.cpu_count(), "python": platform.python_version(), "numpy": np.__version__,
            "casadi": ca.__version__, "workbench": __version__}
    try:
        info["compiler"] = str(find_compiler())
    except Exception as err:  # noqa: BLE001 - report, do not fail the benchmark
        info["compiler"] = f"none ({err})"
    try:
        info["cpu_model"] = Path("/proc/cpuinfo").read_text().split("model name")[1].split("\n")[0].strip(" :\t")
    except (OSError, IndexError):
        pass
    return info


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
        A ``workbench.progress`` callback (one ``Progress`` argument), called at each stage (default ``print``;
        None: silent).

    Returns
    -------
    dict
        ``machine``, ``quick``, ``repeats``, ``walk_steps``, ``compile_fastwalk_cold_s``, ``walk``
        (``bench_walk``), ``throughput`` (``bench_throughput``: 200 walks when ``quick``, else 10,000),
        ``dynamics`` (``bench_dynamics``), ``compile`` (``bench_compile``), ``tune``
        (``bench_tune``), ``floquet`` (``bench_floquet``), ``orbital_tune`` (``bench_orbital_tune``).
    """
    say = partial(notify, progress)
    repeats = repeats or (1 if quick else 3)
    steps = 10 if quick else 120
    res: dict = {"machine": machine_info(), "quick": quick, "repeats": repeats, "walk_steps": steps}
    walker = reference_walker()
    res["compile_fastwalk_cold_s"] = bench_fastwalk_compile(walker)
    res["walk"] = bench_walk(steps, repeats, walker, progress=progress)
    res["throughput"] = bench_throughput(200 if quick else 10_000, progress=progress)
    say("(c) one forward_dynamics evaluation, compiled vs interpreter")
    res["dynamics"] = bench_dynamics(repeats=3 if quick else max(repeats, 3))
    say("(e) compile times (cold cache)")
    res["compile"] = bench_compile()
    say("(d) tuner at N = 50, 100, 200 and one margin evaluation over 200 samples")
    res["tune"] = bench_tune(quick=quick, progress=progress, repeats=repeats)
    res["floquet"] = bench_floquet(repeats=repeats, progress=progress)  # the compiled walker, as poincare.floquet
    res["orbital_tune"] = bench_orbital_tune(quick=quick, progress=progress)
    if out:
        atomic_write_json(out, res, default=float)
        say(f"wrote {out}")
    return res


def add_cli(sub) -> None:
    """Register ``workbench bench``.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The ``workbench`` parser's subcommands.
    """
    from ..cli import bounded_int

    p = sub.add_parser("bench", help="measure the compiled walk, the baseline, dynamics, tuner and compile times",
                       description="Measure the compiled walk, the baseline, dynamics, tuner and compile times; write "
                                   "the figures to the JSON file --out (an exact file name, checked before the work, "
                                   "written atomically). Exit 0, or 2 on a usage error.")
    p.add_argument("--out", default="results/bench.json", metavar="FILE",
                   help="JSON output file (default results/bench.json)")
    p.add_argument("--quick", action="store_true", help="10-step walks and single repeats")
    p.add_argument("--repeats", type=bounded_int(1, MAX_REPEATS),
                   help=f"repeats per timing (default 3, quick 1; at most {MAX_REPEATS})")
    p.set_defaults(func=_run_cli)


def _run_cli(args) -> int:
    """Check --out before the minutes of measuring; ``bench`` writes it in one atomic step."""
    from ..cli import EXIT_OK
    from ..fileio import check_writable_file

    bench(check_writable_file(args.out), args.quick, args.repeats)
    return EXIT_OK
