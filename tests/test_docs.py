"""The documentation follows the code: the notes name only files that exist, the verdict page names every status and
detail, and nothing points readers at files they do not have (that every module has an API page and a line in
docs/architecture.md is checked by tests/test_architecture.py).

The Sphinx build itself (``python -m sphinx -W --keep-going -b html docs docs/_build/html``) is a step of
``.ci/run``; these checks are the cheap part of it, run with the tests."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

import workbench
from workbench.core.verdict import DETAILS, STATUSES

ROOT = Path(workbench.__file__).resolve().parent.parent
DOCS = ROOT / "docs"
#: The notes whose every file path must exist (docs/architecture.md also lists modules that are about to land).
NOTES = ["conventions.md", "verdicts.md", "orbit.md"]
#: A file path as the notes write it, in backticks or as a link target: under a folder of the repository.
_PATH = re.compile(r"(?<![\w/.])((?:workbench|tests|docs|results|notebooks|sweeps)/[\w./-]*\w)")


@pytest.mark.parametrize("note", NOTES)
def test_every_path_a_note_names_exists(note):
    text = (DOCS / note).read_text()
    paths = set(_PATH.findall(text))
    assert paths, f"docs/{note}: no file paths found (is the pattern still right?)"
    missing = sorted(p for p in paths if not (ROOT / p).exists())
    assert not missing, f"docs/{note} names files that do not exist: {missing}"
    links = re.findall(r"\]\(([^)#\s]+\.md)(?:#[^)]*)?\)", text)
    broken = sorted(link for link in links if not (DOCS / link).exists())
    assert not broken, f"docs/{note} links to pages that do not exist: {broken}"


def test_the_verdict_page_names_every_status_and_detail():
    text = (DOCS / "verdicts.md").read_text()
    named = set(re.findall(r"`(\w+)`", text))
    missing = sorted(k for k in [*STATUSES, *DETAILS] if k not in named)
    assert not missing, f"docs/verdicts.md does not name these keys of workbench.core.verdict: {missing}"


def test_no_pointer_to_a_folder_users_do_not_have():
    folder = "shared" + "/"  # written so that this file does not match itself
    found = []
    for path in sorted(ROOT.rglob("*")):
        if path.suffix not in {".py", ".md", ".rst", ".toml", ".c", ".h"} or not path.is_file():
            continue
        rel = path.relative_to(ROOT)
        if rel.parts[0].startswith(".") or rel.parts[0] == "build" or "_build" in rel.parts:
            continue
        for i, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
            if re.search(r"(?<![\w-])" + folder, line):
                found.append(f"{rel}:{i}: {line.strip()}")
    assert not found, "pointers to a folder users do not have:\n" + "\n".join(found)


def test_absolute_value_bars_are_escaped_only_in_running_text():
    """docs/conf.py reads |x| in a docstring as an absolute value; code keeps its bars."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("docs_conf", DOCS / "conf.py")
    conf = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(conf)
    lines = ["|q0| above ``X | None`` and :math:`|x|`", "", "The pair::", "", "    |a| = b", "", "after |d|",
             ">>> abs(-1) | 0", "1", "", "\\|e\\|"]
    assert conf.escape_absolute_value_bars(lines) == [
        "\\|q0\\| above ``X | None`` and :math:`|x|`", "", "The pair::", "", "    |a| = b", "", "after \\|d\\|",
        ">>> abs(-1) | 0", "1", "", "\\|e\\|"]
