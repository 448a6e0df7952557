"""``workbench simulate``: one walk from flags or a TOML config, its files and summary."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

from workbench.core.errors import ParameterError
from workbench.model.control import ROBUST_GAINS, TORSO_ACCELERATIONS, ControllerOptions, SurfaceGains
from workbench.walk.config import load_config
from workbench.walk.options import CONTROL_PERIOD_MAX, CONTROL_PERIOD_MIN, PushParams, SimOptions
from workbench.walk.walker import simulate

__all__ = ["add_cli"]


def add_cli(sub) -> None:
    """Add the ``simulate`` command to the ``workbench`` command line.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        What ``ArgumentParser.add_subparsers()`` returned.
    """
    from workbench.cli.common import finite_float, positive_int

    p = sub.add_parser("simulate", help="walk the biped and print the summary",
                       description="Walk the biped under the sliding-mode law; write the result into the folder "
                                   "--out: walk.npz (arrays) and walk.json (parameters, status, summary, the arrays' "
                                   "sha256), published together. Exit 0 if the walk completed, 3 if it ended in a "
                                   "failure status, 2 on a usage or input error.")
    p.add_argument("--config", help="TOML file: steps and [plant], [model], [gait], [gains], [push], [options], "
                                    "[controller]")
    p.add_argument("--steps", type=positive_int, help="number of steps (overrides the config; default 120)")
    p.add_argument("--gains", help="gains JSON (SurfaceGains.to_dict format, e.g. from `workbench tune`)")
    p.add_argument("--push", type=finite_float, metavar="NM", help="push the torso with this couple (N m) in step 4")
    p.add_argument("--F0", type=finite_float, help="the controller's disturbance bound F0 (N m)")
    p.add_argument("--pinned", action="store_true", help="continue as if the stance foot were pinned")
    p.add_argument("--robust-gain", choices=ROBUST_GAINS,
                   help="how k is sized from F0 (overrides [controller]; default eq34, the paper's)")
    p.add_argument("--torso-acceleration", choices=TORSO_ACCELERATIONS,
                   help="eq 26's torso acceleration: the model's eq 25 prediction or the plant's measured one "
                        "(overrides [controller]; default model)")
    p.add_argument("--control-rate", type=finite_float, metavar="HZ",
                   help="a sampled controller: the law evaluated HZ times a second on the sampled state, its torques "
                        "held between samples (SimOptions.control_period = 1/HZ; runs on the CVODES engine, slower)")
    p.add_argument("--out", default="walk", metavar="DIR",
                   help="output folder, created if missing (default: walk/ -> walk/walk.npz, walk/walk.json)")
    p.set_defaults(func=_run_cli)


#: The files ``workbench simulate`` writes into its --out folder.
SIMULATE_FILES = ("walk.npz", "walk.json")


def _run_cli(args) -> int:
    """Inputs first, then the destination, then the walk; the pair of files is published as one set."""
    from workbench.cli.common import EXIT_FAILED, EXIT_OK
    from workbench.core.fileio import check_writable_dir, staged_folder

    cfg = load_config(args.config) if args.config else {"steps": 120}
    if args.steps is not None:
        cfg["steps"] = args.steps
    if args.gains:
        cfg["gains"] = SurfaceGains.load(args.gains)
    if args.F0 is not None:
        cfg["gains"] = replace(cfg.get("gains") or SurfaceGains.paper(), F0=args.F0)
    if args.push is not None:
        cfg["push"] = replace(cfg.get("push") or PushParams.paper(), torque=args.push)
    if args.pinned:
        cfg["options"] = replace(cfg.get("options") or SimOptions(), pinned=True)
    if args.control_rate is not None:
        lo, hi = 1 / CONTROL_PERIOD_MAX, 1 / CONTROL_PERIOD_MIN
        if not lo <= args.control_rate <= hi:
            raise ParameterError(f"`--control-rate`={args.control_rate:g} Hz must be in [{lo:g}, {hi:g}] Hz "
                                 f"(1 / CONTROL_PERIOD_MAX, 1 / CONTROL_PERIOD_MIN)")
        cfg["options"] = replace(cfg.get("options") or SimOptions(), method="cvodes",
                                 control_period=1.0 / args.control_rate)
    controller = cfg.get("controller") or ControllerOptions()
    if args.robust_gain is not None:
        controller = replace(controller, robust_gain=args.robust_gain)
    if args.torso_acceleration is not None:
        controller = replace(controller, torso_acceleration=args.torso_acceleration)
    created = not Path(args.out).exists()
    out = check_writable_dir(args.out)

    def progress(p):
        if p.done is None or p.done % 10 == 0 or p.done == p.total:
            print(f"  {p}", flush=True)

    try:
        result = simulate(cfg["steps"], cfg.get("gains"), cfg.get("push"), cfg.get("plant"), cfg.get("gait"),
                          cfg.get("model"), cfg.get("options"), progress=progress, controller=controller)
    except BaseException:
        if created and out.is_dir() and not any(out.iterdir()):
            out.rmdir()  # a refused input (an unreachable gait, ...) leaves no empty destination behind
        raise
    with staged_folder(out, owned=SIMULATE_FILES) as stage:
        result.save(stage / SIMULATE_FILES[0])
    summary = result.summary()
    print(json.dumps(summary, indent=2))
    if summary.get("push_applied") is False:
        print(f"the push never acted: {summary['push_never_acted']}")
    print(f"wrote {out / SIMULATE_FILES[0]} and {out / SIMULATE_FILES[1]}")
    return EXIT_OK if result.success else EXIT_FAILED
