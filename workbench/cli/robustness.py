"""``workbench robustness``: the mean first-passage time of a gain set under random disturbances, or the study of
``results/robustness/``."""

from __future__ import annotations

import json
import sys
from dataclasses import replace
from pathlib import Path

__all__ = ["add_cli"]


def add_cli(subparsers) -> None:
    """Register ``workbench robustness``.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        The ``workbench`` parser's subcommands.
    """
    from workbench.cli.common import DefaultsHelpFormatter, bounded_int, finite_float

    p = subparsers.add_parser(
        "robustness", help="MFPT (steps before a fall) under model error, rough ground and random pushes",
        formatter_class=DefaultsHelpFormatter,
        description="Walk many seeded walks on the compiled engine, each on its own draw of the disturbances "
                    "(a plant off the model, a rough ground, a torso couple in each step), and print the survival, "
                    "how the walks failed, and the mean first-passage time (the steps completed before a fall) "
                    "with its 95 %% interval. --study runs the whole study of results/robustness/ instead. "
                    "Exit 0, or 2 on bad input.")
    p.add_argument("--gains", type=Path, default=None, metavar="FILE",
                   help="gains JSON (SurfaceGains.to_dict format, e.g. from `workbench tune`); default the paper's")
    p.add_argument("--torso-acceleration", choices=("model", "measured"), default="model",
                   help="eq 26's torso acceleration: eq 25's prediction on the model, or the plant's measured one")
    p.add_argument("--F0", type=finite_float, default=None, help="the robustness bound F0 (N m); default the gains'")
    p.add_argument("--walks", type=bounded_int(1, 10_000_000), default=1000, help="walks")
    p.add_argument("--steps", type=bounded_int(1, 100_000), default=100,
                   help="steps per walk (a walk that completes them is censored)")
    p.add_argument("--ground-sigma", type=finite_float, default=0.0, metavar="M",
                   help="rough ground: each foothold's rise over the last ~ N(0, sigma^2) (m)")
    p.add_argument("--push-sigma", type=finite_float, default=0.0, metavar="NM",
                   help="a torso couple of magnitude |N(0, sigma^2)| (N m) in each step")
    p.add_argument("--push-probability", type=finite_float, default=1.0, help="the chance that a step is pushed")
    p.add_argument("--push-duration", type=finite_float, default=0.02, help="each couple's duration (s)")
    p.add_argument("--push-sign", choices=("both", "forward", "backward"), default="both", help="the couples' sign")
    p.add_argument("--spread", type=finite_float, default=0.0,
                   help="model error: each mass, COM distance and central inertia times U(1 - s, 1 + s) per walk")
    p.add_argument("--start", choices=("cycle", "reference"), default="cycle",
                   help="start from the settled undisturbed cycle or from the reference at t = 0")
    p.add_argument("--pinned", action="store_true", help="hold the stance foot down (no lift-off verdicts)")
    p.add_argument("--markov", type=bounded_int(0, 2000), default=0, metavar="CELLS",
                   help="also the Markov chain's MFPT on a mesh of CELLS cells of the post-impact states")
    p.add_argument("--seed", type=bounded_int(0), default=0, help="seed of the draws")
    p.add_argument("--workers", type=bounded_int(1, 256), default=2, help="threads of the compiled walk")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--study", action="store_true",
                   help="run the study of results/robustness/ (model-error Monte Carlo, MFPT curves, Markov chain)")
    p.add_argument("--scale", choices=("full", "quick", "tiny"), default="full", help="--study: its size")
    p.add_argument("--redraw", action="store_true",
                   help="--study: draw the figures and README again from --out's summary.json, walking nothing")
    p.add_argument("--out", type=Path, default=Path("results/robustness"), help="--study: the folder written")
    p.set_defaults(func=_run_cli)


def _run_cli(args) -> int:
    from workbench.analysis.montecarlo import DisturbanceModel, robustness_walks
    from workbench.cli.common import EXIT_OK
    from workbench.core.fileio import json_safe
    from workbench.model.control import ControllerOptions, SurfaceGains
    from workbench.walk.options import SimOptions
    from workbench.walk.walker import Walker

    def say(p):
        print(f"  {p}", file=sys.stderr, flush=True)

    if args.study and args.redraw:
        from workbench.report.robustness_study import redraw

        redraw(args.out)
        print(f"redrew the figures and README.md of {args.out} from its summary.json")
        return EXIT_OK
    if args.study:
        from workbench.report.robustness_study import run_study

        summary = run_study(args.out, args.scale, workers=args.workers, progress=None if args.json else say)
        print(json.dumps(json_safe(summary), indent=2, allow_nan=False) if args.json else
              f"wrote {args.out}/summary.json, README.md and the figures ({summary['wall_time_s'] / 60:.1f} min)")
        return EXIT_OK
    gains = SurfaceGains.load(args.gains) if args.gains else SurfaceGains.paper()
    if args.F0 is not None:
        gains = replace(gains, F0=args.F0)
    model = DisturbanceModel(plant_spread=args.spread, ground_sigma=args.ground_sigma, push_sigma=args.push_sigma,
                             push_probability=args.push_probability, push_duration=args.push_duration,
                             push_sign=args.push_sign)
    walker = Walker(controller=ControllerOptions(torso_acceleration=args.torso_acceleration),
                    options=SimOptions(pinned=args.pinned))
    run = robustness_walks(walker.engine("compiled"), gains, model, args.walks, args.steps, args.seed,
                           options=walker.options, start=args.start, markov_cells=args.markov,
                           workers=args.workers, progress=None if args.json else say)
    if args.json:
        print(json.dumps(json_safe(run.summary()), indent=2, allow_nan=False))
        return EXIT_OK
    m = run.mfpt
    print(run.message)
    print(f"  failures: {', '.join(f'{k} {v}' for k, v in run.counts().items() if k != 'completed') or 'none'}")
    print(f"  hazard {m.hazard:.4g} per step; restricted mean over {m.horizon} steps {m.restricted_mean:.3g}; "
          f"constant hazard {'not rejected' if m.constant_hazard else 'REJECTED'} (p = {m.check_p:.3g})")
    if run.markov is not None:
        ch = run.markov.chain
        print(f"  Markov chain ({len(run.markov.mesh)} cells): MFPT {ch.mfpt_start:.3g} steps, lambda_2 "
              f"{ch.lambda2:.4f}, 1/(1 - lambda_2) = {ch.byl_tedrake_mfpt:.3g}")
    print(f"  {run.walks_per_second:.0f} walks/s ({args.workers} workers)")
    return EXIT_OK
