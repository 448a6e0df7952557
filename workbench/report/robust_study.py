"""``results/robust_tune/``: the robust tuning's result beside the paper's gains and the other tuned sets, every set
checked by the same independent instruments (``workbench.analysis.verify``).

:func:`robust_study` verifies the paper's gains, the orbital radius- and GSN-tuned sets ``workbench reproduce``
recorded in ``results/summary.json`` (``comparison.gain_sets``, read as ``robustness_study.gain_sets`` reads them)
and, when given, the robust set; the paper's verification is the reference of every other set's MFPT ratio (the
paper's walks are walked once). Each verification's push frontier (the largest push recovered within the limits per
onset, sign and torque limit) comes with it. The folder is written as one set (``fileio.staged_folder``):
``summary.json``; ``README.md``, rendered from the summary alone (:func:`render_readme`); ``targets.png`` (every set
against every target), ``frontier.png`` (the frontiers of all sets) and, with a robust set,
``push_check.png`` (its 700 N m push check, point foot and pinned).
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

from workbench.analysis.push_limits import DEFAULT_LIMITS
from workbench.analysis.verify import GROUND_SIGMA, PAPER_MFPT_BAND, TARGETS, Verification, verify_gains
from workbench.core.errors import ConfigError, ParameterError
from workbench.core.fileio import atomic_write_text, check_writable_dir, json_safe, staged_folder
from workbench.core.progress import notify
from workbench.core.validate import check_choice
from workbench.model.control import ControllerOptions, SurfaceGains
from workbench.report.robustness_study import gain_sets
from workbench.walk.limits import Limits

__all__ = ["robust_study", "render_readme", "redraw", "format_number", "COMMAND", "OUTPUT_FILES", "ROBUST"]

#: The command that regenerates the folder (``workbench tune`` with the robust criterion and a study folder).
COMMAND = "workbench tune --criterion robust --study results/robust_tune"
#: The files of the folder's set (``push_check.png`` only with a robust set).
OUTPUT_FILES = ("summary.json", "README.md", "targets.png", "frontier.png", "push_check.png")
#: The robust set's name in the study.
ROBUST = "robust"
_LABELS = {"paper": "paper (Table II)", "orbital_radius": "orbital, radius-tuned", "orbital_gsn": "orbital, GSN-tuned",
           ROBUST: "robust-tuned"}


def _reusable(v: Verification, gains: SurfaceGains, controller, limits, scale, sigma) -> bool:
    """Whether ``v`` verified ``gains`` as this study would (so it need not be walked again)."""
    return (isinstance(v, Verification) and v.gains == gains and v.controller == controller and v.limits == limits
            and v.scale == scale and v.sigma == sigma and v.reference == SurfaceGains.paper())


def robust_study(out: str | Path = "results/robust_tune", robust=None, tune_record: dict | None = None,
                 summary_path="results/summary.json", controller: ControllerOptions | None = None,
                 scale: str = "full", progress=None, *, verified=None, limits: Limits = DEFAULT_LIMITS,
                 sigma: float = GROUND_SIGMA, workers: int = 2) -> dict:
    """Verify every gain set and write the study into ``out``: summary.json, README.md and the figures.

    Parameters
    ----------
    out : str or pathlib.Path
        The folder (created; published as one set, ``fileio.staged_folder``).
    robust : SurfaceGains or Verification, optional
        The robust tuner's gains, or their verification already made (``workbench tune --verify``), reused when it
        was made as this study would make it (same controller, limits, scale and sigma, the paper's reference).
    tune_record : dict, optional
        The tuner's summary (``RobustResult.summary()``: its starts with their statuses, iterations, objective and
        active constraints), shown in the README as given.
    summary_path : str or pathlib.Path or None
        ``results/summary.json``, whose ``comparison.gain_sets`` gives the radius- and GSN-tuned sets (None or a
        missing file: the paper's gains only, and the robust set).
    controller : ControllerOptions, optional
        The controller's variant of every walk (default ``ControllerOptions()``).
    scale : {"full", "quick"}
        ``verify.SCALES``.
    progress : callable, optional
        A ``workbench.core.progress`` callback: one report per gain set (``done`` of ``total``) and the
        verifications' own.
    verified : sequence of Verification, optional
        Verifications already made, reused for any set they match (as ``robust``).
    limits : Limits
        The limits every walk is judged by.
    sigma : float
        The ground's roughness of the MFPT (m).
    workers : int
        Threads of the compiled walks.

    Returns
    -------
    dict
        The summary written.

    Raises
    ------
    ParameterError
        A bad argument (named).
    ConfigError
        ``summary_path`` exists but is not a ``workbench reproduce`` summary.
    OutputError
        ``out`` cannot be written.
    """
    from workbench.plots.figure import save_figure

    started = time.perf_counter()
    check_choice("scale", scale, ("full", "quick"))
    controller = ControllerOptions() if controller is None else controller
    if not isinstance(controller, ControllerOptions):
        raise ParameterError(f"`controller` must be a ControllerOptions, got a {type(controller).__name__}")
    if tune_record is not None and not isinstance(tune_record, dict):
        raise ParameterError(f"`tune_record` must be a dict (the tuner's summary), got a {type(tune_record).__name__}")
    reuse = list(verified or ())
    if isinstance(robust, Verification):
        reuse.append(robust)
        robust = robust.gains
    if robust is not None and not isinstance(robust, SurfaceGains):
        raise ParameterError(f"`robust` must be a SurfaceGains or a Verification, got a {type(robust).__name__}")
    for i, v in enumerate(reuse):
        if not isinstance(v, Verification):
            raise ParameterError(f"`verified[{i}]` must be a Verification, got a {type(v).__name__}")
    out = check_writable_dir(Path(out))
    sets = gain_sets(summary_path)
    if robust is not None:
        sets[ROBUST] = robust
    results: dict[str, Verification] = {}
    paper = None
    for k, (name, gains) in enumerate(sets.items()):
        done = next((v for v in reuse if _reusable(v, gains, controller, limits, scale, sigma)), None)
        if done is None:
            done = verify_gains(gains, controller, limits, scale, progress=progress, sigma=sigma, workers=workers,
                                reference=paper if paper is not None else SurfaceGains.paper())
        if paper is None:
            paper = done  # the paper's gains come first: every other set's reference
        results[name] = done
        notify(progress, f"{name}: {done.message}", k + 1, len(sets))
    summary = {"command": COMMAND, "scale": scale, "sigma_m": sigma,
               "controller": {"robust_gain": controller.robust_gain,
                              "torso_acceleration": controller.torso_acceleration},
               "limits": {"grf_min_N": limits.grf_min, "mu": limits.mu, "torque_max_Nm": limits.torque_max},
               "summary_path": None if summary_path is None else str(summary_path),
               "robust": ROBUST if robust is not None else None,
               "gain_sets": {name: v.summary() for name, v in results.items()},
               "tune_record": json_safe(tune_record) if tune_record is not None else None}
    figures = {"targets.png": _targets_figure(summary)}
    # plot_frontier draws its first entry per onset too: the robust set's when there is one
    order = ([ROBUST] if ROBUST in results else []) + [n for n in results if n != ROBUST]
    frontiers = {_LABELS.get(n, n): results[n].frontier for n in order if results[n].frontier is not None}
    if frontiers:
        from workbench.plots.frontier import plot_frontier

        figures["frontier.png"] = plot_frontier(frontiers)
    if robust is not None:
        r = results[ROBUST]
        checks = {k: c for k, c in (("point foot", r.push_point), ("pinned", r.push_pinned)) if c is not None}
        if checks:
            from workbench.plots.frontier import plot_push_check

            figures["push_check.png"] = plot_push_check(checks)
    summary["figures"] = list(figures)
    with staged_folder(out, owned=OUTPUT_FILES) as stage:
        for name, fig in figures.items():
            save_figure(fig, stage / name)
        summary["wall_time_s"] = round(time.perf_counter() - started, 1)
        text = json.dumps(json_safe(summary), indent=1, allow_nan=False) + "\n"
        atomic_write_text(stage / "summary.json", text)
        atomic_write_text(stage / "README.md", render_readme(json.loads(text)))
    return summary


def _targets_figure(summary: dict):
    from workbench.plots.verify import targets_figure

    return targets_figure(summary["gain_sets"], _LABELS)


def redraw(out: str | Path = "results/robust_tune") -> dict:
    """Render the README again from the folder's ``summary.json`` (no walk; the figures need the walks' objects
    and stay as they are, but ``targets.png``, drawn from the summary, is redrawn).

    Parameters
    ----------
    out : str or pathlib.Path
        A folder :func:`robust_study` wrote.

    Returns
    -------
    dict
        The summary read.

    Raises
    ------
    ConfigError
        No readable study summary there.
    """
    from workbench.plots.figure import save_figure

    out = Path(out)
    try:
        summary = json.loads((out / "summary.json").read_text())
        summary["gain_sets"], summary["command"]
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise ConfigError(f"{out / 'summary.json'}: not a robust study's summary ({err})") from None
    import shutil

    # staged like the run, the set's other files copied as they are: the manifest names the whole set again
    with staged_folder(out, owned=OUTPUT_FILES) as stage:
        for name in OUTPUT_FILES:
            if name not in ("README.md", "targets.png") and (out / name).is_file():
                shutil.copy2(out / name, stage / name)
        save_figure(_targets_figure(summary), stage / "targets.png")
        atomic_write_text(stage / "README.md", render_readme(summary))
    return summary


# --------------------------------------------------------------------------------------------- the README


def format_number(v, spec: str = ".3g") -> str:
    """A number of a study's summary as its README shows it.

    Parameters
    ----------
    v : float, int, bool, str or None
        The value; strict JSON writes an infinity as null, so None is shown as ``n/a``.
    spec : str
        The format of a float.

    Returns
    -------
    str
        ``n/a``, ``yes``/``no``, an int as it is, ``inf``, or the float formatted.

    Examples
    --------
    >>> format_number(None), format_number(True), format_number(0.123456, ".4f")
    ('n/a', 'yes', '0.1235')
    """
    if v is None:
        return "n/a"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "inf" if math.isinf(v) else format(v, spec)
    return str(v)


_num = format_number


def _cell(text) -> str:
    """A table cell's text: a pipe would end the cell."""
    return str(text).replace("|", "\\|")


def _mfpt_cell(m: dict | None) -> str:
    if m is None:
        return "n/a"
    e = m["within_limits"]
    if e["estimate"] is None:   # no passage: an infinite estimate, its lower bound
        return f">= {_num(e['low'])} (no failure)"
    return f"{_num(e['estimate'])} [{_num(e['low'])}, {_num(e['high'])}]"


def _ratio_cell(t: dict) -> str:
    if t["value"] is None:
        return "n/a" if not t.get("ratio_low") else f">= {_num(t['ratio_low'])}"
    return _num(t["value"])


def _row(name: str, v: dict) -> str:
    t = v["targets"]
    f = v["stability"].get("floquet", {})
    w = v["walk"]
    p = v["pushes"]
    wp = p.get("weakest_within_limit")
    mc = v.get("monte_carlo")
    walk = f"{w['status']} ({w['steps']} steps)" + ("" if w["within_limits"] else ", beyond a limit")
    peak = _num(max(w["peak_torque_Nm"]), ".0f") if w.get("peak_torque_Nm") else "n/a"
    rec = " / ".join(f"{_num(p['recovered'][k])}" for k in ("point_foot", "pinned"))
    of = p["walks"]["point_foot"] or p["walks"]["pinned"]
    push = ("n/a" if wp is None else
            f"{_num(wp['push_Nm'], 'g')} N m at {_num(wp['onset_s'], 'g')} s "
            f"{'fwd' if wp['sign'] > 0 else 'bwd'} ({_cell(wp['binding'])} above)")
    met = sum(x["met"] for x in t.values())
    return (f"| {_LABELS.get(name, name)} | {_num(f.get('spectral_radius'), '.4f')} | {_num(f.get('gsn'), '.3g')} | "
            f"{walk} | {peak} | {_num(w.get('required_friction'), '.3f')} | {push} | {rec} (of {_num(of)}) | "
            f"{'n/a' if mc is None else format(mc['within_limits'], '.1%')} | {_mfpt_cell(v.get('mfpt'))} | "
            f"{_ratio_cell(t['mfpt_ratio'])} | {met}/{len(t)} |")


def _targets_table(v: dict) -> list[str]:
    lines = ["| target | value | threshold | met | what binds |", "|---|---|---|---|---|"]
    for name, t in v["targets"].items():
        value = _ratio_cell(t) if name == "mfpt_ratio" else _num(t["value"], ".4g")
        lines.append(f"| `{name}`: {t['what']} | {value} | {t['sense']} {_num(t['threshold'], 'g')} | "
                     f"{'**met**' if t['met'] else 'not met'} | {_cell(t['binds'])} |")
    return lines


def _record_lines(record: dict | None) -> list[str]:
    if record is None:
        return ["No tuner record was given to this run."]
    lines = []
    for k, v in record.items():
        if k in ("starts", "gains", "problem") or isinstance(v, dict):
            continue
        if isinstance(v, list):
            lines.append(f"- {k}: {', '.join(map(str, v)) or 'none'}")
        else:
            lines.append(f"- {k}: {_num(v, '.6g')}")
    starts = record.get("starts")
    if isinstance(starts, list) and starts and all(isinstance(s, dict) for s in starts):
        first = ["status", "iterations", "objective", "push_Nm", "active", "active_constraints", "constraints"]
        keys = [k for k in first if any(k in s for s in starts)]
        keys += sorted({k for s in starts for k, v in s.items() if k not in keys and k not in
                        ("gains", "message", "success", "w0", "u0", "stages") and not isinstance(v, dict)})
        lines += ["", "| start | " + " | ".join(keys) + " |", "|---|" + "---|" * len(keys)]
        for i, s in enumerate(starts):
            cells = []
            for k in keys:
                v = s.get(k)
                cells.append(_cell((", ".join(map(str, v)) or "none") if isinstance(v, list) else _num(v, ".6g")))
            lines.append(f"| {i} | " + " | ".join(cells) + " |")
        for i, s in enumerate(starts):  # the robust tuner's stages: the plants' spread, its solves and P
            stages = s.get("stages")
            if isinstance(stages, list) and stages and all(isinstance(st, dict) for st in stages):
                lines += ["", f"Start {i}, stage by stage:", ""]
                for st in stages:
                    refused = st.get("refused") or {}
                    why = (", refused: " + ", ".join(f"{k} {v}" for k, v in refused.items())) if refused else ""
                    lines.append(f"- spread +-{100 * (st.get('spread') or 0):.1f} %: {_cell(st.get('status'))}, "
                                 f"{st.get('iterations')} iterations in {st.get('rounds')} solves, P "
                                 f"{_num(st.get('push_Nm'), '.0f')} N m"
                                 + (", converged" if st.get("converged") else "") + why)
    elif starts is not None:
        lines.append(f"- starts: {_num(starts)}")
    if isinstance(record.get("problem"), dict):
        lines += ["", "The problem: " + "; ".join(f"{k} {v}" for k, v in record["problem"].items()) + "."]
    return lines


def render_readme(summary: dict) -> str:
    """The study's README from its summary alone (every number in it is in ``summary.json``).

    Parameters
    ----------
    summary : dict
        :func:`robust_study`'s summary, as read back from ``summary.json``.

    Returns
    -------
    str
        Markdown: how it was made, the comparison table, the robust set's targets, the tuner's record and the
        figures.
    """
    sets = summary["gain_sets"]
    names = list(sets)
    first = sets[names[0]]
    lim = summary["limits"]
    sigma_mm = 1000 * summary["sigma_m"]
    mc = first.get("monte_carlo") or {}
    mf = first.get("mfpt") or {}
    pf = (first["pushes"].get("point_foot") or {})
    n_push = first["pushes"]["walks"]["point_foot"]
    lines = [
        "# Robust tuning: every gain set verified by the same instruments", "",
        f"Regenerated by `{summary['command']}` (scale `{summary['scale']}`, {summary['wall_time_s'] / 60:.1f} min); "
        "every number below is in `summary.json` (each set's `Verification.summary()` under `gain_sets`). "
        f"Every walk is on a point foot unless it says pinned, and counts as good only within the limits at every "
        f"sample: F_y >= {_num(lim['grf_min_N'], 'g')} N, |F_x| <= {_num(lim['mu'], 'g')} F_y, "
        f"|tau_i| <= {_num(lim['torque_max_Nm'], 'g')} N m. Controller: torso acceleration "
        f"`{summary['controller']['torso_acceleration']}`, robust gain `{summary['controller']['robust_gain']}`.",
        "",
        "The instruments (`workbench.analysis.verify`): the 120-step walk from the reference; the cycle's exact "
        "Floquet multipliers and GSN; the paper's push "
        f"({_num(pf.get('torque_Nm', 700), 'g')} N m for {_num(1000 * pf.get('duration_s', 0.02), 'g')} ms) from the "
        f"settled cycle at {n_push} onset x direction pairs, point foot and pinned "
        "(`analysis.push_limits.push_check`), and the largest push recovered within the limits at the weakest onset "
        "(`push_frontier`, to the grid's step); "
        f"{_num(mc.get('walks'))} plants +-{_num(100 * mc.get('spread', 0.3), 'g')} % walking "
        f"{_num(mc.get('steps'))} steps from the reference; "
        f"and the MFPT on random ground (sigma {_num(sigma_mm, 'g')} mm, {_num(mf.get('walks'))} walks of "
        f"{_num(mf.get('steps'))} steps from the settled cycle), where a walk's first passage is its fall or the "
        "first step in which it breaks a limit, whichever comes first; walks that complete every step within the "
        "limits are censored at the last step, and the MFPT is steps completed / passages (constant hazard, 95 % "
        "likelihood-ratio interval; with no passage only a lower bound). The MFPT ratio divides by the paper's "
        "gains' MFPT of the same walks.", "",
        "## The gain sets", "",
        "| gain set | spectral radius | GSN (per N m) | 120-step walk | peak abs tau (N m) | friction needed | "
        f"push at the weakest onset within {_num(lim['torque_max_Nm'], 'g')} N m (point foot) | "
        f"{_num(pf.get('torque_Nm', 700), 'g')} N m pushes recovered (point foot / pinned) | "
        f"model error +-{_num(100 * mc.get('spread', 0.3), 'g')} % within the limits | "
        f"MFPT at sigma {_num(sigma_mm, 'g')} mm (steps) | MFPT / the paper's | targets met |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    lines += [_row(n, v) for n, v in sets.items()]
    ref = (first.get("mfpt") or {}).get("within_limits", {}).get("estimate")
    band = PAPER_MFPT_BAND
    if ref is not None:
        inside = band[0] <= ref <= band[1]
        lines += ["", f"The paper's gains' MFPT at sigma {_num(sigma_mm, 'g')} mm is {_num(ref)} steps: "
                      + ("inside" if inside else "**outside**") + f" the issue's {band[0]:g}-{band[1]:g} steps, "
                  "so " + ("this sigma is the one the MFPT target is defined at." if inside else
                           "the MFPT target is not measured where the issue defines it.")]
    lines += ["", "![every gain set against every target](targets.png)", "",
              "![the largest push recovered within the limits per onset and torque limit](frontier.png)", ""]
    robust = summary.get("robust")
    lines += ["## The robust set's targets", ""]
    if robust and robust in sets:
        v = sets[robust]
        met = sum(t["met"] for t in v["targets"].values())
        lines += [f"{met} of {len(v['targets'])} targets met at scale `{v['scale']}`.", ""] + _targets_table(v)
        lines += ["", "![the robust set's 700 N m push check, point foot and pinned](push_check.png)", ""]
    else:
        lines += ["No robust set was given to this run; the targets, as they stand for the paper's gains:", ""]
        lines += _targets_table(first) + [""]
    lines += ["## The tuner's record", ""] + _record_lines(summary.get("tune_record")) + [""]
    unknown = [k for k in TARGETS if k not in first["targets"]]
    if unknown:
        lines.append(f"(targets not in this summary: {', '.join(unknown)})")
    return "\n".join(lines)
