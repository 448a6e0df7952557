"""The compiled walk agrees with the CVODES walk (rtol 1e-10) and reports failures as statuses."""

import numpy as np
import pytest

from workbench.control import SurfaceGains
from workbench.simulate import PushParams, SimOptions, Walker

fastwalk = pytest.importorskip("workbench.fastwalk")

pytestmark = pytest.mark.codegen


@pytest.fixture(scope="module")
def walker():
    return Walker()


@pytest.fixture(scope="module")
def fw(walker):
    return fastwalk.FastWalk(walker.plant, walker.controller)


@pytest.mark.parametrize("F0", [0.0, 1500.0])
def test_touchdown_times_agree_with_cvodes(walker, fw, F0):
    gains = SurfaceGains.paper(F0=F0)
    ref = walker.walk(6, gains)
    out = fw.walk(gains, 6)
    assert out["status"] == "completed" == ref.status, out["message"]
    err = np.max(np.abs(out["touchdown_time"] - ref.steps.touchdown_time))
    print(f"F0={F0}: touchdown times differ by {err:.2e} s over 6 steps")
    assert err < 1e-6, f"compiled walk touchdown times differ from CVODES by {err:.2e} s (F0={F0})"
    np.testing.assert_allclose(out["impulse"], ref.steps.impulse, rtol=1e-5, atol=1e-6)


def test_push_walk_agrees_until_the_fall():
    pinned = Walker(options=SimOptions(pinned=True))
    fwp = fastwalk.FastWalk(pinned.plant, pinned.controller)
    gains, push = SurfaceGains.paper(F0=1500.0), PushParams()
    ref = pinned.walk(8, gains, push)
    out = fwp.walk(gains, 8, push=push, pinned=True)
    assert ref.status == "fell", ref.message
    assert out["status"] == "fell", out["message"]
    n = len(ref.steps)
    err = np.max(np.abs(out["touchdown_time"][:n] - ref.steps.touchdown_time))
    assert err < 1e-6, f"push walk: touchdown times differ by {err:.2e} s"


@pytest.mark.slow
def test_bench_quick_writes_figures(tmp_path):
    from workbench.bench import bench

    res = bench(tmp_path / "bench.json", quick=True, progress=None)
    assert (tmp_path / "bench.json").exists()
    assert res["walk"]["nominal"]["compiled_status"] == "completed"
    assert res["walk"]["nominal"]["max_touchdown_time_difference_s"] < 1e-6
