"""(h) robustness at speed: model-error walks with a new plant each on the compiled engine's lean path against the
same walks on CVODES (the route before plants were run-time inputs), and the MFPT by Monte Carlo.

- ``model_error``: 50-step walks, each on its own plant off Table I by up to +-10 % (``DisturbanceModel``), paper's
  gains, F0 = 0, eq 25; ``walk_many`` on 2 threads (walks per second) and CVODES one walk at a time (a new
  ``Walker`` per plant, as ``robustness.model_error_monte_carlo`` did), the ratio in the same run.
- ``mfpt``: ``robustness_walks`` for the paper's gains on rough ground (sigma 7.5 mm), ``walks`` walks of 100 steps
  from the cycle: the wall time and the MFPT with its interval.
"""

from __future__ import annotations

import time

from workbench.analysis.montecarlo import DisturbanceModel, robustness_walks
from workbench.core.progress import notify
from workbench.model.control import SurfaceGains
from workbench.model.params import BipedParams
from workbench.walk.options import DriverOptions, SimOptions

__all__ = ["bench_robustness"]


def bench_robustness(plants: int = 400, cvodes_plants: int = 3, mfpt_walks: int = 10_000, workers: int = 2,
                     steps: int = 50, mfpt_steps: int = 100, progress=None) -> dict:
    """Time the model-error walks on both routes and one MFPT estimate.

    Parameters
    ----------
    plants : int
        Plants walked on the compiled route.
    cvodes_plants : int
        Plants walked on CVODES (about 15 s each: a few give the rate).
    mfpt_walks : int
        Walks of the MFPT estimate (the target: 10,000 walks of 100 steps in at most 60 s).
    workers : int
        Threads of ``walk_many``.
    steps, mfpt_steps : int
        Steps of the model-error walks (50) and of the MFPT's (100).
    progress : callable, optional
        A ``workbench.core.progress`` callback.

    Returns
    -------
    dict
        ``model_error``: ``compiled_walks_per_s``, ``cvodes_walks_per_s``, ``ratio``, ``plants``, ``steps``,
        ``survival``; ``mfpt``: ``walks``, ``steps``, ``ground_sigma_m``, ``wall_time_s``, ``walks_per_s``,
        ``mfpt``, ``mfpt_low``, ``mfpt_high``, ``falls``.
    """
    from workbench.walk.walker import Walker

    notify(progress, f"(h) model-error walks: {plants} plants on walk_many, {cvodes_plants} on CVODES")
    engine = Walker().engine("compiled")
    model = DisturbanceModel(plant_spread=0.10)
    draws = model.draw(plants, steps, seed=1, step_time=engine.step_time)
    gains = SurfaceGains.paper()
    engine.walk_many(gains, 2, plants=draws.plants[:20], workers=workers)  # warm: pages, caches
    batch = engine.walk_many(gains, steps, plants=draws.plants, driver=DriverOptions(samples=False), workers=workers)
    compiled = batch.walks_per_second
    t0 = time.perf_counter()
    for p in draws.plants[:cvodes_plants]:
        Walker(p, model=BipedParams.paper(), options=SimOptions(method="cvodes")).walk(steps, gains)
    cvodes = cvodes_plants / (time.perf_counter() - t0)
    out = {"model_error": {"plants": plants, "steps": steps, "spread": 0.10, "compiled_walks_per_s": compiled,
                           "cvodes_walks_per_s": cvodes, "ratio": compiled / cvodes,
                           "survival": float(batch.success.mean()), "workers": workers}}
    notify(progress, f"(h) MFPT: {mfpt_walks} walks of {mfpt_steps} steps on rough ground")
    run = robustness_walks(engine, gains, DisturbanceModel(ground_sigma=0.0075), mfpt_walks, mfpt_steps, seed=3,
                           workers=workers)
    m = run.mfpt
    out["mfpt"] = {"walks": mfpt_walks, "steps": mfpt_steps, "ground_sigma_m": 0.0075, "wall_time_s": run.wall_time_s,
                   "walks_per_s": run.walks_per_second, "mfpt": m.mfpt, "mfpt_low": m.mfpt_low,
                   "mfpt_high": m.mfpt_high, "falls": m.falls}
    return out
