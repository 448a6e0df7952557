"""results/README.md is rendered from summary.json through a template: every number on the page comes from the
summary, none is typed into the template's prose or the code."""

from __future__ import annotations

import json
import re
from importlib import resources
from pathlib import Path

from workbench.reproduce import PAPER, render_readme

TEMPLATE = resources.files("workbench").joinpath("templates", "results_readme.md").read_text()


def _literal_text(template: str) -> str:
    return re.sub(r"\{[^{}]*\}", "", template)


def test_template_prose_holds_no_measured_number():
    """Outside its placeholders the template holds words, equation and figure numbers only: no decimals, no
    multi-digit measured values."""
    text = _literal_text(TEMPLATE)
    decimals = re.findall(r"\d+\.\d+", text)
    assert not decimals, f"numbers typed into the template: {decimals}"
    big = [m for m in re.findall(r"(?<![A-Za-z_])\d{2,}(?![A-Za-z_])", text)]
    # eqs 13, 25, 26, 34: names, not measurements
    assert set(big) <= {"13", "25", "26", "34"}, f"multi-digit numbers in the template's prose: {set(big)}"


def _summary() -> dict:
    committed = Path(__file__).resolve().parents[1] / "results" / "summary.json"
    s = json.loads(committed.read_text())
    s["paper"] = dict(PAPER)
    s.setdefault("figures", ["fig2_hurwitz.png", "fig5_torso.png"])
    s["context"] = {"weight_N": 784.8, "step_time_s": 0.45, "step_length_m": 0.45, "reference_speed_m_s": 1.0,
                    "grf_settle_s": 0.1234, "eq34_underbudget_max": 35.16, "eq34_underbudget_min": 24.25,
                    "largest_eigenvalue_range_per_s": [3.291, 3.452], "pendulum_rate_range_per_s": [3.414, 3.463]}
    return s


def test_every_number_comes_from_the_summary():
    s = _summary()
    s["mean_torso_angle_deg"] = 5.1234
    s["peak_grf_vertical_N"] = 1234.4
    s["poincare"] = {"spectral_radius": 0.654321, "stable": True, "residual": 3e-11}
    page = render_readme(s)
    for expected in ("| 5.12 |", "| 1234 |", "0.6543", "3.0e-11", "35.2 times", "at least 24.2 times",
                     "[3.29, 3.45] 1/s", "[3.41, 3.46] 1/s", "within 0.123 s", "(785 N)", "0.08 deg apart",
                     "locally exponentially stable"):
        assert expected in page, f"{expected!r} missing from the rendered README"
    for name in s["figures"]:
        assert f"]({name})" in page


def test_missing_values_are_dashes_not_errors():
    page = render_readme({"steps_completed": 3, "status": "fell", "figures": []})
    assert "| 3 (fell) |" in page and "| - |" in page
    assert "not computed." in page
