"""``workbench mujoco --study``: ``results/mujoco/``, the controller on MuJoCo against the rigid model.

:func:`mujoco_study` measures and writes, as one set (``fileio.staged_folder``):

- **the comparison table**: the paper's gains, the radius- and GSN-tuned sets of ``results/summary.json`` and the
  robust-tuned set of ``results/robust_tune/gains.json`` (where present), each walked on MuJoCo at the default
  contact and a rate that suffices, side by side with the rigid compiled engine (``Walker().walk``);
- **the stiffness convergence**: the paper's gains on MuJoCo over the contact's time constant, against the rigid
  values (``stiffness.png``);
- **the rate study**: the paper's gains at F0 = 0 and F0 = 1500 over a grid of control rates on MuJoCo (and the
  rigid sampled CVODES engine at a few rates, short walks): the lowest rate at which the sliding variables stay
  inside the boundary layer after reaching, at which the walk completes its steps and at which the paper's 700 N m
  push is recovered, with the peak torques and the chattering at 1 kHz (``rates.png``);
- **the push on MuJoCo**: the paper's push as a point foot, with torque limits of 600 N m and without.

``summary.json`` holds every number; ``README.md`` is rendered from it alone (:func:`render_readme`). The walks are
independent: they run on ``workers`` processes (spawned; every worker is ended on every exit path).
The module stays whole (over 600 lines) because the tasks, their measures and the README that names the measures'
definitions are one vocabulary: split, the definitions in the README would drift from the code that measures them.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from workbench.analysis.push import per_step_torso_mean, recovery_of
from workbench.core.errors import ConfigError, ParameterError
from workbench.core.fileio import atomic_write_text, check_writable_dir, json_safe, staged_folder
from workbench.core.progress import notify
from workbench.core.validate import check_choice, check_int
from workbench.model.control import SurfaceGains
from workbench.report.robust_study import format_number
from workbench.report.robustness_study import gain_sets
from workbench.walk.options import PushParams

__all__ = ["StudyConfig", "SCALES", "COMMAND", "OUTPUT_FILES", "mujoco_study", "walk_measures", "lowest_rate",
           "render_readme", "HAND_MEASURED"]

#: The command that regenerates the folder.
COMMAND = "workbench mujoco --study results/mujoco"
#: The files of the folder's set.
OUTPUT_FILES = ("summary.json", "README.md", "stiffness.png", "rates.png")
#: The torque limit of the push section (N m).
TORQUE_LIMIT = 600.0
#: A pushed walk has recovered when, from some step after the push on, every step's mean torso angle is within this
#: (deg) of the unpushed walk's at the same rate (``analysis.push.recovery``; wider than the rigid engines' 0.05 deg
#: because a sampled, compliant walk is not exactly periodic).
RECOVERY_TOL_DEG = 0.5
#: The mid-stance window (s into the step) of the chattering amplitude, as docs/mujoco.md measured it by hand.
CHATTER_WINDOW = (0.10, 0.35)
#: "After reaching" starts at a surface's first sample inside its layer at least this far into the step (s): on
#: MuJoCo the impact is not instantaneous but spread over the contact's compliance, a few time constants after the
#: touchdown is declared, and drives a surface that entered its layer right after the touchdown out again.
LAYER_SETTLE = 0.03
#: The rigid sampled engine's tolerances (docs/sampled.md's).
RIGID_SAMPLED_TOL = 1e-8
#: What docs/sampled.md measured by hand on the rigid sampled CVODES engine (not by this command); quoted in the README.
HAND_MEASURED = {
    "source": "docs/sampled.md (measured by hand, not by this command)",
    "F0_0": "120 steps walked from 1.9 kHz (1.8 kHz lifts off in step 3 of 3); inside the boundary layer after "
            "reaching from 2.1 kHz; at 1 kHz the walk lifts off in step 10",
    "F0_1500": "inside the boundary layer after reaching from 19 kHz (17 kHz not); as a point foot every rate up to "
               "22 kHz lifts off in step 2, 25 kHz in step 4, 30 kHz walks 20 of 20 steps (a 120-step walk, about "
               "45 minutes on that engine, was not run)",
}
_LABELS = {"paper": "paper (Table II)", "orbital_radius": "orbital, radius-tuned", "orbital_gsn": "orbital, GSN-tuned",
           "robust": "robust-tuned"}


@dataclass(frozen=True)
class StudyConfig:
    """The study's sizes and grids.

    Parameters
    ----------
    compare_steps : int
        Steps of every walk of the comparison table and the stiffness sweep.
    compare_rate : float
        Their control rate (Hz).
    last : int
        Step time, step length and mean torso angle are means over the last ``last`` complete steps.
    timeconsts : tuple of float
        The stiffness sweep's contact time constants (s).
    rates : tuple of float
        The rate study's grid (Hz).
    rate_steps : int
        Steps of the rate study's unpushed walks (criterion (b): all walked).
    push_steps : int
        Steps of every push walk (the paper's push is in step 4).
    rigid_sampled_rates : tuple of float
        Rates of the rigid sampled CVODES engine (F0 = 0 only; empty: left out).
    rigid_sampled_steps : int
        Steps of its walks.
    chatter_rate : float
        The rate of the chattering and peak-torque figures (Hz).
    record_rate_max : float
        The rate study records every sample up to this rate, every ``round(rate / record_rate_max)``-th above (Hz).
    """

    compare_steps: int = 20
    compare_rate: float = 5000.0
    last: int = 10
    timeconsts: tuple = (0.02, 0.01, 0.005, 0.002, 0.001, 0.0005)
    rates: tuple = (250.0, 500.0, 1000.0, 2000.0, 5000.0, 10000.0, 20000.0, 50000.0)
    rate_steps: int = 20
    push_steps: int = 8
    rigid_sampled_rates: tuple = (1000.0, 2000.0, 5000.0)
    rigid_sampled_steps: int = 3
    chatter_rate: float = 1000.0
    record_rate_max: float = 5000.0


#: The study's scales: ``full`` (results/mujoco) and ``tiny`` (the tests).
SCALES = {"full": StudyConfig(),
          "tiny": StudyConfig(compare_steps=1, compare_rate=2000.0, last=1, timeconsts=(0.005, 0.001),
                              rates=(1000.0, 2000.0), rate_steps=2, push_steps=5, rigid_sampled_rates=(500.0,),
                              rigid_sampled_steps=1)}


# --------------------------------------------------------------------------------------------- the walks


@dataclass(frozen=True)
class _Task:
    """One walk: ``engine`` is "mujoco", "rigid" (compiled, continuous law) or "sampled" (CVODES, held law)."""

    engine: str
    gains: tuple  # SurfaceGains.to_dict() items, hashable
    steps: int
    rate: float | None = None
    timeconst: float = 0.005
    torque_max: float | None = None
    push: bool = False
    record_rate: float = 1000.0

    def gains_object(self) -> SurfaceGains:
        return SurfaceGains.from_dict({k: list(v) if isinstance(v, tuple) else v for k, v in self.gains})

    def cost(self) -> float:
        """A rough cost (seconds of one core) to start the dearest walks first."""
        if self.engine == "rigid":
            return 0.01 * self.steps
        per_sample = 2e-3 if self.engine == "sampled" else 6e-5 + 3e-6 * math.ceil(1e4 / self.rate)
        return self.steps * 0.45 * self.rate * per_sample


def _frozen_gains(gains: SurfaceGains) -> tuple:
    return tuple((k, tuple(v) if isinstance(v, list) else v) for k, v in gains.to_dict().items())


_WALKERS: dict = {}


def _walker(engine: str):
    if engine not in _WALKERS:
        if engine == "mujoco":
            from workbench.walk.mujoco.loop import MujocoWalk

            _WALKERS[engine] = MujocoWalk()
        else:
            from workbench.walk.walker import Walker

            _WALKERS[engine] = Walker()
    return _WALKERS[engine]


def _run_task(task: _Task, last: int) -> dict:
    """Walk one task and measure it (in a worker process or inline)."""
    from workbench.walk.options import SimOptions

    gains = task.gains_object()
    push = PushParams.paper() if task.push else None
    started = time.perf_counter()
    if task.engine == "mujoco":
        from workbench.walk.mujoco.loop import LoopOptions
        from workbench.walk.mujoco.mjcf import ContactParams

        options = LoopOptions(rate=task.rate, torque_max=task.torque_max, record_rate=task.record_rate,
                              contact=ContactParams(timeconst=task.timeconst))
        result = _walker("mujoco").walk(task.steps, gains, push, options=options)
    elif task.engine == "rigid":
        result = _walker("rigid").walk(task.steps, gains, push)
    else:
        options = SimOptions(method="cvodes", control_period=1.0 / task.rate, rtol=RIGID_SAMPLED_TOL,
                             atol=RIGID_SAMPLED_TOL)
        result = _walker("rigid").walk(task.steps, gains, push, options=options)
    out = walk_measures(result, gains, last)
    out["wall_s"] = round(time.perf_counter() - started, 2)
    return out


def walk_measures(result, gains: SurfaceGains, last: int) -> dict:
    """The study's figures of one walk.

    Parameters
    ----------
    result : WalkResult
        A walk of any engine.
    gains : SurfaceGains
        Its gains (their ``phi``, the boundary layers).
    last : int
        Means over the last ``last`` complete steps.

    Returns
    -------
    dict
        ``status``, ``message``, ``steps``, ``end`` (walk time, step and time into it of the last sample), the means
        ``step_time_s``, ``step_length_m``, ``mean_torso_deg``, the per-step torso means ``torso_per_step_deg``,
        ``peak_torque_Nm``, ``min_grf_vertical_N``, ``peak_grf_vertical_N`` (from the first touchdown on: the
        start from the reference, both feet on the ground, is not the gait); ``layer_max`` (the largest
        abs(s_i) / phi_i after reaching: per step and surface, from the first sample at least ``LAYER_SETTLE`` into
        the step at which abs(s_i) <= phi_i on; a step in which a surface never enters counts with its largest
        ratio over the step), ``layer_inside``
        (the fraction of those samples inside every layer) and ``chatter_rms_Nm`` (per joint, the RMS of the
        torque's change between consecutive samples of one step, both in ``CHATTER_WINDOW``).
    """
    s = result.summary(last)
    n = result.steps_completed
    k = min(n, last)
    out = {"status": result.status, "message": result.message, "steps": n,
           "end": {"t_s": float(result.t[-1]), "step": int(result.step[-1]),
                   "t_step_s": float(result.t_step[-1])} if result.t.size else None,
           "step_time_s": float(np.mean(result.steps.step_time[-k:])) if k else None,
           "step_length_m": float(np.mean(result.steps.step_length[-k:])) if k else None,
           "mean_torso_deg": s.get("mean_torso_angle_deg") if n else None,
           "torso_per_step_deg": [float(v) for v in per_step_torso_mean(result)] if n else [],
           "push_applied": s.get("push_applied")}
    out.update(_peaks(result))
    out.update(_layer(result, np.asarray(gains.phi, dtype=float)))
    out["chatter_rms_Nm"] = _chatter(result)
    return out


def _peaks(result) -> dict:
    """Peak torques and the vertical force's extremes from the first touchdown on (the start, both feet on the
    ground, is not the gait); over every sample of a walk that never touched down."""
    if result.t.size == 0:
        return {"peak_torque_Nm": None, "min_grf_vertical_N": None, "peak_grf_vertical_N": None}
    sel = result.step >= 2
    if not sel.any():
        sel = np.ones(result.t.size, dtype=bool)
    fy = result.grf[sel, 1]
    return {"peak_torque_Nm": [float(v) for v in np.max(np.abs(result.tau[sel]), axis=0)],
            "min_grf_vertical_N": float(fy.min()), "peak_grf_vertical_N": float(fy.max())}


def _layer(result, phi: np.ndarray) -> dict:
    if result.t.size == 0:
        return {"layer_max": None, "layer_inside": None}
    ratio = np.abs(result.s) / phi
    worst, inside, counted = 0.0, 0, 0
    for k in np.unique(result.step):
        r = ratio[result.step == k]
        settled = result.t_step[result.step == k] >= LAYER_SETTLE
        after = np.zeros(r.shape, dtype=bool)
        for i in range(r.shape[1]):
            hit = np.flatnonzero((r[:, i] <= 1.0) & settled)
            if hit.size:
                after[hit[0]:, i] = True
                worst = max(worst, float(r[hit[0]:, i].max()))
            else:
                worst = max(worst, float(r[:, i].max()))
        rows = after.all(axis=1)
        counted += int(rows.sum())
        inside += int((r[rows] <= 1.0).all(axis=1).sum())
    return {"layer_max": worst, "layer_inside": inside / counted if counted else 0.0}


def _chatter(result) -> list | None:
    lo, hi = CHATTER_WINDOW
    win = (result.t_step >= lo) & (result.t_step <= hi)
    pair = win[1:] & win[:-1] & (result.step[1:] == result.step[:-1])
    if not pair.any():
        return None
    d = np.diff(result.tau, axis=0)[pair]
    return [float(v) for v in np.sqrt(np.mean(d ** 2, axis=0))]


def _pool_map(tasks: list[_Task], last: int, workers: int, progress) -> dict:
    """Every task walked once (dearest first), on ``workers`` spawned processes; every worker ends on every path."""
    order = sorted(set(tasks), key=lambda t: -t.cost())
    done: dict = {}

    def report(task, value):
        done[task] = value
        what = f"{task.engine} {_gains_name(task)} {task.steps} steps" + (f" at {task.rate:g} Hz" if task.rate else "")
        notify(progress, f"{what}: {value['status']} ({value['steps']} steps, {value['wall_s']:.1f} s)",
               len(done), len(order))

    notify(progress, f"{len(order)} walks on {workers} process{'es' if workers > 1 else ''}, dearest first", 0,
           len(order))
    if workers <= 1:
        for t in order:
            report(t, _run_task(t, last))
        return done
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    pool = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"))
    try:
        futures = {pool.submit(_run_task, t, last): t for t in order}
        pending = set(futures)
        while pending:
            finished, pending = wait(pending, return_when=FIRST_COMPLETED)
            for f in finished:
                report(futures[f], f.result())
    except BaseException:
        # the workers before and after the shutdown's request (the executor may have started one in between)
        seen = dict(getattr(pool, "_processes", None) or {})
        pool.shutdown(wait=False, cancel_futures=True)
        seen.update(getattr(pool, "_processes", None) or {})
        for p in seen.values():
            p.terminate()
        for p in seen.values():
            p.join(10)
        raise
    pool.shutdown(wait=True)
    return done


_NAMES: dict = {}


def _gains_name(task: _Task) -> str:
    return _NAMES.get(task.gains, "gains")


# --------------------------------------------------------------------------------------------- the study


def lowest_rate(rates, ok) -> float | None:
    """The lowest rate of the grid from which on every rate of the grid meets a criterion.

    Parameters
    ----------
    rates : sequence of float
        The grid, ascending.
    ok : sequence of bool
        Whether each rate meets it.

    Returns
    -------
    float or None
        None when the highest rate does not.

    Examples
    --------
    >>> lowest_rate([250, 500, 1000, 2000], [True, False, True, True])
    1000
    >>> lowest_rate([250, 500], [True, False]) is None
    True
    """
    best = None
    for r, good in sorted(zip(rates, ok), reverse=True):
        if not good:
            break
        best = r
    return best


def _sets(summary_path, robust_path) -> dict[str, SurfaceGains]:
    sets = gain_sets(summary_path)
    if robust_path is not None and Path(robust_path).is_file():
        try:
            sets["robust"] = SurfaceGains.load(robust_path)
        except Exception as err:  # a file that is not gains: named, one line
            raise ConfigError(f"{robust_path}: not a gains file ({err})") from None
    return sets


def _recovered(pushed: dict, unpushed: dict | None, push_steps: int) -> tuple[bool, int | None]:
    """``analysis.push.recovery_of`` on the figures: the torso means against the unpushed walk's at the last step."""
    if unpushed is None or len(unpushed["torso_per_step_deg"]) < push_steps:
        return False, None
    limit = unpushed["torso_per_step_deg"][push_steps - 1]
    return recovery_of(pushed["torso_per_step_deg"], pushed["status"] == "completed" and pushed["steps"] == push_steps,
                       bool(pushed.get("push_applied")), PushParams.paper(), limit, RECOVERY_TOL_DEG)


def mujoco_study(out: str | Path = "results/mujoco", progress=None, *, scale: str = "full",
                 config: StudyConfig | None = None, summary_path="results/summary.json",
                 robust_path="results/robust_tune/gains.json", workers: int = 2) -> dict:
    """Walk the study and write ``out``: summary.json, README.md, stiffness.png and rates.png.

    Parameters
    ----------
    out : str or pathlib.Path
        The folder (created; published as one set, ``fileio.staged_folder``).
    progress : callable, optional
        A ``workbench.core.progress`` callback: one report per walk (``done`` of ``total``).
    scale : {"full", "tiny"}
        ``SCALES``, unless ``config`` is given.
    config : StudyConfig, optional
        The sizes and grids (overrides ``scale``).
    summary_path : str or pathlib.Path or None
        ``results/summary.json``: the radius- and GSN-tuned sets (``robustness_study.gain_sets``).
    robust_path : str or pathlib.Path or None
        The robust-tuned gains (``SurfaceGains.save``'s JSON); skipped when missing.
    workers : int
        Processes walking the independent walks (1: in this process).

    Returns
    -------
    dict
        ``summary.json`` as written (read back: the README's source).

    Raises
    ------
    ParameterError
        ``scale``, ``config`` or ``workers`` out of their range, or a walk's input (from a worker).
    ConfigError
        A gains or summary file that cannot be read.
    OutputError
        ``out`` cannot be written.
    """
    from workbench.walk.mujoco import require_mujoco

    started = time.perf_counter()
    check_choice("scale", scale, tuple(SCALES))
    cfg = SCALES[scale] if config is None else config
    if not isinstance(cfg, StudyConfig):
        raise ParameterError(f"`config` must be a StudyConfig, got a {type(cfg).__name__}")
    workers = check_int("workers", workers, 1)
    out = check_writable_dir(Path(out))
    require_mujoco()
    sets = _sets(summary_path, robust_path)
    paper = {f"F0_{F0:g}": replace(SurfaceGains.paper(), F0=F0) for F0 in (0.0, 1500.0)}
    for name, g in {**sets, **paper}.items():
        _NAMES.setdefault(_frozen_gains(g), name)
    fz = {name: _frozen_gains(g) for name, g in sets.items()}
    pz = {name: _frozen_gains(g) for name, g in paper.items()}
    n, rate = cfg.compare_steps, cfg.compare_rate
    # the comparison and the stiffness sweep
    compare = {name: (_Task("mujoco", g, n, rate), _Task("rigid", g, n)) for name, g in fz.items()}
    stiff = {tc: _Task("mujoco", fz["paper"], n, rate, timeconst=tc) for tc in cfg.timeconsts}
    # the rate study: per F0 and rate the unpushed walk and the push walk; the rigid sampled walks (F0 = 0)

    def rec(r):
        return min(r, cfg.record_rate_max)

    rate_tasks = {(f0, r): (_Task("mujoco", g, cfg.rate_steps, r, record_rate=rec(r)),
                            _Task("mujoco", g, cfg.push_steps, r, push=True, record_rate=rec(r)))
                  for f0, g in pz.items() for r in cfg.rates}
    rigid_rate = {f0: _Task("rigid", g, cfg.rate_steps) for f0, g in pz.items()}
    sampled = {r: _Task("sampled", pz["F0_0"], cfg.rigid_sampled_steps, r) for r in cfg.rigid_sampled_rates}
    # the push: at the grid's highest rate, with and without the torque limit; its unpushed walks for the recovery
    top = max(cfg.rates)
    push_tasks = {(f0, tm): _Task("mujoco", g, cfg.push_steps, top, torque_max=tm, push=True, record_rate=rec(top))
                  for f0, g in pz.items() for tm in (None, TORQUE_LIMIT)}
    push_ref = {(f0, TORQUE_LIMIT): _Task("mujoco", g, cfg.push_steps, top, torque_max=TORQUE_LIMIT,
                                          record_rate=rec(top)) for f0, g in pz.items()}
    push_ref.update({(f0, None): rate_tasks[(f0, top)][0] for f0 in pz})
    tasks = [t for pair in compare.values() for t in pair] + list(stiff.values()) + \
        [t for pair in rate_tasks.values() for t in pair] + list(rigid_rate.values()) + list(sampled.values()) + \
        list(push_tasks.values()) + list(push_ref.values())
    done = _pool_map(tasks, cfg.last, workers, progress)

    summary = {"command": COMMAND, "config": asdict(cfg), "torque_limit_Nm": TORQUE_LIMIT,
               "recovery_tol_deg": RECOVERY_TOL_DEG, "layer_settle_s": LAYER_SETTLE,
               "chatter_window_s": list(CHATTER_WINDOW),
               "rigid_sampled_tol": RIGID_SAMPLED_TOL, "hand_measured": HAND_MEASURED,
               "push": asdict(PushParams.paper()), "contact_default": _contact_default(),
               "gain_sets": {name: g.to_dict() for name, g in sets.items()}}
    summary["comparison"] = {name: {"mujoco": done[m], "rigid": done[r]} for name, (m, r) in compare.items()}
    summary["stiffness"] = {"rigid": done[compare["paper"][1]],
                            "rows": [{"timeconst_s": tc, **done[t]} for tc, t in stiff.items()]}
    rates_out = {}
    for f0 in pz:
        rows = []
        for r in cfg.rates:
            walk, pushed = (done[t] for t in rate_tasks[(f0, r)])
            rec_ok, rec_steps = _recovered(pushed, _prefix(walk, cfg.push_steps), cfg.push_steps)
            rows.append({"rate_hz": r, "walk": walk, "push": pushed, "recovered": rec_ok, "steps_to_recover": rec_steps,
                         "inside": walk["layer_max"] is not None and walk["layer_max"] <= 1.0,
                         "walked": walk["status"] == "completed" and walk["steps"] == cfg.rate_steps})
        rs = [row["rate_hz"] for row in rows]
        rates_out[f0] = {
            "F0": paper[f0].F0, "eta_over_phi": float(np.max(np.asarray(paper[f0].eta) / np.asarray(paper[f0].phi))),
            "rows": rows, "rigid": done[rigid_rate[f0]],
            "lowest": {"inside": lowest_rate(rs, [row["inside"] for row in rows]),
                       "walked": lowest_rate(rs, [row["walked"] for row in rows]),
                       "recovered": lowest_rate(rs, [row["recovered"] for row in rows])}}
    summary["rates"] = rates_out
    summary["rigid_sampled"] = {"F0_0": [{"rate_hz": r, **done[t]} for r, t in sampled.items()]}
    summary["push_study"] = {"rate_hz": top, "rows": []}
    for (f0, tm), t in push_tasks.items():
        p = done[t]
        ok, k = _recovered(p, _prefix(done[push_ref[(f0, tm)]], cfg.push_steps), cfg.push_steps)
        summary["push_study"]["rows"].append({"F0": paper[f0].F0, "torque_max_Nm": tm, "push": p,
                                              "unpushed": done[push_ref[(f0, tm)]],
                                              "unpushed_steps_asked": push_ref[(f0, tm)].steps, "recovered": ok,
                                              "steps_to_recover": k})
    figures = {"stiffness.png": _stiffness_figure(summary), "rates.png": _rates_figure(summary)}
    summary["figures"] = list(figures)
    from workbench.plots.figure import save_figure

    with staged_folder(out, owned=OUTPUT_FILES) as stage:
        for name, fig in figures.items():
            save_figure(fig, stage / name, dpi=150)
        summary["wall_time_s"] = round(time.perf_counter() - started, 1)
        text = json.dumps(json_safe(summary), indent=1, allow_nan=False) + "\n"
        atomic_write_text(stage / "summary.json", text)
        atomic_write_text(stage / "README.md", render_readme(json.loads(text)))
    return json.loads(text)


def _prefix(walk: dict, steps: int) -> dict | None:
    """The unpushed walk as the reference of a push walk of ``steps`` steps (its torso means are per step)."""
    return walk if len(walk["torso_per_step_deg"]) >= steps else None


def _contact_default() -> dict:
    from workbench.walk.mujoco.mjcf import ContactParams

    return asdict(ContactParams())


# --------------------------------------------------------------------------------------------- the figures


def _stiffness_figure(summary: dict):
    from workbench.plots.figure import new_figure

    rigid = summary["stiffness"]["rigid"]
    rows = [r for r in summary["stiffness"]["rows"] if r["steps"]]
    fig, axes = new_figure(1, 3, figsize=(11.0, 3.6), sharex=True)
    tc = np.array([1000 * r["timeconst_s"] for r in rows])
    panels = (("step_time_s", 1000.0, "step time, MuJoCo - rigid (ms)"),
              ("step_length_m", 1000.0, "step length, MuJoCo - rigid (mm)"),
              ("mean_torso_deg", 1.0, "mean torso angle, MuJoCo - rigid (deg)"))
    default = 1000 * summary["contact_default"]["timeconst"]
    for ax, (key, scale, label) in zip(axes, panels):
        if rigid.get(key) is not None and rows:
            d = np.array([scale * (r[key] - rigid[key]) for r in rows])
            ax.plot(tc, d, "o-", color="C0", lw=1.6, ms=5)
        ax.axhline(0.0, color="k", lw=0.8)
        ax.axvline(default, color="0.5", ls=":", lw=1.0)
        _log_ticks(ax, tc, lambda v: f"{v:g}\n(default)" if v == default else f"{v:g}")
        ax.set_xlabel("contact time constant, solref[0] (ms)")
        ax.set_title(label, fontsize=10)
        ax.grid(True, which="both", alpha=0.3)
    cfg = summary["config"]
    fig.suptitle(f"The paper's gains on MuJoCo converge to the rigid model as the contact stiffens "
                 f"({cfg['compare_steps']} steps at {cfg['compare_rate'] / 1000:g} kHz, means over the last "
                 f"{cfg['last']})", fontsize=10)
    fig.tight_layout()
    return fig


def _log_ticks(ax, values, label) -> None:
    """A log x axis ticked at ``values`` only, labelled plainly."""
    from matplotlib.ticker import FixedLocator, NullLocator

    ax.set_xscale("log")
    vals = sorted(set(float(v) for v in values))
    ax.xaxis.set_major_locator(FixedLocator(vals))
    ax.xaxis.set_minor_locator(NullLocator())
    ax.set_xticklabels([label(v) for v in vals])


def _rates_figure(summary: dict):
    from workbench.plots.figure import new_figure

    cfg = summary["config"]
    fig, (top, bottom) = new_figure(2, 1, figsize=(10.0, 6.4), sharex=True)
    colours = {"F0_0": "C0", "F0_1500": "C3"}
    for f0, block in summary["rates"].items():
        rows = block["rows"]
        r = np.array([row["rate_hz"] for row in rows])
        c, lab = colours.get(f0, "C2"), f"F0 = {block['F0']:g} N m"
        top.plot(r, [row["walk"]["steps"] / cfg["rate_steps"] for row in rows], "o-", color=c,
                 label=f"{lab}: unpushed, of {cfg['rate_steps']} steps")
        top.plot(r, [row["push"]["steps"] / cfg["push_steps"] for row in rows], "s--", color=c, mfc="none",
                 label=f"{lab}: 700 N m push, of {cfg['push_steps']} steps")
        rec = [row["rate_hz"] for row in rows if row["recovered"]]
        if rec:
            top.plot(rec, [1.06] * len(rec), "*", color=c, ms=9, label=f"{lab}: push recovered")
        layer = [row["walk"]["layer_max"] for row in rows]
        bottom.plot(r, [np.nan if v is None else v for v in layer], "o-", color=c, label=lab)
    sampled = summary["rigid_sampled"]["F0_0"]
    if sampled:
        rr = [row["rate_hz"] for row in sampled]
        top.plot(rr, [row["steps"] / cfg["rigid_sampled_steps"] for row in sampled], "kx", ms=8, mew=2,
                 label=f"F0 = 0: rigid sampled CVODES, of {cfg['rigid_sampled_steps']} steps")
        bottom.plot(rr, [row["layer_max"] for row in sampled], "kx", ms=8, mew=2, label="F0 = 0: rigid sampled")
    limit = summary["rates"]["F0_0"]["eta_over_phi"] / 2 if "F0_0" in summary["rates"] else None
    if limit is not None:
        for ax in (top, bottom):
            ax.axvline(limit, color="0.4", ls=":", lw=1.0)
        bottom.text(limit, 0.97, " (eta/phi) h = 2", color="0.3", fontsize=8, va="top",
                    transform=bottom.get_xaxis_transform())
    grid = list(cfg["rates"]) + list(cfg["rigid_sampled_rates"])
    _log_ticks(bottom, grid, lambda v: f"{v / 1000:g}k" if v >= 1000 else f"{v:g}")
    top.set_ylabel("fraction of the steps walked")
    top.set_ylim(-0.05, 1.12)
    top.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    top.grid(True, which="both", alpha=0.3)
    top.set_title("The paper's gains on MuJoCo against the control rate", fontsize=10)
    bottom.axhline(1.0, color="k", lw=0.8)
    bottom.set_yscale("log")
    bottom.set_ylabel("largest |s_i| / phi_i after reaching")
    bottom.set_xlabel("control rate (Hz)")
    bottom.set_xlim(min(grid) / 1.3, max(grid) * 1.3)
    bottom.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    bottom.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    return fig


# --------------------------------------------------------------------------------------------- the README


def _f(v, spec: str = ".4g") -> str:
    if isinstance(v, (list, tuple)):
        return ", ".join(_f(x, spec) for x in v)
    return format_number(v, spec)


def _hz(v) -> str:
    if v is None:
        return "none of the grid"
    return f"{v / 1000:g} kHz" if v >= 1000 else f"{v:g} Hz"


def _walked(w: dict, asked: int) -> str:
    if w["status"] == "completed" and w["steps"] == asked:
        return f"{w['steps']} of {asked}"
    end = w.get("end") or {}
    return (f"{w['steps']} of {asked}, {w['status']} in step {_f(end.get('step'))} "
            f"(t_step {_f(end.get('t_step_s'), '.3f')} s)")


def _compare_rows(summary: dict) -> list[str]:
    cfg = summary["config"]
    lines = ["| gain set | engine | steps walked | step time (s) | step length (m) | mean torso (deg) | "
             "peak torques tau1..tau4 (N m) | min F_y (N) |", "|---|---|---|---|---|---|---|---|"]
    for name, pair in summary["comparison"].items():
        for engine, w in (("MuJoCo", pair["mujoco"]), ("rigid", pair["rigid"])):
            lines.append(f"| {_LABELS.get(name, name)} | {engine} | {_walked(w, cfg['compare_steps'])} | "
                         f"{_f(w['step_time_s'], '.4f')} | {_f(w['step_length_m'], '.4f')} | "
                         f"{_f(w['mean_torso_deg'], '.3f')} | {_f(w['peak_torque_Nm'], '.0f')} | "
                         f"{_f(w['min_grf_vertical_N'], '.0f')} |")
    return lines


def _stiffness_rows(summary: dict) -> list[str]:
    rigid = summary["stiffness"]["rigid"]
    lines = ["| timeconst (s) | steps walked | step time (s) | step length (m) | mean torso (deg) | "
             "step time - rigid (ms) | step length - rigid (mm) | torso - rigid (deg) | peak F_y (N) |",
             "|---|---|---|---|---|---|---|---|---|"]
    asked = summary["config"]["compare_steps"]

    def diff(w, key, scale, spec):
        if w.get(key) is None or rigid.get(key) is None:
            return "n/a"
        return format(scale * (w[key] - rigid[key]), spec)

    for w in summary["stiffness"]["rows"]:
        lines.append(f"| {_f(w['timeconst_s'], 'g')} | {_walked(w, asked)} | {_f(w['step_time_s'], '.4f')} | "
                     f"{_f(w['step_length_m'], '.4f')} | {_f(w['mean_torso_deg'], '.3f')} | "
                     f"{diff(w, 'step_time_s', 1000, '+.2f')} | {diff(w, 'step_length_m', 1000, '+.1f')} | "
                     f"{diff(w, 'mean_torso_deg', 1, '+.3f')} | {_f(w['peak_grf_vertical_N'], '.0f')} |")
    lines.append(f"| rigid | {_walked(rigid, asked)} | {_f(rigid['step_time_s'], '.4f')} | "
                 f"{_f(rigid['step_length_m'], '.4f')} | {_f(rigid['mean_torso_deg'], '.3f')} | 0 | 0 | 0 | "
                 f"{_f(rigid['peak_grf_vertical_N'], '.0f')} |")
    return lines


def _rate_rows(block: dict, cfg: dict) -> list[str]:
    lines = ["| rate | (eta/phi) h | unpushed walk | largest abs(s)/phi after reaching | samples inside after "
             "reaching | 700 N m push walk | recovered | peak torques (N m) | chatter RMS (N m) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for row in block["rows"]:
        w, p = row["walk"], row["push"]
        lines.append(f"| {_hz(row['rate_hz'])} | {block['eta_over_phi'] / row['rate_hz']:.3g} | "
                     f"{_walked(w, cfg['rate_steps'])} | {_f(w['layer_max'], '.3g')} | "
                     f"{_f(None if w['layer_inside'] is None else 100 * w['layer_inside'], '.1f')} % | "
                     f"{_walked(p, cfg['push_steps'])} | {_f(row['recovered'])} | "
                     f"{_f(w['peak_torque_Nm'], '.0f')} | {_f(w['chatter_rms_Nm'], '.3g')} |")
    r = block["rigid"]
    lines.append(f"| rigid, continuous law | 0 | {_walked(r, cfg['rate_steps'])} | {_f(r['layer_max'], '.3g')} | "
                 f"{_f(None if r['layer_inside'] is None else 100 * r['layer_inside'], '.1f')} % | | | "
                 f"{_f(r['peak_torque_Nm'], '.0f')} | |")
    return lines


def _at(block: dict, rate: float) -> dict | None:
    return next((row for row in block["rows"] if row["rate_hz"] == rate), None)


def render_readme(summary: dict) -> str:
    """Render ``README.md``: every number on the page is read from ``summary`` (so from ``summary.json``), the
    definitions of the measures beside them.

    Parameters
    ----------
    summary : dict
        What :func:`mujoco_study` returned or wrote (read back through JSON: tuples are lists).

    Returns
    -------
    str
        The Markdown page, in the order: how it was made, the gain sets, the stiffness, the rate, the push.
    """
    cfg = summary["config"]
    con = summary["contact_default"]
    push = summary["push"]
    rates = ", ".join(_hz(r) for r in cfg["rates"])
    lines = [
        "# The controller on MuJoCo against the rigid model", "",
        f"Regenerated by `{summary['command']}` ({summary['wall_time_s'] / 60:.1f} min on this machine); every number "
        "below is in `summary.json`, which this page is rendered from (`workbench.report.mujoco_study`). Every MuJoCo "
        f"walk is `MujocoWalk().walk(...)` from the reference at t = 0 (docs/mujoco.md): contact time constant "
        f"{_f(con['timeconst'], 'g')} s unless a row says otherwise, damping ratio {_f(con['dampratio'], 'g')}, "
        f"friction {_f(con['friction'], 'g')}, physics step at most 0.1 ms, torques unlimited unless a row says "
        "otherwise, a point foot (a MuJoCo foot is never pinned). The rigid rows are the compiled engine "
        "(`Walker().walk`, the continuous law) unless they say sampled.", "",
        "Definitions:", "",
        f"- **Means** (step time, step length, mean torso angle) are over the last {cfg['last']} complete steps "
        "(over the steps walked when fewer); peak torques and min/peak F_y over every sample from the first "
        "touchdown on (the start from the reference, with both feet on the ground, is not the gait; a walk that "
        "never touched down: every sample).",
        "- **Inside the boundary layer after reaching**: per step and surface i, from the first sample at least "
        f"{1000 * summary['layer_settle_s']:g} ms into the step at which abs(s_i) <= phi_i on (a surface that never "
        "enters in a step counts with its largest ratio over the step), the largest abs(s_i) / phi_i; a walk is "
        "inside when that is <= 1 in every step. The delay: on MuJoCo the impact is spread over the contact's "
        "compliance, a few time constants after the touchdown is declared, and drives a surface that entered its "
        "layer just after the touchdown out again (the rigid impact is over at the touchdown). The samples are every "
        f"control sample up to {_hz(cfg['record_rate_max'])}, every round(rate / {cfg['record_rate_max']:g})-th "
        "above. \"Samples inside\" is the fraction of those samples with every surface inside.",
        f"- **Walked**: the unpushed walk completes its {cfg['rate_steps']} steps.",
        f"- **Recovered**: the paper's push ({_f(push['torque'], 'g')} N m for {_f(push['duration'], 'g')} s, "
        f"{_f(push['start'], 'g')} s into step {push['step']}) walk completes its {cfg['push_steps']} steps and, "
        f"from some step after the push on, every step's mean torso angle is within "
        f"{_f(summary['recovery_tol_deg'], 'g')} deg of the unpushed walk's at the same rate and step "
        "(`analysis.push.recovery_of`).",
        f"- **Chatter RMS**: per joint, the RMS of the torque's change between consecutive control samples of one "
        f"step, both between {summary['chatter_window_s'][0]:g} and {summary['chatter_window_s'][1]:g} s into the "
        "step (mid-stance, past the reaching after the touchdown).",
        "- **The lowest rate** meeting a criterion is the lowest rate of the grid from which on every rate of the "
        "grid meets it.", "",
        "## The gain sets on MuJoCo and on the rigid model", "",
        f"Each set walked {cfg['compare_steps']} steps at {_hz(cfg['compare_rate'])} on MuJoCo and on the rigid "
        "model:", ""]
    lines += _compare_rows(summary)
    st = summary["stiffness"]
    stiffest = min((w for w in st["rows"] if w["steps"]), key=lambda w: w["timeconst_s"], default=None)
    rigid = st["rigid"]
    lines += ["", "## Stiffness convergence", "",
              f"The paper's gains on MuJoCo, {cfg['compare_steps']} steps at {_hz(cfg['compare_rate'])}, over the "
              "contact's time constant (smaller is stiffer; MuJoCo's own default is 0.02 s):", ""]
    lines += _stiffness_rows(summary)
    if stiffest is not None and stiffest["step_time_s"] is not None and rigid["step_time_s"] is not None:
        lines += ["", f"At the stiffest contact ({_f(stiffest['timeconst_s'], 'g')} s) MuJoCo differs from the rigid "
                  f"model by {1000 * (stiffest['step_time_s'] - rigid['step_time_s']):+.2f} ms in step time, "
                  f"{1000 * (stiffest['step_length_m'] - rigid['step_length_m']):+.1f} mm in step length and "
                  f"{stiffest['mean_torso_deg'] - rigid['mean_torso_deg']:+.3f} deg in mean torso angle."]
    lines += ["", "![MuJoCo minus rigid against the contact time constant](stiffness.png)", "",
              "## The control rate", "",
              f"The paper's gains with F0 = 0 and F0 = 1500 N m on MuJoCo over {rates}: an unpushed walk of "
              f"{cfg['rate_steps']} steps and a push walk of {cfg['push_steps']} steps at each rate. (eta/phi) h is "
              "the boundary layer's discrete contraction at F0 = 0 (the sampled loop contracts for (k/phi) h < 2; "
              "F0 adds to k, so at F0 = 1500 the column is a lower bound).", ""]
    lowest = ["| gain set | (a) inside the layer after reaching | (b) walks its steps | (c) the 700 N m push "
              "recovered |", "|---|---|---|---|"]
    for block in summary["rates"].values():
        lo = block["lowest"]
        lowest.append(f"| paper, F0 = {block['F0']:g} N m | {_hz(lo['inside'])} | {_hz(lo['walked'])} | "
                      f"{_hz(lo['recovered'])} |")
    lines += ["The lowest rates on MuJoCo:", ""] + lowest + [""]
    for block in summary["rates"].values():
        lines += [f"### F0 = {block['F0']:g} N m", ""] + _rate_rows(block, cfg) + [""]
        row = _at(block, cfg["chatter_rate"])
        if row is not None:
            w = row["walk"]
            lines += [f"At {_hz(cfg['chatter_rate'])}: peak torques {_f(w['peak_torque_Nm'], '.0f')} N m "
                      f"(rigid, continuous: {_f(block['rigid']['peak_torque_Nm'], '.0f')}), chatter RMS "
                      f"{_f(w['chatter_rms_Nm'], '.3g')} N m.", ""]
    sampled = summary["rigid_sampled"]["F0_0"]
    lines += ["### The rigid sampled engine", ""]
    if sampled:
        lines += ["The rigid CVODES engine with the sampled law (`SimOptions(method=\"cvodes\", "
                  f"control_period=1/rate, rtol=atol={summary['rigid_sampled_tol']:g})`), the paper's gains at F0 = 0, "
                  f"{cfg['rigid_sampled_steps']} steps per rate (each hold is an integration of its own, about 2 ms: "
                  "a 120-step walk at 2 kHz takes about 5 minutes, so only short walks fit the study's budget):", "",
                  "| rate | walked | largest abs(s)/phi after reaching | peak torques (N m) | chatter RMS (N m) |",
                  "|---|---|---|---|---|"]
        for w in sampled:
            lines.append(f"| {_hz(w['rate_hz'])} | {_walked(w, cfg['rigid_sampled_steps'])} | "
                         f"{_f(w['layer_max'], '.3g')} | {_f(w['peak_torque_Nm'], '.0f')} | "
                         f"{_f(w['chatter_rms_Nm'], '.3g')} |")
        lines.append("")
    lines += ["Left out: the rigid sampled engine at F0 = 1500 (it needs 20 kHz and more, 4.5 s of walk per "
              "9,000 holds: minutes per step) and any 120-step or push walk on it. What "
              f"{summary['hand_measured']['source']} found instead:", "",
              f"- F0 = 0: {summary['hand_measured']['F0_0']};",
              f"- F0 = 1500: {summary['hand_measured']['F0_1500']}.", "",
              "![steps walked and the sliding variables against the control rate](rates.png)", "",
              "## The paper's push on MuJoCo", "",
              "As a point foot (pinned is impossible: a MuJoCo foot is free), at "
              f"{_hz(summary['push_study']['rate_hz'])}, {cfg['push_steps']} steps:", "",
              "| F0 (N m) | torque limit | push walk | recovered | peak torques (N m) | unpushed walk |",
              "|---|---|---|---|---|---|"]
    for row in summary["push_study"]["rows"]:
        p = row["push"]
        lim = "none" if row["torque_max_Nm"] is None else f"{row['torque_max_Nm']:g} N m"
        acted = "" if p.get("push_applied") else " (the push never acted)"
        lines.append(f"| {row['F0']:g} | {lim} | {_walked(p, cfg['push_steps'])}{acted} | "
                     f"{_f(row['recovered'])} | {_f(p['peak_torque_Nm'], '.0f')} | "
                     f"{_walked(row['unpushed'], row['unpushed_steps_asked'])} |")
    lines.append("")
    return "\n".join(lines)
