"""The exact linearisation of the step-to-step map (workbench.stability.orbit) against central differences of whole
steps.

The oracle walks single steps with the compiled walk at rtol = atol = 1e-12 and differences them (relative step
1e-5: noise ~1e-7, truncation ~1e-10); the exact route runs at its default tolerance (``LINEARISE_TOL``). Agreement is
asked to 1e-6 relative (max entry error / max entry) for dP/dx, dP/dg and dP/dd on three gain sets.
"""

import numpy as np
import pytest

from workbench.core import layout as L
from workbench.model.control import SurfaceGains
from workbench.stability.orbit import OrbitError, StepMap, gait_sensitivity_norm
from workbench.walk.options import DriverOptions, PushParams, SimOptions

TIGHT = SimOptions(rtol=1e-12, atol=1e-12)
PLAIN = DriverOptions(samples=False)

GAIN_SETS = {
    "paper": SurfaceGains.paper(),
    "paper_F0_1500": SurfaceGains.paper(F0=1500.0),
    # every gain different, near the stability edge (spectral radius 0.975)
    "mixed": SurfaceGains(lam_a=(40.0, 6.0, 8.0, 7.0), lam0=(150.0, 140.0, 145.0, 135.0),
                          alpha0=(15.0, 13.0, 14.0, 14.5), eta=(45.0, 35.0, 40.0, 50.0),
                          phi=(0.012, 0.01, 0.009, 0.011)),
}


@pytest.fixture(scope="module")
def step_map(walker):
    return StepMap(walker)


@pytest.fixture(scope="module")
def orbits(step_map):
    return {name: step_map.linearise(g) for name, g in GAIN_SETS.items()}


def _post(step_map, gains, x, push=None):
    r = step_map.fast.walk(gains, 1, x0=x, push=push, options=TIGHT, driver=PLAIN)
    assert r.success, r.message
    return np.concatenate([r.steps.q_plus[-1], r.steps.dq_plus[-1]])


def _rel(a, b):
    return float(np.abs(a - b).max() / np.abs(b).max())


@pytest.mark.parametrize("name", list(GAIN_SETS))
def test_fixed_point_is_a_fixed_point(step_map, orbits, name):
    o = orbits[name]
    assert o.residual < 1e-10
    # an independent check: the tight-tolerance step from x* comes back to it
    assert np.linalg.norm(_post(step_map, GAIN_SETS[name], o.fixed_point) - o.fixed_point) < 1e-8


@pytest.mark.parametrize("name", list(GAIN_SETS))
def test_state_jacobian_against_central_differences(step_map, orbits, name):
    o, g = orbits[name], GAIN_SETS[name]
    x = o.fixed_point
    J = np.empty((10, 10))
    for i in range(10):
        h = 1e-5 * max(1.0, abs(x[i]))
        e = np.zeros(10)
        e[i] = h
        J[:, i] = (_post(step_map, g, x + e) - _post(step_map, g, x - e)) / (2 * h)
    assert _rel(o.jacobian, J) < 1e-6
    assert abs(np.abs(np.linalg.eigvals(J)).max() - o.spectral_radius) < 1e-6


@pytest.mark.parametrize("name", list(GAIN_SETS))
def test_gain_jacobian_against_central_differences(step_map, orbits, name):
    """dP/dg, compared as dP/dlog(g) (each column times its gain; F0 times 1000 N m) against the largest entry.

    Why scaled: the columns' sizes differ by 1e4 (phi's is 1e-5, the thin layer barely moves the cycle) and a
    whole step is only reproducible to ~1e-11 (its event and kink locations), so a central difference of phi's
    column is noise-bound well before 1e-6 of its own size. Per relative change of each gain, every column is
    checked to 1e-6 of the largest response. Central differences at 0.01 %: with F0 = 1500 the step's event
    structure already changes within +-0.3 % of some gains (P is piecewise smooth), so larger steps are not safe.
    """
    o, g = orbits[name], GAIN_SETS[name]
    v = g.as_vector()

    def at(j, dv):
        w = v.copy()
        w[j] += dv
        return _post(step_map, SurfaceGains.from_vector(w), o.fixed_point)

    scale = np.where(v != 0, np.abs(v), 1000.0)
    D = np.empty((10, L.GAINS.size))
    for j in range(L.GAINS.size):
        if v[j] != 0:
            h = 1e-4 * scale[j]
            D[:, j] = (at(j, h) - at(j, -h)) / (2 * h)
        else:  # F0 = 0 is its lower bound: a third-order one-sided difference, in steps of 0.3 N m (at 1 N m its
            # truncation error is 1e-6 of the largest response, the limit itself; at 0.3 N m, 2e-8)
            h = 0.3
            D[:, j] = (-11 * at(j, 0.0) + 18 * at(j, h) - 9 * at(j, 2 * h) + 2 * at(j, 3 * h)) / (6 * h)
    assert _rel(o.d_gains * scale, D * scale) < 1e-6


@pytest.mark.parametrize("name", list(GAIN_SETS))
def test_disturbance_jacobian_against_central_differences(step_map, orbits, name):
    o, g = orbits[name], GAIN_SETS[name]
    onset, duration = o.disturbance
    h = 1e-2  # N m
    up = _post(step_map, g, o.fixed_point, PushParams(torque=h, duration=duration, step=1, start=onset))
    dn = _post(step_map, g, o.fixed_point, PushParams(torque=-h, duration=duration, step=1, start=onset))
    assert _rel(o.d_couple, (up - dn) / (2 * h)) < 1e-6


def test_paper_multipliers(orbits):
    # the paper's gains walk a stable cycle: the largest multiplier found by the finite-difference route, 0.7285
    o = orbits["paper"]
    assert o.spectral_radius == pytest.approx(0.7285, abs=5e-5)
    assert o.stable
    # post-impact states lie on the touchdown surface: one multiplier is (numerically) zero
    assert np.abs(o.multipliers).min() < 1e-8


def test_both_routes_return_one_floquet_result(step_map, orbits):
    """``linearise`` (every column), ``multipliers`` (the state's only) and ``poincare.floquet`` (differences of
    whole steps) return the same class; what a route does not compute is None, and the multipliers agree."""
    from workbench.stability.cycle import FloquetResult
    from workbench.stability.poincare import floquet

    full = orbits["paper"]
    fast = step_map.multipliers(SurfaceGains.paper(), x0=full.fixed_point)
    fd = floquet(SurfaceGains.paper(), step_map.walker, settle_steps=40)
    assert type(full) is type(fast) is type(fd) is FloquetResult
    assert full.method == fast.method == "variational" and fd.method == "finite_differences"
    assert full.gsn is not None and full.d_gains is not None and full.residual is not None
    assert fast.residual is None and fast.gsn is None and fast.d_gains is None and fast.fixed_point_gains is None
    assert fast.indicators_x is not None and fast.settle_steps is None and full.settle_steps == 30
    assert fd.d_gains is None and fd.gsn is None and fd.newton_iterations is None
    np.testing.assert_allclose(np.abs(fast.multipliers), np.abs(full.multipliers), atol=1e-7)
    assert fd.spectral_radius == pytest.approx(full.spectral_radius, abs=1e-5)
    assert fd.step_time == pytest.approx(full.step_time, abs=1e-6)
    for r in (full, fast, fd):
        assert r.status == "stable" and r.success and r.wall_time_s > 0 and "\n" not in r.message


def test_kinks_are_crossed_and_need_no_correction(step_map, orbits):
    """Every step of the cycle enters the boundary layers (|s_i| crosses phi_i) after the impact, where the field is
    only C0; the Jacobians above agree with differences of whole steps, so the flow is C1 there (no jump term)."""
    g = GAIN_SETS["paper"]
    r = step_map.fast.walk(g, 1, x0=orbits["paper"].fixed_point, options=TIGHT)
    s = np.abs(r.s) / np.asarray(g.phi)
    assert (s[0] > 1).any() and (s[-1] < 1).all()


def test_indicators_predict_a_small_push(step_map, orbits):
    """The linearised step-time response (the GSN's first indicator) matches walks with small pushes, step by step,
    and its error shrinks like d^2 (so it is the derivative, not an approximation of it)."""
    o, g = orbits["paper"], GAIN_SETS["paper"]
    onset, duration = o.disturbance
    base = step_map.fast.walk(g, 6, x0=o.fixed_point, options=TIGHT, driver=PLAIN)
    errors = []
    for d in (0.5, 0.05):  # N m over the window
        push = PushParams(torque=d, duration=duration, step=1, start=onset)
        pushed = step_map.fast.walk(g, 6, x0=o.fixed_point, push=push, options=TIGHT, driver=PLAIN)
        dT = pushed.steps.step_time - base.steps.step_time
        e = o.d_couple * d
        predicted = [o.indicators_d[0] * d]
        for _ in range(5):
            predicted.append(o.indicators_x[0] @ e)
            e = o.jacobian @ e
        errors.append(np.abs(dT - predicted).max() / np.abs(predicted).max())
    assert errors[1] < 2e-3
    assert errors[1] < errors[0] / 5  # relative error ~ d: a remainder of order d^2


def test_gsn_is_the_norm_of_the_response():
    J = np.diag([0.5, 0.0])
    e = np.array([1.0, 0.0])
    Y = np.array([[1.0, 0.0]])
    # y_0 = 2, y_k = 0.5^(k-1) for k >= 1: sum = 4 + 1 / (1 - 0.25)
    assert gait_sensitivity_norm(J, e, Y, [2.0]) == pytest.approx(np.sqrt(4 + 4 / 3), rel=1e-12)
    assert gait_sensitivity_norm(np.diag([1.01, 0.0]), e, Y, [2.0]) == np.inf


def test_a_failing_step_is_an_error(step_map):
    x = step_map.fast.x_reference.copy()
    x[L.STATE["dq"]] += 50.0  # far off the gait: the step falls or lifts off
    with pytest.raises(OrbitError, match="ended with"):
        step_map.step(SurfaceGains.paper(), x)


def test_bad_disturbance_is_refused():
    from workbench.core.errors import ParameterError
    with pytest.raises(ParameterError, match="disturbance duration"):
        StepMap(disturbance=(0.1, -1.0))


def test_gsn_is_exact_near_the_unit_circle():
    """The sum over steps is the Stein equation's exact value, however slowly the response decays."""
    for rho in (0.5, 0.9999, 0.99999):
        J = np.diag([rho, 0.1, 0.0])
        e = np.ones(3)
        Y = np.eye(3)
        exact = np.sqrt(1 / (1 - rho**2) + 1 / (1 - 0.01) + 1.0)  # y_0 = 0, then sum_k rho^2k + 0.1^2k + (k = 0)
        assert gait_sensitivity_norm(J, e, Y, [0.0, 0.0, 0.0]) == pytest.approx(exact, rel=1e-9)


def test_a_disturbance_after_touchdown_is_refused(step_map):
    late = StepMap(step_map.walker, disturbance=(5.0, 0.02))
    with pytest.raises(OrbitError, match="after the step's touchdown"):
        late.linearise(SurfaceGains.paper())


def test_the_walkers_options_are_kept():
    from workbench.walk.walker import Walker

    m = StepMap(Walker(options=SimOptions(pinned=True)))
    assert m.options.pinned and m.options.rtol == pytest.approx(1e-9)


def test_smoothed_radius_of_a_defective_or_nilpotent_matrix():
    from workbench.stability.orbit import smoothed_spectral_radius

    assert smoothed_spectral_radius(np.zeros((3, 3)), 100.0) == 0.0  # trace P = n for any rho: the bound never binds
    for J in (np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.5, 1.0], [0.0, 0.5]])):
        r = smoothed_spectral_radius(J, 100.0)
        A = J / r
        n = J.shape[0]
        P = np.linalg.solve(np.eye(n * n) - np.kron(A.T, A.T), np.eye(n).ravel()).reshape(n, n)
        assert np.trace(P) == pytest.approx(100.0, rel=1e-6)


def test_no_cycle_where_M_is_singular(step_map):
    """The settling walk refuses gains whose M of eq 31 is singular along the gait: no cycle, an OrbitError."""
    ctrl = step_map.walker.controller
    q = np.array(ctrl.gait.reference(t=0.5 * ctrl.gait.step_time)["q_d"]).ravel()
    D = np.array(ctrl.model.mass_matrix(q))
    a = 1.0 / (D[:4, 4].sum() / D[4, 4])  # alpha0 = a (1, 1, 1, 1): det M = 0 mid-step
    with pytest.raises(OrbitError, match="no walking cycle to start from: M of eq 31 is singular"):
        step_map.linearise(SurfaceGains(alpha0=(a,) * 4, check_sign=False))
