"""``workbench tune``: the orbital, robust or frozen-time tuner, then a check of its gains."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from workbench.tune.frozen import tune
from workbench.tune.options import TuneOptions

__all__ = ["add_cli"]

#: Steps walked after the push when the robust tuner's claim is checked (push_check's rule of return to the cycle).
_CLAIM_SETTLE_STEPS = 20


def add_cli(subparsers) -> None:
    """Register ``workbench tune``.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        The ``workbench`` parser's subcommands.
    """
    from workbench.cli.common import DefaultsHelpFormatter, bounded_int, finite_float, positive_int

    p = subparsers.add_parser(
        "tune", help="search surface gains with Ipopt: a stable walkable cycle (orbital) or the frozen-time margin",
        formatter_class=DefaultsHelpFormatter,
        description="Search the surface gains with Ipopt and write them to the file --out. --criterion orbital "
                    "(the default) minimises the walking cycle's spectral radius (or its gait sensitivity norm) "
                    "subject to ground-force, friction, torque and det M limits along the whole cycle, and walks "
                    "120 steps with the result; --criterion robust tunes all 21 gains for the largest torso push "
                    "that every scenario (pushes at several onsets and both signs, plants off the model, ground "
                    "steps) survives within those limits, then verifies the result with independent instruments "
                    "(the 120-step walk, the 700 N m push at 18 onsets, 1,000 plants at +-30 %%, the MFPT on rough "
                    "ground); --criterion frozen maximises the paper's minimum frozen-time Hurwitz margin "
                    "(section 5), which does not predict walking for this robot. Exit 0 on success, 3 if no start "
                    "succeeded or the verification contradicts the tuner, 2 on a usage error (checked before the "
                    "search).")
    p.add_argument("--criterion", choices=("orbital", "robust", "frozen"), default="orbital",
                   help="orbital: the cycle's Floquet multipliers; robust: the largest push every scenario "
                        "survives; frozen: the paper's frozen-time margin")
    p.add_argument("--starts", type=positive_int, default=None,
                   help="number of starts (the paper's gains, then random; default 4, robust 2)")
    p.add_argument("--seed", type=int, default=0, help="seed of the random starts")
    p.add_argument("--out", type=Path, default=Path("gains.json"), metavar="FILE",
                   help="gains JSON written to exactly this file name (not a folder)")
    p.add_argument("--no-same-sign", action="store_true", help="drop the lam0_i alpha0_i >= 0 constraint")
    p.add_argument("--det-min", type=finite_float, default=0.5,
                   help="bound |det M| >= this along the cycle / over the gait (<0: off)")
    o = p.add_argument_group("orbital criterion")
    o.add_argument("--objective", choices=("radius", "gsn", "smoothed_radius"), default="radius",
                   help="minimise the spectral radius, the gait sensitivity norm, or the smoothed radius")
    o.add_argument("--grf-min", type=finite_float, default=None,
                   help="stance foot F_y >= this along the cycle / every scenario (N; default 100 orbital, 50 robust)")
    o.add_argument("--mu", type=finite_float, default=0.6, help="|F_x| <= mu F_y along the cycle")
    o.add_argument("--torque-max", type=finite_float, default=600.0, help="|tau_i| <= this along the cycle (N m)")
    o.add_argument("--max-iter", type=positive_int, default=None,
                   help="Ipopt iterations per start (orbital, default 60) or per solve (robust, default 15)")
    o.add_argument("--workers", type=positive_int, default=None, help="processes for the starts (default: cores)")
    o.add_argument("--no-verify", action="store_true", help="skip the check of the result")
    r = p.add_argument_group("robust criterion")
    r.add_argument("--torso-acceleration", choices=("model", "measured"), default="model",
                   help="eq 26's torso acceleration: eq 25's prediction on the model, or the plant's measured one")
    r.add_argument("--plants", type=bounded_int(0, 1000), default=4, help="plant scenarios (0: none)")
    r.add_argument("--spread", type=finite_float, default=0.3, help="the plant scenarios' spread (+-)")
    r.add_argument("--stages", type=bounded_int(1, 20), default=3, help="stages of the plants' spread")
    r.add_argument("--onsets", type=_onsets, default=None, metavar="T,T,...",
                   help="push onsets in the step (s; default 0,0.1,0.2,0.3,0.4), each pushed both ways")
    r.add_argument("--push-max", type=finite_float, default=2000.0, help="upper bound of the push P (N m)")
    r.add_argument("--max-radius", type=finite_float, default=0.5, help="the nominal cycle's spectral radius <= this")
    r.add_argument("--surface-only", action="store_true",
                   help="tune the 12 surface parameters only (keep eta, phi and F0 of the paper's set)")
    r.add_argument("--study", type=Path, default=None, metavar="DIR",
                   help="also verify the paper's, the radius- and GSN-tuned sets (results/summary.json) and write "
                        "the comparison, the targets and the frontier figures into DIR (results/robust_tune)")
    r.add_argument("--scale", choices=("full", "quick"), default="full",
                   help="the verification's size (quick: a few onsets, 100 plants, 200 walks)")
    r.add_argument("--redraw", action="store_true",
                   help="with --study: render DIR's README and targets figure again from its summary.json (no tune, "
                        "no walk)")
    f = p.add_argument_group("frozen criterion")
    f.add_argument("--samples", type=positive_int, default=200, help="gait samples N in the NLP")
    f.add_argument("--verify", action="store_true", help="simulate 120 steps with the tuned gains")
    p.set_defaults(func=_run_cli)


def _onsets(text: str) -> tuple:
    """``--onsets``: comma-separated times (s)."""
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a comma-separated list of times in seconds") from None
    if not values or not all(v == v and 0 <= v < 10 for v in values):
        raise argparse.ArgumentTypeError(f"{text!r}: each onset must be in [0, 10) s")
    return values


def _run_cli(args) -> int:
    """The destination is checked before Ipopt runs; the gains file is written atomically."""
    from workbench.cli.common import EXIT_FAILED, EXIT_OK
    from workbench.core.errors import ParameterError
    from workbench.core.fileio import atomic_write_json, check_writable_file

    if args.criterion != "robust":
        given = [f for f, v in (("--study", args.study), ("--redraw", args.redraw), ("--onsets", args.onsets),
                                ("--surface-only", args.surface_only)) if v]
        if given:
            raise ParameterError(f"{', '.join(given)}: only with --criterion robust (this is {args.criterion})")
    if args.redraw:  # no tune, no gains written: --out is not needed
        return _run_robust(args, None, None, None)
    out = check_writable_file(args.out)
    det_min = None if args.det_min < 0 else args.det_min
    say = lambda p: print(p, file=sys.stderr, flush=True)  # noqa: E731
    if args.criterion == "robust":
        return _run_robust(args, out, det_min, say)
    if args.criterion == "orbital":
        from workbench.tune.orbital import OrbitalOptions, tune_orbital

        opts = OrbitalOptions(objective=args.objective, grf_min=100.0 if args.grf_min is None else args.grf_min,
                              mu=args.mu, torque_max=args.torque_max, det_M_min=det_min or 0.0, starts=args.starts or 4,
                              seed=args.seed, max_iter=args.max_iter or 60, same_sign=not args.no_same_sign)
        res = tune_orbital(opts, progress=say, workers=args.workers)
        print(res.report())
        verify = not args.no_verify
    else:
        opts = TuneOptions(samples=args.samples, starts=args.starts or 4, seed=args.seed,
                           same_sign=not args.no_same_sign, det_M_min=det_min)
        res = tune(options=opts, progress=say)
        print(res.report())
        verify = args.verify
    if not res.success:
        return EXIT_FAILED
    atomic_write_json(out, res.gains.to_dict())
    print(f"gains written to {out}")
    if verify:
        from workbench.walk.walker import simulate

        walk = simulate(steps=120, gains=res.gains)
        print(f"verify: walk {walk.status}: {walk.message} (success {walk.success})")
        summary = walk.summary()
        print(json.dumps(summary, indent=2))
        if args.criterion == "orbital" and walk.success:
            # the search held the limits on a 5 ms / 0.5 ms grid; the walk samples every 1 ms / 0.1 ms
            print(f"limits over the 120 steps: peak |tau| {max(summary['peak_torque_Nm']):.1f} N m (<= "
                  f"{args.torque_max:g}), min F_y {summary['min_grf_vertical_N']:.1f} N (>= "
                  f"{100.0 if args.grf_min is None else args.grf_min:g}), "
                  f"friction needed {summary['required_friction']:.3f} (<= {args.mu:g})")
        return EXIT_OK if walk.success else EXIT_FAILED
    return EXIT_OK


def _run_robust(args, out: Path, det_min, say) -> int:
    """``--criterion robust``: tune, write the gains, verify them (``analysis.verify``) and check the tuner's claim
    (its push recovered at its onsets within its limits, the 120-step walk within them), write the verification
    beside the gains (``<out>.verify.json``) and, with ``--study``, the comparison folder."""
    from workbench.analysis.push_limits import push_check
    from workbench.analysis.verify import verify_gains
    from workbench.cli.common import EXIT_FAILED, EXIT_OK
    from workbench.core.errors import ParameterError
    from workbench.core.fileio import atomic_write_json, check_writable_file, json_safe
    from workbench.model.control import ControllerOptions
    from workbench.tune.robust import RobustOptions, tune_robust
    from workbench.walk.limits import Limits
    from workbench.walk.walker import Walker

    if args.redraw:
        if args.study is None:
            raise ParameterError("--redraw needs --study DIR: the folder whose summary.json is rendered again")
        from workbench.report.robust_study import redraw

        redraw(args.study)
        print(f"{args.study}: README.md and targets.png rendered again from summary.json")
        return EXIT_OK
    controller = ControllerOptions(torso_acceleration=args.torso_acceleration)
    extra = {} if args.onsets is None else {"onsets": args.onsets}
    opts = RobustOptions(grf_min=50.0 if args.grf_min is None else args.grf_min, mu=args.mu,
                         torque_max=args.torque_max, det_M_min=det_min or 0.0, starts=args.starts or 2, seed=args.seed,
                         max_iter=args.max_iter or 15, same_sign=not args.no_same_sign, plants=args.plants,
                         plant_spread=args.spread, stages=args.stages, push_max=args.push_max,
                         max_radius=args.max_radius, variables="surface" if args.surface_only else "all", **extra)
    report_path = check_writable_file(out.with_name(out.name + ".verify.json"), "the verification file")
    if args.study is not None:  # checked before the search, not after it
        from workbench.core.fileio import check_writable_dir

        if args.no_verify:
            raise ParameterError("--study needs the verification: drop --no-verify")
        check_writable_dir(args.study, "--study")
    walker = Walker(controller=controller)
    res = tune_robust(opts, walker, progress=say, workers=args.workers)
    print(res.report())
    if not res.success:
        return EXIT_FAILED
    atomic_write_json(out, res.gains.to_dict())
    print(f"gains written to {out}")
    if args.no_verify:
        return EXIT_OK
    tuned = Limits(grf_min=opts.grf_min, mu=opts.mu, torque_max=opts.torque_max)
    # 20 steps to return to the cycle: the tuner holds the limits and bounds the cycle's radius (0.5 ** 20 ~ 1e-6),
    # it does not ask for a return within 10 steps (a push of 400 N m left the torso 0.05 deg off after 10 steps and
    # back after 14)
    claim = push_check(walker, res.gains, onsets=opts.onsets, signs=opts.signs, torque=res.push_Nm,
                       duration=opts.push_duration, limits=tuned, settle_steps=_CLAIM_SETTLE_STEPS, progress=say)
    print(f"the tuner's claim, walked: {claim.message}")
    v = verify_gains(res.gains, controller, limits=Limits(mu=opts.mu, torque_max=opts.torque_max),
                     scale=args.scale, progress=say)
    print(v.report())
    atomic_write_json(report_path, json_safe({"tune": res.summary(), "claim": claim.summary(),
                                              "verification": v.summary()}))
    print(f"verification written to {report_path}")
    if args.study is not None:
        from workbench.report.robust_study import robust_study

        robust_study(args.study, robust=v, tune_record=res.summary(), controller=controller, scale=args.scale,
                     progress=say, limits=Limits(mu=opts.mu, torque_max=opts.torque_max))
        print(f"study written to {args.study}")
    walk_ok = v.targets["nominal_walk"]["met"]
    return EXIT_OK if claim.success and walk_ok else EXIT_FAILED
