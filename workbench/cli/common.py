"""What every command of ``workbench`` shares: the exit statuses, the one-line usage errors, the flag types.

Each command is a module of ``workbench.cli`` (``cli.main.COMMAND_MODULES``) with ``add_cli(subparsers)``, which
registers its parser and sets ``func`` to a function of the parsed arguments that returns an exit status (the
``EXIT_*`` constants below). argparse lives in this package and nowhere else in the library.

User errors (a bad flag value, a missing or malformed input file, an unknown config key, an unreachable gait, an
unwritable destination) are one line on stderr, ``workbench: error: ...``, and exit status 2, so a script can tell
them from a walk that ran and ended in a failure status (3). ``--debug`` shows the traceback as well.
"""

from __future__ import annotations

import argparse
import math

__all__ = ["EXIT_OK", "EXIT_INTERNAL", "EXIT_USAGE", "EXIT_FAILED", "EXIT_INTERRUPTED", "EPILOG",
           "Parser", "DefaultsHelpFormatter", "positive_int", "bounded_int", "finite_float"]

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

#: The ``workbench --help`` epilog: the exit statuses and what --out means.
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


class DefaultsHelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """argparse's defaults in the help, except a default of None: a flag whose default depends on another (the
    tuner's criterion) says so in its own words, not "(default: None)"."""

    def _get_help_string(self, action):
        if action.default is None:
            return action.help
        return super()._get_help_string(action)


class Parser(argparse.ArgumentParser):
    """argparse with usage errors as one line (``workbench: error: ...``, exit 2) like every other user error."""

    def error(self, message: str):
        """Print the usage error as one line and exit with ``EXIT_USAGE``.

        Parameters
        ----------
        message : str
            argparse's reason.
        """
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
