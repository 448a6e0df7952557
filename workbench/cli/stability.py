"""``workbench stability``: every stability figure of a gain set."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from workbench.analysis.stability_report import gain_set_report, report_lines
from workbench.core.fileio import json_safe
from workbench.model.control import SurfaceGains

__all__ = ["add_cli"]


def add_cli(subparsers) -> None:
    """Register ``workbench stability``.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        The ``workbench`` parser's subcommands.
    """
    from workbench.cli.common import DefaultsHelpFormatter, bounded_int

    p = subparsers.add_parser(
        "stability", help="frozen-time margin, exact Floquet multipliers, GSN, walk and largest push of a gain set",
        formatter_class=DefaultsHelpFormatter,
        description="Every stability figure of one gain set: the frozen-time Hurwitz margin along the reference and "
                    "the walk, the walking cycle's exact Floquet multipliers and spectral radius, the gait "
                    "sensitivity norm, the walk's outcome, and the largest recovered push pinned and as a point "
                    "foot. Exit 0, or 3 if the walk fails.")
    p.add_argument("--gains", type=Path, default=None, metavar="FILE",
                   help="gains JSON (SurfaceGains.to_dict format, e.g. from `workbench tune`); default the paper's")
    p.add_argument("--steps", type=bounded_int(1, 100_000), default=120, help="steps of the walk")
    p.add_argument("--no-push", action="store_true", help="skip the push bisection (about 30 walks)")
    p.add_argument("--json", action="store_true", help="print the figures as JSON (for scripts)")
    p.set_defaults(func=_run_cli)


def _run_cli(args) -> int:
    from workbench.cli.common import EXIT_FAILED, EXIT_OK

    gains = SurfaceGains.load(args.gains) if args.gains else SurfaceGains.paper()
    report = gain_set_report(gains, steps=args.steps, pushes=not args.no_push,
                             progress=None if args.json else lambda m: print(f"  {m}", file=sys.stderr, flush=True))
    if args.json:  # strict JSON: an unstable cycle's infinite GSN is null
        print(json.dumps(json_safe(report), indent=2, allow_nan=False))
    else:
        print("\n".join(report_lines(report)))
    return EXIT_OK if report["walk"]["success"] else EXIT_FAILED
