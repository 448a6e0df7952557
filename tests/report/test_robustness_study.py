"""``workbench robustness --study`` at a toy size: every cell and curve point walked, the summary, README and
figures written, and the README's numbers the summary's."""

from __future__ import annotations

import json

import pytest

from workbench.report import robustness_study as study

pytestmark = pytest.mark.codegen


def test_a_small_study_writes_its_folder(tmp_path, monkeypatch):
    monkeypatch.setitem(study.SCALES, "tiny", (6, 5, 4, 12))
    monkeypatch.setattr(study, "SPREADS", (0.2,))
    monkeypatch.setattr(study, "GROUND_SIGMA_MM", (5.0, 15.0))
    monkeypatch.setattr(study, "PUSH_SIGMA_NM", (100.0,))
    monkeypatch.setattr(study, "CURVE_SPREADS", (0.2,))
    monkeypatch.setattr(study, "VARIANTS", {"model_F0_0": ("model", 0.0), "measured_F0_1500": ("measured", 1500.0)})
    seen = []
    s = study.run_study(tmp_path / "rob", "tiny", summary_path=None, workers=2, progress=seen.append)
    names = {p.name for p in (tmp_path / "rob").iterdir()}
    assert {"summary.json", "README.md", "model_error.png", "mfpt_curves.png", "failure_modes.png"} <= names
    assert json.loads((tmp_path / "rob" / "summary.json").read_text())["plants_per_cell"] == 6
    assert set(s["monte_carlo"]) == {"model_F0_0_spread_20", "measured_F0_1500_spread_20"}
    for row in s["monte_carlo"].values():
        assert row["walks"] == 6 and sum(row["counts"].values()) == 6 and 0 <= row["survival"] <= 1
    assert set(s["curves"]) == {f"paper/{v}/{a}" for v in study.VARIANTS
                                for a in ("ground_sigma_mm", "push_sigma_Nm", "spread")}
    assert len(seen) == 2 + 2 * 4 + 1 and seen[-1].done == seen[-1].total
    readme = (tmp_path / "rob" / "README.md").read_text()
    row = s["monte_carlo"]["model_F0_0_spread_20"]
    assert f"| model_F0_0 | +-20 % | {row['survival']:.1%} |" in readme
    assert "Markov chain" in readme and "![MFPT curves](mfpt_curves.png)" in readme
    (tmp_path / "rob" / "README.md").unlink()
    assert study.redraw(tmp_path / "rob")["plants_per_cell"] == 6
    assert (tmp_path / "rob" / "README.md").read_text() == readme


def test_gain_sets_read_the_recorded_tuned_sets(tmp_path):
    from workbench.core.errors import ConfigError
    from workbench.model.control import SurfaceGains

    assert set(study.gain_sets(None)) == {"paper"}
    f = tmp_path / "summary.json"
    f.write_text(json.dumps({"comparison": {"gain_sets": {"orbital_radius": {"gains": SurfaceGains(
        eta=50.0).to_dict()}}}}))
    sets = study.gain_sets(f)
    assert set(sets) == {"paper", "orbital_radius"} and sets["orbital_radius"].eta[0] == 50.0
    f.write_text("{}")
    with pytest.raises(ConfigError, match="comparison.gain_sets"):
        study.gain_sets(f)
