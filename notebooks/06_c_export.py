# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 06 The controller as a C library
#
# The model, the reference gait and the sliding-mode law are `casadi.Function` objects;
# `workbench.export.library.export_c`
# generates them as one self-contained C99 library (no CasADi, no malloc, only `<math.h>`) with a header, a
# Makefile, an example program and a golden test. This notebook exports it into a temporary folder, builds it with
# make, runs the example and the golden test (C against vectors computed in Python), calls the library from Python
# through ctypes, and compares the C controller with the CasADi one on the states of a real walk.
#
# Run it in Jupyter (`pip install -e '.[notebooks]'`, open this `.py` file as a notebook with jupytext), or headless:
# `workbench notebooks 06_c_export --out /tmp/nb` (figures into `/tmp/nb`). It needs a C compiler and make; without
# them it says so and only shows the CasADi side. `WORKBENCH_SHORT=1` (as the tests run it) builds at -O1 with
# fewer golden cases and comparison states. The same export from the shell: `workbench export --out DIR --check`.

# %%
# %matplotlib inline
import ctypes
import re
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import casadi as ca
import numpy as np

from workbench import plots
from workbench.codegen import cache as codegen
from workbench.export.library import GOLDEN_RTOL, build_export, export_c, export_functions
from workbench.model.control import SurfaceGains
from workbench.model.params import BipedParams, GaitParams
from workbench.report.notebooks import figure_path, short_mode
from workbench.walk.walker import Walker

SHORT = short_mode()
GOLDEN_CASES = 2 if SHORT else 20  # random states per function in golden_data.h
CFLAGS = "-std=c99 -O1" if SHORT else "-std=c99 -O3"  # -O3 is the Makefile's default (slower to compile)
SAMPLES = 5 if SHORT else 200  # random states of the ctypes comparison
CC, MAKE = codegen.find_compiler(), shutil.which("make")
CAN_BUILD = CC is not None and MAKE is not None
print(f"short mode: {SHORT}; C compiler: {CC or 'NOT FOUND'}; make: {MAKE or 'NOT FOUND'}")
if not CAN_BUILD:
    print("No C compiler or no make: the export is written, but nothing is built or run from C; the notebook "
          "shows the CasADi side only. Install gcc (or clang) and make to run the C cells.")
work = Path(tempfile.mkdtemp(prefix="biped_export_"))
out = work / "export"


def show(fig, name):
    """Save ``fig`` as ``name`` where the notebook run collects figures, and return it to display."""
    plots.save_figure(fig, figure_path(name))
    return fig


# %% [markdown]
# ## Export
#
# `export_c(out_dir, gains)` writes the files as one set (staged, then published with `MANIFEST.json`). The robot's
# parameters are run-time inputs: the plant's 13-vector `plant` (the dynamics, kinematics, impact, guard) and the
# controller's model's `model` (the law), both `BipedParams.as_vector()` (the header's `BIPED_PLANT_DEFAULT` is Table
# I's); only the reference gait is a constant of the generated code. The gains are run-time too: every controller
# function takes the packed 21-vector [lam_a (4), lam0 (4), alpha0 (4), eta (4), phi (4), F0], and the `gains`
# argument only sets the header's `BIPED_GAINS_DEFAULT` and the golden vectors. Here the paper's gains with the push
# bound F0 = 1500 N m, so the robustness gain k of eq 34 is not trivially eta.

# %%
gains = SurfaceGains.paper(F0=1500.0)
t0 = time.perf_counter()
export = export_c(out, gains, golden_cases=GOLDEN_CASES)
print(f"export_c: {time.perf_counter() - t0:.1f} s")
print(export.report())
for name in export.files:
    print(f"  {name:16} {(out / name).stat().st_size / 1024:8.1f} kB")

# %% [markdown]
# Each function has the CasADi calling convention: `int biped_<name>(const casadi_real** arg, casadi_real** res,
# casadi_int* iw, casadi_real* w, int mem)` returning 0 on success, the caller providing pointer arrays and work
# arrays of the sizes the header states. The controller's entry in `biped.h`:

# %%
header = (out / "biped.h").read_text()
start = header.index("/* biped_sliding_mode_law:")
print(header[start:header.index("*/", start) + 2])
print("\n".join(line for line in header.splitlines() if line.startswith("#define biped_sliding_mode_law_SZ")))
print("\n".join(line for line in header.splitlines() if "#define BIPED_GAINS_DEFAULT" in line)[:300])
print("\n".join(line for line in header.splitlines() if "#define BIPED_PLANT_DEFAULT" in line)[:300])

# %% [markdown]
# ## Build with make, run the golden test and the example
#
# `build_export(out_dir, targets)` runs make there: `libbiped.a` and `libbiped.so` from the generated `biped.c`
# (compiled with -Wall -Wextra -Werror), then `test_golden` (every exported function against the vectors Python
# computed, relative tolerance `GOLDEN_RTOL`) and `example` (one control step at t = 0.1 s from a perturbed
# reference state: the torques of eq 26, then the model's accelerations), both linked to the static library.

# %%
if CAN_BUILD:
    t0 = time.perf_counter()
    proc = build_export(out, targets=(f"CFLAGS={CFLAGS}", "all", "test", "run-example"))
    print(f"make ({CFLAGS}): {time.perf_counter() - t0:.1f} s; golden rtol {GOLDEN_RTOL:g}")
    lines = proc.stdout.splitlines()
    print("\n".join(line for line in lines if "biped.c" in line or "-shared" in line))
    print("...\n" + "\n".join(line for line in lines if "failures" in line))
    print(sorted(p.name for p in out.iterdir() if p.suffix in (".a", ".so") or p.name in ("example", "test_golden")))
else:
    print("skipped: no C compiler or make")

# %% [markdown]
# The example program, run again here as any C program would be, and the same control step in Python: the
# reference at t = 0.1 s, the measured state q_d + 0.01 rad, dq_d - 0.1 rad/s, the law (`Controller.law`, exported
# as `sliding_mode_law`) and the forward dynamics. The example prints 6 decimals; they agree to that.

# %%
fns = {f.name(): f for f in export_functions()[0]}  # the very Functions export_c generated, dense outputs
robot = BipedParams.paper().as_vector()  # the plant and the controller's model: Table I, as the example's
t_ex = 0.1
q_d, dq_d, _ = (np.array(v).ravel() for v in fns["reference"](t_ex))
q_m, dq_m = q_d + 0.01, dq_d - 0.1
law = fns["sliding_mode_law"](t=t_ex, q=q_m, dq=dq_m, gains=gains.as_vector(), model=robot)
ddq = np.array(fns["forward_dynamics"](q=q_m, dq=dq_m, tau=law["tau"], torso_couple=0.0, plant=robot)["ddq"]).ravel()
python_values = np.r_[np.array(law["tau"]).ravel(), np.array(law["s"]).ravel(), ddq, float(law["det_M"])]
if CAN_BUILD:
    run = subprocess.run([str(out / "example")], capture_output=True, text=True, check=True)
    print(run.stdout)
    numbers = [float(x) for x in re.findall(r"=\s*(-?[\d.]+(?:e[-+]?\d+)?)", run.stdout)]
    tau_s = np.array(numbers[1:9]).reshape(4, 2)  # tau_i, s_i pairs
    c_values = np.r_[tau_s[:, 0], tau_s[:, 1], numbers[9:14]]
    print(f"example (C) vs Python: tau, s, ddq max |difference| = {np.abs(c_values - python_values[:-1]).max():.1e} "
          f"(printed with 6 decimals); det M {numbers[14]} vs {python_values[-1]:.10g} (printed with %g)")
else:
    print("Python only:", np.round(python_values, 6))

# %% [markdown]
# ## Call the library from Python (ctypes)
#
# `libbiped.so` is a plain shared library: `ctypes.CDLL` loads it, and a call needs the pointer arrays `arg` and
# `res` (one pointer per input and output, dense column-major), and the integer and real work arrays, sized by
# each function's `biped_<name>_work` (here asked from the C library itself). Then the C controller is compared with
# the CasADi `Function` it was generated from at random states around the reference gait, and on the states of a
# real walk.

# %%
double_p = ctypes.POINTER(ctypes.c_double)
casadi_int = ctypes.c_longlong  # casadi_int of the generated code


class CFunction:
    """One exported function of the C library, called like the ``casadi.Function`` it came from (numeric inputs)."""

    def __init__(self, lib, fn: ca.Function):
        self.fn, self.c = fn, getattr(lib, f"biped_{fn.name()}")
        sizes = [casadi_int() for _ in range(4)]
        getattr(lib, f"biped_{fn.name()}_work")(*[ctypes.byref(s) for s in sizes])
        self.sz_arg, self.sz_res, self.sz_iw, self.sz_w = (int(s.value) for s in sizes)

    def __call__(self, *inputs):
        ins = [np.ascontiguousarray(np.asarray(x, dtype=float).ravel(order="F")) for x in inputs]
        outs = [np.zeros(self.fn.nnz_out(i)) for i in range(self.fn.n_out())]
        arg = (double_p * self.sz_arg)(*[a.ctypes.data_as(double_p) for a in ins])
        res = (double_p * self.sz_res)(*[o.ctypes.data_as(double_p) for o in outs])
        iw, w = (casadi_int * max(self.sz_iw, 1))(), (ctypes.c_double * max(self.sz_w, 1))()
        if self.c(arg, res, iw, w, 0) != 0:
            raise RuntimeError(f"biped_{self.fn.name()} returned an error")
        return outs


if CAN_BUILD:
    lib = ctypes.CDLL(str(out / "libbiped.so"))
    c_law = CFunction(lib, fns["sliding_mode_law"])
    print(f"loaded {out / 'libbiped.so'}; biped_sliding_mode_law work sizes: arg {c_law.sz_arg}, res {c_law.sz_res}, "
          f"iw {c_law.sz_iw}, w {c_law.sz_w}")
    # CasADi can load the same library too: casadi.external gives back a Function with the names and shapes
    ext = ca.external("biped_sliding_mode_law", str(out / "libbiped.so"))
    print("casadi.external:", ext)
    ext_tau = np.array(ext(t_ex, q_m, dq_m, gains.as_vector(), robot)[0]).ravel()
    print(f"  at the example's state: max |external - law| = {np.abs(ext_tau - python_values[:4]).max():.1e} N m")

# %%
rng = np.random.default_rng(0)
T = GaitParams.paper().step_time
g_vec = gains.as_vector()
worst = {}
for name in ("sliding_mode_law", "forward_dynamics", "impact", "reference"):
    f = fns[name]
    cf = CFunction(lib, f) if CAN_BUILD else None
    for _ in range(SAMPLES):
        t = rng.uniform(0.0, T)
        q_r, dq_r, _ = (np.array(v).ravel() for v in fns["reference"](t))
        q, dq = q_r + rng.normal(0, 0.05, 5), dq_r + rng.normal(0, 0.5, 5)
        ins = {"t": t, "q": q, "dq": dq, "gains": g_vec, "tau": rng.normal(0, 50, 4), "torso_couple": 0.0,
               "plant": robot, "model": robot}
        args = [ins[n] for n in f.name_in()]
        expected = [np.array(v, dtype=float).ravel(order="F") for v in f.call(args)]
        if cf is None:
            continue
        for k, (got, want) in enumerate(zip(cf(*args), expected)):
            key = (name, f.name_out(k))
            err = np.abs(got - want).max()
            rel = err / max(np.abs(want).max(), 1e-300)
            worst[key] = max(worst.get(key, (0.0, 0.0)), (err, rel))
if CAN_BUILD:
    print(f"C (ctypes) vs casadi.Function at {SAMPLES} random states around the reference:")
    for (name, output), (err, rel) in worst.items():
        print(f"  {name:18} {output:8} max |C - CasADi| = {err:.2e}   relative {rel:.1e}")
    print(f"largest relative difference {max(r for _, r in worst.values()):.1e} (golden tolerance {GOLDEN_RTOL:g})")

# %% [markdown]
# On a walk: the compiled walk of notebook 02 records the torques it applied; the exported C law, given the same
# time in the step and measured state, must give the same torques, and so must the CasADi `Function`. Both evaluate
# the same expression graph in the same order (`-std=c99` does not contract multiply-adds), so the results are
# expected to agree to the last bit, not just to a tolerance.

# %%
walker = Walker()
steps = 2 if SHORT else 4
walk = walker.walk(steps, gains)
n = len(walk.t)
py_tau = np.array(fns["sliding_mode_law"].map(n)(walk.t_step, walk.q.T, walk.dq.T, g_vec, robot)[0]).T  # (n, 4)
c_tau = np.array([c_law(ts, q, dq, g_vec, robot)[0] for ts, q, dq in zip(walk.t_step, walk.q, walk.dq)]) \
    if CAN_BUILD else None
print(f"{walk.status}: {walk.message}; {n} samples")
print(f"walk's own torques vs CasADi Function: max |difference| = {np.abs(walk.tau - py_tau).max():.1e} N m")
if CAN_BUILD:
    same = int(np.sum(c_tau == py_tau))
    print(f"exported C (ctypes) vs CasADi Function: max |difference| = {np.abs(c_tau - py_tau).max():.1e} N m "
          f"({same} of {c_tau.size} torques bit-identical); vs the walk's: {np.abs(c_tau - walk.tau).max():.1e} N m")

# %%
fig, (a, b) = plots.new_figure(2, 1, figsize=(11, 8))
names = ("tau1 stance knee", "tau2 stance hip", "tau3 swing hip", "tau4 swing knee")
t_impact = walk.steps.touchdown_time[0]
zoom = (walk.t >= t_impact) & (walk.t <= t_impact + 0.03)  # the reaching phase after the first touchdown
for i in range(4):
    line, = a.plot(walk.t, py_tau[:, i], lw=1.2, label=names[i])
    b.plot(walk.t[zoom], py_tau[zoom, i], lw=1.5, color=line.get_color())
    if CAN_BUILD:
        a.plot(walk.t[::25], c_tau[::25, i], "o", ms=3, color=line.get_color(), mfc="none")
        b.plot(walk.t[zoom], c_tau[zoom, i], "o", ms=4, color=line.get_color(), mfc="none")
a.axvspan(walk.t[zoom][0], walk.t[zoom][-1], color="0.85", zorder=0)
verdict = (f"max |C - CasADi| = {np.abs(c_tau - py_tau).max():.1e} N m over {c_tau.size} torques"
           + (" (bit-identical)" if not np.any(c_tau != py_tau) else "")) if CAN_BUILD else "no C compiler"
a.set_title(f"Sliding-mode torques along a {steps}-step walk (F0 = {gains.F0:.0f} N m): CasADi Function (lines), "
            f"exported C via ctypes (circles, every 25th sample)\n{verdict}", fontsize=10)
a.set_xlabel("t (s)")
a.set_ylabel("torque (N m)")
a.legend(fontsize=8, ncol=4, loc="center right")
a.grid(alpha=0.3)
b.set_title("the shaded 30 ms after the first touchdown (the reaching phase), every sample", fontsize=10)
b.set_xlabel("t (s)")
b.set_ylabel("torque (N m)")
b.grid(alpha=0.3)
fig.tight_layout()
show(fig, "06_c_vs_casadi.png")

# %% [markdown]
# The export folder is temporary; to keep one, run `workbench export --out DIR --check` (it also writes a
# `CMakeLists.txt`: `cmake -S DIR -B build && cmake --build build && ctest`).

# %%
shutil.rmtree(work, ignore_errors=True)
print(f"removed {work}")
