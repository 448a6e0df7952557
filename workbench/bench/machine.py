"""The machine a benchmark ran on: processor, cores, load, versions, the BLAS kernel; recorded beside every figure."""

from __future__ import annotations

import os
import platform
from pathlib import Path

import casadi as ca
import numpy as np

from workbench._version import __version__
from workbench.codegen.cache import find_compiler

__all__ = ["machine_info"]


def machine_info() -> dict:
    """Where the figures were measured.

    Returns
    -------
    dict
        ``platform``, ``machine``, ``processor``, ``cpus``, ``python``, ``numpy``, ``casadi``, ``workbench``,
        ``compiler`` and (where /proc/cpuinfo says) ``cpu_model``.
    """

    info = {"platform": platform.platform(), "machine": platform.machine(), "processor": platform.processor(),
            "cpus": os.cpu_count(), "python": platform.python_version(), "numpy": np.__version__,
            "casadi": ca.__version__, "workbench": __version__}
    try:
        info["compiler"] = str(find_compiler())
    except Exception as err:  # noqa: BLE001 - report, do not fail the benchmark
        info["compiler"] = f"none ({err})"
    try:
        info["cpu_model"] = Path("/proc/cpuinfo").read_text().split("model name")[1].split("\n")[0].strip(" :\t")
    except (OSError, IndexError):
        pass
    return info
