"""The package's layers: every import, at module level or inside a function, goes to the same or a lower layer, and
the modules' import graph has no cycle. The order of the layers is written once, in docs/architecture.md's
``layers`` block; this test reads it from there."""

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


def package_sources() -> dict[str, str]:
    """Every module of the package: dotted name -> source text."""
    sources = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        sources[".".join(parts)] = path.read_text()
    return sources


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
