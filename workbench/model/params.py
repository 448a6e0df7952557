"""Parameters: frozen dataclasses of plain numbers, validated at construction.

The paper's values are the named constructors (``BipedParams.paper()``, ``GaitParams.paper()``); change a field with
``dataclasses.replace``. Pinned readings of the paper are in docs/conventions.md and the README.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from dataclasses import dataclass, fields
from typing import Any, Literal

from workbench.core.errors import ConfigError, ParameterError
from workbench.core.validate import check_choice, check_real, check_type

__all__ = ["BipedParams", "GaitParams", "from_dict", "to_dict", "LINKS", "PERTURBED", "perturbed_params"]


def _positive(obj: Any, *names: str, hi: float | None = None, unit: str = "", limit: str = "") -> None:
    """Check each field is a finite real > 0 (and <= ``hi``) and store it as a float (numpy scalars become plain
    floats)."""
    for name in names:
        object.__setattr__(obj, name, check_real(name, getattr(obj, name), 0, hi, lo_open=True, unit=unit,
                                                 limit=limit))


#: Shortest and longest step time a gait may have (s).
STEP_TIME_MIN, STEP_TIME_MAX = 0.01, 100.0
#: Fastest swing-foot speed at the step ends a gait may ask for (m/s).
FOOT_SPEED_MAX = 100.0
#: Longest step length, step height or hip height a gait may ask for (m): far beyond any leg's reach (the reach
#: check then says why), and small enough that the quintic's coefficients (eqs 8-9) stay finite.
GAIT_LENGTH_MAX = 100.0

@dataclass(frozen=True)
class BipedParams:
    """Geometry and inertia of the five-link biped (Table I of the paper).

    Frozen, and checked at construction: every number finite and > 0, each centre of mass within its link, each
    central inertia positive; a bad value raises ``ParameterError`` naming it. The defaults are Table I; change a
    field with ``dataclasses.replace``.

    Parameters
    ----------
    m_torso, m_femur, m_tibia : float
        Link masses (kg): 50, 8.6 and 6.4.
    com_torso, com_femur, com_tibia : float
        Distance (m) from the link's PROXIMAL joint (the hip for the torso and the femurs, the knee for the tibias)
        to its centre of mass: 0.33, 0.27 and 0.24.
    inertia_torso, inertia_femur, inertia_tibia : float
        The table's moments of inertia (kg m^2): 7.0, 0.69 and 0.44, read according to `inertia_about`.
    len_torso, len_femur, len_tibia : float
        Link lengths (m): torso 0.55 (hip to top), femur L2 = 0.41 (hip to knee), tibia L1 = 0.40 (knee to foot).
    gravity : float
        g (m/s^2), 9.81.
    inertia_about : {"proximal", "com"}
        How the table's inertias are read. ``"proximal"`` (default, see docs/conventions.md): about the proximal
        joint, so the central inertia is ``I - m d^2`` (7.0 kg m^2 cannot be the central inertia of a 50 kg,
        0.55 m torso). ``"com"``: the table's values are central inertias.

    Raises
    ------
    ParameterError
        A value out of range (its message names the field, the value and the limit).

    See Also
    --------
    GaitParams : the reference gait's parameters.
    workbench.model.biped.Biped : the symbolic model built from these numbers.

    Examples
    --------
    >>> from dataclasses import replace
    >>> p = BipedParams.paper()
    >>> p.total_mass, p.leg_length
    (80.0, 0.81)
    >>> round(p.central_inertia("torso"), 6)   # 7.0 - 50 * 0.33**2 about the torso's own centre of mass
    1.555
    >>> replace(p, com_femur=0.5)
    Traceback (most recent call last):
    ...
    workbench.core.errors.ParameterError: `com_femur`=0.5 m lies beyond the link: it must be <= `len_femur`=0.41 m
    """

    m_torso: float = 50.0
    m_femur: float = 8.6
    m_tibia: float = 6.4
    com_torso: float = 0.33
    com_femur: float = 0.27
    com_tibia: float = 0.24
    inertia_torso: float = 7.0
    inertia_femur: float = 0.69
    inertia_tibia: float = 0.44
    len_torso: float = 0.55
    len_femur: float = 0.41  # L2
    len_tibia: float = 0.40  # L1
    gravity: float = 9.81
    inertia_about: Literal["proximal", "com"] = "proximal"

    @classmethod
    def paper(cls) -> BipedParams:
        """Table I of the paper, inertias about the proximal joint.

        Returns
        -------
        BipedParams
            ``BipedParams()``: the defaults are the paper's values.
        """
        return cls()

    def __post_init__(self) -> None:
        _positive(self, "m_torso", "m_femur", "m_tibia", "com_torso", "com_femur", "com_tibia",
                  "inertia_torso", "inertia_femur", "inertia_tibia", "len_torso", "len_femur", "len_tibia",
                  "gravity")
        check_choice("inertia_about", self.inertia_about, ("proximal", "com"))
        for link, length in (("femur", self.len_femur), ("tibia", self.len_tibia), ("torso", self.len_torso)):
            d = getattr(self, f"com_{link}")
            if d > length:
                raise ParameterError(f"`com_{link}`={d} m lies beyond the link: it must be <= `len_{link}`={length} m")
        for link in ("torso", "femur", "tibia"):
            c = self.central_inertia(link)
            if c <= 0:
                m, d, i = (getattr(self, f"{p}_{link}") for p in ("m", "com", "inertia"))
                raise ParameterError(
                    f"`inertia_{link}`={i} kg m^2 about the proximal joint is below m d^2 = {m * d * d:.4g}: the "
                    f"central inertia would be {c:.4g} <= 0; raise it or set `inertia_about`='com'")

    def central_inertia(self, link: str) -> float:
        """Moment of inertia of a link about its own centre of mass (what the kinetic energy uses).

        Parameters
        ----------
        link : {"torso", "femur", "tibia"}
            Which link.

        Returns
        -------
        float
            ``I - m d^2`` (kg m^2) with ``inertia_about="proximal"``, the table's ``I`` with ``"com"``.
        """
        m, d, i = (getattr(self, f"{p}_{link}") for p in ("m", "com", "inertia"))
        return i - m * d * d if self.inertia_about == "proximal" else i

    def as_vector(self):
        """The parameters as the compiled walk reads them at run time (``layout.PLANT``), central inertias.

        Returns
        -------
        numpy.ndarray
            (13,) float: the masses, centre-of-mass distances, central inertias (``central_inertia``), lengths and g.
        """
        import numpy as np

        from workbench.core.layout import PLANT

        values = {n: getattr(self, n) for n in PLANT.names if not n.startswith("inertia_")}
        values.update({f"inertia_{k}": self.central_inertia(k) for k in ("torso", "femur", "tibia")})
        return np.array([values[n] for n in PLANT.names], dtype=float)

    @classmethod
    def from_vector(cls, v) -> BipedParams:
        """The inverse of :meth:`as_vector`: central inertias (``inertia_about="com"``).

        Parameters
        ----------
        v : array_like
            (13,) in ``layout.PLANT``'s order.

        Returns
        -------
        BipedParams
            Checked as any (``ParameterError`` on a bad value).

        Raises
        ------
        ParameterError
            ``v`` of the wrong length, or a value out of range.
        """
        import numpy as np

        from workbench.core.layout import PLANT

        v = np.asarray(v, dtype=float).ravel()
        if v.shape != (PLANT.size,):
            raise ParameterError(f"`v` must have {PLANT.size} entries ({', '.join(PLANT.names)}), got {v.size}")
        return cls(**{n: float(x) for n, x in zip(PLANT.names, v)}, inertia_about="com")

    @property
    def leg_length(self) -> float:
        """L1 + L2 (m): the length of a straight leg, foot to hip."""
        return self.len_femur + self.len_tibia

    @property
    def total_mass(self) -> float:
        """Mass of the whole robot (kg): the torso, two femurs and two tibias."""
        return self.m_torso + 2 * (self.m_femur + self.m_tibia)


@dataclass(frozen=True)
class GaitParams:
    """The reference gait of section 3 (eqs 8-22), with the hip-height parabola pinned in docs/conventions.md.

    Frozen and range-checked at construction (``ParameterError``); whether the biped can follow the gait (reach,
    ground clearance) is checked by ``workbench.model.gait.Gait`` (``GaitError``).

    Parameters
    ----------
    step_length : float
        L (m), the distance between successive footholds, 0.45: the swing foot runs from -L to +L relative to the
        stance foot, the hip from -L/2 to +L/2 (eq 12).
    step_height : float
        H (m), the apex of the swing foot's parabola (eq 11), 0.05.
    step_time : float
        T (s), the duration of one step, 0.45.
    foot_speed : float
        v0 = vf of eq 9 (m/s), the swing foot's horizontal speed at both ends of the step, 2.0; 2L/T keeps x_e
        within [-L, L] (with the defaults the quintic is the straight line x_e = -L + 2t).
    hip_height_mid, hip_height_end : float
        Hip height (m) at mid-stance (x_h = 0), 0.78, and at the step ends (x_h = +-L/2), 0.74: they fix the parabola
        of eq 13 (pinned in docs/conventions.md).
    torso_angle : float
        q0 of eq 14 (rad), constant over the step, within (-pi/2, pi/2): 5 degrees, leaning forward.

    Raises
    ------
    ParameterError
        A value out of range.

    Examples
    --------
    >>> g = GaitParams.paper()
    >>> g.step_length / g.step_time          # mean walking speed (m/s)
    1.0
    >>> round(math.degrees(g.torso_angle), 9)
    5.0
    """

    step_length: float = 0.45
    step_height: float = 0.05
    step_time: float = 0.45
    foot_speed: float = 2.0
    hip_height_mid: float = 0.78
    hip_height_end: float = 0.74
    torso_angle: float = math.radians(5.0)

    @classmethod
    def paper(cls) -> GaitParams:
        """Section 3's gait with the hip heights pinned in docs/conventions.md.

        Returns
        -------
        GaitParams
            ``GaitParams()``: the defaults are the paper's values.
        """
        return cls()

    def __post_init__(self) -> None:
        _positive(self, "step_length", "step_height", "hip_height_mid", "hip_height_end", hi=GAIT_LENGTH_MAX,
                  unit="m", limit="GAIT_LENGTH_MAX")
        _positive(self, "step_time")
        # a step shorter than STEP_TIME_MIN or a foot faster than FOOT_SPEED_MAX is no walk, and makes the quintic's
        # boundary-condition matrix (eqs 8-9) singular or its coefficients overflow
        object.__setattr__(self, "step_time", check_real("step_time", self.step_time, STEP_TIME_MIN, STEP_TIME_MAX,
                                                         unit="s", limit="STEP_TIME_MIN, STEP_TIME_MAX"))
        object.__setattr__(self, "foot_speed", check_real("foot_speed", self.foot_speed, -FOOT_SPEED_MAX,
                                                          FOOT_SPEED_MAX, unit="m/s", limit="FOOT_SPEED_MAX"))
        q0 = check_real("torso_angle", self.torso_angle, unit="rad")
        if not abs(q0) < math.pi / 2:
            raise ParameterError(f"`torso_angle`={self.torso_angle!r} rad must be within (-pi/2, pi/2)")
        object.__setattr__(self, "torso_angle", q0)


def to_dict(params: Any) -> dict[str, Any]:
    """Plain dict of a parameter dataclass (JSON/TOML friendly): the inverse of :func:`from_dict`.

    Parameters
    ----------
    params : dataclass instance
        ``BipedParams``, ``GaitParams``, ``PushParams``, ``SimOptions``, ...

    Returns
    -------
    dict
        Field name to value; tuples become lists.

    Examples
    --------
    >>> to_dict(GaitParams())["step_length"]
    0.45
    """
    out = {}
    for f in fields(params):
        v = getattr(params, f.name)
        out[f.name] = list(v) if isinstance(v, tuple) else v
    return out


def from_dict(cls: type, data: dict[str, Any], where: str = "") -> Any:
    """Build ``cls`` from a dict (a config table, a JSON object); unknown keys are an error, never ignored.

    Each value's TYPE is checked against the field's type hint before construction, so a config's ``"false"`` or
    ``true`` in a number's place is a ``ConfigError`` naming the table and key, not a silent truthy value or a
    TypeError deep inside; ranges are checked by the dataclass (``ParameterError``, prefixed with ``where``).

    Parameters
    ----------
    cls : type
        The dataclass to build (``BipedParams``, ``GaitParams``, ``SurfaceGains``, ``PushParams``, ``SimOptions``).
    data : dict
        Field name to value; missing fields keep their defaults; lists become tuples.
    where : str, optional
        What the messages call the table (``"[gait] of walk.toml"``); default the class name.

    Returns
    -------
    object
        The ``cls`` instance.

    Raises
    ------
    ConfigError
        ``data`` is not a dict, has an unknown key, or a value of the wrong type.
    ParameterError
        A value of the right type out of its range.

    Examples
    --------
    >>> from_dict(GaitParams, {"step_length": 0.5}).step_length
    0.5
    >>> from_dict(GaitParams, {"step_lenght": 0.5})
    Traceback (most recent call last):
    ...
    workbench.core.errors.ConfigError: unknown key(s) ['step_lenght'] in GaitParams; known keys: [...]
    """
    label = where or cls.__name__
    if not isinstance(data, dict):
        raise ConfigError(f"{label} must be a table of key = value (got {type(data).__name__})")
    known = {f.name: f for f in fields(cls)}
    unknown = sorted(set(data) - set(known))
    if unknown:
        raise ConfigError(f"unknown key(s) {unknown} in {label}; known keys: {sorted(known)}")
    hints = typing.get_type_hints(cls)
    values = {}
    for key, value in data.items():
        value = tuple(value) if isinstance(value, list) else value
        try:
            check_type(key, value, hints[key])
        except ParameterError as err:
            raise ConfigError(f"{label}: {err}") from None
        values[key] = value
    try:
        return cls(**values)
    except ParameterError as err:
        raise type(err)(f"{label}: {err}") from None


#: the links whose parameters a model error perturbs
LINKS = ("torso", "femur", "tibia")
#: the nine factors of a perturbed plant, in order: mass, COM distance and central inertia of each link
PERTURBED = tuple(f"{kind}_{link}" for kind in ("m", "com", "inertia") for link in LINKS)


def perturbed_params(base: BipedParams, factors) -> BipedParams:
    """``base`` with its masses, COM distances and central inertias multiplied by ``factors``.

    The result states central inertias (``inertia_about="com"``), so a larger mass or COM distance never makes an
    inertia about the joint too small. Lengths and gravity are kept.

    Parameters
    ----------
    base : BipedParams
        The nominal robot.
    factors : array_like
        (9,) multipliers in the order of ``PERTURBED`` (m, com, inertia for torso, femur, tibia), each > 0.

    Returns
    -------
    BipedParams
        The perturbed robot.

    Examples
    --------
    >>> base = BipedParams.paper()
    >>> p = perturbed_params(base, [1.1] + [1.0] * 8)        # the torso 10 % heavier, its central inertia kept
    >>> round(p.m_torso, 6), abs(p.central_inertia("torso") - base.central_inertia("torso")) < 1e-12
    (55.0, True)
    """
    import numpy as np

    f = np.asarray(factors, dtype=float).ravel()
    if f.size != len(PERTURBED) or not np.all(np.isfinite(f) & (f > 0)):
        raise ParameterError(f"`factors` must be {len(PERTURBED)} positive numbers in the order {list(PERTURBED)}")
    fac = dict(zip(PERTURBED, f))
    fields = {}
    for link in LINKS:
        fields[f"m_{link}"] = getattr(base, f"m_{link}") * fac[f"m_{link}"]
        fields[f"com_{link}"] = getattr(base, f"com_{link}") * fac[f"com_{link}"]
        fields[f"inertia_{link}"] = base.central_inertia(link) * fac[f"inertia_{link}"]
    return dataclasses.replace(base, inertia_about="com", **fields)
