"""The README's examples run as written.

Its fenced ``python`` blocks are plain code (no ``>>>`` prompts), so they are executed in order in one namespace, as
a reader pasting them one after the other would, in a fresh temporary working folder; their ``toml`` blocks are walk
configurations and must load with ``workbench.walk.config.load_config``. The whole README takes about a second (the
compiled walk is cached), so nothing is shortened.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"
_FENCE = re.compile(r"^```(\w+)[^\n]*\n(.*?)^```[ \t]*$", re.S | re.M)


def _blocks(language: str) -> list[tuple[int, str]]:
    """(line number, code) of each fenced block of ``language`` in the README, in order."""
    text = README.read_text()
    return [(text.count("\n", 0, m.start()) + 1, m.group(2)) for m in _FENCE.finditer(text) if m.group(1) == language]


def test_readme_has_python_examples():
    assert _blocks("python"), "README.md has no ```python block: this file would test nothing"


def test_readme_python_blocks_run_in_order(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    namespace: dict = {"__name__": "__readme__"}
    for lineno, code in _blocks("python"):
        exec(compile(code, f"README.md (block at line {lineno})", "exec"), namespace)
    printed = capsys.readouterr().out
    assert printed.strip(), "the README's examples print what they show"
    # what the README says of its own examples
    from workbench.core.verdict import STATUSES

    walk = namespace.get("walk")
    if walk is not None:
        assert walk.status == "completed", walk.message
    for name in ("walk", "pushed"):
        if name in namespace:
            assert namespace[name].status in STATUSES


@pytest.mark.parametrize("lineno, text", _blocks("toml") or [pytest.param(0, "", marks=pytest.mark.skip("no toml"))])
def test_readme_toml_blocks_are_valid_configs(lineno, text, tmp_path):
    from workbench.walk.config import load_config

    path = tmp_path / "walk.toml"
    path.write_text(text)
    cfg = load_config(path)  # raises ConfigError / ParameterError naming the key
    assert isinstance(cfg["steps"], int), f"README.md line {lineno}"
