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
from workbench.core.errors import ConfigError
from workbench.export.library import GOLDEN_RTOL, ExportResult, build_export, export_c, export_functions
from workbench.model.biped import Biped
from workbench.model.control import SurfaceGains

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
    assert "1500.0" in header.split("BIPED_GAINS_DEFAULT", 1)[1].split("\n", 1)[0]
    assert "malloc" not in (out / "biped.c").read_text()
    for needed in ("forward_dynamics", "mass_matrix", "coriolis", "gravity", "kinematics", "impact",
                   "sliding_mode_law", "reference"):
        assert needed in manifest["functions"], f"{needed} not exported"


def test_stability_functions_are_exported_when_available(exported):
    out, _ = exported
    manifest = json.loads((out / "export.json").read_text())
    try:
        from workbench.stability import frozen as stability  # noqa: F401
    except ImportError:
        pytest.skip("workbench.stability.frozen not available")
    for name in ("A_reference", "A_state", "hurwitz_reference"):
        assert name in manifest["functions"], f"{name} missing: notes {manifest['notes']}"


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


@pytest.fixture(scope="module")
def exported_measured(tmp_path_factory):
    out = tmp_path_factory.mktemp("export_measured")
    assert cli.main(["export", "--out", str(out), "--golden-cases", "2", "--no-stability",
                     "--torso-acceleration", "measured"]) == 0
    return out


def test_export_records_the_torso_acceleration(exported_measured, exported):
    manifest = json.loads((exported_measured / "export.json").read_text())
    assert manifest["torso_acceleration"] == "measured"
    assert list(manifest["functions"]["sliding_mode_law"]["inputs"]) == ["t", "q", "dq", "gains", "ddq0"]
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
    dtau = np.array(law(t, q, dq, g, 1.0)[0]).ravel() - np.array(law(t, q, dq, g, 0.0)[0]).ravel()
    np.testing.assert_allclose(dtau, np.array(Biped().mass_matrix(q))[:4, 4], rtol=1e-9)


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
