"""The generated Functions behind the step map's exact linearisation (``fastwalk_run_sens`` in the compiled walk).

The C driver integrates, alongside each walking step, the variational equations of the closed loop

    d/dt Phi = A(t) Phi + B(t),    A = d xdot / dx,    B = [0 | d xdot / d gains | d xdot / d couple],

for the sensitivity Phi = d x(t) / d [x0, gains, couple amplitude] (``layout.SENS_COLUMNS``), on the walk's own
accepted steps, and at touchdown applies the touchdown-time correction and the impact map's Jacobian. It needs the
Jacobians of the accelerations at any state (``var``) and, at touchdown, the swing-foot height's gradient and the
impact map's (with the relabelling) Jacobian (``touchdown``); they are built here and compiled into the same
library as the walk (``fastwalk_model.model_functions`` adds them).
"""

from __future__ import annotations

import casadi as ca

from workbench.core import layout as L
from workbench.model.closed_loop import closed_loop_expressions
from workbench.model.control import Controller

__all__ = ["variational_functions"]


def variational_functions(plant, controller: Controller, x, r, g, c, theta, prefix: str = "fastwalk_",
                          family: str = "") -> dict[str, ca.Function]:
    """The Jacobians the driver's variational equations and touchdown correction need.

    - ``var(x, r, gains, torso_couple, theta) -> (jx, jg, jc)``: d ddq / dx (5x10), d ddq / d gains (5x21) and
      d ddq / d couple (5x1) of the closed loop (with the couple as an input, so valid during a push); the top half of
      d xdot / dx is [0 I] and that of the other columns zero, which the driver uses. ``varx(...) -> jx`` alone,
      for the state's columns (Newton on the fixed point).
    - ``touchdown(x, theta) -> (height_x, ahead_x, impact_x)``: the gradients of the swing foot's height (1x10; the
      touchdown surface) and of its distance ahead of the stance foot (1x10; the step length), and the Jacobian of
      the impact map with the relabelling (10x10, eq 7) at a pre-impact state (built with the ``_p`` family only:
      it is the plant's).

    Parameters
    ----------
    plant : Biped or BoundBiped
        The simulated robot (a view of ``Biped.parametric`` bound to a part of ``theta``).
    controller : Controller
        The sliding-mode law (on its model) and its reference gait.
    x, r, g, c, theta : casadi.SX
        The symbols of the state (10), the reference (15), the gains, the couple and the run-time parameters
        (``layout.THETA``), the Functions' inputs.
    prefix : str, optional
        Prefix of the Functions' names (the C symbols).
    family : str, optional
        Suffix of ``var`` and ``varx`` (``""``: the plant is the model; ``"_p"``: any plant).

    Returns
    -------
    dict
        ``{"var" + family: ..., "varx" + family: ...}`` and, for ``"_p"``, ``"touchdown"`` (casadi Functions),
        every output dense.
    """
    xdot, _, _, _, foot = closed_loop_expressions(plant, controller, x, r, g, c)
    ddq = L.STATE.part(xdot, "dq")
    jx, jg, jc = (ca.densify(ca.jacobian(ddq, v)) for v in (x, g, c))
    names = ["x", "r", "gains", "torso_couple", "theta"]
    opts = {"cse": True}
    fns = {
        "var" + family: ca.Function(prefix + "var" + family, [x, r, g, c, theta], [jx, jg, jc], names,
                                    ["jx", "jg", "jc"], opts),
        "varx" + family: ca.Function(prefix + "varx" + family, [x, r, g, c, theta], [jx], names, ["jx"], opts),
    }
    if family == "_p":
        q, dq = L.STATE.part(x, "q"), L.STATE.part(x, "dq")
        q_plus, dq_plus, _ = plant.impact(q, dq)
        height, ahead = foot[1], foot[0]
        if ca.depends_on(ca.vertcat(height, ahead), ca.vertcat(r, g, c)):
            raise ValueError("the swing foot's position must depend on the state only (the touchdown surface)")
        height_x, ahead_x = (ca.densify(ca.jacobian(v, x)) for v in (height, ahead))
        impact_x = ca.densify(ca.jacobian(ca.vertcat(q_plus, dq_plus), x))
        fns["touchdown"] = ca.Function(prefix + "touchdown", [x, theta], [height_x, ahead_x, impact_x],
                                       ["x", "theta"], ["height_x", "ahead_x", "impact_x"], opts)
    return fns
