"""The biped as a MuJoCo model: MJCF text generated from ``BipedParams`` (Table I) and the contact's parameters.

The model is planar in MuJoCo's x-z plane (x forward, z up: the workbench's x and y). The base is the torso, whose
body frame sits at the hip: two slides (``hip_x``, ``hip_z``) place the hip and one hinge (``torso``) about +y turns
the torso, so that hinge's angle is the workbench's q0 (a rotation about +y tilts an upward vector forward). Two
identical legs, ``a`` and ``b``, hang from the hip: a femur on a hip hinge and a tibia on a knee hinge, all about +y,
each angle relative to its parent. With leg ``a`` the stance leg the workbench's coordinates are
q = [knee_a, hip_a, -hip_b, knee_b, torso] (``workbench.walk.mujoco.state``); both legs being the same, exchanging
the legs' roles at touchdown is a relabelling only, as in the paper.

Each link's ``<inertial>`` is Table I's mass at its centre of mass (the ``com_*`` distance from the proximal joint
along the link) with the central inertia ``BipedParams.central_inertia`` on every axis (only the y axis acts in the
plane). The links' capsules are drawn but collide with nothing: the only contacts are the point feet, small spheres
centred on the tibias' ends, with the ground plane, which lies one foot radius below z = 0 so that a foot's centre
is at height 0 when it touches, as the workbench's point foot. Four motors (gear 1) drive the hips and knees; their
``ctrlrange`` is +-``torque_max`` when one is given.
"""

from __future__ import annotations

from dataclasses import dataclass

from workbench.core.errors import ParameterError
from workbench.core.validate import check_choice, check_real, check_vector
from workbench.model.params import BipedParams

__all__ = ["ContactParams", "biped_mjcf", "build_model", "JOINTS", "ACTUATORS", "FEET", "INTEGRATORS", "CONES"]

#: The model's joints in the order of qpos and qvel (one coordinate each).
JOINTS = ("hip_x", "hip_z", "torso", "hip_a", "knee_a", "hip_b", "knee_b")
#: The motors in the order of ``ctrl``: each drives the joint of its name.
ACTUATORS = ("hip_a", "knee_a", "hip_b", "knee_b")
#: The foot sites (and geoms) of legs a and b.
FEET = ("foot_a", "foot_b")
#: MuJoCo's integrators, by their MJCF names.
INTEGRATORS = ("Euler", "RK4", "implicit", "implicitfast")
#: MuJoCo's friction cones.
CONES = ("elliptic", "pyramidal")


@dataclass(frozen=True)
class ContactParams:
    """The feet's contact with the ground, in MuJoCo's soft-constraint terms; frozen and checked at construction.

    MuJoCo's contact is a spring-damper on the penetration acting through its constraint solver: ``solref`` =
    (``timeconst``, ``dampratio``) sets the reference acceleration's time constant and damping ratio (independent of
    the mass), ``solimp`` the impedance's rise with penetration. The default time constant, 5 ms, is four times stiffer
    than MuJoCo's own default (0.02 s) so a touchdown lasts a few milliseconds, and 50 times the loop's default physics
    time step (0.1 ms, ``loop.LoopOptions.timestep``; MuJoCo asks for at least 2); the ``solimp`` and damping ratio are
    MuJoCo's defaults.

    Parameters
    ----------
    timeconst : float
        solref[0] (s, > 0): the contact's time constant; smaller is stiffer (towards the rigid impact). 0.005.
    dampratio : float
        solref[1] (> 0): the damping ratio; 1 is critical damping (no bounce). 1.0.
    solimp : tuple of 5 floats
        MuJoCo's (dmin, dmax, width, midpoint, power): the impedance rises from dmin to dmax over ``width`` (m) of
        penetration. (0.9, 0.95, 0.001, 0.5, 2.0), MuJoCo's default.
    friction : float
        The sliding friction coefficient mu (> 0) of foot and ground: 0.6, ``workbench.walk.limits.Limits().mu``.
    foot_radius : float
        The point foot's sphere (m, > 0, <= 0.05): 0.005.
    cone : {"elliptic", "pyramidal"}
        MuJoCo's friction cone: ``"elliptic"`` (the true Coulomb cone, default) or its pyramid.

    Examples
    --------
    >>> ContactParams().solref
    (0.005, 1.0)
    >>> ContactParams(timeconst=-1)
    Traceback (most recent call last):
    ...
    workbench.core.errors.ParameterError: `contact.timeconst`=-1 s must be a finite number in (0, 1]
    """

    timeconst: float = 0.005
    dampratio: float = 1.0
    solimp: tuple = (0.9, 0.95, 0.001, 0.5, 2.0)
    friction: float = 0.6
    foot_radius: float = 0.005
    cone: str = "elliptic"

    def __post_init__(self) -> None:
        s = object.__setattr__
        s(self, "timeconst", check_real("contact.timeconst", self.timeconst, 0.0, 1.0, lo_open=True, unit="s"))
        s(self, "dampratio", check_real("contact.dampratio", self.dampratio, 0.0, 100.0, lo_open=True))
        s(self, "solimp", check_vector("contact.solimp", self.solimp, 5, 0.0))
        dmin, dmax, width = self.solimp[:3]
        if not (dmin < 1 and dmax < 1 and dmin <= dmax and width > 0):
            raise ParameterError(f"`contact.solimp`={self.solimp} must have 0 <= dmin <= dmax < 1 and width > 0 "
                                 "(MuJoCo's impedance)")
        s(self, "friction", check_real("contact.friction", self.friction, 0.0, 10.0, lo_open=True))
        s(self, "foot_radius", check_real("contact.foot_radius", self.foot_radius, 0.0, 0.05, lo_open=True,
                                          unit="m"))
        s(self, "cone", check_choice("contact.cone", self.cone, CONES))

    @property
    def solref(self) -> tuple[float, float]:
        """MuJoCo's ``solref``: (``timeconst``, ``dampratio``)."""
        return (self.timeconst, self.dampratio)


def _num(x: float) -> str:
    return repr(float(x))


def _vec(*xs: float) -> str:
    return " ".join(_num(x) for x in xs)


def _link(name: str, mass: float, com: float, inertia: float, length: float, down: bool, rgba: str) -> str:
    """A link's inertial and its drawn capsule, along -z (``down``) or +z from the body's origin."""
    sign = -1.0 if down else 1.0
    return (f'<inertial pos="0 0 {_num(sign * com)}" mass="{_num(mass)}" diaginertia="{_vec(*(inertia,) * 3)}"/>\n'
            f'<geom name="{name}" type="capsule" fromto="0 0 0 0 0 {_num(sign * length)}" size="0.03" '
            f'contype="0" conaffinity="0" rgba="{rgba}"/>')


def _leg(side: str, p: BipedParams, contact: ContactParams) -> str:
    rgba = "0.2 0.4 0.8 1" if side == "a" else "0.8 0.4 0.2 1"
    femur = _link(f"femur_{side}", p.m_femur, p.com_femur, p.central_inertia("femur"), p.len_femur, True, rgba)
    tibia = _link(f"tibia_{side}", p.m_tibia, p.com_tibia, p.central_inertia("tibia"), p.len_tibia, True, rgba)
    return f"""<body name="femur_{side}">
<joint name="hip_{side}" type="hinge" axis="0 1 0"/>
{femur}
<body name="tibia_{side}" pos="0 0 {_num(-p.len_femur)}">
<joint name="knee_{side}" type="hinge" axis="0 1 0"/>
{tibia}
<geom name="foot_{side}" type="sphere" pos="0 0 {_num(-p.len_tibia)}" size="{_num(contact.foot_radius)}" mass="0"
 contype="1" conaffinity="0" condim="3" friction="{_num(contact.friction)} 0 0" solref="{_vec(*contact.solref)}"
 solimp="{_vec(*contact.solimp)}" rgba="{rgba}"/>
<site name="foot_{side}" pos="0 0 {_num(-p.len_tibia)}" size="0.001"/>
</body>
</body>"""


def biped_mjcf(params: BipedParams | None = None, contact: ContactParams | None = None, *, timestep: float = 2e-4,
               integrator: str = "implicitfast", torque_max: float | None = None, contacts: bool = True) -> str:
    """The MJCF text of the biped (see the module docstring for the model).

    Parameters
    ----------
    params : BipedParams, optional
        The robot (default: Table I).
    contact : ContactParams, optional
        The feet's contact (default ``ContactParams()``).
    timestep : float
        MuJoCo's physics time step (s, in (0, 0.01]).
    integrator : {"Euler", "RK4", "implicit", "implicitfast"}
        MuJoCo's integrator (default ``"implicitfast"``).
    torque_max : float, optional
        The motors' ``ctrlrange`` is +-``torque_max`` (N m, > 0); None: unlimited.
    contacts : bool
        False disables every contact (a fall in free space, for checks of the dynamics).

    Returns
    -------
    str
        The MJCF document.

    Raises
    ------
    ParameterError
        A value out of range.

    Examples
    --------
    >>> text = biped_mjcf()
    >>> text.count("<joint "), text.count("<motor ")
    (7, 4)
    """
    p = params or BipedParams.paper()
    contact = contact or ContactParams()
    if not isinstance(p, BipedParams) or not isinstance(contact, ContactParams):
        raise ParameterError(f"`params` must be a BipedParams and `contact` a ContactParams, got a "
                             f"{type(p).__name__} and a {type(contact).__name__}")
    timestep = check_real("timestep", timestep, 0.0, 0.01, lo_open=True, unit="s")
    integrator = check_choice("integrator", integrator, INTEGRATORS)
    torque_max = check_real("torque_max", torque_max, 0.0, lo_open=True, optional=True, unit="N m")
    limit = ('ctrllimited="false"' if torque_max is None
             else f'ctrllimited="true" ctrlrange="{_num(-torque_max)} {_num(torque_max)}"')
    motors = "\n".join(f'<motor name="{j}" joint="{j}" gear="1" {limit}/>' for j in ACTUATORS)
    torso = _link("torso", p.m_torso, p.com_torso, p.central_inertia("torso"), p.len_torso, False, "0.5 0.5 0.5 1")
    flags = "" if contacts else '\n<flag contact="disable"/>'
    return f"""<mujoco model="five_link_biped">
<compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
<option timestep="{_num(timestep)}" gravity="0 0 {_num(-p.gravity)}" integrator="{integrator}" cone="{contact.cone}">
{flags}
</option>
<visual><global offwidth="640" offheight="480"/><headlight ambient="0.4 0.4 0.4" diffuse="0.7 0.7 0.7"/></visual>
<asset>
<texture name="grid" type="2d" builtin="checker" rgb1="0.85 0.85 0.8" rgb2="0.7 0.7 0.65" width="256" height="256"/>
<material name="grid" texture="grid" texrepeat="2 2" texuniform="true"/>
</asset>
<worldbody>
<light name="sun" pos="0 -3 4" dir="0 0.6 -0.8" directional="true"/>
<geom name="ground" type="plane" pos="0 0 {_num(-contact.foot_radius)}" size="0 0 0.1" contype="0"
 conaffinity="1" condim="3" friction="{_num(contact.friction)} 0 0" solref="{_vec(*contact.solref)}"
 solimp="{_vec(*contact.solimp)}" material="grid"/>
<body name="torso">
<camera name="side" mode="trackcom" pos="0 -3.2 -0.1" xyaxes="1 0 0 0 0 1"/>
<joint name="hip_x" type="slide" axis="1 0 0"/>
<joint name="hip_z" type="slide" axis="0 0 1"/>
<joint name="torso" type="hinge" axis="0 1 0"/>
{torso}
{_leg("a", p, contact)}
{_leg("b", p, contact)}
</body>
</worldbody>
<actuator>
{motors}
</actuator>
</mujoco>
"""


def build_model(params: BipedParams | None = None, contact: ContactParams | None = None, **kwargs):
    """The compiled ``mujoco.MjModel`` of :func:`biped_mjcf` (imports ``mujoco``).

    Parameters
    ----------
    params, contact
        As for :func:`biped_mjcf`.
    **kwargs
        ``timestep``, ``integrator``, ``torque_max``, ``contacts``: as for :func:`biped_mjcf`.

    Returns
    -------
    mujoco.MjModel
        The model.

    Raises
    ------
    ImportError
        The ``mujoco`` package is not installed (``pip install -e '.[mujoco]'``).
    """
    from workbench.walk.mujoco import require_mujoco

    mujoco = require_mujoco()
    return mujoco.MjModel.from_xml_string(biped_mjcf(params, contact, **kwargs))
