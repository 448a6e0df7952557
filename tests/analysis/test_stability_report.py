"""``workbench stability``: the figures of a gain set, as text and JSON, for the paper's gains and a gains file."""

import json
import subprocess
import sys

import pytest

from workbench.analysis.stability_report import gain_set_report, report_lines
from workbench.model.control import SurfaceGains


def _run(*args):
    return subprocess.run([sys.executable, "-m", "workbench", "stability", *args], capture_output=True, text=True,
                          timeout=600)


@pytest.fixture(scope="module")
def paper_report():
    return gain_set_report(SurfaceGains.paper(), steps=20, pushes=False)


def test_paper_gains_figures(paper_report):
    r = paper_report
    assert r["frozen_margin_reference"] == pytest.approx(-3.446, abs=1e-3)  # the paper's gains are not Hurwitz...
    assert r["floquet"]["spectral_radius"] == pytest.approx(0.7285, abs=5e-5)  # ...yet walk a stable cycle
    assert r["floquet"]["stable"] and r["walk"]["success"]
    assert r["floquet"]["gsn"] > 0
    lines = report_lines(r)
    assert len(lines) == 6
    assert "spectral radius 0.7285" in lines[2]
    assert "not searched" in lines[-1]


def test_cli_json_for_a_gains_file(tmp_path):
    path = tmp_path / "g.json"
    SurfaceGains(lam0=130.0, alpha0=12.0).save(path)
    p = _run("--gains", str(path), "--json", "--no-push", "--steps", "10")
    assert p.returncode == 0, p.stderr
    r = json.loads(p.stdout)
    assert r["gains"]["lam0"] == [130.0] * 4
    assert 0 < r["floquet"]["spectral_radius"] < 1
    assert r["largest_push_Nm"] == {"pinned": None, "point_foot": None}


def test_cli_bad_gains_file_is_one_line(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    p = _run("--gains", str(bad))
    assert p.returncode == 2
    assert p.stderr.count("\n") == 1 and p.stderr.startswith("workbench: error:")


@pytest.mark.slow
def test_pushes_are_searched(paper_report):
    r = gain_set_report(SurfaceGains.paper(F0=1500.0), steps=20, pushes=True)
    lp = r["largest_push_Nm"]
    # pinning the foot removes the lift-off limit, so it recovers at least as large a push
    assert lp["pinned"] >= lp["point_foot"] - 10.0 and lp["point_foot"] > 0  # 10 N m: the bisection resolution


def test_json_is_strict_for_an_unstable_cycle():
    from workbench.core.fileio import json_safe

    report = {"floquet": {"gsn": float("inf"), "spectral_radius": 1.2}, "x": [float("nan"), 1.0]}
    text = json.dumps(json_safe(report), allow_nan=False)
    assert json.loads(text) == {"floquet": {"gsn": None, "spectral_radius": 1.2}, "x": [None, 1.0]}
