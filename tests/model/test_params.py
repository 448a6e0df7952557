"""Parameter dataclasses: the paper's defaults and every refused input (error text checked)."""

from __future__ import annotations

import dataclasses
import math

import pytest

from workbench.core.errors import ConfigError, ParameterError
from workbench.model.params import BipedParams, GaitParams, from_dict, to_dict


def test_paper_defaults_and_central_inertias():
    p = BipedParams.paper()
    assert (p.len_tibia, p.len_femur, p.len_torso) == (0.40, 0.41, 0.55)
    # spec: central inertias exactly I - m d^2 (not rounded)
    for link, expected in (("torso", 7.0 - 50 * 0.33**2), ("femur", 0.69 - 8.6 * 0.27**2),
                           ("tibia", 0.44 - 6.4 * 0.24**2)):
        assert p.central_inertia(link) == pytest.approx(expected, abs=1e-15), f"central inertia of the {link}"
    assert p.central_inertia("torso") == pytest.approx(1.555, abs=1e-12)
    assert p.leg_length == pytest.approx(0.81)
    assert p.total_mass == pytest.approx(50 + 2 * (8.6 + 6.4))
    com = dataclasses.replace(p, inertia_about="com")
    assert com.central_inertia("torso") == 7.0, "inertia_about='com' must use the table value as central inertia"
    g = GaitParams.paper()
    assert (g.step_length, g.step_height, g.step_time, g.foot_speed) == (0.45, 0.05, 0.45, 2.0)
    assert (g.hip_height_mid, g.hip_height_end) == (0.78, 0.74)
    assert g.torso_angle == pytest.approx(math.radians(5.0))


def test_params_are_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        BipedParams().m_torso = 1.0  # type: ignore[misc]


@pytest.mark.parametrize("kwargs, match", [
    ({"m_torso": -50.0}, r"`m_torso`=-50.0 must be a finite number > 0"),
    ({"m_femur": 0.0}, r"`m_femur`=0.0 must be a finite number > 0"),
    ({"len_tibia": float("nan")}, r"`len_tibia`=nan must be a finite number > 0"),
    ({"gravity": float("inf")}, r"`gravity`=inf must be a finite number > 0"),
    ({"com_femur": 0.5}, r"`com_femur`=0.5 m lies beyond the link: it must be <= `len_femur`=0.41 m"),
    ({"com_torso": 0.6}, r"`com_torso`=0.6 m lies beyond the link"),
    ({"inertia_torso": 5.0}, r"`inertia_torso`=5.0 kg m\^2 about the proximal joint is below m d\^2 = 5.445"),
    ({"inertia_tibia": 0.3686}, r"`inertia_tibia`=0.3686 .* central inertia would be .* <= 0"),
    ({"inertia_about": "distal"}, r"`inertia_about`='distal' must be one of \['proximal', 'com'\]"),
])
def test_biped_params_refused(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        BipedParams(**kwargs)


def test_central_inertia_about_com_is_accepted():
    # 5.0 about the hip is impossible for the torso, but fine as a central inertia
    assert BipedParams(inertia_torso=5.0, inertia_about="com").central_inertia("torso") == 5.0


@pytest.mark.parametrize("kwargs, match", [
    ({"step_length": -0.45}, r"`step_length`=-0.45 m must be a finite number in \(0, 100\] \(GAIT_LENGTH_MAX\)"),
    ({"step_length": 1e300}, r"`step_length`=1e\+300 m must be a finite number in \(0, 100\]"),
    ({"step_height": 10**400}, r"`step_height`=1000000000000000000\d\.\.\. \(401 characters\) m must be"),
    ({"step_time": 0}, r"`step_time`=0 must be a finite number > 0"),
    ({"hip_height_end": -0.1}, r"`hip_height_end`=-0.1 m must be a finite number in \(0, 100\]"),
    ({"foot_speed": float("nan")}, r"`foot_speed`=nan m/s must be a finite number"),
    ({"torso_angle": 2.0}, r"`torso_angle`=2.0 rad must be within \(-pi/2, pi/2\)"),
])
def test_gait_params_refused(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        GaitParams(**kwargs)


def test_dict_round_trip_and_unknown_keys():
    p = dataclasses.replace(BipedParams(), m_torso=55.0)
    assert from_dict(BipedParams, to_dict(p)) == p
    g = GaitParams(step_height=0.04)
    assert from_dict(GaitParams, to_dict(g)) == g
    with pytest.raises(ConfigError, match=r"unknown key\(s\) \['mass_torso'\] in biped"):
        from_dict(BipedParams, {"mass_torso": 50.0}, where="biped")
    with pytest.raises(ParameterError, match=r"`m_tibia`=-1"):
        from_dict(BipedParams, {"m_tibia": -1})
