"""``workbench animate``: a saved walk (``workbench simulate --out``, or any engine's ``WalkResult.save``) as a GIF or
an MP4."""

from __future__ import annotations

import argparse
from pathlib import Path

__all__ = ["add_cli", "step_range"]


def step_range(text: str) -> tuple[int, int]:
    """argparse type: ``FIRST-LAST`` (or one step ``K``), 1-based steps with FIRST <= LAST.

    Parameters
    ----------
    text : str
        The flag's value.

    Returns
    -------
    tuple of int
        (first, last); otherwise ``argparse.ArgumentTypeError`` with the reason.

    Examples
    --------
    >>> step_range("3-6"), step_range("4")
    ((3, 6), (4, 4))
    """
    parts = text.split("-")
    try:
        first, last = (int(parts[0]), int(parts[-1])) if len(parts) <= 2 else (0, 0)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not FIRST-LAST (two step numbers)") from None
    if not 1 <= first <= last:
        raise argparse.ArgumentTypeError(f"{text!r} must be FIRST-LAST with 1 <= FIRST <= LAST")
    return first, last


def add_cli(sub) -> None:
    """Register ``workbench animate``.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The ``workbench`` parser's subcommands.
    """
    from workbench.cli.common import finite_float

    p = sub.add_parser("animate", help="animate a saved walk into a GIF or an MP4",
                       description="Draw a walk saved by `workbench simulate --out` (its walk.npz, or the .json "
                                   "beside it) as a stick figure over time: the stance foot, the ground, the ground "
                                   "force, the push while it acts, the time and step. A .gif is written with Pillow, "
                                   "an .mp4 with ffmpeg. Exit 0 when written, 2 on a usage or input error.")
    p.add_argument("walk", metavar="WALK", help="the saved walk (WALK.npz with its WALK.json)")
    p.add_argument("--out", metavar="FILE", help="the animation, .gif or .mp4 (default: WALK with .gif)")
    p.add_argument("--fps", type=finite_float, default=25.0, help="frames per second of the video (default 25)")
    p.add_argument("--speed", type=finite_float,
                   help="walk seconds per video second (default 1, real time; 0.25 is slow motion)")
    p.add_argument("--every", type=finite_float, metavar="S",
                   help="walk seconds between frames (default speed / fps); give --speed or --every, not both")
    p.add_argument("--steps", type=step_range, metavar="FIRST-LAST", help="the steps drawn (default: all)")
    p.add_argument("--dpi", type=finite_float, default=100.0, help="pixels per inch (default 100: 720 x 360)")
    p.set_defaults(func=_run)


def _run(args) -> int:
    """Every input checked before the drawing: the output's format and tool, the destination, the walk."""
    from workbench.cli.common import EXIT_OK
    from workbench.core.errors import ParameterError
    from workbench.core.fileio import check_writable_file
    from workbench.plots.animate import animate_walk, output_format
    from workbench.walk.results import WalkResult

    if args.speed is not None and args.every is not None:
        raise ParameterError(f"give --speed or --every, not both (got --speed {args.speed:g}, --every {args.every:g})")
    out = Path(args.out) if args.out else Path(args.walk).with_suffix(".gif")
    output_format(out)
    check_writable_file(out)
    result = WalkResult.load(args.walk)

    def progress(p):
        print(f"  {p}", flush=True)

    animate_walk(result, out, fps=args.fps, speed=args.speed, every=args.every, steps=args.steps, dpi=args.dpi,
                 progress=progress)
    return EXIT_OK
