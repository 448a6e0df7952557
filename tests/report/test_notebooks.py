"""The notebooks (jupytext percent files, numbered in reading order) run headless in short mode without a cell error,
and write their figures where the full-size run collects them; every notebook's cells compile and what they use of
workbench exists (the default run's guard for the notebooks it runs only with -m slow)."""

from __future__ import annotations

import ast
import importlib
import inspect
import types
from pathlib import Path

import pytest

from workbench.report.notebooks import NOTEBOOKS, notebooks_folder, run_notebook

FOLDER = Path(__file__).resolve().parents[2] / "notebooks"
PRESENT = [n for n in NOTEBOOKS if (FOLDER / f"{n}.py").is_file()]
#: the longest in short mode (8 to 13 s each, a tuner or grids of walks): run whole with -m slow; the default run
#: checks their cells statically (test_notebook_cells_compile_and_what_they_use_of_workbench_exists)
SLOW_NOTEBOOKS = {"02_walk", "03_stability_regions", "04_tuning", "05_robustness"}


def test_every_notebook_file_is_listed():
    """The reading order names every notebook in notebooks/ (a notebook nothing runs rots)."""
    on_disk = {p.stem for p in notebooks_folder().glob("*.py")}
    assert on_disk <= set(NOTEBOOKS), f"not in NOTEBOOKS: {on_disk - set(NOTEBOOKS)}"


@pytest.mark.notebook
@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow) if n in SLOW_NOTEBOOKS else n
                                  for n in PRESENT])
def test_notebook_runs_in_short_mode(name, tmp_path):
    pytest.importorskip("jupytext")
    pytest.importorskip("nbclient")
    figures = tmp_path / "figures"
    figures.mkdir()
    seconds = run_notebook(FOLDER / f"{name}.py", tmp_path, short=True, figures=figures)
    pngs = sorted(figures.glob("*.png"))
    assert pngs, f"{name} wrote no figure to $WORKBENCH_FIGURES"
    for png in pngs:
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", f"{png.name} is not a PNG"
    print(f"{name}: {seconds:.1f} s, {len(pngs)} figures")


def _workbench_problems(path: Path) -> list[str]:
    """What a notebook's code cells (IPython magics transformed, as the kernel does) use of workbench that does not
    exist: a cell that does not compile, a module or name imported from workbench that is not there, an attribute of
    an imported workbench module that is not there, a call of an imported workbench callable whose keywords or
    argument count its signature refuses."""
    jupytext = pytest.importorskip("jupytext")
    TransformerManager = pytest.importorskip("IPython.core.inputtransformer2").TransformerManager  # noqa: N806

    cells = [c.source for c in jupytext.read(path).cells if c.cell_type == "code"]
    trees = []
    for i, source in enumerate(cells):
        try:
            tree = ast.parse(TransformerManager().transform_cell(source), f"{path.name}, code cell {i}")
            compile(tree, f"{path.name}, code cell {i}", "exec")
        except SyntaxError as exc:
            return [f"code cell {i} does not compile: {exc}"]
        trees.append(tree)
    assigned = {n.id for t in trees for n in ast.walk(t) if isinstance(n, ast.Name) and isinstance(n.ctx, ast.Store)}
    bound, problems = {}, []
    for i, tree in enumerate(trees):
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] == "workbench":
                try:
                    module = importlib.import_module(node.module)
                except ImportError as exc:
                    problems.append(f"cell {i}, line {node.lineno}: {exc}")
                    continue
                for alias in node.names:
                    try:
                        obj = getattr(module, alias.name) if hasattr(module, alias.name) else \
                            importlib.import_module(f"{node.module}.{alias.name}")
                    except ImportError:
                        problems.append(f"cell {i}, line {node.lineno}: {node.module} has no {alias.name}")
                        continue
                    bound[alias.asname or alias.name] = obj
            elif isinstance(node, ast.Import):
                for alias in node.names:
                    if alias.name.split(".")[0] == "workbench":
                        try:
                            module = importlib.import_module(alias.name)
                        except ImportError as exc:
                            problems.append(f"cell {i}, line {node.lineno}: {exc}")
                            continue
                        bound[alias.asname] = module if alias.asname else importlib.import_module("workbench")
    bound = {k: v for k, v in bound.items() if k not in assigned}

    def resolve(expr):
        if isinstance(expr, ast.Name):
            return bound.get(expr.id)
        if isinstance(expr, ast.Attribute):
            owner = resolve(expr.value)
            if isinstance(owner, types.ModuleType):
                if not hasattr(owner, expr.attr):
                    problems.append(f"line {expr.lineno}: {owner.__name__} has no {expr.attr}")
                    return None
                return getattr(owner, expr.attr)
        return None

    for i, tree in enumerate(trees):
        for node in ast.walk(tree):
            if isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Load):
                resolve(node)
            if isinstance(node, ast.Call) and callable(fn := resolve(node.func)):
                if any(isinstance(a, ast.Starred) for a in node.args) or any(k.arg is None for k in node.keywords):
                    continue
                try:
                    signature = inspect.signature(fn)
                except (TypeError, ValueError):
                    continue
                try:
                    signature.bind_partial(*node.args, **{k.arg: k.value for k in node.keywords})
                except TypeError as exc:
                    problems.append(f"cell {i}, line {node.lineno}: {ast.unparse(node.func)}(...): {exc}")
    return problems


@pytest.mark.parametrize("name", PRESENT)
def test_notebook_cells_compile_and_what_they_use_of_workbench_exists(name):
    """Every notebook, those the default run executes only with -m slow included: a module, name, attribute or
    keyword renamed in workbench is found here without a kernel (what the code does is the short-mode run's)."""
    problems = _workbench_problems(FOLDER / f"{name}.py")
    assert not problems, f"{name}.py: {problems}"


def test_the_notebook_check_finds_what_is_missing(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text("# %%\n%matplotlib inline\nimport workbench as wb\nfrom workbench.walk.walker import Walker\n"
                   "from workbench.walk.options import NoSuchOptions\n\n# %%\nWalker(no_such_keyword=1)\n"
                   "wb.no_such_function()\n")
    problems = " | ".join(_workbench_problems(bad))
    for missing in ("NoSuchOptions", "no_such_keyword", "no_such_function"):
        assert missing in problems, problems


def test_a_failing_cell_names_the_notebook(tmp_path):
    pytest.importorskip("jupytext")
    pytest.importorskip("nbclient")
    from workbench.report.notebooks import NotebookError

    bad = tmp_path / "bad.py"
    bad.write_text("# %%\nraise ValueError('boom in a cell')\n")
    with pytest.raises(NotebookError, match="bad.py: a cell failed: .*boom in a cell"):
        run_notebook(bad, tmp_path, short=True, figures=tmp_path)


@pytest.mark.slow  # a kernel start: about 5 s
def test_the_kernel_talks_over_ipc_not_unencrypted_tcp(tmp_path, capfd):
    """The issue "Reliability": each kernel ran over TCP, and Jupyter warned its traffic was unencrypted. Now its
    sockets are Unix sockets in a private folder, removed afterwards."""
    pytest.importorskip("jupytext")
    pytest.importorskip("nbclient")
    import glob
    import tempfile

    before = set(glob.glob(str(Path(tempfile.gettempdir()) / "wb-kernel-*")))
    nb = tmp_path / "ipc.py"
    nb.write_text("# %%\nfrom ipykernel.kernelapp import IPKernelApp\n\napp = IPKernelApp.instance()\n"
                  "assert app.transport == 'ipc', app.transport\nassert app.ip.startswith('/'), app.ip\n")
    run_notebook(nb, tmp_path, short=True, figures=tmp_path)
    err = capfd.readouterr().err
    assert "without encryption" not in err and "over TCP" not in err, err
    assert set(glob.glob(str(Path(tempfile.gettempdir()) / "wb-kernel-*"))) == before, "socket folder left behind"
