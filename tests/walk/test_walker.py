"""The hybrid walk: sliding phases, energy of the bare plant, convergence, statuses, the push, configs."""

import json
import re

import numpy as np
import pytest

from workbench.core.errors import ConfigError, ParameterError
from workbench.model.control import ControllerOptions, SurfaceGains
from workbench.walk.config import load_config
from workbench.walk.walker import (
    CompiledWalkFallback,
    PushParams,
    SimOptions,
    Walker,
    WalkResult,
    simulate,
)


@pytest.fixture(scope="module")
def walk6(walker):
    return walker.walk(6)


def test_short_walk_completes_with_records(walk6):
    r = walk6
    assert r.status == "completed" and r.success, r.message
    assert r.steps_completed == 6
    assert np.all(np.diff(r.t) >= 0), "walk time must not go backwards"
    np.testing.assert_allclose(r.steps.step_time, 0.45, atol=0.01, err_msg="step times far from T")
    assert np.all(r.steps.impulse[:, 1] > 0), "vertical impulse must be positive at every touchdown"
    assert np.all(r.grf[:, 1] > 0), "the stance foot must not pull on the ground in the nominal walk"


def test_touchdown_state_is_on_the_ground_ahead(walker, walk6):
    for k in range(len(walk6.steps)):
        q, dq = walk6.steps.q_minus[k], walk6.steps.dq_minus[k]
        p, v = (np.array(a).ravel() for a in walker.plant.swing_foot(q, dq))
        assert abs(p[1]) < 1e-9, f"step {k + 1}: swing foot height {p[1]:.2e} m at touchdown"
        assert p[0] > 0 and v[1] < 0, f"step {k + 1}: touchdown must be ahead and going down"
        q_plus, dq_plus, _ = (np.array(a).ravel() for a in walker.plant.impact(q, dq))
        np.testing.assert_allclose(walk6.steps.q_plus[k], q_plus, atol=1e-14)
        np.testing.assert_allclose(walk6.steps.dq_plus[k], dq_plus, atol=1e-12)


def test_sliding_variables_reach_layer_in_finite_time_and_stay(walk6):
    """Reaching time |s_i(0)|/eta_i (section 5.2); then |s_i| <= phi_i until the next impact."""
    g = SurfaceGains.paper()
    r = walk6
    for k in range(2, 7):
        sl = r.step_slice(k)
        t, s = r.t_step[sl], r.s[sl]
        for i in range(4):
            bound = abs(s[0, i]) / g.eta[i]
            inside = np.abs(s[:, i]) <= g.phi[i] * (1 + 1e-6)
            first = np.argmax(inside)
            assert inside.any(), f"step {k}, s{i + 1} never reaches the boundary layer"
            assert t[first] <= bound + 2e-3, (
                f"step {k}, s{i + 1}: reached the layer at {t[first]:.4f} s, later than |s(0)|/eta = {bound:.4f} s")
            assert inside[first:].all(), f"step {k}, s{i + 1} leaves the boundary layer after reaching it"


def test_passive_plant_conserves_energy_in_the_simulator():
    w = Walker(passive=True, options=SimOptions(method="cvodes"))
    r = w.walk(1)
    assert r.status in ("fell", "no_touchdown", "completed", "tripped", "lift_off", "early_touchdown"), r.message
    n = r.t.size
    assert n > 50, "the passive walk should run for a while before it ends"
    kin, pot = (np.array(v).ravel() for v in w.plant.energy.map(n)(r.q.T, r.dq.T))
    E = kin + pot
    sel = r.step == 1
    drift = np.max(np.abs(E[sel] - E[0])) / abs(E[0])
    print(f"passive plant: relative energy drift {drift:.2e} over {np.ptp(r.t[sel]):.3f} s ({r.status})")
    assert drift < 1e-7, f"energy drift {drift:.2e} of the unforced plant inside the simulator"
    assert np.all(r.tau == 0)


def test_impact_times_converge_under_refinement():
    times = []
    for tol in (1e-6, 1e-8, 1e-10):
        r = Walker(options=SimOptions(method="cvodes", rtol=tol, atol=tol)).walk(4)
        assert r.success, r.message
        times.append(r.steps.touchdown_time)
    e1 = np.max(np.abs(times[0] - times[2]))
    e2 = np.max(np.abs(times[1] - times[2]))
    print(f"touchdown-time differences to rtol 1e-10: rtol 1e-6 {e1:.2e} s, 1e-8 {e2:.2e} s")
    assert e2 < e1 or e1 < 1e-9, "impact times do not converge as the tolerance shrinks"
    assert e2 < 1e-6, f"touchdown times at rtol 1e-8 differ from 1e-10 by {e2:.2e} s"


def test_push_lands_in_the_right_step_and_lifts_a_point_foot(walker):
    push = PushParams()
    r = walker.walk(6, SurfaceGains.paper(F0=1500), push)
    on = r.couple != 0
    assert on.any(), "the push never acted"
    assert set(np.unique(r.step[on])) == {push.step}, "the push must act only in its step"
    assert r.t_step[on].min() >= push.start and r.t_step[on].max() <= push.start + push.duration
    # a point foot cannot hold this push: the walk stops with lift_off, data kept up to then
    assert r.status == "lift_off", r.message
    assert "vertical" in r.message and "step 4" in r.message
    assert r.steps_completed == 3 and r.t.size > 0
    assert -1e-3 < r.grf[-1, 1] <= 0, f"the lift-off is located where F_y reaches 0 (last sample {r.grf[-1, 1]} N)"


@pytest.mark.parametrize("method", ["compiled", "cvodes"])
def test_a_walk_that_falls_returns_data_and_message(method):
    w = Walker(options=SimOptions(method=method, pinned=True))
    r = w.walk(8, SurfaceGains.paper(), PushParams(torque=700.0))
    assert r.status == "fell", r.message
    assert re.search(r"hip|torso", r.message), r.message
    assert r.t.size > 100 and r.steps_completed >= 3
    assert not r.success


@pytest.mark.parametrize("method", ["compiled", "cvodes"])
def test_no_touchdown_status(method):
    r = Walker(options=SimOptions(method=method, max_step_time_factor=0.5)).walk(2)
    assert r.status == "no_touchdown", r.message
    assert re.search(r"did not reach the ground|no touchdown within", r.message), r.message
    assert r.t_step.max() == pytest.approx(0.225, abs=1e-9)


def test_save_load_round_trip(walk6, tmp_path):
    path = walk6.save(tmp_path / "walk")
    back = WalkResult.load(path)
    np.testing.assert_array_equal(back.q, walk6.q)
    np.testing.assert_array_equal(back.steps.impulse, walk6.steps.impulse)
    assert back.status == walk6.status and back.summary()["steps_completed"] == 6
    meta = json.loads(path.with_suffix(".json").read_text())
    assert len(meta["sha256"]) == 64 and meta["versions"]["casadi"]


def test_summary_keys(walk6):
    s = walk6.summary()
    for key in ("steps_completed", "status", "mean_torso_angle_deg", "torso_angle_range_deg", "step_time_s",
                "peak_torque_Nm", "peak_grf_vertical_N", "min_grf_vertical_N", "peak_grf_horizontal_N",
                "required_friction"):
        assert key in s, key
    assert len(s["peak_torque_Nm"]) == 4


def test_bad_inputs_are_refused(walker):
    with pytest.raises(ParameterError, match="`steps`=0"):
        walker.walk(0)
    with pytest.raises(ParameterError, match="`x0` must be 10"):
        walker.walk(1, x0=np.zeros(3))
    with pytest.raises(ParameterError, match="`push.step`=0"):
        PushParams(step=0)
    with pytest.raises(ParameterError, match="`rtol`=-1"):
        SimOptions(rtol=-1)


def test_config_files(tmp_path):
    good = tmp_path / "walk.toml"
    good.write_text("steps = 2\n[gains]\nF0 = 1500.0\n[push]\ntorque = 100.0\n[options]\npinned = true\n")
    cfg = load_config(good)
    assert cfg["steps"] == 2 and cfg["gains"].F0 == 1500 and cfg["push"].torque == 100 and cfg["options"].pinned
    bad = tmp_path / "bad.toml"
    bad.write_text("[gains]\nlambda = 3\n")
    with pytest.raises(ConfigError, match=r"unknown key\(s\) \['lambda'\] in \[gains\]"):
        load_config(bad)
    bad.write_text("[controler]\neta = 3\n")
    with pytest.raises(ConfigError, match=r"unknown key\(s\) \['controler'\]"):
        load_config(bad)


def test_config_controller_table(tmp_path):
    path = tmp_path / "walk.toml"
    path.write_text("steps = 2\n[controller]\nrobust_gain = 'coupled'\ntorso_acceleration = 'measured'\n")
    cfg = load_config(path)
    assert (cfg["controller"].robust_gain, cfg["controller"].torso_acceleration) == ("coupled", "measured")
    for text, error, pattern in (
            ("[controller]\ntorso_acceleration = 'imu'\n", ParameterError,
             r"\[controller\] of .*`torso_acceleration`='imu' must be one of \['model', 'measured'\]"),
            ("[controller]\nrobust_gain = 2\n", ConfigError, r"\[controller\] of .*`robust_gain`"),
            ("[controller]\neta = 3\n", ConfigError, r"unknown key\(s\) \['eta'\] in \[controller\]")):
        path.write_text(text)
        with pytest.raises(error, match=pattern):
            load_config(path)


def test_simulate_function_defaults_walk():
    r = simulate(2)
    assert r.success and r.meta["gains"]["lam_a"] == [35.0, 7.0, 7.0, 7.0]


@pytest.mark.slow
def test_default_walk_completes_120_steps():
    r = simulate()
    assert r.status == "completed", r.message
    assert r.steps_completed == 120
    s = r.summary()
    assert 4.5 < s["mean_torso_angle_deg"] < 6.0
    assert s["min_grf_vertical_N"] > 0


@pytest.fixture(scope="module")
def cvodes_walk6(cvodes_walker):
    return cvodes_walker.walk(6)


def test_compiled_and_cvodes_paths_agree(walk6, cvodes_walk6):
    a, b = walk6, cvodes_walk6
    assert a.meta["method"] == "compiled" and b.meta["method"] == "cvodes"
    err = np.max(np.abs(a.steps.touchdown_time - b.steps.touchdown_time))
    print(f"compiled vs cvodes: touchdown times differ by {err:.2e} s over 6 steps")
    assert err < 1e-6, f"touchdown times of the two paths differ by {err:.2e} s"
    np.testing.assert_allclose(a.steps.impulse, b.steps.impulse, rtol=1e-5)
    np.testing.assert_allclose(a.steps.trailing_foot_velocity, b.steps.trailing_foot_velocity, atol=1e-6)
    np.testing.assert_allclose(a.stance_x[-1], b.stance_x[-1], atol=1e-6)
    sa, sb = a.summary(), b.summary()
    for key in ("mean_torso_angle_deg", "peak_grf_vertical_N", "min_grf_vertical_N", "required_friction"):
        assert sa[key] == pytest.approx(sb[key], rel=1e-4), key


def test_compiled_path_falls_back_without_a_compiler(monkeypatch, cvodes_walk6):
    monkeypatch.setenv("WORKBENCH_CC", "/nonexistent/cc")
    monkeypatch.setenv("WORKBENCH_CACHE_DIR", "/nonexistent/cache")
    w = Walker()
    with pytest.warns(CompiledWalkFallback, match="using CVODES instead"):
        r = w.walk(2)
    assert r.success and r.meta["method"] == "cvodes"
    np.testing.assert_allclose(r.steps.touchdown_time, cvodes_walk6.steps.touchdown_time[:2], atol=1e-12)


def test_method_is_validated():
    with pytest.raises(ParameterError, match="`method`='rk4' must be one of"):
        SimOptions(method="rk4")


def test_coupled_robust_gain_runs_the_same_on_both_paths():
    gains = SurfaceGains.paper(F0=1500.0)
    coupled = ControllerOptions(robust_gain="coupled")
    a = Walker(controller=coupled).walk(3, gains)
    b = Walker(options=SimOptions(method="cvodes"), controller=coupled).walk(3, gains)
    assert a.meta["method"] == "compiled" and a.meta["robust_gain"] == "coupled"
    assert simulate(1, gains, controller=coupled).meta["robust_gain"] == "coupled"
    with pytest.raises(ParameterError, match="`controller` must be a ControllerOptions, got a str"):
        Walker(controller="coupled")
    assert a.success and b.success, (a.message, b.message)
    np.testing.assert_allclose(a.steps.touchdown_time, b.steps.touchdown_time, atol=1e-6)
    np.testing.assert_allclose(np.abs(a.tau).max(axis=0), np.abs(b.tau).max(axis=0), rtol=1e-3)


@pytest.mark.parametrize("method", ["compiled", "cvodes"])
def test_progress_reports_are_one_shape(method):
    """Every engine reports through ``core.progress``: one Progress argument (print works), with steps done."""
    from workbench.core.progress import Progress

    seen = []
    r = Walker(options=SimOptions(method=method)).walk(3, progress=seen.append)
    assert r.success and seen and all(isinstance(p, Progress) for p in seen)
    assert seen[-1].done == 3 and seen[-1].total == 3 and str(seen[-1]) == seen[-1].message


def test_walk_options_are_per_walk(walker):
    """A walk's options are the walk's: the same Walker walks pinned and not, without being rebuilt."""
    from workbench.model.control import SurfaceGains

    w = walker
    gains, push = SurfaceGains.paper(F0=1500.0), PushParams()
    free = w.walk(6, gains, push)
    held = w.walk(6, gains, push, options=SimOptions(pinned=True))
    assert free.status == "lift_off" and held.status != "lift_off", (free.message, held.message)
    assert held.meta["options"]["pinned"] and not free.meta["options"]["pinned"]
