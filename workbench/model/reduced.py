"""The closed loop on the sliding surfaces (paper section 5), as CasADi expressions: the pieces of ``Stability``.

On s = 0 the closed loop reduces to the 6-state x = [e_a (4), e0, de0] with e = q - q_d:

    de_a  = -lam_a e_a - lam0 e0 - alpha0 de0                       (eq 36, first order)
    dde0  = ddq0(q, dq) - ddq0_d                                    (eq 37)

where q = q_d + [e_a, e0], dq = dq_d + [de_a, de0] and ddq0 is the torso acceleration of the control law of eq 30
without its robustness term (``control.sliding_mode_law(..., robust=False)``: the formula is written once, there).
A(t) is the Jacobian of this field with respect to x (:func:`field_expr`, :func:`jacobian_expr`).

Two faster routes give the same A at x = 0 from a few gait-only numbers per sample, so that later evaluations
(margins, Ipopt) only touch a small rational expression in the gains:

- the Taylor data (``TAYLOR``, :func:`taylor_data_expr`): evaluating ``sliding_mode_law`` on the first-order Taylor
  models of D and f = C + G about the reference point gives exactly the same Jacobian at x = 0
  (:func:`data_route_expr`);
- the closed form (``GAIT_NUMBERS``, :func:`gait_numbers_expr`): the last row of A written out by hand
  (:func:`torso_row_expr`), rows 1-5 from the gains (:func:`structured_A_expr`) and the characteristic polynomial
  by elimination (:func:`structured_charpoly_expr`).

The tests hold the three routes equal.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from workbench.core.errors import ParameterError
from workbench.core.layout import GAINS, Q0, SURFACE, Layout
from workbench.model.biped import Biped
from workbench.model.control import N_GAIN_PARAMS, SurfaceGains, sliding_mode_law

__all__ = [
    "REDUCED", "N_STATES", "STATE_LABELS", "GAIT_NUMBERS", "N_COEF", "TAYLOR", "field_expr",
    "jacobian_expr", "taylor_data_expr", "data_route_expr", "gait_numbers_expr", "torso_row_expr",
    "structured_A_expr", "structured_charpoly_expr", "as_gains", "gain_vector",
]

#: The reduced state on s = 0 (eq 36): e_a (4), e0, de0.
REDUCED = Layout("reduced", [("e_a", 4), ("e0", 1), ("de0", 1)])
#: Size of the reduced state, 6.
N_STATES = REDUCED.size
#: A name per reduced state, for tables and plots.
STATE_LABELS = ("e1", "e2", "e3", "e4", "e0", "de0")
#: Gait-only numbers per sample of the closed form of A: D00, Da0 (4), d[D00, Da0]/dq (5x5), r0, dr/dq, dr/ddq.
GAIT_NUMBERS = Layout("gait_numbers", [("D00", 1), ("Da0", 4), ("dD", 25), ("r0", 1), ("dr_dq", 5), ("dr_ddq", 5)])
#: Number of gait numbers per sample of the closed form (``torso_row_expr``), 41.
N_COEF = GAIT_NUMBERS.size
#: The Taylor data of one sample (``data_route_expr``): D, dD/dq, f, df/dq, df/ddq, ddq_d (and q0_d).
TAYLOR = Layout("taylor", [("D", 25), ("dD", 125), ("f", 5), ("df_dq", 25), ("df_ddq", 25), ("ddq_d", 5),
                           ("q0_d", 1)])


def _surface(gains):
    """lam_a, lam0, alpha0 of a packed gain vector (the only gains that enter A)."""
    return (GAINS.part(gains, n) for n in SURFACE.names)


def _field(x, gains, ddq_d, dynamics):
    """The 6-state field on s = 0 and the law, for ``dynamics(e, de) -> (D, f)``."""
    lam_a, lam0, alpha0 = _surface(gains)
    e_a, e0, de0 = (REDUCED.part(x, n) for n in REDUCED.names)
    de_a = -lam_a * e_a - lam0 * e0 - alpha0 * de0  # eq 36
    e = ca.vertcat(e_a, e0)
    de = ca.vertcat(de_a, de0)
    D, f = dynamics(e, de)
    law = sliding_mode_law(D, f, e, de, ddq_d, gains, robust=False)
    return ca.vertcat(de_a, de0, law["ddq0"] - ddq_d[Q0]), law


def field_expr(model: Biped, x, gains, q_d, dq_d, ddq_d):
    """The reduced field on s = 0 (eqs 36-37) about a reference point, with the controller's model.

    Parameters
    ----------
    model : Biped
        The controller's model (the plant equals it).
    x : casadi.SX
        The reduced state [e_a (4), e0, de0] (6, ``REDUCED``).
    gains : casadi.SX
        The packed gains (21); only lam_a, lam0 and alpha0 enter.
    q_d, dq_d, ddq_d : casadi.SX
        The reference point (5 each).

    Returns
    -------
    dx : casadi.SX
        The field (6).
    law : dict of casadi.SX
        The control law's expressions there (``control.sliding_mode_law``; ``det_M`` among them).
    """
    def dynamics(e, de):
        q, dq = q_d + e, dq_d + de
        return model.mass_matrix(q), model.coriolis(q, dq) + model.gravity(q)

    return _field(x, gains, ddq_d, dynamics)


def jacobian_expr(F, x):
    """d F / d x of the reduced field; the last row (the torso, the only costly one) by one reverse sweep.

    Parameters
    ----------
    F : casadi.SX
        The field (6), e.g. from :func:`field_expr`.
    x : casadi.SX
        The reduced state it depends on (6).

    Returns
    -------
    casadi.SX
        The 6x6 Jacobian A (a reverse sweep for the last row is about 3x cheaper than forward).
    """
    return ca.vertcat(ca.jacobian(F[:N_STATES - 1], x), ca.gradient(F[N_STATES - 1], x).T)


def _model_symbols(model: Biped):
    """Symbols q, dq (5 each) and the model's D(q) and f(q, dq) = C + G in them."""
    q, dq = ca.SX.sym("q", 5), ca.SX.sym("dq", 5)
    return q, dq, model.mass_matrix(q), model.coriolis(q, dq) + model.gravity(q)


def taylor_data_expr(model: Biped, q_d, dq_d, ddq_d):
    """The gait-only numbers of one sample for :func:`data_route_expr` (``TAYLOR`` layout).

    Parameters
    ----------
    model : Biped
        The controller's model.
    q_d, dq_d, ddq_d : casadi.SX
        The reference point (5 each), e.g. ``gait.reference(t)``.

    Returns
    -------
    casadi.SX
        D, dD/dq, f = C + G, df/dq, df/ddq at (q_d, dq_d), then ddq_d and q0_d (``TAYLOR.size``).
    """
    q, dq, D, f = _model_symbols(model)
    taylor = ca.Function("taylor", [q, dq], [ca.vertcat(
        ca.vec(D), ca.vec(ca.jacobian(ca.vec(D), q)), f, ca.vec(ca.jacobian(f, q)), ca.vec(ca.jacobian(f, dq)))])
    return ca.vertcat(taylor(q_d, dq_d), ddq_d, q_d[Q0])


def data_route_expr(p, gains):
    """A at x = 0 from the Taylor data of a sample: ``sliding_mode_law`` on first-order models of D and f.

    Parameters
    ----------
    p : casadi.SX
        The Taylor data (``TAYLOR`` layout, from :func:`taylor_data_expr`).
    gains : casadi.SX
        The packed gains (21).

    Returns
    -------
    A : casadi.SX
        The 6x6 Jacobian of the reduced field at x = 0, the same as that of :func:`field_expr`.
    det_M : casadi.SX
        det M of eq 31 at the sample.
    D00 : casadi.SX
        The torso entry of the mass matrix at the sample.
    """
    x = ca.SX.sym("x", N_STATES)
    tp = TAYLOR.split(p)
    D0, dD, f0 = ca.reshape(tp["D"], 5, 5), ca.reshape(tp["dD"], 25, 5), tp["f"]
    dfq, dfdq = ca.reshape(tp["df_dq"], 5, 5), ca.reshape(tp["df_ddq"], 5, 5)

    def dynamics(e, de):
        return D0 + ca.reshape(ca.mtimes(dD, e), 5, 5), f0 + ca.mtimes(dfq, e) + ca.mtimes(dfdq, de)

    F, law = _field(x, gains, tp["ddq_d"], dynamics)
    zero = ca.DM.zeros(N_STATES)
    return ca.substitute(jacobian_expr(F, x), x, zero), ca.substitute(law["det_M"], x, zero), D0[Q0, Q0]


def gait_numbers_expr(model: Biped, q_d, dq_d, ddq_d):
    """The ``N_COEF`` gait numbers of one sample for the closed form (``GAIT_NUMBERS`` layout).

    Parameters
    ----------
    model : Biped
        The controller's model.
    q_d, dq_d, ddq_d : casadi.SX
        The reference point (5 each).

    Returns
    -------
    casadi.SX
        [D00, Da0 (4), d[D00, Da0]/dq (5x5, column-major), r0, dr/dq (5), dr/ddq (5)] with r = f0 + D[0, :] ddq_d
        (index 0 here meaning the torso row), for :func:`torso_row_expr`.
    """
    q, dq, D, f = _model_symbols(model)
    a = ca.SX.sym("ddq_d", 5)
    r = f[Q0] + ca.dot(D[Q0, :].T, a)
    den_parts = ca.vertcat(D[Q0, Q0], D[:Q0, Q0])
    coef = ca.vertcat(den_parts, ca.vec(ca.jacobian(den_parts, q)), r, ca.gradient(r, q), ca.gradient(r, dq))
    return ca.Function("coef", [q, dq, a], [coef])(q_d, dq_d, ddq_d)


def torso_row_expr(c, gains):
    """The last row of A (d dde0 / dx at x = 0) in closed form from the ``N_COEF`` gait numbers of a sample.

    On s = 0 the law makes the actuated accelerations ddq_a = ddq_a^d + dde_a with dde_a = -lam_a de_a - lam0 de0
    - alpha0 dde0 (eq 36 differentiated), and the torso row of the dynamics, Da0 . ddq_a + D00 ddq0 + f0 = 0, then
    gives dde0 = N(x) / den(x) with den = D00 - alpha0 . Da0 = D00 det M and N = -r + Da0 . (lam_a de_a + lam0 de0),
    r = f0 + D[0, :] ddq_d. Differentiating at x = 0 (where de_a = 0) needs only the numbers
    c = [D00, Da0 (4), d[D00, Da0]/dq (5x5, column-major), r0, dr/dq (5), dr/ddq (5)] of the sample. This is an
    independent route to :func:`data_route_expr` (which differentiates ``sliding_mode_law`` itself).

    Parameters
    ----------
    c : casadi.SX
        The gait numbers of the sample (``N_COEF``, ``GAIT_NUMBERS`` layout; ``Stability.coefficients``).
    gains : casadi.SX
        The packed gains (21); only lam_a, lam0 and alpha0 enter.

    Returns
    -------
    row : casadi.SX
        The last row of A (6).
    det_M : casadi.SX
        den / D00 = det M of eq 31 at the sample.
    """
    lam_a, lam0, alpha0 = _surface(gains)
    D00, Da0, dD, r0, rq, rdq = (GAIT_NUMBERS.part(c, n) for n in GAIT_NUMBERS.names)
    J = ca.reshape(dD, 5, 5)
    den = D00 - ca.dot(Da0, alpha0)
    dden = (J[0, :] - ca.mtimes(alpha0.T, J[1:5, :])).T
    w = rdq[:4] - Da0 * lam_a
    row = ca.vertcat(-rq[:4] + w * lam_a, -rq[4] + ca.dot(w, lam0), ca.dot(w, alpha0) - rdq[4] + ca.dot(Da0, lam0))
    return row / den + r0 * ca.vertcat(dden, 0) / den ** 2, den / D00


def structured_A_expr(row, gains):
    """A of the reduced system: rows 1-4 from the gains (eq 36), row 5 de0, ``row`` last.

    Parameters
    ----------
    row : casadi.SX
        The last row of A (6), e.g. from :func:`torso_row_expr`.
    gains : casadi.SX
        The packed gains (21); lam_a, lam0 and alpha0 fill rows 1-4.

    Returns
    -------
    casadi.SX
        The 6x6 matrix.
    """
    lam_a, lam0, alpha0 = _surface(gains)
    A = ca.SX.zeros(N_STATES, N_STATES)
    for i in range(4):
        A[i, i] = -lam_a[i]
        A[i, 4] = -lam0[i]
        A[i, 5] = -alpha0[i]
    A[4, 5] = 1
    for j in range(N_STATES):
        A[5, j] = row[j]
    return A


def _pmul(p, q):
    out = [0] * (len(p) + len(q) - 1)
    for i, x in enumerate(p):
        for j, y in enumerate(q):
            out[i + j] = out[i + j] + x * y
    return out


def structured_charpoly_expr(row, gains, sigma=0):
    """[b6..b0] (monic) of A + sigma I for A of the reduced system (:func:`structured_A_expr`).

    Eliminating e_i = -(lam0_i + alpha0_i u) e0 / (u + lam_i) from (u I - A) v = 0, u = s - sigma:
    det = prod_j (u + lam_j) (u^2 - a5 u - a4) + sum_i a_i (lam0_i + alpha0_i u) prod_{j != i} (u + lam_j),
    a = ``row``. About 100 operations instead of Faddeev-LeVerrier's dense products (tested against numpy.poly).

    Parameters
    ----------
    row : casadi.SX
        The last row of A (6), e.g. from ``torso_row_expr``.
    gains : casadi.SX
        The packed gains (21); lam_a, lam0 and alpha0 fill rows 1-4.
    sigma : casadi.SX or float, optional
        The shift (1/s); 0 gives A's own polynomial. All roots of the shifted polynomial in the left half-plane
        means every eigenvalue of A has Re < -sigma.

    Returns
    -------
    casadi.SX
        [b6, ..., b0] (7), monic.

    Examples
    --------
    >>> from workbench.model.control import SurfaceGains
    >>> g = SurfaceGains.paper().as_vector()
    >>> row = ca.DM([1.0, -2.0, 0.5, 3.0, 40.0, -5.0])
    >>> A = np.array(ca.evalf(structured_A_expr(row, g)))
    >>> b = np.array(ca.evalf(structured_charpoly_expr(row, g, 0.5))).ravel()
    >>> bool(np.allclose(b, np.poly(A + 0.5 * np.eye(6))))       # the polynomial of A + sigma I
    True
    """
    lam_a, lam0, alpha0 = _surface(gains)
    lin = [[lam_a[j] - sigma, 1] for j in range(4)]
    p = [sigma ** 2 + row[5] * sigma - row[4], -(row[5] + 2 * sigma), 1]
    for j in range(4):
        p = _pmul(p, lin[j])
    for i in range(4):
        term = [row[i] * (lam0[i] - alpha0[i] * sigma), row[i] * alpha0[i]]
        for j in range(4):
            if j != i:
                term = _pmul(term, lin[j])
        p = [p[k] + (term[k] if k < len(term) else 0) for k in range(7)]
    return ca.vertcat(*p[::-1])


def as_gains(gains) -> SurfaceGains:
    """``SurfaceGains`` from gains given either way.

    Parameters
    ----------
    gains : SurfaceGains or array_like
        The gains, or their packed 21-vector (``SurfaceGains.as_vector``).

    Returns
    -------
    SurfaceGains
        ``gains`` itself, or the gains of the vector.
    """
    if isinstance(gains, SurfaceGains):
        return gains
    return SurfaceGains.from_vector(gains)


def gain_vector(gains) -> np.ndarray:
    """The packed 21-vector of gains given either way, its size checked.

    Parameters
    ----------
    gains : SurfaceGains or array_like
        The gains, or their packed vector.

    Returns
    -------
    numpy.ndarray
        (21,) ``SurfaceGains.as_vector()``.

    Raises
    ------
    ParameterError
        A vector that does not have 21 entries.
    """
    if isinstance(gains, SurfaceGains):
        return gains.as_vector()
    v = np.asarray(gains, dtype=float).ravel()
    if v.size != N_GAIN_PARAMS:
        raise ParameterError(f"`gains` vector has {v.size} entries, expected {N_GAIN_PARAMS} (SurfaceGains.as_vector)")
    return v
