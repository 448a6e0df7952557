"""Robustness at speed (``analysis.montecarlo``) and ``workbench robustness``: the draws are seeded and independent,
a batch of drawn walks is each walk alone, an undisturbed cycle never falls, and the MFPT follows the walks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from workbench.analysis.montecarlo import DisturbanceModel, robustness_walks
from workbench.analysis.robustness import perturbed_params
from workbench.core.errors import ParameterError
from workbench.model.control import SurfaceGains
from workbench.model.params import BipedParams
from workbench.walk.options import DriverOptions, SimOptions
from workbench.walk.walker import Walker

pytestmark = pytest.mark.codegen


@pytest.fixture(scope="module")
def engine():
    return Walker().engine("compiled")


def test_draws_are_seeded_and_their_streams_independent():
    T = 0.45
    a = DisturbanceModel(plant_spread=0.2, ground_sigma=0.004).draw(50, 6, seed=3, step_time=T)
    b = DisturbanceModel(plant_spread=0.2, ground_sigma=0.004, push_sigma=80.0).draw(50, 6, seed=3, step_time=T)
    np.testing.assert_array_equal(a.factors, b.factors)  # the pushes switched on change neither plants nor ground
    np.testing.assert_array_equal(a.rises, b.rises)
    assert np.all((a.factors >= 0.8) & (a.factors <= 1.2)) and a.factors.std() > 0.05
    assert not np.array_equal(a.factors, DisturbanceModel(plant_spread=0.2).draw(50, 6, 4, T).factors)
    assert abs(a.rises.std() - 0.004) < 0.0008
    pushes = [p for d in b.disturbances for p in d.pushes]
    assert len(pushes) == 50 * 6  # probability 1: every step pushed
    assert all(0.0 <= p.start <= T - p.duration + 1e-12 and p.duration == 0.02 for p in pushes)
    signs = np.sign([p.torque for p in pushes])
    assert 0.35 < np.mean(signs > 0) < 0.65
    fwd = DisturbanceModel(push_sigma=80.0, push_sign="forward", push_probability=0.5, first_step=3)
    d = fwd.draw(200, 6, seed=1, step_time=T).disturbances
    steps = [p.step for x in d for p in x.pushes]
    assert min(steps) >= 3 and all(p.torque > 0 for x in d for p in x.pushes)
    assert 0.4 < len(steps) / (200 * 4) < 0.6


@pytest.mark.parametrize("bad, match", [({"plant_spread": 0.6}, "plant_spread"), ({"push_sign": "up"}, "push_sign"),
                                        ({"ground_sigma": -1.0}, "ground_sigma"),
                                        ({"push_probability": 1.5}, "push_probability")])
def test_a_bad_disturbance_model_is_refused(bad, match):
    with pytest.raises(ParameterError, match=match):
        DisturbanceModel(**bad)


def test_the_batch_walks_each_draw_as_a_walk_alone(engine):
    """The lean path (one library, per-walk plants and disturbance tables) gives each walk's single walk on an
    engine of that plant, bit for bit: status and touchdowns."""
    model = DisturbanceModel(plant_spread=0.15, ground_sigma=0.005, push_sigma=60.0, push_probability=0.5)
    run = robustness_walks(engine, SurfaceGains.paper(), model, walks=6, steps=4, seed=5, start="reference",
                           workers=2)
    draws = model.draw(6, 4, 5, engine.step_time, BipedParams.paper())
    for i in range(6):
        alone = Walker(plant=draws.plants[i], model=BipedParams.paper()).engine("compiled")
        r = alone.walk(SurfaceGains.paper(), 4, disturbance=draws.disturbances[i],
                       driver=DriverOptions(samples=False))
        assert (run.statuses[i], run.steps_completed[i]) == (r.status, r.steps_completed), r.message
    np.testing.assert_array_equal(run.factors, draws.factors)
    assert perturbed_params(BipedParams.paper(), draws.factors[0]) == draws.plants[0]


def test_the_undisturbed_cycle_never_falls_and_its_mfpt_is_unbounded(engine):
    run = robustness_walks(engine, SurfaceGains.paper(), DisturbanceModel(), walks=40, steps=5, seed=0)
    assert run.survival == 1.0 and run.counts() == {"completed": 40}
    m = run.mfpt
    assert math.isinf(m.mfpt) and math.isinf(m.mfpt_high) and m.falls == 0
    # no fall in 200 steps at risk: the exact one-sided bound, about a third of them (the rule of three)
    assert 50 < m.mfpt_low < 80
    s = run.summary()
    assert s["survival"] == 1.0 and s["walks"] == 40 and "MFPT inf" in run.message


def test_the_mfpt_follows_the_walks_and_rough_ground_shortens_it(engine):
    rough = robustness_walks(engine, SurfaceGains.paper(), DisturbanceModel(ground_sigma=0.015), walks=60, steps=30,
                             seed=2, samples=True, markov_cells=4)
    m = rough.mfpt
    fell = rough.statuses != "completed"
    assert fell.sum() == m.falls > 30
    assert m.mfpt == pytest.approx(rough.steps_completed.sum() / fell.sum())  # steps completed per fall
    assert m.mfpt_low < m.mfpt < m.mfpt_high < 30
    assert np.all(np.isfinite(rough.peak_tau[~fell])) and np.all(rough.min_grf_y[~fell] > 0)
    assert rough.markov is not None and 0 < rough.markov.chain.lambda2 < 1
    # the friction needed is a row too, and within_limits judges the rows as Limits.within_batch judges a batch
    from workbench.walk.limits import Limits

    assert np.all(np.isfinite(rough.required_friction))
    peak = rough.peak_tau.max(axis=1)
    for lim in (Limits(), Limits(torque_max=float(np.median(peak))), Limits(mu=0.2)):
        within = rough.within_limits(lim)
        assert np.array_equal(within, ~fell & (peak <= lim.torque_max) & (rough.required_friction <= lim.mu)
                              & (rough.min_grf_y >= 0))
    with pytest.raises(ParameterError, match="samples=True"):
        robustness_walks(engine, None, None, walks=2, steps=2).within_limits(lim)
    gentle = robustness_walks(engine, SurfaceGains.paper(), DisturbanceModel(ground_sigma=0.003), walks=60, steps=30,
                              seed=2)
    assert gentle.mfpt.mfpt > m.mfpt_high


def test_the_command_prints_the_mfpt(capsys):
    from workbench.cli.main import main

    assert main(["robustness", "--walks", "20", "--steps", "4", "--ground-sigma", "0.004", "--seed", "1"]) == 0
    out = capsys.readouterr().out
    assert "20 walks of 4 steps (ground sigma 4 mm)" in out and "MFPT" in out and "walks/s" in out
    assert main(["robustness", "--spread", "0.9", "--walks", "2"]) == 2
    err = capsys.readouterr().err
    assert "plant_spread" in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_options_of_the_walks_are_kept(engine):
    run = robustness_walks(engine, SurfaceGains.paper(), DisturbanceModel(ground_sigma=0.01), walks=10, steps=8,
                           seed=4, options=SimOptions(pinned=True))
    assert run.options.pinned and not any(str(s).startswith("lift_off") for s in run.statuses)
