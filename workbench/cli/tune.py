"""``workbench tune``: the orbital or frozen-time tuner, then a walk of its gains."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from workbench.tune.frozen import tune
from workbench.tune.options import TuneOptions

__all__ = ["add_cli"]


def add_cli(subparsers) -> None:
    """Register ``workbench tune``.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        The ``workbench`` parser's subcommands.
    """
    from workbench.cli.common import finite_float, positive_int

    p = subparsers.add_parser(
        "tune", help="search surface gains with Ipopt: a stable walkable cycle (orbital) or the frozen-time margin",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
        description="Search the surface gains with Ipopt and write them to the file --out. --criterion orbital "
                    "(the default) minimises the walking cycle's spectral radius (or its gait sensitivity norm) "
                    "subject to ground-force, friction, torque and det M limits along the whole cycle, and walks "
                    "120 steps with the result; --criterion frozen maximises the paper's minimum frozen-time "
                    "Hurwitz margin (section 5), which does not predict walking for this robot. Exit 0 on "
                    "success, 3 if no start succeeded or the verifying walk failed, 2 on a usage error (checked "
                    "before the search).")
    p.add_argument("--criterion", choices=("orbital", "frozen"), default="orbital",
                   help="orbital: the cycle's Floquet multipliers; frozen: the paper's frozen-time margin")
    p.add_argument("--starts", type=positive_int, default=4, help="number of starts (the paper's gains, then random)")
    p.add_argument("--seed", type=int, default=0, help="seed of the random starts")
    p.add_argument("--out", type=Path, default=Path("gains.json"), metavar="FILE",
                   help="gains JSON written to exactly this file name (not a folder)")
    p.add_argument("--no-same-sign", action="store_true", help="drop the lam0_i alpha0_i >= 0 constraint")
    p.add_argument("--det-min", type=finite_float, default=0.5,
                   help="bound |det M| >= this along the cycle / over the gait (<0: off)")
    o = p.add_argument_group("orbital criterion")
    o.add_argument("--objective", choices=("radius", "gsn", "smoothed_radius"), default="radius",
                   help="minimise the spectral radius, the gait sensitivity norm, or the smoothed radius")
    o.add_argument("--grf-min", type=finite_float, default=100.0, help="stance foot F_y >= this along the cycle (N)")
    o.add_argument("--mu", type=finite_float, default=0.6, help="|F_x| <= mu F_y along the cycle")
    o.add_argument("--torque-max", type=finite_float, default=600.0, help="|tau_i| <= this along the cycle (N m)")
    o.add_argument("--max-iter", type=positive_int, default=60, help="Ipopt iterations per start")
    o.add_argument("--workers", type=positive_int, default=None, help="processes for the starts (default: cores)")
    o.add_argument("--no-verify", action="store_true", help="skip the 120-step walk of the result")
    f = p.add_argument_group("frozen criterion")
    f.add_argument("--samples", type=positive_int, default=200, help="gait samples N in the NLP")
    f.add_argument("--verify", action="store_true", help="simulate 120 steps with the tuned gains")
    p.set_defaults(func=_run_cli)


def _run_cli(args) -> int:
    """The destination is checked before Ipopt runs; the gains file is written atomically."""
    from workbench.cli.common import EXIT_FAILED, EXIT_OK
    from workbench.core.fileio import atomic_write_json, check_writable_file

    out = check_writable_file(args.out)
    det_min = None if args.det_min < 0 else args.det_min
    say = lambda p: print(p, file=sys.stderr, flush=True)  # noqa: E731
    if args.criterion == "orbital":
        from workbench.tune.orbital import OrbitalOptions, tune_orbital

        opts = OrbitalOptions(objective=args.objective, grf_min=args.grf_min, mu=args.mu, torque_max=args.torque_max,
                              det_M_min=det_min or 0.0, starts=args.starts, seed=args.seed, max_iter=args.max_iter,
                              same_sign=not args.no_same_sign)
        res = tune_orbital(opts, progress=say, workers=args.workers)
        print(res.report())
        verify = not args.no_verify
    else:
        opts = TuneOptions(samples=args.samples, starts=args.starts, seed=args.seed, same_sign=not args.no_same_sign,
                           det_M_min=det_min)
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
                  f"{args.torque_max:g}), min F_y {summary['min_grf_vertical_N']:.1f} N (>= {args.grf_min:g}), "
                  f"friction needed {summary['required_friction']:.3f} (<= {args.mu:g})")
        return EXIT_OK if walk.success else EXIT_FAILED
    return EXIT_OK
