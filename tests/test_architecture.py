"""The package's layers: every import, at module level or inside a function, goes to the same or a lower layer, and
the modules' import graph has no cycle. The order of the layers is written once, in docs/architecture.md's
``layers`` block; this test reads it from there.

The same page is the package's map, and this file keeps it true: every module has a line in its ``tree`` block (a
line for a module that has not landed yet is allowed), tests of its own name (``tests/<sub-package>/test_<module>.py``)
or a row of its coverage table naming test files that exist, and an ``automodule`` in ``docs/api/``; argparse is
imported only in ``workbench/cli``."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

import workbench

PACKAGE = Path(workbench.__file__).resolve().parent
ARCHITECTURE = PACKAGE.parent / "docs" / "architecture.md"


def layer_order() -> list[str]:
    """The layers, lowest first, from the fenced ``layers`` block of docs/architecture.md."""
    text = ARCHITECTURE.read_text()
    block = re.search(r"```layers\n(.*?)```", text, re.S)
    assert block, f"{ARCHITECTURE} has no ```layers block"
    return [line.split("#")[0].strip() for line in block.group(1).splitlines() if line.split("#")[0].strip()]


def module_paths() -> dict[str, Path]:
    """Every module of the package: dotted name -> its file, relative to the repository."""
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path.relative_to(PACKAGE.parent)
    return out


def package_sources() -> dict[str, str]:
    """Every module of the package: dotted name -> source text."""
    return {module: (PACKAGE.parent / path).read_text() for module, path in module_paths().items()}


def imports_of(module: str, source: str, modules: set[str]) -> set[str]:
    """The package's modules that ``module`` imports anywhere in its source (functions included)."""
    is_package = (module + ".__init__") in modules or any(m.startswith(module + ".") for m in modules)
    found = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split(".")
                base = base[: len(base) - node.level + (1 if is_package else 0)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            targets = [f"{target}.{a.name}" if f"{target}.{a.name}" in modules else target for a in node.names]
        else:
            continue
        found.update(t for t in targets if t == "workbench" or t.startswith("workbench."))
    found.discard(module)
    return found


def layer_of(module: str, layers: list[str]) -> int:
    """A module's layer: its sub-package's place in ``layers``; ``_version`` lowest; the top-level API highest."""
    parts = module.split(".")
    if module == "workbench._version":
        return -1
    if len(parts) == 1 or parts[1] == "__main__":
        return len(layers)
    if parts[1] not in layers:
        raise AssertionError(f"{module}: `{parts[1]}` is not a layer of docs/architecture.md (add it, or move it)")
    return layers.index(parts[1])


def violations(sources: dict[str, str], layers: list[str]) -> list[str]:
    """Upward imports and import cycles, one line each."""
    modules = set(sources)
    graph = {m: imports_of(m, s, modules) for m, s in sources.items()}
    problems = []
    for module, targets in sorted(graph.items()):
        for target in sorted(targets):
            if target not in modules:
                problems.append(f"{module} imports {target}, which does not exist")
            elif layer_of(target, layers) > layer_of(module, layers):
                problems.append(f"{module} ({layers_name(module, layers)}) imports {target} "
                                f"({layers_name(target, layers)}), a layer above it")
    problems += [f"import cycle: {' -> '.join(c)}" for c in cycles(graph)]
    return problems


def layers_name(module: str, layers: list[str]) -> str:
    i = layer_of(module, layers)
    return "_version" if i < 0 else "the top-level API" if i == len(layers) else layers[i]


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """One cycle per strongly connected component of more than one module (Tarjan)."""
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in graph:
                continue
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(sorted(component) + [sorted(component)[0]])

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_imports_only_go_down_and_never_in_a_circle():
    problems = violations(package_sources(), layer_order())
    assert not problems, "\n".join(problems)


def test_every_subpackage_is_a_layer():
    layers = layer_order()
    subpackages = {p.name for p in PACKAGE.iterdir() if (p / "__init__.py").exists()}
    assert subpackages == set(layers), f"sub-packages {sorted(subpackages)} vs layers {layers}"


def test_a_planted_upward_import_fails():
    """The check itself: an import of the command line from the model layer, and a cycle, are both caught."""
    sources = package_sources()
    layers = layer_order()
    assert not violations(sources, layers)
    planted = dict(sources)
    planted["workbench.model.gait"] += "\n\ndef _planted():\n    from workbench.cli.main import main\n"
    found = violations(planted, layers)
    assert any("workbench.model.gait (model) imports workbench.cli.main (cli)" in p for p in found), found
    circular = dict(sources)
    circular["workbench.core.errors"] += "\nfrom workbench.core import fileio\n"   # fileio imports errors
    found = violations(circular, layers)
    assert any(p.startswith("import cycle:") and "workbench.core.errors" in p for p in found), found


@pytest.mark.parametrize("source, expected", [
    ("from workbench.walk.options import SimOptions", {"workbench.walk.options"}),
    ("from workbench.core import layout as L", {"workbench.core.layout"}),
    ("def f():\n    import workbench.plots.walk", {"workbench.plots.walk"}),
    ("from workbench import Biped", {"workbench"}),
])
def test_imports_are_resolved_to_modules(source, expected):
    modules = set(package_sources())
    assert imports_of("workbench.tune.frozen", source, modules) == expected


# --------------------------------------------------------------------------------------------------- the written map

DOCS = PACKAGE.parent / "docs"


def tree_entries() -> dict[str, str]:
    """docs/architecture.md's ```tree block: dotted module name -> its one-line description.

    Two spaces of indentation per level; a name ending in ``/`` is a package (the package's own module), ``x.py`` a
    module (``__init__.py`` the package's own module too)."""
    block = re.search(r"```tree\n(.*?)```", ARCHITECTURE.read_text(), re.S)
    assert block, f"{ARCHITECTURE} has no ```tree block"
    entries, stack = {}, []
    for line in block.group(1).splitlines():
        if not line.strip():
            continue
        depth = (len(line) - len(line.lstrip())) // 2
        name, _, description = line.strip().partition(" ")
        stack[depth:] = [name.rstrip("/")] if name.endswith("/") else []
        parts = stack[:depth + 1] if name.endswith("/") else stack[:depth] + [name.removesuffix(".py")]
        if parts[-1] == "__init__":
            parts = parts[:-1]
        entries[".".join(parts)] = description.strip()
    return entries


def coverage_table() -> dict[str, list[str]]:
    """docs/architecture.md's coverage table: a module's file -> the test files that cover it."""
    rows = {}
    for line in ARCHITECTURE.read_text().splitlines():
        m = re.match(r"\|\s*`(workbench/[\w/]+\.py)`\s*\|(.*)\|\s*$", line)
        if m:
            rows[m.group(1)] = re.findall(r"`(tests/[\w/]+\.py)`", m.group(2))
    return rows


def own_test_file(path: Path) -> Path:
    """Where the tests of a module's own name go: workbench/a/b.py -> tests/a/test_b.py, workbench/a/__init__.py ->
    tests/a/test_a.py."""
    inner = path.relative_to("workbench")
    if inner.name == "__init__.py":
        folder = inner.parent
        return Path("tests") / folder / f"test_{folder.name or 'workbench'}.py"
    return Path("tests") / inner.parent / f"test_{inner.stem}.py"


def only_reexports(source: str) -> bool:
    """A module whose body is a docstring, imports and ``__all__``: nothing of its own to test."""
    for node in ast.parse(source).body:
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            continue
        if isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant) and isinstance(node.value.value, str):
            continue
        targets = (node.targets if isinstance(node, ast.Assign)
                   else [node.target] if isinstance(node, ast.AnnAssign) else [])
        if [getattr(t, "id", None) for t in targets] == ["__all__"]:
            continue
        return False
    return True


def test_every_module_is_in_the_tree_with_a_line_of_its_own():
    entries = tree_entries()
    missing = [m for m in module_paths() if m not in entries]
    assert not missing, f"modules missing from docs/architecture.md's ```tree block (add a line each): {missing}"
    bare = [m for m, text in entries.items() if m != "workbench" and not text]
    assert not bare, f"docs/architecture.md's tree lines without a description: {bare}"


def test_the_tree_reads_back_the_right_names():
    entries = tree_entries()
    for module in ("workbench", "workbench.core", "workbench.core.verdict", "workbench.walk.compiled",
                   "workbench.walk.compiled.fastwalk", "workbench.bench", "workbench.cli.main", "workbench._version"):
        assert module in entries, module
    assert "walk-engine protocol" in entries["workbench.walk.engine"]  # listed before it lands


def test_every_module_has_its_tests():
    """tests/<sub-package>/test_<module>.py, or a row of docs/architecture.md's coverage table whose files exist."""
    table = coverage_table()
    sources = package_sources()
    uncovered, broken = [], []
    for module, path in module_paths().items():
        if (PACKAGE.parent / own_test_file(path)).exists():
            continue
        if path.name == "__init__.py" and only_reexports(sources[module]):
            continue
        files = table.get(path.as_posix())
        if not files:
            uncovered.append(f"{path} (no {own_test_file(path)}, no row in the coverage table)")
        else:
            broken += [f"{path}: {f}" for f in files if not (PACKAGE.parent / f).exists()]
    problems = [f"without tests: {u}" for u in uncovered] + [f"covered by a file that does not exist: {b}"
                                                              for b in broken]
    assert not problems, "docs/architecture.md's coverage table:\n" + "\n".join(problems)


def test_the_coverage_table_is_read():
    table = coverage_table()
    assert table["workbench/walk/cvodes.py"] == ["tests/walk/test_engines_agree.py", "tests/walk/test_walker.py"]
    assert own_test_file(Path("workbench/walk/compiled/fastwalk.py")) == Path("tests/walk/compiled/test_fastwalk.py")
    assert own_test_file(Path("workbench/bench/__init__.py")) == Path("tests/bench/test_bench.py")
    assert only_reexports('"""Doc."""\nfrom a import b\n__all__ = ["b"]\n')
    assert only_reexports('"""Doc."""\n__all__: list[str] = []\n')
    assert not only_reexports('"""Doc."""\ndef f():\n    pass\n')


def test_every_module_has_an_api_page():
    documented = set()
    for page in (DOCS / "api").glob("*.rst"):
        documented |= set(re.findall(r"^\.\. automodule:: ([\w.]+)\s*$", page.read_text(), re.M))
    public = [m for m in module_paths() if not any(p.startswith("_") for p in m.split("."))]
    missing = [m for m in public if m not in documented]
    assert not missing, ("modules without an `.. automodule::` (with `:members:`) in docs/api/<sub-package>.rst: "
                         f"{missing}")
    gone = sorted(documented - set(public))
    assert not gone, f"docs/api names modules that do not exist: {gone}"


def test_argparse_lives_only_in_cli():
    found = []
    for module, source in package_sources().items():
        if module == "workbench.cli" or module.startswith("workbench.cli."):
            continue
        for node in ast.walk(ast.parse(source)):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module] if isinstance(node, ast.ImportFrom) else [])
            if any(n and n.split(".")[0] == "argparse" for n in names):
                found.append(f"{module}:{node.lineno}")
    assert not found, f"argparse imported outside workbench/cli (docs/architecture.md): {found}"
