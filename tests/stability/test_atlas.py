"""Gain-space maps (workbench.stability.atlas, atlas_walks), the tuner's active constraints (tune_active) and the
robustness sweeps (robustness): the batch margin equals the one-at-a-time margin, slices lay gains out as documented,
walk outcomes equal Walker's verdicts."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from workbench.core.errors import ParameterError
from workbench.model.control import SurfaceGains
from workbench.model.params import BipedParams
from workbench.stability.atlas import (
    OUTCOMES,
    GainSlice,
    MarginBatch,
    axis_columns,
    compare_criteria,
    margin_slice,
    spectral_radii,
    walk_outcomes,
)
from workbench.stability.frozen import stability_analysis

PAPER = SurfaceGains.paper()


def random_gains(rng, k: int) -> np.ndarray:
    """k packed gain vectors with the surface parameters drawn over the tuner's bounds (per joint)."""
    G = np.tile(PAPER.as_vector(), (k, 1))
    G[:, 0:4] = rng.uniform(1.0, 60.0, (k, 4))
    G[:, 4:8] = rng.uniform(-300.0, 300.0, (k, 4))
    G[:, 8:12] = rng.uniform(-40.0, 40.0, (k, 4))
    return G


@pytest.fixture(scope="module")
def batch() -> MarginBatch:
    return MarginBatch(samples=200, chunk=16)  # a small chunk: the 40 gain sets below span three calls, one padded


@pytest.mark.parametrize("method", ["certified", "eig"])
def test_batch_margin_equals_margin_fn(batch, rng, method):
    G = random_gains(rng, 40)
    G[0] = PAPER.as_vector()
    one = stability_analysis().margin_fn(200, method=method)
    expected = np.array([one(g) for g in G])
    got = MarginBatch(samples=200, method=method, chunk=16)(G) if method == "eig" else batch(G)
    assert got.shape == (40,)
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)
    assert got[0] == pytest.approx(-3.4459, abs=1e-3)  # the paper's gains (docs/conventions.md)


def test_batch_margin_of_one_vector_and_bad_shape(batch):
    assert batch(PAPER.as_vector()).shape == (1,)
    with pytest.raises(ParameterError, match="packed gain vectors"):
        batch(np.zeros((3, 5)))


def test_batch_det_M_and_matrices(batch, rng):
    S = stability_analysis()
    G = random_gains(rng, 5)
    d = batch.det_M(G)
    c = S.coefficients(batch.ts)
    for k in (0, 4):
        ref = np.array(S.det_M_compact.map(batch.ts.size)(c, G[k])).ravel()
        np.testing.assert_allclose(d[k], ref, rtol=1e-13, atol=1e-13)
    r = batch.det_M_range(G)
    np.testing.assert_array_equal(r, np.stack([d.min(axis=1), d.max(axis=1)], axis=1))
    A = batch.matrices(G[:2])
    assert A.shape == (2, batch.ts.size, 6, 6)
    np.testing.assert_allclose(A[1], S.matrices(S.data(batch.ts), G[1]), rtol=1e-9, atol=1e-9)


def test_axis_columns():
    assert axis_columns("lam_a") == [0, 1, 2, 3]
    assert axis_columns("lam_a2") == axis_columns("lam_a_2") == [1]
    assert axis_columns("lam0_4") == [7]
    assert axis_columns("alpha0") == [8, 9, 10, 11]
    for bad in ("lam04", "alpha0_5", "F0", "gamma"):
        with pytest.raises(ParameterError, match="slice axis"):
            axis_columns(bad)


def test_gain_slice_layout():
    sl = GainSlice("lam0", [0.0, 50.0, 100.0], "alpha0_2", [-1.0, 2.0])
    G = sl.matrix()
    assert sl.shape == (2, 3) and G.shape == (6, 21)
    for k in range(G.shape[0]):
        i, j = np.unravel_index(k, sl.shape)
        np.testing.assert_array_equal(G[k], sl.gains(i, j).as_vector())
        assert np.all(G[k, 4:8] == sl.x[j]) and G[k, 9] == sl.y[i]
        assert G[k, 8] == PAPER.alpha0[0]  # off the axes: the base
    xs, ys = sl.coordinates(PAPER)
    assert xs.tolist() == [143.0] * 4 and ys.tolist() == [14.0] * 4
    assert sl.contains(sl.gains(1, 2), exact=True)
    assert not sl.contains(dataclasses.replace(PAPER, lam_a=(30.0, 7.0, 7.0, 7.0)))
    with pytest.raises(ParameterError, match="same gains"):
        GainSlice("lam0", [1.0], "lam0_1", [2.0])
    with pytest.raises(ParameterError, match="finite"):
        GainSlice("lam0", [], "alpha0", [1.0])


def test_margin_slice_maps(batch):
    sl = GainSlice("lam0", np.linspace(-200, 200, 5), "alpha0", np.linspace(-20, 20, 4))
    maps = margin_slice(sl, batch)
    assert maps.margin.shape == maps.det_M_min.shape == maps.same_sign.shape == (4, 5) and maps.points == 20
    np.testing.assert_allclose(maps.margin.ravel(), batch(sl.matrix()), atol=0)
    G = sl.matrix()
    np.testing.assert_array_equal(maps.same_sign.ravel(), G[:, 4] * G[:, 8] >= 0)
    assert np.all(maps.det_M_min <= maps.det_M_max) and np.all(maps.min_abs_det_M >= 0)
    assert maps.wall_time_s > 0


def _singular_alpha0(batch) -> float:
    """An alpha0 (equal on all joints) for which det M of eq 31 changes sign along the gait."""
    a = np.linspace(0.5, 1.5, 401)
    G = np.tile(PAPER.as_vector(), (a.size, 1))
    G[:, 8:12] = a[:, None]
    r = batch.det_M_range(G)
    inside = np.flatnonzero((r[:, 0] < 0) & (r[:, 1] > 0))
    assert inside.size, "no alpha0 in [0.5, 1.5] makes det M change sign"
    return float(a[inside[inside.size // 2]])


def test_walk_outcomes_match_walker(batch, rng, walker):
    gains = [PAPER, dataclasses.replace(PAPER, lam0=(-143.0,) * 4, check_sign=False)]
    gains += [SurfaceGains.from_vector(g, check_sign=False) for g in random_gains(rng, 4)]
    gains.append(dataclasses.replace(PAPER, alpha0=(_singular_alpha0(batch),) * 4))
    out = walk_outcomes(gains, 6, walker)
    assert out.statuses[0] == "completed" and out.steps_completed[0] == 6
    assert out.statuses[-1] == "singular_M" and out.steps_completed[-1] == 0
    for g, status, steps in zip(gains[:-1], out.statuses[:-1], out.steps_completed[:-1]):
        r = walker.walk(6, g)
        assert (status, steps) == (r.status, r.steps_completed)
    assert set(out.statuses) <= set(OUTCOMES) and out.walks_per_second > 0 and out.engine == "compiled"
    assert sum(out.counts().values()) == len(gains)
    assert out.codes()[0] == OUTCOMES.index("completed")
    matrix = walk_outcomes(np.array([g.as_vector() for g in gains[:2]]), 6, walker)
    assert matrix.statuses.tolist() == out.statuses[:2].tolist()


def test_spectral_radii(walker):
    from workbench.stability.poincare import floquet

    bad = dataclasses.replace(PAPER, lam_a=(35.0, 30.0, 7.0, 7.0))  # lifts off (notebook 03's lam_a slice)
    r = spectral_radii([PAPER, bad], walker, settle_steps=30)
    assert r[0] == pytest.approx(floquet(PAPER, walker, settle_steps=30).spectral_radius, rel=1e-12)
    assert 0 < r[0] < 1 and np.isnan(r[1])


def test_compare_criteria(batch):
    from workbench.stability.atlas import WalkOutcomes

    sl = GainSlice("lam0", [100.0, 143.0], "alpha0", [14.0])
    maps = margin_slice(sl, batch)
    maps.margin = np.array([[0.5, -1.0]])
    out = WalkOutcomes(np.array(["completed", "completed"], dtype=object), np.array(["", ""], dtype=object),
                       np.array([10, 10]), 10, 1.0, "compiled")
    c = compare_criteria(maps, out, [0.7, np.nan, 1.2])
    assert c == {"points": 2, "walks": 2, "frozen_hurwitz": 1, "walks_and_frozen_hurwitz": 1,
                 "walks_outside_frozen": 1, "frozen_but_fails": 0, "radius_points": 3, "cycles": 2,
                 "stable_cycles": 1}


def test_plot_slice(batch):
    from workbench.plots.atlas import axis_label, plot_slice

    sl = GainSlice("lam0", np.linspace(-300, 300, 6), "alpha0", np.linspace(-40, 40, 5))
    maps = margin_slice(sl, batch)
    out = walk_outcomes(sl.matrix(), 2)
    fig = plot_slice(maps, out, np.full(4, 0.5), GainSlice("lam0", [-300, 300], "alpha0", [-40, 40]),
                     [("paper's gains", PAPER, {"color": "gold"})], title="test")
    assert len([ax for ax in fig.axes if ax.get_xlabel()]) == 3
    assert axis_label("lam_a2") == "\u03bb_a[2] (1/s), joint 2 only"


# ------------------------------------------------------------------------------------------------ tune_active


def test_active_constraints_of_a_small_tune():
    from workbench.tune.active import active_constraints
    from workbench.tune.frozen import TuneOptions, tune

    opts = TuneOptions(samples=40, starts=1, dense_samples=200)
    res = tune(options=opts)
    assert res.success
    a = active_constraints(res, opts, samples=400)
    lo, hi = opts.bounds.arrays()
    for b in a["bounds"]:
        assert b["bound"] in (lo.min(), hi.max(), -300.0, 300.0, -40.0, 40.0, 1.0, 60.0)
        assert abs(b["value"] - b["bound"]) <= 1e-4 * 600.0  # rtol times the widest bound
    assert a["det_M"]["min_abs"] >= opts.det_M_min * (1 - 1e-6)
    assert a["det_M"]["active"] == (abs(a["det_M"]["min_abs"] - opts.det_M_min) <= 1e-4 * opts.det_M_min)
    assert len(a["same_sign"]["products"]) == 4 and min(a["same_sign"]["products"]) > -1e-6
    assert a["samples"]["margin"] == pytest.approx(float(a["sigma"].min()))
    assert a["samples"]["count"] >= 1 and [v for _, v in a["minima"]] == sorted(v for _, v in a["minima"])
    assert a["samples"]["margin"] == pytest.approx(res.margin, abs=0.05)
    with pytest.raises(ParameterError, match="no gains"):
        active_constraints(dataclasses.replace(res, gains=None))


# ------------------------------------------------------------------------------------------------- robustness


def test_perturbed_params():
    from workbench.analysis.robustness import PERTURBED, perturbed_params
    from workbench.model.biped import Biped

    base = BipedParams.paper()
    same = perturbed_params(base, np.ones(len(PERTURBED)))
    q = np.array([0.1, 0.2, 0.3, 0.4, 0.05])
    np.testing.assert_allclose(np.array(Biped(same).mass_matrix(q)), np.array(Biped(base).mass_matrix(q)),
                               rtol=1e-12)
    f = np.ones(len(PERTURBED))
    f[PERTURBED.index("com_femur")] = 1.1
    p = perturbed_params(base, f)
    assert p.com_femur == pytest.approx(0.297) and p.central_inertia("femur") == pytest.approx(
        base.central_inertia("femur"))
    with pytest.raises(ParameterError, match="positive numbers"):
        perturbed_params(base, np.ones(3))


def test_model_error_monte_carlo_seeded():
    from workbench.analysis.robustness import model_error_monte_carlo

    a = model_error_monte_carlo(2, steps=2, seed=3)
    b = model_error_monte_carlo(2, steps=2, seed=3)
    np.testing.assert_array_equal(a.factors, b.factors)
    assert a.statuses.tolist() == b.statuses.tolist()
    assert np.all(np.abs(a.factors - 1) <= 0.1) and a.factor("m_torso").shape == (2,)
    exact = model_error_monte_carlo(1, steps=2, spread=0.0)
    assert exact.walked_fraction == 1.0 and abs(exact.torso_shift_deg[0]) < 1e-6


def test_push_envelope_small(pinned_walker):
    from workbench.analysis.push import recovery
    from workbench.analysis.robustness import limit_cycle_torso_deg, push_envelope
    from workbench.walk.options import PushParams

    walker = pinned_walker
    gains = SurfaceGains.paper(F0=1500.0)
    limit = limit_cycle_torso_deg(walker, gains)
    env = push_envelope(walker, gains, [0.1], PushParams(torque=200.0), limit, resolution=100.0)
    assert env.pinned and env.onsets.tolist() == [0.1] and env.walks[0] >= 2
    assert 0 <= env.torque[0] < 20000
    push = PushParams(torque=float(env.torque[0]), start=0.1)
    if env.torque[0] > 0:  # the reported torque is one the walk recovers from
        assert recovery(walker.walk(push.step + 14, gains, push), push, limit)[0]
    with pytest.raises(ParameterError, match="onsets"):
        push_envelope(walker, gains, [-1.0], limit_deg=limit)
