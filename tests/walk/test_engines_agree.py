"""The two walk engines (compiled driver, CVODES) give one verdict: the same status, detail and message for the same
walk, with touchdown times that agree to the engines' tolerances (``workbench.core.verdict`` states the rules)."""

from __future__ import annotations

import re

import numpy as np
import pytest
from agreement import assert_same_verdict, near_paper

from workbench.core.errors import ParameterError
from workbench.model.control import SurfaceGains
from workbench.walk.options import DriverOptions, PushParams, SimOptions

pytestmark = pytest.mark.codegen


#: the gain sets of the reliability issue: compiled said `completed`, CVODES `lift_off` / `tripped`
IMPULSE_CASE = SurfaceGains(lam_a=(25.39, 11.84, 7.095, 11.31), lam0=(173.4, 199.7, 81.33, 151.4),
                            alpha0=(14.15, 23.38, 11.56, 16.03), eta=(14.5, 30.88, 26.61, 17.88),
                            phi=(0.0207, 0.00758, 0.0301, 0.0123))
TRIP_CASE = SurfaceGains(lam_a=(29.63, 4.975, 6.592, 8.699), lam0=(82.41, 121.3, 86.21, 179.0),
                         alpha0=(22.10, 11.81, 11.73, 14.79), eta=(20.75, 22.36, 27.03, 36.26),
                         phi=(0.003815, 0.0179, 0.012, 0.006305))


def test_negative_touchdown_impulse_is_lift_off_on_both_engines(engines, pinned_walker):
    a, b = (w.walk(3, IMPULSE_CASE) for w in engines)
    assert_same_verdict(a, b)
    assert a.status == "lift_off" and a.detail == "impulse", a.message
    assert a.steps.impulse[-1, 1] <= 0 and np.all(a.steps.impulse[:-1, 1] > 0)
    assert "touchdown impulse" in a.message and f"{a.steps.impulse[-1, 1]:.3f} N s" in a.message
    # pinned, the stance foot is held: the same walk goes on
    pinned = pinned_walker.walk(3, IMPULSE_CASE)
    assert pinned.detail != "impulse", pinned.message


def test_trip_is_seen_by_both_engines(engines):
    a, b = (w.walk(3, TRIP_CASE) for w in engines)
    assert_same_verdict(a, b)
    assert a.status == "tripped", a.message
    # the trip is where the swing foot passes the stance foot below the ground
    x = np.concatenate([a.q[-1], a.dq[-1]])
    height, ahead, _ = (float(v) for v in engines[0].guard(x))
    assert height < 0 and abs(ahead) < 1e-9, (height, ahead)
    assert a.scuffs and a.scuffs[-1]["step"] == a.step[-1], "a trip follows a scuff in the same step"


def test_passing_above_the_ground_is_not_a_trip(engines):
    """The paper's walk scuffs right after each impact (the new swing foot dips behind the stance foot) and then
    swings through above the ground: no trip on either engine."""
    a, b = (w.walk(4) for w in engines)
    assert_same_verdict(a, b)
    assert a.status == "completed", a.message


@pytest.mark.parametrize("case", [0, *(pytest.param(c, marks=pytest.mark.slow) for c in (1, 2, 3))])
def test_two_hundred_gain_sets_one_verdict(engines, case):
    """200 seeded random gain sets around the paper's, 3 steps each (50 per case, so failures point at a seed; the
    default run walks case 0, `-m slow` the other three)."""
    rng = np.random.default_rng(1000 + case)
    statuses = {}
    worst = 0.0
    for i in range(50):
        g = near_paper(rng)
        a, b = (w.walk(3, g) for w in engines)
        try:
            worst = max(worst, assert_same_verdict(a, b))
        except AssertionError as exc:
            raise AssertionError(f"seed {1000 + case}, set {i}: {g}\n{exc}") from None
        statuses[a.status] = statuses.get(a.status, 0) + 1
    print(f"case {case}: {statuses}, worst touchdown difference {worst:.2e} s")
    assert len(statuses) >= 2, f"the sample does not exercise failures: {statuses}"


def test_push_walk_verdicts_agree(engines):
    """A push that a point foot cannot hold: lift_off located at F_y = 0 on both engines, at the same time."""
    a, b = (w.walk(6, SurfaceGains.paper(F0=1500), PushParams()) for w in engines)
    assert_same_verdict(a, b)
    assert a.status == "lift_off" and a.detail == "grf", a.message
    assert abs(a.grf[-1, 1]) < 1e-3 and abs(b.grf[-1, 1]) < 1e-3


# --------------------------------------------------------------------------- the driver's inputs


@pytest.fixture(scope="module")
def fast(engines):
    return engines[0]._fast_walk()


def test_driver_inputs_are_range_checked_in_python(fast):
    """Every input the driver turns into an integer or divides by is checked by the options objects first."""
    nan, inf = float("nan"), float("inf")
    for cls, kwargs, name in ((DriverOptions, {"velocity_tol": 0.0}, "velocity_tol"),
                              (DriverOptions, {"max_steps": 10**30}, "max_steps"),
                              (DriverOptions, {"samples": "false"}, "samples"),
                              (SimOptions, {"max_torso_angle": -1.0}, "max_torso_angle"),
                              (SimOptions, {"min_step_time": nan}, "min_step_time"),
                              (SimOptions, {"min_hip_height": inf}, "min_hip_height"),
                              (SimOptions, {"pinned": "false"}, "pinned"),
                              (PushParams, {"step": 2**31}, "push.step")):
        with pytest.raises(ParameterError, match=f"`{re.escape(name)}`"):
            cls(**kwargs)
    g = SurfaceGains.paper()
    for steps in (10**9, True, 2.0):
        with pytest.raises(ParameterError, match="`steps`"):
            fast.walk(g, steps)
    with pytest.raises(ParameterError, match="`gains`"):
        fast.walk(g.as_vector(), 2)
    with pytest.raises(ParameterError, match="`push`"):
        fast.walk(g, 2, push=700.0)


def test_driver_refuses_out_of_range_input_itself(fast):
    """The C entry point checks what it converts to integers or divides by, for any caller (no undefined
    behaviour): a bad option comes back as an error naming it, not as a walk."""
    g = SurfaceGains.paper().as_vector()
    good = fast.walk(SurfaceGains.paper(), 1).engine["options"]
    good = {k: v for k, v in good.items() if k != "push"}
    for name, value in (("velocity_tol", 0.0), ("max_steps", 1e30), ("h_min", 0.0), ("rtol", np.nan)):
        with pytest.raises(ParameterError, match=f"refused `{name}`"):
            fast._execute(fast.x_reference.copy(), g, np.zeros((1, 4)), fast.theta, dict(good, **{name: value}), 1)
    bad = np.zeros((1, 4))
    bad[0, 2] = -0.02  # a couple of negative duration
    with pytest.raises(ParameterError, match="refused `disturbance table`"):
        fast._execute(fast.x_reference.copy(), g, bad, fast.theta, good, 1)
    theta = fast.theta.copy()
    theta[3] = np.inf  # the plant's torso COM distance
    with pytest.raises(ParameterError, match="refused `theta"):
        fast._execute(fast.x_reference.copy(), g, np.zeros((1, 4)), theta, good, 1)


def test_nan_ground_force_is_divergence_not_lift_off(fast):
    """Garbage in the controller (a NaN gain reaching the driver) makes the ground force NaN at the first sample:
    that is `diverged`, never a `lift_off` verdict."""
    g = SurfaceGains.paper().as_vector()
    g[20] = np.nan
    opts = {k: v for k, v in fast.walk(SurfaceGains.paper(), 1).engine["options"].items() if k != "push"}
    r = fast._execute(fast.x_reference.copy(), g, np.zeros((2, 4)), fast.theta, opts, 2)
    assert r["status"] == "diverged" and r["detail"] == "nan", r["message"]


def test_scuff_records_have_one_shape(engines):
    """Both engines describe a scuff with the same keys (the CVODES one at its samples, the compiled one where the
    foot crosses: their times differ by less than a sample)."""
    a, b = (w.walk(2) for w in engines)
    assert a.scuffs and b.scuffs and len(a.scuffs) == len(b.scuffs)
    for sa, sb in zip(a.scuffs, b.scuffs):
        assert set(sa) == set(sb) == {"step", "t_start", "t_step", "depth"}
        assert sa["step"] == sb["step"] and abs(sa["t_start"] - sb["t_start"]) <= 1e-3 + 1e-9


def test_inconsistent_walk_options_are_refused(engines):
    nan = float("nan")
    for kwargs, match in (({"h_min": 1.0}, r"`h_min`=1.0 s must be"), ({"event_tol": 1.0}, r"`event_tol`=1.0 s"),
                          ({"h_init": 1e-20}, r"`h_init`"), ({"velocity_tol": 1e9}, r"`velocity_tol`"),
                          ({"event_tol": nan}, r"`event_tol`")):
        with pytest.raises(ParameterError, match=match):
            DriverOptions(**kwargs)
    for w in engines:
        with pytest.raises(ParameterError, match=r"`min_step_time`=1e\+300 s must be below the longest step"):
            w.walk(1, options=SimOptions(method=w.options.method, min_step_time=1e300))
        with pytest.raises(ParameterError, match=r"`gains` must be a SurfaceGains, got a dict"):
            w.walk(1, {"lam_a": 1.0})
        with pytest.raises(ParameterError, match=r"`options` must be a SimOptions"):
            w.walk(1, options={"pinned": True})


def test_cvodes_engine_checks_its_inputs(engines):
    cv = engines[1].cvodes
    x0 = engines[1].initial_state()
    with pytest.raises(ParameterError, match="`steps`=0"):
        cv.walk(SurfaceGains.paper(), 0, x0)
    with pytest.raises(ParameterError, match="`x0` must be 10 finite numbers"):
        cv.walk(SurfaceGains.paper(), 1, x0[:3])
