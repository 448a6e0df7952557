"""The ``workbench`` command line: a thin layer over the library.

Each subcommand lives beside the library code it drives: a module listed in ``COMMAND_MODULES`` provides
``add_cli(subparsers)``, which registers its parser and sets ``func`` to a function of the parsed arguments that
returns an exit status (the ``EXIT_*`` constants below).

User errors (a bad flag value, a missing or malformed input file, an unknown config key, an unreachable gait, an
unwritable destination) are one line on stderr, ``workbench: error: ...``, and exit status 2, so a script can tell
them from a walk that ran and ended in a failure status (3). ``--debug`` shows the traceback as well.
"""

from __future__ import annotations

import argparse
import importlib
import math
import sys
import traceback

from ._version import __version__

__all__ = ["main", "build_parser", "COMMAND_MODULES", "EXIT_OK", "EXIT_INTERNAL", "EXIT_USAGE", "EXIT_FAILED",
           "EXIT_INTERRUPTED", "positive_int", "bounded_int", "finite_float"]

#: Modules of ``workbench`` that each register subcommands with their ``add_cli(subparsers)``.
COMMAND_MODULES: tuple[str, ...] = ("config", "reproduce", "tune", "export", "bench", "notebook_run", "sweep",
                                    "stability_report")

#: Exit status: done; a walk completed.
EXIT_OK = 0
#: Exit status: a bug (Python's traceback is printed).
EXIT_INTERNAL = 1
#: Exit status: a usage or input error, found before the work where possible: one line on stderr.
EXIT_USAGE = 2
#: Exit status: the work ran and its verdict is a failure (a walk that fell, no gains found, a failed build).
EXIT_FAILED = 3
#: Exit status: interrupted (Ctrl-C).
EXIT_INTERRUPTED = 130

EPILOG = f"""exit status:
  {EXIT_OK}    done (a walk completed)
  {EXIT_USAGE}    usage or input error: a bad flag value, a missing or malformed gains/config file, an unknown
       config key, an unreachable gait, an unwritable --out; one line `workbench: error: ...` on stderr
       (--debug adds the traceback); existing outputs are left as they were
  {EXIT_FAILED}    the run finished but its verdict is a failure: the walk ended in a failure status (fell,
       lift_off, tripped, ...), the tuner found no gains, the exported C failed its golden test
  {EXIT_INTERRUPTED}  interrupted (Ctrl-C); outputs are as they were before the run
  {EXIT_INTERNAL}    anything else is a bug: the traceback is printed

--out: a folder (created if missing, files named inside it) for commands that write several files (simulate,
reproduce, export), an exact file name for those that write one (tune, bench); never a stem. A run's files are
published together when it succeeds, so an interrupted run leaves the previous outputs complete."""


class _Parser(argparse.ArgumentParser):
    """argparse with usage errors as one line (``workbench: error: ...``, exit 2) like every other user error."""

    def error(self, message: str):
        cmd = self.prog.removeprefix("workbench").strip()
        where = f"{cmd}: " if cmd else ""
        self.exit(EXIT_USAGE, f"workbench: error: {where}{message} (see `{self.prog} --help`)\n")


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1.

    Parameters
    ----------
    text : str
        The flag's value.

    Returns
    -------
    int
        The integer; otherwise ``argparse.ArgumentTypeError`` with the reason.
    """
    return bounded_int(1)(text)


def bounded_int(low: int, high: int | None = None):
    """argparse type: an integer in [low, high]; the message names the limit.

    Parameters
    ----------
    low : int
        Smallest value allowed.
    high : int, optional
        Largest value allowed (None: no limit).

    Returns
    -------
    callable
        ``parse(text) -> int``, raising ``argparse.ArgumentTypeError`` outside the range.

    Examples
    --------
    >>> bounded_int(1, 10)("7")
    7
    >>> bounded_int(1, 10)("70")
    Traceback (most recent call last):
    ...
    argparse.ArgumentTypeError: 70 must be an integer in 1..10
    """

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if value < low or (high is not None and value > high):
            limit = f">= {low}" if high is None else f"in {low}..{high}"
            raise argparse.ArgumentTypeError(f"{value} must be an integer {limit}")
        return value

    parse.__name__ = "integer"
    return parse


def finite_float(text: str) -> float:
    """argparse type: a finite number.

    Parameters
    ----------
    text : str
        The flag's value.

    Returns
    -------
    float
        The number; otherwise ``argparse.ArgumentTypeError`` (not a number, or inf, nan).
    """
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} must be finite")
    return value


def build_parser() -> argparse.ArgumentParser:
    """The ``workbench`` parser with every subcommand of ``COMMAND_MODULES`` registered.

    Returns
    -------
    argparse.ArgumentParser
        Its usage errors are one line ``workbench: error: ...`` and exit status ``EXIT_USAGE``.
    """
    parser = _Parser(
        prog="workbench", epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Sliding-mode walking control of a five-link underactuated planar biped (CasADi + Ipopt).")
    parser.add_argument("--version", action="version", version=f"workbench {__version__}")
    parser.add_argument("--debug", action="store_true", help="on an error, show the Python traceback too")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(f"workbench.{name}").add_cli(sub)
    for p in sub.choices.values():  # `workbench simulate --debug` too; SUPPRESS keeps a top-level --debug
        p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help=argparse.SUPPRESS)
    return parser


def _one_line(exc: BaseException) -> str:
    """The error as one line: an OSError as 'file: reason', a long message cut to its first line."""
    if isinstance(exc, OSError) and exc.strerror and exc.filename:
        text = f"{exc.filename}: {exc.strerror}"
    else:
        text = str(exc) or type(exc).__name__
    lines = text.strip().splitlines() or [type(exc).__name__]
    more = f" [{len(lines) - 1} more lines: rerun with --debug]" if len(lines) > 1 else ""
    return lines[0].strip() + more


def main(argv: list[str] | None = None) -> int:
    """Run one command, as ``workbench`` on the command line does.

    Parameters
    ----------
    argv : list of str, optional
        The arguments (default: ``sys.argv[1:]``).

    Returns
    -------
    int
        The exit status (``EXIT_*``, see ``EPILOG``); user errors are reported on stderr, not raised.

    Examples
    --------
    >>> main(["--version"])  # doctest: +ELLIPSIS
    workbench ...
    0
    """
    from .errors import WorkbenchError

    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version, usage errors: argparse has printed what it had to
        return exc.code if isinstance(exc.code, int) else EXIT_USAGE
    if not getattr(args, "func", None):
        parser.print_help()
        return EXIT_OK
    debug = getattr(args, "debug", False)
    try:
        return int(args.func(args) or EXIT_OK)
    except KeyboardInterrupt:
        if debug:
            traceback.print_exc()
        print("workbench: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except (WorkbenchError, OSError) as exc:  # OSError: a user's file (missing, unreadable, a folder, ...)
        if debug:
            traceback.print_exc()
        print(f"workbench: error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_USAGE


if __name__ == "__main__":
    sys.exit(main())
