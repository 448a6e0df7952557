"""``workbench reproduce``: the paper's walks and figures into a results folder."""

from __future__ import annotations

import json

from workbench.model.control import SurfaceGains
from workbench.report import reproduce as report_reproduce
from workbench.report.reproduce import check_arguments, reproduce
from workbench.walk.walker import PushParams

__all__ = ["add_cli"]


def add_cli(sub) -> None:
    """Register ``workbench reproduce``.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The ``workbench`` parser's subcommands.
    """
    from workbench.cli.common import positive_int

    p = sub.add_parser("reproduce", help="run the paper's walks and write its figures and a summary",
                       description=report_reproduce.__doc__.splitlines()[0] + " The files are published into --out "
                       "as one set (MANIFEST.json lists them); other files in the folder are kept. Exit 0 if the "
                       "nominal walk completed, 3 if it ended in a failure status, 2 on a usage or input error.")
    p.add_argument("--out", default="results", metavar="DIR",
                   help="output folder, created if missing (default: results/)")
    p.add_argument("--steps", type=positive_int, default=120, help="steps of the nominal walk (default 120)")
    p.add_argument("--push-steps", type=positive_int, default=50,
                   help=f"steps of the push walk, at least {PushParams.paper().step + 1} (default 50)")
    p.add_argument("--no-bisect", action="store_true", help="skip the largest-recovered-push bisection")
    p.add_argument("--no-compare", action="store_true",
                   help="skip the tuned gain sets' comparison and the robustness correlation (about 6 minutes)")
    p.add_argument("--gains", help="gains JSON (SurfaceGains.to_dict format), e.g. from `workbench tune`")
    p.set_defaults(func=_run)


def _run(args) -> int:
    """Inputs and destination checked before any walking; exit 3 when the nominal walk did not complete."""
    from workbench.cli.common import EXIT_FAILED, EXIT_OK

    check_arguments(args.steps, args.push_steps, names=("--steps", "--push-steps"))
    gains = SurfaceGains.load(args.gains) if args.gains else None
    s = reproduce(args.out, args.steps, args.push_steps, bisect=not args.no_bisect, gains=gains,
                  compare=not args.no_compare)
    print(json.dumps({k: v for k, v in s.items() if k not in ("gains", "simulation", "comparison")}, indent=2,
                     default=float))
    return EXIT_OK if s["status"] == "completed" else EXIT_FAILED
