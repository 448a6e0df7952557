"""The reference gait (eqs 8-22 with the spec's errata): task space, inverse kinematics, AD derivatives, refusals."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from conftest import vec
from hypothesis import given, settings
from hypothesis import strategies as st

import workbench as wb
from workbench.model.gait import leg_inverse_kinematics, quintic_coefficients
from workbench.model.impact import RELABEL


def _times(gait, n=101):
    return np.linspace(0.0, gait.step_time, n)


def test_forward_kinematics_reproduces_task_space(biped, gait):
    worst = 0.0
    for t in _times(gait, 201):
        q_d = vec(gait.reference(t=t)["q_d"])
        x_e, y_e, x_h, y_h = (float(v) for v in gait.task_space(t))
        hip = vec(biped.kinematics(q=q_d)["hip"])
        foot = vec(biped.kinematics(q=q_d)["swing_foot"])
        err = max(np.max(np.abs(hip - [x_h, y_h])), np.max(np.abs(foot - [x_e, y_e])))
        worst = max(worst, err)
        assert err < 1e-12, f"t={t:.4f} s: FK(q_d) hip {hip} vs ({x_h}, {y_h}), foot {foot} vs ({x_e}, {y_e})"
        assert q_d[4] == gait.params.torso_angle, f"t={t:.4f} s: torso angle {q_d[4]} != q0_d"
        assert 0 < q_d[0] < np.pi and 0 < q_d[3] < np.pi, f"t={t:.4f} s: knees not flexed the human way: {q_d}"
    print(f"\nIK round trip along the gait: max |FK(q_d) - task space| = {worst:.2e} m")


def test_inverse_kinematics_round_trip_random_targets(biped, gait, rng):
    """inverse_kinematics at random reachable hip/foot targets, checked by forward kinematics."""
    worst = 0.0
    for k in range(200):
        r_h = rng.uniform(0.2, 0.8)
        a_h = rng.uniform(-0.6, 0.6)
        x_h, y_h = r_h * np.sin(a_h), r_h * np.cos(a_h)
        r_e = rng.uniform(0.2, 0.8)
        a_e = rng.uniform(-1.0, 1.0)
        x_e, y_e = x_h + r_e * np.sin(a_e), y_h - r_e * np.cos(a_e)
        q = vec(gait.inverse_kinematics(x_h, y_h, x_e, y_e))
        hip, foot = vec(biped.kinematics(q=q)["hip"]), vec(biped.kinematics(q=q)["swing_foot"])
        err = max(np.max(np.abs(hip - [x_h, y_h])), np.max(np.abs(foot - [x_e, y_e])))
        worst = max(worst, err)
        assert err < 1e-12, f"target {k} (hip ({x_h:.3f}, {y_h:.3f}), foot ({x_e:.3f}, {y_e:.3f})): FK error {err:.3g}"
    print(f"\nIK round trip at random targets: max error {worst:.2e} m")


def test_eq21_as_printed_is_wrong(biped, gait):
    """The spec's erratum: eq 21's printed denominator (+y_eh (L2 + L1 C q4)) misplaces the swing foot."""
    p = biped.params
    L1, L2 = p.len_tibia, p.len_femur
    t = 0.3 * gait.step_time
    x_e, y_e, x_h, y_h = (float(v) for v in gait.task_space(t))
    q_d = vec(gait.reference(t=t)["q_d"])
    x, y = x_e - x_h, y_e - y_h
    q4 = q_d[3]
    A, B = L2 + L1 * np.cos(q4), L1 * np.sin(q4)
    q3_printed = np.arctan((A * x - B * y) / (-x * B + y * A)) + q_d[4]
    q_bad = q_d.copy()
    q_bad[2] = q3_printed
    foot_bad = vec(biped.kinematics(q=q_bad)["swing_foot"])
    assert np.linalg.norm(foot_bad - [x_e, y_e]) > 0.1, "eq 21 as printed unexpectedly reproduces the foot"
    knee, femur, _ = leg_inverse_kinematics(x, y, L1, L2, swing=True)
    assert float(femur) + q_d[4] == pytest.approx(q_d[2], abs=1e-14), "leg_inverse_kinematics vs reference q3"


def test_feet_on_the_ground_at_step_ends(biped, gait):
    L = gait.params.step_length
    for t, x_expected in ((0.0, -L), (gait.step_time, L)):
        q_d = vec(gait.reference(t=t)["q_d"])
        foot = vec(biped.kinematics(q=q_d)["swing_foot"])
        assert np.allclose(foot, [x_expected, 0.0], atol=1e-12), (
            f"t={t}: swing foot at {foot}, expected ({x_expected}, 0)")
        hip = vec(biped.kinematics(q=q_d)["hip"])
        assert hip[1] == pytest.approx(gait.params.hip_height_end, abs=1e-12), f"t={t}: hip height {hip[1]}"
        assert hip[0] == pytest.approx(x_expected / 2, abs=1e-12), f"t={t}: hip not centred between the feet"
    x_e, y_e, x_h, y_h = (float(v) for v in gait.task_space(gait.step_time / 2))
    assert (x_e, x_h) == pytest.approx((0.0, 0.0), abs=1e-12), "mid-step: swing foot and hip above the stance foot"
    assert y_e == pytest.approx(gait.params.step_height, abs=1e-12), "mid-step: swing foot apex != step_height"
    assert y_h == pytest.approx(gait.params.hip_height_mid, abs=1e-12), "mid-step: hip height != hip_height_mid"


def test_relabelled_end_pose_is_start_pose(gait):
    q_0 = vec(gait.reference(t=0.0)["q_d"])
    q_T = vec(gait.reference(t=gait.step_time)["q_d"])
    assert np.allclose(RELABEL @ q_T, q_0, atol=1e-12), f"relabel(q_d(T)) = {RELABEL @ q_T} != q_d(0) = {q_0}"


def test_reference_derivatives_match_finite_differences(gait):
    T = gait.step_time
    h = 1e-6
    worst_v = worst_a = 0.0
    for t in np.linspace(2e-3, T - 2e-3, 41):
        q, dq, ddq = (vec(v) for v in gait.reference(t))
        fd_v = (vec(gait.reference(t=t + h)["q_d"]) - vec(gait.reference(t=t - h)["q_d"])) / (2 * h)
        fd_a = (vec(gait.reference(t=t + h)["dq_d"]) - vec(gait.reference(t=t - h)["dq_d"])) / (2 * h)
        ev = np.max(np.abs(dq - fd_v)) / (1 + np.max(np.abs(dq)))
        ea = np.max(np.abs(ddq - fd_a)) / (1 + np.max(np.abs(ddq)))
        worst_v, worst_a = max(worst_v, ev), max(worst_a, ea)
        assert ev < 1e-7, f"t={t:.4f} s: dq_d {dq} vs central FD {fd_v}"
        assert ea < 1e-6, f"t={t:.4f} s: ddq_d {ddq} vs central FD of dq_d {fd_a}"
    print(f"\nreference FD check: max rel |dq_d - FD| = {worst_v:.2e}, |ddq_d - FD| = {worst_a:.2e}")


def test_task_space_velocities_through_kinematics(biped, gait):
    """dq_d maps, through the hip and swing-foot Jacobians, to the AD derivative of the task-space path."""
    t = ca.SX.sym("t")
    x_e, y_e, x_h, y_h = gait.task_space(t)
    dpath = ca.Function("dpath", [t], [ca.jacobian(ca.vertcat(x_e, y_e, x_h, y_h), t)])
    for tk in np.linspace(0.01, gait.step_time - 0.01, 11):
        q, dq, _ = (vec(v) for v in gait.reference(tk))
        v_foot, v_hip = vec(biped.swing_foot(q=q, dq=dq)["v"]), vec(biped.hip(q=q, dq=dq)["v"])
        d = vec(dpath(tk))
        assert np.allclose(np.r_[v_foot, v_hip], d, atol=1e-10), f"t={tk:.3f}: task-space velocity mismatch"


def test_reference_beyond_T_is_finite_continuous_and_C1(gait):
    T = gait.step_time
    q_T, dq_T, _ = (vec(v) for v in gait.reference(T))
    for t in (T + 1e-9, T + 0.01, T + 0.2, T + 10.0):
        q, dq, ddq = (vec(v) for v in gait.reference(t))
        assert np.all(np.isfinite(np.r_[q, dq, ddq])), f"t={t}: reference not finite beyond T: {q}, {dq}, {ddq}"
        assert np.allclose(q, q_T + dq_T * (t - T), atol=1e-12), f"t={t}: not the linear continuation"
        assert np.allclose(dq, dq_T, atol=1e-12), f"t={t}: velocity beyond T != dq_d(T)"
    eps = 1e-7
    q_m, dq_m, _ = (vec(v) for v in gait.reference(T - eps))
    q_p, dq_p, _ = (vec(v) for v in gait.reference(T + eps))
    assert np.max(np.abs(q_p - q_m)) < 10 * eps * (1 + np.max(np.abs(dq_T))), "q_d jumps at T"
    assert np.max(np.abs(dq_p - dq_m)) < 1e-4, f"dq_d jumps at T: {dq_m} -> {dq_p}"
    # C1 from the left at T itself (if_else, not fmin: no 1/2 factor at the tie)
    fd_left = (q_T - vec(gait.reference(t=T - 1e-6)["q_d"])) / 1e-6
    assert np.allclose(dq_T, fd_left, rtol=1e-4, atol=1e-4), f"dq_d(T)={dq_T} vs left FD {fd_left}"


def test_default_quintic_is_linear(gait):
    a = gait.coefficients
    L, T = gait.params.step_length, gait.params.step_time
    assert a[0] == pytest.approx(-L) and a[1] == pytest.approx(2 * L / T), f"coefficients {a}"
    assert np.max(np.abs(a[2:] * T ** np.arange(2, 6))) < 1e-12, f"default x_e is not linear: {a}"


def _check_quintic(a, t0, tf, bc):
    for label, t, i, expected in (("x(t0)", t0, 0, bc[0]), ("v(t0)", t0, 1, bc[1]), ("a(t0)", t0, 2, bc[2]),
                                  ("x(tf)", tf, 0, bc[3]), ("v(tf)", tf, 1, bc[4]), ("a(tf)", tf, 2, bc[5])):
        value = np.polyval(np.polyder(a[::-1], i) if i else a[::-1], t)
        tol = 1e-9 * (1 + max(map(abs, bc)))
        assert value == pytest.approx(expected, abs=tol), f"quintic {label}={value} != {expected}"


@settings(max_examples=100, deadline=None)
@given(st.floats(0.05, 2.0), st.lists(st.floats(-3.0, 3.0, allow_nan=False), min_size=6, max_size=6))
def test_quintic_meets_boundary_conditions(tf, bc):
    _check_quintic(quintic_coefficients(0.0, tf, *bc), 0.0, tf, bc)


def test_gait_quintic_with_other_foot_speed():
    g = wb.Gait(wb.GaitParams(foot_speed=3.0))
    L, T = g.params.step_length, g.params.step_time
    _check_quintic(g.coefficients, 0.0, T, (-L, 3.0, 0.0, L, 3.0, 0.0))
    assert np.max(np.abs(g.coefficients[2:])) > 1e-3, "foot_speed != 2L/T must give a non-linear quintic"
    # the Function's x_e agrees with the coefficients, with AD derivatives at the ends
    t = ca.SX.sym("t")
    x_e = g.task_space(t=t)["x_e"]
    f = ca.Function("xe", [t], [x_e, ca.jacobian(x_e, t), ca.hessian(x_e, t)[0]])
    for tk, (x, v) in ((0.0, (-L, 3.0)), (T, (L, 3.0))):
        xv = [float(y) for y in f(tk)]
        assert xv == pytest.approx([x, v, 0.0], abs=1e-10), f"task_space x_e at t={tk}: {xv}"


@pytest.mark.parametrize("kwargs, match", [
    ({"hip_height_end": 0.80}, r"`hip_height_end`=0.8 m is out of reach: the stance leg spans at most 0.81 m"),
    ({"hip_height_mid": 0.75, "hip_height_end": 0.78}, r"`hip_height_end`=0.78 m is out of reach"),
    ({"hip_height_mid": 0.82}, r"`hip_height_mid`=0.82 m is out of reach: .* at t = 0.225 s \(x_h = 0 m\)"),
    ({"foot_speed": -1.0}, r"swing foot goes below the ground: .*`foot_speed`=-1.0 m/s overshoots"),
    ({"foot_speed": -3.0, "step_time": 0.6}, r"swing foot goes below the ground: y_e = -\d.* `step_time`=0.6 s"),
    ({"hip_height_mid": 0.005, "hip_height_end": 0.3},
     r"the stance leg must fold to 0.005 m .* below its minimum span \|L1 - L2\| = 0.01 m; raise `hip_height_mid`"),
    ({"step_height": 0.9}, r"`step_height`=0.9 m lifts the swing foot .* at or above the hip"),
])
def test_unfollowable_gaits_refused(kwargs, match):
    with pytest.raises(wb.GaitError, match=match):
        wb.Gait(wb.GaitParams(**kwargs))


def test_accepted_gaits_are_continuous():
    """Gaits near the edge of what is accepted still give a continuous, finite reference (no atan2 wrap)."""
    for kw in ({"step_height": 0.6}, {"foot_speed": 4.0}, {"hip_height_mid": 0.8, "hip_height_end": 0.77}):
        g = wb.Gait(wb.GaitParams(**kw))
        ts = np.linspace(0.0, g.step_time, 2001)
        q = np.array(g.reference.map(ts.size)(t=ts)["q_d"])
        assert np.all(np.isfinite(q)), f"{kw}: reference not finite"
        jump = np.max(np.abs(np.diff(q, axis=1)))
        assert jump < 0.05, f"{kw}: q_d jumps by {jump:.3g} rad between samples"
