"""The verification of a gain set (``analysis.verify``): a quick verification of the paper's gains end to end, each
target judged against the raw walks behind it, the MFPT within the limits checked walk by walk, bad arguments
refused."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import paper_verification_quick

from workbench.analysis.verify import (
    MFPT_SEED,
    SCALES,
    TARGETS,
    _mfpt_within,
    first_break_step,
    verify_gains,
)
from workbench.core.errors import ParameterError
from workbench.model.control import SurfaceGains
from workbench.walk.limits import Limits
from workbench.walk.options import DriverOptions

pytestmark = pytest.mark.codegen


@pytest.fixture(scope="module")
def v():
    return paper_verification_quick()


def test_the_targets_are_judged_by_their_thresholds(v):
    s = v.summary()
    assert json.loads(json.dumps(s, allow_nan=False)) == s
    assert set(v.targets) == set(TARGETS) == set(s["targets"])
    for name, t in v.targets.items():
        value, thr = t["value"], t["threshold"]
        expect = value is not None and thr is not None and (value >= thr if t["sense"] == ">=" else value <= thr)
        assert t["met"] is expect, name
        assert t["binds"], name
    assert v.success is all(t["met"] for t in v.targets.values()) is False and v.status == "not_met"
    # the paper's gains: the nominal walk is within the limits, nothing else of the issue is met
    assert [k for k, t in v.targets.items() if t["met"]] == ["nominal_walk"]
    for name in TARGETS:
        assert name in v.report()


def test_each_value_is_the_raw_walks(v):
    t = v.targets
    # (a) the walk's torque margin is 600 N m minus its peak, as a fraction of the limit
    peak = max(v.walk["peak_torque_Nm"])
    assert v.walk["margins"]["torque"] == pytest.approx(600.0 - peak)
    assert t["nominal_walk"]["value"] == pytest.approx(min(v.walk["margins_fraction"].values()))
    # (b) the paper's cycle
    assert t["spectral_radius"]["value"] == v.stability["floquet"]["spectral_radius"] == pytest.approx(0.7285,
                                                                                                       abs=1e-3)
    # (c) walks recovered of the walks pushed, point foot; the weakest push is the frontier's least at 600 N m
    c = v.push_point
    assert not c.pinned and v.push_pinned.pinned
    assert t["push_700"]["value"] == int(c.recovered.sum()) and t["push_700"]["threshold"] == c.walks == \
        2 * len(SCALES["quick"]["onsets"])
    assert v.weakest_push["push_Nm"] == v.frontier.at(600.0).min()
    # (d) the fraction of the rows within the limits
    run = v.monte_carlo_run
    ok = ((run.statuses == "completed") & (run.peak_tau.max(axis=1) <= 600.0)
          & (np.nan_to_num(run.required_friction, nan=np.inf) <= 0.6) & (run.min_grf_y >= 0.0))
    assert run.walks == SCALES["quick"]["plants"] and 0 < ok.sum() < run.walks
    assert t["model_error"]["value"] == ok.sum() / run.walks == v.monte_carlo["within_limits"]
    assert sum(v.monte_carlo["binding"].values()) == run.walks - ok.sum()
    assert v.monte_carlo["survival"] == np.mean(run.statuses == "completed") >= t["model_error"]["value"]
    # (e) the reference is the paper's gains themselves: the same walks, ratio 1
    m, r = v.mfpt, v.mfpt_run
    assert v.mfpt_reference is m and t["mfpt_ratio"]["value"] == 1.0
    fell = r.statuses != "completed"
    assert m["falls_only"]["estimate"] == pytest.approx(r.steps_completed.sum() / fell.sum())
    w = m["within_limits"]
    assert w["falls"] >= m["falls_only"]["falls"] and w["steps_completed"] <= r.steps_completed.sum()
    assert w["estimate"] == pytest.approx(w["steps_completed"] / w["falls"])
    assert m["walks"] == SCALES["quick"]["mfpt_walks"] and m["search_walks"] >= m["walks_breaking_a_limit"]
    # sigma 10 mm is where the issue puts the paper's gains: an MFPT of 10-100 steps
    assert 10 <= w["estimate"] <= 100 and t["mfpt_ratio"]["reference_in_band"]


def test_a_limit_break_is_a_first_passage_at_its_step(walker):
    """Each walk that breaks the torque limit is a passage after the steps it completed within the limit: walked
    alone to that many steps it stays within the limit, one step more and it breaks it (or falls)."""
    engine = walker.engine("compiled")
    gains, lim = SurfaceGains.paper(), Limits(torque_max=520.0)
    m, run, k, passed = _mfpt_within(engine, gains, walker.options, lim, 0.01, 20, 30, 2, None)
    fell = run.statuses != "completed"
    moved = np.flatnonzero(passed & ((k < run.steps_completed) | ~fell))
    assert moved.size == m["passages_by_limit"] > 0
    from workbench.analysis.montecarlo import DisturbanceModel, cycle_state

    x0 = cycle_state(engine, gains, walker.options)
    draws = DisturbanceModel(ground_sigma=0.01).draw(20, 30, MFPT_SEED, engine.step_time, engine.plant.params)
    for i in moved[:2]:
        d = draws.disturbances[i]
        # the whole walk's samples put its first break in the step after those completed within the limit
        assert first_break_step(engine.walk(gains, 30, x0, None, walker.options, disturbance=d), lim) == k[i] + 1
        for steps, within in ((int(k[i]), True), (int(k[i]) + 1, False)):
            if steps == 0:
                continue
            b = engine.walk_many(gains, steps, x0, options=walker.options, driver=DriverOptions(samples=True),
                                 disturbance=[d])
            assert bool(lim.within_batch(b)[0]) is within, (i, steps)
    # walks that complete every step but break the limit on the way (their step found by the search over their
    # first steps) agree with their whole walk's samples too
    gentle = DisturbanceModel(ground_sigma=0.003)
    m3, run3, k3, passed3 = _mfpt_within(engine, gains, walker.options, Limits(torque_max=490.0), 0.003, 12, 24, 2,
                                         None)
    done = np.flatnonzero((run3.statuses == "completed") & passed3)
    assert done.size >= 5 and m3["censored"] == 12 - done.size
    x3 = cycle_state(engine, gains, walker.options)
    d3 = gentle.draw(12, 24, MFPT_SEED, engine.step_time, engine.plant.params).disturbances
    for i in done[::max(1, done.size // 3)]:
        r = engine.walk(gains, 24, x3, None, walker.options, disturbance=d3[i])
        assert first_break_step(r, Limits(torque_max=490.0)) == k3[i] + 1
    # with limits nothing reaches, the first passages are the falls
    m2, run2, k2, passed2 = _mfpt_within(engine, gains, walker.options, Limits(torque_max=1e6, mu=10.0), 0.01, 12,
                                         20, 2, None)
    assert m2["passages_by_limit"] == 0 and np.array_equal(k2, run2.steps_completed)
    assert m2["within_limits"]["estimate"] == m2["falls_only"]["estimate"]


def test_first_break_step_reads_the_samples(walker):
    r = walker.walk(3)
    assert first_break_step(r, Limits()) is None
    step1 = np.abs(r.tau[r.step == 1]).max()
    later = np.abs(r.tau[r.step > 1]).max()
    if later > step1:   # a limit the first step keeps and a later one breaks
        assert first_break_step(r, Limits(torque_max=float(step1) + 1e-6)) > 1
    assert first_break_step(r, Limits(mu=1e-3)) == 1


@pytest.mark.parametrize("kwargs, match", [
    ({"scale": "huge"}, "scale"), ({"sigma": -0.01}, "sigma"), ({"sigma": 1.0}, "sigma"),
    ({"controller": "measured"}, "controller"), ({"limits": 600.0}, "limits"), ({"reference": "paper"}, "reference"),
    ({"workers": 0}, "workers")])
def test_bad_arguments_are_refused_before_any_walk(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        verify_gains(SurfaceGains.paper(), **kwargs)
    with pytest.raises(ParameterError, match="gains"):
        verify_gains({"lam0": 1})


def test_a_reference_verification_must_match(v):
    with pytest.raises(ParameterError, match="reference"):
        verify_gains(SurfaceGains.paper(), scale="full", reference=v)
    with pytest.raises(ParameterError, match="reference"):
        verify_gains(SurfaceGains.paper(), scale="quick", reference=v, sigma=0.005)
