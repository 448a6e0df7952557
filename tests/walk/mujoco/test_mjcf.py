"""The MJCF model is the workbench's robot: MuJoCo's mass matrix and bias forces, mapped to the workbench's
coordinates with the stance foot pinned (M_red = T^T M T, f_red = T^T (f + M dT/dt dq)), equal the CasADi model's
D and C + G; the free-foot model equals the 7-DOF floating model; an unforced fall keeps its energy as RK4 promises."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from workbench.core.errors import ParameterError
from workbench.model.biped import Biped
from workbench.model.params import BipedParams
from workbench.walk.mujoco.mjcf import ContactParams, biped_mjcf, build_model
from workbench.walk.mujoco.state import StateMap, permutation

mujoco = pytest.importorskip("mujoco", reason="the MuJoCo engine needs the `mujoco` extra: pip install -e '.[mujoco]'")

N_STATES = 100
REL = 1e-9


def _mass_matrix(m, d) -> np.ndarray:
    M = np.zeros((m.nv, m.nv))
    try:  # mujoco >= 3.3 (4.x): mj_fullM(m, d, dst)
        mujoco.mj_fullM(m, d, M)
    except TypeError:  # older: mj_fullM(m, dst, qM)
        mujoco.mj_fullM(m, M, d.qM)
    return M


def _random_states(rng, n):
    for i in range(n):
        yield i % 2, rng.uniform(-1.2, 1.2, 5), rng.uniform(-4, 4, 5)


@pytest.mark.parametrize("params", [BipedParams.paper(), replace(BipedParams.paper(), m_torso=61.0, com_femur=0.2,
                                                                  inertia_about="com", inertia_tibia=0.1)],
                         ids=["paper", "other"])
def test_pinned_dynamics_equal_the_casadi_model(params):
    biped, smap = Biped(params), StateMap(params)
    m = build_model(params, contacts=False)
    d = mujoco.MjData(m)
    rng = np.random.default_rng(20)
    for stance, q, dq in _random_states(rng, N_STATES):
        d.qpos[:], d.qvel[:] = smap.to_mujoco(q, dq, stance, foot=(rng.uniform(-2, 2), rng.uniform(-0.1, 0.5)))
        mujoco.mj_forward(m, d)
        M = _mass_matrix(m, d)
        T, b = smap.pinned_jacobian(q, dq, stance)
        D = np.array(biped.mass_matrix(q))
        f = np.array(biped.coriolis(q, dq) + biped.gravity(q)).ravel()
        np.testing.assert_allclose(T.T @ M @ T, D, rtol=0, atol=REL * np.abs(D).max())
        np.testing.assert_allclose(T.T @ (d.qfrc_bias + M @ b), f, rtol=0, atol=REL * np.abs(f).max())


def test_free_foot_model_is_the_floating_model(biped):
    """The 7-DOF floating model of the impact (qc = [q, x_s, y_s]): the same mass matrix, bias and kinetic energy."""
    smap = StateMap()
    m = build_model(contacts=False)
    d = mujoco.MjData(m)
    rng = np.random.default_rng(7)
    for stance, q, dq in _random_states(rng, 20):
        foot, vfoot = rng.uniform(-1, 1, 2), rng.uniform(-2, 2, 2)
        qpos, qvel = smap.to_mujoco(q, dq, stance, foot)
        T, b = smap.pinned_jacobian(q, dq, stance)
        Tc = np.hstack([T, np.vstack([np.eye(2), np.zeros((5, 2))])])  # d qpos / d qc
        d.qpos[:], d.qvel[:] = qpos, qvel + Tc[:, 5:] @ vfoot
        mujoco.mj_forward(m, d)
        mujoco.mj_energyVel(m, d)
        qc, dqc = np.r_[q, foot], np.r_[dq, vfoot]
        Dc = np.array(biped.floating_mass_matrix(qc))
        fc = np.array(biped.floating_bias(qc, dqc)).ravel()
        M = _mass_matrix(m, d)
        np.testing.assert_allclose(Tc.T @ M @ Tc, Dc, rtol=0, atol=REL * np.abs(Dc).max())
        np.testing.assert_allclose(Tc.T @ (d.qfrc_bias + M @ b), fc, rtol=0, atol=REL * np.abs(fc).max())
        kinetic = float(biped.floating_energy(qc, dqc)[0])
        assert d.energy[1] == pytest.approx(kinetic, rel=REL)


def test_motors_are_the_generalised_forces_of_q1_to_q4():
    smap = StateMap()
    m = build_model(contacts=False)
    d = mujoco.MjData(m)
    rng = np.random.default_rng(3)
    for stance, q, dq in _random_states(rng, 10):
        d.qpos[:], d.qvel[:] = smap.to_mujoco(q, dq, stance)
        tau = rng.normal(0, 100, 4)
        d.ctrl[:] = smap.controls(tau, stance)
        mujoco.mj_forward(m, d)
        T, _ = smap.pinned_jacobian(q, dq, stance)
        np.testing.assert_allclose(T.T @ d.qfrc_actuator, np.r_[tau, 0.0], atol=1e-10)


def _fall_energy_drift(dt: float, duration: float = 0.4) -> float:
    """|E(end) - E(0)| / |E(0)| of an unforced fall with contacts off, RK4 at time step dt."""
    smap = StateMap()
    m = build_model(contacts=False, integrator="RK4", timestep=dt)
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:] = smap.to_mujoco([0.3, -0.2, 0.4, 0.6, 0.1], [1.0, -2.0, 0.5, 3.0, -1.0], 0, (0.0, 1.0))
    mujoco.mj_forward(m, d)

    def energy():  # at the step's end state: mj_step leaves d's derived quantities at its start
        mujoco.mj_forward(m, d)
        mujoco.mj_energyPos(m, d)
        mujoco.mj_energyVel(m, d)
        return float(d.energy.sum())

    e0 = energy()
    mujoco.mj_step(m, d, round(duration / dt))
    return abs(energy() - e0) / abs(e0)


def test_unforced_fall_keeps_its_energy_to_fourth_order():
    coarse, fine = _fall_energy_drift(4e-3), _fall_energy_drift(2e-3)  # measured 2.3e-11 and 1.4e-12
    assert coarse < 1e-9
    assert fine < coarse / 12  # RK4: the error falls as dt^4, 16x per halving (a third-order error would give 8x)


def test_contact_params_and_mjcf_refuse_bad_values():
    with pytest.raises(ParameterError, match="contact.dampratio"):
        ContactParams(dampratio=0)
    with pytest.raises(ParameterError, match="solimp"):
        ContactParams(solimp=(0.95, 0.9, 0.001, 0.5, 2))
    with pytest.raises(ParameterError, match="integrator"):
        biped_mjcf(integrator="Verlet")
    with pytest.raises(ParameterError, match="torque_max"):
        biped_mjcf(torque_max=-1.0)


def test_torque_limit_is_the_ctrlrange():
    m = build_model(torque_max=600.0)
    assert np.all(m.actuator_ctrlrange == [[-600.0, 600.0]] * 4)
    assert np.all(m.actuator_ctrllimited == 1)
    assert np.all(build_model().actuator_ctrllimited == 0)


def test_contact_params_reach_the_model():
    c = ContactParams(timeconst=0.002, dampratio=0.7, friction=0.9)
    m = build_model(contact=c)
    foot = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "foot_a")
    np.testing.assert_allclose(m.geom_solref[foot], [0.002, 0.7])
    assert m.geom_friction[foot][0] == 0.9
    assert m.geom_size[foot][0] == c.foot_radius


def test_mass_and_inertia_are_table_one():
    p = BipedParams.paper()
    m = build_model(p)
    mass = {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, i): m.body_mass[i] for i in range(m.nbody)}
    assert mass["torso"] == p.m_torso and mass["femur_a"] == p.m_femur and mass["tibia_b"] == p.m_tibia
    assert sum(mass.values()) == pytest.approx(p.total_mass)
    torso = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "torso")
    np.testing.assert_allclose(m.body_inertia[torso], p.central_inertia("torso"))
    assert permutation(0).shape == (5, 5)
