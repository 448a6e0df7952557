"""The step-to-step map: the paper's walk is a stable fixed point, and the linearisation predicts perturbations."""

import json

import numpy as np
import pytest

from workbench.model.control import SurfaceGains
from workbench.stability.poincare import PoincareError, floquet, step_map
from workbench.walk.walker import SimOptions, Walker


@pytest.fixture(scope="module")
def cycle(walker):
    return floquet(SurfaceGains.paper(), walker, settle_steps=80)


def test_paper_walk_is_a_stable_fixed_point(cycle):
    print(f"Floquet multipliers |mu|: {np.round(np.abs(cycle.multipliers), 4)}")
    assert cycle.residual < 1e-8, f"|P(x*) - x*| = {cycle.residual:.2e}: not settled on the limit cycle"
    assert cycle.stable and cycle.spectral_radius < 0.95, f"spectral radius {cycle.spectral_radius:.3f}"
    # every post-impact state lies on the touchdown surface: one multiplier vanishes
    assert np.abs(cycle.multipliers).min() < 1e-4


def test_summary_is_json_ready_and_report_formats_it(cycle):
    s = cycle.summary()
    assert json.loads(json.dumps(s, allow_nan=False)) == s
    assert s["stable"] is True and s["spectral_radius"] == cycle.spectral_radius and len(s["multipliers_abs"]) == 10
    assert f"spectral radius {s['spectral_radius']:.4f}" in cycle.report()
    assert cycle.report().startswith("floquet: stable: ") and s["method"] == "finite_differences"
    # what differences of whole steps cannot give is None, not a number
    assert s["gsn"] is None and cycle.d_gains is None and s["newton_iterations"] is None
    assert s["step_time"] == pytest.approx(0.4487, abs=1e-3)


def test_linearisation_predicts_a_perturbation_over_steps(walker, cycle):
    rng = np.random.default_rng(3)
    delta = 1e-4 * rng.standard_normal(10)
    x = cycle.fixed_point + delta
    predicted = delta.copy()
    for k in range(4):
        x = step_map(walker, SurfaceGains.paper(), x)
        predicted = cycle.jacobian @ predicted
        err = np.linalg.norm((x - cycle.fixed_point) - predicted)
        assert err < 0.05 * np.linalg.norm(delta), f"step {k + 1}: linear prediction off by {err:.2e}"


def test_a_walk_that_falls_has_no_cycle():
    w = Walker(options=SimOptions(max_step_time_factor=0.5))
    with pytest.raises(PoincareError, match="no limit cycle"):
        floquet(SurfaceGains.paper(), w, settle_steps=3)
