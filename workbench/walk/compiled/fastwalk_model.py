"""What the compiled walk (``workbench.walk.compiled.fastwalk``) compiles: the model's Functions, with the C driver, as
one library.

:func:`model_functions` builds the casadi Functions the driver ``csrc/fastwalk_driver.c`` calls (the closed loop,
its exact Jacobian, the event quantities, the outputs, the impact map and the reference gait), and
:func:`build_library` compiles them with the driver and the ABI header of ``workbench.core.layout`` through the
build cache of ``workbench.codegen.cache``. ``FastWalk`` loads the library and runs walks on it.
"""

from __future__ import annotations

import hashlib
import os
import platform
import warnings
from importlib import resources
from pathlib import Path

import casadi as ca
import numpy as np

from workbench.codegen.cache import DEFAULT_FLAGS, CodegenFallbackWarning, CompiledLibrary, compile_library
from workbench.core import layout as L
from workbench.core.errors import WorkbenchError
from workbench.model.biped import Biped
from workbench.model.closed_loop import closed_loop_expressions
from workbench.model.control import N_GAIN_PARAMS, Controller
from workbench.walk.compiled.variational import variational_functions

__all__ = ["model_functions", "build_library", "FLAGS", "CANDIDATE_FLAGS", "PREFIX"]

#: Compiler flags (``FastWalk(native=True)`` adds ``-march=native``; the CPU then enters the cache key).
#: ``-ffp-contract=fast`` fuses a * b + c into one FMA where the CPU has it (ISO C mode, -std=c99, forbids the fusion
#: by default): 1.06x in the bench run of results/bench.json (``flags``; 1.12x in another), at a price: the fused
#: base-point function's xdot and event values then differ from the separate functions' by rounding, and the
#: results from a CPU without FMA by as much (touchdown times by 6e-13 s over 120 steps).
FLAGS = DEFAULT_FLAGS + ("-std=c99", "-Wall", "-fno-semantic-interposition", "-fno-math-errno", "-ffp-contract=fast")
#: Flags ``workbench bench`` measures: each in ``FLAGS`` against ``FLAGS`` without it, each other one added to
#: ``FLAGS``; one is kept only if it measures faster.
CANDIDATE_FLAGS = ("-ffp-contract=fast", "-fno-trapping-math")
#: Prefix of the generated Functions' names and C symbols (``fastwalk_rhs``, ...), which the driver calls.
PREFIX = "fastwalk_"


def model_functions(controller: Controller) -> dict[str, ca.Function]:
    """The casadi Functions the driver calls, built with common-subexpression elimination.

    The plant's and the controller's model's parameters are a run-time input, ``theta`` = [plant, model]
    (``layout.THETA``, each ``BipedParams.as_vector()``), the last input of every Function that depends on them: one
    library serves every plant and model of a gait and law (its build depends on the gait, ``robust_gain`` and
    ``torso_acceleration`` only). Each Function of the closed loop comes twice: as built for a plant equal to the
    model (no suffix; the driver calls it when the two halves of ``theta`` are equal) and for any plant (suffix
    ``_p``).

    The reference gait (eqs 8-22 and their time derivatives: about a third of one evaluation of the loop) is a
    separate Function of the step time; the loop takes its value ``r`` = [q_d, dq_d, ddq_d] (15), so the driver
    evaluates it once per distinct time (the Rosenbrock stages at c = 1 and the next step's base point share one)
    and from a per-walk table on the sample grids (the same times in every step).

    - ``ref(t) -> r`` and ``refd(t) -> (r, rdot)``: rdot = dr/dt = [dq_d, ddq_d, dddq_d]
    - ``rhs(x, r, gains, torso_couple, theta) -> xdot``
    - ``jac(x, r, rdot, gains, torso_couple, theta) -> (xdot, jab, ft, ev, sigma, dsigma)``: everything the driver
      needs at the base point of an integration step, from one evaluation: jab = d ddq / d[q, dq] (5x10),
      ft = d ddq / dt (the top half of d xdot / dx is [0 I], checked here, which the driver's linear solve relies
      on); ``ev`` as ``evt``; sigma = |s| - phi (4) and its rate along xdot (4): the driver ends a step at the
      predicted zero of sigma, so no step straddles a kink of sat(s / phi)
    - ``evt(x, r, gains, torso_couple, theta) -> ev`` = [swing-foot height, ahead, hip height, vertical grf,
      swing-foot vertical velocity]
    - ``out(x, r, gains, torso_couple, theta) -> (tau, s, grf)``
    - ``impact(x, theta) -> (x_plus, impulse)``: the plant's
    - ``var``, ``varx`` (and their ``_p`` twins), ``touchdown``: the Jacobians of the variational equations and of
      the touchdown (``workbench.walk.compiled.variational``), for the step map's exact linearisation
      (``workbench.stability.orbit``)
    - ``rhs0``, ``jac0``, ``evt0``, ``out0`` (and ``_p``): the same with the couple fixed at zero (its input
      ignored), which the driver calls whenever the couple is zero. When the plant is the controller's model, ddq is
      the controller's own accelerations [u, ddq0] (+ c D^-1 e5), not the plant's 5x5 solve of [tau, c] - C - G: the
      same values, with about half the Jacobian's and the RHS's operations (a mismatched plant keeps its forward
      dynamics, the ``_p`` Functions). With ``torso_acceleration="measured"`` the loop is
      ``closed_loop_expressions``' exact solution of plant and law together: [u, ddq0 + c / D00] with tau moved by
      Da0 c / D00 for the plant = model, the pair's Schur solve (``control.measured_torso_pair``) otherwise.

    Parameters
    ----------
    controller : Controller
        The sliding-mode law and its reference gait (its own model's numbers are not used: they are run-time).

    Returns
    -------
    dict
        Short name (above) -> ``casadi.Function`` named ``fastwalk_<name>``, every output dense.
    """
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", 10)
    r = ca.SX.sym("r", 15)
    rd = ca.SX.sym("rdot", 15)
    g = ca.SX.sym("gains", N_GAIN_PARAMS)
    c = ca.SX.sym("torso_couple")
    theta = ca.SX.sym("theta", L.THETA.size)
    parametric = Biped.parametric()
    plant = parametric.bind(L.THETA.part(theta, "plant"))
    model = parametric.bind(L.THETA.part(theta, "model"))
    q_d, dq_d, ddq_d = controller.gait.reference(t)
    ref = ca.vertcat(q_d, dq_d, ddq_d)
    refdot = ca.vertcat(dq_d, ddq_d, ca.jacobian(ddq_d, t))
    q, dq = L.STATE.part(x, "q"), L.STATE.part(x, "dq")
    opts = {"cse": True}
    q_plus, dq_plus, impulse = plant.impact(q, dq)
    ref, refdot, impulse = (ca.densify(v) for v in (ref, refdot, impulse))
    x_plus = ca.densify(ca.vertcat(q_plus, dq_plus))
    fns = {
        "ref": ca.Function(PREFIX + "ref", [t], [ref], ["t"], ["r"], opts),
        "refd": ca.Function(PREFIX + "refd", [t], [ref, refdot], ["t"], ["r", "rdot"], opts),
        "impact": ca.Function(PREFIX + "impact", [x, theta], [x_plus, impulse], ["x", "theta"],
                              ["x_plus", "impulse"], opts),
    }
    ins, names = [x, r, g, c, theta], ["x", "r", "gains", "torso_couple", "theta"]
    for family, walker in (("", model), ("_p", plant)):
        # "": the plant is the model (the same object: closed_loop's fast path); "_p": any plant
        law = Controller(controller.gait, model, controller.robust_gain, controller.torso_acceleration)
        xdot, tau, s, grf, foot = closed_loop_expressions(walker, law, x, r, g, c)
        xdot0, tau0, s0, grf0, foot0 = closed_loop_expressions(walker, law, x, r, g, None)
        top = ca.jacobian(L.STATE.part(xdot, "q"), x)
        if not (top.is_constant() and np.array_equal(np.array(ca.DM(top)), np.hstack([np.zeros((5, 5)),
                                                                                        np.eye(5)]))):
            raise WorkbenchError("closed_loop's xdot[:5] is not dq: the fast walk's linear algebra needs "
                                 "xdot = [dq, ddq]")
        hip, _ = walker.hip(q, dq)
        phi = L.GAINS.part(g, "phi")
        for couple, (xd, tau_, s_, grf_, foot_) in (("", (xdot, tau, s, grf, foot)),
                                                    ("0", (xdot0, tau0, s0, grf0, foot0))):
            suffix = couple + family
            ddq = L.STATE.part(xd, "dq")
            jab = ca.densify(ca.jacobian(ddq, x))
            ft = ca.densify(ca.jtimes(ddq, r, rd))
            values = {"height": foot_[1], "ahead": foot_[0], "hip_y": hip[1], "grf_y": grf_[1], "foot_vy": foot_[3]}
            ev = ca.vertcat(*(values[n] for n in L.EVENTS.names))
            # distance of each |s_i| from its boundary layer, and its rate along xdot: predicts the kinks of sat(s/phi)
            sigma = ca.fabs(s_) - phi
            dsigma = ca.sign(s_) * (ca.jtimes(s_, x, xd) + ca.jtimes(s_, r, rd))
            # dense outputs: the driver reads every output as a dense array (the reference has structural zeros)
            xd, tau_, s_, grf_, ev, sigma, dsigma = (ca.densify(v) for v in (xd, tau_, s_, grf_, ev, sigma, dsigma))
            fns["rhs" + suffix] = ca.Function(PREFIX + "rhs" + suffix, ins, [xd], names, ["xdot"], opts)
            fns["jac" + suffix] = ca.Function(PREFIX + "jac" + suffix, [x, r, rd, g, c, theta],
                                              [xd, jab, ft, ev, sigma, dsigma],
                                              ["x", "r", "rdot", "gains", "torso_couple", "theta"],
                                              ["xdot", "jab", "ft", "ev", "sigma", "dsigma"], opts)
            fns["evt" + suffix] = ca.Function(PREFIX + "evt" + suffix, ins, [ev], names, ["ev"], opts)
            fns["out" + suffix] = ca.Function(PREFIX + "out" + suffix, ins, [tau_, s_, grf_], names,
                                              ["tau", "s", "grf"], opts)
        # for fastwalk_run_sens (workbench.stability.orbit)
        fns.update(variational_functions(walker, law, x, r, g, c, theta, PREFIX, family))
    return fns


def _cpu_fingerprint() -> str:
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return platform.processor()
    keep = [ln for ln in text.splitlines() if ln.startswith(("model name", "flags"))][:2]
    return hashlib.sha256("\n".join(keep).encode()).hexdigest()[:16]


def build_library(functions: dict[str, ca.Function], *, cache_dir: str | os.PathLike | None = None,
                  compiler: str | None = None, flags: tuple = FLAGS) -> CompiledLibrary:
    """Generate and compile the model Functions with the driver into one library, through ``workbench.codegen.cache``.

    The build cache's key covers every source, the CasADi version, the compiler and the flags; with
    ``-march=native`` the CPU's fingerprint enters the driver's text, hence the key.

    Parameters
    ----------
    functions : dict
        ``model_functions``' Functions.
    cache_dir : str or os.PathLike, optional
        The build cache (default: ``codegen.default_cache_dir()``).
    compiler : str, optional
        The C compiler (default: ``codegen.find_compiler()``'s choice).
    flags : tuple of str
        Compiler flags.

    Returns
    -------
    CompiledLibrary
        ``libfastwalk_model.so``; on ``fallback`` (no compiler, a failed build) no warning is issued: the caller
        reports it (``FastWalk`` raises ``FastWalkUnavailable``).
    """
    driver = _driver_source()
    if "-march=native" in flags:
        driver = f"/* built for cpu {_cpu_fingerprint()} */\n" + driver
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CodegenFallbackWarning)  # the caller says it once
        return compile_library(list(functions.values()), "fastwalk_model",
                               extra_sources=[("fastwalk_driver.c", driver)],
                               extra_headers=[("fastwalk_layout.h", L.driver_header())], cache_dir=cache_dir,
                               compiler=compiler, flags=flags)


def _driver_source() -> str:
    return resources.files("workbench.walk.compiled").joinpath("csrc", "fastwalk_driver.c").read_text()
