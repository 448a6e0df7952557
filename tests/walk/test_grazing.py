"""Grazing touchdowns: a swing foot that dips below the ground ahead of the stance foot and comes back up inside one
accepted integration step is a touchdown on both engines (docs/verdicts.md, "crossings the samples do not show").

The three gain sets are cases 9, 66 and 104 of 200 near-paper sets drawn with seed 20261221, where the compiled engine
once walked on through the dip (case 9: `fell` at 5 steps where CVODES completes; case 66: `no_touchdown`)."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest
from agreement import assert_same_verdict, near_paper
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from workbench.model.control import SurfaceGains
from workbench.walk.options import SimOptions
from workbench.walk.walker import Walker

pytestmark = pytest.mark.codegen

_CASES = {
    9: (dict(lam_a=(61.48243917588029, 12.316509910640049, 10.758993198324776, 5.27286551810956),
             lam0=(144.94914354717292, 209.61143972539026, 151.09779680688743, 232.87205679494542),
             alpha0=(7.829208369270304, 14.64681551104006, 14.734953527259648, 22.09152659702174),
             eta=(75.74187505980413, 33.84646396335833, 34.246059513071124, 28.18899849774937),
             phi=(0.0224419414424386, 0.00885013446925006, 0.01394372651116872, 0.006632188154744093)), 5),
    66: (dict(lam_a=(62.45606936945289, 4.955774243558032, 11.973439401379808, 7.752046705443706),
              lam0=(158.82258555597068, 213.97077723854778, 195.73988074158697, 126.4723439359688),
              alpha0=(19.243299488447317, 25.076408304049064, 20.780902251356686, 15.730455850731355),
              eta=(33.10134957158033, 53.387754874148726, 74.47728969816212, 21.869092092648575),
              phi=(0.008338558855154575, 0.005153338542515293, 0.003745704454936812, 0.021891286092000656)), 6),
    104: (dict(lam_a=(29.078705635609598, 4.263795053877814, 11.689234887758946, 8.482867599516393),
               lam0=(132.21298906277826, 118.78450773924088, 132.53683214981768, 113.28611556683892),
               alpha0=(11.99362294973932, 24.229402796030293, 14.851982649993051, 18.588212655254786),
               eta=(27.52610725265408, 26.69877030355758, 21.80687257551256, 35.070321193396744),
               phi=(0.02949905939455145, 0.009574315673848898, 0.007841444923267918, 0.009817445122429212)), 6),
}


def _below_ahead(walk, tol=1e-9):
    """Samples where the swing foot is below the ground ahead of the stance foot, other than at a touchdown."""
    guard = _guard()
    out = []
    for t, x in zip(walk.t, np.hstack([walk.q, walk.dq])):
        height, ahead = (float(v) for v in guard(x)[:2])
        if height < -tol and ahead > 0 and not np.any(np.abs(walk.steps.touchdown_time - t) < 1e-9):
            out.append((float(t), height))
    return out


@functools.cache
def _guard():
    """The touchdown guard of Table I's biped, built once."""
    from workbench.model.biped import Biped
    from workbench.model.closed_loop import guard_function

    return guard_function(Biped())


@pytest.mark.parametrize("case", sorted(_CASES))
def test_grazing_cases_give_one_verdict(engines, case):
    """Both engines complete the walk with the same touchdowns; the compiled one found the dip inside a step."""
    gains, steps = _CASES[case]
    g = SurfaceGains(**gains, check_sign=False)
    a, b = (w.walk(steps, g) for w in engines)
    assert_same_verdict(a, b)
    assert a.status == "completed", a.message
    assert a.engine["stats"]["hidden_crossings"] >= 1  # the ends of an accepted step did not show it
    assert not _below_ahead(a), "the compiled walk's own samples show the foot below the ground ahead"


def _grazing_start(biped, gait, t_ref: float, vy: float) -> np.ndarray:
    """The reference's state at t_ref (the swing foot just above the ground, ahead), its joint velocities changed
    along the foot's vertical direction only, so that the foot moves down at vy (m/s): a skim by construction."""
    import casadi as ca

    q, dq, _ = (np.array(v).ravel() for v in gait.reference(t_ref))
    qs = ca.SX.sym("q", 5)
    p, _v = biped.swing_foot(qs, ca.SX.zeros(5))
    jy = np.array(ca.Function("jy", [qs], [ca.jacobian(p[1], qs)])(q)).ravel()
    vy_now = float(jy @ dq)
    dq = dq + jy * (vy - vy_now) / float(jy @ jy)
    return np.concatenate([q, dq])


def _skims(engines, data, n):
    a_w, b_w = engines
    for _ in range(n):
        t_ref = data.draw(st.floats(0.40, 0.448), label="t_ref")  # the step's end: T = 0.45 s
        vy = data.draw(st.floats(-0.3, 0.05), label="vy")
        x0 = _grazing_start(a_w.plant, a_w.gait, t_ref, vy)
        a, b = (w.walk(1, SurfaceGains.paper(), x0=x0) for w in (a_w, b_w))
        assert_same_verdict(a, b)
        assert not _below_ahead(a)


@settings(max_examples=4, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_skimming_starts_give_one_verdict(engines, data):
    """Starts whose swing foot skims the ground (just above it, nearly level): the same verdict and touchdown."""
    _skims(engines, data, 2)


@pytest.mark.slow
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_skimming_starts_give_one_verdict_many(engines, data):
    _skims(engines, data, 1)


#: the end of a failed long walk, compiled (rtol 3e-7) vs CVODES (1e-10): seed 20261221 set 145 trips 5 steps in,
#: 2.0e-5 s apart, where both engines at rtol 1e-11 / 1e-12 agree with CVODES' default to 5e-7 s (the compiled
#: default's error, grown over a falling walk); the verdict, the message and every touchdown agree
LONG_WALK_TOL = 5e-5


@pytest.mark.slow
@pytest.mark.parametrize("seed, n, steps, rtol", [(20261221, 200, 6, None), (20261222, 50, 20, 1e-10)])
def test_random_gain_sets_one_verdict_long(engines, seed, n, steps, rtol):
    """200 near-paper sets x 6 steps and 50 x 20: no disagreement (the default suite's agreement test walks 3).

    Over 20 steps both engines run tight (compiled rtol 1e-10, CVODES 1e-12): an unstable cycle amplifies each
    engine's error about twice a step (seed 20261222 set 3: the compiled default's touchdowns 1e-6 s from CVODES' at
    step 5, 1e-3 s at step 16, and then the verdicts part, `fell` against `lift_off`; CVODES' own default is 1e-4 s
    from its rtol 1e-12 there), so a comparison at the defaults would compare two trajectories."""
    rng = np.random.default_rng(seed)
    tight = rtol is not None
    compiled = Walker(options=SimOptions(rtol=rtol, atol=rtol * 1e-2)) if tight else engines[0]
    cvodes = Walker(options=SimOptions(method="cvodes", rtol=1e-12, atol=1e-14)) if tight else engines[1]
    worst = 0.0
    for i in range(n):
        g = near_paper(rng)
        a, b = compiled.walk(steps, g), cvodes.walk(steps, g)
        try:
            worst = max(worst, assert_same_verdict(a, b, tol=LONG_WALK_TOL))
        except AssertionError as exc:
            raise AssertionError(f"seed {seed}, set {i}: {g}\n{exc}") from None
    assert math.isfinite(worst)
