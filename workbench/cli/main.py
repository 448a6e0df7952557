"""The ``workbench`` command: the parser of every command module, and one run with its exit status."""

from __future__ import annotations

import argparse
import importlib
import signal
import sys
import traceback

from workbench._version import __version__
from workbench.cli.common import EPILOG, EXIT_INTERRUPTED, EXIT_OK, EXIT_USAGE, Parser

__all__ = ["main", "build_parser", "COMMAND_MODULES"]

#: The command modules of ``workbench.cli``: each registers its subcommand with ``add_cli(subparsers)``.
COMMAND_MODULES: tuple[str, ...] = ("simulate", "reproduce", "tune", "export", "bench", "notebooks", "sweep",
                                    "stability", "robustness", "mujoco", "animate")


def build_parser() -> argparse.ArgumentParser:
    """The ``workbench`` parser with every subcommand of ``COMMAND_MODULES`` registered.

    Returns
    -------
    argparse.ArgumentParser
        Its usage errors are one line ``workbench: error: ...`` and exit status ``EXIT_USAGE``.
    """
    parser = Parser(
        prog="workbench", epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Sliding-mode walking control of a five-link underactuated planar biped (CasADi + Ipopt).")
    parser.add_argument("--version", action="version", version=f"workbench {__version__}")
    parser.add_argument("--debug", action="store_true", help="on an error, show the Python traceback too")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(f"workbench.cli.{name}").add_cli(sub)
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
    signal.signal(signal.SIGINT, signal.default_int_handler)  # cli.entry's start-up handler hands over here
    try:  # a Ctrl-C at any moment from here on, the imports of every command module included, is one line
        return _run(argv)
    except KeyboardInterrupt:
        _ignore_further_interrupts()
        print("workbench: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


def _ignore_further_interrupts() -> None:
    """On the way out after a Ctrl-C, a second interrupt (another Ctrl-C, or one a library raises again) must not
    turn the one line and exit 130 into a traceback or a death by SIGINT."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _run(argv: list[str] | None) -> int:
    from workbench.core.errors import WorkbenchError

    parser = build_parser()  # imports every command module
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
        _ignore_further_interrupts()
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
