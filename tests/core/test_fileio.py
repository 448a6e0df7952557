"""Outputs are written atomically and consistent as a set: WalkResult.save/load (exact names, the stored hash
checked), save_figure, fileio.staged_folder, and `workbench simulate` SIGKILLed at several moments."""

from __future__ import annotations

import errno
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from workbench.core.fileio import MANIFEST, read_manifest, sha256_file, staged_folder  # noqa: E402
from workbench.plots import save_figure  # noqa: E402
from workbench.walk.results import ResultFileError, WalkResult  # noqa: E402


@pytest.fixture(scope="module")
def walks(walker):
    return walker.walk(2), walker.walk(3)


# ---------------------------------------------------------------- WalkResult.save / load
def test_save_names_are_exact_never_a_stem(walks, tmp_path):
    a, b = walks
    pa, pb = a.save(tmp_path / "run.1"), b.save(tmp_path / "run.2")
    assert (pa, pb) == (tmp_path / "run.1.npz", tmp_path / "run.2.npz"), "text of the name was dropped"
    assert (tmp_path / "run.1.json").is_file() and (tmp_path / "run.2.json").is_file()
    assert a.save(tmp_path / "x.npz") == tmp_path / "x.npz" and (tmp_path / "x.json").is_file()
    assert WalkResult.load(pa).steps_completed == 2 and WalkResult.load(pb).steps_completed == 3
    assert WalkResult.load(tmp_path / "run.2.json").steps_completed == 3
    meta = json.loads((tmp_path / "run.2.json").read_text())
    assert meta["summary"]["steps_completed"] == 3 and meta["summary"]["status"] == b.status
    assert not [p.name for p in tmp_path.iterdir() if p.name.startswith(".")], "temporary files left behind"


def test_load_refuses_arrays_of_another_walk(walks, tmp_path):
    a, b = walks
    a.save(tmp_path / "a.npz")
    b.save(tmp_path / "b.npz")
    shutil.copyfile(tmp_path / "b.npz", tmp_path / "a.npz")  # new arrays beside old metadata
    with pytest.raises(ResultFileError, match=r"a\.npz.*does not match.*a\.json.*sha256"):
        WalkResult.load(tmp_path / "a.npz")


def test_load_errors_name_the_file(walks, tmp_path):
    with pytest.raises(ResultFileError, match="missing.npz"):
        WalkResult.load(tmp_path / "missing.npz")
    walks[0].save(tmp_path / "w.npz")
    (tmp_path / "w.json").write_text("{")
    with pytest.raises(ResultFileError, match=r"w\.json"):
        WalkResult.load(tmp_path / "w.npz")
    (tmp_path / "w.npz").write_bytes(b"not a zip")
    with pytest.raises(ResultFileError, match=r"w\.npz"):
        WalkResult.load(tmp_path / "w.npz")


# ---------------------------------------------------------------- save_figure, staged_folder
def test_save_figure_failure_keeps_the_old_file(tmp_path):
    path = tmp_path / "f.png"
    fig = plt.figure()
    save_figure(fig, path)
    old = path.read_bytes()
    fig = plt.figure()

    def broken(fname, **kw):
        Path(fname).write_bytes(b"\x89PNG half")
        raise RuntimeError("killed mid-write")

    fig.savefig = broken
    with pytest.raises(RuntimeError):
        save_figure(fig, path)
    assert path.read_bytes() == old
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.png"], "the partial file was left behind"
    assert not plt.fignum_exists(fig.number), "the figure was not closed"


def test_staged_folder_publishes_one_set(tmp_path):
    final = tmp_path / "out"
    with staged_folder(final, owned=("a.txt", "b.txt")) as stage:
        (stage / "a.txt").write_text("a1")
        (stage / "b.txt").write_text("b1")
    (final / "keep.txt").write_text("not ours")
    assert set(read_manifest(final)) == {"a.txt", "b.txt"}
    with pytest.raises(RuntimeError), staged_folder(final, owned=("a.txt", "b.txt")) as stage:
        (stage / "a.txt").write_text("a2")
        raise RuntimeError("the run failed")
    assert (final / "a.txt").read_text() == "a1", "a failed run changed the folder"
    with staged_folder(final, owned=("a.txt", "b.txt")) as stage:
        (stage / "a.txt").write_text("a3")  # this run has no b.txt: the old one must not stay beside the new a
    assert sorted(p.name for p in final.iterdir()) == sorted(["a.txt", "keep.txt", MANIFEST])
    assert (final / "a.txt").read_text() == "a3" and (final / "keep.txt").read_text() == "not ours"
    assert set(read_manifest(final)) == {"a.txt"}
    assert [p.name for p in tmp_path.iterdir()] == ["out"], "staging folders left behind"


def test_staged_folder_removes_stages_of_killed_runs(tmp_path):
    final = tmp_path / "out"
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    stale = tmp_path / f".out.staging-{int(dead.stdout)}-abc"
    stale.mkdir()
    (stale / "x").write_text("left by a killed run")
    with staged_folder(final) as stage:
        (stage / "a.txt").write_text("a")
    assert not stale.exists()


def test_read_manifest_detects_an_interrupted_set(tmp_path):
    with staged_folder(tmp_path / "out") as stage:
        (stage / "a.txt").write_text("a")
    (tmp_path / "out" / "a.txt").write_text("changed")
    with pytest.raises(Exception, match="a.txt does not match"):
        read_manifest(tmp_path / "out")


# ---------------------------------------------------------------- kill tests
def start(args: list[str], cwd: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "workbench", *args], cwd=cwd, stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, text=True, env={**os.environ, "PYTHONUNBUFFERED": "1"})


def kill_after(args: list[str], cwd: Path, marker: str | None, delay: float) -> bool:
    """Run the command and SIGKILL it ``delay`` s after the first stdout line starting with ``marker`` (after the
    start if None). True if it was killed, False if it had finished first."""
    p = start(args, cwd)
    try:
        if marker is not None:
            for line in p.stdout:
                if line.lstrip().startswith(marker):
                    break
        try:
            p.wait(timeout=delay)
        except subprocess.TimeoutExpired:
            p.kill()
        p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    return p.returncode == -9


def folder_state(folder: Path) -> dict[str, str]:
    return {p.name: sha256_file(p) for p in sorted(folder.iterdir())} if folder.exists() else {}


def simulate_kill_check(tmp_path: Path, moments: list[tuple[str | None, float]]) -> dict:
    """Complete `simulate --steps 3`, then `--steps 4` into the same folder killed at each moment; after each kill
    the folder holds the old complete pair or the new complete pair, and loads."""
    out = tmp_path / "walk"
    t0 = time.perf_counter()
    assert start(["simulate", "--steps", "3", "--out", str(out)], tmp_path).wait(timeout=120) == 0
    duration = time.perf_counter() - t0
    old = folder_state(out)
    assert set(old) == {"walk.npz", "walk.json", MANIFEST}
    outcomes = {"old": 0, "new": 0, "finished": 0}
    for marker, delay in moments:
        killed = kill_after(["simulate", "--steps", "4", "--out", str(out)], tmp_path, marker,
                            delay if marker else delay * duration)
        state = folder_state(out)
        assert set(state) == {"walk.npz", "walk.json", MANIFEST}, f"kill at {marker} + {delay}: {sorted(state)}"
        read_manifest(out)
        steps = WalkResult.load(out / "walk.npz").steps_completed
        if state == old:
            outcomes["old"] += 1
        else:
            assert steps == 4, f"kill at {marker} + {delay}: a set that is neither old nor new ({steps} steps)"
            outcomes["new"] += 1
            assert start(["simulate", "--steps", "3", "--out", str(out)], tmp_path).wait(timeout=120) == 0
            old = folder_state(out)  # back to a 3-step walk, the next kill's previous complete set
        outcomes["finished"] += not killed
    print(f"simulate kill test: {len(moments)} kills, run {duration:.2f} s, outcomes {outcomes}")
    return outcomes


def test_simulate_killed_leaves_old_or_new_pair(tmp_path):
    """SIGKILL at a fraction of a whole run's duration and just after the walk (the writes follow it); the dense
    spread of moments is test_simulate_killed_leaves_old_or_new_pair_many (-m slow)."""
    moments = [(None, 0.6)] + [("step 4/4", d) for d in (0.0, 0.03)]
    outcomes = simulate_kill_check(tmp_path, moments)
    assert outcomes["old"] >= 1, outcomes


@pytest.mark.slow
def test_simulate_killed_leaves_old_or_new_pair_many(tmp_path):
    moments = [(None, f) for f in np.linspace(0.2, 1.2, 11)] + \
              [("step 4/4", d) for d in np.linspace(0.0, 0.1, 21)]
    outcomes = simulate_kill_check(tmp_path, moments)
    assert outcomes["old"] >= 1 and outcomes["new"] >= 1, outcomes


_PUBLISH_SCRIPT = """
import os, sys
from pathlib import Path
import workbench.core.fileio as f
point, final = sys.argv[1], Path(sys.argv[2])
real_exchange, real_json = f._exchange, f.atomic_write_json
def exchange(a, b):
    if point == "before_exchange":
        os._exit(9)
    ok = real_exchange(a, b)
    if point == "after_exchange":
        os._exit(9)
    return ok
def write_json(path, obj, **kw):
    out = real_json(path, obj, **kw)
    if point == "after_manifest":
        os._exit(9)
    return out
f._exchange, f.atomic_write_json = exchange, write_json
with f.staged_folder(final, owned=("a.txt", "b.txt")) as stage:
    (stage / "a.txt").write_text("new a")
    if point == "while_staging":
        os._exit(9)
"""


@pytest.mark.parametrize("point, expect", [("while_staging", "old"), ("after_manifest", "old"),
                                           ("before_exchange", "old"), ("after_exchange", "new")])
def test_process_dying_while_publishing_leaves_old_or_new_set(tmp_path, point, expect):
    """The moments between staging and publishing, hit exactly: the process exits (as if killed) there."""
    final = tmp_path / "out"
    with staged_folder(final, owned=("a.txt", "b.txt")) as stage:
        (stage / "a.txt").write_text("old a")
        (stage / "b.txt").write_text("old b")
    (final / "keep.txt").write_text("kept")
    old = folder_state(final)
    r = subprocess.run([sys.executable, "-c", _PUBLISH_SCRIPT, point, str(final)], capture_output=True, text=True)
    assert r.returncode == 9, r.stderr
    state = folder_state(final)
    manifest = read_manifest(final)
    if expect == "old":
        assert state == old, f"died at {point}: the folder changed"
    else:
        assert set(state) == {"a.txt", "keep.txt", MANIFEST} and set(manifest) == {"a.txt"}
        assert (final / "a.txt").read_text() == "new a" and (final / "keep.txt").read_text() == "kept"
    with staged_folder(final):  # the next run removes the staging folder the dead one left
        pass
    assert [p.name for p in tmp_path.iterdir()] == ["out"]


def test_staged_folder_keeps_executables_executable(tmp_path):
    """A built program published with its sources keeps its execute bit (the C export's test binaries)."""
    import os
    import stat

    from workbench.core.fileio import staged_folder

    with staged_folder(tmp_path / "out") as stage:
        (stage / "data.txt").write_text("x")
        prog = stage / "run_me"
        prog.write_text("#!/bin/sh\necho ok\n")
        prog.chmod(0o700)
    assert os.stat(tmp_path / "out" / "run_me").st_mode & stat.S_IXUSR
    assert not os.stat(tmp_path / "out" / "data.txt").st_mode & stat.S_IXUSR


def test_load_refuses_a_truncated_or_incomplete_pair(tmp_path, walker):
    """A half-written .npz (a copy cut short) or metadata without its keys is a ResultFileError naming the file."""
    import json

    import pytest

    from workbench.walk.results import ResultFileError

    walk = walker.walk(1)
    npz = walk.save(tmp_path / "a")
    data = npz.read_bytes()
    cut = tmp_path / "b.npz"
    cut.write_bytes(data[: len(data) // 2])
    (tmp_path / "b.json").write_text((tmp_path / "a.json").read_text())
    with pytest.raises(ResultFileError, match=r"b\.npz` cannot be read"):
        type(walk).load(cut)
    meta = json.loads((tmp_path / "a.json").read_text())
    del meta["scuffs"]
    (tmp_path / "a.json").write_text(json.dumps(meta))
    with pytest.raises(ResultFileError, match=r"a\.json` cannot be read .*scuffs"):
        type(walk).load(npz)
    assert walk.save(tmp_path / "c.json") == tmp_path / "c.npz", "a .json name means the same pair"


# ---------------------------------------------------------------- checked writes: a short write is an error
def _no_partial(folder) -> None:
    assert not [p.name for p in Path(folder).iterdir() if ".part" in p.name], "a partial temporary file was left"


def test_a_short_write_is_an_error_naming_the_file(tmp_path, monkeypatch):
    """The low-level write drops half the bytes (and says it wrote them all): refused, the old file kept."""
    from workbench.core import fileio

    target = tmp_path / "walk.json"
    fileio.atomic_write_text(target, "old")
    real = os.write
    monkeypatch.setattr(fileio, "_os_write", lambda fd, data: real(fd, bytes(data[: len(data) // 2])) and len(data))
    with pytest.raises(fileio.OutputError, match=r"writing .*walk\.json fell short: 5 bytes reached the disk where "
                                                 r"10 bytes were due"):
        fileio.atomic_write_text(target, "0123456789")
    assert target.read_text() == "old"
    _no_partial(tmp_path)


def test_a_write_error_names_the_file(tmp_path, monkeypatch):
    from workbench.core import fileio

    def efbig(fd, data):
        raise OSError(errno.EFBIG, "File too large")

    monkeypatch.setattr(fileio, "_os_write", efbig)
    with pytest.raises(fileio.OutputError, match=r"cannot write .*lib\.c \(File too large\)"):
        fileio.atomic_write_text(tmp_path / "lib.c", "int x;\n")
    assert not list(tmp_path.iterdir())


def test_a_parquet_chunk_that_does_not_read_back_is_refused(tmp_path):
    from workbench.core.fileio import OutputError, atomic_path

    def cut(tmp):
        raise ValueError("Parquet magic bytes not found in footer")

    with pytest.raises(OutputError, match=r"part-000001\.parquet fell short: what reached the disk does not read"), \
            atomic_path(tmp_path / "part-000001.parquet", verify=cut) as tmp:
        tmp.write_bytes(b"PAR1 cut")
    assert not list(tmp_path.iterdir())


_FSIZE = """
import resource, signal, sys
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
resource.setrlimit(resource.RLIMIT_FSIZE, (4096, 4096))
from workbench.core.fileio import OutputError, atomic_write_bytes
try:
    atomic_write_bytes(sys.argv[1], b"x" * 100_000)
except OutputError as exc:
    print(exc)
    sys.exit(7)
"""


def test_under_a_file_size_limit(tmp_path):
    """`ulimit -f`: the write fails with EFBIG (SIGXFSZ ignored); the error names the file, nothing is left."""
    target = tmp_path / "big.bin"
    r = subprocess.run([sys.executable, "-c", _FSIZE, str(target)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 7, r.stderr
    assert "big.bin" in r.stdout and "File too large" in r.stdout, r.stdout
    assert not list(tmp_path.iterdir())


def test_casadi_short_source_is_rebuilt_or_refused(tmp_path):
    """casadi writes its generated C without checking: a source cut short is rebuilt from `dump()` (the same text in
    memory) when the file is its exact beginning, and refused, naming the file, when not."""
    from workbench.codegen.csource import _CASADI_TAIL, _checked_source
    from workbench.core.fileio import OutputError

    head, body = "/* preamble */\n", "int f(void) { return 1; }\n" * 40
    full = head + body + _CASADI_TAIL
    path = tmp_path / "lib.c"
    path.write_text(full)
    assert _checked_source(path, body) == full
    path.write_text(full[:400])
    assert _checked_source(path, body) == full
    path.write_text(full[:300] + "garbage")
    with pytest.raises(OutputError, match=r"casadi wrote 307 characters of .*lib\.c"):
        _checked_source(path, body)
    path.write_text(head[:5])
    with pytest.raises(OutputError, match=r"lib\.c"):
        _checked_source(path, body)


def test_a_key_twice_in_user_json_is_refused():
    from workbench.core.fileio import loads_json

    assert loads_json('{"a": {"b": 1}, "c": [1, {"d": 2}]}') == {"a": {"b": 1}, "c": [1, {"d": 2}]}
    for text, key in [('{"F0": 1, "F0": 2}', "F0"), ('{"x": [{"y": 1, "y": 1}]}', "y")]:
        with pytest.raises(ValueError, match=f"the key '{key}' appears twice"):
            loads_json(text)
