"""The closed loop of plant and controller as one ``casadi.Function`` (what every simulator integrates).

State x = [q (5), dq (5)] in the current step's labelling, t the time since the last touchdown.
"""

from __future__ import annotations

import casadi as ca

from workbench.core.layout import STATE
from workbench.model.biped import Biped
from workbench.model.control import N_GAIN_PARAMS, Controller, measured_torso_pair

__all__ = ["closed_loop_expressions", "closed_loop_function", "held_loop_function", "guard_function", "same_model"]


def closed_loop_expressions(plant: Biped, controller: Controller, x, r, gains, couple=None, passive: bool = False):
    """The loop at state x with the reference r: the one composition of controller and plant.

    Used by :func:`closed_loop_function` and by the compiled walk. When the plant is the controller's model
    (:func:`same_model`) the plant's 5x5 solve is skipped: the controller's own accelerations are the plant's.

    With ``controller.torso_acceleration == "measured"`` eq 26 reads the plant's own ddq0, so the torques and the
    accelerations solve the linear pair of ``control.measured_torso_pair`` (exactly, symbolically). With the plant
    equal to the model that pair is block triangular (its pivot is D00): ddq_a = u, ddq0 = ddq0_model + c / D00
    and tau = Daa u + f_a + Da0 ddq0, so the couple reaches the torques but not the actuated accelerations.

    Parameters
    ----------
    plant : Biped
        The robot simulated.
    controller : Controller
        The controller (its own model may differ from ``plant``).
    x : casadi.SX
        The state [q, dq] (10, ``layout.STATE``) in the current step's labelling.
    r : casadi.SX
        The reference [q_d, dq_d, ddq_d] at the same time (15, ``layout.REFERENCE``).
    gains : casadi.SX
        The packed gains (21).
    couple : casadi.SX or float, optional
        An external couple on the torso (N m, + pitches it forward) that the controller does not see; None: the
        couple-free loop.
    passive : bool, optional
        True switches the controller off (tau = 0; s is still computed): the unforced plant.

    Returns
    -------
    xdot : casadi.SX
        [dq, ddq] (10).
    tau : casadi.SX
        The torques applied (4, N m).
    s : casadi.SX
        The sliding surfaces (4).
    grf : casadi.SX
        The plant's stance-foot force (x, y) on the robot (2, N).
    foot : casadi.SX
        The swing foot's [x, y, vx, vy] (4).
    """
    q, dq = STATE.part(x, "q"), STATE.part(x, "dq")
    law = controller.law_expressions(q, dq, r, gains)
    tau, s = law["tau"], law["s"]
    if passive:
        tau = ca.SX.zeros(4)
        ddq = plant.forward_dynamics(q, dq, tau, 0.0 if couple is None else couple)
    elif controller.torso_acceleration == "measured":
        if same_model(plant, controller.model):
            # measured_torso_pair with Dp = D and h = Da0: Daa ddq_a = Daa u, D00 ddq0 = c - f0 - Da0^T u
            ddq0 = law["ddq0"] if couple is None else law["ddq0"] + couple / controller.model.mass_matrix(q)[4, 4]
            ddq = ca.vertcat(law["u"], ddq0)
            tau = law["tau"] if couple is None else law["tau_base"] + law["tau_ddq0"] * ddq0
        else:
            ddq, tau, _ = measured_torso_pair(plant.mass_matrix(q), plant.coriolis(q, dq) + plant.gravity(q),
                                              law["tau_base"], law["tau_ddq0"], 0.0 if couple is None else couple)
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
    """Whether the plant is the controller's model (the same object, or equal parameters).

    Parameters
    ----------
    plant, model : Biped
        The robot simulated and the controller's model.

    Returns
    -------
    bool
        True when the two give the same dynamics.
    """
    # a parametric view (BoundBiped, params None) is the model only if it is the same object
    return plant is model or (type(plant) is type(model) and plant.params is not None and plant.params == model.params)


def closed_loop_function(plant: Biped, controller: Controller, passive: bool = False) -> ca.Function:
    """The closed loop as one Function: ``closed_loop(t, x, gains, torso_couple) -> (xdot, tau, s, grf, foot)``.

    t (s) is the time since the last touchdown (the reference's clock), x = [q, dq] (10), ``torso_couple`` an
    external couple on the torso (N m, + pitches it forward) that the controller does not see. The outputs are those
    of :func:`closed_loop_expressions`.

    Parameters
    ----------
    plant : Biped
        The robot simulated.
    controller : Controller
        The controller, with its reference gait and its own model.
    passive : bool, optional
        True switches the controller off (tau = 0; s is still reported): the unforced plant.

    Returns
    -------
    casadi.Function
        ``closed_loop(t, x, gains, torso_couple) -> (xdot, tau, s, grf, foot)``.

    Examples
    --------
    >>> import numpy as np
    >>> from workbench.model.control import Controller, SurfaceGains
    >>> ctrl = Controller()
    >>> loop = closed_loop_function(ctrl.model, ctrl)
    >>> q_d, dq_d, _ = ctrl.gait.reference(0.2)
    >>> x = np.r_[np.array(q_d).ravel(), np.array(dq_d).ravel()]
    >>> xdot, tau, s, grf, foot = loop(0.2, x, SurfaceGains.paper().as_vector(), 0.0)
    >>> round(float(xdot[9]), 4)    # on the reference the unactuated torso still accelerates (ddq0_d = 0)
    -0.0213
    >>> round(float(grf[1]), 1)     # vertical ground force (N), the robot's weight is 785 N
    669.1
    """
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", 10)
    gains = ca.SX.sym("gains", N_GAIN_PARAMS)
    couple = ca.SX.sym("torso_couple")
    r = ca.vertcat(*controller.gait.reference(t))
    outs = closed_loop_expressions(plant, controller, x, r, gains, couple, passive)
    return ca.Function("closed_loop", [t, x, gains, couple], list(outs), ["t", "x", "gains", "torso_couple"],
                       ["xdot", "tau", "s", "grf", "foot"])


def held_loop_function(plant: Biped, controller: Controller) -> ca.Function:
    """The plant under held torques, with the law's sliding variables: what a sampled controller integrates.

    ``held_loop(t, x, gains, torso_couple, tau) -> (xdot, tau, s, grf, foot)``, the outputs of
    :func:`closed_loop_function` but with the torques ``tau`` (4, N m) given (a zero-order hold's, computed at the
    last sample) instead of the law's at (t, x): xdot and the ground force are the plant's under ``tau`` and the
    couple, ``s`` the sliding variables of the state x against the reference at t, ``tau`` returned as given.

    Parameters
    ----------
    plant : Biped
        The robot simulated.
    controller : Controller
        The controller (for its reference gait and its sliding variables).

    Returns
    -------
    casadi.Function
        ``held_loop(t, x, gains, torso_couple, tau) -> (xdot, tau, s, grf, foot)``.

    Examples
    --------
    >>> import numpy as np
    >>> from workbench.model.control import Controller, SurfaceGains
    >>> ctrl = Controller()
    >>> loop, held = closed_loop_function(ctrl.model, ctrl), held_loop_function(ctrl.model, ctrl)
    >>> q_d, dq_d, _ = ctrl.gait.reference(0.2)
    >>> x, g = np.r_[np.array(q_d).ravel(), np.array(dq_d).ravel()], SurfaceGains.paper().as_vector()
    >>> tau = loop(0.2, x, g, 0.0)[1]       # held at the law's own torques, the loops agree
    >>> bool(np.allclose(held(0.2, x, g, 0.0, tau)[0], loop(0.2, x, g, 0.0)[0]))
    True
    """
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", 10)
    gains = ca.SX.sym("gains", N_GAIN_PARAMS)
    couple = ca.SX.sym("torso_couple")
    tau = ca.SX.sym("tau", 4)
    q, dq = STATE.part(x, "q"), STATE.part(x, "dq")
    r = ca.vertcat(*controller.gait.reference(t))
    s = controller.law_expressions(q, dq, r, gains)["s"]
    ddq = plant.forward_dynamics(q, dq, tau, couple)
    grf = plant.ground_reaction(q, dq, ddq)
    p, v = plant.swing_foot(q, dq)
    return ca.Function("held_loop", [t, x, gains, couple, tau], [ca.vertcat(dq, ddq), tau, s, grf, ca.vertcat(p, v)],
                       ["t", "x", "gains", "torso_couple", "tau"], ["xdot", "tau", "s", "grf", "foot"],
                       {"allow_duplicate_io_names": True})  # the torques given are the torques applied


def guard_function(plant: Biped) -> ca.Function:
    """The touchdown guard: ``guard(x) -> (height, ahead, descent)``.

    The swing foot's height (m), its x ahead of the stance foot (m) and its vertical velocity (m/s) at the state x.
    Touchdown is ``height`` crossing zero going down (``descent`` < 0) while ``ahead`` > 0; a dip below the ground
    behind the stance foot is a scuff.

    Parameters
    ----------
    plant : Biped
        The robot simulated.

    Returns
    -------
    casadi.Function
        ``guard(x) -> (height, ahead, descent)``.

    Examples
    --------
    >>> import numpy as np
    >>> from workbench.model.gait import Gait
    >>> from workbench.model.biped import Biped
    >>> gait, guard = Gait(), guard_function(Biped())
    >>> q, dq, _ = gait.reference(gait.step_time)          # the reference's end: the planned touchdown
    >>> height, ahead, descent = (float(v) for v in guard(np.r_[np.array(q).ravel(), np.array(dq).ravel()]))
    >>> abs(height) < 1e-12, round(ahead, 6), descent < 0
    (True, 0.45, True)
    """
    x = ca.SX.sym("x", 10)
    p, v = plant.swing_foot(STATE.part(x, "q"), STATE.part(x, "dq"))
    return ca.Function("guard", [x], [p[1], p[0], v[1]], ["x"], ["height", "ahead", "descent"])
