"""``workbench robustness --study``: the robustness study of ``results/robustness/``.

- **Model error**: 1,000 seeded plants whose masses, COM distances and central inertias are off Table I by up to
  +-10, +-20 and +-30 % (each independently, uniform), walked 50 steps from the reference by the paper's gains for
  the four controller variants (eq 25's or the measured torso acceleration in eq 26, F0 = 0 or 1500): survival,
  the failure modes and the peak torques.
- **MFPT curves**: the mean first-passage time (steps completed before a fall, ``analysis.mfpt``) against the
  ground's roughness (per-step rises ~ N(0, sigma^2)), against random torso couples in every step (|N(0, sigma^2)|,
  either sign, 20 ms, onset uniform over the step) and against the model-error spread, for the paper's gains and
  the tuned sets of ``results/summary.json`` (orbital radius, GSN) in the four variants, walks of 100 steps from
  the settled cycle.
- **Markov chain**: for the paper's gains on rough ground, Saglam and Byl's meshed chain of the post-impact states
  against the survival estimate.

Everything is walked on the compiled engine's lean path (``analysis.montecarlo.robustness_walks``), seeded. The
folder gets ``summary.json``, ``README.md`` (from the summary) and the figures, each written atomically.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import replace
from pathlib import Path

from workbench.analysis.montecarlo import DisturbanceModel, robustness_walks
from workbench.core.errors import ConfigError
from workbench.core.progress import notify
from workbench.model.control import ControllerOptions, SurfaceGains

__all__ = ["VARIANTS", "SCALES", "gain_sets", "run_study", "redraw"]

#: The controller variants: (torso acceleration in eq 26, F0).
VARIANTS = {"model_F0_0": ("model", 0.0), "model_F0_1500": ("model", 1500.0), "measured_F0_0": ("measured", 0.0),
            "measured_F0_1500": ("measured", 1500.0)}
#: Sizes: (Monte Carlo plants per cell, MFPT walks per point, MFPT steps, Markov walks).
SCALES = {"full": (1000, 100, 100, 2000), "quick": (200, 40, 60, 400), "tiny": (8, 6, 6, 30)}
SPREADS = (0.10, 0.20, 0.30)
GROUND_SIGMA_MM = (2.5, 5.0, 10.0, 15.0)
PUSH_SIGMA_NM = (50.0, 100.0, 200.0)
CURVE_SPREADS = (0.10, 0.30)
MARKOV_SIGMA_MM = 7.5


def gain_sets(summary_path: str | Path | None = "results/summary.json") -> dict[str, SurfaceGains]:
    """The gain sets compared: the paper's and the tuned sets ``workbench reproduce`` recorded.

    Parameters
    ----------
    summary_path : str or pathlib.Path or None
        ``results/summary.json`` (its ``comparison.gain_sets``); None or a missing file: the paper's only.

    Returns
    -------
    dict
        Name -> gains (``paper``, ``orbital_radius``, ``orbital_gsn`` where recorded).

    Raises
    ------
    ConfigError
        The file exists but is not the summary ``workbench reproduce`` writes.
    """
    sets = {"paper": SurfaceGains.paper()}
    if summary_path is None or not Path(summary_path).exists():
        return sets
    try:
        recorded = json.loads(Path(summary_path).read_text())["comparison"]["gain_sets"]
    except (KeyError, TypeError, ValueError) as err:
        raise ConfigError(f"{summary_path}: not a `workbench reproduce` summary with comparison.gain_sets "
                          f"({err})") from None
    for name in ("orbital_radius", "orbital_gsn"):
        if name in recorded:
            sets[name] = SurfaceGains.from_dict(recorded[name]["gains"])
    return sets


def _engine(acceleration: str):
    from workbench.walk.walker import Walker

    return Walker(controller=ControllerOptions(torso_acceleration=acceleration)).engine("compiled")


def _row(run) -> dict:
    s = run.summary()
    keep = ("walks", "steps", "survival", "counts", "mfpt", "walks_per_second", "peak_tau_Nm", "within_600Nm",
            "markov")
    return {k: s[k] for k in keep if k in s}


def run_study(out: str | Path = "results/robustness", scale: str = "full", summary_path="results/summary.json",
              workers: int = 2, progress=None) -> dict:
    """Walk the study and write ``out``: summary.json, README.md and the figures.

    Parameters
    ----------
    out : str or pathlib.Path
        The folder (created; its files of the same names replaced atomically).
    scale : {"full", "quick", "tiny"}
        ``SCALES``: walks per cell and point.
    summary_path : str or pathlib.Path or None
        Where the tuned gain sets are read (``gain_sets``).
    workers : int
        Threads of the compiled walk.
    progress : callable, optional
        A ``workbench.core.progress`` callback after each cell and point.

    Returns
    -------
    dict
        The summary written.
    """
    from workbench.core.fileio import atomic_write_json, atomic_write_text, check_writable_dir
    from workbench.core.validate import check_choice

    check_choice("scale", scale, tuple(SCALES))
    out = Path(out)
    out = check_writable_dir(out)
    plants, walks, steps, markov_walks = SCALES[scale]
    started = time.perf_counter()
    sets = gain_sets(summary_path)
    engines = {acc: _engine(acc) for acc in ("model", "measured")}
    cells = len(SPREADS) * len(VARIANTS) + len(sets) * len(VARIANTS) * (len(GROUND_SIGMA_MM) + len(PUSH_SIGMA_NM)
                                                                       + len(CURVE_SPREADS)) + 1
    done = 0

    def tick(what: str) -> None:
        nonlocal done
        done += 1
        notify(progress, what, done, cells)

    # the model-error Monte Carlo: the paper's gains, from the reference (as the envelopes' model_error sweeps)
    monte_carlo = {}
    for spread in SPREADS:
        for name, (acc, f0) in VARIANTS.items():
            run = robustness_walks(engines[acc], replace(SurfaceGains.paper(), F0=f0),
                                   DisturbanceModel(plant_spread=spread), plants, 50, seed=2026, start="reference",
                                   samples=True, workers=workers)
            monte_carlo[f"{name}_spread_{round(100 * spread)}"] = dict(_row(run), spread=spread, variant=name)
            tick(f"model error +-{100 * spread:g} %, {name}: {run.message}")
    # MFPT curves: every gain set and variant, walks from the settled cycle
    curves = {}
    axes = (("ground_sigma_mm", GROUND_SIGMA_MM, lambda v: DisturbanceModel(ground_sigma=v / 1000)),
            ("push_sigma_Nm", PUSH_SIGMA_NM, lambda v: DisturbanceModel(push_sigma=v)),
            ("spread", CURVE_SPREADS, lambda v: DisturbanceModel(plant_spread=v)))
    for set_name, gains in sets.items():
        for name, (acc, f0) in VARIANTS.items():
            g = replace(gains, F0=f0)
            for axis, values, model in axes:
                points = []
                for v in values:
                    try:
                        run = robustness_walks(engines[acc], g, model(v), walks, steps, seed=7, workers=workers)
                        points.append(dict(_row(run), value=v))
                        tick(f"{set_name} {name} {axis} {v:g}: {run.message}")
                    except Exception as err:  # noqa: BLE001 - e.g. no undisturbed cycle: the point says so
                        points.append({"value": v, "error": str(err).splitlines()[0]})
                        tick(f"{set_name} {name} {axis} {v:g}: {err}")
                curves[f"{set_name}/{name}/{axis}"] = points
    # the Markov chain against survival: the paper's gains, rough ground
    run = robustness_walks(engines["model"], SurfaceGains.paper(), DisturbanceModel(ground_sigma=MARKOV_SIGMA_MM
                                                                                         / 1000),
                           markov_walks, steps, seed=11, markov_cells=50, workers=workers)
    markov = dict(_row(run), ground_sigma_mm=MARKOV_SIGMA_MM)
    tick(f"Markov chain, ground sigma {MARKOV_SIGMA_MM} mm: {run.message}")
    summary = {"scale": scale, "plants_per_cell": plants, "mfpt_walks_per_point": walks, "mfpt_steps": steps,
               "markov_walks": markov_walks, "gain_sets": {k: v.to_dict() for k, v in sets.items()},
               "variants": {k: {"torso_acceleration": a, "F0": f} for k, (a, f) in VARIANTS.items()},
               "monte_carlo": monte_carlo, "curves": curves, "markov": markov,
               "wall_time_s": time.perf_counter() - started}
    _figures(out, summary)
    atomic_write_json(out / "summary.json", summary, default=float)
    atomic_write_text(out / "README.md", _readme(summary))
    return summary


def redraw(out: str | Path = "results/robustness") -> dict:
    """Draw the figures and the README again from the folder's ``summary.json`` (no walk).

    Parameters
    ----------
    out : str or pathlib.Path
        A folder ``run_study`` wrote.

    Returns
    -------
    dict
        The summary read.

    Raises
    ------
    ConfigError
        No readable ``summary.json`` of a study there.
    """
    from workbench.core.fileio import atomic_write_text

    out = Path(out)
    try:
        summary = json.loads((out / "summary.json").read_text())
        summary["monte_carlo"], summary["curves"], summary["markov"]
    except (OSError, ValueError, KeyError) as err:
        raise ConfigError(f"{out / 'summary.json'}: not a robustness study's summary ({err})") from None
    _figures(out, summary)
    atomic_write_text(out / "README.md", _readme(summary))
    return summary


def _figures(out: Path, summary: dict) -> None:
    from workbench.plots.figure import save_figure
    from workbench.plots.robustness import failure_modes_figure, mfpt_curves_figure, monte_carlo_figure

    for name, draw in (("model_error.png", monte_carlo_figure), ("mfpt_curves.png", mfpt_curves_figure),
                       ("failure_modes.png", failure_modes_figure)):
        save_figure(draw(summary), out / name)


def _num(v) -> str:
    """A figure of the summary (strict JSON writes inf as null)."""
    return "inf" if v is None or (isinstance(v, float) and math.isinf(v)) else f"{v:.3g}"


def _fmt_mfpt(m: dict) -> str:
    return f"{_num(m['estimate'])} [{_num(m['low'])}, {_num(m['high'])}]"


def _readme(s: dict) -> str:
    lines = ["# Robustness measured at speed", "",
             "Written by `workbench robustness --study` (scale "
             f"`{s['scale']}`, {s['wall_time_s'] / 60:.1f} min); every number below is in `summary.json`. Walks on "
             "the compiled engine, one library for every plant (the plant's numbers are run-time inputs). MFPT = the "
             "expected number of steps completed before a fall, under a constant per-step hazard (falls / steps), "
             "with its 95 % likelihood-ratio interval; a walk that completes every step is censored.", "",
             f"## Model error: {s['plants_per_cell']} plants per cell, 50 steps from the reference, paper's gains",
             "", "| variant | spread | walk 50 steps | within 600 N m | median peak torque (N m) | failures |",
             "|---|---|---|---|---|---|"]
    for row in s["monte_carlo"].values():
        tau = row.get("peak_tau_Nm", {})
        fails = ", ".join(f"{k} {v}" for k, v in row["counts"].items() if k != "completed") or "none"
        med = tau.get("median")
        lines.append(f"| {row['variant']} | +-{100 * row['spread']:g} % | {row['survival']:.1%} | "
                     f"{row.get('within_600Nm', float('nan')):.1%} | "
                     f"{'-' if med is None else f'{med:.0f}'} | {fails} |")
    lines += ["", "![model error](model_error.png)", "", "![failure modes](failure_modes.png)", "",
              f"## MFPT curves: {s['mfpt_walks_per_point']} walks of {s['mfpt_steps']} steps per point, from the "
              "settled cycle", "", "![MFPT curves](mfpt_curves.png)", ""]
    for key, points in s["curves"].items():
        cells = []
        for p in points:
            cells.append(f"{p['value']:g}: " + (p["error"] if "error" in p else _fmt_mfpt(p["mfpt"])))
        lines.append(f"- `{key}`: " + "; ".join(cells))
    m = s["markov"]
    lines += ["", f"## Markov chain against survival (paper's gains, eq 25, F0 = 0, ground sigma "
                  f"{m['ground_sigma_mm']} mm, {m['walks']} walks)", "",
              f"- survival estimate: MFPT {_fmt_mfpt(m['mfpt'])} steps",
              f"- meshed chain ({m['markov']['cells']} cells of the post-impact states): MFPT from the start "
              f"{_num(m['markov']['mfpt'])} steps, lambda_2 = {m['markov']['lambda2']:.4f}, Byl and Tedrake's "
              f"1 / (1 - lambda_2) = {_num(m['markov']['byl_tedrake_mfpt'])} steps (it counts the fatal step)", ""]
    return "\n".join(lines)
