"""The closed-loop composition: its shortcut (plant = controller's model) equals the plant's forward dynamics."""

import numpy as np
import pytest
from conftest import vec

import workbench as wb
from workbench.model.closed_loop import closed_loop_function, same_model
from workbench.model.control import SurfaceGains


@pytest.mark.parametrize("robust_gain", ["eq34", "coupled"])
def test_shortcut_matches_forward_dynamics(biped, gait, rng, robust_gain):
    controller = wb.Controller(gait, biped, robust_gain)
    assert same_model(biped, controller.model)
    loop = closed_loop_function(biped, controller)
    g = SurfaceGains.paper(F0=1500.0).as_vector()
    for k in range(50):
        t = rng.uniform(0, 0.6)
        q = vec(gait.reference(min(t, 0.45))[0]) + 0.05 * rng.standard_normal(5)
        dq = rng.standard_normal(5)
        c = rng.uniform(-1500, 1500)
        xdot, tau, *_ = (vec(v) for v in loop(t, np.r_[q, dq], g, c))
        ddq = vec(biped.forward_dynamics(q, dq, tau, c))
        np.testing.assert_allclose(xdot[5:], ddq, rtol=1e-9, atol=1e-8, err_msg=f"sample {k}, t={t:.3f}, c={c:.0f}")
        np.testing.assert_array_equal(xdot[:5], dq)


def test_a_different_plant_uses_its_own_dynamics(gait):
    import dataclasses

    plant = wb.Biped(dataclasses.replace(wb.BipedParams.paper(), m_torso=55.0))
    controller = wb.Controller(gait)
    assert not same_model(plant, controller.model)
    loop = closed_loop_function(plant, controller)
    q, dq, _ = (vec(v) for v in gait.reference(0.2))
    xdot, tau, *_ = (vec(v) for v in loop(0.2, np.r_[q, dq], SurfaceGains.paper().as_vector(), 0.0))
    np.testing.assert_allclose(xdot[5:], vec(plant.forward_dynamics(q, dq, tau, 0.0)), rtol=1e-12)
    assert not np.allclose(xdot[5:], vec(controller.model.forward_dynamics(q, dq, tau, 0.0)), rtol=1e-6)
