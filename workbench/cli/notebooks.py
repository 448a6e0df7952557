"""``workbench notebooks``: the notebooks executed headless, their figures published."""

from __future__ import annotations

import json

from workbench.report.notebooks import NOTEBOOKS, NotebookError, run_notebooks

__all__ = ["add_cli"]


def add_cli(sub) -> None:
    """Register ``workbench notebooks``.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The ``workbench`` command's sub-parsers.
    """
    p = sub.add_parser("notebooks", help="execute the notebooks headless and publish their figures",
                       description="Execute notebooks/*.py in reading order (headless, in a temporary folder) and "
                                   "publish their figures and timings.json into --out as one set. Needs the "
                                   "notebooks extra: pip install -e '.[notebooks]'.")
    p.add_argument("--out", default="results/notebooks", help="figures folder (default results/notebooks)")
    p.add_argument("--short", action="store_true", help="short mode (the tests' small grids and walks)")
    p.add_argument("names", nargs="*", metavar="NAME", help=f"notebooks to run (default: all: {', '.join(NOTEBOOKS)})")
    p.set_defaults(func=_run)


def _run(args) -> int:
    names = tuple(args.names) or NOTEBOOKS
    unknown = sorted(set(names) - set(NOTEBOOKS))
    if unknown:
        raise NotebookError(f"unknown notebook(s) {unknown}; known: {list(NOTEBOOKS)}")
    timings = run_notebooks(args.out, names, short=args.short)
    print(json.dumps(timings, indent=2))
    return 0
