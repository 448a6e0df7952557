"""The closed loop of plant and controller as one ``casadi.Function`` (what every simulator integrates).

State x = [q (5), dq (5)] in the current step's labelling, t the time since the last touchdown.
"""

from __future__ import annotations

import casadi as ca

from .control import N_GAIN_PARAMS, Controller
from .layout import STATE
from .model import Biped

__all__ = ["closed_loop_expressions", "closed_loop_function", "guard_function", "same_model"]


def closed_loop_expressions(plant: Biped, controller: Controller, x, r, gains, couple=None, passive: bool = False):
    """(xdot, tau, s, grf, foot) of the loop at state x with the reference r = [q_d, dq_d, ddq_d] (15): the one
    composition of controller and plant, used by ``closed_loop_function`` and by the compiled walk. ``couple=None``
    is the couple-free loop."""
    q, dq = STATE.part(x, "q"), STATE.part(x, "dq")
    law = controller.law_expressions(q, dq, r, gains)
    tau, s = law["tau"], law["s"]
    if passive:
        tau = ca.SX.zeros(4)
        ddq = plant.forward_dynamics(q, dq, tau, 0.0 if couple is None else couple)
    elif same_model(plant, controller.model):
        # the controller's accelerations a = [u, ddq0] satisfy D a + C + G = [tau, 0] on its own model, so with the
        # plant equal to that model D^-1 ([tau, c] - C - G) = a + c D^-1 e5: the same ddq without the plant's 5x5
        # solve and its derivatives (about half the Jacobian's cost)
        ddq = ca.vertcat(law["u"], law["ddq0"])
        if couple is not None:
            ddq = ddq + couple * ca.solve(plant.mass_matrix(q), ca.DM([0.0, 0.0, 0.0, 0.0, 1.0]))
    else:
        ddq = plant.forward_dynamics(q, dq, tau, 0.0 if couple is None else couple)
    grf = plant.ground_reaction(q, dq, ddq)
    p, v = plant.swing_foot(q, dq)
    return ca.vertcat(dq, ddq), tau, s, grf, ca.vertcat(p, v)


def same_model(plant: Biped, model: Biped) -> bool:
    """The plant is the controller's model (the same object, or equal parameters)."""
    return plant is model or (type(plant) is type(model) and plant.params == model.params)


def closed_loop_function(plant: Biped, controller: Controller, passive: bool = False) -> ca.Function:
    """``closed_loop(t, x, gains, torso_couple) -> (xdot, tau, s, grf, foot)``.

    ``passive=True`` switches the controller off (tau = 0; s is still reported): the unforced plant.
    ``torso_couple`` is an external couple on the torso (+ pitches it forward), which the controller does not see;
    ``grf`` is the plant's stance-foot force (x, y); ``foot`` = [x, y, vx, vy] of the swing foot.
    """
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", 10)
    gains = ca.SX.sym("gains", N_GAIN_PARAMS)
    couple = ca.SX.sym("torso_couple")
    r = ca.vertcat(*controller.gait.reference(t))
    outs = closed_loop_expressions(plant, controller, x, r, gains, couple, passive)
    return ca.Function("closed_loop", [t, x, gains, couple], list(outs), ["t", "x", "gains", "torso_couple"],
                       ["xdot", "tau", "s", "grf", "foot"])


def guard_function(plant: Biped) -> ca.Function:
    """``guard(x) -> (height, ahead, descent)``: swing-foot height, its x ahead of the stance foot, and its vertical
    velocity. Touchdown: ``height`` crosses zero going down (``descent`` < 0) while ``ahead`` > 0."""
    x = ca.SX.sym("x", 10)
    p, v = plant.swing_foot(STATE.part(x, "q"), STATE.part(x, "dq"))
    return ca.Function("guard", [x], [p[1], p[0], v[1]], ["x"], ["height", "ahead", "descent"])
