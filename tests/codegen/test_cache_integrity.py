"""The build cache survives damage: a truncated, emptied, overwritten or deleted library, a missing or invalid
``build.json``, interrupted and concurrent builds. Every case uses a real compiler on a tiny Function."""

from __future__ import annotations

import json
import os
import signal
import socket
import stat
import subprocess
import sys
import time
import warnings
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from workbench.codegen import cache as codegen
from workbench.core.fileio import sha256_file

pytestmark = [pytest.mark.codegen,
              pytest.mark.skipif(codegen.find_compiler() is None, reason="no C compiler")]

NAME = "tiny"
X0 = np.array([0.3, -0.2])

# Built the same way in this process and in the child processes.
_FUNCTION = """
x = ca.SX.sym("x", 2)
f = ca.Function("tiny", [x], [ca.vertcat(ca.sin(x[0]) * x[1], x[0] ** 2 + ca.exp(x[1]))], ["x"], ["y"])
"""

# One compile_library call in a fresh interpreter (so a SIGBUS shows as a negative return code, not a dead pytest);
# prints what it got and how many times it ran the compiler.
_CHILD = """
import json, subprocess, sys, warnings
import casadi as ca
import numpy as np
from workbench.codegen import cache as codegen
""" + _FUNCTION + """
compiles = []
class Counting(subprocess.Popen):
    def __init__(self, args, *a, **k):
        if "--version" not in args:
            compiles.append(list(args))
        super().__init__(args, *a, **k)
subprocess.Popen = Counting
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    lib = codegen.compile_library([f], "tiny", cache_dir=sys.argv[1])
y = np.array(lib.functions["tiny"](np.array([0.3, -0.2])), dtype=float).ravel().tolist()
print(json.dumps({"cached": lib.cached, "fallback": lib.fallback, "path": str(lib.path), "message": lib.message,
                  "y": y, "compiles": len(compiles), "warnings": [str(w.message) for w in caught]}))
"""


def _tiny() -> ca.Function:
    scope = {"ca": ca}
    exec(_FUNCTION, scope)
    return scope["f"]


def _expected() -> np.ndarray:
    return np.array(_tiny()(X0), dtype=float).ravel()


def _child(cache: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", _CHILD, str(cache)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _result(proc: subprocess.Popen) -> dict:
    out, err = proc.communicate(timeout=300)
    how = f" (signal {signal.Signals(-proc.returncode).name})" if proc.returncode < 0 else ""
    assert proc.returncode == 0, f"the child exited with {proc.returncode}{how}:\n{err[-3000:]}"
    return json.loads(out.strip().splitlines()[-1])


def _run_child(cache: Path) -> dict:
    return _result(_child(cache))


class _CountCompiles:
    """Counts compiler runs (not ``--version``) through ``subprocess.Popen``."""

    def __init__(self, monkeypatch):
        self.calls = []
        calls, base = self.calls, subprocess.Popen

        class Counting(base):
            def __init__(self, args, *a, **k):
                if "--version" not in args:
                    calls.append(list(args))
                super().__init__(args, *a, **k)

        monkeypatch.setattr(subprocess, "Popen", Counting)


def _entries(cache: Path) -> list[Path]:
    return sorted(cache.glob(f"{NAME}-*"))


def _leftovers(cache: Path) -> list[Path]:
    return sorted(cache.glob(f".{NAME}-*"))


def _assert_valid_entry(cache: Path) -> Path:
    """The one cache entry is complete: build.json records the library's size and sha256; nothing else is left."""
    entries = _entries(cache)
    assert len(entries) == 1, f"expected one cache entry, found {entries}"
    assert not _leftovers(cache), f"temporary build folders left behind: {_leftovers(cache)}"
    so = entries[0] / f"lib{NAME}.so"
    meta = json.loads((entries[0] / "build.json").read_text())
    assert meta["size"] == so.stat().st_size and meta["sha256"] == sha256_file(so)
    assert entries[0].name == f"{NAME}-{meta['key'][:20]}"
    return so


def _truncate_half(so: Path, meta: Path) -> None:
    os.truncate(so, so.stat().st_size // 2)


def _zero_length(so: Path, meta: Path) -> None:
    os.truncate(so, 0)


def _garbage(so: Path, meta: Path) -> None:  # same size, other bytes
    with open(so, "r+b") as fh:
        fh.write(np.random.default_rng(1).bytes(so.stat().st_size))


def _delete_library(so: Path, meta: Path) -> None:
    so.unlink()


def _delete_build_json(so: Path, meta: Path) -> None:
    meta.unlink()


def _invalid_build_json(so: Path, meta: Path) -> None:
    meta.write_text('{"key": "abc", ')


def _wrong_key(so: Path, meta: Path) -> None:
    data = json.loads(meta.read_text())
    data["key"] = "0" * 64
    meta.write_text(json.dumps(data))


DAMAGES = {"truncated": _truncate_half, "zero-length": _zero_length, "garbage": _garbage,
           "deleted-library": _delete_library, "deleted-build-json": _delete_build_json,
           "invalid-build-json": _invalid_build_json, "wrong-key": _wrong_key}


def _build_then_damage(cache: Path, damage) -> tuple[Path, dict]:
    """Build in a child (this process never maps the file that is then damaged in place), then damage it."""
    first = _run_child(cache)
    assert not first["fallback"] and not first["cached"] and first["compiles"] == 1, first
    so = Path(first["path"])
    damage(so, so.parent / "build.json")
    return so, first


@pytest.mark.parametrize("damage", list(DAMAGES), ids=list(DAMAGES))
def test_damaged_entry_is_rebuilt_once_and_replaced(tmp_path, monkeypatch, damage):
    so, first = _build_then_damage(tmp_path, DAMAGES[damage])
    expected = _expected()
    np.testing.assert_allclose(first["y"], expected, rtol=1e-14)
    if damage == "truncated":  # the load that used to SIGBUS runs in a child
        second = _run_child(tmp_path)
        assert not second["fallback"] and not second["cached"], second
        assert second["compiles"] == 1 and not second["warnings"], second
        assert "damaged" in second["message"] and str(so) in second["message"], second["message"]
        np.testing.assert_allclose(second["y"], expected, rtol=1e-14)
    else:
        counter = _CountCompiles(monkeypatch)
        with warnings.catch_warnings():
            warnings.simplefilter("error", codegen.CodegenFallbackWarning)
            lib = codegen.compile_library([_tiny()], NAME, cache_dir=tmp_path)
        assert not lib.fallback and not lib.cached and len(counter.calls) == 1
        assert lib.path == so and "damaged" in lib.message, lib.message
        np.testing.assert_allclose(np.array(lib.functions[NAME](X0), dtype=float).ravel(), expected, rtol=1e-14)
        monkeypatch.undo()
    assert _assert_valid_entry(tmp_path) == so
    counter = _CountCompiles(monkeypatch)
    third = codegen.compile_library([_tiny()], NAME, cache_dir=tmp_path)
    assert third.cached and not third.fallback and not counter.calls and third.message == ""
    np.testing.assert_allclose(np.array(third.functions[NAME](X0), dtype=float).ravel(), expected, rtol=1e-14)


def test_damaged_entry_is_replaced_without_rename_exchange(tmp_path, monkeypatch):
    """Where renameat2(RENAME_EXCHANGE) is unavailable the damaged folder is renamed aside, then the new one in."""
    so, _ = _build_then_damage(tmp_path, _garbage)
    monkeypatch.setattr(codegen, "_exchange", lambda a, b: False)
    lib = codegen.compile_library([_tiny()], NAME, cache_dir=tmp_path)
    assert not lib.fallback and not lib.cached and lib.path == so
    _assert_valid_entry(tmp_path)
    np.testing.assert_allclose(np.array(lib.functions[NAME](X0), dtype=float).ravel(), _expected(), rtol=1e-14)


def test_rebuilt_entry_that_is_damaged_too_falls_back_once(tmp_path, monkeypatch):
    _build_then_damage(tmp_path, _zero_length)
    real = codegen._entry_problem

    def always_bad(folder, name, key):  # the fresh build is reported bad as well
        problem = real(folder, name, key)[1]
        return None, problem or f"{folder / 'libtiny.so'} fails the check (test)"

    monkeypatch.setattr(codegen, "_entry_problem", always_bad)
    counter = _CountCompiles(monkeypatch)
    with pytest.warns(codegen.CodegenFallbackWarning, match="0 bytes") as record:
        lib = codegen.compile_library([_tiny()], NAME, cache_dir=tmp_path)
    assert len(record) == 1 and len(counter.calls) == 1, "expected one rebuild and one warning"
    assert lib.fallback and "fails the check" in lib.message
    np.testing.assert_allclose(np.array(lib.functions[NAME](X0), dtype=float).ravel(), _expected(), rtol=1e-14)
    assert not _leftovers(tmp_path)


def test_force_rebuilds_into_a_new_file(tmp_path, monkeypatch):
    """``force`` publishes a new folder; the library this process has mapped is never rewritten in place."""
    first = codegen.compile_library([_tiny()], NAME, cache_dir=tmp_path)
    ino = first.path.stat().st_ino
    counter = _CountCompiles(monkeypatch)
    again = codegen.compile_library([_tiny()], NAME, cache_dir=tmp_path, force=True)
    assert not again.cached and len(counter.calls) == 1 and again.path == first.path
    assert _assert_valid_entry(tmp_path).stat().st_ino != ino
    np.testing.assert_allclose(np.array(again.functions[NAME](X0), dtype=float).ravel(), _expected(), rtol=1e-14)


@pytest.mark.parametrize("start", ["empty", "damaged"])
def test_concurrent_builds_agree_and_leave_one_entry(tmp_path, start):
    if start == "damaged":
        _build_then_damage(tmp_path, _garbage)
    procs = [_child(tmp_path) for _ in range(3)]
    results = [_result(p) for p in procs]
    assert all(not r["fallback"] for r in results), [r["message"] for r in results]
    assert len({r["path"] for r in results}) == 1
    assert 1 <= sum(r["compiles"] for r in results) <= 3
    for r in results:
        np.testing.assert_allclose(r["y"], _expected(), rtol=1e-14)
    _assert_valid_entry(tmp_path)
    assert codegen.compile_library([_tiny()], NAME, cache_dir=tmp_path).cached


def _fake_compiler(tmp_path: Path, body: str) -> Path:
    """A "compiler" that answers --version and otherwise runs ``body`` (bash; $out is the -o argument)."""
    script = tmp_path / "fakecc"
    script.write_text('#!/bin/bash\nif [ "$1" = --version ]; then echo "fakecc 1.0"; exit 0; fi\n'
                      'out=""; prev=""; for a in "$@"; do [ "$prev" = -o ] && out="$a"; prev="$a"; done\n' + body)
    script.chmod(script.stat().st_mode | stat.S_IXUSR)
    return script


# Writes part of the library, then waits on a grandchild (as gcc waits on cc1 and ld); records both pids.
_SLOW_BODY = 'echo partial > "$out"\nsleep 20 &\necho $! > "{pids}"\necho $$ >> "{pids}"\nwait\n'



def _dead(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return True
    return state in ("Z", "X")


def _wait_dead(pids: list[int], timeout: float = 5.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if all(_dead(p) for p in pids):
            return True
        time.sleep(0.05)
    return False


def test_interrupted_compile_leaves_nothing_and_stops_the_compiler(tmp_path):
    cache, pids = tmp_path / "cache", tmp_path / "pids"
    cc = _fake_compiler(tmp_path, _SLOW_BODY.format(pids=pids))

    def interrupt(signum, frame):
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGALRM, interrupt)
    try:
        signal.setitimer(signal.ITIMER_REAL, 1.5)
        with pytest.raises(KeyboardInterrupt):
            codegen.compile_library([_tiny()], NAME, cache_dir=cache, compiler=str(cc))
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
    assert not _leftovers(cache) and not _entries(cache), list(cache.iterdir())
    assert _wait_dead([int(p) for p in pids.read_text().split()]), "the compiler kept running after the interrupt"


def test_compile_timeout_falls_back_and_leaves_nothing(tmp_path, monkeypatch):
    cache, pids = tmp_path / "cache", tmp_path / "pids"
    cc = _fake_compiler(tmp_path, _SLOW_BODY.format(pids=pids))
    monkeypatch.setattr(codegen, "COMPILE_TIMEOUT", 1.0, raising=False)
    with pytest.warns(codegen.CodegenFallbackWarning, match="did not finish within 1 s") as record:
        lib = codegen.compile_library([_tiny()], NAME, cache_dir=cache, compiler=str(cc))
    assert sum(r.category is codegen.CodegenFallbackWarning for r in record) == 1 and lib.fallback
    assert not _leftovers(cache) and not _entries(cache), list(cache.iterdir())
    assert _wait_dead([int(p) for p in pids.read_text().split()]), "the compiler kept running after the timeout"


def test_failed_or_empty_build_leaves_no_temporary_folder(tmp_path):
    x = ca.SX.sym("x")
    f = ca.Function("g", [x], [2 * x], ["x"], ["y"])
    with pytest.warns(codegen.CodegenFallbackWarning, match="exited with"):
        codegen.compile_library([f], NAME, cache_dir=tmp_path, extra_sources=[("broken.c", "this is not C;\n")])
    assert not _leftovers(tmp_path) and not _entries(tmp_path)
    cc = _fake_compiler(tmp_path, ': > "$out"\n')  # exits 0 with an empty library
    with pytest.warns(codegen.CodegenFallbackWarning, match="empty") as record:
        lib = codegen.compile_library([f], NAME, cache_dir=tmp_path / "c2", compiler=str(cc))
    assert len(record) == 1 and lib.fallback
    assert not _leftovers(tmp_path / "c2") and not _entries(tmp_path / "c2")


def _owned_folder(cache: Path, suffix: str, pid: int, age: float = 0.0) -> Path:
    folder = cache / f".{NAME}-{suffix}"
    folder.mkdir(parents=True)
    (folder / f"{NAME}.c").write_text("/* half-written */")
    (folder / codegen._OWNER).write_text(json.dumps({"pid": pid, "host": socket.gethostname(),
                                                     "pidns": codegen._pid_namespace()}))
    if age:
        t = time.time() - age
        os.utime(folder, (t, t))
    return folder


def test_stale_temporary_folders_are_swept(tmp_path):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    old = _owned_folder(tmp_path, "old0001", os.getpid(), age=2 * 3600)       # untouched for 2 h
    killed = _owned_folder(tmp_path, "kill001", dead.pid)                      # its builder is gone (SIGKILL)
    live = _owned_folder(tmp_path, "live001", os.getpid())                     # a build in progress
    elsewhere = tmp_path / f".{NAME}-othr001"                                  # another host's build: age rule only
    elsewhere.mkdir()
    (elsewhere / codegen._OWNER).write_text(json.dumps({"pid": dead.pid, "host": "elsewhere", "pidns": "x"}))
    no_owner = tmp_path / f".{NAME}-nown001"                                   # just created, owner not yet written
    no_owner.mkdir()
    other_name = tmp_path / ".other-old0001"                                   # another library's build
    other_name.mkdir()
    t = time.time() - 2 * 3600
    os.utime(other_name, (t, t))
    lib = codegen.compile_library([_tiny()], NAME, cache_dir=tmp_path)
    assert not lib.fallback
    assert not old.exists() and not killed.exists()
    assert live.exists() and elsewhere.exists() and no_owner.exists() and other_name.exists()
    assert codegen.compile_library([_tiny()], NAME, cache_dir=tmp_path).cached


def test_unwritable_cache_with_a_damaged_entry_falls_back_naming_both(tmp_path, monkeypatch):
    so, _ = _build_then_damage(tmp_path, _zero_length)

    real = codegen.tempfile.mkdtemp

    def refuse(suffix=None, prefix=None, dir=None):  # noqa: A002 (tempfile's name); refuse in the cache root only
        if dir is not None and Path(dir) == tmp_path:  # (tests may run as root, where chmod does not refuse)
            raise PermissionError(13, "Permission denied", str(tmp_path))
        return real(suffix, prefix, dir)

    monkeypatch.setattr(codegen.tempfile, "mkdtemp", refuse)
    with pytest.warns(codegen.CodegenFallbackWarning) as record:
        lib = codegen.compile_library([_tiny()], NAME, cache_dir=tmp_path)
    assert len(record) == 1 and lib.fallback
    assert str(so) in lib.message and "0 bytes" in lib.message and "cannot write the cache folder" in lib.message

