"""``workbench mujoco``: a short walk prints the summary and writes its files; bad input is one line and exit 2,
as is a missing mujoco package; a walk that falls exits 3."""

from __future__ import annotations

import json
import sys

import pytest

from workbench.cli.main import main
from workbench.walk.results import WalkResult

HINT = "pip install -e '.[mujoco]'"


def _summary(out: str) -> dict:
    return json.loads(out[out.index("{"):out.rindex("}") + 1])


def test_a_short_walk_prints_the_summary_and_writes_the_walk(tmp_path, capsys):
    pytest.importorskip("mujoco", reason=f"the MuJoCo engine needs the `mujoco` extra: {HINT}")
    target = tmp_path / "mj.npz"
    assert main(["mujoco", "--steps", "2", "--rate", "2000", "--out", str(target)]) == 0
    s = _summary(capsys.readouterr().out)
    assert s["status"] == "completed" and s["steps_completed"] == 2
    assert 0.44 < s["step_time_s"] < 0.46
    walk = WalkResult.load(target)
    assert walk.meta["loop"]["rate"] == 2000.0 and (tmp_path / "mj.json").exists()


def test_a_walk_that_falls_exits_3(capsys):
    pytest.importorskip("mujoco", reason=f"the MuJoCo engine needs the `mujoco` extra: {HINT}")
    assert main(["mujoco", "--steps", "2", "--rate", "50"]) == 3
    assert _summary(capsys.readouterr().out)["success"] is False


@pytest.mark.parametrize("argv, names", [
    (["--rate", "-3"], "`rate`=-3.0 Hz"),
    (["--timeconst", "0"], "`contact.timeconst`=0.0 s"),
    (["--torque-max", "-1"], "`torque_max`=-1.0 N m"),
    (["--push-start", "0.1"], "--push-start needs --push"),
    (["--video", "walk.mp4"], "GIF"),
    (["--steps", "0"], "--steps"),
    (["--law-library", "no-such-export"], "`law_library`='no-such-export': no libbiped.so there"),
])
def test_bad_input_is_one_line_exit_2(argv, names, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["mujoco", *argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and names in err and "Traceback" not in err


def test_without_mujoco_it_names_the_extra(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "mujoco", None)  # `import mujoco` raises ImportError
    assert main(["mujoco", "--steps", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and HINT in err


def test_study_runs_the_study_not_the_walk(tmp_path, capsys, monkeypatch):
    pytest.importorskip("mujoco", reason=f"the MuJoCo engine needs the `mujoco` extra: {HINT}")
    import workbench.report.mujoco_study as ms

    seen = {}

    def fake(out, progress=None, workers=2):
        seen.update(out=out, workers=workers)
        progress("a walk")
        return {"figures": ["rates.png"], "wall_time_s": 6.0}

    monkeypatch.setattr(ms, "mujoco_study", fake)
    assert main(["mujoco", "--study", str(tmp_path / "mj"), "--workers", "1", "--steps", "3"]) == 0
    out = capsys.readouterr().out
    assert seen["out"] == tmp_path / "mj" and seen["workers"] == 1
    assert "a walk" in out and "wrote" in out and "{" not in out  # no walk summary printed


def test_study_into_a_file_is_one_line_exit_2(tmp_path, capsys):
    target = tmp_path / "file"
    target.write_text("")
    assert main(["mujoco", "--study", str(target)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--study" in err
