"""`workbench bench` (workbench.bench): every section runs at small sizes and returns the keys of results/bench.json
with finite positive timings, its ratios are quotients of the same run's figures, and the JSON is written atomically.
No timing is asserted beyond being positive."""

from __future__ import annotations

import json
import math
import shutil
import statistics
from pathlib import Path

import pytest

from workbench import bench as wb_bench
from workbench import cli
from workbench.codegen import cache as codegen
from workbench.core.progress import Progress

RESULTS = Path(__file__).resolve().parents[2] / "results" / "bench.json"
needs_cc = pytest.mark.skipif(codegen.find_compiler() is None, reason="no C compiler")


@pytest.fixture(scope="module")
def shape() -> dict:
    """The committed figures: the keys every run must write."""
    if not RESULTS.is_file():
        pytest.skip("results/bench.json is not there")
    return json.loads(RESULTS.read_text())


def _positive(value, what):
    assert isinstance(value, (int, float)) and math.isfinite(value) and value > 0, f"{what} = {value!r}"


@pytest.fixture(scope="module")
def walk_figures():
    return wb_bench.bench_walk(steps=2, repeats=2)


def test_walk_section(walk_figures, shape):
    walks = walk_figures
    assert set(walks) == set(shape["walk"])
    for label, w in walks.items():
        assert set(w) == set(shape["walk"][label]), label
        for key in ("compiled_median_s", "cvodes_s", *(["lsoda_s"] if label == "nominal" else [])):
            _positive(w[key], f"{label}.{key}")
        assert len(w["compiled_times_s"]) == wb_bench.walk.WALK_TIMINGS
        assert w["compiled_median_s"] == statistics.median(w["compiled_times_s"])
        assert w["cvodes_over_compiled"] == w["cvodes_s"] / w["compiled_median_s"]
        assert w["compiled_status"] == w["cvodes_status"] == "completed" and w["steps_compared"] == 2
        assert w["max_touchdown_time_difference_s"] < 1e-6, "the compiled and CVODES walks disagree"
    nominal = walks["nominal"]
    assert nominal["lsoda_over_compiled"] == nominal["lsoda_s"] / nominal["compiled_median_s"]
    assert nominal["lsoda_steps"] == 2 and nominal["lsoda_rhs_calls"] > 0


def test_lsoda_baseline_finds_the_same_touchdowns():
    walker = wb_bench.walk.reference_walker()
    times, nfev = wb_bench.lsoda_walk(walker, wb_bench.walk.WALK_GAINS["nominal"], 2)
    ref = walker.walk(2)
    assert nfev > 0 and times.shape == (2,)
    assert max(abs(times - ref.steps.step_time)) < 1e-5, "LSODA's step times are not the walk's"


@needs_cc
@pytest.mark.codegen
@pytest.mark.slow  # 20 to 45 s of gcc: the library every other test loads is this build of these sources (cache key)
def test_fastwalk_cold_compile_time():
    _positive(wb_bench.bench_fastwalk_compile(), "compile_fastwalk_cold_s")


@needs_cc
@pytest.mark.codegen
def test_dynamics_section(tmp_path, shape):
    out = wb_bench.bench_dynamics(repeats=2, inner=200, python_inner=20, cache_dir=tmp_path)
    assert not out["fallback"], out.get("message")
    assert set(out) == set(shape["dynamics"])
    for key in ("c_loop_ns", "external_map_ns", "interpreter_map_ns", "external_python_ns", "interpreter_python_ns"):
        _positive(out[key], key)
    assert out["c_loop_ns"] == statistics.median(out["c_loop_ns_all"]) and len(out["c_loop_ns_all"]) == 2
    assert out["speedup_c_vs_interpreter_map"] == out["interpreter_map_ns"] / out["c_loop_ns"]
    assert out["speedup_external_vs_interpreter_python"] == out["interpreter_python_ns"] / out["external_python_ns"]
    assert out["max_abs_difference"] < 1e-9 and out["c_loop_max_abs_difference"] < 1e-9, "compiled != interpreter"


@needs_cc
@pytest.mark.codegen
def test_compile_section(tmp_path, shape):
    out = wb_bench.bench_compile(cache_dir=tmp_path)
    assert set(out) == set(shape["compile"])
    for label, c in out.items():
        assert set(c) == set(shape["compile"][label]) and not c["fallback"], label
        assert c["functions"] == shape["compile"][label]["functions"]
        _positive(c["compile_time_s"], f"{label}.compile_time_s")
        _positive(c["codegen_time_s"], f"{label}.codegen_time_s")


def test_tune_section(shape):
    out = wb_bench.bench_tune(repeats=1, samples=(50,))
    assert set(out) == set(shape["tune"]) and set(out["tune"]) == {"50"}
    t = out["tune"]["50"]
    assert set(t) == set(shape["tune"]["tune"]["50"])
    assert t["success"], t["status"]
    _positive(t["solve_s"], "solve_s")
    assert t["solve_s"] == statistics.median(t["times_s"]) and math.isfinite(t["margin_checked"])
    assert isinstance(out["build_s"], float) and out["build_s"] >= 0  # 0 where this process built it already
    assert set(out["margin_eval"]) == set(shape["tune"]["margin_eval"])
    margins = set()
    for method, m in out["margin_eval"].items():
        assert set(m) == set(shape["tune"]["margin_eval"][method]) and m["samples"] == 200
        _positive(m["median_s"], f"margin_eval.{method}.median_s")
        margins.add(round(m["margin_paper_gains"], 9))
    assert len(margins) == 1, f"the two margin routes disagree: {margins}"


@needs_cc
@pytest.mark.codegen
@pytest.mark.skipif(shutil.which("make") is None, reason="needs make")
def test_export_section(tmp_path):
    out = wb_bench.bench_export(tmp_path / "export", cflags="-std=c99 -O0")
    assert out["golden_passed"] and out["golden_cases"] > 0 and out["functions"] > 10
    _positive(out["generate_time_s"], "generate_time_s")
    _positive(out["make_time_s"], "make_time_s")
    assert (tmp_path / "export" / "libbiped.a").is_file()


def _fake_sections(monkeypatch, shape, fail_tune=False):
    """The sections replaced by the committed figures (the orchestration is tested, not the timings)."""
    monkeypatch.setattr(wb_bench, "bench_fastwalk_compile", lambda walker=None: shape["compile_fastwalk_cold_s"])
    monkeypatch.setattr(wb_bench, "bench_walk", lambda steps, repeats, walker=None, progress=None: shape["walk"])
    monkeypatch.setattr(wb_bench, "bench_flags", lambda **kw: shape["flags"])
    monkeypatch.setattr(wb_bench, "bench_dynamics", lambda **kw: shape["dynamics"])
    monkeypatch.setattr(wb_bench, "bench_compile", lambda **kw: shape["compile"])

    def tune(**kw):
        if fail_tune:
            raise KeyboardInterrupt
        return shape["tune"]

    monkeypatch.setattr(wb_bench, "bench_tune", tune)
    monkeypatch.setattr(wb_bench, "bench_throughput", lambda *a, **kw: shape["throughput"])
    monkeypatch.setattr(wb_bench, "bench_floquet", lambda **kw: shape["floquet"])
    monkeypatch.setattr(wb_bench, "bench_orbital_tune", lambda **kw: shape["orbital_tune"])
    monkeypatch.setattr(wb_bench, "bench_robustness", lambda *a, **kw: shape["robustness"])
    monkeypatch.setattr(wb_bench, "reference_walker", lambda: None)


def test_bench_writes_every_section_as_one_json(monkeypatch, tmp_path, shape):
    _fake_sections(monkeypatch, shape)
    out = tmp_path / "bench.json"
    reports = []
    res = wb_bench.bench(out, quick=True, progress=reports.append)
    assert all(isinstance(r, Progress) for r in reports) and str(reports[-1]) == f"wrote {out}"
    assert set(res) == set(shape), "the top-level keys changed"
    assert json.loads(out.read_text()) == json.loads(json.dumps(res, default=float))
    assert res["quick"] is True and res["repeats"] == 1 and res["walk_steps"] == 10
    assert {"platform", "cpus", "casadi", "workbench", "compiler"} <= set(res["machine"])
    old = out.read_bytes()
    _fake_sections(monkeypatch, shape, fail_tune=True)
    with pytest.raises(KeyboardInterrupt):
        wb_bench.bench(out, quick=True, progress=None)
    assert out.read_bytes() == old and [p.name for p in tmp_path.iterdir()] == ["bench.json"], "a stopped run wrote"


def test_bench_command_writes_out(monkeypatch, tmp_path, shape, capsys):
    _fake_sections(monkeypatch, shape)
    out = tmp_path / "sub" / "b.json"
    assert cli.main(["bench", "--quick", "--repeats", "2", "--out", str(out)]) == 0
    res = json.loads(out.read_text())
    assert set(res) == set(shape) and res["repeats"] == 2
    assert f"wrote {out}" in capsys.readouterr().out


def test_floquet_section():
    from workbench.bench.orbit import bench_floquet

    out = bench_floquet(repeats=1)
    for key in ("finite_differences_s", "exact_cold_s", "exact_warm_s"):
        _positive(out[key], key)
    assert out["fd_over_exact_warm"] == out["finite_differences_s"] / out["exact_warm_s"]
    # both routes linearise the same cycle
    assert out["spectral_radius_difference"] < 1e-5 and out["spectral_radius_exact"] < 1


def test_orbital_tune_section_quick():
    from workbench.bench.orbit import bench_orbital_tune

    out = bench_orbital_tune(quick=True)
    _positive(out["time_s"], "time_s")
    assert out["success"] and out["starts"] == 1 and len(out["per_start"]) == 1
    assert out["spectral_radius"] < 0.7285
