"""The compiled hybrid walk against an independent reference (scipy Radau on the casadi closed loop) and its
statuses, samples and records."""

from __future__ import annotations

import shutil

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from workbench.codegen.cache import default_cache_dir
from workbench.core.errors import ParameterError
from workbench.core.layout import COUNTS, FLOATING, STATS
from workbench.model.biped import Biped
from workbench.model.closed_loop import closed_loop_expressions, closed_loop_function, guard_function
from workbench.model.control import SurfaceGains
from workbench.walk.compiled.fastwalk import STATUS, FastWalk, FastWalkUnavailable
from workbench.walk.options import DriverOptions, PushParams, SimOptions

pytestmark = [pytest.mark.codegen,
              pytest.mark.skipif(shutil.which("gcc") is None and shutil.which("cc") is None,
                                 reason="needs a C compiler")]

NOMINAL = SurfaceGains.paper()
ROBUST = SurfaceGains.paper(F0=1500.0)
NO_SAMPLES = DriverOptions(samples=False)
PINNED = SimOptions(pinned=True)


def x_of(r):
    """The sampled states [q, dq] of a walk."""
    return np.hstack([r.q, r.dq])


def pre(r):
    return np.hstack([r.steps.q_minus, r.steps.dq_minus])


def post(r):
    return np.hstack([r.steps.q_plus, r.steps.dq_plus])


def step_start(r):
    return r.steps.touchdown_time - r.steps.step_time


@pytest.fixture(scope="module")
def cache():
    """The shared build cache, keyed by the sources, compiler and flags: this library is built once for all the
    tests (the cold build into an empty folder: tests/bench/test_bench.py::test_fastwalk_cold_compile_time, -m slow;
    cold builds of smaller libraries: tests/codegen)."""
    return default_cache_dir()


@pytest.fixture(scope="module")
def fw(biped, controller, cache) -> FastWalk:
    return FastWalk(biped, controller, cache_dir=cache)


def reference_walk(plant, controller, gains, steps, push=None, rtol=1e-10, atol=1e-12):
    """Touchdown times of an independent integration: scipy's Radau (rtol 1e-10) on ``closed_loop`` with the same
    hybrid semantics (breakpoints at T and at the push's ends; touchdown = height crossing zero going down with the
    foot ahead, a crossing behind it is a scuff; no stop conditions, as with ``pinned``)."""
    cl = closed_loop_function(plant, controller)
    t, x, c = ca.SX.sym("t"), ca.SX.sym("x", 10), ca.SX.sym("c")
    xdot = cl(t=t, x=x, gains=ca.DM(gains.as_vector()), torso_couple=c)["xdot"]
    fun = ca.Function("f", [t, x, c], [xdot])
    jac = ca.Function("j", [t, x, c], [ca.jacobian(xdot, x)])
    guard = guard_function(plant)
    T = controller.gait.step_time
    q, dq, _ = controller.gait.reference(0.0)
    y = np.r_[np.ravel(np.array(q)), np.ravel(np.array(dq))].astype(float)
    mag, dur, pstep, off = (push.torque, push.duration, push.step, push.start) if push else (0,) * 4

    def height(tt, yy):
        return float(guard(x=yy)["height"])

    down = lambda tt, yy: height(tt, yy)  # noqa: E731
    down.terminal, down.direction = True, -1
    up = lambda tt, yy: height(tt, yy)  # noqa: E731
    up.terminal, up.direction = True, 1
    t0, touchdowns = 0.0, []
    for k in range(1, steps + 1):
        pushed = bool(mag) and k == pstep
        bps = sorted({b for b in [T, 2 * T] + ([off, off + dur] if pushed else []) if b > 0})
        ts, armed = 0.0, True
        while True:
            later = [b for b in bps if b > ts]
            if not later:
                return np.array(touchdowns)
            couple = mag if (pushed and off <= ts < off + dur) else 0.0
            sol = solve_ivp(lambda tt, yy, c=couple: np.ravel(np.array(fun(tt, yy, c))), (ts, later[0]), y,
                            method="Radau",
                            rtol=rtol, atol=atol, jac=lambda tt, yy, c=couple: np.array(jac(tt, yy, c)),
                            events=down if armed else up)
            if sol.status != 1:
                ts, y = later[0], sol.y[:, -1]
                continue
            te, ye = sol.t_events[0][0], sol.y_events[0][0]
            if armed and float(guard(x=ye)["ahead"]) > 0:
                touchdowns.append(t0 + te)
                qp, dqp, _ = plant.impact(ye[:5], ye[5:])
                y = np.r_[np.ravel(np.array(qp)), np.ravel(np.array(dqp))].astype(float)
                t0 += te
                break
            ts, y, armed = te, ye, not armed  # a scuff (or the foot back above the ground)
    return np.array(touchdowns)


def _compare(fast, ref, what):
    n = len(ref)
    assert len(fast) >= n, f"{what}: the fast walk made {len(fast)} touchdowns, the reference {n}"
    err = np.abs(fast[:n] - ref)
    k = int(np.argmax(err))
    assert err[k] < 1e-6, f"{what}: touchdown {k + 1} at {fast[k]:.9f} s vs reference {ref[k]:.9f} s ({err[k]:.2e} s)"
    return err


# --- the compiled functions --------------------------------------------------------------------------------------

def test_compiled_functions_match_casadi(fw, biped, controller, rng):
    cl = closed_loop_function(biped, controller)
    th = fw.theta
    guard = guard_function(biped)
    ref, refd, rhs, out, evt, imp, jac = (fw.external(n) for n in ("ref", "refd", "rhs", "out", "evt", "impact",
                                                                     "jac"))
    g = ROBUST.as_vector()
    for _ in range(5):
        t = rng.uniform(0, 0.9)
        x = np.r_[controller.gait.reference(t=min(t, 0.45))["q_d"].full().ravel() + rng.normal(0, 0.05, 5),
                  rng.normal(0, 1, 5)]
        c = rng.normal(0, 300)
        xdot, tau, s, grf, _ = (np.ravel(np.array(v)) for v in cl(t, x, g, c))
        r = ref(t)
        np.testing.assert_array_equal(np.ravel(np.array(r)), np.ravel(np.array(refd(t=t)["r"])))
        np.testing.assert_allclose(np.ravel(np.array(rhs(x, r, g, c, th))), xdot, rtol=1e-12, atol=1e-9,
                                   err_msg="rhs")
        for got, want, name in zip(out(x, r, g, c, th), (tau, s, grf), ("tau", "s", "grf")):
            np.testing.assert_allclose(np.ravel(np.array(got)), want, rtol=1e-12, atol=1e-9, err_msg=name)
        height, ahead, descent = (float(v) for v in guard(x))
        ev = np.ravel(np.array(evt(x, r, g, c, th)))
        np.testing.assert_allclose(ev[[0, 1, 3, 4]], [height, ahead, grf[1], descent], rtol=1e-12, atol=1e-12)
        # the fused base-point function against finite differences (the oracle) and the separate functions
        rdot = refd(t=t)["rdot"]
        xd, jab, ft, ev2, sigma, dsigma = (np.array(v) for v in jac(x, r, rdot, g, c, th))
        # the same expressions, each compiled with FMA contraction (fastwalk_model.FLAGS): equal to rounding
        np.testing.assert_allclose(xd.ravel(), np.ravel(np.array(rhs(x, r, g, c, th))), rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(ev2.ravel(), ev, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(sigma.ravel(), np.abs(s) - ROBUST.phi, rtol=1e-12, atol=1e-12)
        e = 1e-6

        def rhs_np(xx, rr, c=c):
            return np.array(rhs(xx, rr, g, c, th)).ravel()

        fd_x = np.column_stack([(rhs_np(x + e * np.eye(10)[i], r) - rhs_np(x - e * np.eye(10)[i], r))[5:] / (2 * e)
                                for i in range(10)])
        np.testing.assert_allclose(jab, fd_x, rtol=1e-5, atol=1e-3, err_msg="jab vs finite differences")
        fd_t = (rhs_np(x, ref(t + e)) - rhs_np(x, ref(t - e)))[5:] / (2 * e)
        np.testing.assert_allclose(ft.ravel(), fd_t, rtol=1e-5, atol=1e-3, err_msg="ft vs finite differences")
        qp, dqp, impulse = biped.impact(x[:5], x[5:])
        xp, ip = imp(x, th)
        # the library's parameters are run-time inputs, so its constants are not folded at build as Biped's are:
        # the impact's 7x7 solves round differently, by a few 1e-12
        np.testing.assert_allclose(np.ravel(np.array(xp)), np.r_[np.ravel(np.array(qp)), np.ravel(np.array(dqp))],
                                   rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(np.ravel(np.array(ip)), np.ravel(np.array(impulse)), rtol=1e-10, atol=1e-10)


def test_library_is_cached_and_reused(fw, biped, controller, cache):
    again = FastWalk(biped, controller, cache_dir=cache)
    assert again.path == fw.path and not again.built and again.compile_time == 0.0
    a = again.walk(NOMINAL, 2, driver=NO_SAMPLES)
    b = again.walk(SurfaceGains(eta=60.0), 2, driver=NO_SAMPLES)  # gains are runtime inputs: no rebuild
    assert a.status == b.status == "completed"
    assert abs(a.steps.touchdown_time[1] - b.steps.touchdown_time[1]) > 1e-6, "changing eta did not change the walk"


def test_missing_compiler_raises(biped, controller, tmp_path):
    with pytest.raises(FastWalkUnavailable, match="cannot be built.*no-such-compiler-xyz"):
        FastWalk(biped, controller, cache_dir=tmp_path, compiler="no-such-compiler-xyz")


# --- accuracy against the reference ------------------------------------------------------------------------------

def test_touchdown_times_match_reference_nominal(fw, biped, controller):
    ref = reference_walk(biped, controller, NOMINAL, 3)
    r = fw.walk(NOMINAL, 3, driver=NO_SAMPLES)
    assert r.status == "completed", r.message
    _compare(r.steps.touchdown_time, ref, "nominal walk")


def test_touchdown_times_match_reference_push(fw, biped, controller):
    push = PushParams(torque=300.0, duration=0.02, step=2, start=0.10)
    ref = reference_walk(biped, controller, ROBUST, 3, push=push)
    r = fw.walk(ROBUST, 3, push=push, options=PINNED, driver=NO_SAMPLES)
    assert r.status == "completed", r.message
    _compare(r.steps.touchdown_time, ref, "push walk, F0 = 1500")


def test_impact_times_converge_under_tolerance_refinement(fw):
    tight = fw.walk(ROBUST, 4, options=SimOptions(rtol=1e-11, atol=1e-11), driver=NO_SAMPLES).steps.touchdown_time
    errs = []
    for tol in (1e-5, 1e-6, 1e-7, 1e-8, 1e-9):
        td = fw.walk(ROBUST, 4, options=SimOptions(rtol=tol, atol=tol), driver=NO_SAMPLES).steps.touchdown_time
        errs.append(np.abs(td - tight).max())
    errs = np.array(errs)
    assert np.all(np.diff(np.log10(errs)) < -0.5), f"touchdown errors do not shrink with the tolerance: {errs}"
    assert errs[-1] < 1e-9, errs


# --- statuses ----------------------------------------------------------------------------------------------------

def test_completed_walk_records(fw, biped):
    r = fw.walk(NOMINAL, 4)
    assert r.status == "completed" and r.success and r.engine["status_code"] == 0, r.message
    assert r.steps_completed == 4 and list(np.unique(r.step)) == [1, 2, 3, 4]
    np.testing.assert_allclose(step_start(r)[1:], r.steps.touchdown_time[:-1], atol=1e-15)
    x_pre = pre(r)
    for k in range(4):
        p, _ = biped.swing_foot(x_pre[k, :5], x_pre[k, 5:])
        assert abs(float(p[1])) < 1e-10, f"step {k + 1}: swing foot height {float(p[1]):.2e} m at touchdown"
        assert abs(float(p[0]) - r.steps.step_length[k]) < 1e-12
        assert 0.3 < r.steps.step_length[k] < 0.6, f"step {k + 1}: step length {r.steps.step_length[k]}"
        assert r.steps.impulse[k, 1] > 0, f"step {k + 1}: vertical impulse {r.steps.impulse[k, 1]} <= 0"
    np.testing.assert_allclose(r.engine["x_end"], post(r)[-1])


def test_samples_layout(fw):
    """Samples on the walk options' grids (every chunk / samples_per_chunk s, impact_window / samples_per_chunk
    over the first impact_window of each step), the touchdown (pre-impact) and the next step's post-impact start."""
    opt = SimOptions(chunk=0.05, samples_per_chunk=50, impact_window=0.005)
    dt, dt_fine = 1e-3, 1e-4
    r = fw.walk(NOMINAL, 3, options=opt)
    t, ts, step, kind, x = r.t, r.t_step, r.step, r.engine["kind"], x_of(r)
    assert np.all(np.diff(t) >= 0), "samples are not in time order"
    for k in (1, 2, 3):
        m = step == k
        grid = ts[m & (kind == 0)]
        np.testing.assert_allclose(grid, dt * np.arange(grid.size), atol=1e-12, err_msg=f"step {k} grid")
        fine = ts[m & (kind == 1)]
        assert fine.size == 50 - 5 and fine.max() <= 5e-3 + 1e-12, f"step {k}: fine grid {fine}"
        np.testing.assert_allclose(np.diff(fine)[np.diff(fine) < 1.5 * dt_fine], dt_fine, atol=1e-12)
        td = np.nonzero(m & (kind == 2))[0]
        assert td.size == 1, f"step {k}: {td.size} touchdown samples"
        np.testing.assert_allclose(x[td[0]], pre(r)[k - 1], atol=0)
        assert t[td[0]] == r.steps.touchdown_time[k - 1]
        first = np.nonzero(m)[0][0]
        assert ts[first] == 0.0
        if k > 1:
            np.testing.assert_allclose(x[first], post(r)[k - 2], atol=0)
    np.testing.assert_allclose(t, np.r_[0.0, r.steps.touchdown_time][step - 1] + ts, atol=1e-12)
    assert x.shape == (t.size, 10) and r.tau.shape == (t.size, 4) and r.grf.shape == (t.size, 2)
    assert np.abs(r.s[(ts > 0.3) & (kind == 0)]).max() < 1e-2, "the walk is not sliding inside the layer"


@pytest.mark.parametrize("mismatch", [1.0, 1.1])
def test_outputs_on_demand_are_the_laws_at_the_samples(fw, biped, controller, cache, mismatch):
    """tau, s and grf are computed when first read, in one pass over the samples: the law's outputs at each
    sample's step time, state and couple (casadi's own closed loop evaluated here, for a plant equal to the model
    and one 10 % heavier and longer); a walk never read for them never computes them."""
    import pickle

    from workbench.model.params import BipedParams
    from workbench.walk.compiled.fastwalk import SampleOutputs

    plant = Biped(BipedParams.from_vector(biped.params.as_vector() * mismatch))
    engine = fw if mismatch == 1.0 else FastWalk(plant, controller, cache_dir=cache)
    # a push whose ends fall between samples, so each sample's couple is the series' couple
    push = PushParams(torque=150.0, start=0.1003, duration=0.0201, step=2)
    r = engine.walk(ROBUST, 4, push=push, options=PINNED)
    assert r.status == "completed", r.message
    assert isinstance(r.__dict__["_tau"], SampleOutputs) and r.engine["stats"]["outputs"] == 0
    tau, s, grf = r.tau, r.s, r.grf
    assert r.engine["stats"]["outputs"] == r.t.size and r.tau is tau, "computed once, on the first read"
    assert np.abs(r.couple).max() == 150.0
    cl = closed_loop_function(plant, controller)
    g = ROBUST.as_vector()
    for i in range(0, r.t.size, 7):
        _, want_tau, want_s, want_grf, _ = (np.ravel(np.array(v)) for v in cl(r.t_step[i], x_of(r)[i], g,
                                                                                 r.couple[i]))
        np.testing.assert_allclose(tau[i], want_tau, rtol=1e-10, atol=1e-8, err_msg=f"tau at sample {i}")
        np.testing.assert_allclose(s[i], want_s, rtol=1e-10, atol=1e-10, err_msg=f"s at sample {i}")
        np.testing.assert_allclose(grf[i], want_grf, rtol=1e-10, atol=1e-8, err_msg=f"grf at sample {i}")
    # the trailing foot's velocity after each impact: on demand too, the plant's impact map at the pre-impact states
    assert type(r.steps.__dict__["_trailing_foot_velocity"]).__name__ == "_TrailingVelocity"
    dqc = np.array(plant.impact_map(q=r.steps.q_minus.T, dq=r.steps.dq_minus.T)["dqc_plus"]).T
    np.testing.assert_allclose(r.steps.trailing_foot_velocity, FLOATING.part(dqc, "foot"), rtol=1e-10, atol=1e-12)
    again = pickle.loads(pickle.dumps(engine.walk(ROBUST, 4, push=push, options=PINNED)))  # pickling resolves first
    for name in ("tau", "s", "grf"):
        np.testing.assert_array_equal(getattr(again, name), getattr(r, name), err_msg=name)
    np.testing.assert_array_equal(again.steps.trailing_foot_velocity, r.steps.trailing_foot_velocity)
    # a value assigned before the first read is kept when the others are computed
    fresh, mine = engine.walk(ROBUST, 2), np.zeros((2, 4))
    fresh.tau = mine
    assert fresh.s.shape == (fresh.t.size, 4) and fresh.tau is mine
    # walk_many's figures read the outputs: computed, and counted, per walk
    batch = engine.walk_many(ROBUST, 2, driver=DriverOptions(samples=True))
    assert batch.stats[0, STATS.index("outputs")] == batch.counts[0, COUNTS.index("samples")] > 0


def test_scuffs_are_recorded_not_impacts(fw):
    r = fw.walk(NOMINAL, 3)
    assert r.status == "completed"
    assert r.scuffs, "the paper's walk scuffs right after each impact"
    assert all(s["depth"] >= 0 and s["t_step"] < 0.1 for s in r.scuffs), r.scuffs
    assert np.all(r.engine["scuff_ahead"] <= 0), "a scuff is behind the stance foot"


def test_fell_returns_data(fw, biped):
    r = fw.walk(NOMINAL, 10, push=PushParams(torque=700.0, step=2), options=PINNED)
    assert r.status == "fell" and r.detail == "hip" and not r.success, r.message
    assert "below min_hip_height = 0.5 m" in r.message
    assert r.t.size and r.t[-1] == pytest.approx(r.engine["t_end"]) and r.engine["kind"][-1] == 3
    x_end = r.engine["x_end"]
    p, _ = biped.hip(x_end[:5], x_end[5:])
    assert abs(float(p[1]) - 0.5) < 1e-9, f"hip height {float(p[1])} at the located fall"


def test_lift_off_unless_pinned(fw):
    push = PushParams(torque=700.0, step=2)
    r = fw.walk(ROBUST, 10, push=push)
    assert r.status == "lift_off", r.message
    value = r.engine["detail_value"]
    assert abs(value) < 1e-3, f"the lift-off is not located at grf_y = 0 ({value} N)"
    assert r.engine["step_end"] == 2 and r.engine["t_step_end"] >= 0.10
    pinned = fw.walk(ROBUST, 10, push=push, options=PINNED)
    assert pinned.status != "lift_off"


def test_no_touchdown_and_early_touchdown(fw):
    r = fw.walk(NOMINAL, 3, options=SimOptions(max_step_time_factor=0.3 / 0.45))
    assert r.status == "no_touchdown" and r.engine["t_step_end"] == pytest.approx(0.3), r.message
    assert r.engine["step_end"] == 1
    r = fw.walk(NOMINAL, 3, options=SimOptions(min_step_time=0.46))
    assert r.status == "early_touchdown" and r.engine["step_end"] == 1, r.message
    assert r.steps.touchdown_time.size == 1 and r.steps.touchdown_time[0] < 0.46


def test_diverged(fw, controller):
    x0 = fw.x_reference.copy()
    x0[7] = np.nan  # refused by walk (WalkEngine.check_inputs): the driver's own NaN check, called directly
    opts = {k: v for k, v in fw.walk(NOMINAL, 1).engine["options"].items() if k != "push"}
    r = fw._execute(x0, NOMINAL.as_vector(), np.zeros((3, 4)), fw.theta, opts, 3)
    assert r["status"] == "diverged" and r["detail"] == "nan", r["message"]
    r = fw.walk(NOMINAL, 3, driver=DriverOptions(max_steps=5))
    assert r.status == "diverged" and r.detail == "max_steps", r.message
    assert set(STATUS) == {"completed", "fell", "lift_off", "no_touchdown", "early_touchdown", "diverged", "tripped"}


def test_push_window(fw):
    """The push acts only while t_step is in [start, start + duration) of its own step: a window that would run
    past the touchdown ends with the step (as in the CVODES engine), and a push starting after the touchdown never
    acts."""
    late = fw.walk(NOMINAL, 3, push=PushParams(torque=200.0, duration=0.05, step=2, start=0.44))
    base0 = fw.walk(NOMINAL, 3)
    assert late.steps.step_time[1] < 0.49, "the test needs the push to outlast step 2"
    assert np.abs(pre(late)[1] - pre(base0)[1]).max() > 1e-4, "the late push did not act in step 2"
    never = fw.walk(NOMINAL, 3, push=PushParams(torque=200.0, duration=0.05, step=2, start=0.6))
    np.testing.assert_allclose(never.steps.touchdown_time, base0.steps.touchdown_time, atol=1e-9,
                               err_msg="a push starting after its step's touchdown acted")
    # step 3 is unpushed: the same as a fresh walk from step 3's start state
    restart = fw.walk(NOMINAL, 1, x0=post(late)[1])
    np.testing.assert_allclose(late.steps.step_time[2], restart.steps.step_time[0], atol=1e-9,
                               err_msg="the push leaked into step 3")
    base = fw.walk(NOMINAL, 3)
    pushed = fw.walk(NOMINAL, 3, push=PushParams(torque=20.0, duration=0.02, step=2, start=0.1))
    t0 = step_start(base)[1]
    before = base.t <= t0 + 0.1
    n = int(before.sum())
    # before the push the walks agree to the tolerance (the push's breakpoints only change the step sequence)
    np.testing.assert_allclose(x_of(base)[:n], x_of(pushed)[:n], atol=1e-6)
    assert np.abs(x_of(base)[n + 30] - x_of(pushed)[n + 30]).max() > 1e-3, "the push did not act"
    on = pushed.couple != 0
    assert set(np.unique(pushed.step[on])) == {2} and pushed.t_step[on].min() >= 0.1


def test_walk_refuses_bad_inputs(fw):
    with pytest.raises(ParameterError, match="`gains`.*must be a SurfaceGains"):
        fw.walk(NOMINAL.as_vector(), 2)
    with pytest.raises(ParameterError, match="`push` must be a .*PushParams"):
        fw.walk(NOMINAL, 2, push={"torque": 1.0})
    with pytest.raises(ParameterError, match="`steps`=0"):
        fw.walk(NOMINAL, 0)
    with pytest.raises(ParameterError, match=r"`x0` must be 10 finite numbers .*got shape \(3,\)"):
        fw.walk(NOMINAL, 1, x0=[1, 2, 3])
    with pytest.raises(ParameterError, match="`x0` must be 10 finite numbers"):
        fw.walk(NOMINAL, 1, x0=np.full(10, np.nan))
    with pytest.raises(ParameterError, match="`driver` of the compiled engine must be a DriverOptions"):
        fw.walk(NOMINAL, 1, driver={"samples": False})


def test_disturbance_table_follows_the_layout():
    from workbench.walk.options import as_disturbance, disturbance_table

    table = disturbance_table(as_disturbance(PushParams()), 5)
    np.testing.assert_array_equal(table[3], [700.0, 0.10, 0.02, 0.0])
    assert not table[[0, 1, 2, 4]].any()
    assert not disturbance_table(as_disturbance(None), 3).any()


def test_scuff_from_the_start_does_not_depend_on_rounding(fw, biped):
    """A new swing foot exactly on the ground or a rounding below it is armed the same way: nudging the start state
    so the height is +-1e-12 m gives the same scuffs and touchdowns."""
    from workbench.model.closed_loop import guard_function

    base = fw.walk(NOMINAL, 3, driver=NO_SAMPLES)
    x0 = post(base)[0]
    guard = guard_function(biped)
    walks = []
    for target in (1e-12, -1e-12):
        x = x0.copy()
        for _ in range(3):  # move the stance knee so that the swing-foot height is `target`
            h = float(guard(x=x)["height"])
            e = 1e-7
            xe = x.copy()
            xe[0] += e
            x[0] -= (h - target) / ((float(guard(x=xe)["height"]) - h) / e)
        assert abs(float(guard(x=x)["height"]) - target) < 1e-14
        walks.append(fw.walk(NOMINAL, 2, x0=x, driver=NO_SAMPLES))
    a, b = walks
    assert len(a.scuffs) == len(b.scuffs), (a.scuffs, b.scuffs)
    np.testing.assert_allclose(a.steps.touchdown_time, b.steps.touchdown_time, atol=1e-9)


# --- long checks -------------------------------------------------------------------------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("case", ["nominal", "push"])
def test_120_steps_match_reference(fw, biped, controller, case):
    if case == "nominal":
        gains, push, opt = NOMINAL, None, SimOptions()
    else:
        gains, push, opt = ROBUST, PushParams(torque=300.0, duration=0.02, step=4, start=0.10), PINNED
    r = fw.walk(gains, 120, push=push, options=opt, driver=NO_SAMPLES)
    assert r.status == "completed", r.message
    ref = reference_walk(biped, controller, gains, 120, push=push)
    err = _compare(r.steps.touchdown_time, ref, f"120 steps, {case}")
    print(f"\n{case}: max |touchdown - reference| over 120 steps = {err.max():.3e} s; wall {r.wall_time_s:.4f} s")


# --- against the simulator's CVODES walk (workbench.walk.walker) ----------------------------------------------------

@pytest.mark.parametrize("F0", [0.0, 1500.0])
def test_touchdown_times_agree_with_cvodes(walker, cache, F0):
    fwk = FastWalk(walker.plant, walker.controller, cache_dir=cache)
    gains = SurfaceGains.paper(F0=F0)
    ref = walker.walk(6, gains)
    out = fwk.walk(gains, 6)
    assert out.status == "completed" == ref.status, out.message
    err = np.max(np.abs(out.steps.touchdown_time - ref.steps.touchdown_time))
    assert err < 1e-6, f"compiled walk touchdown times differ from CVODES by {err:.2e} s (F0={F0})"
    np.testing.assert_allclose(out.steps.impulse, ref.steps.impulse, rtol=1e-5, atol=1e-6)


def test_push_walk_agrees_with_cvodes_until_the_fall(cache, pinned_walker):
    pinned = pinned_walker
    fwp = FastWalk(pinned.plant, pinned.controller, cache_dir=cache)
    gains, push = SurfaceGains.paper(F0=1500.0), PushParams()
    ref = pinned.walk(8, gains, push)
    out = fwp.walk(gains, 8, push=push, options=PINNED)
    assert ref.status == "fell", ref.message
    assert out.status == "fell", out.message
    n = len(ref.steps)
    err = np.max(np.abs(out.steps.touchdown_time[:n] - ref.steps.touchdown_time))
    assert err < 1e-6, f"push walk: touchdown times differ by {err:.2e} s"


@pytest.mark.slow
def test_bench_quick_writes_figures(tmp_path):
    from workbench.bench import bench

    res = bench(tmp_path / "bench.json", quick=True, progress=None)
    assert (tmp_path / "bench.json").exists()
    assert res["walk"]["nominal"]["compiled_status"] == "completed"
    assert res["walk"]["nominal"]["max_touchdown_time_difference_s"] < 1e-6
    assert res["throughput"]["agrees_with_walk"] and set(res["throughput"]["processes"]) == {1, 2}
    assert res["walk"]["F0_1500"]["long_walk"]["stats"]["accepted"] > 0


def test_couple_free_variants_and_model_mismatch(fw, biped, controller, rng):
    """The couple-free functions (used whenever the couple is zero) equal the general ones at c = 0, for the plant
    equal to the model and for any plant (``_p``); a plant that differs from the controller's model keeps the
    plant's own forward dynamics (no model-equality shortcut), and the ``_p`` functions give the plain ones' values
    when the two halves of theta are equal."""
    import dataclasses

    import workbench as wb
    from workbench.walk.compiled.fastwalk import theta_vector

    g = ROBUST.as_vector()
    ref, refd = fw.external("ref"), fw.external("refd")
    fields = [f.name for f in dataclasses.fields(biped.params)
              if isinstance(getattr(biped.params, f.name), float)]
    other_params = dataclasses.replace(biped.params, **{fields[0]: 1.1 * getattr(biped.params, fields[0])})
    same, mixed = fw.theta, theta_vector(other_params, biped.params)
    for _ in range(3):
        t = rng.uniform(0, 0.9)
        x = np.r_[controller.gait.reference(t=min(t, 0.45))["q_d"].full().ravel() + rng.normal(0, 0.05, 5),
                  rng.normal(0, 1, 5)]
        r, rdot = refd(t)
        for name, args in (("rhs", (x, r, g, 0.0)), ("out", (x, r, g, 0.0)), ("evt", (x, r, g, 0.0)),
                           ("jac", (x, r, rdot, g, 0.0))):
            for family, theta in (("", same), ("_p", mixed), ("_p", same)):
                got = fw.external(name + "0" + family)(*args, theta)
                want = fw.external(name + family)(*args, theta)
                got, want = (got, want) if isinstance(got, tuple) else ((got,), (want,))
                for a, b in zip(got, want):
                    np.testing.assert_allclose(np.array(a), np.array(b), rtol=1e-11, atol=1e-9, err_msg=name)
            got, want = fw.external(name + "_p")(*args, same), fw.external(name)(*args, same)
            got, want = (got, want) if isinstance(got, tuple) else ((got,), (want,))
            for a, b in zip(got, want):
                np.testing.assert_allclose(np.array(a), np.array(b), rtol=1e-9, atol=1e-7, err_msg=name + " _p")
    other = wb.Biped(other_params)
    cl = closed_loop_function(other, controller)
    xs, rs, gs, cs = ca.SX.sym("x", 10), ca.SX.sym("r", 15), ca.SX.sym("g", g.size), ca.SX.sym("c")
    f = ca.Function("f", [xs, rs, gs, cs], [closed_loop_expressions(other, controller, xs, rs, gs, cs)[0]])
    t = 0.2
    x = np.r_[controller.gait.reference(t=t)["q_d"].full().ravel() + 0.01, np.zeros(5)]
    want = np.ravel(np.array(cl(t=t, x=x, gains=g, torso_couple=5.0)["xdot"]))
    np.testing.assert_allclose(np.ravel(np.array(f(x, ref(t), g, 5.0))), want, rtol=1e-11, atol=1e-9)
    # the run-time library's general function on that plant: the same loop
    np.testing.assert_allclose(np.ravel(np.array(fw.external("rhs_p")(x, ref(t), g, 5.0, mixed))), want,
                               rtol=1e-11, atol=1e-9)


# --- the batch API (walk_many) -----------------------------------------------------------------------------------

def _batch_cases():
    """Pushes of both signs and sizes (point foot and pinned): completed, lift_off, fell, tripped, ... walks."""
    from dataclasses import replace

    pushes = [None] + [replace(PushParams(), torque=t, step=2) for t in (-700.0, -250.0, 150.0, 400.0, 700.0)]
    return pushes


@pytest.mark.parametrize("pinned", [False, True])
def test_walk_many_gives_the_single_walks_verdicts(fw, pinned):
    """walk_many runs the same driver on the same inputs as walk: the same statuses, details, touchdown times and
    end states (bit for bit), with one or two worker threads, with and without samples; the sampled extremes equal
    those of the WalkResult."""
    pushes = _batch_cases()
    opt = SimOptions(pinned=pinned)
    gains = [ROBUST, NOMINAL] * 3
    singles = [fw.walk(g, 4, push=p, options=opt) for g, p in zip(gains, pushes)]
    assert len({r.status for r in singles}) >= 2, [r.status for r in singles]
    for workers, driver in ((1, None), (2, None), (2, DriverOptions(samples=True))):
        batch = fw.walk_many(gains, 4, push=pushes, options=opt, driver=driver, workers=workers)
        assert len(batch) == len(pushes)
        for i, r in enumerate(singles):
            m = r.steps_completed
            assert (batch.status[i], batch.detail[i]) == (r.status, r.detail), (i, workers, r.message)
            assert batch.steps_completed[i] == m
            np.testing.assert_array_equal(batch.touchdown_time[i, :m], r.steps.touchdown_time)
            assert np.isnan(batch.touchdown_time[i, m:]).all()
            np.testing.assert_array_equal(batch.x_end[i], r.engine["x_end"])
            assert batch.row(i)["message"] == r.message
            if driver is None:
                assert np.isnan(batch.min_grf_y[i]) and np.isnan(batch.peak_tau[i]).all()
            else:
                assert batch.min_grf_y[i] == r.grf[:, 1].min()
                np.testing.assert_array_equal(batch.peak_tau[i], np.abs(r.tau).max(axis=0))
                assert batch.max_abs_torso[i] == np.abs(r.q[:, 4]).max()


@pytest.mark.parametrize("samples", [False, True])
def test_walk_many_rows_hold_the_walk_results_figures(fw, samples):
    """WalkBatch.record reads from the driver's buffers what the walk's WalkResult gives: the step records, the end,
    how WalkResult.push_outcome judges the push and, with samples, WalkResult.summary's figures (over the last
    `last` steps) and the per-step torso means, equal bit for bit; without samples those stay NaN (-1)."""
    from workbench.analysis.push import per_step_torso_mean
    from workbench.walk.results import push_outcome_of

    pushes = _batch_cases() + [PushParams(torque=700.0, step=3, start=0.5), PushParams(torque=0.0, step=2)]
    gains = [ROBUST, NOMINAL] * 4
    driver = DriverOptions(samples=samples)
    last = 2
    batch = fw.walk_many(gains, 5, push=pushes, driver=driver, last=last)
    assert batch.last == last
    for i, (g, p) in enumerate(zip(gains, pushes)):
        r = fw.walk(g, 5, push=p, driver=driver)
        m = r.steps_completed
        for name, ours in (("step_time", batch.step_time), ("step_length", batch.step_length)):
            np.testing.assert_array_equal(ours[i, :m], getattr(r.steps, name), err_msg=name)
            assert np.isnan(ours[i, m:]).all()
        assert batch.impulse_y_min[i] == r.steps.impulse[:, 1].min() if m else np.isnan(batch.impulse_y_min[i])
        assert batch.end_time[i] == (r.t[-1] if samples else r.engine["t_end"])
        if p is not None:
            assert push_outcome_of(p, m, bool(batch.success[i]), batch.status[i], batch.step_time[i, :m],
                                   batch.end_elapsed[i]) == r.push_outcome(p), i
        assert batch.message(i) == r.message
        if not samples:
            assert np.isnan(batch.mean_torso_deg[i]) and np.isnan(batch.step_torso_deg[i]).all()
            assert batch.lift_off_samples[i] == -1
            continue
        s = r.summary(last)
        assert batch.peak_grf_y[i] == s["peak_grf_vertical_N"] and batch.min_grf_y[i] == s["min_grf_vertical_N"]
        assert (batch.required_friction[i] == s["required_friction"] if s["required_friction"] is not None
                else np.isnan(batch.required_friction[i]))
        assert batch.lift_off_samples[i] == s["lift_off_samples"]
        assert batch.mean_torso_deg[i] == s["mean_torso_angle_deg"]
        assert [batch.torso_min_deg[i], batch.torso_max_deg[i]] == s["torso_angle_range_deg"]
        np.testing.assert_array_equal(batch.step_torso_deg[i, :m], per_step_torso_mean(r))
        assert np.isnan(batch.step_torso_deg[i, m:]).all()
    assert {"completed"} < set(batch.status), batch.status
    cols = batch.columns()
    assert {"peak_grf_y", "required_friction", "mean_torso_deg", "impulse_y_min", "end_elapsed"} <= set(cols)


def test_walk_many_broadcasts_and_tabulates(fw):
    x0 = fw.walk(NOMINAL, 1, driver=NO_SAMPLES).engine["x_end"]
    batch = fw.walk_many(NOMINAL, 2, x0=[fw.x_reference, x0])
    one = fw.walk(NOMINAL, 2, x0=x0, driver=NO_SAMPLES)
    np.testing.assert_array_equal(batch.touchdown_time[1], one.steps.touchdown_time)
    assert fw.walk_many(NOMINAL, 2).status.tolist() == ["completed"]  # one value everywhere: a batch of one
    cols = batch.columns()
    assert all(len(v) == 2 for v in cols.values())
    assert {"status", "detail", "steps_completed", "touchdown_time_1", "touchdown_time_2", "peak_tau_4"} <= set(cols)
    assert batch.success.all() and batch.walks_per_second > 0
    with pytest.raises(ParameterError, match="`i`=2 is not a walk"):
        batch.row(2)


def test_walk_many_refuses_bad_inputs(fw):
    with pytest.raises(ParameterError, match="different lengths.*`gains` 2.*`push` 3"):
        fw.walk_many([NOMINAL, ROBUST], 2, push=[None, None, PushParams()])
    with pytest.raises(ParameterError, match=r"`gains\[1\]` must be a SurfaceGains"):
        fw.walk_many([NOMINAL, NOMINAL.as_vector()], 2)
    with pytest.raises(ParameterError, match="`push` must be a PushParams or a sequence"):
        fw.walk_many(NOMINAL, 2, push=700.0)
    with pytest.raises(ParameterError, match="different lengths.*`gains` 2.*`x0` 3"):
        fw.walk_many([NOMINAL, ROBUST], 2, x0=np.zeros((3, 10)))
    with pytest.raises(ParameterError, match=r"`x0` must have shape \(10,\) or \(2, 10\)"):
        fw.walk_many([NOMINAL, ROBUST], 2, x0=np.zeros((2, 9)))
    with pytest.raises(ParameterError, match="`x0` of walk 0 is not finite"):
        fw.walk_many(NOMINAL, 2, x0=np.full(10, np.nan))
    with pytest.raises(ParameterError, match="the batch is empty"):
        fw.walk_many([], 2)
    with pytest.raises(ParameterError, match="`workers`=0"):
        fw.walk_many(NOMINAL, 2, workers=0)
    with pytest.raises(ParameterError, match="`driver.trace`=5"):
        fw.walk_many(NOMINAL, 2, driver=DriverOptions(trace=5))
    with pytest.raises(ParameterError, match="`options` must be a SimOptions"):
        fw.walk_many(NOMINAL, 2, options={"pinned": True})
    with pytest.raises(ParameterError, match="`steps`=0"):
        fw.walk_many(NOMINAL, 0)
    with pytest.raises(ParameterError, match="`last`=0 .*MAX_STEPS"):
        fw.walk_many(NOMINAL, 2, last=0)


def test_bench_throughput_section_reports_rates():
    """Section (f) of the bench on a few walks: rates per thread count, the scaling and the check against walk (the
    figures themselves are never asserted)."""
    from workbench.bench.walk import bench_throughput

    res = bench_throughput(24, processes=False)
    assert set(res["threads"]) == {1, 2} and res["agrees_with_walk"]
    assert res["threads"][1]["statuses"] == ["lift_off"]  # the paper's push lifts the point foot off
    assert res["scaling_threads"] > 0 and res["single_walk_s"] > 0
    assert sum(res["mixed"][2]["statuses"].values()) == res["mixed"]["n_walks"]


def test_part_times_are_per_call_seconds(fw):
    """fastwalk_time_parts times each piece of an integration step in C: every time positive and finite, the
    fused base-point call (xdot with the 5x10 Jacobian) dearer than the right-hand side alone, and a bad count
    refused by name."""
    times = fw.part_times(reps=200)
    assert set(times) == {"rhs", "jacobian", "events", "outputs", "ref", "refd", "lu"}
    assert all(np.isfinite(v) and 0 < v < 1e-3 for v in times.values()), times
    assert times["jacobian"] > times["rhs"], times
    with pytest.raises(ParameterError, match="reps"):
        fw.part_times(reps=0)
