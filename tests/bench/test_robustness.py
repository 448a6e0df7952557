"""(h) of ``workbench bench``: the model-error walks on both routes and the MFPT estimate, at a toy size: the
figures are there, positive and consistent (a target is a number in bench.json, never an assertion here)."""

from __future__ import annotations

import math

import pytest

from workbench.bench.robustness import bench_robustness

pytestmark = pytest.mark.codegen


def test_the_robustness_section_reports_both_routes_and_the_mfpt():
    out = bench_robustness(plants=20, cvodes_plants=1, mfpt_walks=30, steps=4, mfpt_steps=10)
    me, m = out["model_error"], out["mfpt"]
    assert me["compiled_walks_per_s"] > 0 and me["cvodes_walks_per_s"] > 0
    assert me["ratio"] == pytest.approx(me["compiled_walks_per_s"] / me["cvodes_walks_per_s"])
    assert 0 <= me["survival"] <= 1 and me["plants"] == 20 and me["steps"] == 4
    assert m["walks"] == 30 and m["wall_time_s"] > 0 and m["falls"] <= 30
    assert m["mfpt_low"] <= m["mfpt"] <= m["mfpt_high"] or (m["falls"] == 0 and math.isinf(m["mfpt"]))
