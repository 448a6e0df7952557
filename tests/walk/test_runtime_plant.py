"""The plant and the controller's model are run-time inputs of the compiled walk (``layout.THETA``): one library
serves every plant, and a plant walked on it walks as on a library built for it, as on CVODES, and the same in a
batch as alone."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from agreement import TOUCHDOWN_TOL

from workbench.model.control import ControllerOptions, SurfaceGains
from workbench.model.params import BipedParams
from workbench.walk.compiled.fastwalk import theta_vector
from workbench.walk.options import DriverOptions, PushParams, SimOptions
from workbench.walk.walker import Walker

pytestmark = pytest.mark.codegen

RECORDED = json.loads((Path(__file__).parent / "data" / "perturbed_plant_touchdowns.json").read_text())
PLANT = BipedParams(**RECORDED["plant"])
MODEL = BipedParams.paper()


@pytest.mark.parametrize("acceleration", ["model", "measured"])
def test_a_plant_at_run_time_walks_as_on_a_library_built_for_it(acceleration):
    """The touchdowns of a library whose C had the plant's numbers as constants (recorded before the change) to
    1e-9 s: the run-time parameters change the rounding of the generated code only."""
    opts = ControllerOptions(torso_acceleration=acceleration)
    for name, options, gains, push, steps in (("nominal", SimOptions(), SurfaceGains.paper(), None, 10),
                                              ("push_pinned", SimOptions(pinned=True), SurfaceGains.paper(F0=1500),
                                               PushParams(), 8)):
        r = Walker(plant=PLANT, model=MODEL, controller=opts, options=options).walk(steps, gains, push)
        rec = RECORDED[f"{acceleration}_{name}"]
        assert r.status == rec["status"], r.message
        np.testing.assert_allclose(r.steps.touchdown_time, rec["touchdown_time"], rtol=0, atol=1e-9)


def test_a_perturbed_plant_walks_the_same_on_both_engines():
    walks = {m: Walker(plant=PLANT, model=MODEL, controller=ControllerOptions(torso_acceleration="measured"),
                       options=SimOptions(method=m)).walk(4, SurfaceGains.paper()) for m in ("compiled", "cvodes")}
    a, b = walks["compiled"], walks["cvodes"]
    assert a.status == b.status == "completed", (a.message, b.message)
    np.testing.assert_allclose(a.steps.touchdown_time, b.steps.touchdown_time, rtol=0, atol=TOUCHDOWN_TOL)


def test_walk_many_walks_each_plant_as_its_own_engine():
    """A batch of plants on the nominal engine's library gives each plant's single walk bit for bit, and a plant
    equal to the model takes the plant = model functions (the same walk as the nominal engine's)."""
    base = Walker().engine("compiled")
    plants = [MODEL, dataclasses.replace(MODEL, m_torso=53.0), dataclasses.replace(MODEL, com_femur=0.26),
              PLANT]
    gains = SurfaceGains.paper()
    batch = base.walk_many(gains, 3, plants=plants, driver=DriverOptions(samples=False))
    for i, p in enumerate(plants):
        alone = Walker(plant=p, model=MODEL).engine("compiled")
        assert alone.library.path == base.library.path, "a plant built its own library"
        one = alone.walk(gains, 3, driver=DriverOptions(samples=False))
        m = one.steps_completed
        assert batch.status[i] == one.status
        np.testing.assert_array_equal(batch.touchdown_time[i, :m], one.steps.touchdown_time)


def test_the_general_functions_walk_the_model_as_the_fast_ones():
    """The plant = model functions (the controller's accelerations, no 5x5 solve of the plant) and the general
    ones (any plant) walk the same plant alike: a model one ulp off the plant forces the general ones."""
    fast = Walker().engine("compiled")
    nudged = dataclasses.replace(MODEL, gravity=np.nextafter(MODEL.gravity, 10.0))
    assert not np.array_equal(theta_vector(MODEL, MODEL), theta_vector(MODEL, nudged))
    a = fast.walk_many(SurfaceGains.paper(), 4, driver=DriverOptions(samples=False))
    b = fast.walk_many(SurfaceGains.paper(), 4, models=nudged, driver=DriverOptions(samples=False))
    assert a.status[0] == b.status[0] == "completed"
    np.testing.assert_allclose(a.touchdown_time[0], b.touchdown_time[0], rtol=0, atol=1e-9)
