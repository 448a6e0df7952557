"""One status vocabulary: ``workbench.core.verdict`` lists every status and detail once; the compiled driver's codes
(``layout.DRIVER_STATUS``, ``DRIVER_DETAILS``) are that list minus what only CVODES gives, and both engines' sources
give every name they are said to give, and no other."""

from __future__ import annotations

import ast
import re
from importlib import resources

import pytest

from workbench.core import layout as L
from workbench.core.verdict import COMPILED_ONLY, CVODES_ONLY, DETAILS, STATUSES, walk_message


def _c_driver() -> str:
    return resources.files("workbench.walk.compiled").joinpath("csrc/fastwalk_driver.c").read_text()


def _cvodes_strings() -> set[str]:
    """Every string constant of the CVODES engine's source (its statuses and details are literals there)."""
    tree = ast.parse(resources.files("workbench.walk").joinpath("cvodes.py").read_text())
    return {n.value for n in ast.walk(tree) if isinstance(n, ast.Constant) and isinstance(n.value, str)}


def test_the_driver_codes_are_the_verdict_list():
    assert L.DRIVER_STATUS == tuple(STATUSES)
    assert L.DRIVER_DETAILS[0] == ""
    assert set(L.DRIVER_DETAILS[1:]) == set(DETAILS) - CVODES_ONLY
    assert len(set(L.DRIVER_DETAILS)) == len(L.DRIVER_DETAILS)


def test_engine_only_details_are_details_of_one_engine():
    assert COMPILED_ONLY <= set(DETAILS) and CVODES_ONLY <= set(DETAILS)
    assert not COMPILED_ONLY & CVODES_ONLY
    assert not CVODES_ONLY & set(L.DRIVER_DETAILS)


def test_the_c_driver_gives_every_status_and_detail_of_its_list():
    used = set(re.findall(r"\b([SD]_[A-Z_]+)\b", _c_driver()))
    assert {f"S_{s.upper()}" for s in STATUSES} <= used
    assert {f"D_{(d or 'none').upper()}" for d in L.DRIVER_DETAILS} <= used
    assert not {f"D_{d.upper()}" for d in CVODES_ONLY} & used


def test_the_cvodes_engine_gives_every_status_and_detail_of_its_list():
    strings = _cvodes_strings()
    assert set(STATUSES) <= strings
    assert set(DETAILS) - COMPILED_ONLY <= strings
    assert not COMPILED_ONLY & strings


@pytest.mark.parametrize("status", list(STATUSES))
def test_every_status_has_its_own_message(status):
    text = walk_message(status, "", t=1.0, step=2, t_step=0.5, steps_done=1, value=-0.01,
                        options={"min_hip_height": 0.5, "max_torso_angle": 1.0, "min_step_time": 0.1,
                                 "max_step_time": 0.9})
    assert text.startswith("walked" if status == "completed" else f"{status}:"), text
