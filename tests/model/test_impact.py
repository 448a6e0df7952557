"""The impact map (eqs 2-7) and the relabelling of the legs."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from conftest import random_state, vec

from workbench.model.impact import RELABEL


def _pre_impact_states(gait, rng, n_random=30):
    """The reference at t = T (a normal touchdown) and random velocities at touchdown-like configurations."""
    q_T, dq_T, _ = (vec(v) for v in gait.reference(gait.step_time))
    states = [("reference at t=T", q_T, dq_T)]
    for k in range(n_random):
        q = q_T + 0.1 * rng.standard_normal(5)
        states.append((f"random state {k}", q, 3 * rng.standard_normal(5)))
    return states


def _floating(q, dq):
    return np.r_[q, 0.0, 0.0], np.r_[dq, 0.0, 0.0]


def test_new_stance_foot_at_rest(biped, gait, rng):
    worst = 0.0
    for where, q, dq in _pre_impact_states(gait, rng):
        qc, _ = _floating(q, dq)
        dqc_plus, _ = (vec(v) for v in biped.impact_map(q, dq))
        J = np.array(biped.swing_foot_jacobian(qc))
        res = np.max(np.abs(J @ dqc_plus))
        worst = max(worst, res)
        assert res < 1e-11 * (1 + np.max(np.abs(dq))), f"{where}: J dqc+ = {J @ dqc_plus} != 0"
        # the same in the relabelled 5-DOF model: hip velocity is continuous across the impact
        qp, dqp, _ = (vec(v) for v in biped.impact(q, dq))
        v_hip_float = vec(biped.hip(q, dqc_plus[:5])[1]) + dqc_plus[5:]
        v_hip_new = vec(biped.hip(qp, dqp)[1])
        assert np.allclose(v_hip_float, v_hip_new, atol=1e-11), (
            f"{where}: hip velocity after relabelling {v_hip_new} != floating-model value {v_hip_float}")
    print(f"\nimpact: max |J dqc+| = {worst:.2e}")


def test_vertical_impulse_positive_at_normal_touchdown(biped, gait):
    q_T, dq_T, _ = (vec(v) for v in gait.reference(gait.step_time))
    impulse = vec(biped.impact(q_T, dq_T)[2])
    vfoot = vec(biped.swing_foot(q_T, dq_T)[1])
    assert vfoot[1] < 0, f"the reference swing foot must be moving down at t=T, got v={vfoot}"
    assert impulse[1] > 0, f"vertical impulse at the reference touchdown is {impulse[1]:.4g} N s, must be > 0"
    print(f"\nreference touchdown: impulse = {impulse} N s, |Fx/Fy| = {abs(impulse[0] / impulse[1]):.3f}")


def test_kinetic_energy_does_not_grow(biped, gait, rng):
    for where, q, dq in _pre_impact_states(gait, rng, n_random=100):
        qc, dqc = _floating(q, dq)
        dqc_plus = vec(biped.impact_map(q, dq)[0])
        k_minus = float(biped.floating_energy(qc, dqc)[0])
        k_plus = float(biped.floating_energy(qc, dqc_plus)[0])
        assert k_plus <= k_minus * (1 + 1e-12), f"{where}: kinetic energy grows {k_minus:.6g} -> {k_plus:.6g} J"
        # plastic impact: the loss is the kinetic energy of the velocity jump
        Dc = np.array(biped.floating_mass_matrix(qc))
        jump = dqc_plus - dqc
        assert k_minus - k_plus == pytest.approx(0.5 * jump @ Dc @ jump, rel=1e-8, abs=1e-10), (
            f"{where}: energy loss != 1/2 jump^T Dc jump")
        # the relabelled 5-DOF state carries the same kinetic energy (new stance foot at rest)
        qp, dqp, _ = (vec(v) for v in biped.impact(q, dq))
        assert float(biped.energy(qp, dqp)[0]) == pytest.approx(k_plus, rel=1e-10), f"{where}: T after relabel"
        # potential energy: the new zero level is the old swing foot's height
        y_e = vec(biped.swing_foot(q, dq)[0])[1]
        v_expected = float(biped.energy(q, dq)[1]) - biped.params.total_mass * biped.params.gravity * y_e
        assert float(biped.energy(qp, dqp)[1]) == pytest.approx(v_expected, rel=1e-10, abs=1e-9), f"{where}: V"


def test_angular_momentum_about_contact_conserved(biped, gait, rng):
    worst = 0.0
    for where, q, dq in _pre_impact_states(gait, rng):
        qc, dqc = _floating(q, dq)
        dqc_plus = vec(biped.impact_map(q, dq)[0])
        contact = vec(biped.swing_foot(q, dq)[0])
        h_minus = float(biped.floating_angular_momentum(qc, dqc, contact))
        h_plus = float(biped.floating_angular_momentum(qc, dqc_plus, contact))
        err = abs(h_plus - h_minus)
        worst = max(worst, err)
        assert err <= 1e-10 * (1 + abs(h_minus)), f"{where}: H about contact {h_minus:.10g} -> {h_plus:.10g}"
        # and in the relabelled model, about the new stance foot (the origin)
        qp, dqp, _ = (vec(v) for v in biped.impact(q, dq))
        h_new = float(biped.angular_momentum(qp, dqp, np.zeros(2)))
        assert h_new == pytest.approx(h_plus, rel=1e-10, abs=1e-10), f"{where}: H after relabelling {h_new}"
    print(f"\nimpact: max |H+ - H-| about the contact point = {worst:.2e} kg m^2/s")


def test_closed_form_matches_direct_9x9_solve(biped, gait, rng):
    """eq 7 vs the 9 linear equations of eqs 4-6: Dc (dq+ - dq-) = J^T lam, J dq+ = 0."""
    worst = 0.0
    for where, q, dq in _pre_impact_states(gait, rng):
        qc, dqc = _floating(q, dq)
        Dc = np.array(biped.floating_mass_matrix(qc))
        J = np.array(biped.swing_foot_jacobian(qc))
        A = np.block([[Dc, -J.T], [J, np.zeros((2, 2))]])
        sol = np.linalg.solve(A, np.r_[Dc @ dqc, 0.0, 0.0])
        dqc_plus, impulse = (vec(v) for v in biped.impact_map(q, dq))
        err = max(np.max(np.abs(sol[:7] - dqc_plus)) / (1 + np.max(np.abs(dqc))),
                  np.max(np.abs(sol[7:] - impulse)) / (1 + np.max(np.abs(impulse))))
        worst = max(worst, err)
        assert err < 1e-11, f"{where}: eq 7 vs 9x9 solve differ by {err:.3g}"
        # eq 7 as printed: dq+ = dq- + I(qc)(-xdot_e-), I = Dc^-1 J^T (J Dc^-1 J^T)^-1
        DinvJt = np.linalg.solve(Dc, J.T)
        v_e = vec(biped.swing_foot(q, dq)[1])
        eq7 = dqc + DinvJt @ np.linalg.solve(J @ DinvJt, -v_e)
        err7 = np.max(np.abs(eq7 - dqc_plus)) / (1 + np.max(np.abs(dqc)))
        assert err7 < 1e-10, f"{where}: eq 7 as printed (with -xdot_e) disagrees by {err7:.3g}"
    print(f"\nimpact: eq 7 vs 9x9 solve, max relative difference {worst:.2e}")


def test_impact_positions_continuous(biped, gait, rng):
    for where, q, dq in _pre_impact_states(gait, rng, n_random=5):
        qp = vec(biped.impact(q, dq)[0])
        assert np.array_equal(qp, RELABEL @ q), f"{where}: positions must only be relabelled at impact"


def test_relabel_twice_is_identity(biped, rng):
    assert np.array_equal(RELABEL @ RELABEL, np.eye(5)), "RELABEL @ RELABEL != I"
    for k in range(20):
        q, dq = random_state(rng, q_scale=np.pi)
        q1, dq1 = biped.relabel(q, dq)
        q2, dq2 = (vec(v) for v in biped.relabel(q1, dq1))
        assert np.array_equal(q2, q) and np.array_equal(dq2, dq), f"relabel twice != identity at sample {k}"
    q = ca.SX.sym("q", 5)
    twice = biped.relabel(*biped.relabel(q, q))
    assert ca.is_equal(ca.simplify(twice[0] - q), ca.SX.zeros(5), 1), "symbolic relabel twice != identity"


def test_relabel_geometry(biped, rng):
    """Relabelled coordinates describe the same robot, seen from the old swing foot."""
    for k in range(50):
        q, _ = random_state(rng, q_scale=np.pi)
        knee, hip, sknee, sfoot, top, coms, com = (np.array(v) for v in biped.kinematics(q))
        knee2, hip2, sknee2, sfoot2, top2, coms2, com2 = (np.array(v) for v in biped.kinematics(RELABEL @ q))
        shift = sfoot  # new origin
        for name, a, b in (("old stance foot", -shift, sfoot2), ("hip", hip - shift, hip2),
                           ("new stance knee = old swing knee", sknee - shift, knee2),
                           ("new swing knee = old stance knee", knee - shift, sknee2),
                           ("torso top", top - shift, top2), ("COM", com - shift, com2),
                           ("coms", coms[:, [0, 3, 4, 1, 2]] - shift, coms2)):
            assert np.allclose(a, b, atol=1e-13), f"sample {k}: {name} inconsistent after relabelling"


def test_relabel_at_reference_touchdown(biped, gait):
    """After the touchdown of the reference, the old stance foot is at (-L, 0) from the new stance foot."""
    L = gait.params.step_length
    q_T, dq_T, _ = (vec(v) for v in gait.reference(gait.step_time))
    assert np.allclose(vec(biped.swing_foot(q_T, dq_T)[0]), [L, 0], atol=1e-12), "reference swing foot at T"
    qp, dqp, _ = (vec(v) for v in biped.impact(q_T, dq_T))
    foot = vec(biped.swing_foot(qp, dqp)[0])
    assert np.allclose(foot, [-L, 0.0], atol=1e-12), f"old stance foot at {foot} after relabelling, expected (-L, 0)"
    hip_before = vec(biped.hip(q_T, dq_T)[0])
    hip_after = vec(biped.hip(qp, dqp)[0])
    assert np.allclose(hip_after, hip_before - [L, 0], atol=1e-12), f"hip moved at impact: {hip_after}"
