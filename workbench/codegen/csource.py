"""C source of casadi Functions, and the C compiler that builds it (``workbench.codegen.cache`` compiles and caches).

:func:`generate_source` writes the text of a ``.c`` and a ``.h`` with casadi's ``CodeGenerator`` (post-processed so
it compiles with ``-std=c99 -Wall -Wextra -Werror``): ``workbench.codegen.cache`` builds it into a cached library, and
``workbench.export.library`` ships it as a self-contained C library; :func:`source_files` reads the hand-written C
compiled beside it. :func:`find_compiler` and :func:`compiler_version` name the compiler (both enter the build cache's
key), :func:`missing_compiler` says why there is none.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import tempfile
from collections.abc import Iterable, Sequence
from pathlib import Path

import casadi as ca

from workbench.core.fileio import OutputError

__all__ = ["generate_source", "source_files", "find_compiler", "compiler_version", "missing_compiler", "COMPILER_ENV",
           "COMPILER_CANDIDATES"]

#: Environment variable naming the C compiler (see ``find_compiler``).
COMPILER_ENV = "WORKBENCH_CC"
#: Compilers tried on ``PATH``, in order, when none is named.
COMPILER_CANDIDATES = ("cc", "gcc", "clang")


def find_compiler(compiler: str | None = None) -> str | None:
    """The C compiler to use.

    Parameters
    ----------
    compiler : str, optional
        A name or path; else ``$WORKBENCH_CC``, else ``$CC``, else the first of cc, gcc, clang on ``PATH``.

    Returns
    -------
    str or None
        Its absolute path (symlinks resolved), None if the first one asked for is not found.
    """
    for cand in (compiler, os.environ.get(COMPILER_ENV), os.environ.get("CC")):
        if cand:
            found = shutil.which(cand)
            return os.path.realpath(found) if found else None
    for cand in COMPILER_CANDIDATES:
        found = shutil.which(cand)
        if found:
            return os.path.realpath(found)
    return None


def compiler_version(path: str) -> str:
    """The compiler's ``--version`` text (part of the cache key).

    Parameters
    ----------
    path : str
        The compiler.

    Returns
    -------
    str
        Its output, stripped.
    """
    out = subprocess.run([path, "--version"], capture_output=True, text=True, timeout=30)
    return (out.stdout or out.stderr).strip()


_BODY_OPEN = re.compile(
    r"^(static int casadi_f\d+\(const casadi_real\*\* arg, casadi_real\*\* res, casadi_int\* iw, "
    r"casadi_real\* w, int mem\) \{)$", re.MULTILINE)


_RELEASE_OPEN = re.compile(r"^(CASADI_SYMBOL_EXPORT void \w+_release\(int mem\) \{)$", re.MULTILINE)


def _postprocess(text: str) -> str:
    # casadi's bodies need not use every work pointer (nor ``_release`` its argument); -Wextra -Werror rejects
    # unused parameters, so mark them used.
    text = _BODY_OPEN.sub(r"\1\n  (void)arg; (void)res; (void)iw; (void)w; (void)mem;", text)
    return _RELEASE_OPEN.sub(r"\1\n  (void)mem;", text)


def _renamed(fn: ca.Function, new: str) -> ca.Function:
    if fn.name() == new:
        return fn
    if fn.is_a("SXFunction"):
        return fn.expand(new, {})  # an exact copy for SX: same instructions, new name
    args = fn.mx_in()
    return ca.Function(new, args, fn.call(args), fn.name_in(), fn.name_out())


def generate_source(functions: Sequence[ca.Function], name: str, prefix: str = "") -> tuple[str, str, dict]:
    """C source and header text for ``functions`` (casadi's ``CodeGenerator``), without compiling.

    Parameters
    ----------
    functions : sequence of casadi.Function
        The Functions, with unique names.
    name : str
        A C identifier: the files' stem; casadi's internal helpers get the prefix ``<name>_``.
    prefix : str
        Prepended to each Function's name for its C symbol.

    Returns
    -------
    source, header : str
        The text of ``<name>.c`` (post-processed so it compiles with ``-std=c99 -Wall -Wextra -Werror``) and
        ``<name>.h``.
    symbols : dict
        Function name -> C symbol (``prefix + name``).
    """
    if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", name):
        raise ValueError(f"`name`={name!r} must be a C identifier")
    if prefix and not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", prefix):
        raise ValueError(f"`prefix`={prefix!r} must be a C identifier prefix")
    names = [f.name() for f in functions]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ValueError(f"`functions` holds several Functions named {dup}; names must be unique")
    if not functions:
        raise ValueError("`functions` is empty")
    cg = ca.CodeGenerator(f"{name}.c", {"prefix": f"{name}_", "with_header": True})
    symbols = {}
    for f in functions:
        symbols[f.name()] = prefix + f.name()
        cg.add(_renamed(f, prefix + f.name()))
    with tempfile.TemporaryDirectory() as tmp:
        cg.generate(tmp + os.sep)
        src = _checked_source(Path(tmp) / f"{name}.c", cg.dump())
        hdr_path = Path(tmp) / f"{name}.h"
        hdr = hdr_path.read_text()
        if not hdr.endswith(_CASADI_TAIL):
            raise OutputError(f"casadi wrote {len(hdr):,} characters of {hdr_path} and not its end (a short write: a "
                              f"file-size limit or a full disk?)")
    return _postprocess(src), hdr, symbols


#: How casadi (3.8) ends a generated source and header: the close of their ``extern "C"`` block.
_CASADI_TAIL = '#ifdef __cplusplus\n} /* extern "C" */\n#endif\n'


def _checked_source(path: Path, body: str) -> str:
    """The source casadi meant to write to ``path``: its preamble, ``body`` (``CodeGenerator.dump()``, the same text
    in memory) and its tail. casadi writes without checking, so under a file-size limit (``ulimit -f``) or a full
    disk the file is cut short silently: the text is then rebuilt from memory when what was written is its exact
    beginning, else ``OutputError`` names the file. Either way a truncated text never reaches the cache key."""
    written = path.read_text()
    head = written.find(body[:256])
    if head >= 0 and written[head:head + len(body)] == body and written.endswith(_CASADI_TAIL):
        return written
    full = written[:head] + body + _CASADI_TAIL if head >= 0 else ""
    if not full or not full.startswith(written):
        raise OutputError(f"casadi wrote {len(written):,} characters of {path} where {len(body):,} or more were "
                          f"due, and not the text it generated (a short write: a file-size limit or a full disk?)")
    return full


def missing_compiler(compiler: str | None = None) -> str:
    """Why ``find_compiler(compiler)`` found nothing, as one sentence.

    Parameters
    ----------
    compiler : str, optional
        The compiler asked for, as for ``find_compiler``.

    Returns
    -------
    str
        The compiler that was asked for and not found, or that none of ``COMPILER_CANDIDATES`` is on ``PATH``.
    """
    asked = compiler or os.environ.get(COMPILER_ENV) or os.environ.get("CC")
    if asked:
        return f"the C compiler {asked!r} was not found"
    return f"no C compiler ({', '.join(COMPILER_CANDIDATES)}) on PATH; install one or set ${COMPILER_ENV}"


def source_files(items: Iterable, what: str) -> list[tuple[str, str]]:
    """Hand-written C files as (file name, text) pairs.

    Parameters
    ----------
    items : iterable
        Each a path (read now) or a ``(filename, text)`` pair; the names must be plain file names.
    what : str
        The argument's name, for the messages.

    Returns
    -------
    list of (str, str)
        The files, in order.
    """
    files = []
    for item in items:
        if isinstance(item, (str, os.PathLike)):
            p = Path(item)
            if not p.is_file():
                raise FileNotFoundError(f"`{what}` entry {str(p)!r} is not a file")
            files.append((p.name, p.read_text()))
        else:
            fname, text = item
            files.append((str(fname), str(text)))
    for fname, _ in files:
        if os.sep in fname or fname.startswith("."):
            raise ValueError(f"`{what}` file name {fname!r} must be a plain file name")
    return files
