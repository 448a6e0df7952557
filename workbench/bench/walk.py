"""Sections (a) and (b) of ``workbench bench``: the walk on the compiled path against the workbench's CVODES path and
the baseline a user would write without the workbench (``scipy.integrate.solve_ivp``, LSODA), the compiled walk's
cold build time, and (f) the batch throughput of ``FastWalk.walk_many`` (walks per second per core, 1 -> 2 threads
and processes).

Every figure is a time or a rate of this one run, never an assertion in the tests. The machine may be shared: each
section records the load average and the CPU time beside the wall time (CPU time is what a contended core
stretches least)."""

from __future__ import annotations

import multiprocessing
import os
import statistics
import tempfile
import time
from functools import partial

import numpy as np

from workbench.core.layout import STATE
from workbench.core.progress import notify
from workbench.model.control import SurfaceGains
from workbench.walk.options import DriverOptions, PushParams
from workbench.walk.walker import SimOptions, Walker

__all__ = ["bench_walk", "bench_fastwalk_compile", "bench_throughput", "bench_flags", "lsoda_walk", "median_time",
           "long_walk_profile", "THROUGHPUT_TARGET", "LONG_WALK_TARGET_S", "LSODA_TARGET_RATIO"]

#: the throughput target of section (f): walks per second over the machine's (two) cores
THROUGHPUT_TARGET = 1500.0
#: the targets of section (a): one 120-step walk through ``Walker.walk`` (s), per gain set of ``WALK_GAINS``
LONG_WALK_TARGET_S = {"nominal": 0.04, "F0_1500": 0.05}
#: the fewest timings of the compiled walk in section (a) (each about 0.1 s; the machine may be shared)
WALK_TIMINGS = 9
#: the target of section (b): LSODA's time over the compiled walk's, nominal
LSODA_TARGET_RATIO = 400.0
#: the pieces of an integration step the account of section (a) multiplies (``layout.PART_TIMES``), each by the
#: driver's counter of the same name
_ACCOUNT = ("rhs", "jacobian", "events", "ref", "refd", "lu")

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
    from workbench.walk.compiled.fastwalk import FastWalk

    walker = walker or reference_walker()
    with tempfile.TemporaryDirectory() as cold:
        t0 = time.perf_counter()
        FastWalk(walker.plant, walker.controller, cache_dir=cold)
        return time.perf_counter() - t0


def bench_walk(steps: int = 120, repeats: int = 3, walker: Walker | None = None, progress=None) -> dict:
    """Sections (a) and (b): the compiled walk against the CVODES walk and the LSODA baseline.

    Per gain set of ``WALK_GAINS``: the compiled walk's median time over ``repeats`` (at least ``WALK_TIMINGS``;
    ``Walker.walk`` with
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
        A ``workbench.core.progress`` callback (one ``Progress`` argument, ``print`` works), called at each stage.

    Returns
    -------
    dict
        Per label ("nominal", "F0_1500"): ``compiled_median_s`` (``Walker.walk``, all included; ``target_s``,
        ``meets_target``: ``LONG_WALK_TARGET_S``),
        ``compiled_driver_s`` (the C run alone, last repeat), ``compiled_samples``, ``compiled_times_s``,
        ``compiled_status``, ``long_walk`` (``long_walk_profile``: where the time goes),
        ``cvodes_s``, ``cvodes_status``, ``steps_compared``, ``max_touchdown_time_difference_s``,
        ``cvodes_over_compiled``; "nominal" also ``lsoda_s``, ``lsoda_rhs_calls``, ``lsoda_steps``,
        ``lsoda_over_compiled``, ``lsoda_target_ratio`` and ``meets_lsoda_target``.
    """
    say = partial(notify, progress)
    walker = walker or reference_walker()
    compiled = Walker(walker.plant_params, walker.gait_params, walker.model_params,
                      options=SimOptions(method="compiled"))
    compiled.walk(1)  # builds (or loads) the compiled engine outside the timings
    from workbench.walk.compiled.fastwalk import FastWalk

    engine = FastWalk(compiled.plant, compiled.controller)  # the same library, from the cache
    walks = {}
    for label, gains in WALK_GAINS.items():
        say(f"(a) compiled walk, {steps} steps, {label}")
        med, times, fast = median_time(lambda g=gains: compiled.walk(steps, g), max(repeats, WALK_TIMINGS))
        say(f"    median {med * 1000:.1f} ms ({fast.status})")
        profile = long_walk_profile(engine, gains, steps, repeats, label)
        target = LONG_WALK_TARGET_S[label]
        say(f"    FastWalk.walk {profile['fastwalk_median_s'] * 1000:.1f} ms (C {profile['driver_median_s'] * 1000:.1f}"
            f" ms, of which samples {profile['samples_share']:.0%}); C without samples "
            f"{profile['driver_no_samples_median_s'] * 1000:.1f} ms; the outputs, when read, "
            f"{profile['outputs_on_demand_s'] * 1000:.1f} ms; target {target * 1000:.0f} ms")
        say("    where the C run goes: " + ", ".join(f"{k} {v['share']:.0%}" for k, v in profile["account"].items()))
        say(f"    CVODES path (rtol 1e-10), {steps} steps, {label}")
        t0 = time.perf_counter()
        ref = walker.walk(steps, gains)
        t_cvodes = time.perf_counter() - t0
        n = min(len(fast.steps), len(ref.steps))
        diff = np.abs(fast.steps.touchdown_time[:n] - ref.steps.touchdown_time[:n])
        err = float(np.max(diff)) if n else None
        walks[label] = {"compiled_median_s": med, "compiled_times_s": times, "compiled_status": fast.status,
                        "target_s": target, "meets_target": med <= target,
                        "compiled_driver_s": float(fast.engine.get("wall_time", float("nan"))),
                        "compiled_samples": int(fast.t.size), "long_walk": profile,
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
                    "lsoda_over_compiled": t_lsoda / med if med > 0 else None, "lsoda_target_ratio": LSODA_TARGET_RATIO,
                    "meets_lsoda_target": med > 0 and t_lsoda / med >= LSODA_TARGET_RATIO})
    say(f"    {t_lsoda:.2f} s, {nfev} RHS calls: {t_lsoda / med:.0f}x the compiled walk" if med > 0 else
        f"    {t_lsoda:.2f} s, {nfev} RHS calls")
    return walks


def long_walk_profile(engine, gains: SurfaceGains, steps: int = 120, repeats: int = 3, label: str = "nominal") -> dict:
    """Where the time of one long compiled walk goes: the Python wrapper, the C run, its samples, its outputs when
    read, and each piece of the integration (the driver's counters times each piece's cost per call, timed in C by
    ``FastWalk.part_times`` between the walks).

    Parameters
    ----------
    engine : FastWalk
        The compiled walk.
    gains : SurfaceGains
        The controller's gains.
    steps : int
        Steps of the walk.
    repeats : int
        Timings of each variant (at least ``WALK_TIMINGS``, alternating; medians reported).
    label : str
        The gain set's key of ``LONG_WALK_TARGET_S``.

    Returns
    -------
    dict
        ``fastwalk_median_s`` and ``fastwalk_cpu_median_s`` (``FastWalk.walk`` with samples, wall and CPU time),
        ``driver_median_s`` (its C run), ``driver_no_samples_median_s`` (the C run with
        ``DriverOptions(samples=False)``), ``python_overhead_s`` (wrapper minus C), ``samples_share`` (the
        fraction of the C run spent on the samples: the dense output and the writes), ``outputs_on_demand_s`` (the
        first read of ``tau``: the outputs of every sample in one C pass, which a walk read only for its verdict
        never pays) and ``outputs_share`` (its fraction of a walk that reads them), ``trailing_velocity_s`` (the
        first read of ``steps.trailing_foot_velocity``), ``samples``, ``stats`` (the driver's counters),
        ``part_times_s`` (seconds per call of each piece, medians), ``account`` (per piece: its ``calls``, ``s`` =
        calls x cost and ``share`` of the C run without samples; ``other``: the rest, the driver's own arithmetic:
        the stages' combinations, the error norm, the dense output, the event logic), ``target_s`` and
        ``meets_target`` (``FastWalk.walk`` within the target), ``load_average``.
    """
    with_s, cpu, c_with, c_without, outs, trail, parts = [], [], [], [], [], [], []
    walk = stats = None
    for _ in range(max(repeats, WALK_TIMINGS)):
        t0, p0 = time.perf_counter(), time.process_time()
        walk = engine.walk(gains, steps)
        with_s.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - p0)
        c_with.append(walk.engine["wall_time"])
        t0 = time.perf_counter()
        walk.tau  # noqa: B018 - the first read computes the outputs
        outs.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        walk.steps.trailing_foot_velocity  # noqa: B018 - the first read evaluates the impact map
        trail.append(time.perf_counter() - t0)
        bare = engine.walk(gains, steps, driver=DriverOptions(samples=False))
        c_without.append(bare.engine["wall_time"])
        stats = bare.engine["stats"]
        parts.append(engine.part_times(gains, reps=2000))
    med = statistics.median
    fw, cw, cn, out_s = med(with_s), med(c_with), med(c_without), med(outs)
    per_call = {k: med(p[k] for p in parts) for k in parts[0]}
    account = {}
    for piece in _ACCOUNT:
        spent = stats[piece] * per_call[piece]
        account[piece] = {"calls": int(stats[piece]), "s": spent, "share": spent / cn if cn > 0 else None}
    other = cn - sum(v["s"] for v in account.values())
    account["other"] = {"calls": None, "s": other, "share": other / cn if cn > 0 else None}
    target = LONG_WALK_TARGET_S.get(label)
    return {"fastwalk_median_s": fw, "fastwalk_cpu_median_s": med(cpu), "driver_median_s": cw,
            "driver_no_samples_median_s": cn, "python_overhead_s": fw - cw,
            "samples_share": (cw - cn) / cw if cw > 0 else None, "outputs_on_demand_s": out_s,
            "outputs_share": out_s / (fw + out_s) if fw + out_s > 0 else None, "trailing_velocity_s": med(trail),
            "samples": int(walk.t.size), "stats": stats, "part_times_s": per_call, "account": account,
            "status": walk.status, "target_s": target, "meets_target": target is not None and fw <= target,
            "load_average": list(os.getloadavg())}


def bench_flags(walker: Walker | None = None, steps: int = 120, repeats: int = 5, progress=None) -> dict:
    """The compiler flags measured: for each of ``fastwalk_model.CANDIDATE_FLAGS``, the compiled walk built with it
    against the walk built without it (``FLAGS`` and ``FLAGS`` less the flag when ``FLAGS`` holds it, else ``FLAGS``
    plus the flag and ``FLAGS``), walked in turn (120 steps, nominal and F0 = 1500, no samples).

    Each variant is a library of its own in the build cache (built once per machine and flag set; the first run
    compiles each, about a minute). The walks alternate between the libraries, so a load that comes and goes
    affects both alike; the CPU times' medians are compared.

    Parameters
    ----------
    walker : Walker, optional
        Whose plant and controller are compiled (default ``Walker()``).
    steps : int
        Steps of each walk.
    repeats : int
        Rounds of walks (each walks every library once per gain set).
    progress : callable, optional
        A ``workbench.core.progress`` callback.

    Returns
    -------
    dict
        ``flags`` (``FLAGS``), then per candidate flag: ``cpu_median_s`` (the two walks' CPU time with it) against
        ``baseline_cpu_median_s`` (without it), ``ratio`` (without over with: above 1, the flag is faster),
        ``touchdown_shift_s`` (the largest change of a touchdown time it causes), ``compile_s`` (0 for a library
        already in the cache) and ``kept`` (whether ``FLAGS`` holds it).
    """
    from workbench.codegen.cache import DEFAULT_FLAGS
    from workbench.walk.compiled.fastwalk import FastWalk, FastWalkUnavailable
    from workbench.walk.compiled.fastwalk_model import CANDIDATE_FLAGS, FLAGS

    say = partial(notify, progress)
    walker = walker or Walker()
    base = FastWalk(walker.plant, walker.controller)
    native = base.flags[len(FLAGS):]  # -march=native, as the engine adds it
    engines, compile_s, pairs = {FLAGS: base}, {}, {}
    for flag in CANDIDATE_FLAGS:
        with_flag = FLAGS if flag in FLAGS else FLAGS + (flag,)
        pairs[flag] = (with_flag, tuple(f for f in with_flag if f != flag))
        for flags in pairs[flag]:
            if flags in engines:
                continue
            say(f"(a) the compiled walk built with {' '.join(flags[len(DEFAULT_FLAGS):])} (cached after a first run)")
            try:
                eng = FastWalk(walker.plant, walker.controller, flags=flags, native=bool(native))
            except FastWalkUnavailable:
                continue
            compile_s[flags] = eng.compile_time
            engines[flags] = eng
    cpu = {k: [] for k in engines}
    touchdowns = {}
    bare = DriverOptions(samples=False)
    for eng in engines.values():  # each library's first call (its pages, its caches) outside the timings
        eng.walk(WALK_GAINS["nominal"], 1, driver=bare)
    for _ in range(max(1, repeats)):
        for flags, eng in engines.items():
            p0 = time.process_time()
            runs = [eng.walk(g, steps, driver=bare) for g in WALK_GAINS.values()]
            cpu[flags].append(time.process_time() - p0)
            touchdowns[flags] = [r.steps.touchdown_time for r in runs]
    med = statistics.median
    out: dict = {"flags": list(FLAGS)}
    for flag, (on, off) in pairs.items():
        if on not in engines or off not in engines:
            out[flag] = {"built": False, "kept": flag in FLAGS}
            continue
        c, b = med(cpu[on]), med(cpu[off])
        shift = max(float(np.max(np.abs(a - t), initial=0.0)) if a.shape == t.shape else float("inf")
                    for a, t in zip(touchdowns[on], touchdowns[off]))
        out[flag] = {"cpu_median_s": c, "baseline_cpu_median_s": b, "ratio": b / c if c > 0 else None,
                     "touchdown_shift_s": shift, "compile_s": compile_s.get(on, 0.0) + compile_s.get(off, 0.0),
                     "kept": flag in FLAGS, "built": True}
        say(f"    {flag}: {b / c:.3f}x the speed without it; touchdowns moved by {shift:.1e} s")
    return out


def push_batch(n: int) -> dict:
    """The throughput case: ``n`` ten-step walks, the paper's gains with F0 = 1500 N m and the paper's push (700 N m
    in step 4), point foot, no samples.

    Parameters
    ----------
    n : int
        Walks.

    Returns
    -------
    dict
        ``walk_many``'s keyword arguments.
    """
    return {"gains": SurfaceGains.paper(F0=1500.0), "steps": 10, "push": [PushParams.paper()] * n,
            "driver": DriverOptions(samples=False)}


def _process_worker(n: int, barrier, queue) -> None:
    """One process of the scaling measurement: build (from the cache), wait for the others, walk ``n`` walks."""
    from workbench.walk.compiled.fastwalk import FastWalk

    walker = Walker()
    engine = FastWalk(walker.plant, walker.controller)
    engine.walk_many(**push_batch(8))  # warm
    barrier.wait()
    t0, p0 = time.perf_counter(), time.process_time()
    batch = engine.walk_many(**push_batch(n))
    queue.put((t0, time.perf_counter(), time.process_time() - p0, sorted(set(batch.status.tolist()))))


def _processes_rate(n: int, processes: int) -> dict:
    """``n`` walks split over ``processes`` spawned processes, timed from a common start to the last finish."""
    ctx = multiprocessing.get_context("spawn")
    barrier, queue = ctx.Barrier(processes), ctx.Queue()
    share = [n // processes + (i < n % processes) for i in range(processes)]
    procs = [ctx.Process(target=_process_worker, args=(k, barrier, queue), daemon=True) for k in share]
    for p in procs:
        p.start()
    got = [queue.get(timeout=600) for _ in procs]
    for p in procs:
        p.join(timeout=60)
    span = max(g[1] for g in got) - min(g[0] for g in got)
    cpu = sum(g[2] for g in got)
    return {"processes": processes, "walks": n, "wall_s": span, "cpu_s": cpu, "walks_per_s": n / span,
            "walks_per_cpu_s": n / cpu, "statuses": sorted({c for g in got for c in g[3]})}


def bench_throughput(n_walks: int = 10_000, workers: tuple = (1, 2), processes: bool = True,
                     progress=None) -> dict:
    """Section (f): ``n_walks`` ten-step push walks (``push_batch``) through ``FastWalk.walk_many``.

    Per worker count (threads of one process) and, with ``processes``, the same walks split over that many spawned
    processes: the wall time, the CPU time, walks per second and walks per CPU second (per core), and the scaling
    from 1 to the largest count. For comparison, the per-walk cost of the single-walk paths (``FastWalk.walk``
    without samples, ``Walker.walk``) on a few walks, and a mixed batch (push torques from -700 to 700 N m, point
    foot and pinned: walks that complete cost more than the lift-offs).

    Parameters
    ----------
    n_walks : int
        Walks per measurement.
    workers : tuple of int
        Thread (and process) counts.
    processes : bool
        Also measure separate processes.
    progress : callable, optional
        A ``workbench.core.progress`` callback.

    Returns
    -------
    dict
        ``case``, ``n_walks``, ``threads`` (per count: ``wall_s``, ``cpu_s``, ``walks_per_s``,
        ``walks_per_cpu_s``, ``statuses``), ``processes`` (the same per count), ``scaling_threads`` and
        ``scaling_processes`` (rate at the largest count over the rate at 1), ``target_walks_per_s``,
        ``meets_target`` (the best rate), ``single_walk_s`` (``FastWalk.walk`` without samples) and
        ``walker_walk_s`` (``Walker.walk``) per walk, ``mixed`` (rates of the mixed batch), ``agrees_with_walk``
        (the batch's first verdicts and touchdown times equal ``FastWalk.walk``'s), ``load_average`` (before, after).
    """
    from dataclasses import replace

    import numpy as np

    from workbench.walk.compiled.fastwalk import FastWalk

    say = partial(notify, progress)
    load0 = list(os.getloadavg())
    walker = Walker()
    engine = FastWalk(walker.plant, walker.controller)
    case = push_batch(n_walks)
    engine.walk_many(**push_batch(16))
    res: dict = {"case": "10 steps, paper gains F0 = 1500, paper push (700 N m, step 4), point foot, no samples",
                 "n_walks": n_walks, "threads": {}, "processes": {}}
    for w in workers:
        say(f"(f) walk_many: {n_walks} push walks on {w} thread(s)")
        p0 = time.process_time()
        batch = engine.walk_many(**case, workers=w)
        cpu = time.process_time() - p0
        res["threads"][w] = {"wall_s": batch.wall_time, "cpu_s": cpu, "walks_per_s": batch.walks_per_second,
                             "walks_per_cpu_s": n_walks / cpu if cpu > 0 else None,
                             "statuses": sorted(set(batch.status.tolist()))}
        say(f"    {batch.walks_per_second:.0f} walks/s ({n_walks / cpu:.0f} per CPU second)")
    if processes:
        for w in workers:
            say(f"(f) {n_walks} push walks over {w} process(es)")
            res["processes"][w] = _processes_rate(n_walks, w)
            say(f"    {res['processes'][w]['walks_per_s']:.0f} walks/s")
    lo, hi = min(workers), max(workers)
    res["scaling_threads"] = res["threads"][hi]["walks_per_s"] / res["threads"][lo]["walks_per_s"]
    if processes:
        res["scaling_processes"] = res["processes"][hi]["walks_per_s"] / res["processes"][lo]["walks_per_s"]
    best = max([v["walks_per_s"] for v in res["threads"].values()]
               + [v["walks_per_s"] for v in res["processes"].values()])
    res["target_walks_per_s"], res["meets_target"] = THROUGHPUT_TARGET, best >= THROUGHPUT_TARGET
    res["time_for_10000_s"] = 10_000 / best
    k = min(50, n_walks)
    gains, push = case["gains"], PushParams.paper()
    res["single_walk_s"] = median_time(lambda: engine.walk(gains, 10, push=push, driver=case["driver"]), k)[0]
    res["walker_walk_s"] = median_time(lambda: walker.walk(10, gains, push, options=SimOptions()), min(k, 20))[0]
    first = engine.walk_many(**push_batch(1))
    one = engine.walk(gains, 10, push=push, driver=case["driver"])
    res["agrees_with_walk"] = bool(first.status[0] == one.status and np.array_equal(
        first.touchdown_time[0, :one.steps_completed], one.steps.touchdown_time))
    m = max(2, n_walks // 5)
    torques = np.linspace(-700.0, 700.0, m)
    pushes = [replace(push, torque=float(t)) for t in torques]
    res["mixed"] = {"n_walks": 2 * m}
    for w in (lo, hi):
        t0, p0 = time.perf_counter(), time.process_time()
        outs = [engine.walk_many(gains, 10, push=pushes, options=SimOptions(pinned=pin), workers=w)
                for pin in (False, True)]
        wall, cpu = time.perf_counter() - t0, time.process_time() - p0
        res["mixed"][w] = {"walks_per_s": 2 * m / wall, "walks_per_cpu_s": 2 * m / cpu,
                           "statuses": {s: int(c) for s, c in zip(*np.unique(np.concatenate([o.status for o in outs]),
                                                                             return_counts=True))}}
    say(f"    mixed pushes: {res['mixed'][hi]['walks_per_s']:.0f} walks/s on {hi} threads")
    res["load_average"] = [load0, list(os.getloadavg())]
    return res
