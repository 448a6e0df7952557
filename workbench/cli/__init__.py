"""The ``workbench`` command line: the only place argparse lives, one module per command (``main.COMMAND_MODULES``)."""

from workbench.cli.common import (
    EXIT_FAILED,
    EXIT_INTERNAL,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_USAGE,
    bounded_int,
    finite_float,
    positive_int,
)
from workbench.cli.main import COMMAND_MODULES, build_parser, main

__all__ = ["main", "build_parser", "COMMAND_MODULES", "EXIT_OK", "EXIT_INTERNAL", "EXIT_USAGE", "EXIT_FAILED",
           "EXIT_INTERRUPTED", "positive_int", "bounded_int", "finite_float"]
