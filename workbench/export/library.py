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
loop and touchdown guard (``closed_loop``, ``guard``) and, from ``workbench.stability.frozen``, A(t) and the Hurwitz
quantities (``A_reference``, ``A_state``, ``hurwitz_reference``). The model's parameters (Table I, the gait) are
constants of the generated code; the gains are not: the ``--gains`` file only sets ``BIPED_GAINS_DEFAULT``.
``--torso-acceleration measured`` exports the controller whose eq 26 reads the measured torso acceleration:
``sliding_mode_law(t, q, dq, gains, ddq0)`` (``BIPED_TORSO_ACCELERATION_MEASURED`` is 1 in the header).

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
from workbench.core.result import Result
from workbench.export.files import CMAKELISTS, EXAMPLE_C, FUNCTION_DOCS, LIB, MAKEFILE, PREFIX, header_text
from workbench.export.golden import GOLDEN_RTOL, TEST_GOLDEN_C, golden_data
from workbench.model.biped import Biped
from workbench.model.closed_loop import closed_loop_function, guard_function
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


def _stability_functions(gait: Gait, model: Biped) -> tuple[list, str]:
    try:
        from workbench.stability import frozen as stability
    except ImportError as exc:  # the stability module is optional for the export
        return [], f"stability functions not exported: workbench.stability.frozen does not import ({exc})"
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
                     stability: bool = True, torso_acceleration: str = "model") -> tuple[list, tuple]:
    """The Functions ``export_c`` generates, with dense outputs.

    Parameters
    ----------
    biped : BipedParams, optional
        The model's parameters (default: Table I).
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
    model = Biped(biped)
    ctrl = Controller(g, model, torso_acceleration=torso_acceleration)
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
        The model's parameters (default: Table I), constants of the generated code.
    gait : GaitParams, optional
        The reference gait's (default: the paper's).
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
    golden, n_cases = golden_data(fns, symbols, gait_obj, gains_vec, int(golden_cases), seed)
    manifest = {
        "workbench": __version__, "casadi": ca.__version__, "prefix": PREFIX,
        "functions": {f.name(): {"symbol": symbols[f.name()], "doc": FUNCTION_DOCS.get(f.name(), ""),
                                 "inputs": {n: list(f.size_in(i)) for i, n in enumerate(f.name_in())},
                                 "outputs": {n: list(f.size_out(i)) for i, n in enumerate(f.name_out())},
                                 "work": work[f.name()]} for f in fns},
        "gains": surface.to_dict(), "biped": to_dict(biped), "gait": to_dict(gait_params),
        "torso_acceleration": torso_acceleration,
        "golden": {"cases_per_function": int(golden_cases), "seed": seed, "rtol": GOLDEN_RTOL},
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
