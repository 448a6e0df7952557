"""The package documents itself: numpydoc docstrings on every public name, and their examples run.

In the spirit of python-control's ``control/tests/docstrings_test.py``. For each module of ``workbench`` and each
name in its ``__all__`` that the module defines (a name re-exported from elsewhere is checked where it is defined):

- functions, classes, their public methods and properties have a docstring with a one-line summary, parsed by
  numpydoc's ``NumpyDocString`` without a warning (an unknown or misspelt section header fails);
- a function or method with parameters has a ``Parameters`` section naming every parameter of its signature, and
  no parameter the signature does not have (``x, y : float`` names two); one that returns a value (a ``return``
  with a value in its body) has a ``Returns`` section, a generator a ``Yields`` (or ``Returns``) section;
- a class documents its constructor's parameters in ``Parameters``; a dataclass names each field in ``Parameters``
  or ``Attributes``; the public attributes its ``__init__`` sets (``self.x = ...``) are in ``Attributes``;
- a ``casadi.Function`` attribute built in ``__init__`` (``Biped.mass_matrix``, ``Gait.reference``, ...) is an
  ``Attributes`` entry whose text shows its call as ``name(in1, in2) -> out`` or ``-> (out1, out2)``, with exactly
  the Function's own input and output names (checked on a built instance, so the docs follow the code);
- a public constant has a ``#:`` comment (Sphinx's form) on the lines just above its assignment, or after it on
  the same line.

The examples in the docstrings (``>>>``) of the same modules run as doctests, in a fresh temporary working folder.
"""

from __future__ import annotations

import ast
import contextlib
import dataclasses
import doctest
import importlib
import inspect
import io
import pkgutil
import re
import textwrap
import warnings

import casadi as ca
import pytest
from numpydoc.docscrape import NumpyDocString

import workbench

#: Modules whose docstrings other work in progress is rewriting now: reported as skipped, checked (docstrings and
#: doctests) once they leave this list. An entry also covers its sub-modules (a ``plots/`` package). The lead
#: empties this list when that work has landed; nothing is meant to stay on it.
NOT_YET_CHECKED: tuple[str, ...] = ()


def _modules() -> list[str]:
    names = ["workbench"]
    for info in pkgutil.walk_packages(workbench.__path__, "workbench."):
        if not any(part.startswith("_") for part in info.name.split(".")):
            names.append(info.name)
    return sorted(names)


MODULES = _modules()


def _skipped(name: str) -> bool:
    return any(name == s or name.startswith(s + ".") for s in NOT_YET_CHECKED)


def _factories() -> dict:
    """How to build one instance of each class that holds ``casadi.Function`` attributes (cheap: well under 1 s)."""
    from workbench.model.biped import Biped
    from workbench.model.control import Controller
    from workbench.model.gait import Gait
    from workbench.stability.frozen import stability_analysis
    from workbench.walk.mujoco.state import StateMap

    return {"workbench.model.biped.Biped": Biped, "workbench.model.gait.Gait": Gait,
            "workbench.model.control.Controller": Controller, "workbench.stability.frozen.Stability":
            stability_analysis, "workbench.walk.mujoco.state.StateMap": StateMap}


# --------------------------------------------------------------------------------------------------- parsing


def _parse(where: str, doc: str | None, problems: list[str]) -> NumpyDocString | None:
    if not doc or not doc.strip():
        problems.append(f"{where}: no docstring")
        return None
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            parsed = NumpyDocString(inspect.cleandoc(doc))
        except Exception as exc:  # numpydoc raises ValueError, warns UserWarning on an unknown section
            problems.append(f"{where}: docstring is not numpydoc ({type(exc).__name__}: {exc})")
            return None
    if not "".join(parsed["Summary"]).strip():
        problems.append(f"{where}: no one-line summary")
    return parsed


def _names(section) -> set[str]:
    """Names of a numpydoc Parameters/Attributes section; ``x, y : float`` names two, ``*args`` is ``args``."""
    out = set()
    for p in section:
        for n in p.name.split(","):
            n = n.strip().replace("\\", "").lstrip("*")
            if n:
                out.add(n)
    return out


def _own_doc(obj) -> str | None:
    """The object's own docstring (not one inherited, not the one ``dataclass`` generates from the signature)."""
    doc = obj.__dict__.get("__doc__") if inspect.isclass(obj) else getattr(obj, "__doc__", None)
    if inspect.isclass(obj) and dataclasses.is_dataclass(obj) and doc and doc.startswith(obj.__name__ + "("):
        return None
    return doc


def _source(obj) -> str:
    """The object's source, or '' where there is none (a dataclass's generated ``__init__``)."""
    try:
        return textwrap.dedent(inspect.getsource(obj))
    except (OSError, TypeError):
        return ""


def _function_node(func) -> ast.FunctionDef | None:
    src = _source(func)
    if not src:
        return None
    for node in ast.walk(ast.parse(src)):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            return node
    return None


def _body_nodes(node):
    """The nodes of a function's own body, not those of functions or classes nested in it."""
    stack = list(node.body)
    while stack:
        n = stack.pop()
        yield n
        if not isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda, ast.ClassDef)):
            stack.extend(ast.iter_child_nodes(n))


def _gives(func) -> tuple[bool, bool]:
    """(returns a value, yields) from the function's source."""
    node = _function_node(func)
    if node is None:
        return False, False
    returns = yields = False
    for n in _body_nodes(node):
        if isinstance(n, ast.Return) and n.value is not None and not (
                isinstance(n.value, ast.Constant) and n.value.value is None):
            returns = True
        if isinstance(n, (ast.Yield, ast.YieldFrom)):
            yields = True
    return returns, yields


# --------------------------------------------------------------------------------------------------- checks


def _check_function(where: str, func, problems: list[str], method: bool = False) -> None:
    func = inspect.unwrap(func)
    doc = _parse(where, _own_doc(func), problems)
    if doc is None:
        return
    params = list(inspect.signature(func).parameters)
    if method and params:
        params = params[1:]  # self or cls
    documented = _names(doc["Parameters"]) | _names(doc["Other Parameters"])
    if params and not doc["Parameters"]:
        problems.append(f"{where}: no Parameters section (parameters {params})")
    else:
        missing = [p for p in params if p not in documented]
        extra = sorted(documented - set(params))
        if missing:
            problems.append(f"{where}: parameters not documented: {missing}")
        if extra:
            problems.append(f"{where}: documents parameters it does not have: {extra}")
    returns, yields = _gives(func)
    if yields and not (doc["Yields"] or doc["Returns"]):
        problems.append(f"{where}: a generator without a Yields section")
    elif returns and not doc["Returns"]:
        problems.append(f"{where}: returns a value but has no Returns section")


def _init_attributes(cls) -> list[str]:
    """Public attributes set as ``self.x = ...`` in the class's own ``__init__``."""
    init = cls.__dict__.get("__init__")
    node = _function_node(init) if init is not None else None
    if node is None:
        return []
    names = []
    for n in _body_nodes(node):
        targets = n.targets if isinstance(n, ast.Assign) else [n.target] if isinstance(n, ast.AnnAssign) else []
        for t in targets:
            for a in ast.walk(t):
                if (isinstance(a, ast.Attribute) and isinstance(a.value, ast.Name) and a.value.id == "self"
                        and not a.attr.startswith("_") and a.attr not in names):
                    names.append(a.attr)
    return names


_CALL = r"{name}\(([^)]*)\)\s*->\s*(\([^)]*\)|[A-Za-z_]\w*)"


def _check_functions_of_instance(where: str, instance, doc: NumpyDocString, problems: list[str]) -> None:
    """Each ``casadi.Function`` attribute is documented with its own input and output names."""
    entries = {}
    for p in doc["Attributes"]:
        for n in p.name.split(","):
            entries[n.strip()] = " ".join(p.desc)
    for attr, value in sorted(vars(instance).items()):
        if attr.startswith("_"):
            continue
        if attr not in entries:
            problems.append(f"{where}: attribute `{attr}` (set in __init__) is not in Attributes")
            continue
        if not isinstance(value, ca.Function):
            continue
        ins = [value.name_in(i) for i in range(value.n_in())]
        outs = [value.name_out(i) for i in range(value.n_out())]
        m = re.search(_CALL.format(name=re.escape(attr)), entries[attr].replace("``", ""))
        shown = f"``{attr}({', '.join(ins)}) -> {outs[0] if len(outs) == 1 else '(' + ', '.join(outs) + ')'}``"
        if m is None:
            problems.append(f"{where}: Attributes entry `{attr}` does not show the Function's call, {shown}")
            continue
        doc_ins = [s.strip() for s in m.group(1).split(",") if s.strip()]
        doc_outs = [s.strip() for s in m.group(2).strip("()").split(",") if s.strip()]
        if doc_ins != ins or doc_outs != outs:
            problems.append(f"{where}: Attributes entry `{attr}` shows {m.group(0)!r}; the Function is {shown}")


def _check_class(where: str, cls, problems: list[str]) -> None:
    doc = _parse(where, _own_doc(cls), problems)
    if doc is not None:
        documented_params = _names(doc["Parameters"])
        documented_attrs = _names(doc["Attributes"])
        own_init = any("__init__" in c.__dict__ for c in cls.__mro__
                       if c.__module__.startswith("workbench") and c is not object)
        init_params = list(inspect.signature(cls).parameters) if own_init or dataclasses.is_dataclass(cls) else []
        if dataclasses.is_dataclass(cls):
            fields = [f.name for f in dataclasses.fields(cls)]
            missing = [f for f in dict.fromkeys(fields + init_params)
                       if f not in documented_params | documented_attrs]
            if missing:
                problems.append(f"{where}: dataclass fields not in Parameters or Attributes: {missing}")
        else:
            missing = [p for p in init_params if p not in documented_params]
            if missing:
                problems.append(f"{where}: constructor parameters not in Parameters: {missing}")
        extra = sorted(documented_params - set(init_params))
        if extra:
            problems.append(f"{where}: Parameters names what the constructor does not take: {extra}")
        attrs = [a for a in _init_attributes(cls) if a not in documented_attrs]
        if attrs:
            problems.append(f"{where}: attributes set in __init__ not in Attributes: {attrs}")
        qual = f"{cls.__module__}.{cls.__qualname__}"
        factories = _factories()
        if qual in factories:
            _check_functions_of_instance(where, factories[qual](), doc, problems)
        elif "__init__" in cls.__dict__ and "ca.Function(" in _source(cls.__dict__["__init__"]):
            problems.append(f"{where}: builds casadi.Function attributes; add it to _factories() so they are checked")
    for name, member in cls.__dict__.items():
        if name.startswith("_"):
            continue
        if isinstance(member, property):
            _parse(f"{where}.{name} (property)", member.fget.__doc__ if member.fget else None, problems)
        elif isinstance(member, staticmethod):
            _check_function(f"{where}.{name}", member.__func__, problems)
        elif isinstance(member, classmethod):
            _check_function(f"{where}.{name}", member.__func__, problems, method=True)
        elif inspect.isfunction(member):
            _check_function(f"{where}.{name}", member, problems, method=True)


def _top_level_assignments(module) -> dict[str, int]:
    """Line of each top-level assignment of the module's source (the names it defines, not imports)."""
    tree = ast.parse(inspect.getsource(module))
    lines = {}
    for node in tree.body:
        targets = node.targets if isinstance(node, ast.Assign) else [node.target] if isinstance(
            node, ast.AnnAssign) else []
        for t in targets:
            for n in ast.walk(t):
                if isinstance(n, ast.Name):
                    lines.setdefault(n.id, node.lineno)
    return lines


def _check_constant(where: str, lineno: int, source_lines: list[str], problems: list[str]) -> None:
    if "#:" in source_lines[lineno - 1]:
        return
    k = lineno - 2
    while k >= 0 and source_lines[k].strip().startswith("#"):
        if source_lines[k].strip().startswith("#:"):
            return
        k -= 1
    problems.append(f"{where}: constant without a `#:` comment above its assignment")


def module_problems(modname: str) -> list[str]:
    """Every way the public names of ``modname`` fall short of the rules in this file's docstring."""
    module = importlib.import_module(modname)
    problems: list[str] = []
    _parse(modname, module.__doc__, problems)
    names = getattr(module, "__all__", None)
    if names is None:
        return [*problems, f"{modname}: no __all__"]
    assigned = _top_level_assignments(module)
    source_lines = inspect.getsource(module).splitlines()
    for name in names:
        where = f"{modname}.{name}"
        if not hasattr(module, name):
            problems.append(f"{where}: in __all__ but not defined")
            continue
        obj = getattr(module, name)
        if inspect.isclass(obj) or callable(obj) and hasattr(obj, "__module__") and hasattr(obj, "__qualname__"):
            if getattr(obj, "__module__", None) != modname:
                continue  # re-exported: checked where it is defined
            if inspect.isclass(obj):
                _check_class(where, obj, problems)
            else:
                _check_function(where, obj, problems)
        elif name in assigned:
            _check_constant(where, assigned[name], source_lines, problems)
    return problems


# --------------------------------------------------------------------------------------------------- tests


@pytest.mark.parametrize("modname", MODULES)
def test_public_names_have_numpydoc_docstrings(modname):
    if _skipped(modname):
        pytest.skip(f"{modname} is on NOT_YET_CHECKED (its docstrings are being rewritten elsewhere)")
    problems = module_problems(modname)
    assert not problems, f"{len(problems)} docstring problem(s):\n" + "\n".join(problems)


@pytest.mark.parametrize("modname", MODULES)
def test_docstring_examples_run(modname, tmp_path, monkeypatch):
    if _skipped(modname):
        pytest.skip(f"{modname} is on NOT_YET_CHECKED (its docstrings are being rewritten elsewhere)")
    module = importlib.import_module(modname)
    monkeypatch.chdir(tmp_path)
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    out = io.StringIO()
    for test in doctest.DocTestFinder(exclude_empty=True).find(module, modname):
        if test.examples:
            runner.run(test, out=out.write)
    with contextlib.redirect_stdout(io.StringIO()):
        failed, _ = runner.summarize(verbose=False)
    assert failed == 0, out.getvalue()


def test_the_checker_catches_what_it_should():
    """The rules fire on a deliberately bad function and class (so a green run means something)."""
    problems: list[str] = []

    def bad(a, b=1):
        """Summary.

        Parameters
        ----------
        a : float
            The first.
        c : float
            Not a parameter.
        """
        return a + b

    _check_function("bad", bad, problems)
    assert any("not documented: ['b']" in p for p in problems)
    assert any("does not have: ['c']" in p for p in problems)
    assert any("no Returns section" in p for p in problems)

    @dataclasses.dataclass
    class Data:
        """Summary.

        Parameters
        ----------
        x : float
            Documented.
        """

        x: float = 0.0
        y: float = 1.0

    problems.clear()
    _check_class("Data", Data, problems)
    assert problems == ["Data: dataclass fields not in Parameters or Attributes: ['y']"]

    problems.clear()
    _parse("typo", "Summary.\n\nParameter\n---------\nx : float\n    The x.\n", problems)
    assert problems and "not numpydoc" in problems[0]

    from workbench.model.biped import Biped

    doc = NumpyDocString("Summary.\n\nAttributes\n----------\nparams : BipedParams\n    The parameters.\n"
                         "mass_matrix : casadi.Function\n    ``mass_matrix(q, dq) -> D``: wrong inputs.\n")
    problems.clear()
    _check_functions_of_instance("Biped", Biped(), doc, problems)
    assert any("`mass_matrix` shows" in p for p in problems)
    assert any("`coriolis` (set in __init__) is not in Attributes" in p for p in problems)
