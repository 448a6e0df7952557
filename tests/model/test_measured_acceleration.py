"""``torso_acceleration="measured"``: eq 26 with the plant's own ddq0, the implicit pair of plant and law solved
exactly (``control.measured_torso_pair``), on both walk engines, in the config and on the command line."""

from __future__ import annotations

import dataclasses
import warnings

import casadi as ca
import numpy as np
import pytest
from conftest import vec
from hypothesis import given, settings
from hypothesis import strategies as st

import workbench as wb
from workbench.core.errors import ParameterError
from workbench.model.closed_loop import closed_loop_function
from workbench.model.control import (
    N_GAIN_PARAMS,
    PAIR_LIMIT,
    Controller,
    ControllerOptions,
    SurfaceGains,
    check_measured_pair,
    measured_torso_pair,
)


@pytest.fixture(scope="module")
def loops(gait, biped):
    """The closed loops (plant = model) with the model's and with the measured torso acceleration."""
    model = Controller(gait, biped)
    measured = Controller(gait, biped, torso_acceleration="measured")
    return closed_loop_function(biped, model), closed_loop_function(biped, measured), measured


@pytest.fixture(scope="module")
def heavy_torso():
    """A plant whose torso is 10 % heavier, with its COM 5 % higher, than the controller's model."""
    p = wb.BipedParams.paper()
    return wb.Biped(dataclasses.replace(p, m_torso=1.1 * p.m_torso, com_torso=1.05 * p.com_torso))


def _state(gait, t, e, de):
    q_d, dq_d, _ = (vec(v) for v in gait.reference(t))
    return np.r_[q_d + e, dq_d + de]


_states = st.tuples(st.floats(0.0, 0.6), st.lists(st.floats(-0.05, 0.05), min_size=5, max_size=5),
                    st.lists(st.floats(-1.0, 1.0), min_size=5, max_size=5))


@settings(max_examples=60, deadline=None)
@given(_states)
def test_measured_equals_model_without_disturbance(loops, gait, sample):
    """No couple, plant = model: the measured torso acceleration is eq 25's, so torques and accelerations agree."""
    t, e, de = sample
    x = _state(gait, min(t, gait.step_time), np.array(e), np.array(de))
    g = SurfaceGains.paper(F0=1500.0).as_vector()
    a, b = ([vec(v) for v in loop(t, x, g, 0.0)] for loop in loops[:2])
    for name, va, vb in zip(("xdot", "tau", "s", "grf", "foot"), a, b):
        np.testing.assert_allclose(vb, va, rtol=1e-10, atol=1e-9, err_msg=name)


@pytest.fixture(scope="module")
def surface_rate(loops):
    """(s, ds/dt, k, D00) along the measured closed loop with a couple d, ds/dt by AD along the flow."""
    _, loop, ctrl = loops
    t, x = ca.SX.sym("t"), ca.SX.sym("x", 10)
    g, d = ca.SX.sym("gains", N_GAIN_PARAMS), ca.SX.sym("d")
    xdot, tau, s, *_ = loop(t, x, g, d)
    sdot = ca.jacobian(s, t) + ca.jtimes(s, x, xdot)
    k = ctrl.law(t, x[:5], x[5:], g, xdot[9])[3]
    D00 = ctrl.model.mass_matrix(x[:5])[4, 4]
    return ca.Function("rate", [t, x, g, d], [s, sdot, k, D00])


def test_measured_law_surface_rate_under_a_torso_couple(surface_rate, gait, rng):
    """With a couple d: ds/dt = -k sat(s/phi) + alpha0 d / D00, exactly the term eq 34's k budgets for, so the
    reaching condition s_i ds_i/dt <= -eta_i |s_i| holds outside the layer for every |d| <= F0."""
    gains = SurfaceGains.paper(F0=1500.0)
    gv, phi, eta, alpha0 = (gains.as_vector(), np.array(gains.phi), np.array(gains.eta), np.array(gains.alpha0))
    for i in range(100):
        t = rng.uniform(0.01, gait.step_time - 0.01)
        x = _state(gait, t, 0.03 * rng.standard_normal(5), 0.5 * rng.standard_normal(5))
        d = rng.uniform(-gains.F0, gains.F0)
        s, sdot, k, D00 = (vec(v) for v in surface_rate(t, x, gv, d))
        expected = -k * np.clip(s / phi, -1, 1) + alpha0 * d / D00
        np.testing.assert_allclose(sdot, expected, rtol=1e-9, atol=1e-8 * (1 + np.abs(expected).max()),
                                   err_msg=f"sample {i}: t={t:.3f}, d={d:.0f}")
        out = np.abs(s) > phi
        assert np.all((s * sdot)[out] <= -eta[out] * np.abs(s[out]) + 1e-8), f"sample {i}: reaching condition"


def test_pair_solution_satisfies_plant_and_law(heavy_torso, gait, rng):
    """A plant off the model: the pair's (ddq, tau) satisfy the plant's dynamics and eq 26 with that ddq0."""
    ctrl = Controller(gait, torso_acceleration="measured")
    loop = closed_loop_function(heavy_torso, ctrl)
    gv = SurfaceGains.paper(F0=1500.0).as_vector()
    for i in range(50):
        t = rng.uniform(0.0, gait.step_time)
        x = _state(gait, t, 0.03 * rng.standard_normal(5), 0.5 * rng.standard_normal(5))
        c = rng.uniform(-1500.0, 1500.0)
        xdot, tau, *_ = (vec(v) for v in loop(t, x, gv, c))
        q, dq, ddq = x[:5], x[5:], xdot[5:]
        D = np.array(heavy_torso.mass_matrix(q))
        f = vec(heavy_torso.coriolis(q, dq) + heavy_torso.gravity(q))
        plant = D @ ddq + f - np.r_[tau, c]
        law = tau - vec(ctrl.law(t, q, dq, gv, ddq[4])[0])
        scale = 1.0 + np.abs(np.r_[tau, c]).max()
        assert np.abs(plant).max() <= 1e-9 * scale, f"sample {i}: plant residual {np.abs(plant).max():.3g}"
        assert np.abs(law).max() <= 1e-9 * scale, f"sample {i}: law residual {np.abs(law).max():.3g}"


def test_shortcut_equals_the_general_pair(loops, biped, gait, rng):
    """Plant = model: the closed loop's block-triangular shortcut is the general pair's solution."""
    _, loop, ctrl = loops
    t, x, g, c = ca.SX.sym("t"), ca.SX.sym("x", 10), ca.SX.sym("g", N_GAIN_PARAMS), ca.SX.sym("c")
    law = ctrl.law_expressions(x[:5], x[5:], ca.vertcat(*gait.reference(t)), g)
    ddq, tau, pivot = measured_torso_pair(biped.mass_matrix(x[:5]), biped.coriolis(x[:5], x[5:])
                                          + biped.gravity(x[:5]), law["tau_base"], law["tau_ddq0"], c)
    general = ca.Function("general", [t, x, g, c], [ddq, tau, pivot, biped.mass_matrix(x[:5])[4, 4]])
    gv = SurfaceGains.paper(F0=1500.0).as_vector()
    for _ in range(30):
        t0 = rng.uniform(0.0, gait.step_time)
        x0 = _state(gait, t0, 0.05 * rng.standard_normal(5), rng.standard_normal(5))
        c0 = rng.uniform(-1500, 1500)
        xdot, tau0, *_ = (vec(v) for v in loop(t0, x0, gv, c0))
        ddq1, tau1, p1, d00 = (vec(v) for v in general(t0, x0, gv, c0))
        np.testing.assert_allclose(xdot[5:], ddq1, rtol=1e-9, atol=1e-8)
        np.testing.assert_allclose(tau0, tau1, rtol=1e-9, atol=1e-8)
        np.testing.assert_allclose(p1, d00, rtol=1e-12)


class _Fake:
    """A model whose mass matrix is a given Function (for a pair made singular on purpose)."""

    def __init__(self, mass_matrix):
        self.mass_matrix = mass_matrix


def test_singular_pair_is_refused_naming_the_option(biped, gait, heavy_torso):
    assert check_measured_pair(biped, biped, gait) == pytest.approx(1.0)
    assert 0.5 < check_measured_pair(heavy_torso, biped, gait) < 1.0
    # a model whose Da0 is (1 - beta) times the plant's: p = D00 - beta Da0^T Daa^-1 Da0, zero at mid-step
    q_mid = vec(gait.reference(gait.step_time / 2)[0])
    D = np.array(biped.mass_matrix(q_mid))
    beta = D[4, 4] / (D[:4, 4] @ np.linalg.solve(D[:4, :4], D[:4, 4]))
    q = ca.SX.sym("q", 5)
    Dq = biped.mass_matrix(q)
    off = ca.SX.zeros(5, 5)
    off[:4, 4] = -beta * Dq[:4, 4]
    off[4, :4] = -beta * Dq[4, :4]
    bad = _Fake(ca.Function("M", [q], [Dq + off]))
    with pytest.raises(ParameterError, match=r"`torso_acceleration`='measured'.*singular.*pivot"):
        check_measured_pair(biped, bad, gait)
    assert PAIR_LIMIT > 0


def test_bad_option_values_name_the_parameter(gait):
    with pytest.raises(ParameterError, match="`torso_acceleration`='imu' must be one of"):
        Controller(gait, torso_acceleration="imu")
    with pytest.raises(ParameterError, match="`robust_gain`=3 must be one of"):
        ControllerOptions(robust_gain=3)
    with pytest.raises(ParameterError, match="`controller` must be a ControllerOptions"):
        wb.Walker(controller={"torso_acceleration": "measured"})


def test_measured_law_takes_ddq0_as_input(gait):
    ctrl = Controller(gait, torso_acceleration="measured")
    assert ctrl.law.name_in() == ["t", "q", "dq", "gains", "ddq0"]
    assert Controller(gait).law.name_in() == ["t", "q", "dq", "gains"]


@pytest.mark.codegen
def test_both_engines_agree_on_a_measured_push_walk(pinned_walker):
    """The paper's push (700 N m, F0 = 1500) with the measured torso acceleration, foot pinned, 7 steps: the
    compiled engine and CVODES give the same status and touchdown times."""
    from workbench.walk.options import PushParams, SimOptions
    from workbench.walk.walker import Walker

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a silent fallback to CVODES would make the comparison vacuous
        walker = Walker(controller=ControllerOptions(torso_acceleration="measured"), options=SimOptions(pinned=True))
        a = walker.walk(7, SurfaceGains.paper(F0=1500.0), PushParams.paper())
    b = walker.walk(7, SurfaceGains.paper(F0=1500.0), PushParams.paper(),
                    options=SimOptions(pinned=True, method="cvodes"))
    assert a.meta["method"] == "compiled" and b.meta["method"] == "cvodes"
    assert a.meta["torso_acceleration"] == "measured"
    assert (a.status, a.detail, a.steps_completed) == (b.status, b.detail, b.steps_completed) == ("completed", "", 7)
    np.testing.assert_allclose(a.steps.touchdown_time, b.steps.touchdown_time, atol=1e-5)
    # the same push with eq 25's torso acceleration falls in step 5
    model = pinned_walker.walk(7, SurfaceGains.paper(F0=1500.0), PushParams.paper())
    assert model.status == "fell"


@pytest.mark.codegen
@pytest.mark.slow
def test_both_engines_agree_with_a_plant_off_the_model():
    """The general pair (plant != model) on both engines: a 10 % heavier torso, a 300 N m push, 6 steps."""
    from workbench.walk.options import PushParams, SimOptions
    from workbench.walk.walker import Walker

    p = wb.BipedParams.paper()
    plant = dataclasses.replace(p, m_torso=1.1 * p.m_torso)
    push = dataclasses.replace(PushParams.paper(), torque=300.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        walker = Walker(plant, model=p, controller=ControllerOptions(torso_acceleration="measured"))
        a = walker.walk(6, SurfaceGains.paper(F0=1500.0), push)
    b = walker.walk(6, SurfaceGains.paper(F0=1500.0), push, options=SimOptions(method="cvodes"))
    assert (a.status, a.detail, a.steps_completed) == (b.status, b.detail, b.steps_completed)
    np.testing.assert_allclose(a.steps.touchdown_time, b.steps.touchdown_time, atol=1e-5)


@pytest.mark.codegen
def test_compiled_library_key_includes_the_option():
    from workbench.walk.walker import Walker

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        keys = {ta: Walker(controller=ControllerOptions(torso_acceleration=ta))._fast_walk().library.key
                for ta in ("model", "measured")}
    assert keys["model"] != keys["measured"]


def test_export_refuses_a_bad_option(tmp_path):
    from workbench.export.library import export_c

    with pytest.raises(ParameterError, match="`torso_acceleration`='imu'"):
        export_c(tmp_path / "out", torso_acceleration="imu")
    assert not (tmp_path / "out").exists()


def test_simulate_command_takes_the_option(tmp_path):
    import json

    from workbench import cli

    out = tmp_path / "walk"
    assert cli.main(["simulate", "--steps", "2", "--torso-acceleration", "measured", "--out", str(out)]) == 0
    meta = json.loads((out / "walk.json").read_text())["meta"]
    assert meta["torso_acceleration"] == "measured" and meta["robust_gain"] == "eq34"
    assert cli.main(["simulate", "--steps", "2", "--torso-acceleration", "imu", "--out", str(out)]) == 2
