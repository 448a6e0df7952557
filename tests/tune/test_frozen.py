"""The Ipopt search of the surface parameters: statuses are honest, margins are re-checked, gains round-trip."""

from __future__ import annotations

import importlib

import numpy as np
import pytest

from workbench.core.errors import ParameterError
from workbench.model.control import SurfaceGains
from workbench.stability import frozen as st

tn = importlib.import_module("workbench.tune.frozen")  # `workbench.tune.frozen` the attribute is the function wb.tune


def test_hurwitz_determinants_agree_with_routh(rng):
    import casadi as ca

    from workbench.tune.nlp import hurwitz_determinants

    b = ca.SX.sym("b", 7)
    dets = ca.Function("d", [b], [hurwitz_determinants(b)])
    routh = ca.Function("r", [b], [st.routh_expr(b)])
    for _ in range(500):
        pairs = [complex(rng.uniform(-5, 1), rng.uniform(0, 9)) for _ in range(2)]
        roots = np.r_[rng.uniform(-10, 2, 2), pairs, np.conj(pairs)]
        poly = np.real(np.poly(roots))
        hurwitz = np.max(roots.real) < 0
        with np.errstate(divide="ignore", invalid="ignore"):
            by_routh = bool(st.hurwitz_verdict(np.array(routh(poly)).ravel()))
        by_dets = bool(np.all(poly > 0) and np.all(np.array(dets(poly)).ravel() > 0))
        if abs(np.max(roots.real)) > 1e-6:
            assert by_routh == hurwitz == by_dets, f"roots {roots}: routh {by_routh}, dets {by_dets}"


def test_small_tune_is_rechecked_by_eigenvalues(gait, biped):
    # 150 iterations were too few for either start here (both Maximum_Iterations_Exceeded): the checks below never
    # ran; with 400 one start converges (measured: margin +2.149 1/s, paper's -3.446 1/s)
    res = tn.tune(gait, biped, tn.TuneOptions(samples=12, starts=2, seed=1, dense_samples=300, max_iter=400))
    assert len(res.starts) == 2
    assert res.success, res.message
    if res.success:
        S = st.stability_analysis(gait, biped)
        dense = S.margin_fn(300)(res.gains)
        assert res.margin == pytest.approx(dense, abs=1e-9), "TuneResult.margin is the dense eigenvalue margin"
        assert res.margin > res.paper_margin, "the tuned margin should beat the paper's gains"
        lo, hi = tn.TuneBounds().arrays()
        v = res.gains.as_vector()[:12]
        assert np.all(v >= lo - 1e-6) and np.all(v <= hi + 1e-6), "gains within the bounds"
        assert np.all(np.asarray(res.gains.lam0) * np.asarray(res.gains.alpha0) >= -1e-6), "same-sign constraint"
        assert res.det_M_range[0] >= 0.5 - 1e-6 or res.det_M_range[1] <= -0.5 + 1e-6, "|det M| bound"
    summary = res.summary()
    assert summary["starts"] == 2 and summary["success"] == res.success and "tune:" in res.report()
    assert np.array_equal([summary["margin"]], [res.margin], equal_nan=True)


def test_failed_solve_is_a_status(gait, biped):
    res = tn.tune(gait, biped, tn.TuneOptions(samples=12, starts=1, max_iter=2, dense_samples=50))
    assert not res.success and res.gains is None and res.status == "failed"
    assert "Maximum_Iterations_Exceeded" in res.message
    with pytest.raises(ParameterError, match="`gains` is None"):
        res.save("never-written.json")


def test_gains_json_round_trip(tmp_path):
    g = SurfaceGains(lam_a=(10, 20, 30, 40), lam0=-5.0, alpha0=-2.0, eta=(50, 60, 70, 80))
    path = g.save(tmp_path / "sub" / "gains.json")
    assert SurfaceGains.load(path) == g


def test_eta_rule(gait, biped):
    eta, info = tn.eta_rule(SurfaceGains.paper(), gait, biped, tn.EtaRule(reach_fraction=0.2))
    assert eta.shape == (4,) and np.all(eta >= 5.0) and np.all(eta <= 400.0)
    assert info["peak_robust_torque_Nm"] <= 200.0 + 1e-6 or np.all(eta == 5.0)
    with pytest.raises(ParameterError, match="`reach_fraction`=0"):
        tn.EtaRule(reach_fraction=0.0)
    with pytest.raises(ParameterError, match="`eta_max`=1"):
        tn.EtaRule(eta_min=5.0, eta_max=1.0)


def test_bad_arguments():
    with pytest.raises(ParameterError, match="`starts`=0"):
        tn.TuneOptions(starts=0)
    with pytest.raises(ParameterError, match="`hessian`"):
        tn.TuneOptions(hessian="bfgs")
    with pytest.raises(ParameterError, match="`options` must be a TuneOptions"):
        tn.tune(options={"starts": 2})
    with pytest.raises(ParameterError, match="`bounds.lam_a`"):
        tn.TuneBounds(lam_a=(0.0, 10.0))


def test_cli_registers_tune():
    from workbench.cli import build_parser
    from workbench.cli import tune as tune_cli

    args = build_parser().parse_args(["tune", "--samples", "20", "--starts", "1", "--out", "x.json"])
    assert args.samples == 20 and args.starts == 1 and args.func is tune_cli._run_cli


@pytest.mark.slow
def test_cli_verify_walks(tmp_path):
    pytest.importorskip("workbench.walk.walker")
    from workbench.cli import main

    rc = main(["tune", "--criterion", "frozen", "--samples", "50", "--starts", "2", "--out", str(tmp_path / "g.json"),
               "--verify"])
    assert rc in (0, 3) and (tmp_path / "g.json").exists()


def test_gains_file_errors(tmp_path):
    from workbench.core.errors import ConfigError

    bad = tmp_path / "bad.json"
    bad.write_text("[1, 2]")
    with pytest.raises(ConfigError, match="must hold a JSON object"):
        SurfaceGains.load(bad)
    bad.write_text('{"lam_a": [1, 1, 1, 1], "gamma": 3}')
    with pytest.raises(ConfigError, match=r"unknown key\(s\) \['gamma'\]"):
        SurfaceGains.load(bad)
    with pytest.raises(ConfigError, match="cannot be read as JSON"):
        SurfaceGains.load(tmp_path / "missing.json")
