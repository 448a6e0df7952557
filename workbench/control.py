"""The sliding-mode tracking law of section 4 (eqs 23-35).

With e = q - q_d split into actuated (e_a, 4) and torso (e0) parts, the four first-order surfaces are (eq 27, as
pinned in the spec: alpha0 multiplies the torso VELOCITY error)

    s = de_a + lam_a e_a + alpha0 de0 + lam0 e0.

Partitioning D = [[Daa, Da0], [Da0^T, D00]] and f = C + G (eq 23), taking u = ddq_a as the input (eqs 24-26):

    M     = I4 - alpha0 Da0^T / D00                                  (eq 31)
    ds_r  = -ddq_a_d - alpha0 ddq0_d + lam_a de_a + lam0 de0          (eq 32)
    k     = eta + |alpha0| F0 / D00                                   (eq 34)
    u     = M^-1 [alpha0 f0 / D00 - ds_r - k sat(s / phi)]            (eq 30, sgn replaced by sat)
    ddq0  = -(f0 + Da0^T u) / D00                                     (eq 25)
    tau   = Da0 ddq0 + Daa u + f_a                                    (eq 26)

With the plant equal to the controller's model this gives ds/dt = -k sat(s/phi) exactly; a torso disturbance d with
|d| <= F0 is rejected (|alpha0| in eq 34 keeps k positive for either sign of alpha0).
"""

from __future__ import annotations

import json
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from .errors import ConfigError, ParameterError, SingularMatrixError
from .fileio import atomic_write_json
from .gait import Gait
from .layout import GAINS, REFERENCE
from .model import Biped
from .validate import GAIN_MAX, PHI_MIN, TORQUE_MAX, check_bool, check_real, check_vector

__all__ = ["SurfaceGains", "Controller", "sliding_mode_law", "ROBUST_GAINS", "N_GAIN_PARAMS", "CONDITION_LIMIT"]

#: Largest condition number of M (eq 31) along the gait that the controller accepts.
CONDITION_LIMIT = 1e6
#: Length of the packed gain vector: lam_a, lam0, alpha0, eta, phi (4 each) and F0.
N_GAIN_PARAMS = GAINS.size


def _vec4(name: str, value, lo: float | None = None, hi: float | None = None, *, lo_open: bool = False,
          limit: str = "") -> tuple:
    """Four finite floats (a real scalar is broadcast) within [lo, hi]; bools, strings and None are refused."""
    return check_vector(name, value, 4, lo, hi, lo_open=lo_open, limit=limit)


@dataclass(frozen=True)
class SurfaceGains:
    """Surface parameters and robustness gains of eqs 27-35, one per actuated joint.

    Frozen and checked at construction (``ParameterError``): a scalar is broadcast to the four joints, every gain is
    finite with |.| <= ``GAIN_MAX``. ``as_vector()`` packs them into the 21-vector ``gains`` that the controller's
    Functions take at run time (``layout.GAINS``), so a tuner or the C export changes gains without rebuilding.

    Parameters
    ----------
    lam_a : float or sequence of 4 floats
        Diagonal of lambda_a (1/s, > 0): the actuated position errors' weights in s (eq 27); (35, 7, 7, 7).
    lam0 : float or sequence of 4 floats
        The torso position error's weight in each s (1/s), 143.
    alpha0 : float or sequence of 4 floats
        The torso VELOCITY error's weight in each s (dimensionless, as pinned in the spec), 14.
    eta : float or sequence of 4 floats
        Reaching rates of eq 29 (1/s^2, > 0), 40.
    phi : float or sequence of 4 floats
        Boundary-layer widths of sat(s/phi) replacing sgn(s) (1/s, >= ``PHI_MIN``), 0.01.
    F0 : float
        The bound of eq 35 on the torso's model error and disturbance (N m, in [0, ``TORQUE_MAX``]); 0 for the
        nominal walk, 1500 for the paper's push.
    check_sign : bool
        Warn (``UserWarning``) when lam0[i] and alpha0[i] differ in sign, against the paper's guideline for a stable
        torso; False for a tuner exploring. Not compared, not in the repr.

    Examples
    --------
    >>> g = SurfaceGains.paper(F0=1500)
    >>> g.lam_a, g.alpha0
    ((35.0, 7.0, 7.0, 7.0), (14.0, 14.0, 14.0, 14.0))
    >>> g.as_vector().shape                   # the packed `gains` input of the controller's Functions
    (21,)
    >>> SurfaceGains.from_vector(g.as_vector()) == g
    True
    >>> SurfaceGains(lam0=100.0).lam0         # a scalar is broadcast
    (100.0, 100.0, 100.0, 100.0)
    """

    lam_a: tuple = (35.0, 7.0, 7.0, 7.0)
    lam0: tuple = (143.0,) * 4
    alpha0: tuple = (14.0,) * 4
    eta: tuple = (40.0,) * 4
    phi: tuple = (0.01,) * 4
    F0: float = 0.0
    check_sign: bool = field(default=True, compare=False, repr=False)

    @classmethod
    def paper(cls, F0: float = 0.0) -> SurfaceGains:
        """Section 6's gains: eta = 40, lam0 = 143, lam_a = diag(35, 7, 7, 7), alpha0 = 14, phi = 0.01.

        Parameters
        ----------
        F0 : float, optional
            The disturbance bound (N m): 0 (the nominal walk) or 1500 (the push of section 6.1).

        Returns
        -------
        SurfaceGains
            The paper's gains with this ``F0``.
        """
        return cls(F0=F0)

    def __post_init__(self) -> None:
        # lam_a, eta > 0 and phi >= PHI_MIN (the rate k/phi must stay finite); every gain |.| <= GAIN_MAX
        bounds = {"lam_a": (0.0, True, "GAIN_MAX"), "lam0": (-GAIN_MAX, False, "GAIN_MAX"),
                  "alpha0": (-GAIN_MAX, False, "GAIN_MAX"), "eta": (0.0, True, "GAIN_MAX"),
                  "phi": (PHI_MIN, False, "PHI_MIN, GAIN_MAX")}
        for name, (lo, lo_open, limit) in bounds.items():
            object.__setattr__(self, name, _vec4(name, getattr(self, name), lo, GAIN_MAX, lo_open=lo_open,
                                                 limit=limit))
        object.__setattr__(self, "F0", check_real("F0", self.F0, 0.0, TORQUE_MAX, unit="N m", limit="TORQUE_MAX"))
        object.__setattr__(self, "check_sign", check_bool("check_sign", self.check_sign))
        if self.check_sign:
            for i, (l0, a0) in enumerate(zip(self.lam0, self.alpha0)):
                if l0 * a0 < -1e-9:  # numerical zeros (a tuner's bound) are not a sign
                    warnings.warn(
                        f"`lam0[{i}]`={l0} and `alpha0[{i}]`={a0} differ in sign; the paper's guideline asks for the "
                        f"same sign for a stable torso", UserWarning, stacklevel=3)

    def as_vector(self) -> np.ndarray:
        """The packed vector [lam_a, lam0, alpha0, eta, phi, F0]: the controller Functions' ``gains`` input.

        Returns
        -------
        numpy.ndarray
            21 floats in the order of ``layout.GAINS``.
        """
        return np.concatenate([self.lam_a, self.lam0, self.alpha0, self.eta, self.phi, [self.F0]])

    @classmethod
    def from_vector(cls, v, check_sign: bool = True) -> SurfaceGains:
        """The gains of a packed vector (the inverse of :meth:`as_vector`).

        Parameters
        ----------
        v : array_like
            21 numbers in the order of ``layout.GAINS``.
        check_sign : bool, optional
            As the field of the same name.

        Returns
        -------
        SurfaceGains
            The gains, checked as at construction.

        Raises
        ------
        ParameterError
            ``v`` does not have 21 entries, or a gain is out of range.
        """
        v = np.asarray(v, dtype=float).ravel()
        if v.size != N_GAIN_PARAMS:
            raise ParameterError(f"`gains` vector has {v.size} entries, expected {N_GAIN_PARAMS}")
        parts = GAINS.split(v)
        return cls(**{n: (float(x) if np.ndim(x) == 0 else tuple(x)) for n, x in parts.items()},
                   check_sign=check_sign)

    def to_dict(self) -> dict:
        """The gains as a JSON-friendly dict (the form of a gains file and of a config's ``[gains]`` table).

        Returns
        -------
        dict
            ``lam_a``, ``lam0``, ``alpha0``, ``eta``, ``phi`` as lists of 4 floats and ``F0`` as a float.
        """
        return {"lam_a": list(self.lam_a), "lam0": list(self.lam0), "alpha0": list(self.alpha0),
                "eta": list(self.eta), "phi": list(self.phi), "F0": self.F0}

    @classmethod
    def from_dict(cls, data: dict, where: str = "gains") -> SurfaceGains:
        """The gains of a dict in ``to_dict()``'s form; types are checked first.

        Parameters
        ----------
        data : dict
            Field name to value (a scalar is broadcast); a missing field keeps its default, an unknown key is an
            error.
        where : str, optional
            What the messages call the table (default ``"gains"``).

        Returns
        -------
        SurfaceGains
            The gains.

        Raises
        ------
        ConfigError
            An unknown key or a value of the wrong type, naming ``where`` and the key.
        ParameterError
            A value out of range.
        """
        from .params import from_dict

        return from_dict(cls, data, where=where)

    def save(self, path) -> Path:
        """Write ``to_dict()`` as JSON, atomically: the file ``workbench simulate/reproduce/export --gains`` read.

        A kill at any moment leaves the old file or the new one, never half of one.

        Parameters
        ----------
        path : str or os.PathLike
            The file to write (its folder is created if missing).

        Returns
        -------
        pathlib.Path
            ``path``.

        Examples
        --------
        >>> import os, tempfile
        >>> with tempfile.TemporaryDirectory() as folder:
        ...     path = SurfaceGains.paper(F0=1500).save(os.path.join(folder, "gains.json"))
        ...     SurfaceGains.load(path).F0
        1500.0
        """
        return atomic_write_json(path, self.to_dict())

    @classmethod
    def load(cls, path) -> SurfaceGains:
        """Read a gains JSON file written by :meth:`save` (or by ``workbench tune``).

        Parameters
        ----------
        path : str or os.PathLike
            The JSON file.

        Returns
        -------
        SurfaceGains
            The gains it holds.

        Raises
        ------
        ConfigError
            The file cannot be read as JSON, does not hold an object, or has an unknown key or a mistyped value.
        """
        path = Path(path)
        try:
            data = json.loads(path.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ConfigError(f"`gains` file {str(path)!r} cannot be read as JSON ({exc})") from None
        if not isinstance(data, dict):
            raise ConfigError(f"`gains` file {str(path)!r} must hold a JSON object (SurfaceGains.to_dict())")
        return cls.from_dict(data, where=f"gains file {str(path)!r}")


def unpack_gains(g: ca.SX):
    """Symbolic (lam_a, lam0, alpha0, eta, phi, F0) from the packed vector."""
    return tuple(GAINS.part(g, n) for n in GAINS.names)


#: How the robustness gain k is sized from F0: "eq34" (the paper) or "coupled" (see ``sliding_mode_law``).
ROBUST_GAINS = ("eq34", "coupled")


def surface_coupling(D, alpha0):
    """M = I4 - alpha0 Da0^T / D00 of eq 31 and its determinant 1 - alpha0 . Da0 / D00 (symbolic)."""
    Da0, D00 = D[:4, 4], D[4, 4]
    return ca.SX.eye(4) - ca.mtimes(alpha0, Da0.T) / D00, 1 - ca.dot(alpha0, Da0) / D00


def sliding_mode_law(D, f, e, de, ddq_d, gains, robust: bool = True, robust_gain: str = "eq34"):
    """The control law of eqs 27-34 as CasADi expressions: the one place the formula is written.

    ``Controller`` composes it with its model and the reference; ``workbench.stability`` differentiates it (with
    ``robust=False``) for A(t).

    Parameters
    ----------
    D : casadi.SX
        The controller's model's mass matrix at the measured q (5x5).
    f : casadi.SX
        C + G of the controller's model at the measured state (5, N m).
    e, de : casadi.SX
        The tracking errors q - q_d and dq - dq_d (5 each).
    ddq_d : casadi.SX
        The reference acceleration (5).
    gains : casadi.SX
        The packed gains (21, ``layout.GAINS``; ``SurfaceGains.as_vector()``).
    robust : bool, optional
        False drops the k sat(s/phi) term: the law in the sliding phase (eq 37), used by the stability analysis.
    robust_gain : {"eq34", "coupled"}, optional
        How k is sized from F0: ``"eq34"``, the paper's k = eta + |alpha0| F0 / D00; ``"coupled"``, a k that also
        covers how a torso disturbance reaches the actuated joints through eqs 25-26 (see the comment in the code).

    Returns
    -------
    dict of casadi.SX
        ``s`` (4) the surfaces of eq 27; ``M`` (4x4) of eq 31 and ``det_M`` its determinant; ``u`` (4) the
        actuated accelerations of eq 30; ``ddq0`` the torso's acceleration of eq 25; ``tau`` (4, N m) the torques
        of eq 26; ``k`` (4) the robustness gains of eq 34.

    Raises
    ------
    ParameterError
        An unknown ``robust_gain``.
    """
    lam_a, lam0, alpha0, eta, phi, F0 = unpack_gains(gains)
    Daa, Da0, D00 = D[:4, :4], D[:4, 4], D[4, 4]
    fa, f0 = f[:4], f[4]
    e_a, e0, de_a, de0 = e[:4], e[4], de[:4], de[4]
    s = de_a + lam_a * e_a + alpha0 * de0 + lam0 * e0
    M, det_M = surface_coupling(D, alpha0)
    ds_r = -ddq_d[:4] - alpha0 * ddq_d[4] + lam_a * de_a + lam0 * de0
    if robust_gain == "eq34":
        k = eta + ca.fabs(alpha0) * F0 / D00
    elif robust_gain == "coupled":
        # tau comes from eq 26 with the MODEL's ddq0 (eq 25), so a torso disturbance d (or a model error in f0)
        # also moves the actuated joints: ddq_a = u - Daa^-1 Da0 delta and ddq0 = ddq0_model + delta with
        # delta = d / (D00 - Da0^T Daa^-1 Da0). Then ds/dt = -k sat(s/phi) + (alpha0 - Daa^-1 Da0) delta, and
        # this k meets the reaching condition (eq 29) for every |d| <= F0; eq 34 budgets only alpha0 d / D00.
        w = ca.solve(Daa, Da0)
        k = eta + ca.fabs(alpha0 - w) * F0 / (D00 - ca.dot(Da0, w))
    else:
        raise ParameterError(f"`robust_gain`={robust_gain!r} must be one of {list(ROBUST_GAINS)}")
    rhs = alpha0 * f0 / D00 - ds_r
    if robust:
        rhs = rhs - k * ca.fmin(ca.fmax(s / phi, -1), 1)
    u = ca.solve(M, rhs)
    ddq0 = -(f0 + ca.dot(Da0, u)) / D00
    tau = Da0 * ddq0 + ca.mtimes(Daa, u) + fa
    return {"s": s, "M": M, "det_M": det_M, "u": u, "ddq0": ddq0, "tau": tau, "k": k}


class Controller:
    """The sliding-mode controller as ``casadi.Function`` objects, built on the controller's own model.

    The gains are a run-time input (the packed vector of ``SurfaceGains.as_vector()``), so tuning and the C export
    change them without rebuilding anything.

    Parameters
    ----------
    gait : Gait, optional
        The reference to track; default ``Gait()``.
    model : Biped, optional
        The controller's model, the estimate ("hat") of the paper; default ``Biped(gait.biped)``. The plant
        simulated may differ (a mass or inertia error).
    robust_gain : {"eq34", "coupled"}, optional
        How the robustness gain k is sized from F0 (see ``sliding_mode_law``).

    Attributes
    ----------
    gait : Gait
        The reference tracked.
    model : Biped
        The controller's model.
    robust_gain : str
        ``"eq34"`` or ``"coupled"``.
    law : casadi.Function
        ``law(t, q, dq, gains) -> (tau, s, u, k, det_M)``: t (s) the time in the step, (q, dq) the measured state;
        the torques (4, N m), the surfaces (4), the actuated accelerations commanded (4), the robustness gains (4)
        and det M of eq 31.
    M : casadi.Function
        ``M(q, gains) -> M``: eq 31 on the model (4x4), checked along the gait by :meth:`check_gains`.

    Raises
    ------
    ParameterError
        An unknown ``robust_gain``.

    Examples
    --------
    >>> import numpy as np
    >>> ctrl = Controller()
    >>> q_d, dq_d, _ = ctrl.gait.reference(0.2)
    >>> tau, s, u, k, det_M = ctrl.law(0.2, q_d, dq_d, SurfaceGains.paper().as_vector())
    >>> bool(np.allclose(np.array(s), 0.0))          # on the reference every surface is zero
    True
    >>> ctrl.check_gains(SurfaceGains.paper()) < CONDITION_LIMIT
    True
    """

    def __init__(self, gait: Gait | None = None, model: Biped | None = None, robust_gain: str = "eq34"):
        if robust_gain not in ROBUST_GAINS:
            raise ParameterError(f"`robust_gain`={robust_gain!r} must be one of {list(ROBUST_GAINS)}")
        self.robust_gain = robust_gain
        self.gait = gait or Gait()
        self.model = model or Biped(self.gait.biped)
        t = ca.SX.sym("t")
        q = ca.SX.sym("q", 5)
        dq = ca.SX.sym("dq", 5)
        gains = ca.SX.sym("gains", N_GAIN_PARAMS)
        law = self.law_expressions(q, dq, ca.vertcat(*self.gait.reference(t)), gains)
        outs = ["tau", "s", "u", "k", "det_M"]
        self.law = ca.Function("sliding_mode_law", [t, q, dq, gains], [law[k] for k in outs],
                               ["t", "q", "dq", "gains"], outs)
        lam_a, lam0, alpha0, *_ = unpack_gains(gains)
        M, _ = surface_coupling(self.model.mass_matrix(q), alpha0)
        self.M = ca.Function("surface_coupling", [q, gains], [M], ["q", "gains"], ["M"])

    def law_expressions(self, q, dq, r, gains) -> dict:
        """The law's symbolic pieces on this controller's model and ``robust_gain``, for a given reference.

        What ``law`` is built from, and what the closed loop and the compiled walk compose with the plant.

        Parameters
        ----------
        q, dq : casadi.SX
            The measured state (5 each).
        r : casadi.SX
            The reference [q_d, dq_d, ddq_d] at the same time (15, ``layout.REFERENCE``).
        gains : casadi.SX
            The packed gains (21).

        Returns
        -------
        dict of casadi.SX
            As ``sliding_mode_law``: s, M, det_M, u, ddq0, tau, k.
        """
        m = self.model
        q_d, dq_d, ddq_d = (REFERENCE.part(r, n) for n in REFERENCE.names)
        return sliding_mode_law(m.mass_matrix(q), m.coriolis(q, dq) + m.gravity(q), q - q_d, dq - dq_d, ddq_d, gains,
                                robust_gain=self.robust_gain)

    def check_gains(self, gains: SurfaceGains, samples: int = 201) -> float:
        """Largest condition number of M (eq 31) along the reference; raises if M is singular or nearly so.

        M must be inverted at every instant (eq 30); with alpha0 != 0 its determinant 1 - alpha0 . Da0 / D00 can
        cross zero during the step, which a walk would only show as a blow-up.

        Parameters
        ----------
        gains : SurfaceGains
            The gains to check (only alpha0 enters M).
        samples : int, optional
            Sample times over [0, T] (default 201); a sign change of det M between two samples is caught too.

        Returns
        -------
        float
            The largest condition number of M over the samples.

        Raises
        ------
        SingularMatrixError
            det M changes sign along the gait, or the condition number exceeds ``CONDITION_LIMIT``.
        """
        T = self.gait.step_time
        ts = np.linspace(0.0, T, samples)
        q_d = np.array(self.gait.reference.map(samples)(t=ts)["q_d"])
        Ms = self.M.map(samples)(q_d, gains.as_vector())
        Ms = np.array(Ms).reshape(4, samples, 4).transpose(1, 0, 2)
        conds = np.linalg.cond(Ms)
        dets = np.linalg.det(Ms)
        flips = np.flatnonzero(np.sign(dets[:-1]) * np.sign(dets[1:]) < 0)
        if flips.size:
            # det M crossed zero between two samples: M is singular there even if no sample lands close to it
            k = int(flips[0])
            raise SingularMatrixError(
                f"M of eq 31 is singular along the gait: det M changes sign between t = {ts[k]:.4g} s "
                f"(det M = {dets[k]:.3g}) and t = {ts[k + 1]:.4g} s (det M = {dets[k + 1]:.3g}); change "
                f"`alpha0`={list(gains.alpha0)} (det M = 1 - alpha0 . Da0 / D00 must stay away from 0)")
        k = int(np.argmax(conds))
        if not np.isfinite(conds[k]) or conds[k] > CONDITION_LIMIT:
            raise SingularMatrixError(
                f"M of eq 31 is singular or nearly so along the gait: condition number {conds[k]:.3g} at t = "
                f"{ts[k]:.4g} s exceeds {CONDITION_LIMIT:.0e} (det M = {np.linalg.det(Ms[k]):.3g}); change "
                f"`alpha0`={list(gains.alpha0)} (det M = 1 - alpha0 . Da0 / D00 must stay away from 0)")
        return float(conds[k])
