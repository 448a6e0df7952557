"""The text of the C export's files around the generated code: the header's documentation, example, build files.

``workbench.export.library.export_c`` writes them; ``biped.c`` and casadi's declarations come from
``workbench.codegen.csource.generate_source``, the golden test from ``workbench.export.golden``.
"""

from __future__ import annotations

import json

import casadi as ca
import numpy as np

from workbench._version import __version__
from workbench.core.layout import GAINS, PLANT
from workbench.model.params import BipedParams, GaitParams, to_dict

__all__ = ["LIB", "PREFIX", "FUNCTION_DOCS", "EXAMPLE_C", "MAKEFILE", "CMAKELISTS", "header_text", "c_array"]

#: The library's name: ``biped.c``, ``biped.h``, ``libbiped.a``; the templates are written for it.
LIB = "biped"
#: Prefix of every exported C symbol (``biped_mass_matrix``, ...).
PREFIX = f"{LIB}_"

#: what each input and output is (the header's comments), by its name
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
    "ddq0": "measured torso acceleration (rad/s^2, e.g. an IMU's), read by eq 26 (--torso-acceleration measured)",
    "s": "sliding variables (4)", "u": "commanded actuated accelerations (4)", "k": "switching gains k (4)",
    "det_M": "det M of eq 31 (keep away from 0)",
    "xdot": "state derivative [dq, ddq]", "foot": "swing foot [x, y, vx, vy]",
    "height": "swing-foot height (m)", "ahead": "swing-foot x ahead of the stance foot (m)",
    "descent": "swing-foot vertical velocity (m/s)",
    "plant": "the simulated plant's parameters (BIPED_N_PLANT, see BIPED_PLANT_*; e.g. BIPED_PLANT_DEFAULT)",
    "model": "the controller's model's parameters (BIPED_N_PLANT, same layout as plant)",
    "A": "A(t): Jacobian of the 6-state sliding-phase field (6x6)",
    "b": "characteristic polynomial b6..b0 of A (monic)", "h": "Hurwitz quantities h1..h13",
}

#: what each block of the gain vector is (the export's header comments)
_GAIN_DOC = {"lam_a": "diagonal of lambda_a (1/s, > 0)", "lam0": "torso position weights (1/s)",
             "alpha0": "torso velocity weights (-)", "eta": "reaching rates (1/s^2, > 0)",
             "phi": "boundary layers (1/s, > 0)", "F0": "bound on the torso's model error (N m, >= 0)"}
#: what each entry of the plant vector is (``layout.PLANT``; the header's comments)
_PLANT_DOC = {"m_torso": "torso mass (kg)", "m_femur": "femur mass (kg)", "m_tibia": "tibia mass (kg)",
              "com_torso": "torso centre of mass from the hip (m)",
              "com_femur": "femur centre of mass from the hip (m)",
              "com_tibia": "tibia centre of mass from the knee (m)",
              "inertia_torso": "torso inertia about its OWN centre of mass (kg m^2)",
              "inertia_femur": "femur inertia about its own centre of mass (kg m^2)",
              "inertia_tibia": "tibia inertia about its own centre of mass (kg m^2)",
              "len_torso": "torso length (m)", "len_femur": "femur length (m)", "len_tibia": "tibia length (m)",
              "gravity": "gravitational acceleration (m/s^2)"}
#: One line on each exported function (the header's comments and ``export.json``'s "doc").
FUNCTION_DOCS = {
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
    "sliding_mode_law": "One control step: the sliding-mode law of eqs 27-34 (includes the reference gait); with "
                        "BIPED_TORSO_ACCELERATION_MEASURED, eq 26 reads the measured torso acceleration ddq0.",
    "closed_loop": "Closed-loop right-hand side of a plant under the controller built on the model (each its own "
                   "parameter vector: equal vectors for plant = model), for on-board simulation.",
    "guard": "Touchdown guard: height crosses 0 going down while ahead > 0.",
    "A_reference": "A(t) at x = 0 along the reference (paper section 5), the plant equal to the model.",
    "A_state": "A at the error state of a measured (q, dq).",
    "hurwitz_reference": "Characteristic polynomial of A(t) and the 13 Hurwitz quantities (Routh first rows).",
}


def c_array(values) -> str:
    """A C initializer of ``values`` (flattened column-major), four numbers a line, each exact (``repr``).

    Parameters
    ----------
    values : array_like
        Numbers.

    Returns
    -------
    str
        ``{0}`` for none, else ``{`` and the values on indented lines, then ``}``.

    Examples
    --------
    >>> print(c_array([1, 0.5]))
    {
      1.0, 0.5
    }
    """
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


def header_text(fns, symbols: dict, work: dict, gains_vec, biped: BipedParams, gait: GaitParams,
                notes, torso_acceleration: str = "model") -> tuple[str, str]:
    """The documentation part of ``biped.h``: conventions, parameters, gain and plant offsets, every function's I/O.

    Parameters
    ----------
    fns : sequence of casadi.Function
        The exported Functions (dense outputs).
    symbols : dict
        Function name -> C symbol.
    work : dict
        Function name -> {"sz_arg", "sz_res", "sz_iw", "sz_w"}.
    gains_vec : array_like
        (21,) the gains of ``BIPED_GAINS_DEFAULT``.
    biped : BipedParams
        The export's robot: ``BIPED_PLANT_DEFAULT`` (its ``as_vector()``) and the leg lengths of the gait.
    gait : GaitParams
        The reference gait, constants of the generated code (recorded in the comment).
    notes : sequence of str
        Notes on what was left out.
    torso_acceleration : {"model", "measured"}, optional
        The controller's variant (``BIPED_TORSO_ACCELERATION_MEASURED``).

    Returns
    -------
    text : str
        The header's opening comment, include guard opening and macros; casadi's declarations follow it.
    guard : str
        The include guard's macro, for the closing ``#endif``.
    """
    guard = "BIPED_EXPORT_H"
    P = LIB.upper()
    lines = [
        f"/* {LIB}.h: the five-link biped, its sliding-mode controller and its stability quantities, in C.",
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
        " * Run-time parameters: the plant's and the controller's model's numbers are inputs, not constants: the",
        " * dynamics, kinematics, impact, relabel and guard functions take the plant's BIPED_N_PLANT-vector `plant`",
        " * last, biped_sliding_mode_law (and A_reference, A_state, hurwitz_reference) the controller's model's",
        " * `model`, biped_closed_loop both (plant, then model: a plant other than the controller's model). The",
        " * layout is BIPED_PLANT_* below, with CENTRAL inertias; BIPED_PLANT_DEFAULT is the robot of this export.",
        " * The gains are inputs too (BIPED_GAINS_DEFAULT: the gain set of this export).",
        " *",
        " * Constants of the generated code: the reference gait (biped_reference and the gait inside the law and the",
        " * closed loop) is part of the controller's design, so its numbers stay fixed, including the leg lengths",
        " * its inverse kinematics used (len_femur, len_tibia of the robot below): a plant or model with other leg",
        " * lengths is tracked along this same reference, whose swing foot then does not meet the ground exactly at T.",
        f" *   gait:  {json.dumps(to_dict(gait))}",
        f" *   robot: {json.dumps(to_dict(biped))}",
        f" *   (inertias about the {'proximal joint' if biped.inertia_about == 'proximal' else 'centre of mass'};"
        " BIPED_PLANT_DEFAULT is this robot with central inertias)",
    ]
    for note in notes:
        lines.append(f" * Note: {note}")
    lines += [" */", f"#ifndef {guard}", f"#define {guard}", "",
              "/* 1: eq 26 of biped_sliding_mode_law reads the MEASURED torso acceleration ddq0 (its fifth input, e.g.",
              " * an IMU's); biped_closed_loop then solves plant and law together. 0: eq 25's model prediction. */",
              f"#define {P}_TORSO_ACCELERATION_MEASURED {int(torso_acceleration == 'measured')}", "",
              "/* ---- gains: a runtime parameter vector of every controller function ---- */",
              f"#define {P}_N_GAINS {GAINS.size}"]
    lines += [f"#define {P}_GAIN_{n.upper()} {GAINS.offset(n)}  /* {n}[{GAINS.width(n)}], {_GAIN_DOC[n]} */"
              for n in GAINS.names]
    lines += ["/* The gain set this export was made with (an initializer: copy it into your own array). */",
              f"#define {P}_GAINS_DEFAULT {c_array(gains_vec).replace(chr(10), ' ')}",
              "",
              "/* ---- plant and model: the robot's parameters, a runtime vector (plant: the robot simulated or",
              " * driven; model: the controller's). Inertias are about each link's own centre of mass. ---- */",
              f"#define {P}_N_PLANT {PLANT.size}"]
    lines += [f"#define {P}_PLANT_{n.upper()} {PLANT.offset(n)}  /* {n}: {_PLANT_DOC[n]} */" for n in PLANT.names]
    lines += ["/* The robot this export was made with (Table I unless export_c was given biped=), in the order",
              f" * {', '.join(PLANT.names)}. */",
              f"#define {P}_PLANT_DEFAULT {c_array(biped.as_vector()).replace(chr(10), ' ')}",
              ""]
    for key in ("sz_arg", "sz_res", "sz_iw", "sz_w"):
        lines.append(f"#define {P}_{key.upper()}_MAX {max(w[key] for w in work.values())}")
    lines.append("")
    for f in fns:
        name = f.name()
        sym = symbols[name]
        lines.append(f"/* {sym}: {FUNCTION_DOCS.get(name, '')}")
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


#: ``example.c``: one control step with the exported library, with static work arrays (no allocation).
EXAMPLE_C = r"""/* example.c: one control step with the exported library (generated by `workbench export`).
 * Reads the reference at t, perturbs it as a "measured" state, computes the sliding-mode torques on the
 * controller's model and the resulting accelerations of the plant (both the export's robot here: put a robot's
 * identified numbers in plant, the controller's belief in model). Work arrays are static: no allocation. */
#include <math.h>
#include <stdio.h>
#include "biped.h"

static const casadi_real* arg[BIPED_SZ_ARG_MAX + 1];
static casadi_real* res[BIPED_SZ_RES_MAX + 1];
static casadi_int iw[BIPED_SZ_IW_MAX + 1];
static casadi_real w[BIPED_SZ_W_MAX + 1];

int main(void) {
  const casadi_real gains[BIPED_N_GAINS] = BIPED_GAINS_DEFAULT;
  const casadi_real plant[BIPED_N_PLANT] = BIPED_PLANT_DEFAULT;
  const casadi_real model[BIPED_N_PLANT] = BIPED_PLANT_DEFAULT;
  const casadi_real t = 0.1, couple = 0.0;
  casadi_real q_d[5], dq_d[5], ddq_d[5], q[5], dq[5];
  casadi_real tau[4], s[4], u[4], k[4], det_M, ddq[5];
  int i, bad = 0;

  arg[0] = &t;
  res[0] = q_d; res[1] = dq_d; res[2] = ddq_d;
  if (biped_reference(arg, res, iw, w, 0)) return 1;
  for (i = 0; i < 5; ++i) { q[i] = q_d[i] + 0.01; dq[i] = dq_d[i] - 0.1; }

  arg[0] = &t; arg[1] = q; arg[2] = dq; arg[3] = gains;
#if BIPED_TORSO_ACCELERATION_MEASURED
  /* the torso's measured acceleration (rad/s^2): on a robot, the IMU's reading at this instant */
  const casadi_real ddq0_measured = ddq_d[4];
  arg[4] = &ddq0_measured;
  arg[5] = model;
#else
  arg[4] = model;
#endif
  res[0] = tau; res[1] = s; res[2] = u; res[3] = k; res[4] = &det_M;
  if (biped_sliding_mode_law(arg, res, iw, w, 0)) return 1;

  arg[0] = q; arg[1] = dq; arg[2] = tau; arg[3] = &couple; arg[4] = plant;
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

#: ``Makefile``: ``make`` builds libbiped.a, libbiped.so, example and test_golden; ``make test`` runs the check.
MAKEFILE = """# Makefile of the exported biped library (generated by `workbench export`).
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

#: ``CMakeLists.txt``: the same build with CMake (``ctest`` runs the golden test and the example).
CMAKELISTS = """# CMake build of the exported biped library (generated by `workbench export`).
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
