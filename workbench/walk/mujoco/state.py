"""MuJoCo's state in the workbench's coordinates and back (``StateMap``), for either stance leg.

MuJoCo's qpos is [hip_x, hip_z, torso, hip_a, knee_a, hip_b, knee_b] (``mjcf.JOINTS``): the hip's world position and
five hinge angles, qvel their rates. The workbench's q = [q1, q2, q3, q4, q0] (docs/conventions.md) is a signed
permutation of the five angles, ``q = P angles``: with leg a the stance leg, q1 = knee_a, q2 = hip_a, q3 = -hip_b,
q4 = knee_b, q0 = torso (the swing hip's angle is measured the other way round, ``impact.RELABEL``'s q3' = -q2); with
leg b, a and b exchange. dq = P qvel[2:] likewise, exact whatever the feet do; the stance foot's position is the hip's
minus the hip's position above the foot (``symbolic_kinematics``). Back, with the stance foot pinned at ``foot``: the
hip at foot + hip(q), its velocity J_hip(q) dq. The motors' controls are P^T [tau, 0] without its torso row (the
torques are the generalised forces of q1..q4).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from workbench.core.errors import ParameterError
from workbench.model.biped import symbolic_kinematics
from workbench.model.params import BipedParams

__all__ = ["StateMap", "STANCE_LEGS", "permutation"]

#: The stance leg's name by its index (0: leg a, 1: leg b).
STANCE_LEGS = ("a", "b")

# columns: the angles [torso, hip_a, knee_a, hip_b, knee_b]; rows: q1, q2, q3, q4, q0
_P = {0: ((0, 0, 1, 0, 0), (0, 1, 0, 0, 0), (0, 0, 0, -1, 0), (0, 0, 0, 0, 1), (1, 0, 0, 0, 0)),
      1: ((0, 0, 0, 0, 1), (0, 0, 0, 1, 0), (0, -1, 0, 0, 0), (0, 0, 1, 0, 0), (1, 0, 0, 0, 0))}


def permutation(stance: int) -> np.ndarray:
    """The signed permutation P with q = P angles (angles = qpos[2:7]) for a stance leg.

    Parameters
    ----------
    stance : {0, 1}
        The stance leg: 0 leg a, 1 leg b.

    Returns
    -------
    numpy.ndarray
        (5, 5); orthogonal, so angles = P^T q.

    Raises
    ------
    ParameterError
        ``stance`` is not 0 or 1.

    Examples
    --------
    >>> permutation(0) @ [0.1, 0.2, 0.3, 0.4, 0.5]   # torso, hip_a, knee_a, hip_b, knee_b -> q1..q4, q0
    array([ 0.3,  0.2, -0.4,  0.5,  0.1])
    """
    if stance not in _P:
        raise ParameterError(f"`stance`={stance!r} must be 0 (leg a) or 1 (leg b)")
    return np.array(_P[stance], dtype=float)


class StateMap:
    """The maps between MuJoCo's (qpos, qvel) and the workbench's (q, dq, stance foot), for one robot.

    Parameters
    ----------
    params : BipedParams, optional
        The robot (default: Table I): its link lengths place the hip above the stance foot.

    Attributes
    ----------
    params : BipedParams
        As given.
    embedding : casadi.Function
        ``embedding(q, dq) -> (hip, hip_velocity, J, bias)``: with the stance foot pinned at the origin, the hip's
        position (2), velocity (2), its Jacobian d hip / dq (2x5) and dJ/dt dq (2).

    Examples
    --------
    >>> import numpy as np
    >>> m = StateMap()
    >>> q, dq = np.array([0.1, -0.2, 0.3, 0.4, 0.05]), np.arange(5.0)
    >>> qpos, qvel = m.to_mujoco(q, dq, stance=1, foot=(2.0, 0.0))
    >>> q2, dq2, foot = m.to_workbench(qpos, qvel, stance=1)
    >>> bool(np.allclose(q2, q) and np.allclose(dq2, dq) and np.allclose(foot, [2.0, 0.0]))
    True
    """

    def __init__(self, params: BipedParams | None = None):
        self.params = params or BipedParams.paper()
        q, dq = ca.SX.sym("q", 5), ca.SX.sym("dq", 5)
        hip = symbolic_kinematics(self.params, q).hip
        J = ca.jacobian(hip, q)
        v = ca.mtimes(J, dq)
        self.embedding = ca.Function("pinned_embedding", [q, dq], [hip, v, J, ca.jtimes(v, q, dq)],
                                     ["q", "dq"], ["hip", "hip_velocity", "J", "bias"])

    def to_workbench(self, qpos, qvel, stance: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """MuJoCo's state as the workbench's, with ``stance`` the stance leg.

        Parameters
        ----------
        qpos, qvel : array_like
            MuJoCo's (7,) position and velocity (``mjcf.JOINTS``).
        stance : {0, 1}
            The stance leg.

        Returns
        -------
        q, dq : numpy.ndarray
            (5,) the workbench's coordinates and rates.
        foot : numpy.ndarray
            (2,) the stance foot's world position (x, height of its centre; m).
        """
        P = permutation(stance)
        qpos, qvel = np.asarray(qpos, dtype=float), np.asarray(qvel, dtype=float)
        q, dq = P @ qpos[2:7], P @ qvel[2:7]
        hip = np.array(self.embedding(q, dq)[0]).ravel()
        return q, dq, qpos[:2] - hip

    def to_mujoco(self, q, dq, stance: int, foot=(0.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
        """The workbench's state as MuJoCo's, the stance foot pinned at ``foot``.

        Parameters
        ----------
        q, dq : array_like
            (5,) the workbench's coordinates and rates.
        stance : {0, 1}
            The stance leg.
        foot : array_like
            (2,) the stance foot's world position (m).

        Returns
        -------
        qpos, qvel : numpy.ndarray
            (7,) MuJoCo's position and velocity.
        """
        P = permutation(stance)
        q, dq = np.asarray(q, dtype=float).ravel(), np.asarray(dq, dtype=float).ravel()
        hip, v = (np.array(x).ravel() for x in self.embedding(q, dq)[:2])
        return np.r_[np.asarray(foot, dtype=float) + hip, P.T @ q], np.r_[v, P.T @ dq]

    def pinned_jacobian(self, q, dq, stance: int) -> tuple[np.ndarray, np.ndarray]:
        """qvel = T dq and MuJoCo's acceleration = T ddq + b with the stance foot pinned.

        Parameters
        ----------
        q, dq : array_like
            (5,) the workbench's coordinates and rates.
        stance : {0, 1}
            The stance leg.

        Returns
        -------
        T : numpy.ndarray
            (7, 5) d qpos / d q.
        b : numpy.ndarray
            (7,) dT/dt dq (zero but for the hip's two rows).
        """
        _, _, J, bias = self.embedding(np.asarray(q, dtype=float), np.asarray(dq, dtype=float))
        T = np.vstack([np.array(J), permutation(stance).T])
        return T, np.r_[np.array(bias).ravel(), np.zeros(5)]

    @staticmethod
    def controls(tau, stance: int) -> np.ndarray:
        """The motors' controls (``mjcf.ACTUATORS``: hip_a, knee_a, hip_b, knee_b) of the torques tau1..tau4.

        Parameters
        ----------
        tau : array_like
            (4,) the generalised forces of q1..q4 (N m).
        stance : {0, 1}
            The stance leg.

        Returns
        -------
        numpy.ndarray
            (4,) the controls (N m).
        """
        return permutation(stance).T[1:, :4] @ np.asarray(tau, dtype=float).ravel()  # P^T [tau, 0] without the torso
