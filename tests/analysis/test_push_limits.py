"""The push instruments within limits (``analysis.push_limits``): physics and logic, on small grids.

A zero push is the undisturbed cycle, recovered at every onset; the frontier is monotone in the torque limit and is
built from the walks' own verdicts; a limit below the cycle's own torque gives a frontier of 0 bound by the torque;
a walk's verdict in the batch is the verdict of the same walk walked alone (``Walker.walk``, ``Limits.walk_margins``,
``push.recovery``); a push that never acts is reported; bad input names its parameter.
"""

from __future__ import annotations

import numpy as np
import pytest

from workbench.analysis.montecarlo import cycle_state
from workbench.analysis.push import per_step_torso_mean, push_applied, recovery
from workbench.analysis.push_limits import GRID_END, NEVER_ACTED, PUSH_STEP, push_check, push_frontier
from workbench.core.errors import ParameterError
from workbench.walk.limits import Limits
from workbench.walk.options import PushParams

SETTLE = 4


@pytest.fixture(scope="module")
def frontier(walker):
    """Two onsets, both signs, five magnitudes and four limits: 1 N m (below the cycle's own ~447 N m), 450, 600,
    2000."""
    return push_frontier(walker, None, onsets=[0.0, 0.3], magnitudes=[0, 25, 50, 100, 200],
                         torque_limits=[2000, 1, 600, 450], settle_steps=SETTLE)


def test_a_zero_push_is_the_cycle_recovered_at_every_onset(walker):
    c = push_check(walker, None, onsets=[0.0, 0.2, 0.425], torque=0.0, settle_steps=SETTLE)
    assert c.all_recovered and c.success and c.status == "recovered"
    assert c.recovered.shape == (3, 2) and c.acted.all() and set(c.binding.ravel()) == {""}
    assert np.all(c.peak_tau < Limits().torque_max) and np.all(c.min_grf_y > 0)
    assert c.weakest["margin"] is not None and c.weakest["margin"] > 0
    assert not c.pinned and 0.4 < c.step_time_s < 0.5


def test_the_frontier_is_monotone_in_the_torque_limit(frontier):
    f = frontier
    assert f.torque_limits.tolist() == [1.0, 450.0, 600.0, 2000.0]  # sorted
    assert f.frontier.shape == f.binding.shape == (4, 2, 2)
    assert np.all(np.diff(f.frontier, axis=0) >= 0) and np.all(np.diff(f.weakest_by_limit) >= 0)
    # built from the walks' verdicts: every magnitude up to the frontier within L, the next one not
    for k, lim in enumerate(f.torque_limits):
        ok = f.ground_ok & (f.peak_tau <= lim)
        for i in range(2):
            for j in range(2):
                c = f.count[k, i, j]
                assert ok[i, j, :c].all() and (c == f.magnitudes.size or not ok[i, j, c])
                assert f.frontier[k, i, j] == (f.magnitudes[c - 1] if c else 0.0)
                assert (f.binding[k, i, j] == GRID_END) == (c == f.magnitudes.size)
    # the zero push is recovered wherever the limit exceeds the cycle's torque
    assert np.all(f.count[2:] >= 1)


def test_a_tiny_torque_limit_gives_frontier_zero_bound_by_torque(frontier):
    assert np.all(frontier.at(1.0) == 0) and np.all(frontier.count[0] == 0)
    assert set(frontier.binding[0].ravel()) == {"torque"}
    assert frontier.weakest_onsets()[0]["binding"] == "torque"


def test_torque_needed(frontier):
    f = frontier
    for push in (0.0, 25.0, 60.0):
        need = f.torque_needed_by_onset(push)
        got = f.torque_needed(push)
        if np.isnan(need).any() or need.max() > f.torque_limits[-1]:
            assert got is None
        else:
            assert got == f.torque_limits[np.searchsorted(f.torque_limits, need.max())]
    with pytest.raises(ParameterError, match="push"):
        f.torque_needed(5000.0)
    with pytest.raises(ParameterError, match="torque_limit"):
        f.at(123.0)


def test_a_walk_of_the_check_is_the_same_walk_walked_alone(walker):
    """The batch's verdict of each walk against Walker.walk of the same walk, judged by Limits.walk_margins and
    push.recovery."""
    limits = Limits()
    c = push_check(walker, None, onsets=[0.05, 0.3], torque=60.0, settle_steps=SETTLE, limits=limits)
    x0 = cycle_state(walker._fast_walk(), c.gains, walker.options)
    steps = PUSH_STEP + SETTLE
    cycle = per_step_torso_mean(walker.walk(steps, None, x0=x0))[-1]
    assert cycle == pytest.approx(c.limit_deg, abs=1e-12)
    for i, onset in enumerate(c.onsets):
        for j, sign in enumerate(c.signs):
            push = PushParams(torque=sign * 60.0, duration=0.02, step=PUSH_STEP, start=float(onset))
            r = walker.walk(steps, None, push, x0=x0)
            m = limits.walk_margins(r)
            within = r.success and all(v >= 0 for v in m.values())
            ok = within and push_applied(r, push) and recovery(r, push, cycle)[0]
            assert c.recovered[i, j] == ok, (onset, sign, r.status, m)
            assert c.walk_status[i, j] == r.status
            assert c.peak_tau[i, j] == pytest.approx(np.abs(r.tau).max(), rel=1e-12)
            assert c.min_grf_y[i, j] == pytest.approx(r.grf[:, 1].min(), rel=1e-12)


def test_a_push_that_never_acts_is_reported(walker):
    c = push_check(walker, None, onsets=[0.1, 0.6], signs=(1,), torque=25.0, settle_steps=SETTLE)
    assert c.acted[0, 0] and not c.acted[1, 0]
    assert not c.recovered[1, 0] and c.binding[1, 0] == NEVER_ACTED and not c.all_recovered
    assert "never acted" in c.message and c.weakest["onset_s"] in (0.1, 0.6)


def test_pinned_is_reported(pinned_walker):
    c = push_check(pinned_walker, None, onsets=[0.1], signs=(-1,), torque=0.0, settle_steps=2)
    assert c.pinned and c.summary()["pinned"] is True


@pytest.mark.parametrize("kwargs, name", [
    ({"onsets": [0.1, -0.05]}, "onsets"),
    ({"onsets": []}, "onsets"),
    ({"signs": ()}, "signs"),
    ({"signs": (1, 2)}, "signs"),
    ({"torque": -5.0}, "torque"),
    ({"settle_steps": 0}, "settle_steps"),
    ({"limits": 600.0}, "limits"),
])
def test_bad_input_of_the_check(walker, kwargs, name):
    with pytest.raises(ParameterError, match=rf"`{name}"):
        push_check(walker, None, **kwargs)


@pytest.mark.parametrize("kwargs, name", [
    ({"torque_limits": []}, "torque_limits"),
    ({"torque_limits": [600, -1]}, "torque_limits"),
    ({"torque_limits": [float("nan")]}, "torque_limits"),
    ({"torque_limits": "600"}, "torque_limits"),
    ({"magnitudes": [0, -25]}, "magnitudes"),
    ({"onsets": [-0.1]}, "onsets"),
    ({"signs": []}, "signs"),
])
def test_bad_input_of_the_frontier(walker, kwargs, name):
    with pytest.raises(ParameterError, match=rf"`{name}"):
        push_frontier(walker, None, **kwargs)


def test_summaries_are_strict_json(frontier):
    import json

    s = frontier.summary()
    assert json.loads(json.dumps(s, allow_nan=False)) == s
    assert s["weakest_by_limit_Nm"] == frontier.weakest_by_limit.tolist()
