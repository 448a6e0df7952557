"""The sliding-mode tracking law of section 4 (eqs 23-35).

With e = q - q_d split into actuated (e_a, 4) and torso (e0) parts, the four first-order surfaces are (eq 27, as
pinned in docs/conventions.md: alpha0 multiplies the torso VELOCITY error)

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

``torso_acceleration="measured"`` reads ddq0 in eq 26 from the plant (an IMU) instead of eq 25's prediction; with the
plant in the loop the torques and the torso acceleration then solve a linear pair, :func:`measured_torso_pair`.

The module stays whole: the gains, the law and the measured-acceleration pair are one derivation (eqs 23-35), and
the gains' own checks (the sign guideline, M of eq 31 along the gait) are the law's expressions.
"""

from __future__ import annotations

import functools
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from workbench.core.errors import ConfigError, ParameterError, SingularMatrixError
from workbench.core.fileio import atomic_write_json, loads_json
from workbench.core.layout import GAINS, REFERENCE
from workbench.core.validate import GAIN_MAX, PHI_MIN, TORQUE_MAX, check_bool, check_real, check_vector
from workbench.model.biped import Biped
from workbench.model.gait import Gait

__all__ = ["SurfaceGains", "Controller", "ControllerOptions", "sliding_mode_law", "measured_torso_pair",
           "check_measured_pair", "ROBUST_GAINS", "TORSO_ACCELERATIONS", "N_GAIN_PARAMS", "CONDITION_LIMIT",
           "PAIR_LIMIT"]

#: Largest condition number of M (eq 31) along the gait that the controller accepts.
CONDITION_LIMIT = 1e6
#: Smallest |pivot| / D00 of the measured-acceleration pair (``measured_torso_pair``) along the gait accepted.
PAIR_LIMIT = 1e-6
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
        The torso VELOCITY error's weight in each s (dimensionless, as pinned in docs/conventions.md), 14.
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
        from workbench.model.params import from_dict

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
            data = loads_json(path.read_text())
        except (OSError, UnicodeDecodeError, ValueError) as exc:  # json.JSONDecodeError, a key twice
            raise ConfigError(f"`gains` file {str(path)!r} cannot be read as JSON ({exc})") from None
        if not isinstance(data, dict):
            raise ConfigError(f"`gains` file {str(path)!r} must hold a JSON object (SurfaceGains.to_dict())")
        return cls.from_dict(data, where=f"gains file {str(path)!r}")


def unpack_gains(g: ca.SX):
    """Symbolic (lam_a, lam0, alpha0, eta, phi, F0) from the packed vector."""
    return tuple(GAINS.part(g, n) for n in GAINS.names)


#: How the robustness gain k is sized from F0: "eq34" (the paper) or "coupled" (see ``sliding_mode_law``).
ROBUST_GAINS = ("eq34", "coupled")
#: Where eq 26 takes the torso's acceleration ddq0 from: "model" (eq 25's prediction) or "measured" (the plant's).
TORSO_ACCELERATIONS = ("model", "measured")


def _check_choice(name: str, value, choices: tuple) -> str:
    if not isinstance(value, str) or value not in choices:
        raise ParameterError(f"`{name}`={value!r} must be one of {list(choices)}")
    return value


@dataclass(frozen=True)
class ControllerOptions:
    """The controller's variants: the ``[controller]`` table of a walk config and ``Controller``'s keywords.

    Parameters
    ----------
    robust_gain : {"eq34", "coupled"}
        How k is sized from F0 (``sliding_mode_law``).
    torso_acceleration : {"model", "measured"}
        Where eq 26 takes ddq0 from: eq 25's prediction on the model, or the plant's measured torso acceleration
        (``measured_torso_pair``).

    Raises
    ------
    ParameterError
        A value not among the choices, naming the field.

    Examples
    --------
    >>> ControllerOptions(torso_acceleration="measured").robust_gain
    'eq34'
    """

    robust_gain: str = "eq34"
    torso_acceleration: str = "model"

    def __post_init__(self) -> None:
        _check_choice("robust_gain", self.robust_gain, ROBUST_GAINS)
        _check_choice("torso_acceleration", self.torso_acceleration, TORSO_ACCELERATIONS)


def surface_coupling(D, alpha0):
    """M = I4 - alpha0 Da0^T / D00 of eq 31 and its determinant 1 - alpha0 . Da0 / D00 (symbolic)."""
    Da0, D00 = D[:4, 4], D[4, 4]
    return ca.SX.eye(4) - ca.mtimes(alpha0, Da0.T) / D00, 1 - ca.dot(alpha0, Da0) / D00


def sliding_mode_law(D, f, e, de, ddq_d, gains, robust: bool = True, robust_gain: str = "eq34", ddq0_measured=None):
    """The control law of eqs 27-34 as CasADi expressions: the one place the formula is written.

    ``Controller`` composes it with its model and the reference; ``workbench.stability.frozen`` differentiates it (with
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
    ddq0_measured : casadi.SX, optional
        The measured torso acceleration (rad/s^2): eq 26 then reads it instead of eq 25's ``ddq0`` (u of eq 30 is
        unchanged). None (default): eq 26 with eq 25's prediction.

    Returns
    -------
    dict of casadi.SX
        ``s`` (4) the surfaces of eq 27; ``M`` (4x4) of eq 31 and ``det_M`` its determinant; ``u`` (4) the
        actuated accelerations of eq 30; ``ddq0`` the torso's acceleration predicted by eq 25; ``tau`` (4, N m) the
        torques of eq 26; ``k`` (4) the robustness gains of eq 34; ``tau_base`` (4) = Daa u + f_a and ``tau_ddq0``
        (4) = Da0, so that eq 26 reads tau = tau_base + tau_ddq0 ddq0 for any torso acceleration ddq0.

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
    tau = Da0 * (ddq0 if ddq0_measured is None else ddq0_measured) + ca.mtimes(Daa, u) + fa
    return {"s": s, "M": M, "det_M": det_M, "u": u, "ddq0": ddq0, "tau": tau, "k": k,
            "tau_base": ca.mtimes(Daa, u) + fa, "tau_ddq0": Da0}


def measured_torso_pair(D_plant, f_plant, tau_base, tau_ddq0, couple=0.0):
    """The plant and eq 26 with the measured torso acceleration, solved together exactly (symbolic).

    With ``torso_acceleration="measured"`` the torques depend on the torso's actual acceleration and that
    acceleration on the torques. Both relations are linear in (ddq, tau)::

        plant (eq 1):    D ddq + C + G = [tau; c]          (D, C + G the PLANT's, c the couple on the torso)
        law (eq 26):     tau = b + h ddq0                  (b = Daa u + f_a and h = Da0 on the controller's model,
                                                            u from eq 30: neither depends on ddq0)

    Substituting the law into the plant's four actuated rows gives Dp_aa ddq_a = b - fp_a - (Dp_a0 - h) ddq0, so
    ddq_a = w_b - w_h ddq0 with [w_b, w_h] = Dp_aa^-1 [b - fp_a, Dp_a0 - h] (one 4x4 solve, two right-hand sides);
    the torso row Dp_a0^T ddq_a + Dp_00 ddq0 + fp_0 = c then gives::

        ddq0 = (c - fp_0 - Dp_a0^T w_b) / p,    p = Dp_00 - Dp_a0^T Dp_aa^-1 (Dp_a0 - h),

    and tau = b + h ddq0. This is the 5x5 system (Dp - [0 h; 0 0]) ddq = [b; c] - fp by its Schur complement:
    det = det(Dp_aa) p with Dp_aa positive definite, so the pair is singular exactly when the pivot p is zero.
    With the plant equal to the model (h = Dp_a0) p = D00 > 0: never singular, and ddq_a = u exactly. A model
    error can make p small or change its sign (``check_measured_pair`` checks it along the gait); at p = 0 no
    torque satisfies both equations and the walk diverges.

    Parameters
    ----------
    D_plant : casadi.SX
        The plant's mass matrix at the state (5x5).
    f_plant : casadi.SX
        The plant's C + G at the state (5, N m).
    tau_base, tau_ddq0 : casadi.SX
        ``sliding_mode_law``'s b and h (4 each): tau = b + h ddq0.
    couple : casadi.SX or float, optional
        The external couple on the torso (N m).

    Returns
    -------
    ddq : casadi.SX
        The plant's accelerations (5).
    tau : casadi.SX
        The torques applied (4, N m).
    pivot : casadi.SX
        p (kg m^2): the pair's Schur pivot, zero where it is singular.

    Examples
    --------
    >>> import numpy as np
    >>> from workbench.model.biped import Biped
    >>> b, q, dq = Biped(), np.full(5, 0.1), np.zeros(5)
    >>> D, f = b.mass_matrix(q), b.coriolis(q, dq) + b.gravity(q)
    >>> ddq, tau, p = measured_torso_pair(D, f, ca.DM([1.0, 2.0, 3.0, 4.0]), D[:4, 4], 10.0)
    >>> bool(np.allclose(np.array(D @ ddq + f).ravel(), np.r_[np.array(tau).ravel(), 10.0]))
    True
    >>> bool(np.isclose(float(p), float(D[4, 4])))    # plant = model: p = D00
    True
    """
    Dpaa, Dpa0, Dp00 = D_plant[:4, :4], D_plant[:4, 4], D_plant[4, 4]
    w = ca.solve(Dpaa, ca.horzcat(tau_base - f_plant[:4], Dpa0 - tau_ddq0))
    pivot = Dp00 - ca.dot(Dpa0, w[:, 1])
    ddq0 = (couple - f_plant[4] - ca.dot(Dpa0, w[:, 0])) / pivot
    return ca.vertcat(w[:, 0] - w[:, 1] * ddq0, ddq0), tau_base + tau_ddq0 * ddq0, pivot


def check_measured_pair(plant: Biped, model: Biped, gait: Gait, samples: int = 201) -> float:
    """The smallest |p| / Dp_00 of ``measured_torso_pair`` along the reference; raises where the pair is singular.

    p depends on q only (the plant's and the model's mass matrices), so the check is made once per plant and model.

    Parameters
    ----------
    plant, model : Biped
        The robot simulated and the controller's model.
    gait : Gait
        The reference whose q_d(t) over [0, T] is sampled.
    samples : int, optional
        Sample times (default 201); a sign change of p between two samples is caught too.

    Returns
    -------
    float
        min |p| / Dp_00 over the samples (1 when the plant is the model).

    Raises
    ------
    ParameterError
        p changes sign along the gait, or |p| / Dp_00 falls below ``PAIR_LIMIT``: with
        ``torso_acceleration="measured"`` this model cannot control this plant.
    """
    T = gait.step_time
    ts = np.linspace(0.0, T, samples)
    q = ca.SX.sym("q", 5)
    Dp, Dm = plant.mass_matrix(q), model.mass_matrix(q)
    w = ca.solve(Dp[:4, :4], Dp[:4, 4] - Dm[:4, 4])
    ratio_fn = ca.Function("pair_pivot", [q], [(Dp[4, 4] - ca.dot(Dp[:4, 4], w)) / Dp[4, 4]])
    q_d = np.array(gait.reference.map(samples)(t=ts)["q_d"])
    ratio = np.array(ratio_fn.map(samples)(q_d)).ravel()
    flips = np.flatnonzero(np.sign(ratio[:-1]) * np.sign(ratio[1:]) <= 0)
    k = int(np.argmin(np.abs(ratio)))
    if flips.size or not np.all(np.isfinite(ratio)) or abs(ratio[k]) < PAIR_LIMIT:
        where = (f"between t = {ts[flips[0]]:.4g} and {ts[flips[0] + 1]:.4g} s" if flips.size
                 else f"at t = {ts[k]:.4g} s")
        raise ParameterError(
            f"`torso_acceleration`='measured': the pair of plant and eq 26 is singular along the gait ({where}: "
            f"pivot p / D00 = {ratio[k]:.3g}, limit {PAIR_LIMIT:.0e}); the model's Da0 is too far from the "
            f"plant's (use torso_acceleration='model' or a closer `model`)")
    return float(np.min(np.abs(ratio)))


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
    torso_acceleration : {"model", "measured"}, optional
        Where eq 26 takes the torso's acceleration from: ``"model"`` (default), eq 25's prediction on the model;
        ``"measured"``, the plant's actual ddq0 (an IMU's reading). With "measured", ``law`` takes ddq0 as a fifth
        input and the closed loop solves plant and law together (``measured_torso_pair``).

    Attributes
    ----------
    gait : Gait
        The reference tracked.
    model : Biped
        The controller's model.
    robust_gain : str
        ``"eq34"`` or ``"coupled"``.
    torso_acceleration : str
        ``"model"`` or ``"measured"``.
    law : casadi.Function
        ``law(t, q, dq, gains) -> (tau, s, u, k, det_M)``: t (s) the time in the step, (q, dq) the measured state;
        the torques (4, N m), the surfaces (4), the actuated accelerations commanded (4), the robustness gains (4)
        and det M of eq 31. With ``torso_acceleration="measured"``: ``law(t, q, dq, gains, ddq0)``, ddq0 the
        measured torso acceleration (rad/s^2).
    M : casadi.Function
        ``M(q, gains) -> M``: eq 31 on the model (4x4), checked along the gait by :meth:`check_gains`.

    Raises
    ------
    ParameterError
        An unknown ``robust_gain`` or ``torso_acceleration``.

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

    def __init__(self, gait: Gait | None = None, model: Biped | None = None, robust_gain: str = "eq34",
                 torso_acceleration: str = "model"):
        options = ControllerOptions(robust_gain, torso_acceleration)
        self.robust_gain, self.torso_acceleration = options.robust_gain, options.torso_acceleration
        self.gait = gait or Gait()
        self.model = model or Biped(self.gait.biped)

    # the law and M are built on first use: a controller on a run-time model (a ``BoundBiped`` of symbols, what
    # the compiled walk composes) only ever gives ``law_expressions``
    @functools.cached_property
    def law(self) -> ca.Function:  # documented in the class docstring
        t = ca.SX.sym("t")
        q = ca.SX.sym("q", 5)
        dq = ca.SX.sym("dq", 5)
        gains = ca.SX.sym("gains", N_GAIN_PARAMS)
        ins, names = [t, q, dq, gains], ["t", "q", "dq", "gains"]
        ddq0 = None
        if self.torso_acceleration == "measured":
            ddq0 = ca.SX.sym("ddq0")
            ins, names = ins + [ddq0], names + ["ddq0"]
        law = self.law_expressions(q, dq, ca.vertcat(*self.gait.reference(t)), gains, ddq0)
        outs = ["tau", "s", "u", "k", "det_M"]
        return ca.Function("sliding_mode_law", ins, [law[k] for k in outs], names, outs)

    @functools.cached_property
    def M(self) -> ca.Function:  # noqa: N802 - eq 31's name; documented in the class docstring
        q = ca.SX.sym("q", 5)
        gains = ca.SX.sym("gains", N_GAIN_PARAMS)
        lam_a, lam0, alpha0, *_ = unpack_gains(gains)
        M, _ = surface_coupling(self.model.mass_matrix(q), alpha0)
        return ca.Function("surface_coupling", [q, gains], [M], ["q", "gains"], ["M"])

    def law_expressions(self, q, dq, r, gains, ddq0=None) -> dict:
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
        ddq0 : casadi.SX, optional
            The measured torso acceleration, used by eq 26 when ``torso_acceleration`` is "measured" (ignored with
            "model"); None: ``tau`` is eq 26 with eq 25's prediction, and the closed loop solves the pair from
            ``tau_base`` and ``tau_ddq0`` (``measured_torso_pair``).

        Returns
        -------
        dict of casadi.SX
            As ``sliding_mode_law``: s, M, det_M, u, ddq0, tau, k, tau_base, tau_ddq0.
        """
        m = self.model
        q_d, dq_d, ddq_d = (REFERENCE.part(r, n) for n in REFERENCE.names)
        measured = ddq0 if self.torso_acceleration == "measured" else None
        return sliding_mode_law(m.mass_matrix(q), m.coriolis(q, dq) + m.gravity(q), q - q_d, dq - dq_d, ddq_d, gains,
                                robust_gain=self.robust_gain, ddq0_measured=measured)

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
