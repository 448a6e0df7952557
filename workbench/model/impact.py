"""The rigid impact at touchdown (eqs 2-7) and the exchange of the legs' roles.

At touchdown the swing foot becomes a pivot and the old stance foot leaves the ground. With the floating model's
Dc and the swing-foot Jacobian J, the post-impact velocity and the impulse on the new stance foot are (eq 7)

    lambda    = -(J Dc^-1 J^T)^-1 J dqc^-
    dqc^+     = dqc^- + Dc^-1 J^T lambda,

so J dqc^+ = 0 (no slip, no rebound, eq 6). The legs are then relabelled (spec): q1' = q4, q2' = -q3, q3' = -q2,
q4' = q1, q0' = q0, and the same linear map on the velocities.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from workbench.core.layout import FLOATING

__all__ = ["RELABEL", "build_impact_functions"]

#: q' = RELABEL @ q exchanges the stance and swing legs' roles (q1' = q4, q2' = -q3, q3' = -q2, q4' = q1, q0' = q0;
#: the same map on the velocities); RELABEL @ RELABEL = I.
RELABEL = np.array([
    [0, 0, 0, 1, 0],
    [0, 0, -1, 0, 0],
    [0, -1, 0, 0, 0],
    [1, 0, 0, 0, 0],
    [0, 0, 0, 0, 1],
], dtype=float)


def build_impact_functions(Dc: ca.SX, J: ca.SX, qc: ca.SX, dqc: ca.SX, extra: list | None = None):
    """The ``impact_map``, ``relabel`` and ``impact`` Functions from the floating model's symbols.

    ``Biped`` calls this once and keeps the three as its attributes of the same names. Before touchdown the old
    stance foot is pinned at the origin and at rest, so the pre-impact floating velocity is [dq, 0, 0].

    Parameters
    ----------
    Dc : casadi.SX
        The floating model's mass matrix (7x7) as an expression in ``qc`` (eq 2).
    J : casadi.SX
        The swing foot's Jacobian d(swing foot)/d qc (2x7) in ``qc`` (eqs 4-5).
    qc, dqc : casadi.SX
        The symbols (7 each) of the floating coordinates [q, x_s, y_s] and their rates that ``Dc`` and ``J`` are
        written in.
    extra : list of casadi.SX, optional
        Further symbols ``Dc`` and ``J`` depend on (``Biped.parametric``'s ``plant``), appended to every Function's
        inputs as ``plant``.

    Returns
    -------
    impact_map : casadi.Function
        ``impact_map(q, dq) -> (dqc_plus, impulse)``: eq 7; ``dqc_plus`` (7) the post-impact floating velocity,
        ``impulse`` (2, N s) on the new stance foot.
    relabel : casadi.Function
        ``relabel(q, dq) -> (q_new, dq_new)``: ``RELABEL @ q`` and ``RELABEL @ dq``.
    impact : casadi.Function
        ``impact(q, dq) -> (q_plus, dq_plus, impulse)``: eq 7 and then the relabelling.

    Examples
    --------
    >>> from workbench.model.gait import Gait
    >>> from workbench.model.biped import Biped
    >>> biped, gait = Biped(), Gait()
    >>> q, dq, _ = gait.reference(gait.step_time)          # the reference's touchdown state
    >>> dqc_plus, impulse = biped.impact_map(q, dq)
    >>> J = np.array(biped.swing_foot_jacobian(np.r_[np.array(q).ravel(), 0.0, 0.0]))
    >>> bool(np.allclose(J @ np.array(dqc_plus).ravel(), 0.0, atol=1e-12))   # the new stance foot is at rest
    True
    >>> bool(np.array(impulse)[1, 0] > 0)                  # the ground pushes up
    True
    """
    q = ca.SX.sym("q", 5)
    dq = ca.SX.sym("dq", 5)
    # Before touchdown the stance foot is pinned at the origin and at rest.
    Dc_q = ca.substitute(Dc, qc, ca.vertcat(q, 0, 0))
    J_q = ca.substitute(J, qc, ca.vertcat(q, 0, 0))
    dqc_minus = ca.vertcat(dq, 0, 0)
    DinvJt = ca.solve(Dc_q, J_q.T)
    impulse = -ca.solve(ca.mtimes(J_q, DinvJt), ca.mtimes(J_q, dqc_minus))
    dqc_plus = dqc_minus + ca.mtimes(DinvJt, impulse)
    extra = list(extra or [])
    names = ["plant"] if extra else []
    impact_map = ca.Function("impact_map", [q, dq, *extra], [dqc_plus, impulse], ["q", "dq", *names],
                             ["dqc_plus", "impulse"])

    R = ca.DM(RELABEL)
    relabel = ca.Function("relabel", [q, dq, *extra], [ca.mtimes(R, q), ca.mtimes(R, dq)], ["q", "dq", *names],
                          ["q_new", "dq_new"])
    q_plus, dq_plus = ca.mtimes(R, q), ca.mtimes(R, FLOATING.part(dqc_plus, "q"))
    impact = ca.Function("impact", [q, dq, *extra], [q_plus, dq_plus, impulse], ["q", "dq", *names],
                         ["q_plus", "dq_plus", "impulse"])
    return impact_map, relabel, impact
