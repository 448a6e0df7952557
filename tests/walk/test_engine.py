"""One engine protocol: ``ENGINES`` maps ``SimOptions.method`` to ``WalkEngine`` subclasses that share one ``walk``
(the inputs checked once, in the base, with the same messages), carry their default tolerance, and check M of eq 31
once per gain set."""

from __future__ import annotations

import inspect
import warnings

import numpy as np
import pytest

from workbench.core.errors import ParameterError
from workbench.model.control import SurfaceGains
from workbench.walk.compiled.fastwalk import FastWalk
from workbench.walk.cvodes import CvodesWalk
from workbench.walk.engine import WalkEngine
from workbench.walk.options import ENGINE_NAMES, DriverOptions, PushParams, SimOptions
from workbench.walk.walker import ENGINES, Walker

pytestmark = pytest.mark.codegen


@pytest.fixture(scope="module")
def walker():
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a silent fallback to CVODES would test one engine twice
        w = Walker()
        w.engine("compiled")
    return w


@pytest.fixture(scope="module", params=ENGINE_NAMES)
def engine(request, walker):
    return walker.engine(request.param)


def test_engines_are_the_method_names():
    assert tuple(ENGINES) == ENGINE_NAMES == ("compiled", "cvodes")
    assert ENGINES["compiled"] is FastWalk and ENGINES["cvodes"] is CvodesWalk
    for name, cls in ENGINES.items():
        assert issubclass(cls, WalkEngine) and cls.name == name
        assert "walk" not in vars(cls), f"{cls.__name__} must inherit WalkEngine.walk, not redefine it"
    assert (FastWalk.default_rtol, CvodesWalk.default_rtol) == (3e-7, 1e-10)
    assert inspect.signature(FastWalk.walk) == inspect.signature(CvodesWalk.walk)
    with pytest.raises(TypeError, match="not one of options.ENGINE_NAMES"):
        type("Euler", (WalkEngine,), {"name": "euler"})


def test_the_walker_picks_each_engine(walker):
    assert isinstance(walker.engine("compiled"), FastWalk) and walker.engine("cvodes") is walker.cvodes
    assert walker.engine() is walker.engine("compiled")  # the walker's options.method
    assert walker._fast_walk() is walker.engine("compiled")
    with pytest.raises(ParameterError, match="`method`='rk4' must be one of"):
        walker.engine("rk4")


def test_default_tolerance_is_the_engines(walker):
    r = walker.engine("compiled").walk(steps=1)
    assert r.engine["options"]["rtol"] == r.engine["options"]["atol"] == FastWalk.default_rtol
    cv = walker.engine("cvodes")
    assert cv.tolerances(SimOptions()) == (1e-10, 1e-10)
    assert cv.tolerances(SimOptions(rtol=1e-8)) == (1e-8, 1e-10)


BAD = [
    ({"steps": 0}, "`steps`=0"),
    ({"steps": 2.0}, "`steps`"),
    ({"gains": SurfaceGains.paper().as_vector()}, "`gains` must be a SurfaceGains, got a ndarray"),
    ({"x0": [1.0, 2.0, 3.0]}, r"`x0` must be 10 finite numbers \[q \(5\), dq \(5\)\], got shape \(3,\)"),
    ({"x0": np.full(10, np.inf)}, "`x0` must be 10 finite numbers"),
    ({"push": 700.0}, "`push` must be a workbench.walk.options.PushParams or None, got a float"),
    ({"options": {"pinned": True}}, "`options` must be a SimOptions, got a dict"),
    ({"options": SimOptions(min_step_time=1e300)}, r"`min_step_time`=1e\+300 s must be below the longest step"),
]


@pytest.mark.parametrize("kwargs, match", BAD, ids=[next(iter(k)) for k, _ in BAD])
def test_both_engines_refuse_the_same_inputs_alike(engine, kwargs, match):
    with pytest.raises(ParameterError, match=match):
        engine.walk(**{"steps": 1, **kwargs})


def test_driver_options_only_where_the_engine_has_them(walker):
    with pytest.raises(ParameterError, match="`driver` of the cvodes engine must be None"):
        walker.engine("cvodes").walk(steps=1, driver=DriverOptions())
    r = walker.engine("compiled").walk(steps=1, driver=DriverOptions(samples=False))
    assert r.success and r.t.size == 0


def test_M_is_checked_once_per_gain_set(walker, monkeypatch):
    calls = []
    check = walker.controller.check_gains
    monkeypatch.setattr(walker.controller, "check_gains", lambda g, *a, **k: calls.append(g) or check(g, *a, **k))
    gains = SurfaceGains(alpha0=(1.0, 2.0, 3.0, 4.0))  # an alpha0 no other test walks
    for _ in range(2):
        for name in ENGINE_NAMES:
            walker.engine(name).walk(gains, 1)
        walker.walk(1, gains)
        walker.check_gains(gains)
    walker.engine("cvodes").walk(SurfaceGains(alpha0=(1.0, 2.0, 3.0, 4.0), F0=100.0), 1)  # only alpha0 enters M
    assert calls == [gains]


def test_passive_walks_only_on_cvodes():
    w = Walker(passive=True, options=SimOptions(method="cvodes"))
    assert w.walk(1).meta["passive"] is True
    with pytest.raises(ParameterError, match="`passive` walks run only with SimOptions"):
        w.walk(1, options=SimOptions())


def test_both_engines_give_the_same_walk_through_one_call(walker):
    push = PushParams(torque=200.0, step=1)
    a, b = (walker.engine(name).walk(SurfaceGains.paper(F0=1500.0), 2, push=push) for name in ENGINE_NAMES)
    assert a.meta["method"] == "compiled" and b.meta["method"] == "cvodes"
    assert (a.status, a.detail) == (b.status, b.detail)
    np.testing.assert_allclose(a.steps.touchdown_time, b.steps.touchdown_time, atol=2e-5)
