"""The C export's golden test: vectors computed by the Python Functions, and the C program that checks against them.

``workbench.export.library.export_c`` writes ``golden_data.h`` (:func:`golden_data`) and ``test_golden.c``
(``TEST_GOLDEN_C``); ``make test`` in the export folder builds and runs the check.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from workbench.codegen.cache import CompileError
from workbench.core.errors import ParameterError
from workbench.export.files import c_array
from workbench.model.gait import Gait
from workbench.model.params import BipedParams

__all__ = ["GOLDEN_RTOL", "PLANT_SPREAD", "TEST_GOLDEN_C", "golden_data", "perturbed_plant"]

#: Relative tolerance of the C golden test (scaled by each output's largest entry).
GOLDEN_RTOL = 1e-12
#: The golden cases' plant and model vectors: each entry of the export's robot scaled by a factor in 1 +- this.
PLANT_SPREAD = 0.2
_PLANT_DRAWS = 1000


def perturbed_plant(nominal, rng, spread: float = PLANT_SPREAD) -> np.ndarray:
    """A plausible robot near ``nominal``: each entry scaled by an independent factor uniform in [1 - spread,
    1 + spread].

    A draw that ``BipedParams.from_vector`` refuses (a centre of mass beyond its link) is drawn again, so the
    result is a valid robot from the uniform distribution over the valid factors. With Table I and the default
    spread every draw is valid: the largest centre-of-mass distance over the shortest length is
    1.2 * 0.27 / (0.8 * 0.41) = 0.99 (the femur).

    Parameters
    ----------
    nominal : array_like
        (13,) a robot's ``BipedParams.as_vector()`` (``layout.PLANT``).
    rng : numpy.random.Generator
        The draws' source.
    spread : float
        Half-width of the factors' interval, in [0, 1).

    Returns
    -------
    numpy.ndarray
        (13,) the perturbed vector, accepted by ``BipedParams.from_vector``.

    Raises
    ------
    ParameterError
        ``spread`` out of [0, 1), ``nominal`` not a valid robot, or no valid draw in 1000.
    """
    if not 0.0 <= spread < 1.0:
        raise ParameterError(f"`spread`={spread} must be in [0, 1)")
    nominal = np.asarray(nominal, dtype=float).ravel()
    BipedParams.from_vector(nominal)
    for _ in range(_PLANT_DRAWS):
        v = nominal * rng.uniform(1.0 - spread, 1.0 + spread, nominal.size)
        try:
            BipedParams.from_vector(v)
        except ParameterError:
            continue
        return v
    raise ParameterError(f"no valid robot in {_PLANT_DRAWS} draws of factors within 1 +- `spread`={spread} of "
                         f"`nominal`={nominal.tolist()}; lower the spread")


def _inputs(fn: ca.Function, gait: Gait, gains: np.ndarray, plants: dict, rng) -> list[np.ndarray]:
    T = gait.step_time
    t = rng.uniform(0.0, T)
    q_d, dq_d, _ = (np.array(v, dtype=float).ravel() for v in gait.reference(t))
    q = q_d + rng.uniform(-0.05, 0.05, 5)
    dq = dq_d + rng.normal(0.0, 0.3, 5)
    values = {"t": np.array([t]), "q": q, "dq": dq, "x": np.concatenate([q, dq]), "gains": gains,
              "tau": rng.normal(0.0, 50.0, 4), "torso_couple": np.array([rng.normal(0.0, 100.0)]),
              "ddq": rng.normal(0.0, 5.0, 5), "point": rng.uniform(-0.5, 0.5, 2),
              "ddq0": np.array([rng.normal(0.0, 5.0)]), **plants}
    out = []
    for i, name in enumerate(fn.name_in()):
        n = fn.nnz_in(i)
        v = values.get(name)
        if v is None or v.size != n:
            v = rng.uniform(-0.5, 0.5, n)
        out.append(np.asarray(v, dtype=float))
    return out


def golden_data(fns, symbols: dict, gait: Gait, gains_vec, cases: int, seed: int,
                plant_vec=None) -> tuple[str, int]:
    """``golden_data.h``: inputs and outputs of each Function at ``cases`` random states around the reference gait.

    Inputs named ``plant`` and ``model`` (the run-time robot parameters) get ``plant_vec`` in each Function's case 0
    and independent :func:`perturbed_plant` draws (each entry scaled within 1 +- ``PLANT_SPREAD``) in the others, so
    the check covers robots other than the export's, and a plant other than the controller's model.

    The outputs are CasADi's SX interpreter's; ``test_golden.c`` (``TEST_GOLDEN_C``) compares the C functions with
    them to ``GOLDEN_RTOL``, relative to each output's largest entry.

    Parameters
    ----------
    fns : sequence of casadi.Function
        The exported Functions (dense outputs).
    symbols : dict
        Function name -> C symbol.
    gait : Gait
        The reference the states are drawn around (t uniform in the step, q within 0.05 rad, dq sd 0.3 rad/s).
    gains_vec : array_like
        (21,) the gains given to every ``gains`` input.
    cases : int
        Random states per function.
    seed : int
        Seed of the states.
    plant_vec : array_like, optional
        (13,) the export's robot (``BipedParams.as_vector()``); default Table I.

    Returns
    -------
    text : str
        The header's text.
    n_cases : int
        Golden cases in all (functions times ``cases``).
    """
    rng = np.random.default_rng(seed)
    nominal = BipedParams.paper().as_vector() if plant_vec is None else np.asarray(plant_vec, dtype=float).ravel()
    parts = ["/* golden_data.h: inputs and outputs of the Python Functions (CasADi's SX interpreter) at random",
             f" * states around the reference gait (seed {seed}); case 0 of each function at the export's robot, the",
             f" * others at robots (plant, model) with each parameter scaled within 1 +- {PLANT_SPREAD}. Generated by",
             " * `workbench export`. */",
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
        sym = symbols[name]
        in_sizes = [f.nnz_in(i) for i in range(f.n_in())]
        out_sizes = [f.nnz_out(i) for i in range(f.n_out())]
        max_out = max(max_out, sum(out_sizes))
        parts.append(f"static const int {sym}_in_sizes[] = {{{', '.join(map(str, in_sizes))}}};")
        parts.append(f"static const int {sym}_out_sizes[] = {{{', '.join(map(str, out_sizes))}}};")
        for c in range(cases):
            plants = {n: nominal if c == 0 else perturbed_plant(nominal, rng) for n in ("plant", "model")}
            ins = _inputs(f, gait, gains_vec, plants, rng)
            outs = f.call(ins)
            flat_out = np.concatenate([np.array(ca.densify(ca.DM(o)), dtype=float).ravel(order="F") for o in outs])
            if not np.all(np.isfinite(flat_out)):
                raise CompileError(f"golden outputs of `{name}` are not finite at case {c}; inputs {ins}")
            parts.append(f"static const casadi_real {sym}_in_{c}[] = {c_array(np.concatenate(ins))};")
            parts.append(f"static const casadi_real {sym}_out_{c}[] = {c_array(flat_out)};")
            table.append(f"  {{\"{sym}\", {c}, {sym}, {sym}_work, {f.n_in()}, {f.n_out()}, {sym}_in_sizes, "
                         f"{sym}_out_sizes, {sym}_in_{c}, {sym}_out_{c}}}")
    parts += ["", f"#define GOLDEN_N_CASES {len(table)}", f"#define GOLDEN_MAX_OUT {max_out}",
              "static const struct golden_case GOLDEN[GOLDEN_N_CASES] = {", ",\n".join(table), "};", "",
              "#endif", ""]
    return "\n".join(parts), len(table)


#: ``test_golden.c``: runs every golden case; exits 1 if an output differs by more than ``BIPED_GOLDEN_RTOL``.
TEST_GOLDEN_C = (
    r"""/* test_golden.c: the exported functions against golden vectors from the Python Functions (generated by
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
)
