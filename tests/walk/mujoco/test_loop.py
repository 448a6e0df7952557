"""The sampled loop on MuJoCo: the paper's gains walk with step times near the rigid model's, the stance switches
on the swing foot's force with the legs relabelled, torques are held, clipped and delayed as asked, the push is a
couple on the torso in its window, noise is seeded, and a fall is a status with the samples up to it."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from workbench.core.errors import ParameterError
from workbench.core.verdict import STATUSES
from workbench.model.control import ControllerOptions, SurfaceGains
from workbench.model.impact import RELABEL
from workbench.walk.mujoco.loop import LoopOptions, MujocoWalk
from workbench.walk.options import PushParams, SimOptions
from workbench.walk.results import WalkResult

pytest.importorskip("mujoco", reason="the MuJoCo engine needs the `mujoco` extra: pip install -e '.[mujoco]'")


@pytest.fixture(scope="module")
def mj_walker() -> MujocoWalk:
    return MujocoWalk()


@pytest.fixture(scope="module")
def three_steps(mj_walker) -> WalkResult:
    return mj_walker.walk(steps=3)


def test_the_paper_gains_walk_near_the_rigid_step(three_steps, walker):
    r = three_steps
    assert r.status == "completed", r.message
    rigid = walker.walk(steps=3)
    np.testing.assert_allclose(r.steps.step_time, rigid.steps.step_time, atol=0.005)  # h = 1 ms, compliance
    np.testing.assert_allclose(r.steps.step_length, rigid.steps.step_length, atol=0.03)
    s = r.summary()
    assert 4.0 < s["mean_torso_angle_deg"] < 6.0  # the reference's 5 deg
    assert r.meta["method"] == "mujoco" and r.engine["rate_hz"] == 1000.0


def test_touchdown_relabels_and_moves_the_stance_foot(three_steps):
    r = three_steps
    np.testing.assert_allclose(r.steps.q_plus, r.steps.q_minus @ RELABEL.T, atol=0)
    for k in (1, 2):
        before, after = r.stance_x[r.step_slice(k)][-1], r.stance_x[r.step_slice(k + 1)][0]
        # the new stance foot is the swing foot that touched down step_length ahead
        assert after - before == pytest.approx(r.steps.step_length[k - 1], abs=1e-9)
        assert r.t_step[r.step_slice(k + 1)][0] == 0.0  # the reference's clock restarts
    assert np.all(r.steps.impulse[:, 1] > 0)  # the new stance foot pushes up on the robot
    assert np.median(r.grf[:, 1]) > 500  # in single support the stance foot carries the robot's weight (785 N)


def test_torques_are_clipped_to_the_ctrlrange(mj_walker):
    r = mj_walker.walk(steps=1, options=LoopOptions(torque_max=150.0))
    assert r.status in STATUSES
    assert np.abs(r.tau).max() == pytest.approx(150.0)  # the law asks for more than 150 N m at the hips


def test_a_one_sample_delay_holds_the_previous_torque(mj_walker):
    plain = mj_walker.walk(steps=1, options=LoopOptions(record_rate=1000))
    late = mj_walker.walk(steps=1, options=LoopOptions(delay=True, record_rate=1000))
    np.testing.assert_allclose(late.tau[0], plain.tau[0])  # the first sample's torque acts at once
    np.testing.assert_allclose(late.tau[1], late.tau[0])  # then each sample applies the one before
    assert not np.allclose(plain.tau[1], plain.tau[0])
    np.testing.assert_allclose(late.tau[5], _law_torque(mj_walker, late, 4), rtol=1e-12)


def _law_torque(w: MujocoWalk, r: WalkResult, i: int) -> np.ndarray:
    """The law's torque (tau1..tau4) on sample i of walk r."""
    return np.array(w.controller.law(r.t_step[i], r.q[i], r.dq[i], SurfaceGains.paper().as_vector())[0]).ravel()


def test_the_push_is_a_forward_couple_in_its_window(mj_walker):
    push = PushParams(torque=300.0, duration=0.02, step=1, start=0.1)
    pushed = mj_walker.walk(steps=1, push=push)
    plain = mj_walker.walk(steps=1)
    window = (pushed.t_step >= 0.1 - 1e-12) & (pushed.t_step < 0.12 - 1e-12)
    assert np.all(pushed.couple[window] == 300.0) and np.all(pushed.couple[~window] == 0.0)
    i = np.searchsorted(pushed.t, 0.125)
    assert pushed.dq[i, 4] > plain.dq[i, 4] + 0.3  # a forward kick of the torso's rate (about 300 * 0.02 / 7 rad/s)


def test_noise_is_seeded(mj_walker):
    opt = LoopOptions(noise_q=1e-3, noise_dq=1e-2, seed=4)
    a, b = mj_walker.walk(steps=1, options=opt), mj_walker.walk(steps=1, options=opt)
    c = mj_walker.walk(steps=1, options=replace(opt, seed=5))
    np.testing.assert_array_equal(a.q, b.q)
    assert not np.array_equal(a.q, c.q)


def test_a_fall_is_a_status_with_the_samples_up_to_it(mj_walker):
    r = mj_walker.walk(steps=2, options=LoopOptions(limits=SimOptions(min_hip_height=0.8)))
    assert (r.status, r.detail) == ("fell", "hip")
    assert "min_hip_height = 0.8 m" in r.message and len(r.t) == 1
    slow = mj_walker.walk(steps=2, options=LoopOptions(rate=50.0))  # h = 20 ms: (k/phi) h = 80, far beyond 2
    assert slow.status != "completed" and slow.status in STATUSES
    assert slow.t[-1] < 0.9 and slow.message


def test_bad_options_are_refused(mj_walker):
    with pytest.raises(ParameterError, match="pinned"):
        LoopOptions(limits=SimOptions(pinned=True))
    with pytest.raises(ParameterError, match="`rate`"):
        LoopOptions(rate=-5)
    with pytest.raises(ParameterError, match="torso_acceleration"):
        MujocoWalk(controller=ControllerOptions(torso_acceleration="measured"))
    with pytest.raises(ParameterError, match="x0"):
        mj_walker.walk(steps=1, x0=np.zeros(3))


def test_the_walk_saves_and_loads(three_steps, tmp_path):
    path = three_steps.save(tmp_path / "mj.npz")
    back = WalkResult.load(path)
    np.testing.assert_array_equal(back.q, three_steps.q)
    assert back.summary()["steps_completed"] == 3 and back.meta["loop"]["rate"] == 1000.0
