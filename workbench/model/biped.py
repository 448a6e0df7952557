"""The five-link planar biped in single support (eq 1), derived from its energies by the Lagrangian.

Coordinates (see ``docs/conventions.md``): q = [q1, q2, q3, q4, q0]; q1 stance knee, q2 stance hip, q3 swing
hip, q4 swing knee (relative angles), q0 torso absolute angle from the upward vertical, positive leaning forward.
Frame: origin at the stance foot, x forward, y up. Every piece is a ``casadi.Function`` with named inputs and
outputs; numbers only ever come from evaluating (or compiling) them.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from workbench.core.layout import FLOATING
from workbench.model.params import BipedParams

__all__ = ["Biped", "BoundBiped", "PlantSymbols", "Kinematics", "symbolic_kinematics", "LINKS", "COORDINATES"]

#: Names of q's entries, in order: q1 stance knee, q2 stance hip, q3 swing hip, q4 swing knee (relative angles), q0
#: torso (absolute, from the upward vertical, positive leaning forward).
COORDINATES = ("q1", "q2", "q3", "q4", "q0")
#: The links, in the order of ``Kinematics.coms`` and ``Kinematics.angles_ccw`` (and of ``kinematics``'s ``coms``).
LINKS = ("torso", "stance_femur", "stance_tibia", "swing_femur", "swing_tibia")


def _up(a):
    return ca.vertcat(ca.sin(a), ca.cos(a))


def _down(a):
    return ca.vertcat(ca.sin(a), -ca.cos(a))


@dataclass(frozen=True)
class Kinematics:
    """Symbolic positions of the joints and link centres of mass, and each link's counter-clockwise angle.

    What :func:`symbolic_kinematics` returns; every entry is a CasADi expression in the ``q`` (and ``base``) it was
    given. Positions are 2x1 (x forward, y up, m) in the world frame, the stance foot at ``base``.

    Attributes
    ----------
    stance_foot, stance_knee, hip, swing_knee, swing_foot, torso_top : casadi.SX
        The joints along the chain, stance foot to swing foot, and the torso's top end.
    coms : tuple of casadi.SX
        Each link's centre of mass, in the order of ``LINKS``.
    angles_ccw : tuple of casadi.SX
        Each link's counter-clockwise absolute angle (up to a constant), in the order of ``LINKS``: their rates are
        the links' angular velocities in the kinetic energy.
    """

    stance_foot: ca.SX
    stance_knee: ca.SX
    hip: ca.SX
    swing_knee: ca.SX
    swing_foot: ca.SX
    torso_top: ca.SX
    coms: tuple  # in the order of LINKS
    angles_ccw: tuple  # counter-clockwise absolute angle of each link (up to a constant), order of LINKS


def symbolic_kinematics(p: BipedParams, q: ca.SX, base: ca.SX | None = None) -> Kinematics:
    """Forward kinematics (eqs 15-18 extended to every joint and COM) with the stance foot at ``base``.

    Parameters
    ----------
    p : BipedParams
        Link lengths and centre-of-mass distances.
    q : casadi.SX
        The 5 coordinates [q1, q2, q3, q4, q0] (rad), see ``COORDINATES``.
    base : casadi.SX, optional
        The stance foot's position (2); None: the origin (single support). The floating model of the impact passes
        its (x_s, y_s).

    Returns
    -------
    Kinematics
        The joints' and centres of mass' positions and the links' angles as expressions in ``q`` and ``base``.

    Examples
    --------
    >>> q = ca.SX.sym("q", 5)
    >>> kin = symbolic_kinematics(BipedParams.paper(), q)
    >>> hip = ca.Function("hip", [q], [kin.hip])
    >>> [round(float(v), 6) for v in hip([0, 0, 0, 0, 0]).full().ravel()]   # straight legs, upright: hip at L1 + L2
    [0.0, 0.81]
    """
    q1, q2, q3, q4, q0 = (q[i] for i in range(5))
    base = ca.SX.zeros(2) if base is None else base
    L1, L2 = p.len_tibia, p.len_femur
    th_t = q0 + q1 + q2  # stance tibia, "up" angle from the foot
    th_f = q0 + q2  # stance femur, "up" angle from the knee
    ps_f = q3 - q0  # swing femur, "down" angle from the hip
    ps_t = q3 - q0 - q4  # swing tibia, "down" angle from the knee
    stance_knee = base + L1 * _up(th_t)
    hip = stance_knee + L2 * _up(th_f)
    swing_knee = hip + L2 * _down(ps_f)
    swing_foot = swing_knee + L1 * _down(ps_t)
    coms = (
        hip + p.com_torso * _up(q0),
        hip - p.com_femur * _up(th_f),
        stance_knee - p.com_tibia * _up(th_t),
        hip + p.com_femur * _down(ps_f),
        swing_knee + p.com_tibia * _down(ps_t),
    )
    # (sin a, cos a) turns clockwise with a; (sin a, -cos a) turns counter-clockwise with a.
    angles_ccw = (-q0, -th_f, -th_t, ps_f, ps_t)
    return Kinematics(base, stance_knee, hip, swing_knee, swing_foot, hip + p.len_torso * _up(q0), coms, angles_ccw)


class PlantSymbols:
    """The plant's parameters as the entries of one CasADi symbol (``layout.PLANT``), read like ``BipedParams``.

    What ``Biped.parametric`` builds on, so the same derivation gives Functions of a run-time parameter vector: the
    compiled walk's one library serves every plant. The inertias are central (``PLANT``'s convention).

    Parameters
    ----------
    theta : casadi.SX
        The symbol, ``layout.PLANT.size`` entries.

    Attributes
    ----------
    theta : casadi.SX
        As given; each ``PLANT`` name (``m_torso``, ...) is an attribute holding its entry.
    """

    def __init__(self, theta: ca.SX):
        from workbench.core.layout import PLANT

        self.theta = theta
        for name in PLANT.names:
            setattr(self, name, PLANT.part(theta, name))

    def central_inertia(self, link: str):
        """The link's central inertia.

        Parameters
        ----------
        link : {"torso", "femur", "tibia"}
            Which link.

        Returns
        -------
        casadi.SX
            Its entry of the symbol.
        """
        return getattr(self, f"inertia_{link}")

    @property
    def total_mass(self):
        """The whole robot's mass (an expression)."""
        return self.m_torso + 2 * (self.m_femur + self.m_tibia)

    @property
    def leg_length(self):
        """L1 + L2 (an expression)."""
        return self.len_femur + self.len_tibia


def _link_masses(p: BipedParams):
    m = (p.m_torso, p.m_femur, p.m_tibia, p.m_femur, p.m_tibia)
    inertia = tuple(p.central_inertia(k) for k in ("torso", "femur", "tibia", "femur", "tibia"))
    return m, inertia


def _energies(p: BipedParams, kin: Kinematics, x: ca.SX, dx: ca.SX):
    """Kinetic and potential energy of the five links for generalised coordinates x (5 or 7 of them)."""
    m, inertia = _link_masses(p)
    kinetic = 0
    potential = 0
    for mi, ii, com, ang in zip(m, inertia, kin.coms, kin.angles_ccw):
        v = ca.jtimes(com, x, dx)
        w = ca.jtimes(ang, x, dx)
        kinetic += 0.5 * mi * ca.dot(v, v) + 0.5 * ii * w * w
        potential += mi * p.gravity * com[1]
    return kinetic, potential


def _angular_momentum(p: BipedParams, kin: Kinematics, x, dx, point):
    m, inertia = _link_masses(p)
    h = 0
    for mi, ii, com, ang in zip(m, inertia, kin.coms, kin.angles_ccw):
        r = com - point
        v = ca.jtimes(com, x, dx)
        h += mi * (r[0] * v[1] - r[1] * v[0]) + ii * ca.jtimes(ang, x, dx)
    return h


def _lagrange(kinetic, potential, x, dx):
    """D(x), C(x, dx) (the Coriolis/centrifugal vector) and G(x) from the energies."""
    D = ca.hessian(kinetic, dx)[0]
    C = ca.jtimes(ca.mtimes(D, dx), x, dx) - ca.gradient(kinetic, x)
    G = ca.gradient(potential, x)
    return ca.simplify(D), C, G


class Biped:
    """Symbolic model of the biped: single support (5 DOF), the floating 7-DOF model and the impact map.

    Built once from the energies by the Lagrangian (nothing typed by hand). Every attribute but ``params`` is a
    ``casadi.Function``: callable with numpy arrays (it returns ``casadi.DM``), differentiable, embeddable in an NLP
    and ready for code generation. q = [q1, q2, q3, q4, q0] (rad) and dq (rad/s) are 5-vectors (``COORDINATES``);
    qc = [q, x_s, y_s] are the floating model's 7 coordinates (``layout.FLOATING``), the stance foot at (x_s, y_s).

    Parameters
    ----------
    params : BipedParams, optional
        The robot's geometry and inertia; default Table I (``BipedParams.paper()``).
    _symbols : PlantSymbols, optional
        Internal (``Biped.parametric``): build on these symbols, every Function taking them as a last input.

    Attributes
    ----------
    params : BipedParams
        The parameters the model was built with.
    mass_matrix : casadi.Function
        ``mass_matrix(q) -> D``: D(q) of eq 1 (5x5, symmetric positive definite, kg m^2).
    coriolis : casadi.Function
        ``coriolis(q, dq) -> C``: the Coriolis and centrifugal VECTOR of eq 1 (5, N m), not a matrix.
    gravity : casadi.Function
        ``gravity(q) -> G``: the gravity vector of eq 1 (5, N m).
    energy : casadi.Function
        ``energy(q, dq) -> (kinetic, potential)`` (J); the potential is zero at the stance foot's height.
    forward_dynamics : casadi.Function
        ``forward_dynamics(q, dq, tau, torso_couple) -> ddq``: solves D ddq + C + G = [tau, torso_couple]; ``tau``
        (4, N m) are the couples at q1..q4, ``torso_couple`` (N m) an external couple on the torso (+ pitches it
        forward).
    ground_reaction : casadi.Function
        ``ground_reaction(q, dq, ddq) -> grf``: the stance-foot force (x, y) on the robot (N), total mass times the
        centre of mass's acceleration plus gravity; grf[1] < 0 means a point foot would lift off.
    kinematics : casadi.Function
        ``kinematics(q) -> (stance_knee, hip, swing_knee, swing_foot, torso_top, coms, com)``: positions (m, 2x1);
        ``coms`` is 2x5 in the order of ``LINKS``, ``com`` the whole robot's centre of mass.
    hip : casadi.Function
        ``hip(q, dq) -> (p, v)``: the hip's position (m) and velocity (m/s).
    swing_foot : casadi.Function
        ``swing_foot(q, dq) -> (p, v)``: the swing foot's position (m) and velocity (m/s); p[1] is its height.
    angular_momentum : casadi.Function
        ``angular_momentum(q, dq, point) -> h``: about ``point`` (2, m), counter-clockwise (kg m^2/s).
    floating_mass_matrix : casadi.Function
        ``floating_mass_matrix(qc) -> Dc``: the 7x7 mass matrix of the floating model (eqs 2-3).
    floating_bias : casadi.Function
        ``floating_bias(qc, dqc) -> f``: Cc + Gc of the floating model (7).
    swing_foot_jacobian : casadi.Function
        ``swing_foot_jacobian(qc) -> J``: d(swing foot position)/d qc (2x7), the constraint of eqs 4-6.
    stance_foot_jacobian : casadi.Function
        ``stance_foot_jacobian(qc) -> J``: d(stance foot position)/d qc (2x7).
    floating_angular_momentum : casadi.Function
        ``floating_angular_momentum(qc, dqc, point) -> h``: as ``angular_momentum``, on the floating model.
    floating_energy : casadi.Function
        ``floating_energy(qc, dqc) -> (kinetic, potential)``: as ``energy``, on the floating model.
    impact_map : casadi.Function
        ``impact_map(q, dq) -> (dqc_plus, impulse)``: eq 7 before relabelling; ``dqc_plus`` is the floating model's
        post-impact velocity (7), ``impulse`` (2, N s) the one on the new stance foot.
    relabel : casadi.Function
        ``relabel(q, dq) -> (q_new, dq_new)``: the legs exchange roles (``impact.RELABEL``).
    impact : casadi.Function
        ``impact(q, dq) -> (q_plus, dq_plus, impulse)``: eq 7, then relabelling: the state the next step starts from.

    See Also
    --------
    workbench.model.impact : the impact map's equations.

    Examples
    --------
    >>> import numpy as np
    >>> biped = Biped()
    >>> q, dq = np.zeros(5), np.zeros(5)       # upright, both legs straight, at rest
    >>> D = np.array(biped.mass_matrix(q))
    >>> D.shape, bool(np.allclose(D, D.T))
    ((5, 5), True)
    >>> kinetic, potential = biped.energy(q, dq)
    >>> float(kinetic), round(float(potential), 3)
    (0.0, 670.376)
    >>> ddq = biped.forward_dynamics(q, dq, np.zeros(4), 0.0)     # released: every joint accelerates
    >>> ddq.shape
    (5, 1)
    """

    def __init__(self, params: BipedParams | None = None, *, _symbols: PlantSymbols | None = None):
        from workbench.model.impact import build_impact_functions

        if _symbols is None:
            self.params = p = params or BipedParams.paper()
            extra, extra_names = [], []
        else:
            self.params, p = None, _symbols
            extra, extra_names = [_symbols.theta], ["plant"]

        def Function(name, ins, outs, in_names, out_names):  # noqa: N802 - ca.Function, with the parameters appended
            return ca.Function(name, [*ins, *extra], outs, [*in_names, *extra_names], out_names)

        q = ca.SX.sym("q", 5)
        dq = ca.SX.sym("dq", 5)
        ddq = ca.SX.sym("ddq", 5)
        tau = ca.SX.sym("tau", 4)
        couple = ca.SX.sym("torso_couple")
        point = ca.SX.sym("point", 2)
        kin = symbolic_kinematics(p, q)
        kinetic, potential = _energies(p, kin, q, dq)
        D, C, G = _lagrange(kinetic, potential, q, dq)

        self.mass_matrix = Function("mass_matrix", [q], [D], ["q"], ["D"])
        self.coriolis = Function("coriolis", [q, dq], [C], ["q", "dq"], ["C"])
        self.gravity = Function("gravity", [q], [G], ["q"], ["G"])
        self.energy = Function("energy", [q, dq], [kinetic, potential], ["q", "dq"], ["kinetic", "potential"])
        U = ca.vertcat(tau, couple)
        # D is symmetric positive definite: its LDL^T factorisation solves with a quarter of the operations of the
        # generic symbolic solve (and a Jacobian a third smaller), which the compiled walk of a plant off the model
        # evaluates at every stage
        D_ldl, Lt_ldl, perm = ca.ldl(D)
        self.forward_dynamics = Function(
            "forward_dynamics", [q, dq, tau, couple], [ca.ldl_solve(U - C - G, D_ldl, Lt_ldl, perm)],
            ["q", "dq", "tau", "torso_couple"], ["ddq"])

        m, _ = _link_masses(p)
        com = sum(mi * c for mi, c in zip(m, kin.coms)) / p.total_mass
        # Newton for the whole robot: F_foot + m g = m a_com (the only external force in single support).
        a_com = ca.jtimes(com, q, ddq) + ca.jtimes(ca.jtimes(com, q, dq), q, dq)
        grf = p.total_mass * (a_com + ca.vertcat(0, p.gravity))
        self.ground_reaction = Function("ground_reaction", [q, dq, ddq], [grf], ["q", "dq", "ddq"], ["grf"])

        coms = ca.horzcat(*kin.coms)
        self.kinematics = Function(
            "kinematics", [q], [kin.stance_knee, kin.hip, kin.swing_knee, kin.swing_foot, kin.torso_top, coms, com],
            ["q"], ["stance_knee", "hip", "swing_knee", "swing_foot", "torso_top", "coms", "com"])
        self.hip = Function("hip", [q, dq], [kin.hip, ca.jtimes(kin.hip, q, dq)], ["q", "dq"], ["p", "v"])
        self.swing_foot = Function(
            "swing_foot", [q, dq], [kin.swing_foot, ca.jtimes(kin.swing_foot, q, dq)], ["q", "dq"], ["p", "v"])
        self.angular_momentum = Function(
            "angular_momentum", [q, dq, point], [_angular_momentum(p, kin, q, dq, point)],
            ["q", "dq", "point"], ["h"])

        # The 7-DOF floating model of eqs 2-3: qc = [q1..q4, q0, x_s, y_s].
        qc = ca.SX.sym("qc", 7)
        dqc = ca.SX.sym("dqc", 7)
        kin_c = symbolic_kinematics(p, FLOATING.part(qc, "q"), FLOATING.part(qc, "foot"))
        kinetic_c, potential_c = _energies(p, kin_c, qc, dqc)
        Dc, Cc, Gc = _lagrange(kinetic_c, potential_c, qc, dqc)
        J = ca.jacobian(kin_c.swing_foot, qc)
        self.floating_mass_matrix = Function("floating_mass_matrix", [qc], [Dc], ["qc"], ["Dc"])
        self.floating_bias = Function("floating_bias", [qc, dqc], [Cc + Gc], ["qc", "dqc"], ["f"])
        self.swing_foot_jacobian = Function("swing_foot_jacobian", [qc], [J], ["qc"], ["J"])
        self.stance_foot_jacobian = Function(
            "stance_foot_jacobian", [qc], [ca.jacobian(kin_c.stance_foot, qc)], ["qc"], ["J"])
        self.floating_angular_momentum = Function(
            "floating_angular_momentum", [qc, dqc, point], [_angular_momentum(p, kin_c, qc, dqc, point)],
            ["qc", "dqc", "point"], ["h"])
        self.floating_energy = Function(
            "floating_energy", [qc, dqc], [kinetic_c, potential_c], ["qc", "dqc"], ["kinetic", "potential"])

        self.impact_map, self.relabel, self.impact = build_impact_functions(Dc, J, qc, dqc, extra)

    @classmethod
    def parametric(cls) -> Biped:
        """The model with the plant's parameters as a run-time input: every Function takes a last input ``plant``.

        ``plant`` is ``BipedParams.as_vector()`` (``layout.PLANT``: central inertias), so one Function (and one
        compiled library) serves every plant. ``params`` is None. :meth:`bind` gives a view that supplies ``plant``.

        Returns
        -------
        Biped
            The parametric model.

        Examples
        --------
        >>> import numpy as np
        >>> from workbench.model.params import BipedParams
        >>> p = BipedParams(m_torso=55.0)
        >>> q = np.linspace(-0.3, 0.3, 5)
        >>> D1 = np.array(Biped.parametric().mass_matrix(q, p.as_vector()))
        >>> bool(np.allclose(D1, np.array(Biped(p).mass_matrix(q))))
        True
        """
        from workbench.core.layout import PLANT

        return cls(_symbols=PlantSymbols(ca.SX.sym("plant", PLANT.size)))

    def bind(self, theta) -> BoundBiped:
        """A view of this parametric model whose Functions take ``theta`` as their ``plant`` input.

        Parameters
        ----------
        theta : casadi.SX or array_like
            The plant's parameters (``layout.PLANT``): a symbol (to build Functions of it) or numbers.

        Returns
        -------
        BoundBiped
            Called like a ``Biped`` (``bound.mass_matrix(q)``).

        Raises
        ------
        ValueError
            This model is not parametric.
        """
        if self.params is not None:
            raise ValueError("bind() is for Biped.parametric(); this Biped has fixed parameters")
        return BoundBiped(self, theta)

    def __repr__(self) -> str:
        return f"Biped({self.params!r})" if self.params is not None else "Biped.parametric()"


class BoundBiped:
    """A parametric ``Biped`` with its ``plant`` input supplied: called like a ``Biped`` (what the closed loop and the
    controller's law compose), its Functions' values depending on ``theta``.

    Parameters
    ----------
    biped : Biped
        A ``Biped.parametric()``.
    theta : casadi.SX or array_like
        The plant's parameters (``layout.PLANT``).

    Attributes
    ----------
    biped : Biped
        The parametric model.
    params : None
        No fixed parameters.
    theta : casadi.SX or array_like
        As given.
    """

    def __init__(self, biped: Biped, theta):
        self.biped, self.theta, self.params = biped, theta, None

    def __getattr__(self, name: str):
        fn = getattr(self.biped, name)
        if not isinstance(fn, ca.Function):
            raise AttributeError(name)
        theta = self.theta
        return lambda *args: fn(*args, theta)

    def __repr__(self) -> str:
        return f"BoundBiped({self.theta!r})"
