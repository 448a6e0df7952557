"""workbench sweep: a bad spec refused before any work naming the key; rows with outcomes and headline figures in a
Parquet table with the spec and versions; failed points as rows; a changed spec refused; kills (SIGKILL, SIGINT)
resumed without losing or repeating a point; the local and the Dask routes give the same rows."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

pa = pytest.importorskip("pyarrow")

from workbench.cli import main  # noqa: E402
from workbench.sweep.evaluate import COLUMNS  # noqa: E402
from workbench.sweep.run import read_results, run_sweep  # noqa: E402
from workbench.sweep.spec import load_spec, parse_spec  # noqa: E402
from workbench.sweep.store import SweepFolderError  # noqa: E402

TINY = """steps = 6
[gains]
F0 = 1500.0
[push]
step = 3
[sweep]
[sweep.axes]
"push.torque" = [0.0, 300.0]
"options.pinned" = [true, false]
"""

# the varying columns: everything but the time a point took
_TIMING = {"wall_time_s"}


def _rows(folder) -> list[dict]:
    table, _ = read_results(folder)
    return [{k: v for k, v in row.items() if k not in _TIMING} for row in table.to_pylist()]


def _spec_file(tmp_path: Path, text: str, name: str = "spec.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize("text, key", [
    (TINY.replace('"push.torque"', '"push.torqe"'), '"push.torqe"'),
    (TINY.replace("[sweep.axes]", "[sweep.axes]\n\"robot.mass\" = [1.0]"), '"robot.mass"'),
    (TINY.replace("[sweep]", "[sweep]\nkind = \"lattice\""), "kind"),
    (TINY.replace("[sweep]", "[sweep]\nkind = \"random\""), "samples"),
    (TINY.replace("[sweep]", "[sweep]\nworkers = 2"), "workers"),
    (TINY.replace("[0.0, 300.0]", "[0.0, 1e9]"), "torque"),
    (TINY.replace('"options.pinned" = [true, false]', '"push.duration" = [0.02, -1.0]'), "duration"),
    (TINY.replace('"options.pinned" = [true, false]', '"gains.lam0" = {uniform = [1, 2]}'), '"gains.lam0"'),
    (TINY.replace("steps = 6", "steps = 0"), "steps"),
    (TINY.replace("[gains]", "[gainz]"), "gainz"),
    (TINY + "\n[controller]\nrobust_gain = \"strong\"\n", "robust_gain"),
])
def test_a_bad_spec_is_refused_before_any_work_naming_the_key(tmp_path, capsys, text, key):
    spec = _spec_file(tmp_path, text)
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out), "--workers", "0", "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("workbench: error:") and len(err.splitlines()) == 1, err
    assert key in err, f"the message does not name {key}: {err}"
    assert not out.exists() or not any(out.iterdir()), "a refused spec started work"


def test_points_in_order_and_random_draws_are_seeded():
    grid = parse_spec({"sweep": {"axes": {"push.torque": {"start": 0.0, "stop": 100.0, "num": 3},
                                          "push.sign": [1, -1]}}})
    assert [p["push.torque"] for p in grid.points()] == [0.0, 0.0, 50.0, 50.0, 100.0, 100.0]
    rand = {"kind": "random", "samples": 5, "seed": 3,
            "axes": {"plant.m_torso": {"factor": [0.9, 1.1]}, "options.pinned": [True, False]}}
    a, b = parse_spec({"model": {}, "sweep": rand}), parse_spec({"model": {}, "sweep": rand})
    assert a.points() == b.points() and a.identity() == b.identity()
    assert all(45.0 <= p["plant.m_torso"] <= 55.0 for p in a.points())
    other = parse_spec({"model": {}, "sweep": dict(rand, seed=4)})
    assert other.points() != a.points() and other.identity() != a.identity()
    # batch and chunk say how to run, not what: the same identity
    assert parse_spec({"model": {}, "sweep": dict(rand, batch=7, chunk=3)}).identity() == a.identity()


def test_rows_outcomes_headline_figures_and_metadata(tmp_path):
    spec = load_spec(_spec_file(tmp_path, TINY))
    report = run_sweep(spec, tmp_path / "out", workers=0)
    assert report.points == report.walked == 4 and report.skipped == 0
    table, info = read_results(tmp_path / "out")
    assert table.column_names == [*COLUMNS, "push.torque", "options.pinned"]
    rows = table.to_pylist()
    assert [r["point"] for r in rows] == [0, 1, 2, 3]
    nominal, pushed_point_foot = rows[0], rows[3]
    assert nominal["status"] == "completed" and nominal["steps_completed"] == 6
    assert nominal["push_applied"] is False and nominal["recovered"] is None  # a zero push is no push to recover from
    assert nominal["min_grf_y_N"] > 0 and nominal["peak_tau_Nm"] > 0 and abs(nominal["mean_torso_deg"] - 5) < 1
    assert pushed_point_foot["status"] == "lift_off" and pushed_point_foot["push_applied"] is True
    assert pushed_point_foot["recovered"] is False
    assert pushed_point_foot["message"]
    assert info["identity"] == spec.identity() and info["spec"] == spec.normalized()
    assert {"workbench", "casadi", "numpy", "pyarrow"} <= set(info["versions"])
    saved = json.loads((tmp_path / "out" / "sweep.json").read_text())
    assert saved["state"] == "complete" and saved["runs"][0]["walked"] == 4
    assert (tmp_path / "out" / "spec.toml").read_text() == TINY
    # run again: nothing to do, the same table
    again = run_sweep(spec, tmp_path / "out", workers=0)
    assert again.walked == 0 and again.skipped == 4
    assert [{k: v for k, v in r.items() if k not in _TIMING} for r in rows] == _rows(tmp_path / "out")


@pytest.mark.filterwarnings("ignore:`lam0:UserWarning")
def test_a_failed_point_is_a_row(tmp_path):
    text = """steps = 3
[sweep]
[sweep.axes]
"gait.hip_height_mid" = [0.78, 0.95]
"gains.alpha0" = [14.0, -200.0]
"""
    run_sweep(parse_spec(tomllib.loads(text)), tmp_path / "out", workers=0)
    rows = {(r["gait.hip_height_mid"], r["gains.alpha0"]): r for r in read_results(tmp_path / "out")[0].to_pylist()}
    assert rows[0.78, 14.0]["status"] == "completed"
    assert rows[0.95, 14.0]["status"] == "invalid" and "hip" in rows[0.95, 14.0]["message"]
    assert rows[0.78, -200.0]["status"] in ("singular_M", "fell", "diverged", "lift_off", "tripped",
                                            "no_touchdown", "early_touchdown")
    assert all(r["message"] for r in rows.values())


def test_a_changed_spec_is_refused_not_mixed(tmp_path, capsys):
    spec = _spec_file(tmp_path, TINY)
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out), "--workers", "0", "--quiet"]) == 0
    before = (out / "results.parquet").read_bytes()
    spec.write_text(TINY.replace("[0.0, 300.0]", "[0.0, 400.0]"))
    assert main(["sweep", str(spec), "--out", str(out), "--workers", "0", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "another spec" in err and len(err.strip().splitlines()) == 1, err
    assert (out / "results.parquet").read_bytes() == before
    with pytest.raises(SweepFolderError, match="another spec"):
        run_sweep(load_spec(spec), out, workers=0)
    # the same spec, but the folder was written by a workbench with other columns or versions
    spec.write_text(TINY)
    info = json.loads((out / "sweep.json").read_text())
    for _what, change, match in (("columns", lambda i: i["columns"].pop("peak_tau_Nm"), "other columns"),
                                 ("versions", lambda i: i["versions"].update(casadi="0.0"), "other versions")):
        changed = json.loads(json.dumps(info))
        change(changed)
        (out / "sweep.json").write_text(json.dumps(changed))
        with pytest.raises(SweepFolderError, match=match):
            run_sweep(load_spec(spec), out, workers=0)
    (out / "sweep.json").write_text(json.dumps(info))
    assert run_sweep(load_spec(spec), out, workers=0).skipped == 4


# 48 walks of 12 steps, written every 4 rows, on one worker process
_LONG = """steps = 12
[gains]
F0 = 1500.0
[sweep]
batch = 2
chunk = 4
[sweep.axes]
"push.torque" = {start = 0.0, stop = 470.0, num = 48}
"""


def _start(spec: Path, out: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "workbench", "sweep", str(spec), "--out", str(out),
                             "--workers", "1", "--quiet"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)


def _wait_for_chunks(out: Path, proc: subprocess.Popen, n: int = 2, timeout: float = 60.0) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if len(list((out / "chunks").glob("part-*.parquet"))) >= n:
            return
        assert proc.poll() is None, f"the sweep ended before it was interrupted: {proc.communicate()}"
        time.sleep(0.02)
    raise AssertionError("no chunk written in time")


@pytest.mark.parametrize("how", ["SIGKILL", "SIGINT"])
def test_an_interrupted_sweep_resumes_and_loses_no_point(tmp_path, how):
    spec = _spec_file(tmp_path, _LONG)
    out = tmp_path / "out"
    proc = _start(spec, out)
    try:
        _wait_for_chunks(out, proc)
        if how == "SIGKILL":
            os.killpg(proc.pid, signal.SIGKILL)  # the sweep and its worker: our own process group
        else:
            os.kill(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    if how == "SIGINT":
        assert proc.returncode == 130, err
        assert "interrupted" in err
    assert not (out / "results.parquet").exists()
    report = run_sweep(load_spec(spec), out, workers=0)
    assert 0 < report.skipped < 48 and report.skipped + report.walked == 48
    rows = _rows(out)
    assert [r["point"] for r in rows] == list(range(48))
    run_sweep(load_spec(spec), tmp_path / "fresh", workers=0)
    assert rows == _rows(tmp_path / "fresh")


def test_local_workers_and_a_dask_local_cluster_give_the_same_rows(tmp_path):
    distributed = pytest.importorskip("distributed")
    spec = load_spec(_spec_file(tmp_path, TINY))
    run_sweep(spec, tmp_path / "local", workers=2)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as c:
        report = run_sweep(spec, tmp_path / "dask", scheduler=c.scheduler_address)
    assert report.route == "dask" and report.walked == 4
    assert _rows(tmp_path / "local") == _rows(tmp_path / "dask")
    assert read_results(tmp_path / "local")[1]["identity"] == read_results(tmp_path / "dask")[1]["identity"]


def test_a_missing_or_unreachable_scheduler_is_one_line(tmp_path, capsys, monkeypatch):
    pytest.importorskip("distributed")
    monkeypatch.setattr("workbench.sweep.run.CONNECT_TIMEOUT", 1.0)
    spec = _spec_file(tmp_path, TINY)
    code = main(["sweep", str(spec), "--out", str(tmp_path / "o"), "--scheduler", "tcp://127.0.0.1:9", "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "--scheduler" in err, err


def test_the_readme_sweep_spec_is_valid():
    import re

    text = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    blocks = re.findall(r"^```sweep\.toml\n(.*?)^```", text, re.S | re.M)
    assert blocks, "README.md has no ```sweep.toml block"
    for block in blocks:
        assert len(parse_spec(tomllib.loads(block), source="README.md")) > 0


@pytest.mark.parametrize("path", sorted((Path(__file__).resolve().parents[2] / "sweeps").glob("*.toml")),
                         ids=lambda p: p.name)
def test_every_example_spec_under_sweeps_is_valid(path):  # sweeps/envelopes: test_sweep_envelopes
    assert len(load_spec(path)) > 0
