"""The sweep benchmark's push-envelope section (workbench sweep --bench) at the tiny scale: both routes run as
sweeps on two local workers, give the same table, and the ratios are quotients of the run's own figures. No timing
is asserted beyond being positive."""

from __future__ import annotations

import math

import pytest

pytest.importorskip("pyarrow")

from workbench.bench.sweep import bench_envelope  # noqa: E402


def test_the_push_envelope_by_both_routes_gives_one_table():
    res = bench_envelope("tiny", workers=2)
    assert res["rows_equal"] and res["rows_differing"] == [], res["rows_differing"]
    walk, batched = res["walk_route"], res["batched_route"]
    assert (walk["batched"], batched["batched"]) == (False, True)
    assert walk["walks"] == batched["walks"] == res["points"] > 0 and walk["counts"] == batched["counts"]
    for route in (walk, batched):
        for key in ("seconds", "walks_per_s", "cpu_s", "cpu_ms_per_walk"):
            assert math.isfinite(route[key]) and route[key] > 0, key
    assert res["speedup"] == batched["walks_per_s"] / walk["walks_per_s"]
    assert res["cpu_speedup"] == walk["cpu_ms_per_walk"] / batched["cpu_ms_per_walk"]
    assert set(res["load_average"]) == {"before", "after_walk_route", "after_batched_route"}
