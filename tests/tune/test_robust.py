"""The robust tuner: its scenarios' exact sensitivities against finite differences, the fixed point's implicit
derivative, its options' checks, and a small tune end to end whose claim an independent walk confirms."""

from dataclasses import replace

import numpy as np
import pytest

from workbench.core import layout as L
from workbench.core.errors import ParameterError
from workbench.model.control import SurfaceGains
from workbench.tune import robust as R
from workbench.walk.limits import Limits
from workbench.walk.options import PushParams


@pytest.fixture(scope="module")
def tight(walker):
    """A problem walked at rtol = atol = 1e-12, so a central difference resolves 1e-6 of a gradient."""
    o = R.RobustOptions(onsets=(0.1,), signs=(-1,), steps_after=1, plants=1, plant_spread=0.05, plant_steps=2,
                        ground_rises=(0.005,), ground_steps=2, start_steps=2, rtol=1e-12,
                        base=replace(SurfaceGains.paper(), F0=50.0))
    return R._Problem(walker, o)


def _scaled(problem, dc):
    out = dc.copy()
    out[:, :R._NG] *= problem.scale
    out[:, R._NG] *= R.P_UNIT
    return out


@pytest.mark.parametrize("kind", ["start", "push", "plant", "ground"])
def test_scenario_gradients_match_central_differences(tight, kind):
    """Each kind of scenario from a fixed start (the reference): the smoothed worst value of every limit, whose
    gradient chains the variational driver's Phi across touchdowns, the push's own column (d/dP) and the plant's
    run-time parameters, agrees with a central difference along a random direction to 1e-6 of its size."""
    sc = next(s for s in tight.scenarios if s.kind == kind)
    w = np.r_[np.ones(R._NG), 0.3]
    x0, s0 = tight.map.fast.x_reference.copy(), np.zeros((L.STATE.size, R._NW))

    def value(v, der=False):
        return tight._scenario(sc, tight.gains(v), float(v[R._NG]) * R.P_UNIT, x0, s0, der)

    c, dc, err = value(w, True)
    assert err is None and np.all(np.isfinite(c))
    d = np.random.default_rng(3).normal(size=R._NW)
    d /= np.linalg.norm(d)
    h = 1e-5
    fd = (value(w + h * d)[0] - value(w - h * d)[0]) / (2 * h)
    exact = _scaled(tight, dc) @ d
    assert np.max(np.abs(fd - exact)) <= 1e-6 * np.max(np.abs(exact)), (fd, exact)
    if kind == "push":  # P moves the pushed walk: its column is not zero
        assert np.max(np.abs(dc[:, R._NG])) > 0


def test_fixed_point_derivative_matches_newton(tight):
    """dx*/dg from implicit differentiation equals the difference of two Newton solves (to their tolerance)."""
    w = np.r_[np.ones(R._NG), 0.3]
    g = tight.gains(w)
    orbit = tight.map.linearise(g)
    j = L.GAINS["lam0"].start + 1
    h = 1e-5 * tight.scale[j]
    xs = []
    for sgn in (1, -1):
        v = g.as_vector()
        v[j] += sgn * h
        xs.append(tight.map.linearise(SurfaceGains.from_vector(v, check_sign=False), x0=orbit.fixed_point)
                  .fixed_point)
    fd = (xs[0] - xs[1]) / (2 * h)
    exact = orbit.fixed_point_gains[:, j]
    assert np.max(np.abs(fd - exact)) <= 1e-5 * np.max(np.abs(exact))


def test_smoothed_limit_is_a_lower_bound_of_the_worst_sample(tight):
    """The Kreisselmeier-Steinhauser value never exceeds the worst sample, and is within log(n)/rho of it."""
    sc = next(s for s in tight.scenarios if s.kind == "start")
    g = tight.gains(np.r_[np.ones(R._NG), 0.3])
    walk = tight.map.walk(g, sc.steps, mesh=True)
    m = walk.mesh
    rows = np.concatenate([np.flatnonzero(m["step"] == k)[:-1] for k in range(1, sc.steps + 1)])
    r = np.array(tight.ref(m["t_step"][rows][None, :]))
    worst = np.array(tight.path(m["x"][rows].T, r, g.as_vector(), np.zeros((1, rows.size)),
                                tight.theta0, np.zeros((2, rows.size)))).min(axis=1)
    ks, _, _ = tight._scenario(sc, g, 30.0, None, None, False)
    assert np.all(ks[:-1] <= worst + 1e-12)
    assert np.all(worst - ks[:-1] <= np.log(rows.size) / tight.o.smoothing + 1e-12)
    # the last limit: the touchdown impulses' margin, below the smallest vertical impulse of the walk's touchdowns
    _, impulse = tight.map.fast.functions["impact"](walk.x_minus.T, tight.theta0)
    smallest = float(np.array(impulse)[1].min()) - tight.o.impulse_min
    assert ks[-1] <= smallest + 1e-12 and smallest - ks[-1] <= np.log(sc.steps) / tight.o.smoothing + 1e-12


def test_landing_margin_is_height_less_descent(tight):
    """The landing limit at a sample is the swing foot's height above its foothold less landing_time times its
    vertical velocity, less the margin (the plant's own kinematics), once the foot is ahead; and it reads the
    foothold's level, not the passing one."""
    from workbench.model.biped import Biped

    g = tight.gains(np.r_[np.ones(R._NG), 0.3])
    m = tight.map.walk(g, 1, mesh=True).mesh
    rows = np.flatnonzero(m["step"] == 1)[:-1]
    x = m["x"][rows].T
    r = np.array(tight.ref(m["t_step"][rows][None, :]))
    p, v = (np.array(a) for a in Biped().swing_foot(x[:5], x[5:]))
    o, k = tight.o, R.CONSTRAINTS.index("landing")
    ahead = p[0] > 0.05  # where the smooth step is 1 to 1e-4
    assert ahead.sum() > 10
    for foothold in (0.0, 0.004):
        levels = np.vstack([np.full(rows.size, 0.02), np.full(rows.size, foothold)])
        c = np.array(tight.path(x, r, g.as_vector(), np.zeros((1, rows.size)), tight.theta0, levels))[k]
        want = p[1] - foothold - o.landing_time * v[1] - o.landing
        np.testing.assert_allclose(c[ahead] * R._SCALE[k], want[ahead], atol=1e-4 * 0.05)
        if foothold == 0.0:  # the walk from the reference lands on flat ground with room
            assert c[ahead].min() > 0


def test_push_end_is_seen_from_both_sides(tight):
    """The couple jumps at the push's ends and the state does not, so the ground force jumps there: the sample at
    each end is read on both sides, and the two readings are the one-sided limits of a walk sampled every 0.1 ms
    (within what 0.1 ms moves them). Read on one side only, the right limit at the end was never seen."""
    sc = next(s for s in tight.scenarios if s.kind == "push")
    w = np.r_[np.ones(R._NG), 0.5]
    g, P = tight.gains(w), float(w[R._NG]) * R.P_UNIT
    walk = tight.map.walk(g, 1, mesh=True, disturbance=np.array([[sc.sign * P, sc.onset, tight.o.push_duration, 0.0]]),
                          window=(sc.onset, tight.o.push_duration), state_only=True)
    m = walk.mesh
    rows = np.flatnonzero(m["step"] == 1)[:-1]
    on, ends = R._push_points(m["t_step"][rows], sc.onset, tight.o.push_duration)
    end = sc.onset + tight.o.push_duration
    assert np.allclose(m["t_step"][rows][ends], [sc.onset, end], atol=1e-9)
    assert on[ends].tolist() == [True, False]  # the right limits; the duplicates read the left ones
    x = m["x"][rows][ends[1]][:, None]
    r = np.array(tight.ref(np.array([[end]])))
    read = [float(np.array(tight.path(x, r, g.as_vector(), np.array([[cpl]]), tight.theta0, np.zeros((2, 1))))[1, 0])
            for cpl in (sc.sign * P, 0.0)]  # friction margin: left limit, right limit
    from workbench.walk.walker import Walker

    fine = Walker(options=replace(Walker().options, samples_per_chunk=500)).walk(
        1, g, push=PushParams(torque=sc.sign * P, duration=tight.o.push_duration, step=1, start=sc.onset))
    margin = (tight.o.mu * fine.grf[:, 1] - np.abs(fine.grf[:, 0])) / R._SCALE[1]
    t = fine.t_step
    before, after = margin[(t < end) & (t > end - 1.5e-4)][-1], margin[(t > end) & (t < end + 1.5e-4)][0]
    slope = np.max(np.abs(np.diff(margin[(t > end) & (t < end + 1e-3)])))  # per 0.1 ms, just after the end
    assert abs(after - before) > 10 * slope  # a jump, not a slope
    # the readings are at the end, the fine walk's samples up to 0.1 ms from it
    assert abs(read[0] - before) <= 1.5 * slope and abs(read[1] - after) <= 1.5 * slope


def test_identical_scenarios_are_walked_once(tight, monkeypatch):
    """At spread 0 a plant is the model, walked from the reference like the start scenario: one walk gives both
    (the same values), and every other scenario is walked once."""
    calls = []
    real = tight._scenario
    monkeypatch.setattr(tight, "_scenario", lambda sc, *a: calls.append(sc.name) or real(sc, *a))
    w = np.r_[np.ones(R._NG), 0.3]
    try:
        tight.set_spread(0.0)
        out = tight.evaluate(w, False)
    finally:
        tight.set_spread(tight.o.plant_spread)
    names = [sc.name for sc in tight.scenarios]
    assert len(calls) == len(names) - 1 and ("plant 0" in calls) != ("start" in calls)
    np.testing.assert_array_equal(out["values"]["plant 0"], out["values"]["start"])
    tight.evaluate(w, False)  # at the spread of the fixture, the plant is its own walk
    assert len(calls) == 2 * len(names) - 1


def test_pushes_off_the_sample_grid_are_refused(walker):
    """A push whose end falls between samples would hide the limits' jump there: refused, named, before any walk."""
    with pytest.raises(ParameterError, match=r"`onsets` \[0\.1013\].*off the sample grid of 5 ms"):
        R.tune_robust(R.RobustOptions(onsets=(0.1013,)), walker)


def test_scenarios_and_options():
    o = R.RobustOptions(plants=3, plant_spread=0.2)
    sc = R.scenarios(o)
    kinds = [s.kind for s in sc]
    assert kinds.count("push") == len(o.onsets) * len(o.signs) and kinds.count("plant") == 3
    assert kinds.count("ground") == len(o.ground_rises) and kinds[:2] == ["cycle", "start"]
    # the same plants at a smaller spread move towards the model
    far = np.array([s.plant for s in sc if s.kind == "plant"])
    near = np.array([s.plant for s in R.scenarios(o, spread=0.1) if s.kind == "plant"])
    model = R.scenarios(o, spread=0.0)[-len(o.ground_rises) - 1].plant
    assert np.all(np.abs(near - model) <= np.abs(far - model) + 1e-12)
    for bad, name in ((dict(signs=(2,)), "signs"), (dict(plant_spread=0.7), "plant_spread"),
                      (dict(phi_bounds=(0.0, 1.0)), "phi_bounds"), (dict(torque_max=-1), "torque_max"),
                      (dict(onsets=()), "`onsets` is empty"), (dict(onsets=(0.1, 0.1)), "repeat"),
                      (dict(signs=3), "sequences")):
        with pytest.raises(ParameterError, match=name):
            R.RobustOptions(**bad)
    lo, hi = R.RobustOptions(variables="surface").box()
    assert np.all(lo[L.SURFACE.size:] == hi[L.SURFACE.size:])


def test_small_tune_end_to_end(walker):
    """One start, one push scenario, one plant, P bounded at 60 N m: the search converges (a solve that ends inside
    its box) at a feasible point whose claimed push an independent walk (Walker.walk from the cycle, the same push,
    sampled every 1 ms) completes within the limits."""
    o = R.RobustOptions(onsets=(0.1,), signs=(1,), steps_after=1, plants=1, plant_spread=0.05, plant_steps=2,
                        stages=1, ground_rises=(), start_steps=0, starts=1, max_iter=15, rounds=4, max_radius=0.9,
                        push_max=60.0)
    res = R.tune_robust(o, walker, workers=1)
    assert len(res.starts) == 1
    st = res.starts[0]
    assert st.stages and st.iterations > 0
    assert "robust tune" in res.report() and res.summary()["starts"][0]["stages"]
    if not res.success:
        pytest.fail(res.message)
    assert res.push_Nm == pytest.approx(60.0, rel=1e-3) and res.gains is not None and "bound P" in res.active
    assert st.converged, st.message
    # the independent check: the compiled walk of the claimed push from the cycle, sampled every 1 ms
    orbit = R.StepMap(walker).linearise(res.gains)
    push = PushParams(torque=res.push_Nm, duration=o.push_duration, step=1, start=0.1)
    w = walker.walk(1 + o.steps_after, res.gains, push, x0=orbit.fixed_point)
    assert w.success, w.message
    m = Limits(grf_min=o.grf_min, mu=o.mu, torque_max=o.torque_max).walk_margins(w)
    # the tuner held its limits on a 5 ms / 0.5 ms grid through a smooth lower bound; allow the finer grid 2 %
    assert m["torque"] >= -0.02 * o.torque_max and m["grf_min"] >= -0.02 * 500, m
