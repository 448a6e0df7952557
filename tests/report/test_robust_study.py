"""The robust study (``report.robust_study``) and its figure (``plots.verify``): the folder is written as one set,
its README is rendered from summary.json alone and shows the summary's numbers, verifications already made are
reused, and (slow) the whole study at the quick scale on a fake results summary with two gain sets."""

from __future__ import annotations

import copy
import json
import re

import pytest
from conftest import paper_verification_quick

from workbench.core.errors import ConfigError, ParameterError
from workbench.core.fileio import read_manifest
from workbench.model.control import SurfaceGains
from workbench.report.robust_study import COMMAND, ROBUST, redraw, render_readme, robust_study

pytestmark = pytest.mark.codegen


@pytest.fixture(scope="module")
def paper():
    return paper_verification_quick()


def _rows(readme: str) -> dict:
    """The comparison table's rows: label -> cells."""
    block = readme.split("## The gain sets", 1)[1].split("\n\n", 2)[1]
    rows = [r.strip("|").split(" | ") for r in block.splitlines()[2:]]
    return {r[0].strip(): [c.strip() for c in r[1:]] for r in rows}


def _check_row(cells: list, v: dict) -> None:
    f, w, t, p = v["stability"]["floquet"], v["walk"], v["targets"], v["pushes"]
    assert cells[0] == f"{f['spectral_radius']:.4f}"
    assert cells[1] == f"{f['gsn']:.3g}"
    assert cells[3] == f"{max(w['peak_torque_Nm']):.0f}" and cells[4] == f"{w['required_friction']:.3f}"
    wp = p["weakest_within_limit"]
    assert cells[5].startswith(f"{wp['push_Nm']:g} N m at {wp['onset_s']:g} s")
    assert cells[6] == f"{p['recovered']['point_foot']} / {p['recovered']['pinned']} (of {p['walks']['point_foot']})"
    assert cells[7] == f"{v['monte_carlo']['within_limits']:.1%}"
    e = v["mfpt"]["within_limits"]
    assert cells[8] == f"{e['estimate']:.3g} [{e['low']:.3g}, {e['high']:.3g}]"
    assert cells[9] == f"{t['mfpt_ratio']['value']:.3g}"
    assert cells[10] == f"{sum(x['met'] for x in t.values())}/{len(t)}"


def _check_targets(readme: str, v: dict) -> None:
    block = readme.split("## The robust set's targets", 1)[1].split("## The tuner's record")[0]
    for name, t in v["targets"].items():
        line = next(x for x in block.splitlines() if x.startswith(f"| `{name}`"))
        cells = [c.strip() for c in line.strip("|").split(" | ")]
        assert cells[2] == f"{t['sense']} {t['threshold']:g}"
        assert cells[3] == ("**met**" if t["met"] else "not met")
        if name != "mfpt_ratio":
            assert cells[1] == f"{t['value']:.4g}"


def test_the_folder_is_one_set_and_its_readme_is_the_summary(paper, tmp_path):
    out = tmp_path / "robust_tune"
    record = {"status": "converged", "success": True, "message": "a fake record", "push_Nm": 712.5,
              "active": ["torque"], "starts": [
                  {"status": "Solve_Succeeded", "iterations": 41, "push_Nm": 712.5, "active": ["torque", "mu"]},
                  {"status": "Infeasible_Problem_Detected", "iterations": 200, "push_Nm": None, "active": []}]}
    # the paper's gains stand in for the robust set: its verification is reused, nothing is walked
    s = robust_study(out, robust=paper, tune_record=record, summary_path=None, scale="quick")
    assert sorted(read_manifest(out)) == ["README.md", "frontier.png", "push_check.png", "summary.json",
                                          "targets.png"]
    saved = json.loads((out / "summary.json").read_text())
    assert saved["gain_sets"]["paper"] == saved["gain_sets"][ROBUST] == paper.summary()
    assert saved["command"] == COMMAND and saved["robust"] == ROBUST and saved["tune_record"] == record
    readme = (out / "README.md").read_text()
    assert readme == render_readme(saved) and f"`{COMMAND}`" in readme
    rows = _rows(readme)
    assert list(rows) == ["paper (Table II)", "robust-tuned"]
    for cells in rows.values():
        _check_row(cells, saved["gain_sets"]["paper"])
    _check_targets(readme, saved["gain_sets"][ROBUST])
    # the tuner's record: every start with its status, iterations, objective and active constraints
    assert "| 0 | Solve_Succeeded | 41 | 712.5 | torque, mu |" in readme
    assert "| 1 | Infeasible_Problem_Detected | 200 | n/a | none |" in readme
    assert s["figures"] == ["targets.png", "frontier.png", "push_check.png"]
    # the README and the targets figure drawn again from summary.json alone: the same README
    assert redraw(out) == saved and (out / "README.md").read_text() == readme
    assert sorted(read_manifest(out)) == sorted(s["figures"] + ["README.md", "summary.json"])
    # without a robust set the old push check is not carried over
    robust_study(out, summary_path=None, scale="quick", verified=[paper])
    assert "push_check.png" not in read_manifest(out) and not (out / "push_check.png").exists()
    assert "No robust set was given" in (out / "README.md").read_text()


def test_each_row_shows_its_own_set(paper):
    """Three gain sets with different numbers: each row and the robust set's targets show that set's."""
    base = json.loads(json.dumps(paper.summary()))
    sets = {"paper": base}
    for name, (rho, frac, est) in {"orbital_radius": (0.1207, 0.07, 5.93), ROBUST: (0.42, 0.995, 2500.0)}.items():
        v = copy.deepcopy(base)
        v["stability"]["floquet"]["spectral_radius"] = v["targets"]["spectral_radius"]["value"] = rho
        v["targets"]["spectral_radius"]["met"] = rho <= 0.5
        v["monte_carlo"]["within_limits"] = v["targets"]["model_error"]["value"] = frac
        v["targets"]["model_error"]["met"] = frac >= 0.99
        v["mfpt"]["within_limits"].update(estimate=est, low=0.9 * est, high=1.1 * est)
        ratio = est / base["mfpt"]["within_limits"]["estimate"]
        v["targets"]["mfpt_ratio"].update(value=ratio, met=ratio >= 100)
        sets[name] = v
    summary = {"command": COMMAND, "scale": "quick", "sigma_m": 0.01, "wall_time_s": 90.0, "robust": ROBUST,
               "controller": {"robust_gain": "eq34", "torso_acceleration": "model"},
               "limits": {"grf_min_N": 0.0, "mu": 0.6, "torque_max_Nm": 600.0}, "gain_sets": sets,
               "tune_record": None}
    readme = render_readme(summary)
    rows = _rows(readme)
    assert list(rows) == ["paper (Table II)", "orbital, radius-tuned", "robust-tuned"]
    for label, name in zip(rows, sets):
        _check_row(rows[label], sets[name])
    _check_targets(readme, sets[ROBUST])
    assert "No tuner record" in readme


def test_the_targets_figure_draws_every_set(paper, tmp_path):
    from workbench.plots.figure import save_figure
    from workbench.plots.verify import targets_figure

    s = paper.summary()
    fig = targets_figure({"paper": s, ROBUST: s}, {"paper": "paper (Table II)"})
    assert len(fig.axes) == 4
    assert [t.get_text() for t in fig.axes[0].get_xticklabels()] == ["paper (Table II)", ROBUST]
    assert save_figure(fig, tmp_path / "t.png").stat().st_size > 10_000


@pytest.mark.parametrize("kwargs, error, match", [
    ({"scale": "tiny"}, ParameterError, "scale"), ({"robust": "paper"}, ParameterError, "robust"),
    ({"tune_record": [1, 2]}, ParameterError, "tune_record"), ({"controller": "model"}, ParameterError, "controller"),
    ({"verified": [1]}, ParameterError, "verified")])
def test_bad_arguments_are_refused_before_any_walk(tmp_path, kwargs, error, match):
    with pytest.raises(error, match=match):
        robust_study(tmp_path / "out", summary_path=None, **kwargs)
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


def test_a_summary_that_is_not_reproduces_is_refused(tmp_path):
    bad = tmp_path / "summary.json"
    bad.write_text(json.dumps({"comparison": {}}))
    with pytest.raises(ConfigError, match="comparison.gain_sets"):
        robust_study(tmp_path / "out", summary_path=bad)


@pytest.mark.slow
def test_the_study_at_the_quick_scale_on_two_recorded_sets(paper, tmp_path):
    """The whole study: a fake results summary with two gain sets, a robust set, every set verified."""
    radius = SurfaceGains(lam_a=(27.46, 5.081, 8.509, 9.290), lam0=(136.2, 159.6, 212.5, 92.61),
                          alpha0=(19.91, 9.797, 15.95, 15.76))
    gsn = SurfaceGains(lam0=(150.0, 143.0, 143.0, 143.0))
    fake = tmp_path / "summary.json"
    fake.write_text(json.dumps({"comparison": {"gain_sets": {"orbital_radius": {"gains": radius.to_dict()},
                                                             "orbital_gsn": {"gains": gsn.to_dict()}}}}))
    robust = SurfaceGains.paper(F0=300.0)
    out = tmp_path / "robust_tune"
    s = robust_study(out, robust=robust, summary_path=fake, scale="quick", verified=[paper])
    assert list(s["gain_sets"]) == ["paper", "orbital_radius", "orbital_gsn", ROBUST]
    saved = json.loads((out / "summary.json").read_text())
    readme = (out / "README.md").read_text()
    assert readme == render_readme(saved)
    rows = _rows(readme)
    for label, name in zip(rows, saved["gain_sets"]):
        v = saved["gain_sets"][name]
        assert v["gains"] == {"paper": SurfaceGains.paper(), "orbital_radius": radius, "orbital_gsn": gsn,
                              ROBUST: robust}[name].to_dict()
        measured = (all(v[k] is not None for k in ("monte_carlo", "mfpt")) and v["pushes"]["weakest_within_limit"]
                    and v["stability"]["floquet"].get("gsn") is not None and v["mfpt"]["within_limits"]["high"])
        if measured:
            _check_row(rows[label], v)
        # every other set's MFPT ratio divides by the paper's MFPT of the same walks
        assert v["mfpt_reference"] == saved["gain_sets"]["paper"]["mfpt"]
    _check_targets(readme, saved["gain_sets"][ROBUST])
    assert re.search(r"MFPT at sigma 10 mm is [\d.]+ steps: inside", readme)
