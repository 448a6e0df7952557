"""The C driver (workbench/walk/compiled/csrc/fastwalk_driver.c) stays readable in pieces: no function of it is as
long as a reader cannot hold, and its entry points take the one call struct of the generated header."""

from __future__ import annotations

import re
from importlib import resources

import pytest

from workbench.core import layout as L

#: the longest function the driver may have, in lines (signature to closing brace)
MAX_FUNCTION_LINES = 150


def driver_source() -> str:
    return resources.files("workbench.walk.compiled").joinpath("csrc", "fastwalk_driver.c").read_text()


def _blank(match: re.Match) -> str:
    """The match with everything but its newlines blanked (line numbers survive)."""
    return re.sub(r"[^\n]", " ", match.group(0))


def c_functions(source: str) -> list[tuple[str, int, int]]:
    """The top-level function definitions of a C source: (name, first line, last line), 1-based, in order.

    Comments, string and character literals and preprocessor lines are blanked first; then each brace at depth 0
    opens a body, a function's when the text before it (since the last ``;``, ``}`` or body) ends in a parameter
    list and is not an initializer or a struct, union or enum.
    """
    text = re.sub(r"/\*.*?\*/|//[^\n]*|\"(\\.|[^\"\\\n])*\"|'(\\.|[^'\\\n])*'", _blank, source, flags=re.S)
    text = re.sub(r"(?m)^[ \t]*#(.*\\\n)*.*$", _blank, text)
    found, depth, head_start, open_at = [], 0, 0, None
    for i, ch in enumerate(text):
        if ch == "{":
            if depth == 0:
                open_at = i
            depth += 1
        elif ch == "}":
            depth -= 1
            if depth < 0:
                raise ValueError(f"unbalanced '}}' at line {text.count(chr(10), 0, i) + 1}")
            if depth == 0:
                head = text[head_start:open_at]
                m = re.search(r"(\w+)\s*\([^;{}]*\)\s*$", head)
                if m and "=" not in head and not re.search(r"\b(struct|union|enum)\b\s*\w*\s*$", head):
                    start = head_start + len(head) - len(head.lstrip())
                    found.append((m.group(1), text.count("\n", 0, start) + 1, text.count("\n", 0, i) + 1))
                head_start = i + 1
        elif ch == ";" and depth == 0:
            head_start = i + 1
    if depth:
        raise ValueError("unbalanced '{' at the end of the source")
    return found


def test_the_parser_finds_functions_not_initialisers():
    src = ("/* f() { */\n#define M(a) { a }\nstatic const double T[2] = {1, 2};\ntypedef struct {\n int a;\n} S;\n"
           "enum { A, B };\nstatic int f(int a,\n          int b) {\n    if (a) { return b; }\n    return 0;\n}\n"
           "int g(void) { return '{'; }\n")
    assert c_functions(src) == [("f", 8, 12), ("g", 13, 13)]


def test_every_driver_function_is_short():
    functions = c_functions(driver_source())
    names = [n for n, _, _ in functions]
    for entry in ("run_walk", "fastwalk_run", "fastwalk_run_sens", "fastwalk_layout", "ros_step", "locate"):
        assert entry in names, f"the parser missed {entry} ({names})"
    lengths = sorted(((last - first + 1, name, first) for name, first, last in functions), reverse=True)
    too_long = [f"{name} (line {first}): {n} lines" for n, name, first in lengths if n >= MAX_FUNCTION_LINES]
    assert not too_long, f"driver functions of {MAX_FUNCTION_LINES} lines or more: " + "; ".join(too_long)


def test_entry_points_take_the_generated_call_struct():
    """fastwalk_run and fastwalk_run_sens take the one struct declared in the generated header, nothing loose."""
    src = driver_source()
    header = L.driver_header()
    assert f"}} {L.DRIVER_CALL.c_name};" in header
    for entry in ("fastwalk_run", "fastwalk_run_sens"):
        assert f"int {entry}(const {L.DRIVER_CALL.c_name} *" in header
        m = re.search(rf"^int {entry}\(([^)]*)\)", src, re.M)
        assert m, f"{entry} is not defined"
        assert m.group(1).strip().startswith(f"const {L.DRIVER_CALL.c_name} *") and "," not in m.group(1), m.group(1)


if __name__ == "__main__":  # pragma: no cover - a listing of the driver's functions by length
    for n, name, first in sorted(((b - a + 1, n, a) for n, a, b in c_functions(driver_source())), reverse=True):
        print(f"{n:5d}  {name} (line {first})")
    pytest.main([__file__])
