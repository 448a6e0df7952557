"""Files written so that a kill at any moment leaves either the old complete file or the new complete one.

Every file the workbench writes goes through here: the bytes go to a temporary name in the destination's folder
(same file system, so the final ``os.replace`` is atomic on POSIX), are flushed and fsync'ed, then renamed into place.
A set of files that must stay consistent (a run's outputs) is staged in a temporary folder and published with
:func:`publish_folder`, or carries a manifest written last that :func:`read_manifest` checks.
"""

from __future__ import annotations

import contextlib
import ctypes
import hashlib
import io
import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from workbench.core.errors import WorkbenchError

__all__ = ["OutputError", "atomic_write_bytes", "atomic_write_text", "atomic_write_json", "json_safe", "atomic_path",
           "loads_json", "sha256_file", "check_writable_dir", "check_writable_file", "staged_folder",
           "read_manifest", "npz_bytes", "MANIFEST"]


class OutputError(WorkbenchError, OSError):
    """A destination cannot be written (missing permission, a folder where a file is expected, ...)."""


def _fsync_dir(folder: Path) -> None:
    with contextlib.suppress(OSError):
        fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


#: The low-level write of :func:`atomic_write_bytes` (``os.write``; a test replaces it to write short).
_os_write = os.write


def _check_size(tmp: Path, path: Path, expected: int | None) -> None:
    """``OutputError`` naming ``path`` when what is on disk at ``tmp`` is empty or not ``expected`` bytes."""
    size = tmp.stat().st_size
    if (expected is None and size == 0) or (expected is not None and size != expected):
        due = f"{expected:,} bytes" if expected is not None else "a non-empty file"
        raise OutputError(f"writing {path} fell short: {size:,} bytes reached the disk where {due} were due "
                          f"(a file-size limit or a full disk?); {path} is unchanged")


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, verify=None) -> Iterator[Path]:
    """A context manager for writers that want a file name (``savefig``, ``pq.write_table``): write there, then
    publish.

    The temporary file is in ``path``'s folder (created if missing), so the final rename is atomic; on normal exit it
    is fsync'ed, checked (not empty, and ``verify`` if given) and renamed onto ``path``, on an exception (an
    ``OutputError`` from the check included) it is removed and ``path`` is untouched.

    Parameters
    ----------
    path : str or os.PathLike
        The file to (re)write.
    verify : callable, optional
        Called with the temporary file once written and fsync'ed; raises (any exception) when what is on disk is not
        what was meant, e.g. by reading it back.

    Yields
    ------
    pathlib.Path
        The temporary file to write to (it ends with ``path``'s suffix, which some writers look at).

    Raises
    ------
    OutputError
        The file on disk is empty or ``verify`` refused it (the message names ``path``).

    Examples
    --------
    >>> import os, tempfile
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     with atomic_path(os.path.join(folder, "table.csv")) as tmp:
    ...         _ = tmp.write_text("t,q0\\n0,0.087\\n")
    ...     sorted(os.listdir(folder))
    ['table.csv']
    """
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    folder.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part" + path.suffix, dir=folder)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        try:
            yield tmp_path
        except OutputError:
            raise
        except OSError as exc:  # EFBIG, ENOSPC, ...: the file named, nothing partial left
            raise OutputError(f"cannot write {path} ({exc.strerror or exc}); {path} is unchanged") from None
        with open(tmp_path, "rb+") as fh:
            os.fsync(fh.fileno())
        if verify is None:
            _check_size(tmp_path, path, None)
        else:
            try:
                verify(tmp_path)
            except OutputError:
                raise
            except Exception as exc:
                raise OutputError(f"writing {path} fell short: what reached the disk does not read back "
                                  f"({type(exc).__name__}: {exc}); {path} is unchanged") from None
        os.chmod(tmp_path, 0o644)
        os.replace(tmp_path, path)
        _fsync_dir(folder)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp_path.unlink()


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically and checked: the one writer of every file the workbench writes itself.

    The bytes go to a temporary file beside ``path`` (every partial ``os.write`` continued), which is fsync'ed, then
    checked: its size on disk, and its sha256 read back against ``data``'s; only then is it renamed onto ``path``. A
    kill leaves the old file or the new one; a short write (a file-size limit, a full disk) is an ``OutputError``
    naming the file, and leaves no partial file.

    Parameters
    ----------
    path : str or os.PathLike
        The file.
    data : bytes
        Its new content.

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    OutputError
        Fewer bytes, or other bytes, reached the disk than ``data`` (``path`` is unchanged).
    """
    path = Path(path)
    data = bytes(data)

    def same(tmp: Path) -> None:
        _check_size(tmp, path, len(data))
        if sha256_file(tmp) != hashlib.sha256(data).hexdigest():
            raise OutputError(f"writing {path} went wrong: the bytes on disk differ from those written; {path} is "
                              f"unchanged")

    try:
        with atomic_path(path, verify=same) as tmp:
            fd = os.open(tmp, os.O_WRONLY | os.O_TRUNC)
            try:
                view, done = memoryview(data), 0
                while done < len(data):
                    n = _os_write(fd, view[done:])
                    if n <= 0:
                        break
                    done += n
            finally:
                os.close(fd)
    except OutputError:
        raise
    except OSError as exc:  # the folder or the temporary file could not be made
        raise OutputError(f"cannot write {path} ({exc.strerror or exc}); {path} is unchanged") from None
    return path


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically.

    Parameters
    ----------
    path : str or os.PathLike
        The file.
    text : str
        Its new content.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    return atomic_write_bytes(path, text.encode())


def json_safe(obj: Any) -> Any:
    """``obj`` with every non-finite float (NaN, inf, also numpy's) replaced by None, numpy scalars and arrays made
    plain: what strict JSON readers (JavaScript, jq) accept, where Python's ``json`` would write NaN or Infinity.

    Parameters
    ----------
    obj : object
        Dicts, lists, tuples, numbers, strings, numpy values, nested.

    Returns
    -------
    object
        The same structure, JSON-safe.

    Examples
    --------
    >>> json_safe({"gsn": float("inf"), "radius": [0.7, float("nan")]})
    {'gsn': None, 'radius': [0.7, None]}
    """
    import math

    import numpy as np

    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist())
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def atomic_write_json(path: str | os.PathLike, obj: Any, **dump_kwargs) -> Path:
    """Write ``obj`` as JSON (indented by 2 unless told otherwise, newline-terminated) to ``path`` atomically.

    Parameters
    ----------
    path : str or os.PathLike
        The file.
    obj : object
        Anything ``json.dumps`` takes.
    **dump_kwargs
        Passed to ``json.dumps`` (``default=``, ``indent=``, ...).

    Returns
    -------
    pathlib.Path
        ``path``.

    Examples
    --------
    >>> import json, os, tempfile
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     path = atomic_write_json(os.path.join(folder, "summary.json"), {"steps": 120})
    ...     json.loads(path.read_text())
    {'steps': 120}
    """
    dump_kwargs.setdefault("indent", 2)
    return atomic_write_text(path, json.dumps(obj, **dump_kwargs) + "\n")


def _unique_keys(pairs: list) -> dict:
    seen: dict = {}
    for key, value in pairs:
        if key in seen:
            raise ValueError(f"the key {key!r} appears twice in one object")
        seen[key] = value
    return seen


def loads_json(text: str) -> Any:
    """``json.loads`` for files a person may have written: an object that holds a key twice is refused (Python's
    ``json`` would keep the last silently).

    Parameters
    ----------
    text : str
        The JSON text.

    Returns
    -------
    object
        The value.

    Raises
    ------
    ValueError
        Malformed JSON (``json.JSONDecodeError``), or a key twice in one object (the message names it).

    Examples
    --------
    >>> loads_json('{"F0": 100, "F0": 200}')
    Traceback (most recent call last):
    ...
    ValueError: the key 'F0' appears twice in one object
    """
    return json.loads(text, object_pairs_hook=_unique_keys)


def sha256_file(path: str | os.PathLike) -> str:
    """The sha256 of a file's bytes, read in 1 MiB chunks.

    Parameters
    ----------
    path : str or os.PathLike
        The file.

    Returns
    -------
    str
        The hex digest.
    """
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def check_writable_dir(folder: str | os.PathLike, what: str = "--out") -> Path:
    """Create ``folder`` if missing and check that files can be created in it, before any work starts.

    Parameters
    ----------
    folder : str or os.PathLike
        The destination folder.
    what : str, optional
        What the messages call it (the command-line option, default ``"--out"``).

    Returns
    -------
    pathlib.Path
        ``folder``.

    Raises
    ------
    OutputError
        ``folder`` is a file, or cannot be created or written in.
    """
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise OutputError(f"`{what}`={str(folder)!r} exists and is not a folder")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        _remove_stale(folder, _WRITE_CHECK)
        with tempfile.NamedTemporaryFile(dir=folder, prefix=f"{_WRITE_CHECK}{os.getpid()}-"):
            pass
    except OSError as exc:
        raise OutputError(f"`{what}`={str(folder)!r} is not a writable folder ({exc.strerror or exc})") from None
    return folder


def check_writable_file(path: str | os.PathLike, what: str = "--out") -> Path:
    """Check that ``path`` names a file that can be (re)written: not a folder, its folder writable.

    Parameters
    ----------
    path : str or os.PathLike
        The destination file.
    what : str, optional
        What the messages call it (default ``"--out"``).

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    OutputError
        ``path`` is a folder, is not writable, or its folder cannot be written in.
    """
    path = Path(path)
    if path.is_dir():
        raise OutputError(f"`{what}`={str(path)!r} is a folder; give a file name")
    check_writable_dir(path.parent if str(path.parent) else Path("."), what=f"{what} folder")
    if path.exists() and not os.access(path, os.W_OK):
        raise OutputError(f"`{what}`={str(path)!r} is not writable")
    return path


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths atomically (Linux ``renameat2(RENAME_EXCHANGE)``); False where that is unavailable."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    at_fdcwd, rename_exchange = -100, 2
    return fn(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0


_STAGING = ".{name}.staging-"
_WRITE_CHECK = ".write-check-"


def _remove_stale(folder: Path, prefix: str) -> None:
    """Remove what runs killed before they finished left in ``folder``: entries named ``prefix`` + the pid of a
    process that is gone (staging folders, write checks)."""
    with contextlib.suppress(OSError):
        for item in folder.iterdir():
            if not item.name.startswith(prefix):
                continue
            pid = item.name[len(prefix):].split("-", 1)[0]
            if not pid.isdigit() or int(pid) == os.getpid():
                continue
            try:
                os.kill(int(pid), 0)
            except ProcessLookupError:
                if item.is_dir() and not item.is_symlink():
                    shutil.rmtree(item, ignore_errors=True)
                else:
                    item.unlink(missing_ok=True)
            except OSError:
                pass  # alive, another user's


@contextlib.contextmanager
def staged_folder(final: str | os.PathLike, owned: tuple[str, ...] | list[str] = ()) -> Iterator[Path]:
    """Stage a run's files in a fresh folder and publish them into ``final`` as one set, on success only.

    The files are written into the yielded folder; on normal exit a manifest ``MANIFEST.json`` (names and sha256)
    is added, files of ``final`` that the run did not write are hard-linked (or copied) in beside them, and the
    staged folder is swapped with ``final`` in one atomic ``renameat2(RENAME_EXCHANGE)``: a kill at any moment leaves
    ``final`` either as it was or complete with the new set. ``owned`` names files that belong to the run's set even
    when this run did not write them (an optional figure): they are not carried over from the old folder, so old and
    new outputs never mix. Where the exchange is unavailable (not Linux; ``final`` holds sub-folders, which are never
    moved; ``final`` is the working folder; its parent is not writable), the old manifest is removed, each file is
    renamed into place and the new manifest last, and :func:`read_manifest` tells a consistent set from an
    interrupted one. On an exception ``final`` is untouched. Staging folders of killed runs are removed by the next.

    Parameters
    ----------
    final : str or os.PathLike
        The destination folder (created if missing).
    owned : sequence of str, optional
        File names that belong to the run's set even when this run does not write them.

    Yields
    ------
    pathlib.Path
        The staging folder to write the run's files into (files only: sub-folders are not published).

    Raises
    ------
    OutputError
        ``final`` is a file or cannot be created.

    Examples
    --------
    >>> import os, tempfile
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     out = os.path.join(folder, "run")
    ...     with staged_folder(out) as stage:
    ...         _ = (stage / "walk.json").write_text("{}")
    ...     sorted(read_manifest(out))
    ['walk.json']
    """
    final = Path(final)
    if final.exists() and not final.is_dir():
        raise OutputError(f"`--out`={str(final)!r} exists and is not a folder")
    try:
        final.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"`--out`={str(final)!r} is not a writable folder ({exc.strerror or exc})") from None
    final = final.resolve()  # no write check inside final: a kill must leave nothing there but the old set
    _remove_stale(final.parent, _STAGING.format(name=final.name))
    _remove_stale(final, _STAGING.format(name=""))
    try:
        stage = Path(tempfile.mkdtemp(prefix=_STAGING.format(name=final.name) + f"{os.getpid()}-", dir=final.parent))
    except OSError:  # the parent is not writable: stage inside final (then files are renamed one by one)
        stage = Path(tempfile.mkdtemp(prefix=_STAGING.format(name="") + f"{os.getpid()}-", dir=final))
    try:
        yield stage
        manifest = {}
        for item in sorted(stage.iterdir()):
            if item.is_file():
                manifest[item.name] = sha256_file(item)
                # readable by all, as an ordinary file; an executable (a built test program) stays executable
                os.chmod(item, 0o755 if os.stat(item).st_mode & 0o100 else 0o644)
                with open(item, "rb+") as fh:
                    os.fsync(fh.fileno())
        atomic_write_json(stage / MANIFEST, {"files": manifest})
        skip = set(manifest) | set(owned) | {MANIFEST}
        entries = list(final.iterdir())
        cwd = Path.cwd().resolve()
        swapped = False
        if (stage.parent != final and not any(e.is_dir() and not e.is_symlink() for e in entries)
                and final != cwd and final not in cwd.parents):
            for e in entries:
                if e.name not in skip:
                    try:
                        os.link(e, stage / e.name, follow_symlinks=False)
                    except OSError:
                        shutil.copy2(e, stage / e.name, follow_symlinks=False)
            os.chmod(stage, os.stat(final).st_mode & 0o7777)
            _fsync_dir(stage)
            swapped = _exchange(stage, final)
        if not swapped:
            for name in [MANIFEST, *(n for n in owned if n not in manifest)]:
                with contextlib.suppress(FileNotFoundError):
                    (final / name).unlink()
            for name in manifest:
                os.replace(stage / name, final / name)
            os.replace(stage / MANIFEST, final / MANIFEST)
        _fsync_dir(final.parent)
        _fsync_dir(final)
    finally:
        shutil.rmtree(stage, ignore_errors=True)


#: The manifest file :func:`staged_folder` writes last: each published file's name and sha256.
MANIFEST = "MANIFEST.json"


def read_manifest(folder: str | os.PathLike) -> dict[str, str]:
    """The manifest of a folder written by :func:`staged_folder`, checked against the files.

    Parameters
    ----------
    folder : str or os.PathLike
        The published folder.

    Returns
    -------
    dict
        File name to sha256 of every file of the set.

    Raises
    ------
    OutputError
        The manifest cannot be read, or names a file that is missing or whose content differs (a run interrupted
        while publishing).
    """
    folder = Path(folder)
    try:
        files = json.loads((folder / MANIFEST).read_text())["files"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise OutputError(f"{folder}/{MANIFEST} cannot be read ({exc})") from None
    for name, digest in files.items():
        p = folder / name
        if not p.is_file() or sha256_file(p) != digest:
            raise OutputError(f"{p} does not match {folder}/{MANIFEST}: the run that wrote it was interrupted")
    return files


def npz_bytes(arrays: dict) -> bytes:
    """``np.savez_compressed`` into memory, so the file itself can be written atomically.

    Parameters
    ----------
    arrays : dict
        Name to array.

    Returns
    -------
    bytes
        The ``.npz`` file's content (for :func:`atomic_write_bytes`).
    """
    import numpy as np

    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return buf.getvalue()
