"""What the frozen-time tuner (``workbench.tune.frozen``) is told: its options, the gains' bounds and the rule that sets
eta.

eta does not enter A(t), so the tuner's NLP (``workbench.tune.nlp``) leaves it alone; :func:`eta_rule` chooses it
after the solve. The impact's velocity jump at the end of the reference step throws the state off the surfaces by
s+ (evaluated with the law's own s); the reaching time of eq 29 is |s_i+| / eta_i, so eta_i = |s_i+| /
(``reach_fraction`` T) reaches the surfaces within that fraction of the step. The robustness term adds torques
W k sat(s/phi) with W = -d tau / d(k sat) = d tau / d ddq_a^d (from the law by AD); eta is then scaled down uniformly
if max over the gait of sum_j |W_ij| eta_j exceeds ``robust_torque_max`` and kept within [``eta_min``,
``eta_max``].
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from workbench.core.errors import ParameterError
from workbench.core.layout import GAINS
from workbench.core.validate import check_bool, check_choice, check_int, check_real
from workbench.model.biped import Biped
from workbench.model.control import SurfaceGains, sliding_mode_law
from workbench.model.gait import Gait

__all__ = ["TuneBounds", "EtaRule", "TuneOptions", "eta_rule", "STARTS_MAX", "SEED_MAX", "GAIT_SAMPLES_MAX"]

#: Most starts of a multi-start tuner (each one a full NLP solve), shared by ``TuneOptions`` and
#: ``workbench.tune.orbital.OrbitalOptions``.
STARTS_MAX = 10_000
#: Largest seed of a tuner's random starts: a signed 64-bit integer (JSON, numpy and C all keep it exactly).
SEED_MAX = 2**63 - 1
#: Most sample times over one step of a tuner's gait grid (``EtaRule.samples``, ``TuneOptions.samples``).
GAIT_SAMPLES_MAX = 100_000


@dataclass(frozen=True)
class TuneBounds:
    """Bounds on every tuned gain, the same for all four joints (checked: finite, lower < upper, lam_a > 0).

    Parameters
    ----------
    lam_a : (float, float)
        Bounds of the diagonal of lambda_a (1/s); the lower one > 0.
    lam0 : (float, float)
        Bounds of the torso position weights lam0 (1/s).
    alpha0 : (float, float)
        Bounds of the torso velocity weights alpha0 (dimensionless).

    Examples
    --------
    >>> lo, hi = TuneBounds(lam_a=(2, 50)).arrays()
    >>> lo.tolist()[::4], hi.tolist()[::4]
    ([2.0, -300.0, -40.0], [50.0, 300.0, 40.0])
    """

    lam_a: tuple = (1.0, 60.0)
    lam0: tuple = (-300.0, 300.0)
    alpha0: tuple = (-40.0, 40.0)

    def __post_init__(self) -> None:
        for name in ("lam_a", "lam0", "alpha0"):
            lo, hi = (float(v) for v in getattr(self, name))
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise ParameterError(f"`bounds.{name}`=({lo}, {hi}) must be finite with lower < upper")
            object.__setattr__(self, name, (lo, hi))
        if self.lam_a[0] <= 0:
            raise ParameterError(f"`bounds.lam_a` lower bound {self.lam_a[0]} must be > 0 (lam_a positive diagonal)")

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """The bounds as vectors in the order of the tuned gains.

        Returns
        -------
        lo, hi : numpy.ndarray
            (12,) lower and upper bounds of [lam_a (4), lam0 (4), alpha0 (4)] (``layout.SURFACE``).
        """
        lo = np.r_[[self.lam_a[0]] * 4, [self.lam0[0]] * 4, [self.alpha0[0]] * 4]
        hi = np.r_[[self.lam_a[1]] * 4, [self.lam0[1]] * 4, [self.alpha0[1]] * 4]
        return lo, hi


@dataclass(frozen=True)
class EtaRule:
    """How :func:`eta_rule` picks eta after the solve (eta does not enter A(t); see the module docstring).

    Attributes
    ----------
    reach_fraction : float
        The surfaces are reached within this fraction of the step time after the impact's jump (0, 1].
    robust_torque_max : float
        eta is scaled down so the robustness term's peak torque over the gait stays below this (N m).
    eta_min, eta_max : float
        eta is kept within these (1/s^2).
    samples : int
        Gait samples for the peak torque.
    """

    reach_fraction: float = 0.2
    robust_torque_max: float = 200.0
    eta_min: float = 5.0
    eta_max: float = 400.0
    samples: int = 101

    def __post_init__(self) -> None:
        _set = object.__setattr__
        _set(self, "reach_fraction", check_real("reach_fraction", self.reach_fraction, 0, 1, lo_open=True,
                                                limit="a fraction of the step time"))
        _set(self, "robust_torque_max", check_real("robust_torque_max", self.robust_torque_max, 0, lo_open=True,
                                                   unit="N m"))
        _set(self, "eta_min", check_real("eta_min", self.eta_min, 0, lo_open=True))
        _set(self, "eta_max", check_real("eta_max", self.eta_max, self.eta_min, limit="`eta_min`"))
        _set(self, "samples", check_int("samples", self.samples, 2, GAIT_SAMPLES_MAX, limit="GAIT_SAMPLES_MAX"))


@dataclass(frozen=True)
class TuneOptions:
    """The frozen-time tuner's settings (``workbench.tune.frozen.tune``), checked at construction (``ParameterError``).

    Attributes
    ----------
    samples : int
        Gait samples N the margin is maximised over.
    starts : int
        Starts of the multi-start: the paper's gains, the paper's with lam0 and alpha0 negated, then seeded random
        points.
    seed : int
        Seed of the random starts.
    same_sign : bool
        Constrain lam0_i alpha0_i >= 0 (the paper's guideline).
    det_M_min : float or None
        Constrain |det M| >= this at every sample, on the side of det M's sign at the start (None: off).
    bounds : TuneBounds
        Bounds on every tuned gain.
    dense_samples : int
        The best start is re-checked by eigenvalues on this many samples.
    frequency_scale : float
        omega (1/s) scaling the characteristic polynomial's coefficients to O(1).
    hessian : str
        "exact" or "limited-memory" (Ipopt).
    max_iter : int
        Ipopt iterations per solve.
    eta : EtaRule
        How eta is chosen after the solve.
    slots : int
        Sample slots of the NLP solved by sample exchange.
    compiled : bool
        Evaluate the NLP's functions as cached C.

    Examples
    --------
    >>> TuneOptions(samples=50, starts=2, eta=EtaRule(reach_fraction=0.5)).eta.reach_fraction
    0.5
    """

    samples: int = 200
    starts: int = 4
    seed: int = 0
    same_sign: bool = True
    det_M_min: float | None = 0.5
    bounds: TuneBounds = field(default_factory=lambda: TuneBounds())
    dense_samples: int = 2000
    frequency_scale: float = 10.0
    hessian: str = "exact"
    max_iter: int = 300
    eta: EtaRule = field(default_factory=lambda: EtaRule())
    slots: int = 64
    compiled: bool = True

    def __post_init__(self) -> None:
        _set = object.__setattr__
        _set(self, "samples", check_int("samples", self.samples, 2, GAIT_SAMPLES_MAX,
                                        limit="GAIT_SAMPLES_MAX sample times over one step"))
        _set(self, "starts", check_int("starts", self.starts, 1, STARTS_MAX, limit="STARTS_MAX"))
        _set(self, "seed", check_int("seed", self.seed, 0, SEED_MAX, limit="SEED_MAX"))
        _set(self, "same_sign", check_bool("same_sign", self.same_sign))
        _set(self, "det_M_min", check_real("det_M_min", self.det_M_min, 0, optional=True))
        _set(self, "dense_samples", check_int("dense_samples", self.dense_samples, 2, 1_000_000))
        _set(self, "frequency_scale", check_real("frequency_scale", self.frequency_scale, 0, lo_open=True,
                                                 unit="1/s"))
        check_choice("hessian", self.hessian, ("exact", "limited-memory"))
        _set(self, "max_iter", check_int("max_iter", self.max_iter, 1, 1_000_000))
        _set(self, "slots", check_int("slots", self.slots, 2, 100_000))
        _set(self, "compiled", check_bool("compiled", self.compiled))
        if not isinstance(self.bounds, TuneBounds):
            raise ParameterError(f"`bounds` must be a TuneBounds, got a {type(self.bounds).__name__}")
        if not isinstance(self.eta, EtaRule):
            raise ParameterError(f"`eta` must be an EtaRule, got a {type(self.eta).__name__}")


def eta_rule(gains: SurfaceGains, gait: Gait | None = None, model: Biped | None = None,
             rule: EtaRule | None = None) -> tuple[np.ndarray, dict]:
    """eta from the reaching time after the impact's jump, capped by the robustness term's peak torque.

    See the module docstring for the rule. Only ``gains``' surface parameters (lam_a, lam0, alpha0) matter: its eta
    is replaced.

    Parameters
    ----------
    gains : SurfaceGains
        The surface gains eta is chosen for.
    gait : Gait, optional
        The reference (default: the paper's).
    model : Biped, optional
        The controller's model (default: ``Biped(gait.biped)``).
    rule : EtaRule, optional
        The rule's settings (default: ``EtaRule()``).

    Returns
    -------
    eta : numpy.ndarray
        (4,) reaching rates (1/s^2), within [``rule.eta_min``, ``rule.eta_max``].
    info : dict
        JSON-ready: ``s_plus`` (4, |s| just after the impact, 1/s), ``reach_time_s`` (4), ``peak_robust_torque_Nm``,
        ``torque_cap_factor`` (the uniform scale-down, <= 1), ``reach_fraction``, ``robust_torque_max``.
    """
    rule = rule or EtaRule()
    reach_fraction, robust_torque_max = rule.reach_fraction, rule.robust_torque_max
    eta_min, eta_max, samples = rule.eta_min, rule.eta_max, rule.samples
    gait = gait or Gait()
    model = model or Biped(gait.biped)
    T = gait.step_time
    t = ca.SX.sym("t")
    q = ca.SX.sym("q", 5)
    dq = ca.SX.sym("dq", 5)
    gv = ca.SX.sym("g", GAINS.size)
    q_d, dq_d, ddq_d = gait.reference(t)
    D = model.mass_matrix(q)
    f = model.coriolis(q, dq) + model.gravity(q)
    ddq_free = ca.SX.sym("ddq_d", 5)
    law = sliding_mode_law(D, f, q - q_d, dq - dq_d, ddq_free, gv, robust=False)
    s_fun = ca.Function("s", [t, q, dq, gv, ddq_free], [law["s"]])
    W_fun = ca.Function("W", [t, q, dq, gv, ddq_free], [ca.jacobian(law["tau"], ddq_free[:4])])
    gvec = gains.as_vector()
    qT, dqT, _ = gait.reference(T)
    q_plus, dq_plus, _ = model.impact(qT, dqT)
    s_plus = np.abs(np.array(s_fun(0.0, q_plus, dq_plus, gvec, gait.reference(t=0.0)["ddq_d"])).ravel())
    eta = np.maximum(s_plus / (reach_fraction * T), eta_min)
    ts = np.linspace(0.0, T, samples)
    ref = gait.reference.map(samples)(ts)
    W = np.array(W_fun.map(samples)(ts, ref[0], ref[1], gvec, ref[2])).reshape(4, samples, 4).transpose(1, 0, 2)
    peak = float(np.max(np.abs(W) @ eta))
    factor = min(1.0, robust_torque_max / peak) if peak > 0 else 1.0
    eta = np.clip(eta * factor, eta_min, eta_max)
    info = {"s_plus": s_plus.tolist(), "reach_time_s": (s_plus / eta).tolist(),
            "peak_robust_torque_Nm": float(np.max(np.abs(W) @ eta)), "torque_cap_factor": factor,
            "reach_fraction": reach_fraction, "robust_torque_max": robust_torque_max}
    return eta, info
