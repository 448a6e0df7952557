"""Compile ``casadi.Function`` objects to C once, cache the shared library, load it with ``casadi.external``.

One place in the package turns Functions into native code (:func:`compile_library`)::

    lib = compile_library([biped.forward_dynamics, biped.impact], "dynamics")
    fd = lib.functions["forward_dynamics"]        # casadi.external, same inputs/outputs as the original
    lib.path, lib.compile_time, lib.flags, lib.cached, lib.fallback

The build folder ``<cache>/<name>-<key[:20]>`` is keyed by the sha256 of the generated and extra sources, the CasADi
version, the compiler's path and ``--version`` text, the flags and the platform, so a stale library is never loaded;
a second call with the same inputs loads the existing library (``cached=True``).

The cache entry is trusted only whole. A build runs in a fresh temporary folder ``<cache>/.<name>-XXXXXXXX`` and is
published by renaming that folder into place, so no process ever loads a partial library; ``build.json`` records the
key and the library's size and sha256, which are checked before every load (``dlopen`` of a truncated library
faults with SIGBUS rather than failing). A damaged entry (a library missing, truncated or overwritten, a
``build.json`` missing, unreadable or for another key) is rebuilt once and replaced whole (an atomic
``renameat2(RENAME_EXCHANGE)`` on Linux, else renamed aside and the new folder renamed in); nothing in a published
entry is ever modified in place, since other processes may have it mapped. Several processes building the same key
at once each build, the first rename wins and the others load the winner's (identical) library. The temporary
folder is removed on any exception (Ctrl-C included; the compiler's whole process group is killed first, as it is
after ``COMPILE_TIMEOUT``); one left by a killed build is removed by a later build of the same name (see ``_sweep``).

If no compiler is found, or compiling or loading fails (a damaged entry whose rebuild fails too, a cache folder that
cannot be written), the result holds the original Functions instead (``fallback=True``, ``path=None``) and ONE
:class:`CodegenFallbackWarning` says why.

A C driver compiled into the same library (``extra_sources``) calls the generated functions through casadi's C API,
e.g. ``closed_loop(arg, res, iw, w, 0)`` with work arrays sized by ``closed_loop_work(&sz_arg, &sz_res, &sz_iw,
&sz_w)``, and is reached from Python with ``ctypes.CDLL(lib.path)``. Benchmarks: ``workbench.bench.dynamics``.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import platform
import shutil
import signal
import socket
import subprocess
import tempfile
import time
import warnings
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca

from workbench.codegen.csource import (
    COMPILER_ENV,
    compiler_version,
    find_compiler,
    generate_source,
    missing_compiler,
    source_files,
)
from workbench.core.errors import WorkbenchError
from workbench.core.fileio import _exchange, atomic_write_json, atomic_write_text, sha256_file

__all__ = [
    "CompiledLibrary", "CodegenFallbackWarning", "CompileError", "DEFAULT_FLAGS", "CACHE_ENV", "COMPILER_ENV",
    "compile_library", "generate_source", "find_compiler", "compiler_version",
    "default_cache_dir",
]

#: Flags of every cached build (recorded on the result and in ``build.json``).
DEFAULT_FLAGS: tuple[str, ...] = ("-O3", "-fPIC", "-shared")
#: Libraries linked after the sources.
LINK_LIBS: tuple[str, ...] = ("-lm",)
#: Environment variable naming the cache folder (see ``default_cache_dir``).
CACHE_ENV = "WORKBENCH_CACHE_DIR"
_CACHE_LAYOUT = "1"  # bump when the folder layout or the post-processing changes
#: Seconds one compiler run may take before it is killed (and the build falls back).
COMPILE_TIMEOUT = 600.0
#: Seconds after which an untouched temporary build folder is abandoned and removed (see ``_sweep``).
STALE_AGE = 3600.0
_OWNER = "owner.json"  # in a temporary build folder: the host, pid namespace and pid of the building process


class CodegenFallbackWarning(RuntimeWarning):
    """Compiled evaluation is unavailable (no compiler, or a failed build); CasADi's interpreter is used instead."""


class CompileError(WorkbenchError, RuntimeError):
    """The C compiler rejected the generated code (raised only where no fallback is wanted, e.g. the export)."""


@dataclass(frozen=True)
class CompiledLibrary:
    """A shared library built from casadi Functions (or, with ``fallback``, the original Functions).

    ``lib[name]`` is ``lib.functions[name]``.

    Attributes
    ----------
    name : str
        The library's name (``lib<name>.so``).
    functions : dict
        Function name -> ``casadi.external`` (the original Function on fallback), same inputs and outputs.
    path, directory, header : pathlib.Path or None
        The ``.so``, its cache folder and the generated header (None on fallback).
    compile_time, build_time, codegen_time : float
        Seconds compiling in this call (0 for a cache hit), of the cached build when it was made, generating C.
    flags, command : tuple of str
        The compiler flags, and the whole command of the build.
    compiler, compiler_version : str
        The compiler's absolute path (None on fallback) and its ``--version`` text.
    key : str
        The sha256 cache key.
    cached : bool
        Loaded from an existing cache entry.
    fallback : bool
        Compiled evaluation is unavailable; ``functions`` are the originals.
    message : str
        Why it fell back, or which damaged entry was rebuilt ('' otherwise).
    symbols : dict
        Function name -> C symbol.
    """

    name: str
    functions: dict
    path: Path | None = None
    directory: Path | None = None
    header: Path | None = None
    compile_time: float = 0.0
    build_time: float = 0.0
    codegen_time: float = 0.0
    flags: tuple = DEFAULT_FLAGS
    command: tuple = ()
    compiler: str | None = None
    compiler_version: str = ""
    key: str = ""
    cached: bool = False
    fallback: bool = False
    message: str = ""
    symbols: dict = field(default_factory=dict)

    def __getitem__(self, name: str) -> ca.Function:
        return self.functions[name]

    def summary(self) -> dict:
        """What was built and how; ``report()`` formats it.

        Returns
        -------
        dict
            JSON-ready: name, functions (names), path and directory (str or None), compile_time_s, build_time_s,
            codegen_time_s, flags, compiler, key, cached, fallback, message.
        """
        return {"name": self.name, "functions": list(self.functions), "path": str(self.path) if self.path else None,
                "directory": str(self.directory) if self.directory else None, "compile_time_s": self.compile_time,
                "build_time_s": self.build_time, "codegen_time_s": self.codegen_time, "flags": list(self.flags),
                "compiler": self.compiler, "key": self.key, "cached": self.cached, "fallback": self.fallback,
                "message": self.message}

    def report(self) -> str:
        """``summary()`` as one line.

        Returns
        -------
        str
            ``<name>: N functions, compiled in ... s (<flags>, <compiler>), <path>``, or the fallback's reason.
        """
        s = self.summary()
        if s["fallback"]:
            return f"{s['name']}: CasADi interpreter (fallback): {s['message']}"
        how = "cache hit" if s["cached"] else f"compiled in {s['compile_time_s']:.2f} s"
        return (f"{s['name']}: {len(s['functions'])} functions, {how} ({' '.join(s['flags'])}, {s['compiler']}), "
                f"{s['path']}" + (f" ({s['message']})" if s["message"] else ""))


def default_cache_dir() -> Path:
    """The build cache's folder (not created here).

    Returns
    -------
    pathlib.Path
        ``$WORKBENCH_CACHE_DIR``, else ``$XDG_CACHE_HOME/biped-workbench``, else ``~/.cache/biped-workbench``.
    """
    env = os.environ.get(CACHE_ENV)
    if env:
        return Path(env).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg).expanduser() if xdg else Path.home() / ".cache"
    return base / "biped-workbench"


def _fallback(name, functions, message, codegen_time=0.0, flags=DEFAULT_FLAGS, key="") -> CompiledLibrary:
    warnings.warn(f"compiled evaluation of `{name}` is unavailable, using CasADi's interpreter instead: {message}",
                  CodegenFallbackWarning, stacklevel=3)
    return CompiledLibrary(name=name, functions={f.name(): f for f in functions}, codegen_time=codegen_time,
                           flags=tuple(flags), key=key, fallback=True, message=message)


class _BuildFailed(Exception):
    """A build that cannot complete; its text becomes the fallback message."""


def _entry_problem(folder: Path, name: str, key: str) -> tuple[dict | None, str]:
    """``(build.json, "")`` if ``folder`` holds a complete build of ``key``, else ``(None, what is wrong)``.

    Run before every ``dlopen``: a library shorter than its ELF headers say makes the loader fault (SIGBUS) instead
    of failing, so the size and sha256 recorded at build time are compared first.
    """
    meta_file, so = folder / "build.json", folder / f"lib{name}.so"
    if not folder.is_dir():
        return None, f"{folder} is not a folder"
    try:
        meta = json.loads(meta_file.read_text())
    except FileNotFoundError:
        return None, f"{meta_file} is missing"
    except (OSError, ValueError) as exc:
        return None, f"{meta_file} cannot be read ({exc})"
    if not isinstance(meta, dict) or meta.get("key") != key:
        got = meta.get("key") if isinstance(meta, dict) else None
        return None, f"{meta_file} records the key {str(got)[:20]!r}, not {key[:20]!r}"
    size, digest = meta.get("size"), meta.get("sha256")
    if not isinstance(size, int) or not isinstance(digest, str):
        return None, f"{meta_file} records no library size and sha256 (an older workbench wrote it)"
    try:
        actual = os.stat(so).st_size
        if actual != size:
            return None, f"{so} is {actual} bytes, {meta_file.name} records {size} (truncated or overwritten)"
        if sha256_file(so) != digest:
            return None, f"{so} does not match the sha256 in {meta_file.name} (overwritten)"
    except FileNotFoundError:
        return None, f"{so} is missing"
    except OSError as exc:
        return None, f"{so} cannot be read ({exc})"
    return meta, ""


def _pid_namespace() -> str:
    try:
        return os.readlink("/proc/self/ns/pid")
    except OSError:
        return ""


def _owner_gone(folder: Path) -> bool:
    """True if the owner record of a build folder names a process of this host and pid namespace that has ended."""
    try:
        owner = json.loads((folder / _OWNER).read_text())
        if owner["host"] != socket.gethostname() or owner["pidns"] != _pid_namespace() or not _pid_namespace():
            return False
        os.kill(int(owner["pid"]), 0)
    except ProcessLookupError:
        return True
    except (OSError, ValueError, KeyError, TypeError):  # no record (yet), another user's process, unreadable
        return False
    return False


def _sweep(root: Path, name: str) -> None:
    """Remove the temporary build folders ``.<name>-*`` that no live build owns.

    A folder goes when its owner record names this host, this pid namespace and a pid that no longer runs (a build
    killed with SIGKILL), or when nothing has been written into it for ``STALE_AGE`` (1 h, six times
    ``COMPILE_TIMEOUT``: a live build writes into its folder when it starts and when the compiler finishes, so it
    is never that old). Pids of other hosts or containers sharing the cache are never trusted, and a reused pid only
    delays the removal until the age rule applies; a folder without its record yet (just created) is young.
    """
    try:
        candidates = list(root.glob(f".{name}-*"))
    except OSError:
        return
    now = time.time()
    for folder in candidates:
        try:
            stale = now - folder.lstat().st_mtime > STALE_AGE
        except OSError:
            continue
        if stale or _owner_gone(folder):
            _remove(folder)


def _remove(path: Path | None) -> None:
    if path is None:
        return
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        with contextlib.suppress(OSError):
            path.unlink()


def _compile(command: Sequence[str], cwd: Path, cc: str) -> tuple[float, str]:
    """Run the compiler in its own process group; on a timeout or any exception (Ctrl-C) the whole group is killed
    (the driver's cc1/as/ld too, so nothing keeps writing into a folder being removed). Returns (time, output)."""
    t0 = time.perf_counter()
    try:
        proc = subprocess.Popen(command, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                start_new_session=True)
    except OSError as exc:
        raise _BuildFailed(f"running {cc} failed ({exc})") from None
    with proc:
        try:
            out, _ = proc.communicate(timeout=COMPILE_TIMEOUT)
        except BaseException as exc:
            with contextlib.suppress(OSError):
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
            if isinstance(exc, subprocess.TimeoutExpired):
                raise _BuildFailed(f"{' '.join(command)} did not finish within {COMPILE_TIMEOUT:g} s") from None
            raise
    if proc.returncode != 0:
        raise _BuildFailed(f"{' '.join(command)} exited with {proc.returncode}:\n{(out or '').strip()[-2000:]}")
    return time.perf_counter() - t0, out


def _publish(tmp: Path, final: Path, name: str, key: str, replace: bool, asides: list) -> bool:
    """Move the finished build ``tmp`` to ``final``; True if it is now there, False if another process's equally
    valid build of the same key got there first (use that one).

    A damaged ``final`` (or any, with ``replace``) is swapped out whole: ``renameat2(RENAME_EXCHANGE)`` where
    available (``tmp`` then holds the old entry), else ``final`` is renamed aside and ``tmp`` renamed in. Nothing is
    written into an existing folder, so a library some process has mapped is never modified in place.
    """
    for _ in range(4):
        try:
            os.rename(tmp, final)
            return True
        except OSError:
            if not os.path.lexists(final):
                raise
        if not replace and _entry_problem(final, name, key)[0] is not None:
            return False
        if _exchange(tmp, final):
            return True
        aside = Path(tempfile.mkdtemp(prefix=f".{name}-", dir=final.parent))
        asides.append(aside)
        try:
            os.rename(final, aside)  # replaces the empty ``aside``
        except FileNotFoundError:  # someone else moved it meanwhile
            pass
        replace = False  # what is at ``final`` from now on was published by another process
    raise OSError(f"cannot move {tmp} to {final}: other processes keep replacing it")


def compile_library(functions: Sequence[ca.Function], name: str, *, prefix: str = "",
                    extra_sources: Iterable = (), extra_headers: Iterable = (), cache_dir: str | Path | None = None,
                    compiler: str | None = None, flags: Sequence[str] = DEFAULT_FLAGS,
                    force: bool = False) -> CompiledLibrary:
    """Generate, compile (once) and load ``functions`` as ``lib<name>.so``; see the module docstring for the cache.

    Parameters
    ----------
    functions : sequence of casadi.Function
        The Functions, with unique names.
    name : str
        A C identifier: the library's name and the prefix of casadi's internal helpers.
    prefix : str
        Prepended to each Function's name for its C symbol; with the default "" the loaded Functions have exactly
        the original names.
    extra_sources : iterable
        Hand-written C compiled into the library, each a path or a ``(filename, text)`` pair; it may
        ``#include "<name>.h"`` and any ``extra_headers``.
    extra_headers : iterable
        Headers placed beside the sources, given the same way.
    cache_dir : str or os.PathLike, optional
        The cache folder (default: ``default_cache_dir()``).
    compiler : str, optional
        The C compiler (default: ``find_compiler()``'s choice).
    flags : sequence of str
        Compiler flags (``-lm`` is linked after the sources).
    force : bool
        Rebuild and replace the cache entry even if it is valid.

    Returns
    -------
    CompiledLibrary
        The loaded library, or (``fallback=True``, after one ``CodegenFallbackWarning``) the original Functions.
    """
    functions = list(functions)
    flags = tuple(flags)
    t0 = time.perf_counter()
    src, hdr, symbols = generate_source(functions, name, prefix)
    extras = source_files(extra_sources, "extra_sources")
    headers = source_files(extra_headers, "extra_headers")
    codegen_time = time.perf_counter() - t0

    cc = find_compiler(compiler)
    if cc is None:
        return _fallback(name, functions, missing_compiler(compiler), codegen_time, flags)
    try:
        version = compiler_version(cc)
    except (OSError, subprocess.SubprocessError) as exc:
        return _fallback(name, functions, f"the C compiler {cc} does not run ({exc})", codegen_time, flags)

    h = hashlib.sha256()
    for part in (_CACHE_LAYOUT, name, src, hdr, ca.__version__, cc, version, "\0".join(flags + LINK_LIBS),
                 platform.machine(), platform.system()):
        h.update(part.encode())
        h.update(b"\0")
    for fname, text in extras + headers:
        h.update(f"{fname}\0{text}\0".encode())
    key = h.hexdigest()

    root = Path(cache_dir).expanduser() if cache_dir is not None else default_cache_dir()
    final = root / f"{name}-{key[:20]}"
    so = final / f"lib{name}.so"
    _sweep(root, name)

    def load() -> dict:
        return {f.name(): ca.external(symbols[f.name()], str(so)) for f in functions}

    def result(loaded, meta, cached, compile_time, message="") -> CompiledLibrary:
        return CompiledLibrary(
            name=name, functions=loaded, path=so, directory=final, header=final / f"{name}.h",
            compile_time=compile_time, build_time=float(meta.get("compile_time", compile_time)),
            codegen_time=codegen_time, flags=flags, command=tuple(meta.get("command", ())), compiler=cc,
            compiler_version=version, key=key, cached=cached, symbols=symbols, message=message)

    damage = ""  # what is wrong with the existing entry: it is rebuilt once and replaced
    if not force and os.path.lexists(final):
        meta, damage = _entry_problem(final, name, key)
        if meta is not None:
            try:
                loaded = load()
            except RuntimeError as exc:  # the very bytes that were built: a rebuild would fail the same way
                return _fallback(name, functions, f"loading {so} failed ({exc})", codegen_time, flags, key)
            return result(loaded, meta, True, 0.0)
    damaged = f"the cache entry {final} was damaged ({damage})" if damage else ""

    def fail(why: str) -> CompiledLibrary:
        return _fallback(name, functions, f"{damaged}; rebuilding it failed: {why}" if damage else why,
                         codegen_time, flags, key)

    # Build in a fresh ``.<name>-XXXX`` folder; only renaming the whole folder publishes the library, so no process
    # ever loads a partial file. Whatever happens (a failed build, Ctrl-C), the temporary folders are removed.
    tmp, asides = None, []
    try:
        try:
            root.mkdir(parents=True, exist_ok=True)
            tmp = Path(tempfile.mkdtemp(prefix=f".{name}-", dir=root))
            atomic_write_json(tmp / _OWNER, {"pid": os.getpid(), "host": socket.gethostname(),
                                             "pidns": _pid_namespace()})
            for fname, text in ((f"{name}.c", src), (f"{name}.h", hdr), *extras, *headers):
                atomic_write_text(tmp / fname, text)  # checked: a short write names its file
        except OSError as exc:
            return fail(f"cannot write the cache folder {root} ({exc})")
        command = (cc, *flags, "-I.", f"{name}.c", *(f for f, _ in extras), "-o", so.name, *LINK_LIBS)
        try:
            compile_time, _ = _compile(command, tmp, cc)
            built = tmp / so.name
            size = built.stat().st_size if built.is_file() else 0
            if size == 0:
                wrote = "an empty" if built.is_file() else "no"
                raise _BuildFailed(f"{' '.join(command)} exited with 0 but wrote {wrote} {so.name}")
            with open(built, "rb") as fh:
                os.fsync(fh.fileno())
            meta = {"key": key, "name": name, "size": size, "sha256": sha256_file(built), "casadi": ca.__version__,
                    "compiler": cc, "compiler_version": version, "flags": list(flags), "command": list(command),
                    "compile_time": compile_time, "symbols": symbols, "functions": [f.name() for f in functions]}
            atomic_write_json(tmp / "build.json", meta, indent=1)
            (tmp / _OWNER).unlink()
            _publish(tmp, final, name, key, force, asides)
        except _BuildFailed as exc:
            return fail(str(exc))
        except OSError as exc:
            return fail(f"cannot store the build in {final} ({exc})")
    finally:
        for folder in (tmp, *asides):
            _remove(folder)

    meta, problem = _entry_problem(final, name, key)  # ours, or the identical build of a process that was faster
    if meta is None:
        return fail(f"the new build is damaged {'too' if damage else 'at once'}: {problem}")
    try:
        loaded = load()
    except RuntimeError as exc:
        return fail(f"loading {so} failed ({exc})")
    return result(loaded, meta, False, compile_time, f"{damaged}; rebuilt and replaced it" if damage else "")


