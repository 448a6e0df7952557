"""The sampled controller (``SimOptions.control_period``): a zero-order hold of the law at the rate 1/h on the CVODES
engine. Physics, not snapshots: the held torques are the law's at the sample instants and constant between them; the
sampled walk converges to the continuous one at first order as h -> 0; inside the boundary layer the discrete loop
s_{j+1} = (1 - (k/phi) h) s_j loses its contraction beyond (k/phi) h = 2 and the sliding variables chatter at the
sample rate."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.core.errors import ParameterError
from workbench.model.control import SurfaceGains
from workbench.walk.options import CONTROL_PERIOD_MIN, SimOptions

#: The paper's k/phi inside the boundary layer (F0 = 0): eta / phi (1/s).
RATE = 40.0 / 0.01


def _walk(walker, h, gains=None, steps=1, **kw):
    return walker.walk(steps, gains, options=SimOptions(method="cvodes", control_period=h, **kw))


def _hold_index(t_step, h):
    """The hold each output sample lies in: j for t in (j h, (j + 1) h] (the step's first sample, t = 0, in hold 0)."""
    return np.maximum(np.ceil(t_step / h - 1e-9).astype(int) - 1, 0)


@pytest.fixture(scope="module")
def coarse(cvodes_walker):
    """One step of the paper's gains at h = 1 ms, (k/phi) h = 4: beyond the boundary layer's contraction."""
    return _walk(cvodes_walker, 1e-3, samples_per_chunk=200)


@pytest.fixture(scope="module")
def fine(cvodes_walker):
    """One step of the paper's gains at h = 0.2 ms, (k/phi) h = 0.8."""
    return _walk(cvodes_walker, 2e-4)


def test_control_period_is_checked_and_named():
    with pytest.raises(ParameterError, match="control_period.*0.0 s"):
        SimOptions(control_period=0.0)
    with pytest.raises(ParameterError, match="CONTROL_PERIOD_MIN"):
        SimOptions(control_period=CONTROL_PERIOD_MIN / 2)
    assert SimOptions(control_period=1e-3).control_rate == pytest.approx(1000.0)
    assert SimOptions().control_rate is None


def test_compiled_engine_refuses_the_sampled_controller(walker):
    with pytest.raises(ParameterError, match=r"control_period.*compiled.*method='cvodes'"):
        walker.walk(1, options=SimOptions(control_period=1e-3))


def test_held_torques_are_the_law_at_the_samples_and_constant_between(coarse, cvodes_walker):
    h = 1e-3
    assert coarse.status == "completed" and coarse.meta["options"]["control_period"] == h
    step = coarse.step == 1
    t, tau, X = coarse.t_step[step], coarse.tau[step], np.hstack([coarse.q, coarse.dq])[step]
    j = _hold_index(t, h)
    assert np.bincount(j).max() >= 4  # several output samples in some holds (the impact window's, 0.025 ms apart)
    for hold in np.unique(j):
        assert np.all(tau[j == hold] == tau[j == hold][0]), f"torque varies inside hold {hold}"
    # the touchdown is located inside a hold, on the guard itself: the swing foot at the ground, between samples
    x_minus = np.r_[coarse.steps.q_minus[0], coarse.steps.dq_minus[0]]
    assert abs(float(cvodes_walker.guard(x=x_minus)["height"])) < 1e-10
    t_td = coarse.steps.touchdown_time[0]
    assert 1e-6 < t_td / h - np.floor(t_td / h) < 1 - 1e-6
    changes = np.flatnonzero(np.any(np.diff(tau, axis=0) != 0, axis=1))
    assert changes.size > 0.9 * j.max()  # it does change, at (almost) every sample
    # the torque held in hold j is the continuous law's at the sample instant j h, on the state there (the output
    # sample at the end of hold j - 1), with the reference read just after j h
    law = cvodes_walker.closed_loop
    for hold in (5, 100, 300):
        end_prev = np.flatnonzero(j == hold - 1)[-1]
        assert t[end_prev] == pytest.approx(hold * h, abs=1e-12)
        expect = np.array(law(t=np.nextafter(hold * h, 1.0), x=X[end_prev], gains=SurfaceGains.paper().as_vector(),
                              torso_couple=0.0)["tau"]).ravel()
        np.testing.assert_allclose(tau[j == hold][0], expect, rtol=1e-12, atol=1e-9)


def test_sampled_walk_converges_to_the_continuous_walk(cvodes_walker):
    # a wide boundary layer (k/phi = 200 1/s) puts h = 2 and 1 ms in the asymptotic range, (k/phi) h <= 0.4
    gains = SurfaceGains(phi=0.2)
    ref = cvodes_walker.walk(1, gains, options=SimOptions(method="cvodes"))
    x_ref = np.r_[ref.steps.q_minus[0], ref.steps.dq_minus[0]]
    errors = []
    for h in (2e-3, 1e-3):
        w = _walk(cvodes_walker, h, gains)
        assert w.status == "completed"
        x = np.r_[w.steps.q_minus[0], w.steps.dq_minus[0]]
        errors.append((abs(w.steps.touchdown_time[0] - ref.steps.touchdown_time[0]), np.abs(x - x_ref).max()))
    (dt1, dx1), (dt2, dx2) = errors
    assert dt2 < 5e-5 and dx2 < 1e-3  # close to the continuous walk
    # first order: measured ratios 1.93 (time) and 2.05 (state) for this halving; asserted loosely
    assert dt1 / dt2 > 1.6 and dx1 / dx2 > 1.6


def _after_reaching(result, h, surfaces=(1, 2, 3)):
    """Per surface: max |s| / phi after it first entered the boundary layer, and the fraction of consecutive
    sample-to-sample changes of s that alternate in sign (1: an oscillation at the sample rate), from the values at
    the sample instants."""
    t, s = result.t_step, result.s
    at_sample = np.abs(t / h - np.round(t / h)) < 1e-6
    worst, alternating = [], []
    for i in surfaces:
        inside = np.flatnonzero(np.abs(s[:, i]) <= 0.01)
        first = inside[0]
        worst.append(np.abs(s[first:, i]).max() / 0.01)
        ds = np.diff(s[first:][at_sample[first:], i])
        alternating.append(np.mean(ds[:-1] * ds[1:] < 0))
    return np.array(worst), np.array(alternating)


def test_sliding_variables_chatter_beyond_the_discrete_contraction_limit(coarse, fine):
    # the swing-leg surfaces (s2..s4) reach early in the step; s1 (stance knee) reaches late at eta = 40
    assert RATE * 1e-3 > 2 > RATE * 2e-4
    worst, alternating = _after_reaching(coarse, 1e-3)
    assert np.all(worst > 1.5), worst  # thrown out of the boundary layer
    assert np.all(alternating > 0.8), alternating  # at the sample rate: every other sample
    worst, alternating = _after_reaching(fine, 2e-4)
    assert np.all(worst < 1.0), worst  # stays inside after reaching
    assert np.all(alternating < 0.1), alternating
    # the chattering costs torque: the swing hip's peak grows
    assert np.abs(coarse.tau[:, 2]).max() > np.abs(fine.tau[:, 2]).max() + 30


def test_simulate_control_rate_runs_the_sampled_controller(tmp_path, capsys):
    from workbench.cli import main
    from workbench.walk.results import WalkResult

    assert main(["simulate", "--steps", "1", "--control-rate", "5", "--out", str(tmp_path / "bad")]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and "--control-rate" in err[0] and "5 Hz" in err[0], err
    assert not (tmp_path / "bad").exists()
    assert main(["simulate", "--steps", "1", "--control-rate", "1000", "--out", str(tmp_path / "w")]) == 0
    walk = WalkResult.load(tmp_path / "w" / "walk.npz")
    assert walk.meta["method"] == "cvodes" and walk.meta["options"]["control_period"] == pytest.approx(1e-3)
    j = _hold_index(walk.t_step, 1e-3)
    assert all(np.all(walk.tau[j == hold] == walk.tau[j == hold][0]) for hold in np.unique(j))


def test_one_sample_delay_applies_each_command_a_period_later_and_halves_the_limit(cvodes_walker):
    # delayed, the boundary layer's loop is s_{j+1} = s_j - (k/phi) h s_{j-1}: stable only for (k/phi) h < 1, so at
    # (k/phi) h = 1.6 the hold alone contracts and the delayed hold does not
    h = 4e-4
    assert 1 < RATE * h < 2
    with pytest.raises(ParameterError, match="control_delay.*control_period"):
        SimOptions(control_delay=True)
    plain, late = _walk(cvodes_walker, h), _walk(cvodes_walker, h, control_delay=True)
    step = late.step == 1
    t, tau, X = late.t_step[step], late.tau[step], np.hstack([late.q, late.dq])[step]
    j = _hold_index(t, h)
    for hold in (5, 100, 200):  # hold j applies the law at sample j - 1, on the state there
        before = np.flatnonzero(j == hold - 2)[-1]
        expect = np.array(cvodes_walker.closed_loop(t=np.nextafter((hold - 1) * h, 1.0), x=X[before],
                                                    gains=SurfaceGains.paper().as_vector(), torso_couple=0.0)["tau"])
        np.testing.assert_allclose(tau[j == hold][0], expect.ravel(), rtol=1e-12, atol=1e-9)
    assert np.all(_after_reaching(plain, h)[0] < 1.0)
    assert np.all(_after_reaching(late, h)[0] > 1.5)
