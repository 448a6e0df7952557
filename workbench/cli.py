"""The ``workbench`` command line: a thin layer over the library.

Each subcommand lives beside the library code it drives: a module listed in ``COMMAND_MODULES`` provides
``add_cli(subparsers)``, which registers its parser and sets ``func`` to a function of the parsed arguments.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from ._version import __version__

__all__ = ["main", "COMMAND_MODULES"]

COMMAND_MODULES: tuple[str, ...] = ("config", "reproduce", "tune", "export", "bench")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="workbench",
        description="Sliding-mode walking control of a five-link underactuated planar biped (CasADi + Ipopt).")
    parser.add_argument("--version", action="version", version=f"workbench {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(f"workbench.{name}").add_cli(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
