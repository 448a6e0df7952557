"""Sections (a) and (b) of ``workbench bench``: the walk on the compiled path against the workbench's CVODES path and
the baseline a user would write without the workbench (``scipy.integrate.solve_ivp``, LSODA), and the compiled
walk's cold build time."""

from __future__ import annotations

import statistics
import tempfile
import time
from functools import partial

import numpy as np

from ..control import SurfaceGains
from ..layout import STATE
from ..progress import notify
from ..simulate import SimOptions, Walker

__all__ = ["bench_walk", "bench_fastwalk_compile", "lsoda_walk", "median_time"]

#: the labelled gain sets of section (a): the paper's, and the robust one of the push walk
WALK_GAINS = {"nominal": SurfaceGains.paper(), "F0_1500": SurfaceGains.paper(F0=1500.0)}


def median_time(fn, repeats: int):
    """Time ``repeats`` calls of ``fn()``.

    Parameters
    ----------
    fn : callable
        Called without arguments.
    repeats : int
        Number of calls.

    Returns
    -------
    median : float
        The median wall time (s).
    times : list of float
        Every call's wall time (s).
    out : object
        The last call's result.
    """
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), times, out


def lsoda_walk(walker: Walker, gains: SurfaceGains, steps: int, rtol: float = 1e-8, atol: float = 1e-8):
    """The baseline: solve_ivp LSODA step by step with a terminal guard event, impact in between.

    What a user would write without the workbench: the closed loop's CasADi Function called from Python.

    Parameters
    ----------
    walker : Walker
        Its ``closed_loop``, ``guard`` and ``plant.impact`` Functions and its start state are used.
    gains : SurfaceGains
        The controller's gains.
    steps : int
        Steps to walk (fewer if a step ends without touchdown).
    rtol, atol : float
        LSODA's tolerances.

    Returns
    -------
    step_times : numpy.ndarray
        The touchdown time within each step (s).
    rhs_calls : int
        Evaluations of the right-hand side.
    """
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


def reference_walker() -> Walker:
    """The CVODES walker: the tight reference (rtol 1e-10) and the baseline's CasADi Functions.

    Returns
    -------
    Walker
        The paper's biped and gait, ``SimOptions(method="cvodes")``.
    """
    return Walker(options=SimOptions(method="cvodes"))


def bench_fastwalk_compile(walker: Walker | None = None) -> float:
    """Seconds to build the compiled walk (``FastWalk``) in a fresh, empty cache.

    Parameters
    ----------
    walker : Walker, optional
        Whose plant and controller are compiled (default: ``reference_walker()``).

    Returns
    -------
    float
        Code generation, compilation and loading (s).
    """
    from ..fastwalk import FastWalk

    walker = walker or reference_walker()
    with tempfile.TemporaryDirectory() as cold:
        t0 = time.perf_counter()
        FastWalk(walker.plant, walker.controller, cache_dir=cold)
        return time.perf_counter() - t0


def bench_walk(steps: int = 120, repeats: int = 3, walker: Walker | None = None, progress=None) -> dict:
    """Sections (a) and (b): the compiled walk against the CVODES walk and the LSODA baseline.

    Per gain set of ``WALK_GAINS``: the compiled walk's median time over ``repeats`` (``Walker.walk`` with
    ``method="compiled"``, the engine built beforehand), the CVODES walk's time and the largest touchdown-time
    difference between them; for "nominal" also the LSODA baseline. Every ratio divides times of this one run.

    Parameters
    ----------
    steps : int
        Steps of every walk.
    repeats : int
        Timings of the compiled walk (the others run once).
    walker : Walker, optional
        The CVODES walker (default ``reference_walker()``); the compiled one walks the same biped and gait.
    progress : callable, optional
        A ``workbench.progress`` callback (one ``Progress`` argument, ``print`` works), called at each stage.

    Returns
    -------
    dict
        Per label ("nominal", "F0_1500"): ``compiled_median_s`` (``Walker.walk``, all included),
        ``compiled_driver_s`` (the C run alone, last repeat), ``compiled_samples``, ``compiled_times_s``,
        ``compiled_status``,
        ``cvodes_s``, ``cvodes_status``, ``steps_compared``, ``max_touchdown_time_difference_s``,
        ``cvodes_over_compiled``; "nominal" also ``lsoda_s``, ``lsoda_rhs_calls``, ``lsoda_steps``,
        ``lsoda_over_compiled``.
    """
    say = partial(notify, progress)
    walker = walker or reference_walker()
    compiled = Walker(walker.plant_params, walker.gait_params, walker.model_params,
                      options=SimOptions(method="compiled"))
    compiled.walk(1)  # builds (or loads) the compiled engine outside the timings
    walks = {}
    for label, gains in WALK_GAINS.items():
        say(f"(a) compiled walk, {steps} steps, {label}")
        med, times, fast = median_time(lambda g=gains: compiled.walk(steps, g), repeats)
        say(f"    median {med * 1000:.1f} ms ({fast.status})")
        say(f"    CVODES path (rtol 1e-10), {steps} steps, {label}")
        t0 = time.perf_counter()
        ref = walker.walk(steps, gains)
        t_cvodes = time.perf_counter() - t0
        n = min(len(fast.steps), len(ref.steps))
        diff = np.abs(fast.steps.touchdown_time[:n] - ref.steps.touchdown_time[:n])
        err = float(np.max(diff)) if n else None
        walks[label] = {"compiled_median_s": med, "compiled_times_s": times, "compiled_status": fast.status,
                        "compiled_driver_s": float(fast.engine.get("wall_time", float("nan"))),
                        "compiled_samples": int(fast.t.size),
                        "cvodes_s": t_cvodes, "cvodes_status": ref.status, "steps_compared": n,
                        "max_touchdown_time_difference_s": err,
                        "cvodes_over_compiled": t_cvodes / med if med > 0 else None}
        say(f"    CVODES {t_cvodes:.2f} s; touchdown times differ by at most "
            f"{'n/a' if err is None else f'{err:.2e}'} s over {n} steps")
    say(f"(b) solve_ivp LSODA baseline, {steps} steps, nominal")
    nominal = walks["nominal"]
    t0 = time.perf_counter()
    td, nfev = lsoda_walk(walker, WALK_GAINS["nominal"], steps)
    t_lsoda = time.perf_counter() - t0
    med = nominal["compiled_median_s"]
    nominal.update({"lsoda_s": t_lsoda, "lsoda_rhs_calls": nfev, "lsoda_steps": len(td),
                    "lsoda_over_compiled": t_lsoda / med if med > 0 else None})
    say(f"    {t_lsoda:.2f} s, {nfev} RHS calls: {t_lsoda / med:.0f}x the compiled walk" if med > 0 else
        f"    {t_lsoda:.2f} s, {nfev} RHS calls")
    return walks
