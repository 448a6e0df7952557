"""Section (d) of ``workbench bench``: the tuner (``workbench.tune.frozen``) at several sample counts and one evaluation
of the frozen-time margin."""

from __future__ import annotations

import statistics
import time
from functools import partial

from workbench.core.progress import notify
from workbench.model.control import SurfaceGains

__all__ = ["bench_tune", "TUNE_SAMPLES"]

#: the sample counts N the tuner is timed at
TUNE_SAMPLES = (50, 100, 200)
_CALLS = 200  # margin evaluations per timing


def bench_tune(quick: bool = False, progress=None, repeats: int | None = None, samples=TUNE_SAMPLES,
               margin_samples: int = 200) -> dict:
    """Section (d): the tuner (one start from the paper's gains) at each N of ``samples``, and one margin evaluation.

    Parameters
    ----------
    quick : bool
        One repeat unless ``repeats``.
    progress : callable, optional
        A ``workbench.core.progress`` callback (one ``Progress`` argument, ``print`` works), called per N and per
        margin route.
    repeats : int, optional
        Tune calls per N (default 3, quick 1).
    samples : sequence of int
        The sample counts N.
    margin_samples : int
        Gait samples of the timed margin function.

    Returns
    -------
    dict
        ``build_s``: the build time the first tune call reports (the NLP built or loaded from the cache, and its
        sample grid); ``tune``: per N (key ``str(N)``) ``solve_s`` (median), ``times_s``, ``status``, ``success``,
        ``iterations``, ``rounds``, ``margin_checked``; ``margin_eval``: per route ("certified", "eig") the
        ``samples``, the ``median_s`` of one evaluation and ``margin_paper_gains``.
    """
    from workbench.stability.frozen import stability_analysis
    from workbench.tune.frozen import TuneOptions, tune

    say = partial(notify, progress)
    repeats = repeats or (1 if quick else 3)
    out: dict = {"build_s": None, "tune": {}}
    for n in samples:
        times, res = [], None
        for _ in range(repeats):
            res = tune(options=TuneOptions(samples=n, starts=1))
            if out["build_s"] is None:
                out["build_s"] = res.build_time_s
            times.append(res.starts[0].wall_time_s)
        s0 = res.starts[0]
        out["tune"][str(n)] = {"solve_s": statistics.median(times), "times_s": times, "status": s0.status,
                               "success": s0.success, "iterations": s0.iterations, "rounds": s0.rounds,
                               "margin_checked": res.margin}
        say(f"tune N = {n}: {statistics.median(times):.2f} s, {s0.status}, {s0.iterations} it, "
            f"margin {res.margin:+.3f}")
    S = stability_analysis()
    paper = SurfaceGains.paper().as_vector()
    out["margin_eval"] = {}
    for method in ("certified", "eig"):
        fn = S.margin_fn(margin_samples, method=method)
        fn(paper)  # the first call builds what the method needs
        per = []
        for _ in range(max(3, repeats)):
            t0 = time.perf_counter()
            for _ in range(_CALLS):
                fn(paper)
            per.append((time.perf_counter() - t0) / _CALLS)
        out["margin_eval"][method] = {"samples": margin_samples, "median_s": statistics.median(per),
                                      "margin_paper_gains": fn(paper)}
        say(f"margin_fn({margin_samples}) [{method}]: {statistics.median(per) * 1e3:.3f} ms")
    return out
