"""Sections (c) and (e) of ``workbench bench``: one evaluation of the dynamics compiled against CasADi's interpreter,
and cold code-generation and compile times of the workbench's Function sets (``workbench.codegen.cache``)."""

from __future__ import annotations

import ctypes
import platform
import statistics
import tempfile
import time

import casadi as ca
import numpy as np

from workbench.codegen.cache import compile_library

__all__ = ["bench_dynamics", "bench_compile", "default_sets"]

_HARNESS = r"""
#define _POSIX_C_SOURCE 199309L
#include <time.h>
#include "{header}"

/* Wall time in ns per call of {symbol} over n calls (inputs fixed, work arrays from the caller). The call crosses a
   translation unit (no LTO), so the compiler cannot drop or hoist it. */
double {name}_time_{fn}(long long n, const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w) {{
  struct timespec t0, t1;
  long long i;
  clock_gettime(CLOCK_MONOTONIC, &t0);
  for (i = 0; i < n; ++i) {symbol}(arg, res, iw, w, 0);
  clock_gettime(CLOCK_MONOTONIC, &t1);
  return ((double)(t1.tv_sec - t0.tv_sec) * 1e9 + (double)(t1.tv_nsec - t0.tv_nsec)) / (double)n;
}}
"""


def _ns_per_call(call, n: int, repeats: int) -> list[float]:
    """ns per call of ``call()`` over ``n`` calls, once per repeat."""
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter_ns()
        for _ in range(n):
            call()
        out.append((time.perf_counter_ns() - t0) / n)
    return out


def _outputs(v) -> list:
    return list(v) if isinstance(v, (list, tuple)) else [v]


def bench_dynamics(repeats: int = 7, inner: int = 20000, python_inner: int = 2000, cache_dir=None,
                   seed: int = 0, function: ca.Function | None = None) -> dict:
    """Section (c): one evaluation of ``forward_dynamics`` (or ``function``), compiled C vs CasADi's SX interpreter.

    Figures (ns per evaluation, median over ``repeats``):

    - ``c_loop_ns``: the compiled function called from a C loop (the cost of the code itself);
    - ``external_map_ns`` / ``interpreter_map_ns``: ``Function.map(inner)`` of the compiled external / the original
      SX Function, one call from Python evaluating ``inner`` times inside CasADi (no Python per evaluation);
    - ``external_python_ns`` / ``interpreter_python_ns``: one Python call per evaluation (what a Python loop pays);
    - ``speedup_c_vs_interpreter_map``, ``speedup_external_vs_interpreter_python``: ratios of those figures.

    Parameters
    ----------
    repeats : int
        Timings per figure (the median is reported).
    inner : int
        Evaluations per C-loop and per ``map`` timing.
    python_inner : int
        Python calls per timing.
    cache_dir : str or os.PathLike, optional
        The build cache (default: ``codegen.default_cache_dir()``).
    seed : int
        Seed of the random inputs (uniform in +-0.5).
    function : casadi.Function, optional
        The SX Function timed (default: ``Biped().forward_dynamics``).

    Returns
    -------
    dict
        The figures above, the compiled and interpreted outputs' largest differences (``max_abs_difference``,
        ``c_loop_max_abs_difference``), every C-loop timing (``c_loop_ns_all``) and the build's description
        (compiler, flags, ``cached``, ``compile_time_s``, ...). Without a compiler only the interpreter's figures
        and ``message`` (why), with ``fallback`` True.
    """
    if function is None:
        from workbench.model.biped import Biped

        function = Biped().forward_dynamics
    fn = function
    rng = np.random.default_rng(seed)
    harness = _HARNESS.format(header="bench_dyn.h", name="bench_dyn", fn=fn.name(), symbol=fn.name())
    lib = compile_library([fn], "bench_dyn", extra_sources=[("harness.c", harness)], cache_dir=cache_dir)
    ins = [rng.uniform(-0.5, 0.5, fn.size_in(i)) for i in range(fn.n_in())]
    result = {
        "function": fn.name(), "instructions": int(fn.n_instructions()), "repeats": repeats, "inner": inner,
        "python_inner": python_inner, "compiler": lib.compiler, "compiler_version": lib.compiler_version.split("\n")[0],
        "flags": list(lib.flags), "fallback": lib.fallback, "cached": lib.cached, "compile_time_s": lib.build_time,
        "casadi": ca.__version__, "machine": platform.machine(), "processor": platform.processor(),
    }
    interp_map = fn.map(inner, "serial")
    big = [np.tile(np.reshape(x, (-1, 1)), (1, inner)) for x in ins]
    result["interpreter_map_ns"] = statistics.median(_ns_per_call(lambda: interp_map(*big), 1, repeats)) / inner
    result["interpreter_python_ns"] = statistics.median(_ns_per_call(lambda: fn(*ins), python_inner, repeats))
    if lib.fallback:
        result["message"] = lib.message
        return result
    ext = lib.functions[fn.name()]
    expected = _outputs(fn(*ins))
    result["max_abs_difference"] = max(float(np.max(np.abs(np.array(a) - np.array(b))))
                                       for a, b in zip(_outputs(ext(*ins)), expected))
    ext_map = ext.map(inner, "serial")
    result["external_map_ns"] = statistics.median(_ns_per_call(lambda: ext_map(*big), 1, repeats)) / inner
    result["external_python_ns"] = statistics.median(_ns_per_call(lambda: ext(*ins), python_inner, repeats))

    timer = getattr(ctypes.CDLL(str(lib.path)), f"bench_dyn_time_{fn.name()}")
    timer.restype = ctypes.c_double
    dbl_p = ctypes.POINTER(ctypes.c_double)
    in_arrays = [np.ascontiguousarray(x, dtype=float) for x in ins]
    out_arrays = [np.zeros(fn.nnz_out(i)) for i in range(fn.n_out())]
    arg = (dbl_p * max(fn.sz_arg(), 1))(*[a.ctypes.data_as(dbl_p) for a in in_arrays])
    res = (dbl_p * max(fn.sz_res(), 1))(*[a.ctypes.data_as(dbl_p) for a in out_arrays])
    iw = (ctypes.c_longlong * max(fn.sz_iw(), 1))()
    w = (ctypes.c_double * max(fn.sz_w(), 1))()
    timer.argtypes = [ctypes.c_longlong, type(arg), type(res), type(iw), type(w)]
    timer(1000, arg, res, iw, w)  # warm up
    c_ns = [timer(inner, arg, res, iw, w) for _ in range(repeats)]
    result["c_loop_ns"] = statistics.median(c_ns)
    result["c_loop_ns_all"] = c_ns
    result["c_loop_max_abs_difference"] = float(np.max(np.abs(out_arrays[0]
                                                              - np.array(expected[0]).ravel(order="F"))))
    result["speedup_c_vs_interpreter_map"] = result["interpreter_map_ns"] / result["c_loop_ns"]
    result["speedup_external_vs_interpreter_python"] = result["interpreter_python_ns"] / result["external_python_ns"]
    return result


def default_sets() -> dict:
    """The Function sets ``bench_compile`` builds by default.

    Returns
    -------
    dict
        "dynamics" (mass_matrix, coriolis, gravity, forward_dynamics), "controller" (sliding_mode_law) and
        "closed_loop" (closed_loop, guard, impact): lists of ``casadi.Function``.
    """
    from workbench.model.biped import Biped
    from workbench.model.closed_loop import closed_loop_function, guard_function
    from workbench.model.control import Controller

    biped = Biped()
    ctrl = Controller(model=biped)
    return {"dynamics": [biped.mass_matrix, biped.coriolis, biped.gravity, biped.forward_dynamics],
            "controller": [ctrl.law],
            "closed_loop": [closed_loop_function(biped, ctrl), guard_function(biped), biped.impact]}


def bench_compile(cache_dir=None, sets: dict | None = None) -> dict:
    """Section (e): cold code-generation and compile times of Function sets, each built afresh (``force``).

    Parameters
    ----------
    cache_dir : str or os.PathLike, optional
        Where to build (default: a temporary folder, removed afterwards).
    sets : dict, optional
        Label -> list of ``casadi.Function`` (default: ``default_sets()``).

    Returns
    -------
    dict
        Per label: ``functions`` (names), ``instructions``, ``codegen_time_s``, ``compile_time_s``, ``flags``,
        ``compiler``, ``fallback``.
    """
    sets = default_sets() if sets is None else sets
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for label, fns in sets.items():
            lib = compile_library(fns, f"bench_{label}", cache_dir=cache_dir or tmp, force=True)
            out[label] = {"functions": [f.name() for f in fns],
                          "instructions": int(sum(f.n_instructions() for f in fns)),
                          "codegen_time_s": lib.codegen_time, "compile_time_s": lib.compile_time,
                          "flags": list(lib.flags), "compiler": lib.compiler, "fallback": lib.fallback}
    return out
