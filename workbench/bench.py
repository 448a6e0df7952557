"""``workbench bench``: speed figures measured side by side in one run, with repeats and medians.

(a) the 120-step walk on the compiled path (``workbench.fastwalk``), nominal and with F0 = 1500; (b) the same closed
loop with ``scipy.integrate.solve_ivp`` (LSODA, the CasADi Functions called from Python, events for the guard: what a
user would write without the workbench) and the ratio; the workbench's CVODES path too; (c) one evaluation of the
dynamics, compiled vs CasADi's interpreter; (d) the tuner at N = 50, 100, 200 and one margin evaluation; (e) compile
times. Speed targets are ratios and figures in this file, never assertions in the tests.
"""

from __future__ import annotations

import json
import platform
import statistics
import tempfile
import time
from pathlib import Path

import casadi as ca
import numpy as np

from ._version import __version__
from .control import SurfaceGains
from .layout import STATE
from .simulate import SimOptions, Walker

__all__ = ["bench", "lsoda_walk"]


def _median_time(fn, repeats: int):
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), times, out


def lsoda_walk(walker: Walker, gains: SurfaceGains, steps: int, rtol: float = 1e-8, atol: float = 1e-8):
    """The baseline: solve_ivp LSODA step by step with a terminal guard event, impact in between.

    Returns (touchdown times within each step, number of RHS calls)."""
    from scipy.integrate import solve_ivp

    f, guard, g = walker.closed_loop, walker.guard, gains.as_vector()

    def rhs(t, x):
        return np.array(f(t, x, g, 0.0)[0]).ravel()

    def touchdown(t, x):
        h, ahead, _ = (float(v) for v in guard(x))
        return h if ahead > 0 else abs(h) + 1e-6  # only a descent ahead of the stance foot crosses zero

    touchdown.terminal, touchdown.direction = True, -1
    x = walker.initial_state()
    t_max = walker.options.max_step_time_factor * walker.gait.step_time
    times, nfev = [], 0
    for _ in range(steps):
        sol = solve_ivp(rhs, (0.0, t_max), x, method="LSODA", events=touchdown, rtol=rtol, atol=atol)
        nfev += sol.nfev
        if not sol.t_events[0].size:
            break
        times.append(float(sol.t_events[0][0]))
        xm = sol.y_events[0][0]
        q_plus, dq_plus, _ = walker.plant.impact(STATE.part(xm, "q"), STATE.part(xm, "dq"))
        x = np.concatenate([np.array(q_plus).ravel(), np.array(dq_plus).ravel()])
    return np.array(times), nfev


def _machine() -> dict:
    from .codegen import find_compiler

    info = {"platform": platform.platform(), "machine": platform.machine(), "processor": platform.processor(),
            "cpus": __import__("os").cpu_count(), "python": platform.python_version(), "numpy": np.__version__,
            "casadi": ca.__version__, "workbench": __version__}
    try:
        info["compiler"] = str(find_compiler())
    except Exception as err:  # noqa: BLE001 - report, do not fail the benchmark
        info["compiler"] = f"none ({err})"
    try:
        model = Path("/proc/cpuinfo").read_text().split("model name")[1].split("\n")[0].strip(" :\t")
        info["cpu_model"] = model
    except (OSError, IndexError):
        pass
    return info


def bench(out: str | Path | None = "results/bench.json", quick: bool = False, repeats: int | None = None,
          progress=print) -> dict:
    """Run every benchmark; write ``out`` (JSON) and return the figures."""
    say = progress or (lambda *_: None)
    repeats = repeats or (1 if quick else 3)
    steps = 10 if quick else 120
    res: dict = {"machine": _machine(), "quick": quick, "repeats": repeats, "walk_steps": steps}
    walker = Walker(options=SimOptions(method="cvodes"))  # the tight reference and the baseline's functions
    paper, robust = SurfaceGains.paper(), SurfaceGains.paper(F0=1500.0)

    # (a) compiled walk, and (e) its cold compile time in a fresh cache
    from .fastwalk import FastWalk

    with tempfile.TemporaryDirectory() as cold:
        t0 = time.perf_counter()
        FastWalk(walker.plant, walker.controller, cache_dir=cold)
        res["compile_fastwalk_cold_s"] = time.perf_counter() - t0
    fw = FastWalk(walker.plant, walker.controller)
    walks = {}
    for label, gains in (("nominal", paper), ("F0_1500", robust)):
        say(f"(a) compiled walk, {steps} steps, {label}")
        med, times, out_fw = _median_time(lambda g=gains: fw.walk(g, steps), repeats)
        say(f"    median {med * 1000:.1f} ms ({out_fw['status']})")
        say(f"    CVODES path (rtol 1e-10), {steps} steps, {label}")
        t0 = time.perf_counter()
        ref = walker.walk(steps, gains)
        t_cvodes = time.perf_counter() - t0
        n = min(len(out_fw["touchdown_time"]), len(ref.steps))
        err = float(np.max(np.abs(out_fw["touchdown_time"][:n] - ref.steps.touchdown_time[:n]))) if n else None
        walks[label] = {"compiled_median_s": med, "compiled_times_s": times, "compiled_status": out_fw["status"],
                        "cvodes_s": t_cvodes, "cvodes_status": ref.status, "steps_compared": n,
                        "max_touchdown_time_difference_s": err,
                        "cvodes_over_compiled": t_cvodes / med if med > 0 else None}
        say(f"    CVODES {t_cvodes:.2f} s; touchdown times differ by at most {err:.2e} s over {n} steps")
    # (b) the baseline
    base_steps = steps
    say(f"(b) solve_ivp LSODA baseline, {base_steps} steps, nominal")
    t0 = time.perf_counter()
    td, nfev = lsoda_walk(walker, paper, base_steps)
    t_lsoda = time.perf_counter() - t0
    walks["nominal"].update({"lsoda_s": t_lsoda, "lsoda_rhs_calls": nfev, "lsoda_steps": len(td),
                             "lsoda_over_compiled": t_lsoda / walks["nominal"]["compiled_median_s"]})
    say(f"    {t_lsoda:.2f} s, {nfev} RHS calls: {walks['nominal']['lsoda_over_compiled']:.0f}x the compiled walk")
    res["walk"] = walks

    # (c) dynamics evaluation, (e) compile times
    from . import codegen

    say("(c) one forward_dynamics evaluation, compiled vs interpreter")
    res["dynamics"] = codegen.bench_dynamics(repeats=max(repeats, 3) if not quick else 3)
    say("(e) compile times (cold cache)")
    res["compile"] = codegen.bench_compile()

    # (d) the tuner and one margin evaluation
    import importlib

    say("(d) tuner at N = 50, 100, 200 and one margin evaluation over 200 samples")
    res["tune"] = importlib.import_module("workbench.tune").bench_tune(quick=quick, progress=say, repeats=repeats)
    if out:
        out = Path(out)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(res, indent=2, default=float) + "\n")
        say(f"wrote {out}")
    return res


def add_cli(sub) -> None:
    from .cli import positive_int

    p = sub.add_parser("bench", help="measure the compiled walk, the baseline, dynamics, tuner and compile times",
                       description="Measure the compiled walk, the baseline, dynamics, tuner and compile times; write "
                                   "the figures to the JSON file --out (an exact file name, checked before the work, "
                                   "written atomically). Exit 0, or 2 on a usage error.")
    p.add_argument("--out", default="results/bench.json", metavar="FILE",
                   help="JSON output file (default results/bench.json)")
    p.add_argument("--quick", action="store_true", help="10-step walks and single repeats")
    p.add_argument("--repeats", type=positive_int, help="repeats per timing (default 3, quick 1)")
    p.set_defaults(func=_run_cli)


def _run_cli(args) -> int:
    """Check --out before the minutes of measuring, then write it in one atomic step."""
    from .cli import EXIT_OK
    from .fileio import atomic_write_json, check_writable_file

    out = check_writable_file(args.out)
    res = bench(None, args.quick, args.repeats)
    atomic_write_json(out, res, default=float)
    print(f"wrote {out}")
    return EXIT_OK
