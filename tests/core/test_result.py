"""One result vocabulary (``workbench.core.result``): every public result class says ``status``, ``success``,
``message``, ``wall_time_s``, ``summary()`` (strict JSON) and ``report()``, and ``save()`` returns the path it wrote.

The classes are found through the ``__all__`` of every module of the package, never from a list kept here: a public
class that looks like a result (its name ends in ``Result`` or ``Report``, or it has a ``status``, a ``success`` or
a timing under an old name) must be a ``Result``, and every ``Result`` must have a factory below that builds a real
instance, so a new result class cannot escape. The instances come from small real runs (a 2-step walk, the exact
linearisation, a short tune, an export to a temporary folder, a 2-point sweep, ...): about half a minute in all.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib
import inspect
import json
import math
import pkgutil
from pathlib import Path

import numpy as np
import pytest

import workbench
from workbench.core.result import VOCABULARY, Result

#: Public classes that the test below takes for results but are not one, and why.
NOT_RESULTS = {
    "workbench.walk.compiled.batch.WalkBatch": "a table of n walks (status, detail and success are per-walk "
                                                  "arrays), one row per walk of FastWalk.walk_many",
    "workbench.codegen.cache.CompiledLibrary": "a handle on a built library; compile_time, build_time and "
                                               "codegen_time are its build record",
}
#: Timing names the vocabulary replaced by ``wall_time_s`` (a component time says which: ``build_time_s``).
OLD_TIMING = {"wall_time", "time", "seconds", "build_time", "elapsed"}


def _public_classes() -> dict[str, type]:
    names = ["workbench"] + [m.name for m in pkgutil.walk_packages(workbench.__path__, "workbench.")
                             if not any(part.startswith("_") for part in m.name.split("."))]
    out = {}
    for name in names:
        module = importlib.import_module(name)
        for attr in getattr(module, "__all__", ()):
            obj = getattr(module, attr, None)
            if inspect.isclass(obj) and obj.__module__.startswith("workbench.") and not issubclass(obj, BaseException):
                out[f"{obj.__module__}.{obj.__qualname__}"] = obj
    return out


def _names(cls: type) -> set[str]:
    """A class's fields, properties and class attributes (its own and its bases' within the package)."""
    names = {f.name for f in dataclasses.fields(cls)} if dataclasses.is_dataclass(cls) else set()
    for klass in cls.__mro__:
        if klass.__module__.startswith("workbench."):
            names |= {k for k in vars(klass) if not k.startswith("_")}
    return names


CLASSES = _public_classes()
#: the result classes, without the bases others derive from (``Result`` itself, ``CompletedResult``, ...)
RESULTS = sorted(q for q, c in CLASSES.items() if issubclass(c, Result)
                 and not any(d is not c and issubclass(d, c) for d in CLASSES.values()))


def test_the_search_finds_the_results():
    for qual in ("workbench.walk.results.WalkResult", "workbench.tune.frozen.TuneResult",
                 "workbench.stability.cycle.FloquetResult", "workbench.sweep.run.SweepReport"):
        assert qual in RESULTS, qual


@pytest.mark.parametrize("qual", sorted(CLASSES))
def test_a_class_that_looks_like_a_result_is_one(qual):
    cls = CLASSES[qual]
    names = _names(cls)
    looks = cls.__name__.endswith(("Result", "Report")) or bool(names & ({"status", "success"} | OLD_TIMING))
    if qual in NOT_RESULTS:
        assert looks and not issubclass(cls, Result), f"{qual}: drop it from NOT_RESULTS"
        return
    if looks:
        assert issubclass(cls, Result), f"{qual} looks like a result ({sorted(names & {'status', 'success'})}): " \
                                        "make it a workbench.core.result.Result"
    if issubclass(cls, Result):
        assert not names & OLD_TIMING, f"{qual} still names its timing {sorted(names & OLD_TIMING)}: wall_time_s"


# ----------------------------------------------------------------------------------------- real, small instances


@functools.cache
def _walker():
    from workbench.walk.walker import Walker

    return Walker()


@functools.cache
def _step_map():
    from workbench.stability.orbit import StepMap

    return StepMap(_walker())


@functools.cache
def _tune():
    from workbench.tune.frozen import TuneOptions, tune

    return tune(options=TuneOptions(samples=12, starts=1, dense_samples=50, max_iter=400))


@functools.cache
def _orbital():
    from workbench.tune.orbital import OrbitalOptions, tune_orbital

    return tune_orbital(OrbitalOptions(starts=1, max_iter=2), walker=_walker(), workers=1)


@functools.cache
def _robust():
    from workbench.tune.robust import RobustOptions, tune_robust

    # one push scenario, P bounded at 30 N m (reached in one solve): a success, and a second start that the
    # same bound ends alike
    return tune_robust(RobustOptions(onsets=(0.1,), signs=(1,), steps_after=0, plants=0, ground_rises=(),
                                     start_steps=0, starts=2, max_iter=20, rounds=2, push_max=30.0,
                                     max_radius=0.9), walker=_walker(), workers=1)


def _paper():
    from workbench.model.control import SurfaceGains

    return SurfaceGains.paper()


def _export(tmp: Path):
    from workbench.export.library import export_c

    return [export_c(tmp / "export", golden_cases=1, stability=False)]


def _sweep(tmp: Path):
    pytest.importorskip("pyarrow")
    from workbench.sweep.run import run_sweep
    from workbench.sweep.spec import parse_spec

    spec = parse_spec({"steps": 2, "sweep": {"axes": {"push.torque": [0.0, 100.0]}}})
    return [run_sweep(spec, tmp / "sweep", workers=0)]


def _floquet(tmp: Path):
    from workbench.stability.poincare import floquet

    m = _step_map()
    # the exact route (every column, the state's only) and the differences of whole steps, the last one not settled
    return [m.linearise(_paper()), m.multipliers(_paper()), floquet(_paper(), _walker(), settle_steps=5)]


def _hurwitz(tmp: Path):
    from workbench.stability.frozen import hurwitz_along_reference, hurwitz_of_walk

    return [hurwitz_along_reference(samples=20), hurwitz_of_walk(_walker().walk(2), _paper())]


def _slice(tmp: Path):
    from workbench.stability.atlas import GainSlice, margin_slice

    return [margin_slice(GainSlice("lam0", [100.0, 143.0], "alpha0", [14.0]))]


def _outcomes(tmp: Path):
    from workbench.stability.atlas import walk_outcomes

    return [walk_outcomes([_paper()], steps=2, walker=_walker())]


def _push_envelope(tmp: Path):
    from workbench.analysis.robustness import push_envelope
    from workbench.walk.options import PushParams

    return [push_envelope(_walker(), _paper(), [0.1], PushParams(torque=200.0), 5.0, settle_steps=2,
                          resolution=1000.0, upper=2000.0)]


def _robustness_run(tmp: Path):
    from workbench.analysis.montecarlo import DisturbanceModel, robustness_walks
    from workbench.walk.walker import Walker

    return [robustness_walks(Walker().engine("compiled"), None, DisturbanceModel(ground_sigma=0.01), 4, 3, seed=1)]


def _monte_carlo(tmp: Path):
    from workbench.analysis.robustness import model_error_monte_carlo

    return [model_error_monte_carlo(1, steps=2, spread=0.0)]


def _push_check(tmp: Path):
    from workbench.analysis.push_limits import push_check

    # the cycle itself (recovered at both onsets) and a push beyond the paper gains' reach (not recovered)
    return [push_check(_walker(), None, onsets=[0.0, 0.2], torque=0.0, settle_steps=2),
            push_check(_walker(), None, onsets=[0.1], signs=(1,), torque=700.0, settle_steps=2)]


def _push_frontier(tmp: Path):
    from workbench.analysis.push_limits import push_frontier

    return [push_frontier(_walker(), None, onsets=[0.1], magnitudes=[0.0, 50.0], torque_limits=[300.0, 600.0],
                          settle_steps=2)]


def _verification(tmp: Path):
    from conftest import paper_verification_quick

    # the quick verification of the paper's gains, shared with tests/analysis/test_verify.py (one run a session)
    return [paper_verification_quick()]


#: qualified class name -> tmp folder -> real instances (each a small run)
FACTORIES = {
    "workbench.walk.results.WalkResult": lambda tmp: [_walker().walk(2), _walker().walk(
        2, options=dataclasses.replace(_walker().options, max_step_time_factor=0.5))],
    "workbench.stability.orbit.SensitivityWalk": lambda tmp: [_step_map().walk(_paper(), 1)],
    "workbench.stability.cycle.FloquetResult": _floquet,
    "workbench.stability.hurwitz.HurwitzResult": _hurwitz,
    "workbench.stability.atlas.SliceMaps": _slice,
    "workbench.stability.atlas_walks.WalkOutcomes": _outcomes,
    "workbench.tune.frozen.TuneResult": lambda tmp: [_tune()],
    "workbench.tune.frozen.TuneStart": lambda tmp: list(_tune().starts),
    "workbench.tune.orbital.OrbitalResult": lambda tmp: [_orbital()],
    "workbench.tune.orbital.OrbitalStart": lambda tmp: list(_orbital().starts),
    "workbench.tune.robust.RobustResult": lambda tmp: [_robust()],
    "workbench.tune.robust.RobustStart": lambda tmp: list(_robust().starts),
    "workbench.export.library.ExportResult": _export,
    "workbench.sweep.run.SweepReport": _sweep,
    "workbench.analysis.robustness.PushEnvelope": _push_envelope,
    "workbench.analysis.robustness.MonteCarlo": _monte_carlo,
    "workbench.analysis.montecarlo.RobustnessRun": _robustness_run,
    "workbench.analysis.push_limits.PushCheck": _push_check,
    "workbench.analysis.push_limits.PushFrontier": _push_frontier,
    "workbench.analysis.verify.Verification": _verification,
}


def test_every_result_has_a_factory():
    assert set(RESULTS) == set(FACTORIES), (
        f"results without a factory here: {sorted(set(RESULTS) - set(FACTORIES))}; factories of no result: "
        f"{sorted(set(FACTORIES) - set(RESULTS))}")


def _check_vocabulary(r: Result, where: str) -> None:
    assert isinstance(r.status, str) and r.status, f"{where}: status {r.status!r}"
    assert isinstance(r.success, (bool, np.bool_)), f"{where}: success {r.success!r}"
    assert isinstance(r.message, str) and r.message.strip(), f"{where}: no message"
    assert "\n" not in r.message, f"{where}: the message is not one line: {r.message!r}"
    wall = r.wall_time_s
    assert isinstance(wall, float) and math.isfinite(wall) and wall >= 0, f"{where}: wall_time_s {wall!r}"
    s = r.summary()
    assert isinstance(s, dict) and tuple(s)[:len(VOCABULARY)] == VOCABULARY, f"{where}: summary starts {list(s)[:4]}"
    assert json.loads(json.dumps(s, allow_nan=False)) == s, f"{where}: the summary is not strict JSON"
    assert (s["status"], s["success"], s["message"]) == (r.status, bool(r.success), r.message)
    assert s["wall_time_s"] == pytest.approx(wall)
    text = r.report()
    assert isinstance(text, str) and text.strip(), f"{where}: empty report"


@pytest.mark.parametrize("qual", RESULTS)
def test_the_vocabulary_on_real_instances(qual, tmp_path):
    if qual not in FACTORIES:
        pytest.fail(f"{qual} has no factory (test_every_result_has_a_factory)")
    instances = FACTORIES[qual](tmp_path)
    assert instances, qual
    cls = CLASSES[qual]
    for k, r in enumerate(instances):
        assert type(r) is cls, f"{qual}: the factory built a {type(r).__name__}"
        _check_vocabulary(r, f"{qual}[{k}]")
    if callable(getattr(cls, "save", None)):
        saved = [r for r in instances if r.success] or instances
        path = saved[0].save(tmp_path / "saved" / "result")
        assert isinstance(path, Path) and path.is_file(), f"{qual}.save returned {path!r}"


def test_statuses_say_what_happened():
    """The vocabulary's values are honest on the instances above: a fall is not a success, an unsettled walk's
    multipliers are not a stable cycle, and a route's missing fields are None."""
    walk, fell = FACTORIES["workbench.walk.results.WalkResult"](None)
    assert walk.status == "completed" and walk.success and not fell.success and fell.status == "no_touchdown"
    full, fast, fd = _floquet(None)
    assert full.status == fast.status == "stable" and full.method == fast.method == "variational"
    assert fd.status == "not_settled" and not fd.success and fd.method == "finite_differences"
    assert fast.residual is None and fast.gsn is None and fd.gsn is None and full.gsn is not None
    tuned = _tune()
    assert tuned.success and tuned.gains is not None and tuned.wall_time_s >= tuned.build_time_s
