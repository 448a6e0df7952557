"""MuJoCo's state and the workbench's coordinates: the maps invert each other, exchanging the stance leg is the
rigid model's relabelling, and the feet and the hip land where the workbench's kinematics put them."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.core.errors import ParameterError
from workbench.model.impact import RELABEL
from workbench.walk.mujoco.state import StateMap, permutation


def test_exchanging_the_stance_leg_is_the_relabelling():
    for stance in (0, 1):
        P = permutation(stance)
        np.testing.assert_array_equal(P @ P.T, np.eye(5))
        np.testing.assert_array_equal(permutation(1 - stance) @ P.T, RELABEL)


def test_round_trip_for_both_stance_legs():
    smap = StateMap()
    rng = np.random.default_rng(1)
    for stance in (0, 1):
        q, dq, foot = rng.uniform(-1, 1, 5), rng.uniform(-3, 3, 5), rng.uniform(-1, 1, 2)
        qpos, qvel = smap.to_mujoco(q, dq, stance, foot)
        q2, dq2, foot2 = smap.to_workbench(qpos, qvel, stance)
        np.testing.assert_allclose(q2, q, atol=1e-14)
        np.testing.assert_allclose(dq2, dq, atol=1e-14)
        np.testing.assert_allclose(foot2, foot, atol=1e-14)


def test_hip_and_pinned_velocity_follow_the_kinematics(biped):
    smap = StateMap()
    q, dq = np.array([0.2, -0.1, 0.3, 0.5, 0.08]), np.array([1.0, -0.5, 2.0, -1.0, 0.3])
    qpos, qvel = smap.to_mujoco(q, dq, 1, (0.7, 0.0))
    hip, v = (np.array(x).ravel() for x in biped.hip(q, dq))
    np.testing.assert_allclose(qpos[:2], hip + [0.7, 0.0], atol=1e-14)
    np.testing.assert_allclose(qvel[:2], v, atol=1e-14)
    T, _ = smap.pinned_jacobian(q, dq, 1)
    np.testing.assert_allclose(T @ dq, qvel, atol=1e-13)


def test_controls_invert_to_the_torques():
    tau = np.array([10.0, -20.0, 30.0, -40.0])
    # leg a stance: hip_a = tau2, knee_a = tau1, hip_b = -tau3 (the swing hip is measured the other way), knee_b = tau4
    np.testing.assert_array_equal(StateMap.controls(tau, 0), [-20.0, 10.0, -30.0, -40.0])
    np.testing.assert_array_equal(StateMap.controls(tau, 1), [-30.0, -40.0, -20.0, 10.0])


def test_a_bad_stance_is_refused():
    with pytest.raises(ParameterError, match="`stance`=2"):
        permutation(2)
