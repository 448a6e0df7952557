"""The sweep's two routes to a row: the batched route (the points of a batch that share a compiled walk and options in
one FastWalk.walk_many call, rows read from the WalkBatch) and the walk route (one WalkResult per point) give the
same rows, column for column and type for type, on pushed points, pushes that never act, falls and points refused
before walking; the batch sizes do not change a row; CVODES points, Floquet or margin specs and a failing walk_many
call take the walk route."""

from __future__ import annotations

import pytest

from workbench.sweep import evaluate
from workbench.sweep.evaluate import COLUMNS, evaluate_batch
from workbench.sweep.spec import parse_spec
from workbench.walk.compiled.fastwalk import FastWalk

# 32 walks of 8 steps: no push, pushes that act in step 3 (both signs, onsets early and after the usual touchdown,
# small to far too large), pinned and point foot
PUSHES = parse_spec({"steps": 8, "gains": {"F0": 1500.0}, "push": {"step": 3, "duration": 0.02},
                     "sweep": {"last": 3, "axes": {"options.pinned": [True, False], "push.sign": [1, -1],
                                        "push.start": [0.05, 0.45], "push.torque": [0.0, 150.0, 700.0, 3000.0]}}},
                    source="pushes")
# points refused before any walk (an unreachable gait, a singular M of eq 31 or its fall) beside ones that walk
FAILURES = parse_spec({"steps": 4, "push": {"step": 2},
                       "sweep": {"axes": {"gait.hip_height_mid": [0.78, 0.95], "gains.alpha0": [14.0, -200.0],
                                          "push.torque": [0.0, 700.0]}}}, source="failures")
_TIMING = "wall_time_s"


def _rows(spec, batched: bool, size: int) -> list[dict]:
    points = list(enumerate(spec.points()))
    rows = []
    for i in range(0, len(points), size):
        rows += evaluate_batch(spec.normalized(), points[i:i + size], batched=batched)
    return rows


def _same(a: list[dict], b: list[dict]) -> None:
    assert len(a) == len(b)
    for ra, rb in zip(a, b):
        assert set(ra) == set(rb) == set(COLUMNS) | set(ra) - set(COLUMNS)
        for key in ra:
            if key == _TIMING:
                continue
            assert (type(ra[key]), ra[key]) == (type(rb[key]), rb[key]), f"point {ra['point']}, column {key}"


@pytest.fixture
def calls(monkeypatch):
    """The sizes of the walk_many calls made, and the walk route made to fail if it is taken."""
    sizes = []
    real = FastWalk.walk_many

    def walk_many(self, gains, *args, **kwargs):
        sizes.append(len(gains))
        return real(self, gains, *args, **kwargs)

    monkeypatch.setattr(FastWalk, "walk_many", walk_many)
    return sizes


def _forbid_walk_route(monkeypatch):
    def walk_route(*args, **kwargs):
        raise AssertionError("the walk route was taken")

    monkeypatch.setattr(evaluate, "_evaluate_point", walk_route)


@pytest.mark.filterwarnings("ignore:`lam0:UserWarning")
@pytest.mark.parametrize("spec", [PUSHES, FAILURES], ids=lambda s: s.source)
def test_the_batched_route_gives_the_walk_routes_rows(spec, calls, monkeypatch):
    walked = _rows(spec, batched=False, size=64)
    assert not calls, "the walk route called walk_many"
    _forbid_walk_route(monkeypatch)
    batched = _rows(spec, batched=True, size=64)
    assert calls and max(calls) > 1, calls  # batched: many walks per walk_many call
    _same(walked, batched)
    statuses = {r["status"] for r in walked}
    if spec is PUSHES:
        assert "completed" in statuses and statuses & {"lift_off", "fell", "tripped"}, statuses
        assert {r["recovered"] for r in walked} == {True, False, None}
        assert {r["push_applied"] for r in walked} == {True, False}
        assert all(r["mean_torso_deg"] is not None and r["peak_grf_y_N"] > 0 for r in walked)
    else:
        assert "invalid" in statuses and "completed" in statuses, statuses
        assert statuses & {"singular_M", "fell", "diverged", "lift_off", "tripped", "no_touchdown"}, statuses


def test_batch_sizes_do_not_change_a_row(calls, monkeypatch):
    one, all_ = _rows(PUSHES, batched=True, size=1), _rows(PUSHES, batched=True, size=32)
    assert set(calls) == {1, 16}  # 16 walks per compiled walk and options (pinned or not)
    _same(one, all_)
    calls.clear()
    monkeypatch.setattr(evaluate, "WALKS_PER_CALL", 5)  # a group larger than a call walks in several calls
    _same(one, _rows(PUSHES, batched=True, size=32))
    assert calls == [5, 5, 5, 1] * 2


def test_a_failing_walk_many_call_gives_each_point_its_walk_route_row(monkeypatch):
    expected = _rows(PUSHES, batched=False, size=32)

    def broken(self, *args, **kwargs):
        raise RuntimeError("a batch that cannot be walked")

    monkeypatch.setattr(FastWalk, "walk_many", broken)
    _same(expected, _rows(PUSHES, batched=True, size=32))


@pytest.mark.parametrize("extra", [{"options": {"method": "cvodes"}}, {"sweep": {"measures": ["walk", "margin"]}}],
                         ids=["cvodes", "margin"])
def test_cvodes_points_and_margin_specs_take_the_walk_route(calls, extra):
    data = {"steps": 2, "gains": {"F0": 1500.0}, "push": {"step": 2},
            "sweep": {"axes": {"push.torque": [0.0, 100.0]}}}
    for key, value in extra.items():
        data[key] = {**data.get(key, {}), **value}
    spec = parse_spec(data)
    rows = _rows(spec, batched=True, size=2)
    assert not calls and [r["status"] for r in rows] == ["completed", "completed"]
    if "sweep" in extra:
        assert all(r["frozen_margin"] is not None for r in rows)


def test_run_sweep_refuses_a_batched_that_is_not_a_bool(tmp_path):
    from workbench.core.errors import ConfigError
    from workbench.sweep.run import run_sweep

    with pytest.raises(ConfigError, match=r"`batched`='yes' must be True or False"):
        run_sweep(PUSHES, tmp_path / "out", workers=0, batched="yes")
    assert not (tmp_path / "out").exists()
