"""No sweep process outlives or hangs its run: local workers (and multiprocessing's resource tracker) die with a
SIGKILLed parent; Ctrl-C while the workers start is exit 130 without a traceback; a Dask cluster left without workers
fails in bounded time (exit 3, one line) instead of waiting forever."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

psutil = pytest.importorskip("psutil")
pytest.importorskip("pyarrow")

from workbench.cli import main  # noqa: E402
from workbench.sweep.evaluate import evaluate_batch  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]

# 48 walks of 12 steps in 24 tasks: long enough to be interrupted on 2 workers
LONG = """steps = 12
[gains]
F0 = 1500.0
[sweep]
batch = 2
chunk = 2
[sweep.axes]
"push.torque" = {start = 0.0, stop = 470.0, num = 48}
"""


def _start(spec: Path, out: Path) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=f"{ROOT}{os.pathsep}{os.environ.get('PYTHONPATH', '')}")
    return subprocess.Popen([sys.executable, "-m", "workbench", "sweep", str(spec), "--out", str(out),
                             "--workers", "2", "--quiet"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True, env=env)


def _children(proc: subprocess.Popen, n: int, out: Path | None = None, timeout: float = 90.0) -> list:
    """The sweep's child processes once there are ``n`` (and, with ``out``, a chunk written)."""
    parent = psutil.Process(proc.pid)
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        assert proc.poll() is None, f"the sweep ended early: {proc.communicate()}"
        kids = parent.children(recursive=True)
        if len(kids) >= n and (out is None or any((out / "chunks").glob("part-*.parquet"))):
            return kids
        time.sleep(0.02)
    raise AssertionError(f"no {n} worker processes in time")


def _alive(procs: list) -> list[int]:
    alive = []
    for p in procs:
        try:
            if p.status() != psutil.STATUS_ZOMBIE:
                alive.append(p.pid)
        except psutil.NoSuchProcess:
            pass
    return alive


def _cleanup(proc: subprocess.Popen, kids: list) -> None:
    """End what the test started, by pid: the sweep, its process group, any child left."""
    for p in kids:
        try:
            p.kill()
        except psutil.NoSuchProcess:
            pass
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=30)


@pytest.mark.parametrize("moment", ["starting", pytest.param("walking", marks=pytest.mark.slow)])
def test_a_sigkilled_sweep_leaves_no_worker_alive(tmp_path, moment):
    spec, out = tmp_path / "spec.toml", tmp_path / "out"
    spec.write_text(LONG)
    proc, kids = _start(spec, out), []
    try:
        kids = _children(proc, 3, out if moment == "walking" else None)  # two workers and the resource tracker
        assert any("resource_tracker" in " ".join(p.cmdline()) for p in kids)
        os.kill(proc.pid, signal.SIGKILL)  # the parent alone, as `kill -9 PID` does
        proc.wait(timeout=10)
        killed = time.monotonic()
        while _alive(kids) and time.monotonic() - killed < 5.0:
            time.sleep(0.02)
        assert not _alive(kids), f"processes alive 5 s after their sweep was killed: {_alive(kids)}"
    finally:
        _cleanup(proc, kids)


def test_ctrl_c_while_the_workers_start_is_130_without_a_traceback(tmp_path):
    spec, out = tmp_path / "spec.toml", tmp_path / "out"
    spec.write_text(LONG)
    proc, kids = _start(spec, out), []
    try:
        kids = _children(proc, 3)
        time.sleep(0.3)  # the workers are importing their modules
        os.killpg(proc.pid, signal.SIGINT)  # as a terminal's Ctrl-C does: the whole process group
        _, err = proc.communicate(timeout=60)
        assert proc.returncode == 130, err
        assert "Traceback" not in err and err.strip().splitlines()[-1] == "workbench: interrupted", err
        end = time.monotonic() + 5.0
        while _alive(kids) and time.monotonic() < end:
            time.sleep(0.02)
        assert not _alive(kids)
    finally:
        _cleanup(proc, kids)


def _slow_batch(payload, task):
    time.sleep(0.2)  # so that the cluster loses its worker with tasks left
    return evaluate_batch(payload, task)


@pytest.mark.parametrize("when", ["before", "during", "scheduler"])
def test_a_dask_cluster_without_workers_fails_in_bounded_time(tmp_path, capsys, monkeypatch, when):
    distributed = pytest.importorskip("distributed")
    monkeypatch.setattr("workbench.sweep.run.evaluate_batch", _slow_batch)
    spec, out = tmp_path / "spec.toml", tmp_path / "out"
    spec.write_text(LONG.replace("steps = 12", "steps = 2").replace("num = 48", "num = 40").replace("batch = 2",
                                                                                                  "batch = 1"))
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        gone = {}

        def close_workers():  # every worker leaves (or the whole cluster): at once, or once the first rows are written
            end = time.monotonic() + 60
            while when != "before" and not any((out / "chunks").glob("part-*.parquet")) and time.monotonic() < end:
                time.sleep(0.02)
            if when == "scheduler":
                cluster.close()
            else:
                cluster.scale(0)
            while cluster.scheduler_info.get("workers") and time.monotonic() < end:
                time.sleep(0.02)
            gone["at"] = time.monotonic()

        closer = threading.Thread(target=close_workers, daemon=True)
        closer.start()
        if when == "before":
            closer.join(60)
        try:
            code = main(["sweep", str(spec), "--out", str(out), "--scheduler", cluster.scheduler_address,
                         "--no-worker-timeout", "1.5", "--quiet"])
            failed = time.monotonic()
        finally:
            closer.join(70)
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 3, err
    lines = [line for line in err if line.startswith("workbench:")]
    assert len(lines) == 1 and ("dropped the sweep's tasks" if when == "scheduler" else "no worker for 1.5 s") \
        in lines[0], err
    assert failed - gone["at"] < 1.5 + 8, f"failed {failed - gone['at']:.1f} s after the workers left"
    assert not (out / "results.parquet").exists()
    if when != "before":
        assert any((out / "chunks").glob("part-*.parquet")), "the rows walked before are kept"
