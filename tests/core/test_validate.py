"""Values are checked by type and range before any work: configs, the parameter dataclasses, the reference gait.

A bool is not a number, a string is not a bool, a float is not an integer; sizes are bounded with a message that
names the limit. Every message is one line naming the parameter and the value.
"""

from __future__ import annotations

import json
import math
import typing
from dataclasses import asdict, fields

import casadi as ca
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import workbench.core.fileio
from workbench.core.errors import ConfigError, ParameterError
from workbench.core.validate import (
    GAIN_MAX,
    MAX_ALLOCATION_BYTES,
    MAX_STEP_TIME_FACTOR,
    MAX_STEPS,
    PHI_MIN,
    TORQUE_MAX,
    check_bool,
    check_int,
    check_real,
    validate_allocation,
    validate_steps,
)
from workbench.model.control import SurfaceGains
from workbench.model.gait import Gait
from workbench.model.params import BipedParams, GaitParams, from_dict
from workbench.walk.config import load_config
from workbench.walk.options import PushParams, SimOptions

SECTIONS = {"plant": BipedParams, "model": BipedParams, "gait": GaitParams, "gains": SurfaceGains,
            "push": PushParams, "options": SimOptions}


def _load(tmp_path, text):
    path = tmp_path / "walk.toml"
    path.write_text(text)
    return load_config(path)


def _one_line(err) -> str:
    msg = str(err.value)
    assert "\n" not in msg, f"message is not one line: {msg!r}"
    return msg


# ------------------------------------------------------------------------------------- the defects of the issue


@pytest.mark.parametrize("text, error, match", [
    ('[options]\npinned = "false"\n', ConfigError,
     r"\[options\] of .*walk\.toml: `pinned`='false' must be true or false \(got str\)"),
    ("steps = true\n", ConfigError, r"walk\.toml: `steps`=True must be an integer \(got bool\)"),
    ("steps = 2.0\n", ConfigError, r"`steps`=2.0 must be an integer \(got float\)"),
    ('steps = "3"\n', ConfigError, r"`steps`='3' must be an integer \(got str\)"),
    ('[options]\nrtol = "x"\n', ConfigError, r"\[options\] of .*: `rtol`='x' must be a real number \(got str\)"),
    ("[options]\nsamples_per_chunk = 2.5\n", ConfigError,
     r"`samples_per_chunk`=2.5 must be an integer \(got float\)"),
    ("steps = 100000000\n", ParameterError, r"`steps`=100000000 must be an integer in \[1, 100000\] \(MAX_STEPS\)"),
    ("steps = 0\n", ParameterError, r"`steps`=0 must be an integer in \[1, 100000\]"),
    ("[options]\nmax_step_time_factor = 1e5\n", ParameterError,
     r"\[options\] of .*: `max_step_time_factor`=100000.0 must be a finite number in \(0, 20\] "
     r"\(MAX_STEP_TIME_FACTOR: every step's sample buffer"),
    ("[options]\nsamples_per_chunk = 100000000\n", ParameterError,
     r"`samples_per_chunk`=100000000 must be an integer in \[2, 1000\] \(SAMPLES_PER_CHUNK_MAX\)"),
    ("[options]\nmin_step_time = nan\n", ParameterError, r"`min_step_time`=nan s must be a finite number >= 0"),
    ('[gains]\nF0 = "1"\n', ConfigError, r"\[gains\] of .*: `F0`='1' must be a real number \(got str\)"),
    ("[gains]\neta = true\n", ConfigError, r"`eta`=True must be a number or a list of numbers \(got bool\)"),
    ("[gains]\nlam_a = [35, true, 7, 7]\n", ConfigError, r"`lam_a\[1\]`=True must be a real number \(got bool\)"),
    ("[gains]\nphi = 1e-310\n", ParameterError, r"\[gains\] of .*: `phi`=1e-310 must be a finite number in \[1e-09"),
    ("[gains]\nF0 = 1.7e308\n", ParameterError, r"`F0`=1.7e\+308 N m must be a finite number in \[0, 1e\+07\] "
                                                r"\(TORQUE_MAX\)"),
    ("[plant]\nm_torso = true\n", ConfigError, r"\[plant\] of .*: `m_torso`=True must be a real number \(got bool\)"),
    ("[push]\nstep = 4.0\n", ConfigError, r"\[push\] of .*: `step`=4.0 must be an integer \(got float\)"),
    ("[options]\nmethod = 3\n", ConfigError, r"`method`=3 must be a string \(got int\)"),
    ('[options]\nmethod = "rk4"\n', ParameterError, r"`method`='rk4' must be one of \['compiled', 'cvodes'\]"),
    ("options = 3\n", ConfigError, r"`options` in .* must be a table"),
])
def test_config_values_are_checked(tmp_path, text, error, match):
    with pytest.raises(error, match=match) as err:
        _load(tmp_path, text)
    _one_line(err)


def test_valid_config_values_are_kept(tmp_path):
    cfg = _load(tmp_path, "steps = 3\n[options]\npinned = true\nsamples_per_chunk = 20\nrtol = 1e-8\n"
                          "[gains]\nF0 = 3\nlam_a = [35, 7, 7, 7]\n[push]\nstep = 2\n")
    assert cfg["steps"] == 3 and type(cfg["steps"]) is int
    assert cfg["options"].pinned is True and cfg["options"].samples_per_chunk == 20 and cfg["options"].rtol == 1e-8
    assert cfg["gains"].F0 == 3.0 and type(cfg["gains"].F0) is float and cfg["gains"].lam_a == (35.0, 7.0, 7.0, 7.0)
    assert cfg["push"].step == 2
    assert _load(tmp_path, "")["steps"] == 120


@pytest.mark.parametrize("kwargs, match", [
    ({"F0": "1"}, r"`F0`='1' N m must be a real number \(got str\)"),
    ({"F0": True}, r"`F0`=True N m must be a real number \(got bool\)"),
    ({"F0": np.bool_(True)}, r"must be a real number \(got bool"),
    ({"F0": None}, r"`F0`=None N m must be a real number \(got NoneType\)"),
    ({"F0": 1.7e308}, r"`F0`=1.7e\+308 N m must be a finite number in \[0, 1e\+07\] \(TORQUE_MAX\)"),
    ({"F0": float("inf")}, r"`F0`=inf N m must be a finite number"),
    ({"lam_a": "1"}, r"`lam_a`='1' must be a number or 4 numbers \(got str\)"),
    ({"eta": True}, r"`eta`=True must be a number or 4 numbers \(got bool\)"),
    ({"lam0": (1.0, 2.0, True, 4.0)}, r"`lam0\[2\]`=True must be a real number \(got bool\); lam0=\(1.0, 2.0, True"),
    ({"alpha0": 1 + 2j}, r"`alpha0`=\(1\+2j\) must be a number or 4 numbers \(got complex\)"),
    ({"phi": 1e-310}, r"`phi`=1e-310 must be a finite number in \[1e-09, 1e\+06\] \(PHI_MIN, GAIN_MAX\)"),
    ({"phi": 5e-324}, r"`phi`=5e-324 must be"),
    ({"phi": (0.01, 0.01, 1e-12, 0.01)}, r"`phi\[2\]`=1e-12 must be a finite number in \[1e-09"),
    ({"eta": 1e300}, r"`eta`=1e\+300 must be a finite number in \(0, 1e\+06\] \(GAIN_MAX\)"),
    ({"check_sign": "no"}, r"`check_sign`='no' must be true or false \(got str\)"),
    ({"check_sign": 0}, r"`check_sign`=0 must be true or false \(got int\)"),
])
def test_surface_gains_types_and_bounds(kwargs, match):
    with pytest.raises(ParameterError, match=match) as err:
        SurfaceGains(**kwargs)
    _one_line(err)


def test_surface_gains_accept_numpy_scalars():
    g = SurfaceGains(F0=np.float32(3), lam_a=(np.float32(35), np.int64(7), 7, 7.0), eta=np.float64(40),
                     phi=np.array([0.01] * 4, dtype=np.float32), check_sign=np.bool_(True))
    assert g.F0 == 3.0 and type(g.F0) is float
    assert g.lam_a == (35.0, 7.0, 7.0, 7.0) and all(type(x) is float for x in g.lam_a + g.eta + g.phi)
    assert g.check_sign is True
    assert SurfaceGains(phi=PHI_MIN, F0=TORQUE_MAX, eta=GAIN_MAX).F0 == TORQUE_MAX  # the limits themselves
    json.dumps(g.to_dict())  # plain floats: JSON-serialisable


def test_gains_file_values_are_checked(tmp_path):
    path = tmp_path / "gains.json"
    path.write_text(json.dumps({**SurfaceGains.paper().to_dict(), "F0": "1500"}))
    with pytest.raises(ConfigError, match=r"gains file '.*gains\.json': `F0`='1500' must be a real number"):
        SurfaceGains.load(path)
    path.write_text(json.dumps({"phi": 0.0}))
    with pytest.raises(ParameterError, match=r"gains file .*: `phi`=0.0 must be a finite number in \[1e-09"):
        SurfaceGains.load(path)


def test_gains_save_is_atomic(tmp_path, monkeypatch):
    """A failure while writing leaves the previous file whole and no stray temporary file."""
    path = tmp_path / "gains.json"
    SurfaceGains.paper().save(path)
    before = path.read_text()

    def fail(fd):
        raise OSError("disk full")

    monkeypatch.setattr(workbench.core.fileio.os, "fsync", fail)
    with pytest.raises(OSError, match="disk full"):
        SurfaceGains.paper(F0=1500.0).save(path)
    monkeypatch.undo()
    assert path.read_text() == before
    assert [p.name for p in tmp_path.iterdir()] == ["gains.json"]
    SurfaceGains.paper(F0=1500.0).save(tmp_path / "sub" / "g.json")
    assert SurfaceGains.load(tmp_path / "sub" / "g.json").F0 == 1500.0


# ------------------------------------------------------------------------------- the same errors from the Python API


@pytest.mark.parametrize("cls, kwargs, match", [
    (BipedParams, {"m_torso": True}, r"`m_torso`=True must be a real number \(got bool\)"),
    (BipedParams, {"len_femur": "0.41"}, r"`len_femur`='0.41' must be a real number \(got str\)"),
    (BipedParams, {"inertia_about": ["com"]}, r"`inertia_about`=\['com'\] must be one of .* \(got list\)"),
    (GaitParams, {"step_time": None}, r"`step_time`=None must be a real number \(got NoneType\)"),
    (GaitParams, {"torso_angle": True}, r"`torso_angle`=True rad must be a real number \(got bool\)"),
    (PushParams, {"step": True}, r"`push.step`=True must be an integer \(got bool\)"),
    (PushParams, {"step": 2.0}, r"`push.step`=2.0 must be an integer \(got float\)"),
    (PushParams, {"step": MAX_STEPS + 1}, r"`push.step`=100001 must be an integer in \[1, 100000\]"),
    (PushParams, {"torque": 1e9}, r"`push.torque`=1000000000.0 N m must be a finite number in \[-1e\+07, 1e\+07\]"),
    (PushParams, {"start": "0"}, r"`push.start`='0' s must be a real number \(got str\)"),
    (SimOptions, {"pinned": "false"}, r"`pinned`='false' must be true or false \(got str\)"),
    (SimOptions, {"pinned": 1}, r"`pinned`=1 must be true or false \(got int\)"),
    (SimOptions, {"rtol": "x"}, r"`rtol`='x' must be a real number \(or None\) \(got str\)"),
    (SimOptions, {"rtol": 1e-20}, r"`rtol`=1e-20 must be a finite number in \[1e-14, 0.1\] \(TOL_MIN"),
    (SimOptions, {"atol": 2.0}, r"`atol`=2.0 must be a finite number in \[1e-14, 0.1\]"),
    (SimOptions, {"method": ["compiled"]}, r"`method`=\['compiled'\] must be one of .* \(got list\)"),
    (SimOptions, {"samples_per_chunk": 2.5}, r"`samples_per_chunk`=2.5 must be an integer \(got float\)"),
    (SimOptions, {"samples_per_chunk": True}, r"`samples_per_chunk`=True must be an integer \(got bool\)"),
    (SimOptions, {"samples_per_chunk": 1}, r"`samples_per_chunk`=1 must be an integer in \[2, 1000\]"),
    (SimOptions, {"max_step_time_factor": 1e5}, r"`max_step_time_factor`=100000.0 must be a finite number in "
                                                r"\(0, 20\] \(MAX_STEP_TIME_FACTOR"),
    (SimOptions, {"chunk": 1e-9}, r"`chunk`=1e-09 s must be a finite number in \[0.0001, 1\] \(CHUNK_MIN"),
    (SimOptions, {"impact_window": 0.1}, r"`impact_window`=0.1 s must be a finite number in \[1e-06, 0.05\] "
                                         r"\(IMPACT_WINDOW_MIN, `chunk`\)"),
    (SimOptions, {"min_hip_height": 0.0}, r"`min_hip_height`=0.0 m must be a finite number > 0"),
    (SimOptions, {"min_hip_height": "0.5"}, r"`min_hip_height`='0.5' m must be a real number \(got str\)"),
    (SimOptions, {"max_torso_angle": 4.0}, r"`max_torso_angle`=4.0 rad must be a finite number in \(0, pi\]"),
    (SimOptions, {"max_torso_angle": float("nan")}, r"`max_torso_angle`=nan rad must be a finite number"),
    (SimOptions, {"min_step_time": -0.1}, r"`min_step_time`=-0.1 s must be a finite number >= 0"),
    (SimOptions, {"min_step_time": float("inf")}, r"`min_step_time`=inf s must be a finite number >= 0"),
    (SimOptions, {"min_step_time": None}, r"`min_step_time`=None s must be a real number \(got NoneType\)"),
])
def test_python_api_checks_types_and_ranges(cls, kwargs, match):
    with pytest.raises(ParameterError, match=match) as err:
        cls(**kwargs)
    _one_line(err)


def test_python_api_accepts_numpy_scalars_and_stores_plain_values():
    o = SimOptions(rtol=np.float32(1e-6), samples_per_chunk=np.int64(10), pinned=np.bool_(True),
                   min_step_time=np.float64(0.0), max_torso_angle=math.pi)
    assert type(o.rtol) is float and type(o.samples_per_chunk) is int and o.pinned is True
    json.dumps(asdict(o))  # the walk's meta is JSON
    p = PushParams(torque=np.float32(-5), step=np.int32(3))
    assert (p.torque, p.step) == (-5.0, 3) and type(p.step) is int
    b = BipedParams(m_torso=np.float32(50))
    assert type(b.m_torso) is float and b == BipedParams()


# ----------------------------------------------------------------------------------------------- steps, allocation


@pytest.mark.parametrize("steps, match", [
    (True, r"`steps`=True must be an integer \(got bool\)"),
    (np.bool_(False), r"must be an integer \(got bool"),
    (2.5, r"`steps`=2.5 must be an integer \(got float\)"),
    (2.0, r"`steps`=2.0 must be an integer \(got float\)"),
    ("3", r"`steps`='3' must be an integer \(got str\)"),
    (None, r"`steps`=None must be an integer \(got NoneType\)"),
    (0, r"`steps`=0 must be an integer in \[1, 100000\] \(MAX_STEPS\)"),
    (100_000_000, r"`steps`=100000000 must be an integer in \[1, 100000\] \(MAX_STEPS\)"),
])
def test_validate_steps_refuses(steps, match):
    with pytest.raises(ParameterError, match=match):
        validate_steps(steps)


def test_validate_steps_accepts():
    assert validate_steps(1) == 1 and validate_steps(MAX_STEPS) == MAX_STEPS
    n = validate_steps(np.int64(7))
    assert n == 7 and type(n) is int


def test_validate_allocation():
    validate_allocation("the sample buffer", 1000, 192)
    with pytest.raises(ParameterError, match=r"the sample buffer of 100000000 x 192 bytes \(17.9 GiB\) exceeds "
                                             r"MAX_ALLOCATION_BYTES = 4 GiB; walk fewer steps"):
        validate_allocation("the sample buffer", 100_000_000, 192, "walk fewer steps")
    validate_allocation("x", MAX_ALLOCATION_BYTES, 1)


def test_max_step_time_factor_limit_is_accepted():
    assert SimOptions(max_step_time_factor=MAX_STEP_TIME_FACTOR).max_step_time_factor == MAX_STEP_TIME_FACTOR


# ----------------------------------------------------------------------------------------------- the reference gait


@pytest.fixture(scope="module")
def gait():
    return Gait()


@pytest.mark.parametrize("t", [float("inf"), -float("inf"), float("nan"), np.float32("inf"), ca.DM(float("inf"))])
def test_reference_refuses_non_finite_time(gait, t):
    with pytest.raises(ParameterError, match=r"`t`=(inf|-inf|nan) s must be a finite time") as err:
        gait.reference(t)
    _one_line(err)
    with pytest.raises(ParameterError, match=r"`t`=.* must be a finite time"):
        gait.reference(t=t)


def test_reference_map_refuses_non_finite_times(gait):
    with pytest.raises(ParameterError, match=r"`t` must be finite times \(s\): entry 1 of 3 is nan"):
        gait.reference.map(3)(np.array([0.1, np.nan, 0.2]))


def test_reference_keeps_numeric_and_symbolic_paths(gait):
    T = gait.step_time
    for t in (0.0, 0.3 * T, T, 10 * T, np.float32(0.1), ca.DM(0.2)):
        out = [np.array(v, dtype=float).ravel() for v in gait.reference(t)]
        assert all(np.all(np.isfinite(v)) for v in out), f"t={t}: reference not finite"
    ts = np.linspace(0, 2 * T, 5)
    mapped = np.array(gait.reference.map(5)(t=ts)["q_d"])
    assert np.allclose(mapped[:, 2], np.array(gait.reference(t=ts[2])["q_d"]).ravel())
    for sym in (ca.SX.sym("t"), ca.MX.sym("t")):
        q_d, dq_d, ddq_d = gait.reference(sym)
        assert isinstance(q_d, type(sym)), f"symbolic {type(sym).__name__} input gave {type(q_d).__name__}"
        f = ca.Function("f", [sym], [q_d])
        assert np.allclose(np.array(f(0.1)), np.array(gait.reference(t=0.1)["q_d"]))
    assert gait.reference.is_a("SXFunction") and gait.reference.name() == "reference"


# ------------------------------------------------------------------------------------------------ property checks


_NON_REALS = st.one_of(st.booleans(), st.text(max_size=5), st.none(), st.complex_numbers(allow_nan=False),
                       st.lists(st.floats(), max_size=3), st.just(np.bool_(True)),
                       st.dictionaries(st.text(), st.none()))


@given(_NON_REALS)
def test_non_reals_are_refused_with_the_name(value):
    with pytest.raises(ParameterError, match=r"^`x`=.* must be a real number") as err:
        check_real("x", value)
    _one_line(err)


@given(st.one_of(st.integers(-10**6, 10**6), st.floats(-1e6, 1e6), st.floats(-1e6, 1e6).map(np.float32)))
def test_reals_in_range_are_kept(value):
    assert check_real("x", value, -1e6, 1e6) == float(value)


@given(st.one_of(st.booleans(), st.floats(), st.text(max_size=3), st.none(), st.just(np.bool_(False))))
def test_non_integers_are_refused(value):
    with pytest.raises(ParameterError, match=r"^`n`=.* must be an integer \(got "):
        check_int("n", value)


@given(st.one_of(st.integers(), st.floats(), st.text(max_size=5), st.none()))
def test_only_bools_are_bools(value):
    with pytest.raises(ParameterError, match=r"^`b`=.* must be true or false \(got "):
        check_bool("b", value)


def _fields_by_kind():
    out = []
    for section, cls in SECTIONS.items():
        for name, hint in typing.get_type_hints(cls).items():
            origin = typing.get_origin(hint)
            kind = ("choice" if origin is typing.Literal or hint is str else
                    "bool" if hint is bool else "int" if hint is int else "vector" if hint is tuple else "real")
            out.append((section, name, kind))
    return out


_WRONG = {  # TOML literals of a wrong type for each kind of field
    "real": ["true", '"1.0"', "[1.0, 2.0]", "{ a = 1 }", "1979-05-27"],
    "int": ["true", "2.5", "2.0", '"3"', "[3]"],
    "bool": ['"false"', '"true"', "0", "1", "1.0"],
    "choice": ["true", "3", "[\"com\"]"],
    "vector": ["true", '"1"', "[1.0, true, 3.0, 4.0]", '[1.0, "2", 3.0, 4.0]', "{ a = 1 }"],
}


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.sampled_from(_fields_by_kind()), st.data())
def test_every_config_field_refuses_a_wrong_type(tmp_path, field, data):
    section, name, kind = field
    literal = data.draw(st.sampled_from(_WRONG[kind]))
    with pytest.raises(ConfigError, match=rf"\[{section}\] of .*walk\.toml: `{name}(\[\d\])?`=") as err:
        _load(tmp_path, f"[{section}]\n{name} = {literal}\n")
    _one_line(err)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(rtol=st.floats(1e-14, 0.1), chunk=st.floats(0.001, 1.0), spc=st.integers(2, 1000),
       factor=st.floats(0.01, 20.0), pinned=st.booleans(), min_step=st.floats(0, 1.0),
       q0_max=st.floats(0.01, math.pi), steps=st.integers(1, MAX_STEPS))
def test_valid_configs_round_trip(tmp_path, rtol, chunk, spc, factor, pinned, min_step, q0_max, steps):
    o = SimOptions(rtol=rtol, chunk=chunk, samples_per_chunk=spc, impact_window=chunk / 10,
                   max_step_time_factor=factor, pinned=pinned, min_step_time=min_step, max_torso_angle=q0_max)
    lines = [f"{f.name} = {json.dumps(getattr(o, f.name))}" for f in fields(o) if getattr(o, f.name) is not None]
    cfg = _load(tmp_path, f"steps = {steps}\n[options]\n" + "\n".join(lines) + "\n")
    assert cfg["options"] == o and cfg["steps"] == steps


def test_from_dict_names_the_table_and_key():
    with pytest.raises(ConfigError, match=r"^\[options\] of walk\.toml: `pinned`='false' must be true or false"):
        from_dict(SimOptions, {"pinned": "false"}, where="[options] of walk.toml")
    with pytest.raises(ConfigError, match=r"^SimOptions: `rtol`='x' must be a real number"):
        from_dict(SimOptions, {"rtol": "x"})
    with pytest.raises(ConfigError, match=r"must be a table of key = value \(got list\)"):
        from_dict(SimOptions, [1, 2])
    assert from_dict(SimOptions, {"rtol": None}).rtol is None  # to_dict's None (the method's default) reads back


def test_an_integer_beyond_float_is_refused_not_an_overflow():
    """The issue "Reliability": a 400-digit integer from a JSON file raised OverflowError out of float()."""
    from workbench.core.errors import ParameterError
    from workbench.core.validate import check_real

    with pytest.raises(ParameterError, match=r"`F0`=10000000000000000000\.\.\. \(401 characters\) must be a finite"):
        check_real("F0", 10**400, 0, 1e7)
    with pytest.raises(ParameterError, match=r"`F0`=-1000000000000000000\.\.\. \(402 characters\)"):
        check_real("F0", -(10**400))
    assert check_real("F0", 10**400, finite=False) == float("inf")
