"""The controller on a physics engine: the biped as a MuJoCo model (``mjcf``), MuJoCo's state in the workbench's
coordinates (``state``), and the sampled sliding-mode law in the loop (``loop``).

The ``mujoco`` package (the ``mujoco`` extra: ``pip install -e '.[mujoco]'``) is imported only inside the functions
that need it, through :func:`require_mujoco`, so ``import workbench`` works without it. Before that first import it
sets ``MUJOCO_GL=egl`` unless the user chose a back end: the workbench renders only offscreen (``video``), and MuJoCo
reads the variable once, on import.
"""

from __future__ import annotations

import os

from workbench.core.errors import WorkbenchError

__all__ = ["MujocoUnavailable", "require_mujoco", "INSTALL_HINT"]

#: How to install the extra.
INSTALL_HINT = "pip install -e '.[mujoco]'"


class MujocoUnavailable(WorkbenchError, ImportError):
    """The ``mujoco`` package is not installed (or cannot be imported)."""


def require_mujoco():
    """The ``mujoco`` module, imported on first use.

    ``MUJOCO_GL`` is set to ``egl`` first unless it is set (it takes effect only if ``mujoco`` was not imported
    before).

    Returns
    -------
    module
        ``mujoco``.

    Raises
    ------
    MujocoUnavailable
        It cannot be imported; the message names the install command.
    """
    os.environ.setdefault("MUJOCO_GL", "egl")
    try:
        import mujoco
    except ImportError as exc:
        raise MujocoUnavailable(f"the MuJoCo engine needs the `mujoco` package ({exc}): {INSTALL_HINT}") from None
    return mujoco
