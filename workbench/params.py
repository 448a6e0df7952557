"""Parameters: frozen dataclasses of plain numbers, validated at construction.

The paper's values are the named constructors (``BipedParams.paper()``, ``GaitParams.paper()``); change a field with
``dataclasses.replace``. Pinned readings of the paper are in ``shared/spec/conventions.md`` and the README.
"""

from __future__ import annotations

import math
import typing
from dataclasses import dataclass, fields
from typing import Any, Literal

from .errors import ConfigError, ParameterError
from .validate import check_choice, check_real, check_type

__all__ = ["BipedParams", "GaitParams", "from_dict", "to_dict"]


def _positive(obj: Any, *names: str) -> None:
    """Check each field is a finite real > 0 and store it as a float (numpy scalars become plain floats)."""
    for name in names:
        object.__setattr__(obj, name, check_real(name, getattr(obj, name), 0, lo_open=True))


@dataclass(frozen=True)
class BipedParams:
    """Geometry and inertia of the five-link biped (Table I of the paper).

    ``com_*`` are distances from the PROXIMAL joint (hip for torso and femurs, knee for tibias) to the link's centre
    of mass. ``inertia_*`` are the table's moments of inertia, read according to ``inertia_about``:

    - ``"proximal"`` (default, see the spec): about the proximal joint; the central inertia is ``I - m d^2``.
      (7.0 kg m^2 cannot be a central inertia of a 50 kg, 0.55 m torso.)
    - ``"com"``: the table's values are central inertias.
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
        """Table I of the paper, inertias about the proximal joint."""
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
        """Moment of inertia of ``link`` ("torso", "femur", "tibia") about its own centre of mass."""
        m, d, i = (getattr(self, f"{p}_{link}") for p in ("m", "com", "inertia"))
        return i - m * d * d if self.inertia_about == "proximal" else i

    @property
    def leg_length(self) -> float:
        return self.len_femur + self.len_tibia

    @property
    def total_mass(self) -> float:
        return self.m_torso + 2 * (self.m_femur + self.m_tibia)


@dataclass(frozen=True)
class GaitParams:
    """The reference gait of section 3 (eqs 8-22), with the spec's pinned hip-height parabola.

    ``step_length`` L: distance between successive footholds; the swing foot runs from -L to +L relative to the
    stance foot, the hip from -L/2 to +L/2. ``foot_speed``: v0 = vf of eq 9. ``hip_height_mid`` / ``hip_height_end``:
    hip height at mid-stance (x_h = 0) and at the step ends (x_h = +-L/2), which fix eq 13.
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
        return cls()

    def __post_init__(self) -> None:
        _positive(self, "step_length", "step_height", "step_time", "hip_height_mid", "hip_height_end")
        object.__setattr__(self, "foot_speed", check_real("foot_speed", self.foot_speed, unit="m/s"))
        q0 = check_real("torso_angle", self.torso_angle, unit="rad")
        if not abs(q0) < math.pi / 2:
            raise ParameterError(f"`torso_angle`={self.torso_angle!r} rad must be within (-pi/2, pi/2)")
        object.__setattr__(self, "torso_angle", q0)


def to_dict(params: Any) -> dict[str, Any]:
    """Plain dict of a parameter dataclass (JSON/TOML friendly)."""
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
    Lists become tuples.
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
