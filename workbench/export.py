"""``workbench export``: the model, the controller and the stability quantities as a self-contained C library.

``export_c(out_dir, gains=None, ...)`` writes into ``out_dir`` (nothing else is touched), as one set: the files are
staged and published together with ``MANIFEST.json`` (``fileio.staged_folder``), so a run killed at any moment leaves
the previous export complete; files of ``out_dir`` that are not the export's are kept::

    biped.h          one header: every function's signature, inputs/outputs (dense, column-major) and work sizes
    biped.c          CasADi-generated code (needs no CasADi to build; only <math.h>), symbols prefixed ``biped_``
    example.c        one control step: reference, sliding-mode law, forward dynamics
    test_golden.c    checks the C functions against golden vectors computed by the Python Functions (rel. 1e-12)
    golden_data.h    the golden vectors (random states around the reference gait)
    Makefile         ``make`` builds libbiped.a, libbiped.so, example, test_golden; ``make test`` runs the check
    CMakeLists.txt   the same with CMake (``ctest`` runs the check and the example)
    export.json      manifest: functions, shapes, work sizes, parameters, CasADi version

Exported functions (each ``int biped_<name>(const casadi_real** arg, casadi_real** res, casadi_int* iw,
casadi_real* w, int mem)``, returning 0 on success, with ``biped_<name>_work`` giving the work-array lengths):
the dynamics (``mass_matrix``, ``coriolis``, ``gravity``, ``forward_dynamics``, ``ground_reaction``), kinematics
(``kinematics``, ``hip``, ``swing_foot``), the impact map with relabelling (``impact``, ``relabel``), the reference
gait (``reference``), the sliding-mode law with the gains as a runtime 21-vector (``sliding_mode_law``), the closed
loop and touchdown guard (``closed_loop``, ``guard``) and, from ``workbench.stability``, A(t) and the Hurwitz
quantities (``A_reference``, ``A_state``, ``hurwitz_reference``). The model's parameters (Table I, the gait) are
constants of the generated code; the gains are not: the ``--gains`` file only sets ``BIPED_GAINS_DEFAULT``.

The generated code uses no malloc: the caller provides arg/res pointer arrays and the iw/w work arrays, whose
lengths are the header's ``BIPED_<NAME>_SZ_*`` macros (and ``BIPED_SZ_*_MAX`` over all functions).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from ._version import __version__
from .closed_loop import closed_loop_function, guard_function
from .codegen import CompileError, generate_source
from .control import N_GAIN_PARAMS, Controller, SurfaceGains
from .fileio import staged_folder
from .gait import Gait
from .layout import GAINS
from .model import Biped
from .params import BipedParams, GaitParams, to_dict

__all__ = ["export_c", "export_functions", "build_export", "ExportResult", "add_cli", "GOLDEN_RTOL"]

#: Relative tolerance of the C golden test (scaled by each output's largest entry).
GOLDEN_RTOL = 1e-12
_LIB = "biped"
_PREFIX = f"{_LIB}_"  # of every exported symbol; the templates, header and golden test are written for it

_IO_DOC = {
    "q": "joint angles [q1 q2 q3 q4 q0] (rad): stance knee, stance hip, swing hip, swing knee, torso",
    "dq": "joint velocities (rad/s), same order as q",
    "ddq": "joint accelerations (rad/s^2)",
    "tau": "joint torques [tau1..tau4] (N m) on q1..q4",
    "torso_couple": "external couple on the torso (N m, + pitches it forward); 0 for none",
    "t": "time since the last touchdown (s)",
    "gains": "packed gains [lam_a(4) lam0(4) alpha0(4) eta(4) phi(4) F0], see BIPED_GAIN_*",
    "x": "state [q (5), dq (5)]",
    "D": "mass matrix D(q) (5x5)",
    "C": "Coriolis and centrifugal vector C(q, dq)",
    "G": "gravity vector G(q)",
    "grf": "stance-foot force on the robot (x, y) (N)",
    "stance_knee": "stance knee position (m)", "hip": "hip position (m)", "swing_knee": "swing knee position (m)",
    "swing_foot": "swing foot position (m)", "torso_top": "top of the torso (m)",
    "coms": "link centres of mass (2x5: torso, stance femur, stance tibia, swing femur, swing tibia)",
    "com": "whole-body centre of mass (m)",
    "p": "position (x, y) (m)", "v": "velocity (x, y) (m/s)",
    "q_plus": "post-impact angles, legs relabelled", "dq_plus": "post-impact velocities, legs relabelled",
    "impulse": "impulse on the new stance foot (x, y) (N s)",
    "q_new": "relabelled angles", "dq_new": "relabelled velocities",
    "q_d": "reference angles", "dq_d": "reference velocities", "ddq_d": "reference accelerations",
    "s": "sliding variables (4)", "u": "commanded actuated accelerations (4)", "k": "switching gains k (4)",
    "det_M": "det M of eq 31 (keep away from 0)",
    "xdot": "state derivative [dq, ddq]", "foot": "swing foot [x, y, vx, vy]",
    "height": "swing-foot height (m)", "ahead": "swing-foot x ahead of the stance foot (m)",
    "descent": "swing-foot vertical velocity (m/s)",
    "A": "A(t): Jacobian of the 6-state sliding-phase field (6x6)",
    "b": "characteristic polynomial b6..b0 of A (monic)", "h": "Hurwitz quantities h1..h13",
}

#: what each block of the gain vector is (the export's header comments)
_GAIN_DOC = {"lam_a": "diagonal of lambda_a (1/s, > 0)", "lam0": "torso position weights (1/s)",
             "alpha0": "torso velocity weights (-)", "eta": "reaching rates (1/s^2, > 0)",
             "phi": "boundary layers (1/s, > 0)", "F0": "bound on the torso's model error (N m, >= 0)"}
_FN_DOC = {
    "mass_matrix": "D(q) of eq 1.",
    "coriolis": "C(q, dq) of eq 1 (a vector).",
    "gravity": "G(q) of eq 1.",
    "forward_dynamics": "ddq solving D ddq + C + G = [tau, torso_couple].",
    "ground_reaction": "Stance-foot force during single support for a given ddq.",
    "kinematics": "Joint and centre-of-mass positions (stance foot at the origin).",
    "hip": "Hip position and velocity.",
    "swing_foot": "Swing-foot position and velocity.",
    "impact": "Rigid impact at touchdown (eq 7) followed by the exchange of the legs.",
    "relabel": "Exchange of the legs' roles (applied twice: the identity).",
    "reference": "Reference gait q_d(t), dq_d(t), ddq_d(t) (eqs 8-22), continued smoothly beyond T.",
    "sliding_mode_law": "One control step: the sliding-mode law of eqs 27-34 (includes the reference gait).",
    "closed_loop": "Closed-loop right-hand side (plant = controller model), for on-board simulation.",
    "guard": "Touchdown guard: height crosses 0 going down while ahead > 0.",
    "A_reference": "A(t) at x = 0 along the reference (paper section 5).",
    "A_state": "A at the error state of a measured (q, dq).",
    "hurwitz_reference": "Characteristic polynomial of A(t) and the 13 Hurwitz quantities (Routh first rows).",
}


@dataclass(frozen=True)
class ExportResult:
    """What ``export_c`` wrote."""

    out_dir: Path
    files: tuple
    functions: dict  # name -> C symbol
    work: dict  # name -> {"sz_arg", "sz_res", "sz_iw", "sz_w"}
    golden_cases: int
    stability: bool
    notes: tuple = field(default_factory=tuple)

    def summary(self) -> str:
        lines = [f"exported {len(self.functions)} functions to {self.out_dir}: " + ", ".join(self.functions.values())]
        lines += [f"golden test cases: {self.golden_cases}; build and check: make -C {self.out_dir} test"]
        lines += list(self.notes)
        return "\n".join(lines)


def _dense(fn: ca.Function) -> ca.Function:
    if all(fn.sparsity_out(i).is_dense() for i in range(fn.n_out())) and fn.is_a("SXFunction"):
        return fn
    ins = fn.sx_in()
    outs = [ca.densify(o) for o in fn.call(ins)]
    return ca.Function(fn.name(), ins, outs, fn.name_in(), fn.name_out())


def _stability_functions(gait: Gait, model: Biped) -> tuple[list, str]:
    try:
        from . import stability
    except ImportError as exc:  # the stability module is optional for the export
        return [], f"stability functions not exported: workbench.stability does not import ({exc})"
    try:
        st = stability.Stability(gait, model)
        A_ref, A_state, charpoly, routh = st.A_reference, st.A_state, st.charpoly, st.routh
    except AttributeError as exc:
        return [], f"stability functions not exported: {exc}"
    t = ca.SX.sym("t")
    g = ca.SX.sym("gains", N_GAIN_PARAMS)
    A = A_ref(t, g)
    b = charpoly(A)
    hurwitz = ca.Function("hurwitz_reference", [t, g], [b, routh(b)], ["t", "gains"], ["b", "h"])
    return [A_ref, A_state, hurwitz], ""


def export_functions(biped: BipedParams | None = None, gait: GaitParams | None = None,
                     stability: bool = True) -> tuple[list, tuple]:
    """The Functions ``export_c`` generates (densified outputs) and notes on what was left out."""
    biped = biped or BipedParams.paper()
    g = Gait(gait or GaitParams.paper(), biped)
    model = Biped(biped)
    ctrl = Controller(g, model)
    fns = [model.mass_matrix, model.coriolis, model.gravity, model.forward_dynamics, model.ground_reaction,
           model.kinematics, model.hip, model.swing_foot, model.impact, model.relabel, g.reference, ctrl.law,
           closed_loop_function(model, ctrl), guard_function(model)]
    notes = []
    if stability:
        extra, note = _stability_functions(g, model)
        fns += extra
        if note:
            notes.append(note)
    else:
        notes.append("stability functions not exported (stability=False)")
    return [_dense(f) for f in fns], tuple(notes)


def _c_array(values) -> str:
    vals = [repr(float(v)) for v in np.asarray(values, dtype=float).ravel(order="F")]
    if not vals:
        return "{0}"
    lines, line = [], []
    for v in vals:
        line.append(v)
        if len(line) == 4:
            lines.append(", ".join(line))
            line = []
    if line:
        lines.append(", ".join(line))
    return "{\n  " + ",\n  ".join(lines) + "\n}"


def _golden_inputs(fn: ca.Function, gait: Gait, gains: np.ndarray, rng) -> list[np.ndarray]:
    T = gait.step_time
    t = rng.uniform(0.0, T)
    q_d, dq_d, _ = (np.array(v, dtype=float).ravel() for v in gait.reference(t))
    q = q_d + rng.uniform(-0.05, 0.05, 5)
    dq = dq_d + rng.normal(0.0, 0.3, 5)
    values = {"t": np.array([t]), "q": q, "dq": dq, "x": np.concatenate([q, dq]), "gains": gains,
              "tau": rng.normal(0.0, 50.0, 4), "torso_couple": np.array([rng.normal(0.0, 100.0)]),
              "ddq": rng.normal(0.0, 5.0, 5), "point": rng.uniform(-0.5, 0.5, 2)}
    out = []
    for i, name in enumerate(fn.name_in()):
        n = fn.nnz_in(i)
        v = values.get(name)
        if v is None or v.size != n:
            v = rng.uniform(-0.5, 0.5, n)
        out.append(np.asarray(v, dtype=float))
    return out


def _header(fns, symbols, work, gains_vec, biped, gait, notes) -> str:
    guard = "BIPED_EXPORT_H"
    P = _LIB.upper()
    lines = [
        f"/* {_LIB}.h: the five-link biped, its sliding-mode controller and its stability quantities, in C.",
        f" * Generated by `workbench export` (workbench {__version__}, CasADi {ca.__version__}). Do not edit.",
        " *",
        " * Every function has CasADi's calling convention:",
        " *   int biped_NAME(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem);",
        " * arg[i] points to input i, res[j] to a buffer for output j (NULL: not wanted), each dense and",
        " * column-major; iw and w are caller-provided work arrays of at least BIPED_NAME_SZ_IW / _SZ_W entries, and",
        " * arg / res must have room for BIPED_NAME_SZ_ARG / _SZ_RES pointers (the extra ones are scratch). mem = 0.",
        " * Returns 0 on success. No function allocates memory; all are reentrant given separate work arrays.",
        " * biped_NAME_work(&sz_arg, &sz_res, &sz_iw, &sz_w) returns the same sizes at run time; biped_NAME_n_in,",
        " * _n_out, _name_in, _name_out, _sparsity_in, _sparsity_out describe the inputs and outputs.",
        " *",
        " * Coordinates: q = [q1 q2 q3 q4 q0] (stance knee, stance hip, swing hip, swing knee: relative angles; q0",
        " * torso angle from the upward vertical, + leaning forward); frame at the stance foot, x forward, y up.",
        " *",
        " * Model parameters (constants of the generated code):",
        f" *   biped: {json.dumps(to_dict(biped))}",
        f" *   gait:  {json.dumps(to_dict(gait))}",
    ]
    for note in notes:
        lines.append(f" * Note: {note}")
    lines += [" */", f"#ifndef {guard}", f"#define {guard}", "",
              "/* ---- gains: a runtime parameter vector of every controller function ---- */",
              f"#define {P}_N_GAINS {GAINS.size}"]
    lines += [f"#define {P}_GAIN_{n.upper()} {GAINS.offset(n)}  /* {n}[{GAINS.width(n)}], {_GAIN_DOC[n]} */"
              for n in GAINS.names]
    lines += ["/* The gain set this export was made with (an initializer: copy it into your own array). */",
              f"#define {P}_GAINS_DEFAULT {_c_array(gains_vec).replace(chr(10), ' ')}",
              ""]
    for key in ("sz_arg", "sz_res", "sz_iw", "sz_w"):
        lines.append(f"#define {P}_{key.upper()}_MAX {max(w[key] for w in work.values())}")
    lines.append("")
    for f in fns:
        name = f.name()
        sym = symbols[name]
        lines.append(f"/* {sym}: {_FN_DOC.get(name, '')}")
        for i, n in enumerate(f.name_in()):
            r, c = f.size_in(i)
            lines.append(f" *   arg[{i}] {n} ({r}x{c}): {_IO_DOC.get(n, '')}")
        for i, n in enumerate(f.name_out()):
            r, c = f.size_out(i)
            lines.append(f" *   res[{i}] {n} ({r}x{c}): {_IO_DOC.get(n, '')}")
        lines.append(" */")
        for key, v in work[name].items():
            lines.append(f"#define {sym.upper()}_{key.upper()} {v}")
        lines.append("")
    return "\n".join(lines) + "\n", guard


_EXAMPLE = r"""/* example.c: one control step with the exported library (generated by `workbench export`).
 * Reads the reference at t, perturbs it as a "measured" state, computes the sliding-mode torques and the
 * resulting accelerations of the model. Work arrays are static: no allocation. */
#include <math.h>
#include <stdio.h>
#include "biped.h"

static const casadi_real* arg[BIPED_SZ_ARG_MAX + 1];
static casadi_real* res[BIPED_SZ_RES_MAX + 1];
static casadi_int iw[BIPED_SZ_IW_MAX + 1];
static casadi_real w[BIPED_SZ_W_MAX + 1];

int main(void) {
  const casadi_real gains[BIPED_N_GAINS] = BIPED_GAINS_DEFAULT;
  const casadi_real t = 0.1, couple = 0.0;
  casadi_real q_d[5], dq_d[5], ddq_d[5], q[5], dq[5];
  casadi_real tau[4], s[4], u[4], k[4], det_M, ddq[5];
  int i, bad = 0;

  arg[0] = &t;
  res[0] = q_d; res[1] = dq_d; res[2] = ddq_d;
  if (biped_reference(arg, res, iw, w, 0)) return 1;
  for (i = 0; i < 5; ++i) { q[i] = q_d[i] + 0.01; dq[i] = dq_d[i] - 0.1; }

  arg[0] = &t; arg[1] = q; arg[2] = dq; arg[3] = gains;
  res[0] = tau; res[1] = s; res[2] = u; res[3] = k; res[4] = &det_M;
  if (biped_sliding_mode_law(arg, res, iw, w, 0)) return 1;

  arg[0] = q; arg[1] = dq; arg[2] = tau; arg[3] = &couple;
  res[0] = ddq;
  if (biped_forward_dynamics(arg, res, iw, w, 0)) return 1;

  printf("t = %g s\n", t);
  for (i = 0; i < 4; ++i) {
    printf("tau%d = %12.6f N m   s%d = %10.6f\n", i + 1, tau[i], i + 1, s[i]);
    bad |= !isfinite(tau[i]) || !isfinite(s[i]);
  }
  for (i = 0; i < 5; ++i) { printf("ddq[%d] = %12.6f rad/s^2\n", i, ddq[i]); bad |= !isfinite(ddq[i]); }
  printf("det M = %g\n", det_M);
  return bad;
}
"""

_TEST = r"""/* test_golden.c: the exported functions against golden vectors from the Python Functions (generated by
 * `workbench export`). Exits 1 if any output differs by more than BIPED_GOLDEN_RTOL relative to the largest entry
 * of that output. */
#include <float.h>
#include <math.h>
#include <stdio.h>
#include "biped.h"
#include "golden_data.h"

static const casadi_real* arg[BIPED_SZ_ARG_MAX + 1];
static casadi_real* res[BIPED_SZ_RES_MAX + 1];
static casadi_int iw[BIPED_SZ_IW_MAX + 1];
static casadi_real w[BIPED_SZ_W_MAX + 1];
static casadi_real out[GOLDEN_MAX_OUT + 1];

int main(void) {
  int c, i, j, failures = 0;
  for (c = 0; c < GOLDEN_N_CASES; ++c) {
    const struct golden_case* g = &GOLDEN[c];
    casadi_int sz_arg, sz_res, sz_iw, sz_w;
    const casadi_real* in = g->in;
    casadi_real* o = out;
    const casadi_real* e = g->out;
    double worst = 0.0;
    if (g->work(&sz_arg, &sz_res, &sz_iw, &sz_w) || sz_arg > BIPED_SZ_ARG_MAX || sz_res > BIPED_SZ_RES_MAX ||
        sz_iw > BIPED_SZ_IW_MAX || sz_w > BIPED_SZ_W_MAX) {
      printf("FAIL %s case %d: work sizes exceed the header's maxima\n", g->name, g->index);
      ++failures;
      continue;
    }
    for (i = 0; i < g->n_in; ++i) { arg[i] = in; in += g->in_sizes[i]; }
    for (j = 0; j < g->n_out; ++j) { res[j] = o; o += g->out_sizes[j]; }
    if (g->eval(arg, res, iw, w, 0)) {
      printf("FAIL %s case %d: returned nonzero\n", g->name, g->index);
      ++failures;
      continue;
    }
    o = out;
    for (j = 0; j < g->n_out; ++j) {
      double scale = DBL_MIN;
      for (i = 0; i < g->out_sizes[j]; ++i) if (fabs(e[i]) > scale) scale = fabs(e[i]);
      for (i = 0; i < g->out_sizes[j]; ++i) {
        double err = fabs(o[i] - e[i]) / scale;
        if (!(err <= BIPED_GOLDEN_RTOL)) {
          printf("FAIL %s case %d output %d entry %d: C %.17g, Python %.17g (rel. err %.3g)\n", g->name, g->index,
                 j, i, o[i], e[i], err);
          ++failures;
        }
        if (err > worst) worst = err;
      }
      o += g->out_sizes[j];
      e += g->out_sizes[j];
    }
    printf("ok   %-28s case %d  max rel. err %.3g\n", g->name, g->index, worst);
  }
  printf("%d cases, %d failures\n", GOLDEN_N_CASES, failures);
  return failures ? 1 : 0;
}
"""

_MAKEFILE = """# Makefile of the exported biped library (generated by `workbench export`).
#   make          libbiped.a, libbiped.so, example, test_golden
#   make test     run the golden test;  make run-example
# Override CC, CFLAGS or WARN on the command line (make WARN= to drop -Werror).
CFLAGS ?= -std=c99 -O3
WARN ?= -Wall -Wextra -Werror
LDLIBS = -lm
AR ?= ar

all: libbiped.a libbiped.so example test_golden

biped.o: biped.c biped.h
\t$(CC) $(CFLAGS) $(WARN) -fPIC -c biped.c -o $@

libbiped.a: biped.o
\t$(AR) rcs $@ biped.o

libbiped.so: biped.o
\t$(CC) $(CFLAGS) $(WARN) -shared -o $@ biped.o $(LDLIBS)

example: example.c biped.h libbiped.a
\t$(CC) $(CFLAGS) $(WARN) -o $@ example.c libbiped.a $(LDLIBS)

test_golden: test_golden.c golden_data.h biped.h libbiped.a
\t$(CC) $(CFLAGS) $(WARN) -o $@ test_golden.c libbiped.a $(LDLIBS)

test: test_golden
\t./test_golden

run-example: example
\t./example

clean:
\trm -f biped.o libbiped.a libbiped.so example test_golden

.PHONY: all test run-example clean
"""

_CMAKE = """# CMake build of the exported biped library (generated by `workbench export`).
#   cmake -S . -B build && cmake --build build && (cd build && ctest --output-on-failure)
cmake_minimum_required(VERSION 3.13)
project(biped C)
set(CMAKE_C_STANDARD 99)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_C_EXTENSIONS OFF)
if(CMAKE_C_COMPILER_ID MATCHES "GNU|Clang")
  add_compile_options(-Wall -Wextra)
endif()
add_library(biped biped.c)
target_include_directories(biped PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
find_library(MATH_LIBRARY m)
if(MATH_LIBRARY)
  target_link_libraries(biped PUBLIC ${MATH_LIBRARY})
endif()
add_executable(biped_example example.c)
target_link_libraries(biped_example biped)
add_executable(biped_test_golden test_golden.c)
target_link_libraries(biped_test_golden biped)
enable_testing()
add_test(NAME golden COMMAND biped_test_golden)
add_test(NAME example COMMAND biped_example)
"""


def _golden(fns, originals, symbols, gait, gains_vec, cases, seed) -> tuple[str, int]:
    rng = np.random.default_rng(seed)
    parts = ["/* golden_data.h: inputs and outputs of the Python Functions (CasADi's SX interpreter) at random",
             f" * states around the reference gait (seed {seed}). Generated by `workbench export`. */",
             "#ifndef BIPED_GOLDEN_DATA_H", "#define BIPED_GOLDEN_DATA_H", "",
             f"#define BIPED_GOLDEN_RTOL {GOLDEN_RTOL!r}", "",
             "typedef int (*golden_eval_t)(const casadi_real**, casadi_real**, casadi_int*, casadi_real*, int);",
             "typedef int (*golden_work_t)(casadi_int*, casadi_int*, casadi_int*, casadi_int*);",
             "struct golden_case {", "  const char* name;", "  int index;", "  golden_eval_t eval;",
             "  golden_work_t work;", "  int n_in, n_out;", "  const int* in_sizes;", "  const int* out_sizes;",
             "  const casadi_real* in;", "  const casadi_real* out;", "};", ""]
    table = []
    max_out = 1
    for f in fns:
        name = f.name()
        ref = originals[name]
        sym = symbols[name]
        in_sizes = [f.nnz_in(i) for i in range(f.n_in())]
        out_sizes = [f.nnz_out(i) for i in range(f.n_out())]
        max_out = max(max_out, sum(out_sizes))
        parts.append(f"static const int {sym}_in_sizes[] = {{{', '.join(map(str, in_sizes))}}};")
        parts.append(f"static const int {sym}_out_sizes[] = {{{', '.join(map(str, out_sizes))}}};")
        for c in range(cases):
            ins = _golden_inputs(f, gait, gains_vec, rng)
            outs = ref.call(ins)
            flat_out = np.concatenate([np.array(ca.densify(ca.DM(o)), dtype=float).ravel(order="F") for o in outs])
            if not np.all(np.isfinite(flat_out)):
                raise CompileError(f"golden outputs of `{name}` are not finite at case {c}; inputs {ins}")
            parts.append(f"static const casadi_real {sym}_in_{c}[] = {_c_array(np.concatenate(ins))};")
            parts.append(f"static const casadi_real {sym}_out_{c}[] = {_c_array(flat_out)};")
            table.append(f"  {{\"{sym}\", {c}, {sym}, {sym}_work, {f.n_in()}, {f.n_out()}, {sym}_in_sizes, "
                         f"{sym}_out_sizes, {sym}_in_{c}, {sym}_out_{c}}}")
    parts += ["", f"#define GOLDEN_N_CASES {len(table)}", f"#define GOLDEN_MAX_OUT {max_out}",
              "static const struct golden_case GOLDEN[GOLDEN_N_CASES] = {", ",\n".join(table), "};", "",
              "#endif", ""]
    return "\n".join(parts), len(table)


def _load_gains(gains) -> SurfaceGains:
    if gains is None:
        return SurfaceGains.paper()
    if isinstance(gains, SurfaceGains):
        return gains
    if isinstance(gains, dict):
        return SurfaceGains.from_dict(gains)
    if isinstance(gains, (str, os.PathLike)):
        return SurfaceGains.load(gains)
    return SurfaceGains.from_vector(gains)


def export_c(out_dir, gains=None, *, biped: BipedParams | None = None, gait: GaitParams | None = None,
             golden_cases: int = 3, seed: int = 0, stability: bool = True, overwrite: bool = True) -> ExportResult:
    """Write the self-contained C library into ``out_dir`` (see the module docstring).

    ``gains``: None (the paper's), a ``SurfaceGains``, its ``to_dict()`` dict, a path to that dict as JSON, or the
    21-vector; it sets ``BIPED_GAINS_DEFAULT`` and the golden vectors' gains, never the generated functions.
    ``golden_cases`` random states per function (seeded by ``seed``) go into ``golden_data.h``. The files are
    published into ``out_dir`` as one set (``fileio.staged_folder``); ``overwrite=False`` refuses a non-empty folder.
    """
    if int(golden_cases) < 1:
        raise ValueError(f"`golden_cases`={golden_cases} must be >= 1")
    surface = _load_gains(gains)
    gains_vec = surface.as_vector()
    biped = biped or BipedParams.paper()
    gait_params = gait or GaitParams.paper()
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise FileExistsError(f"`out_dir`={str(out)!r} exists and is not a folder")
    if out.is_dir() and any(out.iterdir()) and not overwrite:
        raise FileExistsError(f"`out_dir`={str(out)!r} is not empty; pass overwrite=True to replace the export")

    fns, notes = export_functions(biped, gait_params, stability=stability)
    originals = {f.name(): f for f in fns}
    src, _casadi_header, symbols = generate_source(fns, _LIB, _PREFIX)
    work = {f.name(): {"sz_arg": int(f.sz_arg()), "sz_res": int(f.sz_res()), "sz_iw": int(f.sz_iw()),
                       "sz_w": int(f.sz_w())} for f in fns}
    doc, guard = _header(fns, symbols, work, gains_vec, biped, gait_params, notes)
    header = doc + "\n" + _casadi_header + f"\n#endif /* {guard} */\n"
    gait_obj = Gait(gait_params, biped)
    golden, n_cases = _golden(fns, originals, symbols, gait_obj, gains_vec, int(golden_cases), seed)
    manifest = {
        "workbench": __version__, "casadi": ca.__version__, "prefix": _PREFIX,
        "functions": {f.name(): {"symbol": symbols[f.name()], "doc": _FN_DOC.get(f.name(), ""),
                                 "inputs": {n: list(f.size_in(i)) for i, n in enumerate(f.name_in())},
                                 "outputs": {n: list(f.size_out(i)) for i, n in enumerate(f.name_out())},
                                 "work": work[f.name()]} for f in fns},
        "gains": surface.to_dict(), "biped": to_dict(biped), "gait": to_dict(gait_params),
        "golden": {"cases_per_function": int(golden_cases), "seed": seed, "rtol": GOLDEN_RTOL},
        "notes": list(notes),
    }
    files = {
        f"{_LIB}.c": src,
        f"{_LIB}.h": header,
        "golden_data.h": golden,
        "example.c": _EXAMPLE,
        "test_golden.c": _TEST,
        "Makefile": _MAKEFILE,
        "CMakeLists.txt": _CMAKE,
        "export.json": json.dumps(manifest, indent=1) + "\n",
    }
    with staged_folder(out) as stage:
        for fname, text in files.items():
            (stage / fname).write_text(text)
    return ExportResult(out_dir=out, files=tuple(files), functions=symbols, work=work, golden_cases=n_cases,
                        stability=any(n.startswith("A_") for n in symbols), notes=notes)


def build_export(out_dir, targets=("test", "run-example"), make: str | None = None, env: dict | None = None,
                 timeout: float = 600) -> subprocess.CompletedProcess:
    """Run ``make`` in an export folder (default: build, run the golden test and the example).

    This function writes no file itself; make writes its targets in place (and removes a half-written one when it is
    interrupted, though not after SIGKILL). Raises ``CompileError`` with make's output if make is missing or a target
    fails.
    """
    make = make or shutil.which("make")
    if not make:
        raise CompileError("`make` was not found on PATH; build the export with CMake or by hand (see Makefile)")
    proc = subprocess.run([make, "-C", str(out_dir), *targets], capture_output=True, text=True, timeout=timeout,
                          env=env)
    if proc.returncode != 0:
        raise CompileError(f"make {' '.join(targets)} in {out_dir} failed ({proc.returncode}):\n"
                           f"{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}")
    return proc


#: Upper bound of ``workbench export --golden-cases``: golden_data.h grows ~13 kB and ~5 ms per case (1000 cases:
#: ~13 MB, ~5 s to write, slow to compile); beyond it the command refuses up front instead of running without bound.
GOLDEN_CASES_MAX = 1000


def _run_cli(args: argparse.Namespace) -> int:
    """Inputs, destination and (with --check) make are checked before the work; the files are staged and published
    into --out as one set (fileio.staged_folder), so an interrupted export leaves the previous one complete."""
    import sys

    from .cli import EXIT_FAILED, EXIT_OK
    from .fileio import check_writable_dir

    gains = _load_gains(args.gains)
    if args.check and not shutil.which("make"):
        raise CompileError("--check: `make` was not found on PATH")
    out = check_writable_dir(args.out)
    result = export_c(out, gains=gains, golden_cases=args.golden_cases, seed=args.seed,
                      stability=not args.no_stability)
    print(result.summary())
    if args.check:
        try:
            proc = build_export(out)
        except CompileError as exc:
            print(f"workbench: the export does not build or fails its golden test: {exc}", file=sys.stderr)
            return EXIT_FAILED
        verdict = [line for line in proc.stdout.splitlines() if "failures" in line]
        print(verdict[-1] if verdict else "built")
    return EXIT_OK


def add_cli(subparsers) -> None:
    """Register ``workbench export``."""
    from .cli import bounded_int

    p = subparsers.add_parser(
        "export", help="write the model and controller as a self-contained C library",
        description="Write the biped model, the sliding-mode controller (gains as runtime parameters), the "
                    "reference gait and the stability quantities as C code with a header, Makefile, CMakeLists.txt, "
                    "example and golden test, into the folder --out (published as one set, MANIFEST.json last). "
                    "Exit 0 on success, 3 if --check finds the build or golden test failing, 2 on a usage error.")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="output folder (created; existing export files are replaced, other files kept)")
    p.add_argument("--gains", default=None, help="JSON file of SurfaceGains.to_dict() (default: the paper's gains)")
    p.add_argument("--golden-cases", type=bounded_int(1, GOLDEN_CASES_MAX), default=3,
                   help=f"random golden test states per function, 1..{GOLDEN_CASES_MAX} (default 3)")
    p.add_argument("--seed", type=int, default=0, help="seed of the golden test states")
    p.add_argument("--no-stability", action="store_true", help="leave out A(t) and the Hurwitz quantities")
    p.add_argument("--check", action="store_true", help="build with make and run the golden test and example")
    p.set_defaults(func=_run_cli)
