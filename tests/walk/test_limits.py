"""Limits: the slack of each limit over samples, and a sampled batch's verdict within them."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from workbench.core.errors import ParameterError
from workbench.walk.limits import LIMIT_NAMES, Limits
from workbench.walk.options import DriverOptions


@settings(max_examples=50, deadline=None)
@given(st.integers(1, 30), st.integers(0, 2**31))
def test_margins_are_the_worst_sample_of_each_limit(n, seed):
    rng = np.random.default_rng(seed)
    fy, fx, tau = rng.uniform(-50, 800, n), rng.uniform(-400, 400, n), rng.uniform(-900, 900, (n, 4))
    lim = Limits(grf_min=20.0, mu=0.5, torque_max=500.0)
    m = lim.margins(fy, fx, tau)
    assert m[0] == pytest.approx(min(fy) - 20.0)
    assert m[1] == pytest.approx(min(0.5 * a - abs(b) for a, b in zip(fy, fx)))
    assert m[2] == pytest.approx(500.0 - np.abs(tau).max())
    # each margin is >= 0 exactly when every sample is within that limit
    assert (m[0] >= 0) == bool(np.all(fy >= 20.0))
    assert (m[2] >= 0) == bool(np.all(np.abs(tau) <= 500.0))


def test_no_samples_and_bad_limits():
    assert np.all(np.isnan(Limits().margins([], [], np.zeros((0, 4)))))
    with pytest.raises(ParameterError, match="torque_max"):
        Limits(torque_max=-1)
    with pytest.raises(ParameterError, match="mu"):
        Limits(mu=0)
    with pytest.raises(ParameterError, match="grf_x"):
        Limits().margins([1.0, 2.0], [1.0], np.zeros((2, 4)))


def test_batch_verdict_agrees_with_each_walks_samples(walker):
    from workbench.model.control import SurfaceGains
    from workbench.walk.options import PushParams

    fast = walker._fast_walk()
    g = SurfaceGains.paper()
    pushes = [None, PushParams(torque=60.0, step=2, start=0.1), PushParams(torque=3000.0, step=2, start=0.1)]
    batch = fast.walk_many(g, 4, push=pushes, driver=DriverOptions(samples=True))
    lim = Limits(grf_min=50.0, mu=0.6, torque_max=450.0)
    ok, why = lim.within_batch(batch), lim.binding_batch(batch)
    for i, p in enumerate(pushes):
        r = walker.walk(4, g, p)
        m = lim.walk_margins(r)
        expect = r.success and all(m[k] >= 0 for k in LIMIT_NAMES)
        assert ok[i] == expect, (i, m, r.status)
        assert (why[i] == "") == expect
    with pytest.raises(ParameterError, match="samples"):
        lim.within_batch(fast.walk_many(g, 2))
