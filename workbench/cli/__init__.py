"""The ``workbench`` command line: the only place argparse lives, one module per command (``main.COMMAND_MODULES``).

The names below load on first use, so the console script (``cli.entry``) starts before argparse does."""

import importlib

#: Each public name and the module of ``workbench.cli`` that defines it.
_EXPORTS = {"main": "main", "build_parser": "main", "COMMAND_MODULES": "main", "EXIT_OK": "common",
            "EXIT_INTERNAL": "common", "EXIT_USAGE": "common", "EXIT_FAILED": "common", "EXIT_INTERRUPTED": "common",
            "positive_int": "common", "bounded_int": "common", "finite_float": "common"}

__all__ = ["main", "build_parser", "COMMAND_MODULES", "EXIT_OK", "EXIT_INTERNAL", "EXIT_USAGE", "EXIT_FAILED",
           "EXIT_INTERRUPTED", "positive_int", "bounded_int", "finite_float"]


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'workbench.cli' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"workbench.cli.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
