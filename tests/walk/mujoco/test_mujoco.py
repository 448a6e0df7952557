"""The sub-package imports without ``mujoco``; asking for it without the package is one error naming the extra."""

from __future__ import annotations

import subprocess
import sys


def test_import_workbench_does_not_import_mujoco():
    code = ("import sys, workbench, workbench.walk.mujoco.loop, workbench.cli.main; "
            "workbench.cli.main.build_parser(); print('mujoco' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_without_the_package_the_error_names_the_extra():
    code = ("import sys; sys.modules['mujoco'] = None\n"
            "from workbench.walk.mujoco import MujocoUnavailable, require_mujoco\n"
            "try:\n    require_mujoco()\nexcept MujocoUnavailable as e:\n    print(e)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert "pip install -e '.[mujoco]'" in out.stdout
