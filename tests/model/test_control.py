"""The sliding-mode law (eqs 27-35): surface dynamics in closed loop with an exact model, gains, refusals."""

from __future__ import annotations

import warnings

import casadi as ca
import numpy as np
import pytest
from conftest import vec
from scipy.integrate import solve_ivp

import workbench as wb
from workbench.model.control import N_GAIN_PARAMS, SurfaceGains, sliding_mode_law


@pytest.fixture(scope="module")
def closed_loop(controller):
    """(s, ds/dt, k, tau) of the closed loop, ds/dt by AD along the plant's flow (plant = controller's model)."""
    t, q, dq = ca.SX.sym("t"), ca.SX.sym("q", 5), ca.SX.sym("dq", 5)
    gains, d = ca.SX.sym("gains", N_GAIN_PARAMS), ca.SX.sym("d")
    tau, s, _, k, _ = controller.law(t, q, dq, gains)
    ddq = controller.model.forward_dynamics(q, dq, tau, d)
    sdot = ca.jacobian(s, t) + ca.jtimes(s, q, dq) + ca.jtimes(s, dq, ddq)
    return ca.Function("closed_loop", [t, q, dq, gains, d], [s, sdot, k, tau])


def _sat(x):
    return np.clip(x, -1.0, 1.0)


def _near_reference(gait, rng, s_target=None, gains=None):
    """A random time in the step and a state near the reference; with s_target, de_a is set so that s = s_target."""
    t = rng.uniform(0.01, gait.step_time - 0.01)
    q_d, dq_d, _ = (vec(v) for v in gait.reference(t))
    e, de = 0.02 * rng.standard_normal(5), 0.2 * rng.standard_normal(5)
    if s_target is not None:
        lam_a, lam0, alpha0 = (np.array(x) for x in (gains.lam_a, gains.lam0, gains.alpha0))
        de[:4] = s_target - lam_a * e[:4] - alpha0 * de[4] - lam0 * e[4]
    return t, q_d + e, dq_d + de


@pytest.mark.parametrize("F0", [0.0, 1500.0])
def test_surface_dynamics_exact_with_exact_model(closed_loop, gait, rng, F0):
    gains = SurfaceGains.paper(F0=F0)
    gv = gains.as_vector()
    phi, eta = np.array(gains.phi), np.array(gains.eta)
    worst = 0.0
    for k in range(150):
        # saturated states (|s| >> phi) and states inside the boundary layer
        s_target = None if k % 2 else rng.uniform(-2, 2, 4) * phi
        t, q, dq = _near_reference(gait, rng, s_target, gains)
        s, sdot, kk, _ = (vec(v) for v in closed_loop(t, q, dq, gv, 0.0))
        if s_target is not None:
            assert np.allclose(s, s_target, atol=1e-10), "test construction: s != s_target"
        expected = -kk * _sat(s / phi)
        err = np.max(np.abs(sdot - expected))
        worst = max(worst, err / (1 + np.max(np.abs(expected))))
        assert err <= 1e-8 * (1 + np.max(np.abs(expected))), (
            f"sample {k} (t={t:.4f} s, F0={F0}): ds/dt={sdot} but -k sat(s/phi)={expected}")
        if F0 == 0.0:
            assert np.allclose(kk, eta), f"sample {k}: k={kk} != eta with F0 = 0"
        else:
            assert np.all(kk > eta), f"sample {k}: k={kk} must exceed eta with F0 > 0"
    print(f"\nclosed loop (F0={F0}): max rel |ds/dt + k sat(s/phi)| = {worst:.2e}")


def test_gain_k_formula(controller, biped, gait, rng):
    gains = SurfaceGains.paper(F0=1500.0)
    t, q, dq = _near_reference(gait, rng)
    k = vec(controller.law(t=t, q=q, dq=dq, gains=gains.as_vector())["k"])
    D00 = np.array(biped.mass_matrix(q))[4, 4]
    assert np.allclose(k, np.array(gains.eta) + np.abs(gains.alpha0) * 1500.0 / D00), f"k={k} != eta + |a0| F0/D00"


def test_surface_dynamics_finite_difference(controller, gait, rng):
    """The same, with ds/dt from finite differences of s along an integrated closed-loop trajectory."""
    gains = SurfaceGains.paper()
    gv = gains.as_vector()
    x, tt = ca.SX.sym("x", 10), ca.SX.sym("t")
    tau, s, *_ = controller.law(tt, x[:5], x[5:], gv)
    rhs = ca.Function("rhs", [tt, x], [ca.vertcat(x[5:], controller.model.forward_dynamics(x[:5], x[5:], tau, 0))])
    s_fun = ca.Function("s", [tt, x], [s])
    h = 1e-6  # s decays at eta/phi = 4000 1/s inside the layer: central FD error ~ (4000 h)^2 / 6
    for k in range(4):
        # inside the boundary layer, where ds/dt = -k s / phi is smooth
        t0, q, dq = _near_reference(gait, rng, rng.uniform(-0.5, 0.5, 4) * np.array(gains.phi), gains)
        sol = solve_ivp(lambda t, y: vec(rhs(t, y)), (t0, t0 + 2 * h), np.r_[q, dq], method="DOP853",
                        rtol=1e-13, atol=1e-13, t_eval=[t0, t0 + h, t0 + 2 * h])
        s0, s1, s2 = (vec(s_fun(tk, y)) for tk, y in zip(sol.t, sol.y.T))
        fd = (s2 - s0) / (2 * h)
        expected = -np.array(gains.eta) * s1 / np.array(gains.phi)
        assert np.allclose(fd, expected, rtol=1e-4, atol=1e-3), f"sample {k}: FD ds/dt={fd} vs {expected}"


def test_on_the_surface_the_robust_term_vanishes(controller, biped, gait, rng):
    gains = SurfaceGains.paper(F0=1500.0)
    gv = gains.as_vector()
    q_s, dq_s, t_s = ca.SX.sym("q", 5), ca.SX.sym("dq", 5), ca.SX.sym("t")
    q_d, dq_d, ddq_d = gait.reference(t_s)
    D = biped.mass_matrix(q_s)
    f = biped.coriolis(q_s, dq_s) + biped.gravity(q_s)
    law0 = sliding_mode_law(D, f, q_s - q_d, dq_s - dq_d, ddq_d, ca.DM(gv), robust=False)
    tau0 = ca.Function("tau0", [t_s, q_s, dq_s], [law0["tau"]])
    for k in range(20):
        t, q, dq = _near_reference(gait, rng, np.zeros(4), gains)
        tau, s, *_ = (vec(v) for v in controller.law(t, q, dq, gv))
        assert np.max(np.abs(s)) < 1e-12, f"sample {k}: state not on the surface, s={s}"
        assert np.allclose(tau, vec(tau0(t, q, dq)), rtol=1e-10, atol=1e-8), f"sample {k}: sat term did not vanish"


def test_torso_disturbance_enters_the_surfaces_through_the_plant(closed_loop, biped, gait, rng):
    """With a torso couple d the law (eq 26 uses the model's ddq0 of eq 25) lets d reach ds/dt as
    (alpha0 - Daa^-1 Da0) d / (D00 - Da0^T Daa^-1 Da0), not as alpha0 d / D00 (the paper's eq 34 assumption)."""
    gains = SurfaceGains.paper(F0=1500.0)
    gv = gains.as_vector()
    ratios = []
    for k in range(20):
        t, q, dq = _near_reference(gait, rng)
        d = 1400.0 * rng.choice([-1.0, 1.0])
        s0, sdot0, *_ = (vec(v) for v in closed_loop(t, q, dq, gv, 0.0))
        _, sdot_d, *_ = (vec(v) for v in closed_loop(t, q, dq, gv, d))
        D = np.array(biped.mass_matrix(q))
        Daa, Da0, D00 = D[:4, :4], D[:4, 4], D[4, 4]
        w = np.linalg.solve(Daa, Da0)
        delta0 = d / (D00 - Da0 @ w)
        predicted = (np.array(gains.alpha0) - w) * delta0
        assert np.allclose(sdot_d - sdot0, predicted, rtol=1e-8, atol=1e-6), f"sample {k}: disturbance map"
        ratios.append(np.max(np.abs(predicted) / (np.abs(gains.alpha0) * abs(d) / D00)))
    print(f"\ntorso couple reaching ds/dt vs the |alpha0| d / D00 that eq 34 budgets for: up to {max(ratios):.2f}x")



def test_coupled_robust_gain_meets_the_reaching_condition_under_a_torso_couple(gait, rng):
    """robust_gain="coupled": s_i ds_i/dt <= -eta_i |s_i| outside the boundary layer for every |d| <= F0."""
    controller = wb.Controller(gait, robust_gain="coupled")
    t, q, dq = ca.SX.sym("t"), ca.SX.sym("q", 5), ca.SX.sym("dq", 5)
    gains_s, d = ca.SX.sym("gains", N_GAIN_PARAMS), ca.SX.sym("d")
    tau, s, _, k, _ = controller.law(t, q, dq, gains_s)
    ddq = controller.model.forward_dynamics(q, dq, tau, d)
    sdot = ca.jacobian(s, t) + ca.jtimes(s, q, dq) + ca.jtimes(s, dq, ddq)
    loop = ca.Function("loop", [t, q, dq, gains_s, d], [s, sdot])
    gains = SurfaceGains.paper(F0=1500.0)
    eta, phi = np.array(gains.eta), np.array(gains.phi)
    for n in range(40):
        t0, q0, dq0 = _near_reference(gait, rng)
        for dist in (-1500.0, -700.0, 700.0, 1500.0):
            sv, sdv = (vec(v) for v in loop(t0, q0, dq0, gains.as_vector(), dist))
            out = np.abs(sv) > phi
            assert np.all(sv[out] * sdv[out] <= -eta[out] * np.abs(sv[out]) * (1 - 1e-9) + 1e-9), (
                f"sample {n}, d={dist}: s ds/dt = {sv * sdv} exceeds -eta |s| = {-eta * np.abs(sv)}")
    with pytest.raises(wb.ParameterError, match="`robust_gain`='big' must be one of"):
        wb.Controller(gait, robust_gain="big")

# ---------------------------------------------------------------------------------------------- gains, refusals


def test_paper_gains_accepted(controller):
    gains = SurfaceGains.paper()
    assert gains.lam_a == (35.0, 7.0, 7.0, 7.0) and gains.alpha0 == (14.0,) * 4 and gains.phi == (0.01,) * 4
    assert SurfaceGains.from_vector(gains.as_vector()) == gains
    assert SurfaceGains.from_dict(gains.to_dict()) == gains
    cond = controller.check_gains(gains)
    assert 1 <= cond < 1e3, f"paper gains: condition number of M along the gait {cond}"


@pytest.mark.parametrize("kwargs, match", [
    ({"lam_a": (35.0, -7.0, 7.0, 7.0)},
     r"`lam_a\[1\]`=-7.0 must be a finite number in \(0, 1e\+06\] \(GAIN_MAX\); lam_a=\(35.0, -7.0, 7.0, 7.0\)"),
    ({"eta": -40.0}, r"`eta`=-40.0 must be a finite number in \(0, 1e\+06\]"),
    ({"phi": (0.01, 0.01, 0.01, 0.0)}, r"`phi\[3\]`=0.0 must be a finite number in \[1e-09, 1e\+06\] \(PHI_MIN"),
    ({"lam0": (1.0, 2.0, 3.0)}, r"`lam0`=\(1.0, 2.0, 3.0\) must have 4 entries .* got 3"),
    ({"alpha0": "big"}, r"`alpha0`='big' must be a number or 4 numbers \(got str\)"),
    ({"lam_a": float("nan")}, r"`lam_a`=nan must be a finite number in \(0, 1e\+06\]"),
    ({"F0": -1.0}, r"`F0`=-1.0 N m must be a finite number in \[0, 1e\+07\] \(TORQUE_MAX\)"),
])
def test_surface_gains_refused(kwargs, match):
    with pytest.raises(wb.ParameterError, match=match):
        SurfaceGains(**kwargs)


def test_gain_vector_and_dict_refused():
    with pytest.raises(wb.ParameterError, match=r"`gains` vector has 20 entries, expected 21"):
        SurfaceGains.from_vector(np.zeros(20))
    with pytest.raises(wb.ConfigError, match=r"unknown key\(s\) \['lambda'\] in gains"):
        SurfaceGains.from_dict({"lambda": 1.0})


def test_sign_warning():
    with pytest.warns(UserWarning, match=r"`lam0\[2\]`=143.0 and `alpha0\[2\]`=-14.0 differ in sign"):
        SurfaceGains(alpha0=(14.0, 14.0, -14.0, 14.0))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        SurfaceGains(alpha0=-14.0, lam0=-143.0)  # same sign: no warning
        SurfaceGains(alpha0=(14.0, 14.0, -14.0, 14.0), check_sign=False)


def _alpha_singular(controller, t):
    """alpha0 = a (1, 1, 1, 1) with det M = 1 - alpha0 . Da0 / D00 = 0 at time t of the reference."""
    q = vec(controller.gait.reference(t=t)["q_d"])
    D = np.array(controller.model.mass_matrix(q))
    return 1.0 / (D[:4, 4].sum() / D[4, 4])


@pytest.mark.parametrize("where", ["on a sample", "between samples"])
def test_singular_M_refused(controller, where):
    T = controller.gait.step_time
    ts = np.linspace(0.0, T, 201)  # check_gains' default grid
    t_cross = ts[100] if where == "on a sample" else 0.5 * (ts[100] + ts[101])
    a = _alpha_singular(controller, t_cross)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        gains = SurfaceGains(alpha0=a)
    # det M does cross zero along the gait (it is not a tangency)
    dets = [float(controller.law(t=t, q=vec(controller.gait.reference(t=t)["q_d"]), dq=np.zeros(5),
                             gains=gains.as_vector())["det_M"])
            for t in (ts[90], ts[110])]
    assert dets[0] * dets[1] < 0, f"test construction: det M does not change sign: {dets}"
    with pytest.raises(wb.SingularMatrixError, match=r"M of eq 31 is singular .*change `alpha0`="):
        controller.check_gains(gains)
