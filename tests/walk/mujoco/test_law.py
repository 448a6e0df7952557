"""The law's evaluators: the bound-buffer CasADi call is the Function's; the exported C library through ctypes gives
the same torques and, in the loop, the same walk; a missing library or another gait's export is refused."""

from __future__ import annotations

import json
import shutil
from dataclasses import replace

import numpy as np
import pytest

from workbench.core.errors import ParameterError
from workbench.model.control import SurfaceGains
from workbench.model.params import BipedParams, GaitParams, to_dict
from workbench.walk.mujoco.law import LIBRARY_NAME, ExportedLaw, FunctionLaw


def _states(rng, n):
    for _ in range(n):
        yield rng.uniform(0, 0.6), rng.uniform(-0.5, 0.5, 5), rng.normal(0, 1, 5)


def test_the_buffered_call_is_the_function(controller, rng):
    g = SurfaceGains.paper(F0=300).as_vector()
    law = FunctionLaw(controller.law, g)
    for t, q, dq in _states(rng, 20):
        tau, s = law(t, q, dq)
        ref = controller.law(t, q, dq, g)
        np.testing.assert_array_equal(tau, np.array(ref[0]).ravel())
        np.testing.assert_array_equal(s, np.array(ref[1]).ravel())


def test_a_missing_library_or_another_gait_is_refused(tmp_path):
    g = SurfaceGains.paper().as_vector()
    with pytest.raises(ParameterError, match="`law_library`=.*no libbiped.so there; build the export with `make"):
        ExportedLaw(tmp_path, g, BipedParams.paper())
    (tmp_path / LIBRARY_NAME).write_bytes(b"")
    other = replace(GaitParams.paper(), step_time=0.5)
    (tmp_path / "export.json").write_text(json.dumps({"gait": to_dict(other), "prefix": "biped_"}))
    with pytest.raises(ParameterError, match="exported for the gait"):
        ExportedLaw(tmp_path, g, BipedParams.paper())
    (tmp_path / "export.json").write_text(json.dumps({"gait": to_dict(GaitParams.paper())}))
    with pytest.raises(ParameterError, match="cannot be loaded"):  # an empty file is no library
        ExportedLaw(tmp_path, g, BipedParams.paper())


@pytest.mark.slow
@pytest.mark.codegen
@pytest.mark.skipif(shutil.which("make") is None, reason="needs make and a C compiler")
def test_the_exported_c_library_walks_as_the_function(tmp_path, controller, rng):
    pytest.importorskip("mujoco", reason="the MuJoCo engine needs the `mujoco` extra: pip install -e '.[mujoco]'")
    from workbench.codegen.csource import find_compiler
    from workbench.export.library import build_export, export_c
    from workbench.walk.mujoco.loop import LoopOptions, MujocoWalk

    if find_compiler() is None:
        pytest.skip("needs a C compiler")
    out = tmp_path / "export"
    export_c(out, golden_cases=1)
    build_export(out, targets=(LIBRARY_NAME, "CFLAGS=-std=c99 -O1"))
    g = SurfaceGains.paper(F0=200).as_vector()
    c, f = ExportedLaw(out, g, BipedParams.paper()), FunctionLaw(controller.law, g)
    for t, q, dq in _states(rng, 50):
        for a, b in zip(c(t, q, dq), f(t, q, dq)):
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-12 * np.abs(b).max())
    opt = LoopOptions(rate=5000)  # inside the boundary layer: no chattering to amplify the last bits
    by_c, by_fn = MujocoWalk(law_library=out).walk(2, options=opt), MujocoWalk().walk(2, options=opt)
    assert by_c.meta["law"].startswith("C library")
    np.testing.assert_array_equal(by_c.steps.step_time, by_fn.steps.step_time)
    np.testing.assert_allclose(by_c.q, by_fn.q, atol=1e-10)
