"""What a walk must stay within to be real on hardware: a stance foot that pushes on the ground (F_y >= ``grf_min``),
does not slip (|F_x| <= ``mu`` F_y) and actuators that deliver the torque (|tau_i| <= ``torque_max``), at every
sample.

The robust tuner (``workbench.tune.robust``) constrains its scenarios' walks with these limits, and the independent
instruments that check its result afterwards (``workbench.analysis``: the push check, the frontier, the Monte
Carlo) count a walk as good only if it completes its steps within the same limits. The engines never clip a torque:
a limit is a verdict on the walk, not a change to it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from workbench.core.errors import ParameterError
from workbench.core.validate import check_real

__all__ = ["Limits", "LIMIT_NAMES"]

#: the limits, in the order of :meth:`Limits.margins`
LIMIT_NAMES = ("grf_min", "friction", "torque")


@dataclass(frozen=True)
class Limits:
    """The physical limits a walk is judged by, checked at construction (``ParameterError``).

    Parameters
    ----------
    grf_min : float
        Lower bound on the stance foot's vertical force (N, >= 0). 0: only the point foot's own condition (it must
        not lift off).
    mu : float
        Friction coefficient (> 0): |F_x| <= mu F_y.
    torque_max : float
        Bound on every |tau_i| (N m, > 0).

    Examples
    --------
    >>> Limits().torque_max, Limits(torque_max=300).mu
    (600.0, 0.6)
    """

    grf_min: float = 0.0
    mu: float = 0.6
    torque_max: float = 600.0

    def __post_init__(self) -> None:
        s = object.__setattr__
        s(self, "grf_min", check_real("grf_min", self.grf_min, 0.0, unit="N"))
        s(self, "mu", check_real("mu", self.mu, 0.0, 10.0, lo_open=True))
        s(self, "torque_max", check_real("torque_max", self.torque_max, 0.0, lo_open=True, unit="N m"))

    def margins(self, grf_y, grf_x, tau) -> np.ndarray:
        """The smallest slack of each limit over the samples (>= 0: within it).

        Parameters
        ----------
        grf_y, grf_x : array_like
            (n,) the stance foot's vertical and horizontal forces (N).
        tau : array_like
            (n, 4) the joint torques (N m).

        Returns
        -------
        numpy.ndarray
            (3,) in the order of ``LIMIT_NAMES``: min F_y - grf_min (N), min mu F_y - |F_x| (N) and
            torque_max - max |tau| (N m); NaN without samples.
        """
        fy, fx = np.asarray(grf_y, dtype=float).ravel(), np.asarray(grf_x, dtype=float).ravel()
        tau = np.asarray(tau, dtype=float).reshape(fy.size, -1) if fy.size else np.zeros((0, 4))
        if fy.size != fx.size:
            raise ParameterError(f"`grf_x` has {fx.size} samples, `grf_y` {fy.size}")
        if fy.size == 0:
            return np.full(len(LIMIT_NAMES), np.nan)
        return np.array([fy.min() - self.grf_min, (self.mu * fy - np.abs(fx)).min(),
                         self.torque_max - np.abs(tau).max()])

    def walk_margins(self, result) -> dict:
        """:meth:`margins` of a ``WalkResult``'s samples, by name.

        Parameters
        ----------
        result : WalkResult
            A sampled walk.

        Returns
        -------
        dict
            ``LIMIT_NAMES`` -> slack (NaN without samples).
        """
        return dict(zip(LIMIT_NAMES, (float(v) for v in self.margins(result.grf[:, 1], result.grf[:, 0],
                                                                      result.tau))))

    def within_batch(self, batch) -> np.ndarray:
        """Which walks of a sampled ``WalkBatch`` completed their steps within the limits.

        Parameters
        ----------
        batch : WalkBatch
            From ``FastWalk.walk_many(..., driver=DriverOptions(samples=True))``.

        Returns
        -------
        numpy.ndarray
            (n,) bool: completed, min F_y >= grf_min, max |F_x| / F_y <= mu and max |tau| <= torque_max.

        Raises
        ------
        ParameterError
            The batch was walked without samples (its sampled figures are NaN).
        """
        if np.any(batch.lift_off_samples < 0):
            raise ParameterError("the batch has no samples: walk it with DriverOptions(samples=True)")
        with np.errstate(invalid="ignore"):
            return ((batch.status_code == 0) & (batch.min_grf_y >= self.grf_min)
                    & (np.nan_to_num(batch.required_friction, nan=np.inf) <= self.mu)
                    & (batch.peak_tau.max(axis=1) <= self.torque_max))

    def binding_batch(self, batch) -> list:
        """For each walk of a sampled ``WalkBatch``, what it broke first in this order: its status (the walk did not
        complete), then ``LIMIT_NAMES``; "" for a walk within every limit.

        Parameters
        ----------
        batch : WalkBatch
            A sampled batch.

        Returns
        -------
        list of str
            One name per walk: the status (``"fell"``, ...), ``"grf_min"``, ``"friction"``, ``"torque"`` or "".
        """
        from workbench.core.layout import DRIVER_STATUS

        ok = self.within_batch(batch)
        out = []
        for i in range(batch.status_code.size):
            if ok[i]:
                out.append("")
            elif batch.status_code[i] != 0:
                out.append(DRIVER_STATUS[int(batch.status_code[i])])
            elif batch.min_grf_y[i] < self.grf_min:
                out.append("grf_min")
            elif not np.nan_to_num(batch.required_friction[i], nan=np.inf) <= self.mu:
                out.append("friction")
            else:
                out.append("torque")
        return out
