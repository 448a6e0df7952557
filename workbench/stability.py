"""Frozen-time stability of the sliding phase (paper section 5, as pinned in ``docs/conventions.md``).

On the sliding surfaces (s = 0) the closed loop reduces to the 6-state x = [e_a (4), e0, de0] with e = q - q_d:

    de_a  = -lam_a e_a - lam0 e0 - alpha0 de0                       (eq 36, first order)
    dde0  = ddq0(q, dq) - ddq0_d                                    (eq 37)

where q = q_d + [e_a, e0], dq = dq_d + [de_a, de0] and ddq0 is the torso acceleration of the control law of eq 30
without its robustness term (``control.sliding_mode_law(..., robust=False)``: the formula is written once, there).
A(t) is the Jacobian of this field with respect to x (CasADi AD), at x = 0 along the reference or at the error
state of a simulated walk (the paper's Fig. 2). Its characteristic polynomial b6 s^6 + ... + b0 (monic here,
b6 = 1: the paper's b6 is a positive configuration-dependent factor, which changes no sign) gives the 13 Hurwitz
quantities h1..h13 (the Routh rows of the spec); sigma(t) = -max Re eig A(t) is the eigenvalue margin.

Speed: A(t) depends on the gait only through a handful of numbers per sample (D, its derivative, f = C + G and its
derivatives, ddq_d at the reference point). Evaluating ``sliding_mode_law`` on the first-order Taylor models of D and f
about the reference point gives exactly the same Jacobian at x = 0, so ``A_from_data(data, gains)`` is a small
rational expression in the gains with the per-sample numbers as an input: they are computed once per sample
(``Stability.data(ts)``) and every later evaluation (margins, Ipopt) only touches that small expression.

What this proves, and what not: eigenvalues of A(t) with negative real parts at every frozen t do not by themselves
prove stability of the time-varying, hybrid closed loop; the step-to-step (Poincare) map is the real test.
"""

from __future__ import annotations

import functools
import json
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .control import N_GAIN_PARAMS, SurfaceGains, sliding_mode_law
from .errors import ParameterError
from .gait import Gait
from .layout import GAINS, Q0, SURFACE, Layout
from .model import Biped

__all__ = [
    "Stability", "HurwitzResult", "N_STATES", "N_HURWITZ", "HURWITZ_LABELS", "HURWITZ_DEGREES",
    "charpoly_expr", "routh_expr", "hurwitz_verdict", "stability_analysis", "hurwitz_margin",
    "hurwitz_along_reference", "hurwitz_along_walk", "hurwitz_of_walk", "margin_of_matrices",
    "torso_row_expr", "structured_charpoly_expr", "N_COEF",
]

#: the reduced state on s = 0 (eq 36)
REDUCED = Layout("reduced", [("e_a", 4), ("e0", 1), ("de0", 1)])
#: Size of the reduced state, 6.
N_STATES = REDUCED.size
#: Number of Hurwitz quantities h1..h13.
N_HURWITZ = 13
#: h1..h7 = b6..b0, h8..h13 = c1, c2, d1, d2, e1, f1 (Routh rows of the spec).
HURWITZ_LABELS = ("b6", "b5", "b4", "b3", "b2", "b1", "b0", "c1", "c2", "d1", "d2", "e1", "f1")
#: Physical degree of each h in 1/s (b_k ~ s^-(6-k)); h / omega^degree is dimensionless.
HURWITZ_DEGREES = (0, 1, 2, 3, 4, 5, 6, 2, 4, 3, 5, 4, 5)
#: Indices (0-based) of the Routh array's first column among h1..h13: b6, b5, c1, d1, e1, f1 (and b0).
ROUTH_FIRST_COLUMN = (0, 1, 7, 9, 11, 12, 6)
STATE_LABELS = ("e1", "e2", "e3", "e4", "e0", "de0")
#: Gait-only numbers per sample of the closed form of A: D00, Da0 (4), d[D00, Da0]/dq (5x5), r0, dr/dq, dr/ddq.
GAIT_NUMBERS = Layout("gait_numbers", [("D00", 1), ("Da0", 4), ("dD", 25), ("r0", 1), ("dr_dq", 5), ("dr_ddq", 5)])
#: Number of gait numbers per sample of the closed form (``torso_row_expr``), 41.
N_COEF = GAIT_NUMBERS.size
#: the Taylor data of one sample for ``A_from_data``: D, dD/dq, f, df/dq, df/ddq, ddq_d (and q0_d)
TAYLOR = Layout("taylor", [("D", 25), ("dD", 125), ("f", 5), ("df_dq", 25), ("df_ddq", 25), ("ddq_d", 5),
                           ("q0_d", 1)])


# ---------------------------------------------------------------------------------------------------------------
# Symbolic building blocks
# ---------------------------------------------------------------------------------------------------------------

def charpoly_expr(A):
    """Monic characteristic polynomial of a square matrix, by Faddeev-LeVerrier.

    det(sI - A) = sum_k b_k s^k, exact in exact arithmetic (only products and traces, no divisions but by k), so it
    is a smooth expression of A's entries that CasADi differentiates.

    Parameters
    ----------
    A : casadi.SX, casadi.MX or casadi.DM
        A square n x n matrix.

    Returns
    -------
    casadi.SX, casadi.MX or casadi.DM
        [b_n, ..., b_0] (n + 1), b_n = 1.

    Examples
    --------
    >>> A = ca.DM([[0, 1], [-2, -3]])           # eigenvalues -1 and -2: s^2 + 3 s + 2
    >>> np.array(charpoly_expr(A)).ravel().tolist()
    [1.0, 3.0, 2.0]
    """
    n = A.shape[0]
    coeffs = [ca.DM(1.0)]
    Mk = ca.DM.zeros(n, n)
    c_prev = ca.DM(1.0)
    for k in range(1, n + 1):
        Mk = ca.mtimes(A, Mk) + c_prev * ca.DM.eye(n)
        c_prev = -ca.trace(ca.mtimes(A, Mk)) / k
        coeffs.append(c_prev)
    return ca.vertcat(*coeffs)


def routh_expr(b):
    """The 13 Hurwitz quantities of a degree-6 polynomial, exactly as pinned in the spec (Routh rows, eqs 42-43).

    Parameters
    ----------
    b : casadi.SX, casadi.MX or casadi.DM
        The coefficients [b6, ..., b0] (7).

    Returns
    -------
    casadi.SX, casadi.MX or casadi.DM
        h1..h13 = b6..b0, c1, c2, d1, d2, e1, f1 (13, ``HURWITZ_LABELS``); the polynomial is Hurwitz when all are
        > 0 (``hurwitz_verdict``).

    Examples
    --------
    >>> h = np.array(routh_expr(ca.DM([1, 6, 15, 20, 15, 6, 1]))).ravel()    # (s + 1)^6
    >>> bool(hurwitz_verdict(h))
    True
    """
    b6, b5, b4, b3, b2, b1, b0 = (b[i] for i in range(7))
    c1 = (b5 * b4 - b6 * b3) / b5
    c2 = (b5 * b2 - b6 * b1) / b5
    d1 = (c1 * b3 - b5 * c2) / c1
    d2 = (c1 * b1 - b5 * b0) / c1
    e1 = (d1 * c2 - c1 * d2) / d1
    f1 = (e1 * d2 - d1 * b0) / e1
    return ca.vertcat(b6, b5, b4, b3, b2, b1, b0, c1, c2, d1, d2, e1, f1)


def hurwitz_verdict(h) -> np.ndarray:
    """True where all 13 quantities are strictly positive (and finite): the polynomial is Hurwitz.

    Parameters
    ----------
    h : array_like
        h1..h13 along the last axis, (..., 13).

    Returns
    -------
    numpy.ndarray of bool
        The verdict per row, shape (...).
    """
    h = np.asarray(h, dtype=float)
    return np.all(np.isfinite(h) & (h > 0), axis=-1)


def margin_of_matrices(A) -> np.ndarray:
    """The eigenvalue margin sigma = -max Re eig(A) of each matrix of a stack (numpy, batched LAPACK).

    Parameters
    ----------
    A : array_like
        A stack of square matrices, (..., n, n).

    Returns
    -------
    numpy.ndarray
        sigma (1/s), shape (...); > 0 where the matrix is Hurwitz.

    Examples
    --------
    >>> float(margin_of_matrices(np.diag([-1.0, -2.0])))
    1.0
    """
    return -np.linalg.eigvals(np.asarray(A, dtype=float)).real.max(axis=-1)


def _surface(gains):
    """lam_a, lam0, alpha0 of a packed gain vector (the only gains that enter A)."""
    return (GAINS.part(gains, n) for n in SURFACE.names)


def _jacobian(F, x):
    """d F / d x; the last row (the torso, the only costly one) by one reverse sweep (3x cheaper than forward)."""
    return ca.vertcat(ca.jacobian(F[:N_STATES - 1], x), ca.gradient(F[N_STATES - 1], x).T)


def _reduced_field(model: Biped, x, gains, q_d, dq_d, ddq_d, D_fun=None, f_fun=None):
    """The 6-state field on s = 0 and the law's det_M; D_fun(q_off), f_fun(q_off, dq_off) override the model."""
    lam_a, lam0, alpha0 = _surface(gains)
    e_a, e0, de0 = (REDUCED.part(x, n) for n in REDUCED.names)
    de_a = -lam_a * e_a - lam0 * e0 - alpha0 * de0  # eq 36
    e = ca.vertcat(e_a, e0)
    de = ca.vertcat(de_a, de0)
    if D_fun is None:
        q, dq = q_d + e, dq_d + de
        D = model.mass_matrix(q)
        f = model.coriolis(q, dq) + model.gravity(q)
    else:
        D, f = D_fun(e), f_fun(e, de)
    law = sliding_mode_law(D, f, e, de, ddq_d, gains, robust=False)
    return ca.vertcat(de_a, de0, law["ddq0"] - ddq_d[4]), law


def torso_row_expr(c, gains):
    """The last row of A (d dde0 / dx at x = 0) in closed form from the ``N_COEF`` gait numbers of a sample.

    On s = 0 the law makes the actuated accelerations ddq_a = ddq_a^d + dde_a with dde_a = -lam_a de_a - lam0 de0
    - alpha0 dde0 (eq 36 differentiated), and the torso row of the dynamics, Da0 . ddq_a + D00 ddq0 + f0 = 0, then
    gives dde0 = N(x) / den(x) with den = D00 - alpha0 . Da0 = D00 det M and N = -r + Da0 . (lam_a de_a + lam0 de0),
    r = f0 + D[0, :] ddq_d. Differentiating at x = 0 (where de_a = 0) needs only the numbers
    c = [D00, Da0 (4), d[D00, Da0]/dq (5x5, column-major), r0, dr/dq (5), dr/ddq (5)] of the sample. This is an
    independent route to ``A_from_data`` (which differentiates ``sliding_mode_law`` itself); the tests hold them equal.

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


def _structured_A(row, gains):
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
    """[b6..b0] (monic) of A + sigma I for A of the reduced system (rows 1-4 of eq 36, row 5 trivial, ``row`` last).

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


class Stability:
    """A(t), its characteristic polynomial and the Hurwitz quantities as ``casadi.Function`` objects.

    Build it with :func:`stability_analysis` (cached per parameter set). In every Function ``gains`` is the packed
    21-vector of ``SurfaceGains.as_vector()`` (only lam_a, lam0, alpha0 enter), t the time in the step (s), x the
    reduced state [e_a (4), e0, de0] (6) and A the 6x6 Jacobian of the reduced field.

    Parameters
    ----------
    gait : Gait, optional
        The reference; default ``Gait()``.
    model : Biped, optional
        The controller's model (A(t) is computed with the plant equal to it); default ``Biped(gait.biped)``.

    Attributes
    ----------
    gait : Gait
        The reference.
    model : Biped
        The controller's model.
    field : casadi.Function
        ``field(t, x, gains) -> dx``: the reduced field on s = 0 (eqs 36-37).
    jacobian : casadi.Function
        ``jacobian(t, x, gains) -> A``: its Jacobian at any x.
    A_reference : casadi.Function
        ``A_reference(t, gains) -> A``: at x = 0, along the reference.
    A_state : casadi.Function
        ``A_state(t, q, dq, gains) -> A``: at the error state of a walk's (q, dq) (the walk's de_a is not used: on
        s = 0 it is fixed by eq 36).
    error_state : casadi.Function
        ``error_state(t, q, dq) -> x``: that error state, [q_a - q_a^d, q0 - q0^d, dq0 - dq0^d].
    N_DATA : int
        How many gait-only numbers one sample has (``TAYLOR`` layout: D, dD/dq, f, df/dq, df/ddq, ddq_d, q0_d).
    data_fun : casadi.Function
        ``data_fun(t) -> p``: those numbers at time t (``N_DATA``); :meth:`data` maps it over many times.
    A_from_data : casadi.Function
        ``A_from_data(p, gains) -> A``: the same A as ``A_reference`` from those numbers (the fast path).
    det_M : casadi.Function
        ``det_M(p, gains) -> det_M``: det M of eq 31 at the sample.
    scale : casadi.Function
        ``scale(p, gains) -> scale``: |D00 det M| > 0, the factor that clears A's denominator; multiply b and h by
        it to see the paper's configuration-dependent b6.
    charpoly : casadi.Function
        ``charpoly(A) -> b``: [b6..b0], monic (``charpoly_expr``).
    routh : casadi.Function
        ``routh(b) -> h``: h1..h13 (``routh_expr``).
    hurwitz : casadi.Function
        ``hurwitz(p, gains, sigma) -> (b, h)``: polynomial and Hurwitz quantities of A + sigma I (sigma = 0: A).
    coef_fun : casadi.Function
        ``coef_fun(t) -> c``: the ``N_COEF`` gait numbers of the closed form (``GAIT_NUMBERS``) at time t.
    A_compact : casadi.Function
        ``A_compact(c, gains) -> A``: A in closed form from those numbers (``torso_row_expr``).
    det_M_compact : casadi.Function
        ``det_M_compact(c, gains) -> det_M``: det M of eq 31 from the same numbers.
    charpoly_compact : casadi.Function
        ``charpoly_compact(c, gains, sigma) -> b``: the polynomial of A + sigma I (``structured_charpoly_expr``).
    routh_column : casadi.Function
        ``routh_column(c, gains, sigma) -> r``: the Routh array's first column (b5, c1, d1, e1, f1, b0) of
        A + sigma I: all > 0 exactly when every eigenvalue of A has Re < -sigma.

    Examples
    --------
    >>> from workbench.control import SurfaceGains
    >>> stab = stability_analysis()
    >>> g = SurfaceGains.paper().as_vector()
    >>> A = np.array(stab.A_reference(0.2, g))
    >>> A.shape
    (6, 6)
    >>> bool(np.allclose(stab.matrices(stab.data(0.2), g)[0], A))   # the fast path gives the same A
    True
    """

    def __init__(self, gait: Gait | None = None, model: Biped | None = None):
        self.gait = gait or Gait()
        self.model = model or Biped(self.gait.biped)
        t = ca.SX.sym("t")
        x = ca.SX.sym("x", N_STATES)
        g = ca.SX.sym("gains", N_GAIN_PARAMS)
        q = ca.SX.sym("q", 5)
        dq = ca.SX.sym("dq", 5)
        sigma = ca.SX.sym("sigma")
        q_d, dq_d, ddq_d = self.gait.reference(t)

        F, _ = _reduced_field(self.model, x, g, q_d, dq_d, ddq_d)
        J = _jacobian(F, x)
        self.field = ca.Function("reduced_field", [t, x, g], [F], ["t", "x", "gains"], ["dx"])
        self.jacobian = ca.Function("reduced_jacobian", [t, x, g], [J], ["t", "x", "gains"], ["A"])
        self.A_reference = ca.Function(
            "A_reference", [t, g], [ca.substitute(J, x, ca.DM.zeros(N_STATES))], ["t", "gains"], ["A"])
        x_walk = ca.vertcat(q[:4] - q_d[:4], q[4] - q_d[4], dq[4] - dq_d[4])
        self.A_state = ca.Function(
            "A_state", [t, q, dq, g], [self.jacobian(t, x_walk, g)], ["t", "q", "dq", "gains"], ["A"])
        self.error_state = ca.Function("error_state", [t, q, dq], [x_walk], ["t", "q", "dq"], ["x"])

        # Gait-only numbers of a sample: D, dD/dq, f, df/dq, df/ddq at the reference point, and ddq_d.
        qr, dqr = ca.SX.sym("q", 5), ca.SX.sym("dq", 5)
        D = self.model.mass_matrix(qr)
        f = self.model.coriolis(qr, dqr) + self.model.gravity(qr)
        taylor = ca.Function("taylor", [qr, dqr], [ca.vertcat(
            ca.vec(D), ca.vec(ca.jacobian(ca.vec(D), qr)), f, ca.vec(ca.jacobian(f, qr)), ca.vec(ca.jacobian(f, dqr)))])
        data = ca.vertcat(taylor(q_d, dq_d), ddq_d, q_d[4])
        self.N_DATA = int(data.numel())
        if self.N_DATA != TAYLOR.size:
            raise ParameterError(f"stability data has {self.N_DATA} numbers, TAYLOR lays out {TAYLOR.size}")
        self.data_fun = ca.Function("stability_data", [t], [data], ["t"], ["p"])

        p = ca.SX.sym("p", self.N_DATA)
        tp = TAYLOR.split(p)
        D0, dD, f0 = ca.reshape(tp["D"], 5, 5), ca.reshape(tp["dD"], 25, 5), tp["f"]
        dfq, dfdq, ddq_d_p = ca.reshape(tp["df_dq"], 5, 5), ca.reshape(tp["df_ddq"], 5, 5), tp["ddq_d"]
        F_lin, law = _reduced_field(
            self.model, x, g, None, None, ddq_d_p,
            D_fun=lambda e: D0 + ca.reshape(ca.mtimes(dD, e), 5, 5),
            f_fun=lambda e, de: f0 + ca.mtimes(dfq, e) + ca.mtimes(dfdq, de))
        A_lin = ca.substitute(_jacobian(F_lin, x), x, ca.DM.zeros(N_STATES))
        det_M = ca.substitute(law["det_M"], x, ca.DM.zeros(N_STATES))
        self.A_from_data = ca.Function("A_from_data", [p, g], [A_lin], ["p", "gains"], ["A"])
        self.det_M = ca.Function("det_M", [p, g], [det_M], ["p", "gains"], ["det_M"])
        self.scale = ca.Function("hurwitz_scale", [p, g], [ca.fabs(D0[4, 4] * det_M)], ["p", "gains"], ["scale"])

        As = ca.SX.sym("A", N_STATES, N_STATES)
        bs = ca.SX.sym("b", N_STATES + 1)
        self.charpoly = ca.Function("charpoly", [As], [charpoly_expr(As)], ["A"], ["b"])
        self.routh = ca.Function("routh", [bs], [routh_expr(bs)], ["b"], ["h"])
        b_shift = self.charpoly(A_lin + sigma * ca.DM.eye(N_STATES))
        self.hurwitz = ca.Function(
            "hurwitz", [p, g, sigma], [b_shift, self.routh(b_shift)], ["p", "gains", "sigma"], ["b", "h"])
        # Closed form (``torso_row_expr``): N_COEF gait numbers per sample, A and its shifted polynomial from them.
        a_s = ca.SX.sym("ddq_d", 5)
        r = f[4] + ca.dot(D[4, :].T, a_s)
        den_parts = ca.vertcat(D[4, 4], D[:4, 4])
        coef = ca.vertcat(den_parts, ca.vec(ca.jacobian(den_parts, qr)), r, ca.gradient(r, qr), ca.gradient(r, dqr))
        coef_fun = ca.Function("coef", [qr, dqr, a_s], [coef])
        self.coef_fun = ca.Function("stability_coef", [t], [coef_fun(q_d, dq_d, ddq_d)], ["t"], ["c"])
        c = ca.SX.sym("c", N_COEF)
        row, det_c = torso_row_expr(c, g)
        A_c = _structured_A(row, g)
        b_c = structured_charpoly_expr(row, g, sigma)
        self.A_compact = ca.Function("A_compact", [c, g], [A_c], ["c", "gains"], ["A"])
        self.det_M_compact = ca.Function("det_M_compact", [c, g], [det_c], ["c", "gains"], ["det_M"])
        self.charpoly_compact = ca.Function("charpoly_compact", [c, g, sigma], [b_c], ["c", "gains", "sigma"], ["b"])
        # Routh first column (b5, c1, d1, e1, f1, b0) of A + sigma I: all > 0 iff every Re eig A < -sigma.
        h_c = routh_expr(b_c)
        first = ca.vertcat(*[h_c[i] for i in (1, 7, 9, 11, 12, 6)])
        self.routh_column = ca.Function("routh_column", [c, g, sigma], [first], ["c", "gains", "sigma"], ["r"])
        self._maps: dict = {}
        self._margin_libs: dict = {}

    # ---- numeric helpers -------------------------------------------------------------------------------------
    def sample_times(self, samples: int) -> np.ndarray:
        """Equally spaced times over one step of the reference, both ends included.

        Parameters
        ----------
        samples : int
            How many (>= 2).

        Returns
        -------
        numpy.ndarray
            ``samples`` times in [0, T] (s).

        Raises
        ------
        ParameterError
            ``samples`` is not an integer >= 2.
        """
        samples = _check_samples(samples)
        return np.linspace(0.0, self.gait.step_time, samples)

    def _mapped(self, fun: ca.Function, n: int) -> ca.Function:
        key = (fun.name(), n)
        if key not in self._maps:
            self._maps[key] = fun.map(n)
        return self._maps[key]

    def data(self, ts) -> np.ndarray:
        """The gait-only numbers of the fast path at each time (``data_fun`` mapped).

        Parameters
        ----------
        ts : float or array_like
            Times in the step (s).

        Returns
        -------
        numpy.ndarray
            Shape (N_DATA, len(ts)); column k for ts[k].
        """
        ts = np.atleast_1d(np.asarray(ts, dtype=float))
        return np.array(self._mapped(self.data_fun, ts.size)(ts))

    def matrices(self, data: np.ndarray, gains) -> np.ndarray:
        """A at each sample of ``data`` for the given gains (``A_from_data`` mapped).

        Parameters
        ----------
        data : numpy.ndarray
            (N_DATA, N) from :meth:`data`.
        gains : SurfaceGains or array_like
            The gains, or their packed 21-vector.

        Returns
        -------
        numpy.ndarray
            Shape (N, 6, 6).
        """
        n = data.shape[1]
        A = np.array(self._mapped(self.A_from_data, n)(data, _gain_vector(gains)))
        return A.reshape(N_STATES, n, N_STATES).transpose(1, 0, 2)

    def coefficients(self, ts) -> np.ndarray:
        """The ``N_COEF`` gait numbers of the closed form at each time (``coef_fun`` mapped).

        Parameters
        ----------
        ts : float or array_like
            Times in the step (s).

        Returns
        -------
        numpy.ndarray
            Shape (N_COEF, len(ts)).
        """
        ts = np.atleast_1d(np.asarray(ts, dtype=float))
        return np.array(self._mapped(self.coef_fun, ts.size)(ts))

    def margin_functions(self, n: int) -> dict:
        """Compiled (``codegen.compile_library``, cached) maps over n samples: ``A_compact``, ``routh_column``.

        The generated code holds no number of the model or the gait (those come in as the ``c`` input), so one build
        serves every gait with n samples. Without a compiler the CasADi maps are used (one warning says so).

        Parameters
        ----------
        n : int
            The number of samples the maps run over.

        Returns
        -------
        dict
            ``"A"``: ``A_compact`` mapped over n samples; ``"routh"``: ``routh_column`` mapped; ``"library"``: the
            compiled library holding both.
        """
        if n not in self._margin_libs:
            from .codegen import compile_library

            fns = [self.A_compact.map(f"A_compact_{n}", "serial", n, [1], []),
                   self.routh_column.map(f"routh_column_{n}", "serial", n, [1, 2], [])]
            lib = compile_library(fns, f"stability_margin_{n}")
            self._margin_libs[n] = {"A": lib[f"A_compact_{n}"], "routh": lib[f"routh_column_{n}"], "library": lib}
        return self._margin_libs[n]

    def margin_fn(self, samples: int = 200, method: str = "certified", ts=None):
        """A fast ``margin(gains) -> float``: min over ``samples`` reference samples of sigma = -max Re eig A(t).

        The gait numbers are computed once. ``method="eig"``: numpy eigenvalues of all N matrices.
        ``method="certified"`` (default, same value): eigenvalues on every ``stride``-th sample give a candidate
        sigma_c; the Routh first column of A + (sigma_c + delta) I at every sample (compiled) proves that all samples
        it finds Hurwitz have sigma > sigma_c + delta, so they cannot hold the minimum; the eigenvalues are then taken
        at the remaining samples (those with sigma <= sigma_c + delta, near the minimum), and the minimum of all
        eigenvalue margins computed is returned. The value is always an eigenvalue margin of one of the samples, and
        it is the minimum unless the Routh test misjudges a sample by more than delta = 1e-6 (1 + |sigma_c|) 1/s
        (tests compare with ``method="eig"`` on random gains).

        Parameters
        ----------
        samples : int, optional
            Equally spaced reference samples over the step (default 200).
        method : {"certified", "eig"}, optional
            How the minimum is found (above); the same value.
        ts : array_like, optional
            The sample times (s) instead of ``samples`` equally spaced ones.

        Returns
        -------
        callable
            ``margin(gains) -> float``: the minimum eigenvalue margin (1/s) for ``SurfaceGains`` or a packed
            21-vector.

        Raises
        ------
        ParameterError
            An unknown ``method``.
        """
        if method not in ("certified", "eig"):
            raise ParameterError(f"`method`={method!r} must be 'certified' or 'eig'")
        ts = self.sample_times(samples) if ts is None else np.asarray(ts, dtype=float).ravel()
        n = ts.size
        coef = self.coefficients(ts)
        funs = self.margin_functions(n)
        A_fun, routh_fun = funs["A"], funs["routh"]
        coef_dm = ca.DM(coef)
        stride = max(1, n // 16)
        seed = np.unique(np.r_[np.arange(0, n, stride), n - 1])

        def matrices(gv):
            return np.array(A_fun(coef_dm, gv)).reshape(N_STATES, n, N_STATES).transpose(1, 0, 2)

        if method == "eig":
            def margin(gains) -> float:
                return float(margin_of_matrices(matrices(_gain_vector(gains))).min())
            return margin

        def margin(gains) -> float:
            gv = _gain_vector(gains)
            A = matrices(gv)
            sig_c = float(margin_of_matrices(A[seed]).min())
            delta = 1e-6 * (1.0 + abs(sig_c))
            with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
                r = np.array(routh_fun(coef_dm, gv, sig_c + delta))
            rest = np.flatnonzero(~np.all(np.isfinite(r) & (r > 0), axis=0))
            if rest.size == 0:
                return sig_c
            return min(sig_c, float(margin_of_matrices(A[rest]).min()))

        return margin

    def _result(self, A, t, q0, gains, source, step=None, data=None, scale=None) -> HurwitzResult:
        n = A.shape[0]
        b = np.array(self._mapped(self.charpoly, n)(A.transpose(1, 0, 2).reshape(N_STATES, n * N_STATES)))
        b = b.reshape(N_STATES + 1, n).T
        with np.errstate(divide="ignore", invalid="ignore"):
            h = np.array(self._mapped(self.routh, n)(b.T)).T
        eig = np.linalg.eigvals(A)
        return HurwitzResult(t=np.asarray(t, float), q0=np.asarray(q0, float), A=A, b=b, h=h, eigenvalues=eig,
                             sigma=-eig.real.max(axis=1), gains=_as_gains(gains), source=source,
                             step=None if step is None else np.asarray(step, int),
                             scale=np.ones(n) if scale is None else np.asarray(scale, float))

    def along_reference(self, gains=None, samples: int = 200, ts=None) -> HurwitzResult:
        """A(t), b, h and eigenvalues along the reference (x = 0).

        Parameters
        ----------
        gains : SurfaceGains or array_like, optional
            The gains (or their packed 21-vector); default the paper's.
        samples : int, optional
            Equally spaced times over the step (default 200).
        ts : array_like, optional
            The times (s) instead of ``samples`` equally spaced ones.

        Returns
        -------
        HurwitzResult
            With ``source="reference"``.
        """
        ts = self.sample_times(samples) if ts is None else np.asarray(ts, dtype=float).ravel()
        gains = SurfaceGains.paper() if gains is None else gains
        data = self.data(ts)
        A = self.matrices(data, gains)
        scale = np.array(self._mapped(self.scale, ts.size)(data, _gain_vector(gains))).ravel()
        return self._result(A, ts, data[-1], gains, "reference", scale=scale)

    def along_walk(self, t, q, dq, step, gains=None, t_step=None) -> HurwitzResult:
        """A, b, h and eigenvalues at the states of a simulated walk (the paper's Fig. 2).

        Parameters
        ----------
        t : array_like
            Walk time of each sample (N, s).
        q, dq : array_like
            The states (N, 5 each), each in its step's labelling.
        step : array_like
            The step of each sample (N, int).
        gains : SurfaceGains or array_like, optional
            The gains the walk used; default the paper's.
        t_step : array_like, optional
            Time in the step of each sample (N, s); default the time since the first sample of each step.

        Returns
        -------
        HurwitzResult
            With ``source="walk"``, ``step`` and ``t_step`` filled.

        Raises
        ------
        ParameterError
            Arrays of inconsistent shapes, or no sample.
        """
        t = np.asarray(t, dtype=float).ravel()
        q = np.asarray(q, dtype=float)
        dq = np.asarray(dq, dtype=float)
        step = np.asarray(step).ravel().astype(int)
        n = t.size
        for name, arr, shape in (("q", q, (n, 5)), ("dq", dq, (n, 5)), ("step", step, (n,))):
            if arr.shape != shape:
                raise ParameterError(f"`{name}` has shape {arr.shape}, expected {shape} (one row per time in `t`)")
        if n == 0:
            raise ParameterError("`t` is empty: a walk needs at least one sample")
        if t_step is None:
            t_step = _time_in_step(t, step)
        t_step = np.asarray(t_step, dtype=float).ravel()
        if t_step.shape != (n,):
            raise ParameterError(f"`t_step` has shape {t_step.shape}, expected {(n,)}")
        gains = SurfaceGains.paper() if gains is None else gains
        A = np.array(self._mapped(self.A_state, n)(t_step, q.T, dq.T, _gain_vector(gains)))
        A = A.reshape(N_STATES, n, N_STATES).transpose(1, 0, 2)
        D00 = np.array(self._mapped(self.model.mass_matrix, n)(q.T)).reshape(5, n, 5)[4, :, 4]
        Da0 = np.array(self._mapped(self.model.mass_matrix, n)(q.T)).reshape(5, n, 5)[:4, :, 4]
        alpha0 = _as_gains(gains).alpha0
        scale = np.abs(D00 - np.asarray(alpha0) @ Da0)
        res = self._result(A, t, q[:, Q0], gains, "walk", step=step, scale=scale)
        res.t_step = t_step
        return res


def _time_in_step(t: np.ndarray, step: np.ndarray) -> np.ndarray:
    """Time since the first sample of each step (the reference clock restarts at each touchdown)."""
    starts = np.r_[True, step[1:] != step[:-1]]
    idx = np.maximum.accumulate(np.where(starts, np.arange(t.size), 0))
    return t - t[idx]


def _check_samples(samples) -> int:
    if not isinstance(samples, (int, np.integer)) or samples < 2:
        raise ParameterError(f"`samples`={samples!r} must be an integer >= 2 (sample times over one step)")
    return int(samples)


def _as_gains(gains) -> SurfaceGains:
    if isinstance(gains, SurfaceGains):
        return gains
    return SurfaceGains.from_vector(gains)


def _gain_vector(gains) -> np.ndarray:
    if isinstance(gains, SurfaceGains):
        return gains.as_vector()
    v = np.asarray(gains, dtype=float).ravel()
    if v.size != N_GAIN_PARAMS:
        raise ParameterError(f"`gains` vector has {v.size} entries, expected {N_GAIN_PARAMS} (SurfaceGains.as_vector)")
    return v


# ---------------------------------------------------------------------------------------------------------------
# Results
# ---------------------------------------------------------------------------------------------------------------

@dataclass
class HurwitzResult:
    """A(t), b, h and eigenvalues at a sequence of N samples (along the reference or a walk).

    Attributes
    ----------
    t : numpy.ndarray
        (N,) s: the time in the step for the reference, the walk's time for a walk.
    q0 : numpy.ndarray
        (N,) the torso angle (rad).
    A : numpy.ndarray
        (N, 6, 6) the frozen-time matrices.
    b : numpy.ndarray
        (N, 7) their characteristic polynomials b6..b0, monic.
    h : numpy.ndarray
        (N, 13) h1..h13 of the monic polynomials.
    eigenvalues : numpy.ndarray
        (N, 6) complex (1/s).
    sigma : numpy.ndarray
        (N,) -max Re eig (1/s): > 0 where A is Hurwitz.
    gains : SurfaceGains
        The gains analysed.
    source : str
        ``"reference"`` or ``"walk"``.
    step : numpy.ndarray or None
        (N,) the step of each sample (walk only).
    scale : numpy.ndarray or None
        (N,) |D00 det M| > 0; multiply b or h by it for the paper's denominator-cleared polynomial.
    t_step : numpy.ndarray or None
        (N,) time in the step (s), walk only.
    units : dict
        The units of ``t``, ``q0``, ``sigma`` and ``eigenvalues``.

    Examples
    --------
    >>> res = hurwitz_along_reference(samples=50)
    >>> res.A.shape, res.h.shape
    ((50, 6, 6), (50, 13))
    >>> res.agree           # the Routh-Hurwitz verdict and the eigenvalues agree at every sample
    True
    """

    t: np.ndarray
    q0: np.ndarray
    A: np.ndarray
    b: np.ndarray
    h: np.ndarray
    eigenvalues: np.ndarray
    sigma: np.ndarray
    gains: SurfaceGains
    source: str
    step: np.ndarray | None = None
    scale: np.ndarray | None = None
    t_step: np.ndarray | None = None
    units: dict = field(default_factory=lambda: {"t": "s", "q0": "rad", "sigma": "1/s", "eigenvalues": "1/s"})

    @property
    def margin(self) -> float:
        """min over the samples of sigma = -max Re eig A (1/s); > 0 means every frozen A is Hurwitz."""
        return float(self.sigma.min())

    @property
    def argmin(self) -> int:
        """Index of the sample with the smallest sigma (where the margin is)."""
        return int(np.argmin(self.sigma))

    @property
    def hurwitz(self) -> np.ndarray:
        """Routh-Hurwitz verdict per sample (all h1..h13 > 0)."""
        return hurwitz_verdict(self.h)

    @property
    def agree(self) -> bool:
        """Whether the Routh-Hurwitz verdict matches the sign of the eigenvalue margin at every sample."""
        return bool(np.all(self.hurwitz == (self.sigma > 0)))

    def h_scaled(self) -> np.ndarray:
        """h1..h13 times the positive factor |D00 det M| (same signs; h1 then varies like the paper's b6).

        Returns
        -------
        numpy.ndarray
            (N, 13).
        """
        return self.h * self.scale[:, None]

    def summary(self) -> str:
        """A few lines for a person: the margin and where, the eigenvalues there, the Routh-Hurwitz verdicts.

        Returns
        -------
        str
            The text, lines separated by newlines.
        """
        k = self.argmin
        where = f"t = {self.t[k]:.4g} s" + (f" (step {self.step[k]})" if self.step is not None else "")
        frac = float(np.mean(self.hurwitz))
        lines = [
            f"Hurwitz analysis along the {self.source}: {self.t.size} samples, gains lam_a={list(self.gains.lam_a)}, "
            f"lam0={list(self.gains.lam0)}, alpha0={list(self.gains.alpha0)}",
            f"  margin sigma_min = {self.margin:+.4g} 1/s at {where}, q0 = {np.degrees(self.q0[k]):.3g} deg "
            "(" + ("every frozen A(t) Hurwitz" if self.margin > 0
                   else "some frozen A(t) has an eigenvalue with Re >= 0") + ")",
            f"  eigenvalues there: {np.array2string(np.sort_complex(self.eigenvalues[k]), precision=3)}",
            f"  Routh-Hurwitz: all h > 0 at {100 * frac:.1f}% of samples; agrees with eigenvalues: {self.agree}",
            "  min h (monic): " + ", ".join(f"h{i + 1}={v:.3g}" for i, v in enumerate(np.nanmin(self.h, axis=0))),
            "  (frozen-time test: necessary-style evidence only; the step-to-step map decides walking stability)",
        ]
        return "\n".join(lines)

    def save(self, path) -> None:
        """Write the arrays, the source and the gains to one ``.npz`` file (read back by :meth:`load`).

        Parameters
        ----------
        path : str or os.PathLike
            The file; numpy appends ``.npz`` when the name lacks it.
        """
        arrays = {k: getattr(self, k) for k in ("t", "q0", "A", "b", "h", "eigenvalues", "sigma", "scale")}
        if self.step is not None:
            arrays["step"] = self.step
        if self.t_step is not None:
            arrays["t_step"] = self.t_step
        np.savez(path, source=self.source, gains=json.dumps(self.gains.to_dict()), **arrays)

    @classmethod
    def load(cls, path) -> HurwitzResult:
        """Read a result written by :meth:`save`.

        Parameters
        ----------
        path : str or os.PathLike
            The ``.npz`` file.

        Returns
        -------
        HurwitzResult
            The result as saved.
        """
        with np.load(path, allow_pickle=False) as z:
            kw = {k: z[k] for k in z.files if k not in ("source", "gains")}
            return cls(source=str(z["source"]), gains=SurfaceGains.from_dict(json.loads(str(z["gains"]))), **kw)


# ---------------------------------------------------------------------------------------------------------------
# Functions a user calls
# ---------------------------------------------------------------------------------------------------------------

@functools.lru_cache(maxsize=4)
def _cached(gait_params, biped_params, model_params) -> Stability:
    gait = Gait(gait_params, biped_params)
    return Stability(gait, Biped(model_params))


def stability_analysis(gait: Gait | None = None, model: Biped | None = None) -> Stability:
    """The ``Stability`` Functions for a gait and controller model, built once per parameter set, then reused.

    Parameters
    ----------
    gait : Gait, optional
        The reference; default ``Gait()``.
    model : Biped, optional
        The controller's model; default one with the gait's ``BipedParams``.

    Returns
    -------
    Stability
        Shared between calls with equal parameters (the last 4 sets are kept).
    """
    gait = gait or Gait()
    model_params = model.params if model is not None else gait.biped
    return _cached(gait.params, gait.biped, model_params)


def hurwitz_along_reference(gains=None, samples: int = 200, gait=None, model=None) -> HurwitzResult:
    """A(t), b, h and eigenvalues at ``samples`` times of one step along the reference (x = 0).

    Parameters
    ----------
    gains : SurfaceGains or array_like, optional
        The gains (or their packed 21-vector); default the paper's.
    samples : int, optional
        Equally spaced times over the step (default 200).
    gait : Gait, optional
        The reference; default ``Gait()``.
    model : Biped, optional
        The controller's model; default the gait's robot.

    Returns
    -------
    HurwitzResult
        With ``source="reference"``.
    """
    return stability_analysis(gait, model).along_reference(gains, samples)


def hurwitz_margin(gains=None, samples: int = 200, gait=None, model=None) -> float:
    """The frozen-time margin: the minimum over the step of sigma(t) = -max Re eig A(t) along the reference.

    Parameters
    ----------
    gains : SurfaceGains or array_like, optional
        The gains (or their packed 21-vector); default the paper's.
    samples : int, optional
        Equally spaced times over the step (default 200).
    gait : Gait, optional
        The reference; default ``Gait()``.
    model : Biped, optional
        The controller's model; default the gait's robot.

    Returns
    -------
    float
        The margin (1/s); > 0 means every frozen A(t) is Hurwitz.

    Examples
    --------
    >>> round(hurwitz_margin(), 2)     # the paper's gains: some frozen A(t) has an eigenvalue with Re > 0
    -3.45
    """
    return stability_analysis(gait, model).along_reference(gains, samples).margin


def hurwitz_along_walk(t, q, dq, step, gains=None, t_step=None, gait=None, model=None) -> HurwitzResult:
    """A, b, h and eigenvalues at the states of a simulated walk (the arrays of a ``WalkResult``).

    Parameters
    ----------
    t : array_like
        Walk time of each sample (N, s).
    q, dq : array_like
        The states (N, 5 each).
    step : array_like
        The step of each sample (N, int).
    gains : SurfaceGains or array_like, optional
        The gains the walk used; default the paper's.
    t_step : array_like, optional
        Time in the step (N, s); default the time since the first sample of each step.
    gait : Gait, optional
        The reference; default ``Gait()``.
    model : Biped, optional
        The controller's model; default the gait's robot.

    Returns
    -------
    HurwitzResult
        With ``source="walk"``.
    """
    return stability_analysis(gait, model).along_walk(t, q, dq, step, gains, t_step)


def hurwitz_of_walk(walk, gains=None, gait=None, model=None) -> HurwitzResult:
    """:func:`hurwitz_along_walk` on a ``WalkResult`` (its ``t_step`` is used when it has one).

    Parameters
    ----------
    walk : WalkResult
        The walk.
    gains : SurfaceGains or array_like, optional
        The gains the walk used; default the paper's.
    gait : Gait, optional
        The reference; default ``Gait()``.
    model : Biped, optional
        The controller's model; default the gait's robot.

    Returns
    -------
    HurwitzResult
        With ``source="walk"``.
    """
    return hurwitz_along_walk(walk.t, walk.q, walk.dq, walk.step, gains, getattr(walk, "t_step", None), gait, model)
