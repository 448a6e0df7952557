"""The driver's call is described once (workbench.core.layout.DRIVER_CALL, DRIVER_ENTRIES): the C header and the
ctypes struct (workbench.walk.compiled.abi) come from it, a library of another layout is refused, and the C entry
points refuse a call with a missing buffer."""

from __future__ import annotations

import ctypes
import shutil

import numpy as np
import pytest

from workbench.core import layout as L
from workbench.core.errors import ParameterError
from workbench.model.control import SurfaceGains
from workbench.walk.compiled import abi, fastwalk
from workbench.walk.compiled.fastwalk import FastWalk, FastWalkUnavailable
from workbench.walk.options import DriverOptions, SimOptions

needs_cc = pytest.mark.skipif(shutil.which("gcc") is None and shutil.which("cc") is None, reason="needs a C compiler")


def test_ctypes_struct_mirrors_the_description():
    fields = abi.Call._fields_
    assert [n for n, _ in fields] == list(L.DRIVER_CALL.names)
    for (name, ctype, _), (_, py) in zip(L.DRIVER_CALL.members, fields):
        expected = {"int": ctypes.c_int, "long": ctypes.c_long}.get(ctype, ctypes.c_void_p)
        assert py is expected, (name, ctype, py)
    assert abi.LAYOUT_CHECK[0] == L.DRIVER_ABI and abi.LAYOUT_CHECK[-1] == ctypes.sizeof(abi.Call)
    assert fastwalk._LAYOUT_CHECK == abi.LAYOUT_CHECK


def test_header_declares_the_struct_and_the_entry_points():
    header = L.driver_header()
    for name, ctype, _ in L.DRIVER_CALL.members:
        assert f"    {ctype}{'' if ctype.endswith('*') else ' '}{name}; /*" in header, name
    for name, ret, args in L.DRIVER_ENTRIES:
        assert f"{ret} {name}({', '.join(args) or 'void'});" in header


def test_struct_description_refuses_bad_members():
    with pytest.raises(ValueError, match="duplicate"):
        L.CStruct("s", [("a", "int", ""), ("a", "long", "")])
    with pytest.raises(ValueError, match="C types"):
        L.CStruct("s", [("a", "float", "")])


@pytest.fixture(scope="module")
def fast(walker) -> FastWalk:
    return walker._fast_walk()


@pytest.mark.codegen
@needs_cc
def test_a_library_of_another_layout_is_refused(fast, biped, controller, monkeypatch):
    assert fast.compiled_layout() == abi.LAYOUT_CHECK
    monkeypatch.setattr(fastwalk, "_LAYOUT_CHECK", abi.LAYOUT_CHECK[:-1] + (abi.LAYOUT_CHECK[-1] + 8,))
    with pytest.raises(FastWalkUnavailable, match="was built for the layout"):
        FastWalk(biped, controller)


@pytest.mark.codegen
@needs_cc
def test_entry_points_refuse_a_call_without_its_buffers(fast):
    x, g, p = fast.x_reference.copy(), SurfaceGains.paper().as_vector(), np.zeros((2, L.DISTURBANCE.size))
    plan = fast._plan(SimOptions(), DriverOptions(samples=False))
    buf = abi.CallBuffers(2).inputs(x, g, p, fast.theta, plan.opt)
    assert fast._driver.run(buf.ref) == 0  # the buffers as given: a walk
    assert fast._driver.run(None) == -1  # no call at all: refused, nothing written
    buf.call.steps = None
    assert fast._driver.run(buf.ref) == -1
    assert int(L.INFO.part(buf.info, "value")) == len(L.DRIVER_OPTIONS) + 2  # "steps or a buffer size"
    with pytest.raises(ParameterError, match="steps or a buffer size"):
        raise FastWalk._invalid(buf.info, plan.opt, p, 2)
    sens = abi.CallBuffers(1, sens_opt=np.array([0.1, 0.02, 7.0])).inputs(x, g, p, fast.theta, plan.opt)
    assert fast._driver.run_sens(sens.ref) == -1  # a column count that is neither NX nor all
    assert int(L.INFO.part(sens.info, "value")) == len(L.DRIVER_OPTIONS) + 3
    sens.sens_opt[2] = L.STATE.size
    sens.call.n_mesh = None
    assert fast._driver.run_sens(sens.ref) == -1
    sens.call.n_mesh = sens.n_mesh.ctypes.data
    assert fast._driver.run_sens(sens.ref) == 0 and np.all(np.isfinite(sens.sens[0, :L.STATE.size]))
    # a disturbance row or a plant parameter out of range: refused, naming it
    buf.call.steps = buf.steps.ctypes.data
    p[1, L.DISTURBANCE.index("rise")] = np.nan
    assert fast._driver.run(buf.ref) == -1
    assert int(L.INFO.part(buf.info, "value")) == len(L.DRIVER_OPTIONS) + 1
    with pytest.raises(ParameterError, match="disturbance table"):
        raise FastWalk._invalid(buf.info, plan.opt, p, 2)
    p[1, L.DISTURBANCE.index("rise")] = 0.0
    theta = fast.theta.copy()
    theta[L.THETA["model"].start] = -1.0  # a negative mass of the model's torso
    buf.inputs(x, g, p, theta, plan.opt)
    assert fast._driver.run(buf.ref) == -1
    with pytest.raises(ParameterError, match="theta"):
        raise FastWalk._invalid(buf.info, plan.opt, p, 2)

