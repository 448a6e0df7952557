"""Per-step disturbances on both engines: torso couples in any steps, and rough ground (docs/verdicts.md,
"Rough ground"). Physics, not snapshots: flat ground and a single push walk bit for bit as before; a step down lands
later on the lower foothold, a step up too high trips on its riser where the foot passes the stance foot, the impact
is the flat one, and each couple acts in its own step."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.core.errors import ParameterError
from workbench.core.layout import FLOATING
from workbench.model.control import SurfaceGains
from workbench.walk.cvodes import CvodesWalk
from workbench.walk.options import RISE_MAX, Disturbance, Ground, PushParams, SimOptions

#: the arrays a walk is compared on, bit for bit
ARRAYS = ("t", "t_step", "step", "q", "dq", "tau", "s", "grf", "couple", "stance_x")


@pytest.fixture(scope="module", params=["cvodes", "compiled"])
def engine(request, biped, controller):
    if request.param == "cvodes":
        return CvodesWalk(biped, controller)
    from workbench.walk.compiled.fastwalk import FastWalk

    return FastWalk(biped, controller)


def on_ground(engine, steps, ground):
    return engine.walk(steps=steps, disturbance=Disturbance(ground=ground))


@pytest.fixture(scope="module")
def flat(engine):
    return engine.walk(steps=3)


#: the step down of (b) and (c): 1 cm, landed on by step 2
DOWN = 0.01


@pytest.fixture(scope="module")
def step_down(engine):
    return on_ground(engine, 3, Ground.step(at=2, rise=-DOWN))


def foot(biped, q, dq):
    """The swing foot's (ahead, height) relative to the stance foot, and its vertical velocity."""
    p, v = biped.swing_foot(q, dq)
    return float(p[0]), float(p[1]), float(v[1])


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
    near = np.zeros(r.t.size, bool)
    for p in pushes:
        # strictly inside the window every sample has the couple; at its two ends the engines' samples differ (a
        # CVODES chunk's end sample carries the couple it was integrated with, the compiled samples the couple at
        # their own time), so the ends are left out of both checks
        inside = (r.step == p.step) & (r.t_step > p.start + 1e-9) & (r.t_step < p.start + p.duration - 1e-9)
        assert inside.sum() >= 10 and np.all(r.couple[inside] == p.torque)
        near |= (r.step == p.step) & (r.t_step >= p.start - 1e-9) & (r.t_step <= p.start + p.duration + 1e-9)
    assert np.all(r.couple[~near] == 0.0)


@pytest.mark.parametrize("ground", [Ground(), Ground((0.0,) * 3), Ground.flat()], ids=["empty", "zeros", "flat"])
def test_flat_ground_is_the_walk_without_one(engine, flat, ground):
    r = on_ground(engine, 3, ground)
    assert r.success
    assert_same_walk(r, flat)
    assert "ground" not in r.meta and np.all(r.stance_y == 0.0)


def test_a_step_down_lands_later_and_lower(biped, flat, step_down):
    r = step_down
    assert r.success and r.steps_completed == 3 and r.meta["ground"] == [0.0, -DOWN]
    assert r.steps.touchdown_time[0] == flat.steps.touchdown_time[0]  # step 1 is on flat ground
    assert r.steps.step_time[1] > flat.steps.step_time[1]
    ahead, height, vy = foot(biped, r.steps.q_minus[1], r.steps.dq_minus[1])
    assert abs(height + DOWN) < 1e-9 and ahead > 0 and vy < 0
    # step 3 starts on the lower foothold: its swing foot leaves the upper one, DOWN above its stance foot
    start = r.step_slice(3).start
    assert abs(foot(biped, r.q[start], r.dq[start])[1] - DOWN) < 1e-9
    assert np.array_equal(r.stance_y, np.where(r.step == 3, -DOWN, 0.0))


def test_the_impact_on_a_step_down_is_the_flat_one(biped, step_down):
    """Eq 7 depends on q and dq only: the energy lost is what Biped.impact gives for the pre-impact state, and the
    new stance foot is at rest after it."""
    s = step_down.steps
    q, dq = s.q_minus[1], s.dq_minus[1]
    q_plus, dq_plus, impulse = (np.array(v).ravel() for v in biped.impact(q, dq))

    def kinetic(q, dq):
        return float(biped.energy(q, dq)[0])

    lost = kinetic(q, dq) - kinetic(s.q_plus[1], s.dq_plus[1])
    assert lost > 0 and lost == pytest.approx(kinetic(q, dq) - kinetic(q_plus, dq_plus), rel=1e-12, abs=1e-12)
    assert np.allclose(s.q_plus[1], q_plus, rtol=0, atol=1e-12) and np.allclose(s.impulse[1], impulse, atol=1e-9)
    dqc_plus = np.array(biped.impact_map(q=q, dq=dq)["dqc_plus"]).ravel()
    qc = np.concatenate([q, np.zeros(FLOATING.size - q.size)])  # [q, the stance foot at the origin]
    assert np.abs(np.array(biped.swing_foot_jacobian(qc)) @ dqc_plus).max() < 1e-9
    start = step_down.step_slice(3).start  # the next step starts from the post-impact state
    assert np.array_equal(step_down.dq[start], s.dq_plus[1])


#: the step up of (d): above the gait's 0.05 m step height, so the swing foot meets its riser
HIGH = 0.06


def test_a_step_up_too_high_trips_on_its_riser(biped, engine):
    r = on_ground(engine, 2, Ground.step(at=2, rise=HIGH))
    assert (r.status, r.detail, r.steps_completed) == ("tripped", "trip", 1)
    ahead, height, _ = foot(biped, r.q[-1], r.dq[-1])
    assert abs(ahead) < 1e-9 and 0 < height < HIGH  # at the passing, below the level ahead: not a touchdown
    assert f"passed the stance foot {1000 * (HIGH - height):.1f} mm below the ground" in r.message
    assert r.step[-1] == 2 and f"t_step = {r.t_step[-1]:.4f} s" in r.message


def test_a_small_step_up_is_walked(biped, engine):
    r = on_ground(engine, 3, Ground.step(at=2, rise=0.005))
    assert r.success and r.steps_completed == 3
    assert abs(foot(biped, r.steps.q_minus[1], r.steps.dq_minus[1])[1] - 0.005) < 1e-9


def test_a_foot_passing_just_above_a_step_up_lands_on_it(biped, engine):
    """The foot descending as it passes the stance foot (step 1), a hundredth of a millimetre above the level ahead:
    the height's sign change between the samples around the passing is a touchdown just ahead, not the riser."""
    trip = on_ground(engine, 1, Ground.step(at=1, rise=HIGH))
    _, passing, vy = foot(biped, trip.q[-1], trip.dq[-1])
    assert trip.status == "tripped" and vy < 0
    rise = passing - 1e-5
    r = on_ground(engine, 1, Ground.step(at=1, rise=rise))
    assert r.steps_completed == 1
    ahead, height, _ = foot(biped, r.steps.q_minus[0], r.steps.dq_minus[0])
    assert 0 < ahead < 1e-3 and abs(height - rise) < 1e-9 and r.steps.touchdown_time[0] > trip.t[-1]


@pytest.mark.parametrize("method", ["cvodes", "compiled"])
def test_stance_y_through_the_walker_is_the_cumulative_rise(method):
    from workbench.walk.walker import Walker

    rise = (0.004, -0.006, 0.003)
    r = Walker(options=SimOptions(method=method)).walk(3, disturbance=Disturbance(ground=Ground(rise)))
    assert r.success and r.meta["ground"] == list(rise) and r.meta["method"] == method
    assert np.allclose(r.stance_y, np.cumsum((0.0,) + rise)[r.step - 1], rtol=0, atol=1e-15)


@pytest.mark.parametrize("ground, steps", [(Ground.step(at=2, rise=-DOWN), 3), (Ground.step(at=2, rise=HIGH), 2),
                                           (Ground.random(sigma=0.006, steps=5, seed=3), 5)],
                         ids=["step_down", "riser", "random"])
def test_both_engines_meet_the_ground_alike(biped, controller, ground, steps):
    """The same ground, the same verdict on both engines, and touchdowns (or the trip) within their agreement."""
    from agreement import TOUCHDOWN_TOL

    from workbench.walk.compiled.fastwalk import FastWalk

    a = on_ground(FastWalk(biped, controller), steps, ground)
    b = on_ground(CvodesWalk(biped, controller), steps, ground)
    assert (a.status, a.detail, a.steps_completed) == (b.status, b.detail, b.steps_completed), (a.message,
                                                                                               b.message)
    np.testing.assert_allclose(a.steps.touchdown_time, b.steps.touchdown_time, rtol=0, atol=TOUCHDOWN_TOL)
    if not a.success:
        assert abs(a.t[-1] - b.t[-1]) < 1e-4, (a.message, b.message)


BAD = [
    (lambda: Ground((0.0, RISE_MAX + 0.01)), r"`ground.rise\[1\]`=0.26 m must be a finite number .*\(RISE_MAX\)"),
    (lambda: Ground((np.nan,)), r"`ground.rise\[0\]`=nan m"),
    (lambda: Ground(0.01), r"`ground.rise` must be a sequence of heights \(m\), got a float"),
    (lambda: Disturbance((PushParams(step=2), PushParams(torque=5.0, step=2))), "two pushes in step 2"),
    (lambda: Disturbance((700.0,)), r"`pushes\[0\]` must be a PushParams, got a float"),
    (lambda: Disturbance(ground=(0.01,)), "`ground` must be a Ground, got a tuple"),
]


@pytest.mark.parametrize("make, match", BAD, ids=["rise", "nan", "not_a_sequence", "two_pushes", "push_type",
                                                   "ground_type"])
def test_bad_disturbances_are_refused(make, match):
    with pytest.raises(ParameterError, match=match):
        make()


def test_the_engine_refuses_a_bad_disturbance(engine):
    with pytest.raises(ParameterError, match="`disturbance` must be a Disturbance or None, got a Ground"):
        engine.walk(steps=1, disturbance=Ground((0.01,)))
    with pytest.raises(ParameterError, match="two pushes in step 2"):
        engine.walk(steps=2, push=PushParams(step=2), disturbance=Disturbance((PushParams(torque=5.0, step=2),)))
