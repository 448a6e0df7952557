"""No module over ``MAX_LINES`` lines unless its docstring says why it stays whole (argparse only in ``cli/``:
tests/test_architecture.py)."""

from __future__ import annotations

import ast
from pathlib import Path

import workbench

PACKAGE = Path(workbench.__file__).resolve().parent
#: A module longer than this says in its docstring why it should stay whole ("... stays whole ...").
MAX_LINES = 600


def _modules():
    return sorted(PACKAGE.rglob("*.py"))


def test_long_modules_say_why_they_stay_whole():
    offenders = []
    for path in _modules():
        text = path.read_text()
        n = text.count("\n")
        if n > MAX_LINES and "stays whole" not in (ast.get_docstring(ast.parse(text)) or ""):
            offenders.append(f"{path.relative_to(PACKAGE.parent)} ({n} lines)")
    assert not offenders, f"over {MAX_LINES} lines with no sentence saying why it stays whole: {offenders}"
