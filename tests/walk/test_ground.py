"""Per-step disturbances on the CVODES engine: torso couples in any steps, and rough ground (docs/verdicts.md,
"Rough ground"). Physics, not snapshots: a single push walks exactly as before, each couple acts in its own step."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.model.control import SurfaceGains
from workbench.walk.cvodes import CvodesWalk
from workbench.walk.options import Disturbance, PushParams

#: the arrays a walk is compared on, bit for bit
ARRAYS = ("t", "t_step", "step", "q", "dq", "tau", "s", "grf", "couple", "stance_x")


@pytest.fixture(scope="module")
def engine(biped, controller):
    return CvodesWalk(biped, controller)


def assert_same_walk(a, b):
    for name in ARRAYS:
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    for name in ("touchdown_time", "q_minus", "dq_minus", "q_plus", "dq_plus", "impulse"):
        assert np.array_equal(getattr(a.steps, name), getattr(b.steps, name)), name
    assert (a.status, a.detail, a.message, a.scuffs) == (b.status, b.detail, b.message, b.scuffs)


def test_one_push_walks_as_the_push_alone(engine):
    push = PushParams(torque=150.0, duration=0.02, step=2, start=0.1)
    gains = SurfaceGains(F0=400.0)
    alone = engine.walk(gains, 3, push=push)
    assert alone.success and np.abs(alone.couple).max() == 150.0
    assert_same_walk(alone, engine.walk(gains, 3, disturbance=Disturbance((push,))))


def test_each_couple_acts_in_its_own_step(engine):
    pushes = (PushParams(torque=120.0, duration=0.02, step=1, start=0.15),
              PushParams(torque=-80.0, duration=0.03, step=3, start=0.05))
    r = engine.walk(SurfaceGains(F0=400.0), 3, disturbance=Disturbance(pushes))
    assert r.success
    on = np.zeros(r.t.size, bool)
    for p in pushes:
        # a chunk's samples carry the couple it was integrated with: (start, start + duration] of the push's step
        window = (r.step == p.step) & (r.t_step > p.start + 1e-12) & (r.t_step <= p.start + p.duration + 1e-12)
        assert window.sum() >= 10 and np.all(r.couple[window] == p.torque)
        on |= window
    assert np.all(r.couple[~on] == 0.0)
