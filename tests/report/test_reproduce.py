"""`workbench reproduce`: a push is reported only if it happened, impossible arguments are refused before any walking,
and the outputs are published as one set (SIGKILL at several moments leaves the old complete set or the new one)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from workbench.analysis.push import push_applied, recovery
from workbench.core.errors import ParameterError
from workbench.core.fileio import MANIFEST, OutputError, read_manifest, sha256_file, staged_folder
from workbench.model.control import ControllerOptions, SurfaceGains
from workbench.report.reproduce import OUTPUT_FILES, PUSH_F0, check_arguments, reproduce
from workbench.walk.walker import PushParams, Walker

PUSH = PushParams.paper()


@pytest.fixture(scope="module")
def pinned(pinned_walker):
    return pinned_walker


def test_no_recovery_from_a_push_that_never_happened(pinned):
    """The bug: a 3-step push walk (push due in step 4) was reported `recovered: true, steps_to_recover: 1`."""
    gains = replace(SurfaceGains.paper(), F0=PUSH_F0)
    short = pinned.walk(3, gains, PUSH)
    assert short.success and not push_applied(short, PUSH)
    assert recovery(short, PUSH, limit_deg=5.13) == (False, None)
    at_push = pinned.walk(4, gains, PUSH)  # the push happens, but no step after it to judge recovery
    assert push_applied(at_push, PUSH)
    assert recovery(at_push, PUSH, limit_deg=5.13) == (False, None)


def test_no_recovery_when_the_push_step_is_cut_short(pinned):
    """A walk whose push step ends before the push starts has not been pushed, however many steps it walked."""
    walk = pinned.walk(6, SurfaceGains.paper(), replace(PUSH, torque=0.0, start=10.0))
    assert walk.success and not push_applied(walk, replace(PUSH, start=10.0))
    assert recovery(walk, replace(PUSH, start=10.0), limit_deg=5.13) == (False, None)


@pytest.mark.parametrize("steps, push_steps, match", [
    (120, 1, r"`push_steps`=1 must be an integer in \[5, 100000\]: the push is due in step 4"),
    (5, 3, r"`push_steps`=3 must be an integer in \[5, "),
    (5, 4, r"`push_steps`=4 must be an integer in \[5, "),
    (5, 10**8, r"`push_steps`=100000000 must be an integer in \[5, 100000\].*MAX_STEPS"),
    (0, 50, r"`steps`=0 must be an integer in \[1, 100000\]"),
    (2.5, 50, r"`steps`=2.5 must be an integer in \[1, "),
    (True, 50, r"`steps`=True must be an integer"),
])
def test_impossible_arguments_are_refused(steps, push_steps, match):
    with pytest.raises(ParameterError, match=match):
        check_arguments(steps, push_steps)


def test_reproduce_refuses_before_walking(tmp_path):
    t0 = time.perf_counter()
    with pytest.raises(ParameterError, match="push_steps"):
        reproduce(tmp_path / "out", steps=5, push_steps=3, bisect=False, progress=None, compare=False)
    assert not (tmp_path / "out").exists()
    (tmp_path / "file").write_text("")
    with pytest.raises(OutputError, match="not a writable folder"):
        reproduce(tmp_path / "file" / "out", steps=5, push_steps=5, bisect=False, progress=None, compare=False)
    assert time.perf_counter() - t0 < 5, "the refusals came after walking"


# ---------------------------------------------------------------- kill tests
def _cmd(steps: int, out: Path) -> list[str]:
    return [sys.executable, "-m", "workbench", "reproduce", "--steps", str(steps), "--push-steps", "5",
            "--no-bisect", "--no-compare", "--out", str(out)]


def _start(cmd, cwd):
    return subprocess.Popen(cmd, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
                            env={**os.environ, "PYTHONUNBUFFERED": "1", "MPLBACKEND": "Agg"})


def _timeline(cmd, cwd) -> dict[str, float]:
    """Run to completion; seconds from the start to the first stdout line beginning with each word."""
    t0 = time.perf_counter()
    p = _start(cmd, cwd)
    marks = {}
    for line in p.stdout:
        marks.setdefault(line.split(" ", 1)[0].strip(), time.perf_counter() - t0)
    assert p.wait(timeout=300) == 0
    marks["exit"] = time.perf_counter() - t0
    return marks


def _kill_after(cmd, cwd, marker: str, delay: float) -> bool:
    p = _start(cmd, cwd)
    try:
        for line in p.stdout:
            if line.startswith(marker):
                break
        try:
            p.wait(timeout=delay)
        except subprocess.TimeoutExpired:
            p.kill()
        p.communicate(timeout=300)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    return p.returncode == -9


def _state(folder: Path) -> dict[str, str]:
    return {p.name: sha256_file(p) for p in sorted(folder.iterdir())}


def reproduce_kill_check(tmp_path: Path, fractions) -> dict:
    """Complete `reproduce --steps 1` (no Fig 8) into a folder holding another file, then run `--steps 3` (longer
    figure window) killed before the figures, at ``fractions`` of the figure-writing window measured on the first
    run, and just after it reported the folder written; each time the folder must be the old complete set or the new
    one."""
    out = tmp_path / "res"
    out.mkdir()
    (out / "keep.txt").write_text("not written by reproduce")
    marks = _timeline(_cmd(1, out), tmp_path)
    window = marks["wrote"] - marks["figures"]
    old = _state(out)
    new_files = set(OUTPUT_FILES) - {"fig12_multipliers.png", "fig13_robustness_correlation.png"}  # --no-compare
    old_files = new_files - {"fig8_reaching_sliding.png"}
    assert set(old) == old_files | {MANIFEST, "keep.txt"} and set(read_manifest(out)) == old_files
    moments = [("push walk", 0.0)] + [("figures", f * window) for f in fractions] + [("wrote", 0.0)]
    outcomes = {"old": 0, "new": 0, "finished": 0}
    for i, (marker, delay) in enumerate(moments):
        killed = _kill_after(_cmd(3, out), tmp_path, marker, delay)
        state = _state(out)
        where = f"kill {delay:.2f} s after `{marker}`"
        manifest = read_manifest(out)  # every file listed matches its hash
        assert set(state) == set(manifest) | {MANIFEST, "keep.txt"}, f"{where}: unlisted files {sorted(state)}"
        assert (out / "keep.txt").read_text() == "not written by reproduce"
        if state == old:
            outcomes["old"] += 1
        else:
            summary = json.loads((out / "summary.json").read_text())
            assert set(manifest) == new_files and summary["steps_completed"] == 3, \
                f"{where}: neither the old set nor the new one: {sorted(manifest)}"
            outcomes["new"] += 1
            if i < len(moments) - 1:
                assert _start(_cmd(1, out), tmp_path).wait(timeout=300) == 0
                old = _state(out)
        outcomes["finished"] += not killed
        if marker == "push walk":
            assert state == old, f"{where}: the folder changed before the figures"
        if marker == "wrote":
            assert state != old, f"{where}: the run reported writing, but the folder is the old one"
    stale = [p for p in tmp_path.iterdir() if p.name.startswith(".res.staging-")]
    with staged_folder(out) as stage:  # the next run removes the staging folders killed runs left
        (stage / "x").write_text("x")
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".res.staging-")], stale
    print(f"reproduce kill test: {len(moments)} kills, figure window {window:.2f} s of {marks['exit']:.2f} s, "
          f"outcomes {outcomes}, stale staging folders cleaned: {len(stale)}")
    return outcomes


@pytest.mark.slow
def test_reproduce_killed_leaves_old_or_new_set(tmp_path):
    """Three kills (before the figures, halfway through them, after the publish); the spread over the whole figure
    window is test_reproduce_killed_leaves_old_or_new_set_many. Both slow (36 s here): the default run keeps
    test_simulate_killed_leaves_old_or_new_pair, the same staged publish."""
    outcomes = reproduce_kill_check(tmp_path, fractions=(0.5,))
    # every kill left one of the two sets (checked per kill); which one depends on the machine's load: a kill late
    # in the figure window can come after the publish on a busy machine, so only "both were seen" is asserted
    assert outcomes["old"] >= 1 and outcomes["new"] >= 1 and outcomes["old"] + outcomes["new"] == 3, outcomes


@pytest.mark.slow
def test_reproduce_killed_leaves_old_or_new_set_many(tmp_path):
    """Kills spread over twice the first run's figure window: the second run draws more, so they reach its end."""
    outcomes = reproduce_kill_check(tmp_path, fractions=np.linspace(0.0, 2.2, 12))
    assert outcomes["old"] >= 2 and outcomes["new"] >= 1 and outcomes["old"] + outcomes["new"] == 14, outcomes


def test_push_step_table_reports_each_step_and_the_next_touchdown():
    from workbench.analysis.push import push_step_table

    walk = Walker(controller=ControllerOptions(torso_acceleration="measured")).walk(6, SurfaceGains.paper(F0=PUSH_F0),
                                                                                   PUSH)
    rows = push_step_table(walk, PUSH)
    assert [r["step"] for r in rows] == list(range(PUSH.step - 1, min(PUSH.step + 3, int(walk.step.max())) + 1))
    for r in rows:
        sl = walk.step == r["step"]
        assert r["min_grf_vertical_N"] == walk.grf[sl, 1].min()
        np.testing.assert_array_equal(r["peak_torque_Nm"], np.abs(walk.tau[sl]).max(axis=0))
        if r["touchdown"]:
            assert r["step_time_s"] == walk.steps.step_time[r["step"] - 1] and r["ended"] is None
        else:
            assert r["step_time_s"] is None and r["ended"] == walk.status
    push_row = next(r for r in rows if r["step"] == PUSH.step)
    on = (walk.step == PUSH.step) & (walk.couple != 0)
    assert on.any() and push_row["peak_torque_push_Nm"] == list(np.abs(walk.tau[on]).max(axis=0))
