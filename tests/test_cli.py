"""The command line: `workbench --help` and `--version` (as `python -m workbench` and the console script)."""

from __future__ import annotations

import shutil
import subprocess
import sys

import pytest

import workbench as wb
from workbench.cli import main


def _run(*args: str, exe: list[str] | None = None) -> subprocess.CompletedProcess:
    cmd = (exe or [sys.executable, "-m", "workbench"]) + list(args)
    return subprocess.run(cmd, capture_output=True, text=True, timeout=60)


def test_help():
    r = _run("--help")
    assert r.returncode == 0, f"`python -m workbench --help` exited {r.returncode}: {r.stderr}"
    assert "usage: workbench" in r.stdout and "--version" in r.stdout, f"help text: {r.stdout!r}"


def test_version():
    r = _run("--version")
    assert r.returncode == 0, f"`python -m workbench --version` exited {r.returncode}: {r.stderr}"
    assert r.stdout.strip() == f"workbench {wb.__version__}", f"version text: {r.stdout!r}"


def test_no_arguments_prints_help(capsys):
    assert main([]) == 0
    assert "usage: workbench" in capsys.readouterr().out


def test_unknown_option_is_an_error():
    r = _run("--no-such-option")
    assert r.returncode == 2 and "unrecognized arguments" in r.stderr, f"exit {r.returncode}: {r.stderr!r}"


@pytest.mark.skipif(shutil.which("workbench") is None, reason="console script not on PATH")
def test_console_script():
    r = _run("--version", exe=[shutil.which("workbench")])
    assert r.returncode == 0 and wb.__version__ in r.stdout, f"console script: {r.returncode} {r.stderr}"
