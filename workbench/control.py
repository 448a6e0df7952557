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
    """Surface parameters and robustness gains of eqs 27-35.

    ``lam_a``: diagonal of lambda_a (1/s, > 0); ``lam0`` (1/s) and ``alpha0`` (-): torso error weights; ``eta``
    (1/s^2, > 0): reaching rates of eq 29; ``phi`` (1/s, > 0): boundary layers of sat(s/phi); ``F0`` (N m, >= 0): the
    bound of eq 35 on the torso's model error and disturbance. Scalars are broadcast to the four joints.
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
        """Section 6: eta = 40, lam0 = 143, lam_a = diag(35, 7, 7, 7), alpha0 = 14, phi = 0.01."""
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
        """Packed parameter vector [lam_a, lam0, alpha0, eta, phi, F0] (the controller Function's ``gains``)."""
        return np.concatenate([self.lam_a, self.lam0, self.alpha0, self.eta, self.phi, [self.F0]])

    @classmethod
    def from_vector(cls, v, check_sign: bool = True) -> SurfaceGains:
        v = np.asarray(v, dtype=float).ravel()
        if v.size != N_GAIN_PARAMS:
            raise ParameterError(f"`gains` vector has {v.size} entries, expected {N_GAIN_PARAMS}")
        parts = GAINS.split(v)
        return cls(**{n: (float(x) if np.ndim(x) == 0 else tuple(x)) for n, x in parts.items()},
                   check_sign=check_sign)

    def to_dict(self) -> dict:
        return {"lam_a": list(self.lam_a), "lam0": list(self.lam0), "alpha0": list(self.alpha0),
                "eta": list(self.eta), "phi": list(self.phi), "F0": self.F0}

    @classmethod
    def from_dict(cls, data: dict, where: str = "gains") -> SurfaceGains:
        """From ``to_dict()``'s form; types are checked first (``ConfigError`` naming ``where`` and the key)."""
        from .params import from_dict

        return from_dict(cls, data, where=where)

    def save(self, path) -> Path:
        """Write ``to_dict()`` as JSON, atomically (a kill leaves the old file or the new one, never half of one):
        the file ``workbench simulate/reproduce/export --gains`` read."""
        return atomic_write_json(path, self.to_dict())

    @classmethod
    def load(cls, path) -> SurfaceGains:
        """Read a gains JSON file written by ``save`` (unknown keys are an error)."""
        path = Path(path)
        try:
            data = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as exc:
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
    """Symbolic eqs 27-34: returns dict with s, M, det_M, u, ddq0, tau, k (all SX).

    ``D`` (5x5) and ``f`` = C + G (5) are the controller's model at the measured state; ``e``/``de`` the tracking
    errors; ``ddq_d`` the reference acceleration; ``gains`` the packed vector. ``robust=False`` drops the
    k sat(s/phi) term (the sliding-phase dynamics of eq 37).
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

    ``model`` is the estimate ("hat") of the paper; the plant simulated may differ (a mass or inertia error).

    - ``law(t, q, dq, gains) -> (tau, s, u, k, det_M)``: t is the time in the step, ``gains`` the packed vector of
      ``SurfaceGains.as_vector()`` so gains are runtime parameters (tuning, C export).
    - ``law_expressions(q, dq, r, gains)``: the law's symbolic pieces (``sliding_mode_law``'s dict) for a given
      reference r = [q_d, dq_d, ddq_d] (15), on this controller's model and ``robust_gain``.
    - ``M(q, gains) -> M``: eq 31, checked along the gait by ``check_gains``.

    ``robust_gain``: "eq34" (the paper's k) or "coupled" (a k that covers how a torso disturbance actually reaches
    ds/dt through eqs 25-26; see ``sliding_mode_law``).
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
        m = self.model
        q_d, dq_d, ddq_d = (REFERENCE.part(r, n) for n in REFERENCE.names)
        return sliding_mode_law(m.mass_matrix(q), m.coriolis(q, dq) + m.gravity(q), q - q_d, dq - dq_d, ddq_d, gains,
                                robust_gain=self.robust_gain)

    def check_gains(self, gains: SurfaceGains, samples: int = 201) -> float:
        """Largest condition number of M (eq 31) along the reference; raises if M is singular or nearly so."""
        T = self.gait.step_time
        ts = np.linspace(0.0, T, samples)
        q_d = np.array(self.gait.reference.map(samples)(ts)[0])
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
