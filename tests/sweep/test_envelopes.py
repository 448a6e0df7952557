"""The envelope sweeps (workbench sweep --envelopes): the specs under sweeps/envelopes are valid at every scale, the
largest recovered push is the contiguous one from zero, and (slow) a tiny run writes every table, figure and number."""

from __future__ import annotations

import json

import pytest

pytest.importorskip("pyarrow")

from workbench.sweep.envelopes import ENVELOPES, envelope_spec, model_error_summary, push_curves  # noqa: E402


@pytest.fixture(scope="module")
def full() -> dict:
    return {name: len(envelope_spec(name, "full")) for name in ENVELOPES}


@pytest.mark.parametrize("scale", ["quick", "tiny"])
def test_every_envelope_spec_is_valid_and_scaled_down(scale, full):
    sizes = {name: len(envelope_spec(name, scale)) for name in ENVELOPES}
    assert all(0 < sizes[n] <= full[n] for n in ENVELOPES), sizes
    push = envelope_spec("push", scale)
    assert {"controller.torso_acceleration", "options.pinned", "push.sign", "push.start", "push.torque"} \
        <= set(push.axis_names)
    mc = envelope_spec("model_error_20", scale)
    assert mc.kind == "random" and "model" in mc.base and len(mc.axis_names) == 9


def _row(accel, pinned, sign, onset, torque, recovered, applied=True):
    return {"controller.torso_acceleration": accel, "options.pinned": pinned, "push.sign": sign,
            "push.start": onset, "push.torque": torque, "recovered": recovered, "push_applied": applied}


def test_a_push_that_never_acted_is_neither_a_recovery_nor_a_failure():
    """The zero magnitude's row (push_applied False, recovered None) does not end the contiguous run at 0."""
    rows = [_row("model", True, 1, 0.1, 0.0, None, False), _row("model", True, 1, 0.1, 100.0, True),
            _row("model", True, 1, 0.1, 200.0, False)]
    (c,) = push_curves(rows)
    assert (c["largest_recovered"], c["first_failure"], c["largest_any"]) == (100.0, 200.0, 100.0)


def test_the_largest_recovered_push_is_the_contiguous_one_from_zero():
    rows = [_row("model", True, 1, 0.1, m, ok) for m, ok in
            [(0.0, True), (100.0, True), (200.0, True), (300.0, False), (400.0, True), (500.0, False)]]
    rows += [_row("model", True, -1, 0.1, m, ok) for m, ok in [(0.0, True), (100.0, False), (200.0, False)]]
    (back, fwd) = push_curves(rows)
    assert (fwd["sign"], fwd["largest_recovered"], fwd["first_failure"], fwd["largest_any"]) == (1, 200.0, 300.0,
                                                                                                  400.0)
    assert (back["sign"], back["largest_recovered"], back["grid_max"]) == (-1, 0.0, 200.0)


def test_model_error_summary_counts_and_shift():
    rows = [{"status": "completed", "last_step_torso_deg": 5.5}, {"status": "completed", "last_step_torso_deg": 4.5},
            {"status": "lift_off", "last_step_torso_deg": None}]
    s = model_error_summary(rows, 5.0)
    assert s["walked"] == 2 and s["walked_fraction"] == pytest.approx(2 / 3)
    assert s["torso_shift_deg_mean"] == pytest.approx(0.0) and s["torso_shift_deg_std"] == pytest.approx(0.5)
    assert s["counts"] == {"completed": 2, "lift_off": 1}


@pytest.mark.slow
def test_a_tiny_envelope_run_writes_every_table_figure_and_number(tmp_path):
    from workbench.cli import main

    out = tmp_path / "envelopes"
    assert main(["sweep", "--envelopes", "--scale", "tiny", "--out", str(out), "--workers", "0", "--quiet"]) == 0
    for name in ENVELOPES:
        assert (out / name / "results.parquet").is_file() and (out / name / "sweep.json").is_file()
    for png in ("push_envelope.png", "push_curves.png", "model_error.png", "gain_atlas.png"):
        assert (out / png).stat().st_size > 10_000, png
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary) >= {"sweeps", "push", "model_error", "gain_atlas"}
    assert summary["gain_atlas"]["sweep_margin_vs_margin_slice_max_abs_diff"] < 1e-9
    assert "Robustness envelopes" in (out / "README.md").read_text()
    # again: every point done, only the figures and numbers are redrawn
    assert main(["sweep", "--envelopes", "--scale", "tiny", "--out", str(out), "--workers", "0", "--quiet"]) == 0
    assert all(json.loads((out / n / "sweep.json").read_text())["runs"][-1]["walked"] == 0 for n in ENVELOPES)


@pytest.mark.slow
def test_the_tiny_envelopes_on_a_dask_local_cluster_give_the_local_rows(tmp_path):
    distributed = pytest.importorskip("distributed")
    from workbench.sweep.envelopes import run_envelopes
    from workbench.sweep.run import read_results

    run_envelopes(tmp_path / "local", workers=2, scale="tiny")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as c:
        summary = run_envelopes(tmp_path / "dask", scheduler=c.scheduler_address, scale="tiny")
    assert {v["route"] for v in summary["sweeps"].values()} == {"dask"}
    for name in ENVELOPES:
        rows = [[{k: v for k, v in r.items() if k != "wall_time_s"} for r in read_results(tmp_path / route / name)[0]
                 .to_pylist()] for route in ("local", "dask")]
        assert rows[0] == rows[1], name
