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
loop and touchdown guard (``closed_loop``, ``guard``) and A(t) and the Hurwitz quantities of
``workbench.stability.frozen`` (``A_reference``, ``A_state``, ``hurwitz_reference``).

The robot's parameters are run-time inputs, 13-vectors of ``BipedParams.as_vector()`` (``layout.PLANT``: masses,
centre-of-mass distances, CENTRAL inertias, lengths, g; ``BIPED_N_PLANT``, ``BIPED_PLANT_*``): the simulated or
driven plant's ``plant`` and the controller's model's ``model``::

    mass_matrix(q, plant)  coriolis(q, dq, plant)  gravity(q, plant)  forward_dynamics(q, dq, tau, torso_couple, plant)
    ground_reaction(q, dq, ddq, plant)  kinematics(q, plant)  hip(q, dq, plant)  swing_foot(q, dq, plant)
    impact(q, dq, plant)  relabel(q, dq, plant)  reference(t)
    sliding_mode_law(t, q, dq, gains[, ddq0], model)
    closed_loop(t, x, gains, torso_couple, plant, model)  guard(x, plant)
    A_reference(t, gains, model)  A_state(t, q, dq, gains, model)  hurwitz_reference(t, gains, model)

The stability functions are the frozen-time analysis' (the plant equal to the model), composed from the same
expressions as ``Stability`` (which itself needs a model of numbers). What stays a constant of the generated code is
the reference gait: part of the controller's design, its numbers (``gait``) and the leg lengths its inverse
kinematics used (those of ``biped``) are fixed; ``biped`` (default Table I) otherwise only sets
``BIPED_PLANT_DEFAULT`` and the golden vectors' robot, as ``--gains`` only sets ``BIPED_GAINS_DEFAULT``.
``--torso-acceleration measured`` exports the controller whose eq 26 reads the measured torso acceleration:
``sliding_mode_law(t, q, dq, gains, ddq0, model)`` (``BIPED_TORSO_ACCELERATION_MEASURED`` is 1 in the header).

The generated code uses no malloc: the caller provides arg/res pointer arrays and the iw/w work arrays, whose
lengths are the header's ``BIPED_<NAME>_SZ_*`` macros (and ``BIPED_SZ_*_MAX`` over all functions).

The text of the files around the generated code comes from ``workbench.export.files`` (header, example, build
files), the golden test from ``workbench.export.golden``; ``build_export`` runs make in the folder.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca

from workbench._version import __version__
from workbench.codegen.cache import CompileError
from workbench.codegen.csource import generate_source
from workbench.core.fileio import atomic_write_text, staged_folder
from workbench.core.layout import PLANT, Q0, STATE
from workbench.core.result import Result
from workbench.export.files import CMAKELISTS, EXAMPLE_C, FUNCTION_DOCS, LIB, MAKEFILE, PREFIX, header_text
from workbench.export.golden import GOLDEN_RTOL, PLANT_SPREAD, TEST_GOLDEN_C, golden_data
from workbench.model.biped import Biped, BoundBiped
from workbench.model.closed_loop import closed_loop_expressions
from workbench.model.control import N_GAIN_PARAMS, Controller, ControllerOptions, SurfaceGains
from workbench.model.gait import Gait
from workbench.model.params import BipedParams, GaitParams, to_dict

__all__ = ["export_c", "export_functions", "build_export", "ExportResult", "GOLDEN_RTOL", "GOLDEN_CASES_MAX"]

#: Upper bound of ``workbench export --golden-cases``: golden_data.h grows ~13 kB and ~5 ms per case (1000 cases:
#: ~13 MB, ~5 s to write, slow to compile); beyond it the command refuses up front instead of running without bound.
GOLDEN_CASES_MAX = 1000


@dataclass(frozen=True)
class ExportResult(Result):
    """What ``export_c`` wrote (a ``workbench.core.result.Result``; an export that cannot be written raises).

    Attributes
    ----------
    out_dir : pathlib.Path
        The export folder.
    files : tuple of str
        The files written into it (besides ``MANIFEST.json``).
    functions : dict
        Function name -> C symbol (``biped_<name>``).
    work : dict
        Function name -> {"sz_arg", "sz_res", "sz_iw", "sz_w"}: the lengths of its arg, res, iw, w arrays.
    golden_cases : int
        Golden test cases in ``golden_data.h`` (over all functions).
    stability : bool
        Whether the stability functions (A(t), Hurwitz quantities) are in.
    notes : tuple of str
        What was left out, and why.
    status : str
        ``"exported"``, or ``"exported_without_stability"`` when the stability functions were asked for but could
        not be exported (``notes`` says why).
    wall_time_s : float
        Seconds the export took.
    """

    out_dir: Path
    files: tuple
    functions: dict
    work: dict
    golden_cases: int
    stability: bool
    notes: tuple = field(default_factory=tuple)
    status: str = "exported"
    wall_time_s: float = 0.0

    kind = "export"

    @property
    def success(self) -> bool:
        """Whether everything asked for was exported (``status == "exported"``)."""
        return self.status == "exported"

    @property
    def message(self) -> str:
        """One line: how many functions went where, and what was left out."""
        return (f"{len(self.functions)} functions and {self.golden_cases} golden test cases written to {self.out_dir}"
                + "".join(f"; {note}" for note in self.notes))

    def summary(self) -> dict:
        """The export's record; ``report()`` formats it.

        Returns
        -------
        dict
            Strict-JSON-safe: the vocabulary, then out_dir (str), files, functions (name -> symbol), work,
            golden_cases, stability, notes.
        """
        return self._summary({"out_dir": str(self.out_dir), "files": list(self.files),
                              "functions": dict(self.functions), "work": {k: dict(v) for k, v in self.work.items()},
                              "golden_cases": self.golden_cases, "stability": self.stability,
                              "notes": list(self.notes)})

    def report(self) -> str:
        """``summary()`` as text: the symbols, the golden cases and how to build and check, then the notes.

        Returns
        -------
        str
            A few lines.
        """
        s = self.summary()
        lines = [f"export: {s['status']}: {len(s['functions'])} functions to {s['out_dir']} in "
                 f"{s['wall_time_s'] or 0.0:.1f} s: " + ", ".join(s["functions"].values())]
        lines += [f"golden test cases: {s['golden_cases']}; build and check: make -C {s['out_dir']} test"]
        lines += s["notes"]
        return "\n".join(lines)


def _dense(fn: ca.Function) -> ca.Function:
    if all(fn.sparsity_out(i).is_dense() for i in range(fn.n_out())) and fn.is_a("SXFunction"):
        return fn
    ins = fn.sx_in()
    outs = [ca.densify(o) for o in fn.call(ins)]
    return ca.Function(fn.name(), ins, outs, fn.name_in(), fn.name_out())


def _stability_functions(gait: Gait, model: BoundBiped, model_sym: ca.SX) -> tuple[list, str]:
    """A(t) and the Hurwitz quantities with the controller's model's parameters ``model`` as their last input.

    ``Stability(gait, model)`` cannot take a run-time model (it also builds gait-only Functions of t, whose model
    numbers would be free symbols), so these are the same expressions composed here from its building blocks:
    ``reduced.field_expr`` and ``reduced.jacobian_expr`` on the bound model, the plant equal to it (the frozen-time
    analysis' assumption), and ``hurwitz.polynomial_functions``.
    """
    try:
        from workbench.model import reduced
        from workbench.stability.hurwitz import polynomial_functions
    except ImportError as exc:  # the stability module is optional for the export
        return [], f"stability functions not exported: workbench.stability does not import ({exc})"
    try:
        t = ca.SX.sym("t")
        x = ca.SX.sym("x", reduced.N_STATES)
        g = ca.SX.sym("gains", N_GAIN_PARAMS)
        q = ca.SX.sym("q", 5)
        dq = ca.SX.sym("dq", 5)
        q_d, dq_d, ddq_d = gait.reference(t)
        F, _ = reduced.field_expr(model, x, g, q_d, dq_d, ddq_d)
        J = reduced.jacobian_expr(F, x)
        A = ca.substitute(J, x, ca.DM.zeros(reduced.N_STATES))
        x_walk = ca.vertcat(q[:Q0] - q_d[:Q0], q[Q0] - q_d[Q0], dq[Q0] - dq_d[Q0])
        A_walk = ca.substitute(J, x, x_walk)
        charpoly, routh = polynomial_functions()
    except AttributeError as exc:
        return [], f"stability functions not exported: {exc}"
    b = charpoly(A)
    return [ca.Function("A_reference", [t, g, model_sym], [A], ["t", "gains", "model"], ["A"]),
            ca.Function("A_state", [t, q, dq, g, model_sym], [A_walk], ["t", "q", "dq", "gains", "model"], ["A"]),
            ca.Function("hurwitz_reference", [t, g, model_sym], [b, routh(b)], ["t", "gains", "model"],
                        ["b", "h"])], ""


def export_functions(biped: BipedParams | None = None, gait: GaitParams | None = None,
                     stability: bool = True, torso_acceleration: str = "model") -> tuple[list, tuple]:
    """The Functions ``export_c`` generates, with dense outputs.

    The plant's and the controller's model's parameters are run-time inputs (each ``BipedParams.as_vector()``,
    ``layout.PLANT``): the dynamics, kinematics, impact and relabel Functions and ``guard`` take ``plant`` last,
    ``sliding_mode_law`` and the stability Functions take ``model`` last, ``closed_loop`` takes ``plant`` then
    ``model``. The reference gait is a function of t only: its numbers, with the leg lengths of ``biped`` its inverse
    kinematics used, are constants.

    Parameters
    ----------
    biped : BipedParams, optional
        The parameters the reference gait is built for (its leg lengths; default: Table I); the other Functions
        take theirs at run time.
    gait : GaitParams, optional
        The reference gait's (default: the paper's).
    stability : bool
        Include A(t) and the Hurwitz quantities (``A_reference``, ``A_state``, ``hurwitz_reference``).
    torso_acceleration : {"model", "measured"}, optional
        The controller's variant (``Controller``): with "measured", ``sliding_mode_law`` takes the measured torso
        acceleration ``ddq0`` as its fifth input and ``closed_loop`` solves plant and law together.

    Returns
    -------
    functions : list of casadi.Function
        In the order of the header.
    notes : tuple of str
        What was left out, and why.
    """
    biped = biped or BipedParams.paper()
    g = Gait(gait or GaitParams.paper(), biped)
    parametric = Biped.parametric()
    plant_sym = ca.SX.sym("plant", PLANT.size)
    model_sym = ca.SX.sym("model", PLANT.size)
    plant = parametric.bind(plant_sym)
    model = parametric.bind(model_sym)
    ctrl = Controller(g, model, torso_acceleration=torso_acceleration)

    t = ca.SX.sym("t")
    q = ca.SX.sym("q", 5)
    dq = ca.SX.sym("dq", 5)
    x = ca.SX.sym("x", STATE.size)
    gains = ca.SX.sym("gains", N_GAIN_PARAMS)
    couple = ca.SX.sym("torso_couple")
    r = ca.vertcat(*g.reference(t))
    ins, names = [t, q, dq, gains], ["t", "q", "dq", "gains"]
    ddq0 = None
    if torso_acceleration == "measured":
        ddq0 = ca.SX.sym("ddq0")
        ins, names = [*ins, ddq0], [*names, "ddq0"]
    law = ctrl.law_expressions(q, dq, r, gains, ddq0)
    law_outs = ["tau", "s", "u", "k", "det_M"]
    law_fn = ca.Function("sliding_mode_law", [*ins, model_sym], [law[k] for k in law_outs], [*names, "model"],
                         law_outs)
    loop = closed_loop_expressions(plant, ctrl, x, r, gains, couple)
    loop_fn = ca.Function("closed_loop", [t, x, gains, couple, plant_sym, model_sym], list(loop),
                          ["t", "x", "gains", "torso_couple", "plant", "model"], ["xdot", "tau", "s", "grf", "foot"])
    p, v = plant.swing_foot(STATE.part(x, "q"), STATE.part(x, "dq"))
    guard_fn = ca.Function("guard", [x, plant_sym], [p[1], p[0], v[1]], ["x", "plant"],
                           ["height", "ahead", "descent"])
    m = parametric
    fns = [m.mass_matrix, m.coriolis, m.gravity, m.forward_dynamics, m.ground_reaction, m.kinematics, m.hip,
           m.swing_foot, m.impact, m.relabel, g.reference, law_fn, loop_fn, guard_fn]
    notes = []
    if stability:
        extra, note = _stability_functions(g, model, model_sym)
        fns += extra
        if note:
            notes.append(note)
    else:
        notes.append("stability functions not exported (stability=False)")
    return [_dense(f) for f in fns], tuple(notes)


def load_gains(gains) -> SurfaceGains:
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
             golden_cases: int = 3, seed: int = 0, stability: bool = True, overwrite: bool = True,
             torso_acceleration: str = "model") -> ExportResult:
    """Write the self-contained C library into ``out_dir`` (see the module docstring).

    Parameters
    ----------
    out_dir : str or os.PathLike
        The folder (created); the files are published into it as one set (``fileio.staged_folder``), other files
        in it are kept.
    gains : SurfaceGains, dict, str, os.PathLike or array_like, optional
        None (the paper's), a ``SurfaceGains``, its ``to_dict()`` dict, a path to that dict as JSON, or the
        21-vector; it sets ``BIPED_GAINS_DEFAULT`` and the golden vectors' gains, never the generated functions.
    biped : BipedParams, optional
        The robot (default: Table I): ``BIPED_PLANT_DEFAULT``, the golden vectors' nominal robot and the leg lengths
        the reference gait is built for; the plant's and model's parameters are otherwise run-time inputs.
    gait : GaitParams, optional
        The reference gait's (default: the paper's), constants of the generated code.
    golden_cases : int
        Random states per function in ``golden_data.h`` (>= 1).
    seed : int
        Seed of those states.
    stability : bool
        Include the stability functions.
    overwrite : bool
        False: refuse a non-empty ``out_dir`` (``FileExistsError``).
    torso_acceleration : {"model", "measured"}, optional
        ``export_functions``' option; recorded in ``export.json`` and as ``BIPED_TORSO_ACCELERATION_MEASURED``.

    Returns
    -------
    ExportResult
        What was written.
    """
    started = time.perf_counter()
    if int(golden_cases) < 1:
        raise ValueError(f"`golden_cases`={golden_cases} must be >= 1")
    ControllerOptions(torso_acceleration=torso_acceleration)  # a bad value is refused before any work
    surface = load_gains(gains)
    gains_vec = surface.as_vector()
    biped = biped or BipedParams.paper()
    gait_params = gait or GaitParams.paper()
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise FileExistsError(f"`out_dir`={str(out)!r} exists and is not a folder")
    if out.is_dir() and any(out.iterdir()) and not overwrite:
        raise FileExistsError(f"`out_dir`={str(out)!r} is not empty; pass overwrite=True to replace the export")

    fns, notes = export_functions(biped, gait_params, stability=stability, torso_acceleration=torso_acceleration)
    src, casadi_header, symbols = generate_source(fns, LIB, PREFIX)
    work = {f.name(): {"sz_arg": int(f.sz_arg()), "sz_res": int(f.sz_res()), "sz_iw": int(f.sz_iw()),
                       "sz_w": int(f.sz_w())} for f in fns}
    doc, guard = header_text(fns, symbols, work, gains_vec, biped, gait_params, notes, torso_acceleration)
    header = doc + "\n" + casadi_header + f"\n#endif /* {guard} */\n"
    gait_obj = Gait(gait_params, biped)
    golden, n_cases = golden_data(fns, symbols, gait_obj, gains_vec, int(golden_cases), seed, biped.as_vector())
    manifest = {
        "workbench": __version__, "casadi": ca.__version__, "prefix": PREFIX,
        "functions": {f.name(): {"symbol": symbols[f.name()], "doc": FUNCTION_DOCS.get(f.name(), ""),
                                 "inputs": {n: list(f.size_in(i)) for i, n in enumerate(f.name_in())},
                                 "outputs": {n: list(f.size_out(i)) for i, n in enumerate(f.name_out())},
                                 "work": work[f.name()]} for f in fns},
        "gains": surface.to_dict(), "biped": to_dict(biped), "gait": to_dict(gait_params),
        "plant": {"inputs": ["plant", "model"], "size": PLANT.size,
                  "layout": [{"name": n, "offset": PLANT.offset(n), "width": PLANT.width(n)} for n in PLANT.names],
                  "inertias": "central", "default": biped.as_vector().tolist(),
                  "constant": "the reference gait, built for the leg lengths of `biped`"},
        "torso_acceleration": torso_acceleration,
        "golden": {"cases_per_function": int(golden_cases), "seed": seed, "rtol": GOLDEN_RTOL,
                   "plant_spread": PLANT_SPREAD},
        "notes": list(notes),
    }
    files = {
        f"{LIB}.c": src,
        f"{LIB}.h": header,
        "golden_data.h": golden,
        "example.c": EXAMPLE_C,
        "test_golden.c": TEST_GOLDEN_C,
        "Makefile": MAKEFILE,
        "CMakeLists.txt": CMAKELISTS,
        "export.json": json.dumps(manifest, indent=1) + "\n",
    }
    with staged_folder(out) as stage:
        for fname, text in files.items():
            atomic_write_text(stage / fname, text)
    included = any(n.startswith("A_") for n in symbols)
    return ExportResult(out_dir=out, files=tuple(files), functions=symbols, work=work, golden_cases=n_cases,
                        stability=included, notes=notes,
                        status="exported" if included or not stability else "exported_without_stability",
                        wall_time_s=time.perf_counter() - started)


def build_export(out_dir, targets=("test", "run-example"), make: str | None = None, env: dict | None = None,
                 timeout: float = 600) -> subprocess.CompletedProcess:
    """Run ``make`` in an export folder (default: build, run the golden test and the example).

    This function writes no file itself; make writes its targets in place (and removes a half-written one when it is
    interrupted, though not after SIGKILL). Raises ``CompileError`` with make's output if make is missing or a target
    fails.

    Parameters
    ----------
    out_dir : str or os.PathLike
        The export folder.
    targets : sequence of str
        make's arguments: targets, or variables such as ``"CFLAGS=-std=c99 -O1"``.
    make : str, optional
        The make program (default: ``make`` on ``PATH``).
    env : dict, optional
        make's environment (default: this process's).
    timeout : float
        Seconds before make is stopped (``subprocess.TimeoutExpired``).

    Returns
    -------
    subprocess.CompletedProcess
        make's run, with its stdout and stderr as text.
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
