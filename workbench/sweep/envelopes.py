"""``workbench sweep --envelopes``: the robustness envelopes of ``sweeps/envelopes/`` run as sweeps, then their
figures and numbers into ``results/envelopes/``.

- ``push_orbital.toml``: the same for the orbital-tuned gains (``workbench tune``'s result, written into the spec).
- ``push.toml``: the push envelope, magnitude x onset within the step, both signs, pinned and point foot, with the
  model's (eq 25) and the measured torso acceleration in eq 26; the largest recovered push per onset as a curve
  (:func:`push_curves`).
- ``model_error_10.toml``, ``model_error_20.toml``: seeded plants off Table I by up to +-10 % and +-20 %; the fraction
  that walks 50 steps and the shift of the limit cycle's torso angle against the nominal plant's.
- ``gain_atlas.toml``: lam0 x alpha0 with the rest at the paper's: walk outcome, spectral radius and frozen-time
  margin per point, drawn with ``plots.atlas.plot_slice`` (its det M and same-sign overlays from
  ``atlas.margin_slice`` on the same grid).

Each sweep's folder (``results/envelopes/<name>/``: ``results.parquet``, ``sweep.json``, ``spec.toml``) is an
ordinary sweep folder, so an interrupted envelope run started again resumes. The figures, ``summary.json`` (the
curves, fractions, times) and ``README.md`` are written atomically from the tables. ``scale="quick"`` or ``"tiny"``
runs coarser grids and fewer, shorter walks (into another folder: a changed spec is refused in an old one).
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from workbench.core.errors import ConfigError

__all__ = ["ENVELOPES", "SCALES", "specs_dir", "envelope_spec", "push_curves", "model_error_summary",
           "run_envelopes"]

#: The envelope sweeps, by name: their spec files in ``specs_dir()``.
ENVELOPES = {"push": "push.toml", "push_orbital": "push_orbital.toml", "gain_atlas": "gain_atlas.toml",
             "model_error_10": "model_error_10.toml", "model_error_20": "model_error_20.toml"}
#: Sizes: every k-th value of each grid axis (ends kept), random samples at most, steps at most.
SCALES = {"full": (1, None, None), "quick": (3, 24, None), "tiny": (12, 2, 4)}


def specs_dir() -> Path:
    """The folder of the envelope specs: ``sweeps/envelopes`` of the source tree.

    Returns
    -------
    pathlib.Path
        The folder.
    """
    return Path(__file__).resolve().parents[2] / "sweeps" / "envelopes"


def _thin(values: list, k: int) -> list:
    if k <= 1 or len(values) <= 2:
        return values
    out = values[::k]
    return out if out[-1] == values[-1] else [*out, values[-1]]


def envelope_spec(name: str, scale: str = "full", folder: str | Path | None = None):
    """One envelope's spec, at a scale.

    Parameters
    ----------
    name : str
        A key of ``ENVELOPES``.
    scale : {"full", "quick", "tiny"}
        ``SCALES``: full as in the file; quick and tiny thin the grids, cap the samples and the steps.
    folder : str or os.PathLike, optional
        Where the spec files are (default ``specs_dir()``).

    Returns
    -------
    SweepSpec
        The checked spec.
    """
    from workbench.sweep.spec import load_spec, parse_spec

    if scale not in SCALES:
        raise ConfigError(f"`scale`={scale!r} must be one of {list(SCALES)}")
    path = Path(folder or specs_dir()) / ENVELOPES[name]
    if scale == "full":
        return load_spec(path)
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        import tomli as tomllib
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as err:
        raise ConfigError(f"cannot read sweep spec `{path}`: {err}") from None
    k, samples, steps = SCALES[scale]
    sweep = dict(data.get("sweep", {}))
    if steps:
        data["steps"] = min(data.get("steps", 120), steps)
        sweep["floquet_steps"] = min(sweep.get("floquet_steps", 120), steps)
        sweep["last"] = min(sweep.get("last", 10), data["steps"])
    if sweep.get("kind", "grid") == "random":
        sweep["samples"] = min(sweep.get("samples", 1), samples)
    else:
        axes = {}
        for key, values in sweep.get("axes", {}).items():
            if isinstance(values, dict) and set(values) == {"start", "stop", "num"}:
                values = np.linspace(values["start"], values["stop"], values["num"]).tolist()
            axes[key] = _thin(values, k) if isinstance(values, list) else values
        sweep["axes"] = axes
    return parse_spec({**data, "sweep": sweep}, source=f"{path} ({scale})")


def push_curves(rows: list[dict]) -> list[dict]:
    """The largest recovered push per onset, sign, foot and torso acceleration, from the push sweep's rows.

    "Largest recovered" is the largest magnitude on the grid up to which every magnitude recovered (so an isolated
    recovery above a failure does not count); ``largest_any`` is the largest that recovered at all. A row whose push
    never acted (``push_applied`` False: the zero magnitude, an onset after the step's touchdown) is neither a
    recovery nor a failure: it is passed over.

    Parameters
    ----------
    rows : list of dict
        The push sweep's rows.

    Returns
    -------
    list of dict
        ``torso_acceleration``, ``pinned``, ``sign``, ``onset``, ``largest_recovered``, ``largest_any``,
        ``first_failure`` (the smallest magnitude that did not recover, or None) and ``grid_max``.
    """
    groups: dict = {}
    for r in rows:
        key = (r["controller.torso_acceleration"], r["options.pinned"], r["push.sign"], r["push.start"])
        groups.setdefault(key, []).append((r["push.torque"], bool(r["recovered"]), r.get("push_applied", True)
                                           is not False))
    out = []
    for (accel, pinned, sign, onset), items in sorted(groups.items()):
        items.sort()
        largest, first_failure = 0.0, None
        for m, ok, applied in items:
            if not applied:
                continue
            if not ok:
                first_failure = m
                break
            largest = m
        out.append({"torso_acceleration": accel, "pinned": bool(pinned), "sign": int(sign), "onset": float(onset),
                    "largest_recovered": float(largest), "first_failure": first_failure,
                    "largest_any": float(max([m for m, ok, applied in items if ok and applied], default=0.0)),
                    "grid_max": float(items[-1][0])})
    return out


def model_error_summary(rows: list[dict], nominal_deg: float) -> dict:
    """The fraction of plants that walked and the torso-angle shift of those that did.

    Parameters
    ----------
    rows : list of dict
        A model-error sweep's rows.
    nominal_deg : float
        The nominal plant's last-step mean torso angle (deg).

    Returns
    -------
    dict
        ``plants``, ``walked`` (count), ``walked_fraction``, ``counts`` (status -> count) and the shift's ``mean``,
        ``std``, ``min``, ``max`` (deg; None when no plant walked).
    """
    statuses = [r["status"] for r in rows]
    shift = np.array([r["last_step_torso_deg"] - nominal_deg for r in rows
                      if r["status"] == "completed" and r["last_step_torso_deg"] is not None])
    out = {"plants": len(rows), "walked": int(statuses.count("completed")),
           "walked_fraction": statuses.count("completed") / len(rows) if rows else math.nan,
           "counts": {s: statuses.count(s) for s in sorted(set(statuses))}}
    for name, fn in (("mean", np.mean), ("std", np.std), ("min", np.min), ("max", np.max)):
        out[f"torso_shift_deg_{name}"] = float(fn(shift)) if shift.size else None
    return out


def _run_seconds(folder: Path) -> float:
    import json

    info = json.loads((folder / "sweep.json").read_text())
    return float(sum(run.get("seconds", 0.0) for run in info.get("runs", [])))


def run_envelopes(out: str | Path = "results/envelopes", workers: int | None = None, scheduler: str | None = None,
                  progress=None, scale: str = "full", names=None) -> dict:
    """Run the envelope sweeps (resuming finished points) and write their figures, ``summary.json`` and
    ``README.md``.

    Parameters
    ----------
    out : str or os.PathLike
        The folder (default ``results/envelopes``).
    workers : int, optional
        Local worker processes (default one per core).
    scheduler : str, optional
        A Dask scheduler's address instead.
    progress : callable, optional
        A ``workbench.core.progress`` callback.
    scale : {"full", "quick", "tiny"}
        ``SCALES``.
    names : sequence of str, optional
        Which of ``ENVELOPES`` (default all).

    Returns
    -------
    dict
        The summary (also ``out/summary.json``).
    """
    from workbench.core.fileio import atomic_write_json, atomic_write_text, check_writable_dir
    from workbench.core.progress import notify
    from workbench.sweep.run import read_results, run_sweep

    out = check_writable_dir(out)
    names = list(names or ENVELOPES)
    unknown = sorted(set(names) - set(ENVELOPES))
    if unknown:
        raise ConfigError(f"unknown envelope(s) {unknown}; known: {list(ENVELOPES)}")
    specs = {name: envelope_spec(name, scale) for name in names}  # every spec checked before any work
    summary: dict = {"scale": scale, "sweeps": {}}
    tables = {}
    for name, spec in specs.items():
        notify(progress, f"envelope {name}: {len(spec)} points")
        report = run_sweep(spec, out / name, workers=workers, scheduler=scheduler, progress=progress)
        tables[name] = read_results(out / name)[0].to_pylist()
        summary["sweeps"][name] = {"points": report.points, "seconds": round(_run_seconds(out / name), 1),
                                   "route": report.route, "workers": report.workers, "counts": report.counts,
                                   "walks_per_s": round(report.points / max(_run_seconds(out / name), 1e-9), 2)}
    _figures(out, specs, tables, summary, progress)
    summary["finished"] = _timestamp()
    bench = out / "bench_sweep.json"
    if bench.is_file():  # workbench sweep --bench wrote it: quoted in the README
        import json

        summary["bench"] = {k: v for k, v in json.loads(bench.read_text()).items() if k != "machine"}
    atomic_write_json(out / "summary.json", summary, default=float)
    atomic_write_text(out / "README.md", _readme(summary))
    notify(progress, f"wrote {out}/summary.json, README.md and the figures")
    return summary


def _figures(out: Path, specs: dict, tables: dict, summary: dict, progress) -> None:
    from workbench.core.progress import notify
    from workbench.plots.envelopes import plot_model_error, plot_push_curves, plot_push_envelope
    from workbench.plots.figure import save_figure

    for name, gains in (("push", "paper's gains"), ("push_orbital", "orbital-tuned gains")):
        if name in tables:
            curves = push_curves(tables[name])
            summary[name] = _push_summary(curves)
            summary[name]["curves"] = curves
            save_figure(plot_push_envelope(tables[name], curves, gains=gains), out / f"{name}_envelope.png")
            save_figure(plot_push_curves(curves, gains=gains), out / f"{name}_curves.png")
            notify(progress, f"drew {name}_envelope.png, {name}_curves.png")
    mc = [n for n in ("model_error_10", "model_error_20") if n in tables]
    if mc:
        nominal, steps = _nominal_torso_deg(specs[mc[0]])
        summary["model_error"] = {"nominal_torso_deg": nominal, "steps": steps}
        labels = {}
        for name in mc:
            label = f"\u00b1{name.rsplit('_', 1)[1]} %"
            labels[label] = tables[name]
            summary["model_error"][name] = model_error_summary(tables[name], nominal)
        save_figure(plot_model_error(labels, nominal, steps), out / "model_error.png")
        notify(progress, "drew model_error.png")
    if "gain_atlas" in tables:
        summary["gain_atlas"] = _atlas(out, specs["gain_atlas"], tables["gain_atlas"])
        notify(progress, "drew gain_atlas.png")


def _push_summary(curves: list[dict]) -> dict:
    """Per variant, foot and sign: the largest recovered push over the onsets, and at the paper's onset 0.10 s."""
    out = {}
    for c in curves:
        key = f"{c['torso_acceleration']}/{'pinned' if c['pinned'] else 'point_foot'}/" \
              f"{'forward' if c['sign'] > 0 else 'backward'}"
        e = out.setdefault(key, {"largest_over_onsets": 0.0, "at_onset_0.10": None, "weakest_onset": None,
                                 "weakest": math.inf})
        e["largest_over_onsets"] = max(e["largest_over_onsets"], c["largest_recovered"])
        if abs(c["onset"] - 0.10) < 1e-9:
            e["at_onset_0.10"] = c["largest_recovered"]
        if c["largest_recovered"] < e["weakest"]:
            e["weakest"], e["weakest_onset"] = c["largest_recovered"], c["onset"]
    return {"largest_recovered_N_m": out}


def _nominal_torso_deg(spec) -> tuple[float, int]:
    """The nominal plant's (the spec's [model]) last-step mean torso angle over the spec's steps, same options."""
    from workbench.analysis.robustness import limit_cycle_torso_deg
    from workbench.walk.walker import Walker

    cfg = spec.point_config({})
    walker = Walker(cfg.get("model"), cfg.get("gait"), options=cfg.get("options"))
    return limit_cycle_torso_deg(walker, cfg.get("gains"), steps=spec.steps), spec.steps


def _atlas(out: Path, spec, rows: list[dict]) -> dict:
    from workbench.model.control import SurfaceGains
    from workbench.plots.envelopes import plot_gain_atlas
    from workbench.plots.figure import save_figure
    from workbench.stability.atlas import GainSlice, WalkOutcomes, margin_slice

    axes = dict(spec.axes)
    x, y = np.array(axes["gains.lam0"], dtype=float), np.array(axes["gains.alpha0"], dtype=float)
    base = spec.point_config({}).get("gains") or SurfaceGains.paper()
    sl = GainSlice("lam0", x, "alpha0", y, base)
    maps = margin_slice(sl)
    rows = sorted(rows, key=lambda r: r["point"])  # the sweep's order: alpha0 slowest, as GainSlice's rows
    status = np.array([r["status"] for r in rows], dtype=object)
    outcomes = WalkOutcomes(status, np.array([r["detail"] for r in rows], dtype=object),
                            np.array([r["steps_completed"] for r in rows]), spec.steps,
                            float(sum(r["wall_time_s"] for r in rows)), "compiled")
    radii = np.array([np.nan if r["spectral_radius"] is None else r["spectral_radius"] for r in rows])
    frozen = np.array([np.nan if r["frozen_margin"] is None else r["frozen_margin"] for r in rows])
    paper = SurfaceGains.paper()
    marks = [("the paper's gains (\u03bb0 = 143, \u03b10 = 14)", paper,
              {"marker": "*", "color": "gold", "mec": "k", "ms": 16})]
    fig = plot_gain_atlas(maps, outcomes, radii, marks, spec.steps, spec.floquet_steps,
                          float(sum(r["wall_time_s"] for r in rows)))
    save_figure(fig, out / "gain_atlas.png")
    walks = status == "completed"
    agree = np.nanmax(np.abs(frozen - maps.margin.ravel())) if np.isfinite(frozen).any() else None
    return {"points": int(status.size), "walks": int(walks.sum()), "cycles": int(np.isfinite(radii).sum()),
            "stable_cycles": int(np.sum(radii < 1.0)), "frozen_hurwitz": int(np.sum(maps.margin > 0)),
            "walks_and_frozen_hurwitz": int(np.sum(walks & (maps.margin.ravel() > 0))),
            "sweep_margin_vs_margin_slice_max_abs_diff": agree,
            "counts": {s: int(np.sum(status == s)) for s in sorted(set(status))}}


def _readme(s: dict) -> str:
    """results/envelopes/README.md: what each file is and the numbers of this run (all read from the summary)."""
    lines = ["# Robustness envelopes", "",
             "Regenerated by `workbench sweep --envelopes` (specs in `sweeps/envelopes/`; an interrupted run started "
             "again resumes). Each sweep's table is `<name>/results.parquet` (one row per walk; the spec and "
             "versions in its metadata and in `<name>/sweep.json`); `summary.json` holds every number below.", "",
             f"Scale: {s['scale']}.", "", "| sweep | points | seconds | walks/s | route, workers |",
             "|---|---|---|---|---|"]
    for name, v in s["sweeps"].items():
        lines.append(f"| {name} | {v['points']:,} | {v['seconds']:.0f} | {v['walks_per_s']:.1f} | "
                     f"{v['route']}, {v['workers']} |")
    for name, title in (("push", "(a) Push envelope"),
                        ("push_orbital", "(a') Push envelope of the orbital-tuned gains")):
        if name not in s:
            continue
        lines += ["", f"## {title}", "", f"![push envelope]({name}_envelope.png)", "",
                  f"![largest recovered push per onset]({name}_curves.png)", "",
                  "Largest recovered push (N m, on the grid; every smaller magnitude recovered too):", "",
                  "| torso acceleration / foot / direction | at onset 0.10 s | largest over onsets | weakest onset |",
                  "|---|---|---|---|"]
        for key, v in s[name]["largest_recovered_N_m"].items():
            at = "-" if v["at_onset_0.10"] is None else f"{v['at_onset_0.10']:g}"
            lines.append(f"| {key} | {at} | {v['largest_over_onsets']:g} | {v['weakest']:g} at "
                         f"{v['weakest_onset']:g} s |")
    if "model_error" in s:
        m = s["model_error"]
        lines += ["", "## (b) Model-error Monte Carlo", "", "![model error](model_error.png)", "",
                  f"Nominal plant's limit-cycle torso angle: {m['nominal_torso_deg']:.3f} deg ({m['steps']} steps).",
                  "", "| spread | plants | walked all steps | torso shift mean / std (deg) | statuses |",
                  "|---|---|---|---|---|"]
        for name in ("model_error_10", "model_error_20"):
            if name in m:
                v = m[name]
                sh = "-" if v["torso_shift_deg_mean"] is None else \
                    f"{v['torso_shift_deg_mean']:+.3f} / {v['torso_shift_deg_std']:.3f}"
                lines.append(f"| \u00b1{name.rsplit('_', 1)[1]} % | {v['plants']} | {v['walked']} "
                             f"({v['walked_fraction']:.0%}) | {sh} | {v['counts']} |")
    if "bench" in s:
        b = s["bench"]
        lines += ["", "## Throughput (`workbench sweep --bench`, bench_sweep.json)", "",
                  f"{b['points']:,} ten-step push walks (F0 = 1500 N m, 0-700 N m, pinned and point foot): called "
                  f"directly {b['direct']['walks_per_s']:.0f} walks/s; the sweep on 1 worker "
                  f"{b['workers_1']['walks_per_s']:.0f} walks/s, on 2 workers {b['workers_2']['walks_per_s']:.0f} "
                  f"walks/s ({b['workers_2']['walks_per_s_per_core']:.0f} per core): 1 -> 2 scaling "
                  f"{b['scaling_1_to_2']:.2f} (after start-up {b['steady_scaling_1_to_2']:.2f}), while the same walks "
                  f"on two bare processes scaled {b['machine_scaling_1_to_2']:.2f} (load average "
                  f"{', '.join(f'{v:.1f}' for v in b['load_average'] or [])}: a shared machine). The sweep's "
                  f"overhead against the walks called one by one: {b['overhead_ms_per_walk']:.1f} ms per walk "
                  f"(rows, headline figures, the table; below 0 where its batched route is the faster)."]
        e = b.get("push_envelope")
        if e:
            lines += ["", f"The push envelope ({e['points']:,} walks of {e['steps']} steps, scale {e['scale']}) on "
                          f"{e['workers']} workers: the walk route (one WalkResult per point) "
                          f"{e['walk_route']['walks_per_s']:.0f} walks/s, the batched route (FastWalk.walk_many) "
                          f"{e['batched_route']['walks_per_s']:.0f} walks/s: x{e['speedup']:.2f} "
                          f"(x{e['cpu_speedup']:.2f} in CPU time per walk); the two tables' rows "
                          f"{'agree' if e['rows_equal'] else 'differ'}."]
    if "gain_atlas" in s:
        a = s["gain_atlas"]
        lines += ["", "## (c) Gain atlas: lam0 x alpha0", "", "![gain atlas](gain_atlas.png)", "",
                  f"{a['points']:,} points: {a['walks']:,} walk all steps, {a['cycles']:,} have a walking cycle "
                  f"({a['stable_cycles']:,} with spectral radius < 1), {a['frozen_hurwitz']:,} are frozen-time "
                  f"Hurwitz ({a['walks_and_frozen_hurwitz']:,} of them walk). Statuses: {a['counts']}."]
    return "\n".join(lines) + "\n"


def _timestamp() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
