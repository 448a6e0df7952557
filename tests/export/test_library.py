"""`workbench export`: the C library builds with -std=c99 -Wall -Wextra -Werror, passes its golden test, and agrees
with the Python Functions."""

from __future__ import annotations

import ctypes
import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from workbench import cli
from workbench.codegen import cache as codegen
from workbench.core.errors import ConfigError, ParameterError
from workbench.core.layout import PLANT
from workbench.export.golden import PLANT_SPREAD, perturbed_plant
from workbench.export.library import GOLDEN_RTOL, ExportResult, build_export, export_c, export_functions
from workbench.model.biped import Biped
from workbench.model.closed_loop import closed_loop_function
from workbench.model.control import Controller, SurfaceGains
from workbench.model.gait import Gait
from workbench.model.params import BipedParams, GaitParams

pytestmark = pytest.mark.codegen

needs_make = pytest.mark.skipif(codegen.find_compiler() is None or shutil.which("make") is None,
                                reason="needs a C compiler and make")
#: The test builds at -O1 (optimisation enables gcc's flow warnings; -O3 takes ~12 s on this file).
TEST_CFLAGS = "CFLAGS=-std=c99 -O1"


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    out = tmp_path_factory.mktemp("export")
    gains_file = out.parent / "gains.json"
    gains = SurfaceGains.paper(F0=1500.0)
    gains_file.write_text(json.dumps(gains.to_dict()))
    assert cli.main(["export", "--out", str(out), "--gains", str(gains_file), "--golden-cases", "2"]) == 0
    return out, gains


def test_export_writes_the_files_and_header(exported):
    out, gains = exported
    for name in ("biped.c", "biped.h", "example.c", "test_golden.c", "golden_data.h", "Makefile", "CMakeLists.txt",
                 "export.json"):
        assert (out / name).is_file(), f"{name} missing from the export"
    header = (out / "biped.h").read_text()
    manifest = json.loads((out / "export.json").read_text())
    for fname, info in manifest["functions"].items():
        sym = info["symbol"]
        assert sym == f"biped_{fname}"
        assert f"int {sym}(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem);" \
            in header, f"{sym} not declared in biped.h"
        assert f"int {sym}_work(" in header and f"#define {sym.upper()}_SZ_W " in header
    assert manifest["gains"] == gains.to_dict()
    assert "1500.0" in header.split("#define BIPED_GAINS_DEFAULT", 1)[1].split("\n", 1)[0]
    assert "malloc" not in (out / "biped.c").read_text()
    for needed in ("forward_dynamics", "mass_matrix", "coriolis", "gravity", "kinematics", "impact",
                   "sliding_mode_law", "reference"):
        assert needed in manifest["functions"], f"{needed} not exported"


#: the exported signatures: the robot's parameters are run-time inputs, the gait is not
SIGNATURES = {
    "mass_matrix": ["q", "plant"], "coriolis": ["q", "dq", "plant"], "gravity": ["q", "plant"],
    "forward_dynamics": ["q", "dq", "tau", "torso_couple", "plant"], "ground_reaction": ["q", "dq", "ddq", "plant"],
    "kinematics": ["q", "plant"], "hip": ["q", "dq", "plant"], "swing_foot": ["q", "dq", "plant"],
    "impact": ["q", "dq", "plant"], "relabel": ["q", "dq", "plant"], "reference": ["t"],
    "sliding_mode_law": ["t", "q", "dq", "gains", "model"],
    "closed_loop": ["t", "x", "gains", "torso_couple", "plant", "model"], "guard": ["x", "plant"],
    "A_reference": ["t", "gains", "model"], "A_state": ["t", "q", "dq", "gains", "model"],
    "hurwitz_reference": ["t", "gains", "model"],
}


def test_export_takes_the_plant_and_the_model_at_run_time(exported):
    out, _ = exported
    manifest = json.loads((out / "export.json").read_text())
    header = (out / "biped.h").read_text()
    for name, inputs in SIGNATURES.items():
        if name in manifest["functions"]:
            assert list(manifest["functions"][name]["inputs"]) == inputs, name
            for n in ("plant", "model"):
                if n in inputs:
                    assert manifest["functions"][name]["inputs"][n] == [PLANT.size, 1]
    layout = manifest["plant"]["layout"]
    assert [e["name"] for e in layout] == list(PLANT.names) and [e["offset"] for e in layout] == list(range(13))
    np.testing.assert_array_equal(manifest["plant"]["default"], BipedParams.paper().as_vector())
    assert "#define BIPED_N_PLANT 13" in header and "#define BIPED_PLANT_INERTIA_TORSO 6" in header
    default = header.split("#define BIPED_PLANT_DEFAULT", 1)[1].split("\n", 1)[0]
    values = [float(v) for v in default.strip(" {}").split(",")]
    np.testing.assert_array_equal(values, BipedParams.paper().as_vector())  # repr: exact
    assert header.index("#define BIPED_GAINS_DEFAULT") < header.index("#define BIPED_PLANT_DEFAULT")
    assert "leg lengths" in header and "reference gait" in header
    example = (out / "example.c").read_text()
    assert "plant[BIPED_N_PLANT] = BIPED_PLANT_DEFAULT" in example
    assert "model[BIPED_N_PLANT] = BIPED_PLANT_DEFAULT" in example


def _golden_inputs(out, fn, case):
    """The golden inputs of ``biped_<fn>`` case ``case``, split by input (read back from golden_data.h)."""
    text = (out / "golden_data.h").read_text()
    body = text.split(f"static const casadi_real biped_{fn}_in_{case}[] = {{", 1)[1].split("}", 1)[0]
    flat = np.array([float(v) for v in body.replace("\n", " ").split(",")])
    manifest = json.loads((out / "export.json").read_text())
    sizes = [r * c for r, c in manifest["functions"][fn]["inputs"].values()]
    return dict(zip(manifest["functions"][fn]["inputs"], np.split(flat, np.cumsum(sizes)[:-1])))


def test_golden_cases_cover_other_robots_and_a_plant_other_than_the_model(exported):
    out, _ = exported
    nominal = BipedParams.paper().as_vector()
    case0, case1 = (_golden_inputs(out, "closed_loop", c) for c in (0, 1))
    np.testing.assert_array_equal(case0["plant"], nominal)
    np.testing.assert_array_equal(case0["model"], nominal)
    for v in (case1["plant"], case1["model"]):
        factors = v / nominal
        assert np.all(np.abs(factors - 1.0) <= PLANT_SPREAD) and np.any(np.abs(factors - 1.0) > 0.01)
        BipedParams.from_vector(v)  # a valid robot
    assert not np.allclose(case1["plant"], case1["model"])
    np.testing.assert_array_equal(_golden_inputs(out, "forward_dynamics", 0)["plant"], nominal)


def test_perturbed_plants_are_valid_robots_within_the_spread():
    rng = np.random.default_rng(3)
    nominal = BipedParams.paper().as_vector()
    draws = np.array([perturbed_plant(nominal, rng) for _ in range(200)])
    factors = draws / nominal
    assert factors.min() >= 1.0 - PLANT_SPREAD and factors.max() <= 1.0 + PLANT_SPREAD
    assert factors.min() < 0.81 and factors.max() > 1.19  # the whole interval is used
    for v in draws:
        BipedParams.from_vector(v)
    # a robot whose femur's centre of mass sits at its end: the draws that put it beyond are drawn again
    edge = BipedParams.from_vector(np.r_[nominal[:4], nominal[10], nominal[5:]])
    for _ in range(50):
        v = perturbed_plant(edge.as_vector(), rng)
        assert v[4] <= v[10]
    with pytest.raises(ParameterError, match="`spread`=1.5"):
        perturbed_plant(nominal, rng, spread=1.5)


def test_stability_functions_are_exported_when_available(exported):
    out, _ = exported
    manifest = json.loads((out / "export.json").read_text())
    try:
        from workbench.stability import frozen as stability  # noqa: F401
    except ImportError:
        pytest.skip("workbench.stability.frozen not available")
    for name in ("A_reference", "A_state", "hurwitz_reference"):
        assert name in manifest["functions"], f"{name} missing: notes {manifest['notes']}"


def test_exported_stability_functions_take_the_model_at_run_time(rng):
    """A(t) and the Hurwitz quantities given a model's numbers are ``Stability``'s built on that model."""
    try:
        from workbench.stability.frozen import Stability
    except ImportError:
        pytest.skip("workbench.stability.frozen not available")
    fns = {f.name(): f for f in export_functions()[0]}
    gait = Gait()
    stab = Stability(gait, Biped(OTHER_MODEL))
    m, g = OTHER_MODEL.as_vector(), SurfaceGains.paper().as_vector()
    for t, q, dq in _states(gait, rng, 3):
        A = stab.A_reference(t, g)
        assert _rel(fns["A_reference"](t, g, m), A) <= GOLDEN_RTOL
        assert _rel(fns["A_state"](t, q, dq, g, m), stab.A_state(t, q, dq, g)) <= GOLDEN_RTOL
        b, h = fns["hurwitz_reference"](t, g, m)
        assert _rel(b, stab.charpoly(A)) <= GOLDEN_RTOL and _rel(h, stab.routh(stab.charpoly(A))) <= GOLDEN_RTOL
    # the model enters (the torso row: far above rounding, though small next to the gains' entries)
    assert _rel(fns["A_reference"](0.2, g, m), fns["A_reference"](0.2, g, BipedParams.paper().as_vector())) > 1e-5


@needs_make
def test_export_builds_strict_and_golden_test_passes(exported):
    out, _ = exported
    proc = build_export(out, targets=(TEST_CFLAGS, "all", "test", "run-example"))
    assert "-std=c99" in proc.stdout and "-Wall -Wextra -Werror" in proc.stdout, proc.stdout[:2000]
    assert " 0 failures" in proc.stdout, proc.stdout[-2000:]
    assert "tau1 =" in proc.stdout
    run = subprocess.run([str(out / "test_golden")], capture_output=True, text=True)
    assert run.returncode == 0, run.stdout[-2000:]


def _assert_c_matches_python(lib, f, ins):
    """Call ``biped_<name>`` of the built library through ctypes with ``ins`` and compare with ``f.call(ins)``."""
    dbl_p = ctypes.POINTER(ctypes.c_double)
    outs = [np.zeros(f.nnz_out(i)) for i in range(f.n_out())]
    arg = (dbl_p * f.sz_arg())(*[a.ctypes.data_as(dbl_p) for a in ins])
    res = (dbl_p * f.sz_res())(*[o.ctypes.data_as(dbl_p) for o in outs])
    iw = (ctypes.c_longlong * max(f.sz_iw(), 1))()
    w = (ctypes.c_double * max(f.sz_w(), 1))()
    name = f.name()
    assert getattr(lib, f"biped_{name}")(arg, res, iw, w, 0) == 0
    for k, expected in enumerate(f.call(ins)):
        e = np.array(expected, dtype=float).ravel(order="F")
        err = np.max(np.abs(outs[k] - e)) / max(np.max(np.abs(e)), 1e-300)
        assert err <= GOLDEN_RTOL, f"biped_{name} output {f.name_out(k)}: C differs by {err:.3g} (relative)"


def _random_inputs(f, gains, rng):
    ins = [rng.uniform(-0.4, 0.4, f.nnz_in(i)) for i in range(f.n_in())]
    if "gains" in f.name_in():
        ins[f.name_in().index("gains")] = gains.as_vector()
    for name in ("plant", "model"):  # robots around Table I
        if name in f.name_in():
            ins[f.name_in().index(name)] = perturbed_plant(BipedParams.paper().as_vector(), rng)
    return ins


@needs_make
def test_exported_library_matches_python_at_new_states(exported, rng):
    out, gains = exported
    build_export(out, targets=(TEST_CFLAGS, "libbiped.so"))
    lib = ctypes.CDLL(str(out / "libbiped.so"))
    fns, _ = export_functions()
    by_name = {f.name(): f for f in fns}
    for name in ("forward_dynamics", "sliding_mode_law", "impact", "A_reference"):
        if name in by_name:
            _assert_c_matches_python(lib, by_name[name], _random_inputs(by_name[name], gains, rng))


class _CLibrary:
    """The built ``libbiped.so`` called through ctypes like the exported Functions (work sizes from the C side)."""

    def __init__(self, path):
        self.lib = ctypes.CDLL(str(path))

    def __call__(self, name, *inputs):
        dbl_p, c_int = ctypes.POINTER(ctypes.c_double), ctypes.c_longlong
        sizes = [c_int() for _ in range(4)]
        assert getattr(self.lib, f"biped_{name}_work")(*[ctypes.byref(v) for v in sizes]) == 0
        sz_arg, sz_res, sz_iw, sz_w = (int(v.value) for v in sizes)
        n_out = getattr(self.lib, f"biped_{name}_n_out")
        n_out.restype = c_int
        sparsity = getattr(self.lib, f"biped_{name}_sparsity_out")
        sparsity.argtypes, sparsity.restype = [c_int], ctypes.POINTER(c_int)
        outs = [np.zeros(sparsity(j)[0] * sparsity(j)[1]) for j in range(n_out())]  # dense: rows x cols
        ins = [np.ascontiguousarray(np.atleast_1d(np.asarray(v, dtype=float)).ravel(order="F")) for v in inputs]
        arg = (dbl_p * sz_arg)(*[a.ctypes.data_as(dbl_p) for a in ins])
        res = (dbl_p * sz_res)(*[o.ctypes.data_as(dbl_p) for o in outs])
        iw, w = (c_int * max(sz_iw, 1))(), (ctypes.c_double * max(sz_w, 1))()
        assert getattr(self.lib, f"biped_{name}")(arg, res, iw, w, 0) == 0, f"biped_{name} failed"
        return outs


def _rel(got, expected):
    """Largest |got - expected| relative to expected's largest entry (matrices flattened column-major, as in C)."""
    g, e = (np.array(v, dtype=float).ravel(order="F") for v in (got, expected))
    return np.max(np.abs(g - e)) / max(np.max(np.abs(e)), 1e-300)


def _states(gait, rng, n):
    for _ in range(n):
        t = rng.uniform(0.0, gait.step_time)
        q_d, dq_d, _ = (np.array(v, dtype=float).ravel() for v in gait.reference(t))
        yield t, q_d + rng.uniform(-0.05, 0.05, 5), dq_d + rng.normal(0.0, 0.3, 5)


#: a robot far from Table I in every kind of parameter (the leg lengths too), and a controller model of its own
OTHER_PLANT = BipedParams(m_torso=58.0, m_femur=7.9, m_tibia=7.1, com_torso=0.36, com_femur=0.25, com_tibia=0.21,
                          inertia_torso=8.1, inertia_femur=0.62, inertia_tibia=0.47, len_torso=0.6, len_femur=0.44,
                          len_tibia=0.38, gravity=9.78)
OTHER_MODEL = BipedParams(m_torso=46.0, com_torso=0.31, inertia_torso=6.5, gravity=9.81)


@needs_make
def test_exported_c_at_a_non_nominal_plant_equals_the_python_biped_of_those_numbers(exported, rng):
    """The C export (made for Table I) given another robot at run time is the Python Biped built with that robot's
    numbers as constants: to 1e-12 relative where no linear solve is involved (D, C, G, the kinematics, the law's
    torques and surfaces); the accelerations solve that Biped's equations of motion to a backward error of 1e-12,
    and equal its ``forward_dynamics`` to the forward error a solve with D's condition number (~900) allows: the two
    are different expression graphs (constants folded or not), so they round differently."""
    out, gains = exported
    build_export(out, targets=(TEST_CFLAGS, "libbiped.so"))
    c = _CLibrary(out / "libbiped.so")
    plant, model = Biped(OTHER_PLANT), Biped(OTHER_MODEL)
    pv, mv = OTHER_PLANT.as_vector(), OTHER_MODEL.as_vector()
    gait = Gait(GaitParams.paper(), BipedParams.paper())  # the export's: built for Table I's leg lengths
    loop = closed_loop_function(plant, Controller(gait, model))
    g, eps = gains.as_vector(), np.finfo(float).eps
    for t, q, dq in _states(gait, rng, 4):
        x, tau, couple = np.r_[q, dq], rng.normal(0.0, 50.0, 4), rng.normal(0.0, 30.0)
        D, f = np.array(plant.mass_matrix(q)), np.array(plant.coriolis(q, dq) + plant.gravity(q)).ravel()
        for name, args, expected in (("mass_matrix", (q,), plant.mass_matrix(q)),
                                     ("coriolis", (q, dq), plant.coriolis(q, dq)),
                                     ("gravity", (q,), plant.gravity(q))):
            assert _rel(c(name, *args, pv)[0], expected) <= GOLDEN_RTOL, name
        for got, expected in zip(c("kinematics", q, pv), plant.kinematics(q)):
            assert _rel(got, expected) <= GOLDEN_RTOL, "kinematics"
        bound = 100 * np.linalg.cond(D) * eps  # a 5x5 solve's forward error
        ddq = c("forward_dynamics", q, dq, tau, couple, pv)[0]
        u = np.r_[tau, couple]
        assert np.max(np.abs(D @ ddq + f - u)) / (np.abs(D) @ np.abs(ddq) + np.abs(f) + np.abs(u)).max() <= 1e-12
        assert _rel(ddq, plant.forward_dynamics(q, dq, tau, couple)) <= bound
        xdot, tau_c, s, grf, foot = c("closed_loop", t, x, g, couple, pv, mv)
        xdot_e, tau_e, s_e, grf_e, foot_e = loop(t, x, g, couple)
        for name, got, expected in (("tau", tau_c, tau_e), ("s", s, s_e), ("foot", foot, foot_e)):
            assert _rel(got, expected) <= GOLDEN_RTOL, f"closed_loop {name}"
        np.testing.assert_array_equal(xdot[:5], dq)
        u = np.r_[tau_c, couple]
        assert np.max(np.abs(D @ xdot[5:] + f - u)) / (np.abs(D) @ np.abs(xdot[5:]) + np.abs(f) + np.abs(u)).max() \
            <= 1e-12, "closed_loop ddq: backward error"
        assert _rel(xdot, xdot_e) <= bound and _rel(grf, grf_e) <= bound, "closed_loop xdot, grf"
        assert _rel(c("sliding_mode_law", t, q, dq, g, mv)[0], Controller(gait, model).law(t, q, dq, g)[0]) \
            <= GOLDEN_RTOL, "sliding_mode_law tau"


#: a robot other than Table I with Table I's leg lengths, so that an export built for it has the same gait
SAME_LEGS = BipedParams(m_torso=57.0, m_femur=9.1, com_torso=0.37, inertia_torso=7.9, inertia_tibia=0.41,
                        len_torso=0.6, gravity=9.79)


@pytest.fixture(scope="module")
def exported_for_same_legs(tmp_path_factory):
    out = tmp_path_factory.mktemp("export_same_legs")
    export_c(out, golden_cases=1, stability=False, biped=SAME_LEGS)
    return out


def test_an_export_for_another_robot_changes_only_the_defaults_and_the_gaits_leg_lengths(exported_for_same_legs):
    manifest = json.loads((exported_for_same_legs / "export.json").read_text())
    np.testing.assert_array_equal(manifest["plant"]["default"], SAME_LEGS.as_vector())
    fns = {f.name(): f for f in export_functions(biped=OTHER_PLANT, stability=False)[0]}
    nominal = {f.name(): f for f in export_functions(stability=False)[0]}
    t = 0.2
    np.testing.assert_allclose(np.array(fns["reference"](t)[0]).ravel(),
                               np.array(Gait(GaitParams.paper(), OTHER_PLANT).reference(t)[0]).ravel(), rtol=1e-14)
    assert not np.allclose(np.array(fns["reference"](t)[0]), np.array(nominal["reference"](t)[0]), atol=1e-6)


@needs_make
def test_a_run_time_plant_equals_an_export_built_for_that_plant(exported, exported_for_same_legs, rng):
    """The point of run-time parameters: the Table I export given SAME_LEGS at run time computes what the export
    built with ``biped=SAME_LEGS`` computes for it (the same gait: the leg lengths agree)."""
    out, gains = exported
    build_export(out, targets=(TEST_CFLAGS, "libbiped.so"))
    build_export(exported_for_same_legs, targets=(TEST_CFLAGS, "libbiped.so"))
    table1, own = _CLibrary(out / "libbiped.so"), _CLibrary(exported_for_same_legs / "libbiped.so")
    pv, mv, g = SAME_LEGS.as_vector(), BipedParams.paper().as_vector(), gains.as_vector()
    for t, q, dq in _states(Gait(), rng, 3):
        x, tau, couple = np.r_[q, dq], rng.normal(0.0, 50.0, 4), rng.normal(0.0, 30.0)
        for name, args in (("forward_dynamics", (q, dq, tau, couple, pv)), ("impact", (q, dq, pv)),
                           ("guard", (x, pv)), ("reference", (t,)), ("sliding_mode_law", (t, q, dq, g, pv)),
                           ("closed_loop", (t, x, g, couple, pv, pv)), ("closed_loop", (t, x, g, couple, pv, mv))):
            for got, expected in zip(table1(name, *args), own(name, *args)):
                assert _rel(got, expected) <= GOLDEN_RTOL, name


@pytest.fixture(scope="module")
def exported_measured(tmp_path_factory):
    out = tmp_path_factory.mktemp("export_measured")
    assert cli.main(["export", "--out", str(out), "--golden-cases", "2", "--no-stability",
                     "--torso-acceleration", "measured"]) == 0
    return out


def test_export_records_the_torso_acceleration(exported_measured, exported):
    manifest = json.loads((exported_measured / "export.json").read_text())
    assert manifest["torso_acceleration"] == "measured"
    assert list(manifest["functions"]["sliding_mode_law"]["inputs"]) == ["t", "q", "dq", "gains", "ddq0", "model"]
    assert list(manifest["functions"]["closed_loop"]["inputs"]) == SIGNATURES["closed_loop"]
    assert "#define BIPED_TORSO_ACCELERATION_MEASURED 1" in (exported_measured / "biped.h").read_text()
    assert "#define BIPED_TORSO_ACCELERATION_MEASURED 0" in (exported[0] / "biped.h").read_text()


@needs_make
def test_exported_measured_controller_matches_python(exported_measured, rng):
    """--torso-acceleration measured: the golden test (C vs the Python Functions) and the example pass, the C law
    and closed loop equal the Python ones at new states, and the law is eq 26 with the given ddq0."""
    proc = build_export(exported_measured, targets=(TEST_CFLAGS, "all", "test", "run-example"))
    assert " 0 failures" in proc.stdout and "tau1 =" in proc.stdout, proc.stdout[-2000:]
    lib = ctypes.CDLL(str(exported_measured / "libbiped.so"))
    fns, _ = export_functions(stability=False, torso_acceleration="measured")
    by_name = {f.name(): f for f in fns}
    gains = SurfaceGains.paper(F0=1500.0)
    for name in ("sliding_mode_law", "closed_loop"):
        for _ in range(5):
            _assert_c_matches_python(lib, by_name[name], _random_inputs(by_name[name], gains, rng))
    law = by_name["sliding_mode_law"]
    t, q, dq, g = 0.2, np.full(5, 0.1), np.zeros(5), gains.as_vector()
    model = BipedParams(m_torso=60.0, com_torso=0.3)
    m = model.as_vector()
    dtau = np.array(law(t, q, dq, g, 1.0, m)[0]).ravel() - np.array(law(t, q, dq, g, 0.0, m)[0]).ravel()
    np.testing.assert_allclose(dtau, np.array(Biped(model).mass_matrix(q))[:4, 4], rtol=1e-9)


@needs_make
def test_golden_test_detects_a_mismatch(exported, tmp_path):
    out, _ = exported
    bad = tmp_path / "bad"
    shutil.copytree(out, bad, ignore=shutil.ignore_patterns("*.o", "*.a", "*.so", "example", "test_golden"))
    text = (bad / "golden_data.h").read_text()
    marker = "static const casadi_real biped_gravity_out_0[] = {\n  "
    i = text.index(marker) + len(marker)
    (bad / "golden_data.h").write_text(text[:i] + "1.0e3 + " + text[i:])
    with pytest.raises(codegen.CompileError, match="FAIL biped_gravity case 0"):
        build_export(bad, targets=("CFLAGS=-std=c99 -O0", "test"))


@pytest.mark.skipif(shutil.which("cmake") is None or codegen.find_compiler() is None, reason="needs cmake")
def test_export_builds_with_cmake(exported, tmp_path):
    out, _ = exported
    build = tmp_path / "build"
    for cmd in (["cmake", "-S", str(out), "-B", str(build), "-DCMAKE_C_FLAGS=-Werror"],
                ["cmake", "--build", str(build), "-j", "2"], ["ctest", "--output-on-failure"]):
        proc = subprocess.run(cmd, cwd=build if cmd[0] == "ctest" else None, capture_output=True, text=True)
        assert proc.returncode == 0, f"{' '.join(cmd)} failed:\n{proc.stdout[-2000:]}\n{proc.stderr[-2000:]}"


def test_bad_gains_file_is_a_config_error(tmp_path):
    path = tmp_path / "gains.json"
    path.write_text(json.dumps({"lam_a": 1.0, "unknown": 2}))
    with pytest.raises(ConfigError, match="unknown"):
        export_c(tmp_path / "out", gains=path)
    path.write_text("[1, 2]")
    with pytest.raises(ConfigError, match="JSON object"):
        export_c(tmp_path / "out", gains=path)


def test_export_summary_is_a_json_ready_dict_and_report_formats_it():
    work = {"gravity": {"sz_arg": 1, "sz_res": 1, "sz_iw": 0, "sz_w": 7}}
    res = ExportResult(out_dir=Path("out"), files=("biped.c", "biped.h"), functions={"gravity": "biped_gravity"},
                       work=work, golden_cases=3, stability=False, notes=("stability functions not exported",))
    summary = res.summary()
    assert json.loads(json.dumps(summary, allow_nan=False)) == summary and summary["work"] == work
    assert summary["out_dir"] == "out" and summary["status"] == "exported" and summary["success"] is True
    report = res.report()
    assert "biped_gravity" in report and "make -C out test" in report
    assert report.endswith("stability functions not exported")
