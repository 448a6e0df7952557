"""results/README.md is rendered from summary.json through a template: every number on the page comes from the
summary, none is typed into the template's prose or the code."""

from __future__ import annotations

import json
import re
from importlib import resources
from pathlib import Path

from workbench.report.reproduce import PAPER, render_readme

TEMPLATE = resources.files("workbench.report").joinpath("templates", "results_readme.md").read_text()


def _literal_text(template: str) -> str:
    return re.sub(r"\{[^{}]*\}", "", template)


def test_template_prose_holds_no_measured_number():
    """Outside its placeholders the template holds words, equation and figure numbers only: no decimals, no
    multi-digit measured values."""
    text = _literal_text(TEMPLATE)
    decimals = re.findall(r"\d+\.\d+", text)
    assert not decimals, f"numbers typed into the template: {decimals}"
    big = [m for m in re.findall(r"(?<![A-Za-z_])\d{2,}(?![A-Za-z_])", text)]
    # eqs 13, 25, 26, 34 and Figs 12, 13: names, not measurements
    assert set(big) <= {"12", "13", "25", "26", "34"}, f"multi-digit numbers in the template's prose: {set(big)}"


def _summary() -> dict:
    committed = Path(__file__).resolve().parents[2] / "results" / "summary.json"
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


def test_measured_push_rows_and_step_tables_come_from_the_summary():
    s = _summary()
    row = {"step": 4, "min_grf_vertical_N": 431.96, "min_grf_t_step_s": 0.44021, "peak_torque_Nm": [1.0, 2.0, 3.0, 4.0],
           "touchdown": True, "step_time_s": 0.44023, "impulse_vertical_Ns": 4.9612, "ended": None,
           "peak_torque_push_Nm": [264.4, 632.2, 85.1, 11.3]}
    after = {"step": 5, "min_grf_vertical_N": -4.6e-8, "min_grf_t_step_s": 0.03271, "peak_torque_Nm": [5.0] * 4,
             "touchdown": False, "step_time_s": None, "impulse_vertical_Ns": None, "ended": "lift_off"}
    s["push"]["step"] = 4
    s["push_measured_acceleration"] = {
        "pinned": {"status": "completed", "message": "walked", "applied": True, "recovered": True,
                   "steps_to_recover": 7, "steps_completed": 50, "min_grf_vertical_N": -195.06,
                   "peak_torque_Nm": [831.8, 2249.9, 1885.3, 565.4], "steps": [row]},
        "point_foot": {"status": "lift_off", "message": "lift_off: it lifted", "applied": True, "recovered": False,
                       "steps_to_recover": None, "steps_completed": 4, "min_grf_vertical_N": -4.6e-8,
                       "peak_torque_Nm": [1.0] * 4, "steps": [row, after], "F0_Nm": 1500.0},
        "point_foot_F0_0": {"status": "completed", "message": "walked 50", "applied": True, "recovered": True,
                            "steps_to_recover": 5, "steps_completed": 50, "min_grf_vertical_N": 399.5,
                            "peak_torque_Nm": [220.3, 550.6, 359.1, 91.2], "steps": [row], "F0_Nm": 0.0}}
    s["largest_recovered_push_by_variant_Nm"] = {"model_pinned": 317.2, "measured_point_foot": 525.0}
    page = render_readme(s)
    for expected in ("completed, recovered: yes (steps to recover: 7)", "lift_off, recovered: no", "Min F_y = -195 N",
                     "832, 2250, 1885, 565 N m (while pushed: 264, 632, 85, 11)", "at 0.4402 s into the push step",
                     "vertical impulse 4.96 N s", "F_y falls to 0 N at 0.0327 s, where the walk ends (lift_off)",
                     "model, pinned 317; measured, point foot 525", "| 4 | 432 | 0.4402 |", "| 5 | 0 | 0.0327 |",
                     "lift_off: it lifted", "point foot, F0 = 0 N m (k = eta) | - | completed, recovered: yes "
                     "(steps to recover: 5)", "Min F_y = 400 N; peak torques 220, 551, 359, 91 N m",
                     "the large k that F0 = 1500 N m asks for, not the push, is what lifts the point foot"):
        assert expected in page, f"{expected!r} missing from the rendered README"
    assert "-0 " not in page
