"""Sweep workers share the compiled-code cache: processes that compile the same library at the same moment (released
together by a barrier) all succeed and leave one valid entry; a sweep whose workers start on an empty cache builds
the walk library concurrently and walks every point (slow: a real build)."""

from __future__ import annotations

import json
import multiprocessing as mp
from pathlib import Path

import numpy as np
import pytest

from workbench.codegen import cache as codegen

pytestmark = [pytest.mark.codegen, pytest.mark.skipif(codegen.find_compiler() is None, reason="no C compiler")]


def _tiny():
    import casadi as ca

    x = ca.SX.sym("x", 2)
    return ca.Function("tiny_sweep", [x], [ca.vertcat(ca.sin(x[0]) * x[1], x[0] ** 2 + ca.exp(x[1]))], ["x"], ["y"])


def _compile_at_once(cache: str, barrier, queue) -> None:
    """One worker: wait for the others, then compile the same library as they do, and report what it got."""
    try:
        f = _tiny()
        barrier.wait(timeout=60)
        lib = codegen.compile_library([f], "tiny_sweep", cache_dir=cache)
        y = np.array(lib.functions["tiny_sweep"](np.array([0.3, -0.2])), dtype=float).ravel().tolist()
        queue.put(json.dumps({"ok": not lib.fallback, "path": str(lib.path), "y": y, "message": lib.message}))
    except Exception as err:  # noqa: BLE001 - reported to the test
        queue.put(json.dumps({"ok": False, "message": f"{type(err).__name__}: {err}"}))


def test_workers_compiling_the_same_library_at_the_same_moment_all_succeed(tmp_path):
    ctx = mp.get_context("spawn")
    n = 4
    barrier, queue = ctx.Barrier(n), ctx.Queue()
    procs = [ctx.Process(target=_compile_at_once, args=(str(tmp_path), barrier, queue)) for _ in range(n)]
    for p in procs:
        p.start()
    results = [json.loads(queue.get(timeout=240)) for _ in procs]
    for p in procs:
        p.join(timeout=60)
        assert p.exitcode == 0
    assert all(r["ok"] for r in results), [r["message"] for r in results]
    assert len({r["path"] for r in results}) == 1
    expected = np.array(_tiny()(np.array([0.3, -0.2])), dtype=float).ravel()
    for r in results:
        np.testing.assert_allclose(r["y"], expected, rtol=1e-14)
    entries = sorted(Path(tmp_path).glob("tiny_sweep-*"))
    assert len(entries) == 1 and not sorted(Path(tmp_path).glob(".tiny_sweep-*")), list(Path(tmp_path).iterdir())


@pytest.mark.slow
def test_a_sweep_on_an_empty_cache_builds_in_every_worker_and_walks(tmp_path, monkeypatch):
    pytest.importorskip("pyarrow")
    from workbench.sweep.run import read_results, run_sweep
    from workbench.sweep.spec import parse_spec

    monkeypatch.setenv(codegen.CACHE_ENV, str(tmp_path / "cache"))  # the spawned workers inherit it
    spec = parse_spec({"steps": 4, "sweep": {"batch": 1, "axes": {"gains.eta": [40.0, 41.0, 42.0, 43.0]}}})
    run_sweep(spec, tmp_path / "out", workers=2)
    table, _ = read_results(tmp_path / "out")
    assert table.column("status").to_pylist() == ["completed"] * 4
    assert len(sorted((tmp_path / "cache").glob("fastwalk_model-*"))) == 1
