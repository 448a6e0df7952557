"""The build cache: compiled Functions agree with CasADi's interpreter, are cached by content, and fall back."""

from __future__ import annotations

import ctypes
import json
import subprocess
import sys
import warnings

import casadi as ca
import numpy as np
import pytest

from workbench.codegen import cache as codegen
from workbench.model.closed_loop import closed_loop_function, guard_function
from workbench.model.control import SurfaceGains

pytestmark = pytest.mark.codegen

needs_cc = pytest.mark.skipif(codegen.find_compiler() is None, reason="no C compiler")


def _inputs(fn: ca.Function, rng) -> list[np.ndarray]:
    return [rng.uniform(-0.6, 0.6, fn.nnz_in(i)) for i in range(fn.n_in())]


@pytest.fixture(scope="module")
def library(tmp_path_factory, biped, controller):
    fns = [biped.mass_matrix, biped.coriolis, biped.gravity, biped.forward_dynamics, biped.impact, controller.law,
           closed_loop_function(biped, controller), guard_function(biped)]
    cache = tmp_path_factory.mktemp("cache")
    with warnings.catch_warnings():
        warnings.simplefilter("error", codegen.CodegenFallbackWarning)
        lib = codegen.compile_library(fns, "test_lib", cache_dir=cache)
    return fns, lib, cache


@needs_cc
def test_compiled_functions_agree_with_interpreter(library, rng):
    fns, lib, _ = library
    assert not lib.fallback, lib.message
    assert lib.path.is_file() and lib.compile_time > 0 and lib.flags == codegen.DEFAULT_FLAGS
    gains = SurfaceGains.paper(F0=1500.0).as_vector()
    for fn in fns:
        ext = lib.functions[fn.name()]
        assert ext.name() == fn.name() and ext.name_in() == fn.name_in() and ext.name_out() == fn.name_out()
        for case in range(5):
            ins = _inputs(fn, rng)
            if "gains" in fn.name_in():
                ins[fn.name_in().index("gains")] = gains
            for k, (a, b) in enumerate(zip(ext.call(ins), fn.call(ins))):
                a, b = np.array(a, dtype=float), np.array(b, dtype=float)
                scale = max(np.max(np.abs(b)), 1e-300)
                err = np.max(np.abs(a - b)) / scale
                assert err <= 1e-12, (f"{fn.name()} output {fn.name_out(k)} case {case}: compiled differs from the "
                                      f"interpreter by {err:.3g} (relative)")


def test_summary_is_a_json_ready_dict_and_report_formats_it(library):
    _, lib, _ = library
    summary = lib.summary()
    assert json.loads(json.dumps(summary)) == summary
    assert summary["functions"] == list(lib.functions) and summary["fallback"] == lib.fallback
    assert lib.report().startswith(f"{lib.name}: ") and (lib.fallback or str(lib.path) in lib.report())


@needs_cc
def test_second_call_is_a_cache_hit(library):
    fns, lib, cache = library
    again = codegen.compile_library(fns, "test_lib", cache_dir=cache)
    assert again.cached and again.compile_time == 0.0, "the second identical build recompiled"
    assert again.path == lib.path and again.key == lib.key
    assert again.build_time == pytest.approx(lib.compile_time)


@needs_cc
def test_cache_key_changes_with_source_flags_and_extras(tmp_path):
    x = ca.SX.sym("x", 2)
    f1 = ca.Function("f", [x], [ca.sin(x) * x[0]], ["x"], ["y"])
    f2 = ca.Function("f", [x], [ca.cos(x) * x[0]], ["x"], ["y"])
    a = codegen.compile_library([f1], "keyed", cache_dir=tmp_path)
    b = codegen.compile_library([f2], "keyed", cache_dir=tmp_path)
    c = codegen.compile_library([f1], "keyed", cache_dir=tmp_path, flags=("-O2", "-fPIC", "-shared"))
    assert len({a.key, b.key, c.key}) == 3 and len({a.path, b.path, c.path}) == 3
    assert not b.cached, "a changed source loaded the stale library"
    assert float(b.functions["f"](np.array([0.3, 0.1]))[0]) == pytest.approx(np.cos(0.3) * 0.3, rel=1e-14)
    assert c.flags == ("-O2", "-fPIC", "-shared")


@needs_cc
def test_extra_sources_are_compiled_in_and_callable_with_ctypes(tmp_path):
    x = ca.SX.sym("x", 3)
    f = ca.Function("square_sum", [x], [ca.sumsqr(x)], ["x"], ["y"])
    driver = r'''
#include "drv.h"
double drv_eval(const double* x) {
  const casadi_real* arg[4]; casadi_real* res[4]; casadi_int iw[4]; casadi_real w[16]; casadi_real y;
  arg[0] = x; res[0] = &y;
  if (wb_square_sum(arg, res, iw, w, 0)) return -1.0;
  return y;
}
'''
    lib = codegen.compile_library([f], "drv", prefix="wb_", extra_sources=[("driver.c", driver)], cache_dir=tmp_path)
    assert not lib.fallback, lib.message
    assert lib.symbols == {"square_sum": "wb_square_sum"} and lib.header.is_file()
    c = ctypes.CDLL(str(lib.path))
    c.drv_eval.restype = ctypes.c_double
    c.drv_eval.argtypes = [ctypes.POINTER(ctypes.c_double)]
    v = (ctypes.c_double * 3)(1.0, 2.0, 3.0)
    assert c.drv_eval(v) == 14.0
    assert float(lib.functions["square_sum"](np.array([1.0, 2.0, 3.0]))) == 14.0


def test_missing_compiler_falls_back_with_one_warning(tmp_path, monkeypatch, biped, rng):
    monkeypatch.setenv("PATH", str(tmp_path / "empty"))
    monkeypatch.delenv("CC", raising=False)
    monkeypatch.delenv(codegen.COMPILER_ENV, raising=False)
    assert codegen.find_compiler() is None
    with pytest.warns(codegen.CodegenFallbackWarning, match="no C compiler") as record:
        lib = codegen.compile_library([biped.forward_dynamics], "fb", cache_dir=tmp_path / "cache")
    assert len(record) == 1, [str(r.message) for r in record]
    assert lib.fallback and lib.path is None
    fd = lib.functions["forward_dynamics"]
    ins = _inputs(biped.forward_dynamics, rng)
    np.testing.assert_array_equal(np.array(fd.call(ins)[0]), np.array(biped.forward_dynamics.call(ins)[0]))
    assert not (tmp_path / "cache").exists() or not any((tmp_path / "cache").iterdir())


def test_named_missing_compiler_and_failed_build_fall_back(tmp_path, monkeypatch):
    x = ca.SX.sym("x")
    f = ca.Function("g", [x], [2 * x], ["x"], ["y"])
    with pytest.warns(codegen.CodegenFallbackWarning, match="'/nonexistent/cc' was not found"):
        lib = codegen.compile_library([f], "fb2", cache_dir=tmp_path, compiler="/nonexistent/cc")
    assert lib.fallback and float(lib.functions["g"](3.0)) == 6.0
    if codegen.find_compiler() is not None:
        with pytest.warns(codegen.CodegenFallbackWarning, match="exited with"):
            lib = codegen.compile_library([f], "fb3", cache_dir=tmp_path,
                                          extra_sources=[("broken.c", "this is not C;\n")])
        assert lib.fallback and float(lib.functions["g"](3.0)) == 6.0
        assert not list(tmp_path.glob("fb3-*")), "a failed build left a cache entry"
        assert not list(tmp_path.glob(".fb3-*")), "a failed build left its temporary folder"


def test_cache_dir_resolution(tmp_path, monkeypatch):
    monkeypatch.setenv(codegen.CACHE_ENV, str(tmp_path / "env"))
    assert codegen.default_cache_dir() == tmp_path / "env"
    monkeypatch.delenv(codegen.CACHE_ENV)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert codegen.default_cache_dir() == tmp_path / "xdg" / "biped-workbench"


def test_duplicate_names_and_bad_identifiers_are_rejected():
    x = ca.SX.sym("x")
    f = ca.Function("g", [x], [x])
    with pytest.raises(ValueError, match="several Functions named"):
        codegen.generate_source([f, f], "dup")
    with pytest.raises(ValueError, match="`name`='a-b' must be a C identifier"):
        codegen.generate_source([f], "a-b")


_FSIZE_SOURCE = """
import resource, signal, sys
import casadi as ca
from workbench.codegen.csource import generate_source
from workbench.core.fileio import OutputError
x = ca.SX.sym("x", 40)
e = x
for _ in range(30):
    e = ca.sin(e * x[::-1] + 1)
fs = [ca.Function("big", [x], [e])]
free = generate_source(fs, "biglib")
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
resource.setrlimit(resource.RLIMIT_FSIZE, (int(sys.argv[1]), resource.getrlimit(resource.RLIMIT_FSIZE)[1]))
try:
    print(len(free[0]) > 60000, generate_source(fs, "biglib") == free)
except OutputError as exc:
    print(exc)
"""


@pytest.mark.parametrize("limit, expect", [
    (8192, "True True"),  # the 66 kB source cut at 8 kB by casadi: rebuilt from memory, the same text and key
    (1024, "casadi wrote 1,024 characters of"),  # the header cut short too: refused, naming it
])
def test_generated_source_under_a_file_size_limit(limit, expect):
    """The issue "Reliability": under `ulimit -f 200` casadi wrote 205,122 of 1,295,714 characters silently, so the
    cache key changed, a valid cached library was skipped and the walk fell back to CVODES."""
    r = subprocess.run([sys.executable, "-c", _FSIZE_SOURCE, str(limit)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.strip().startswith(expect), r.stdout
    if limit == 1024:
        assert "biglib.h" in r.stdout, r.stdout
