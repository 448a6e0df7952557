"""The mean first-passage time (workbench.analysis.mfpt): Kaplan-Meier against a hand computation and scipy, the
constant-hazard interval's coverage on seeded geometric walks, the two-phase check, the chain's closed forms, the
meshed estimate converging to a known chain, and the refusals."""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from workbench.analysis.mfpt import (
    HAZARD_CHECK_LEVEL,
    MAX_CELLS,
    chain_mfpt,
    markov_mfpt,
    mfpt_estimate,
    survival,
    transitions_from_walks,
)
from workbench.core.errors import ParameterError
from workbench.core.validate import MAX_STEPS

REPS = 400


def binomial_limits(p: float, n: int, tail: float = 0.0005) -> tuple[float, float]:
    """The fractions between which a Binomial(n, p) count falls with probability 1 - 2 tail (exact tails)."""
    pmf = [math.comb(n, x) * p**x * (1 - p) ** (n - x) for x in range(n + 1)]
    cdf = np.cumsum(pmf)
    lo = int(np.searchsorted(cdf, tail))
    hi = int(np.searchsorted(cdf, 1 - tail))
    return lo / n, hi / n


def geometric_walks(rng, hazard: float, steps: int, walks: int):
    """Walks that fall in each step with probability ``hazard``, asked for ``steps`` steps: (steps_walked, fell)."""
    k = rng.geometric(hazard, walks) - 1          # steps completed before the fall
    return np.minimum(k, steps), k < steps


# ------------------------------------------------------------------------------------------------ Kaplan-Meier


def test_survival_by_hand():
    # walks: fell in step 1; fell in step 3; two walked their 3 steps
    s = survival([0, 2, 3, 3], [True, True, False, False])
    assert s.steps.tolist() == [0, 1, 2, 3]
    assert s.at_risk.tolist() == [4, 4, 3, 3] and s.falls.tolist() == [0, 1, 0, 1]
    assert s.survival == pytest.approx([1, 3 / 4, 3 / 4, 3 / 4 * 2 / 3])
    g1, g3 = 1 / (4 * 3), 1 / (4 * 3) + 1 / (3 * 2)            # Greenwood's sums
    assert s.variance == pytest.approx([0, (3 / 4) ** 2 * g1, (3 / 4) ** 2 * g1, 0.5**2 * g3])
    z = 1.959963984540054
    sigma = math.sqrt(g3) / abs(math.log(0.5))
    assert s.lower[3] == pytest.approx(0.5 ** math.exp(z * sigma)) and s.upper[3] == pytest.approx(
        0.5 ** math.exp(-z * sigma))
    assert s.lower[0] == s.upper[0] == 1.0


def test_survival_everyone_at_risk_falls():
    s = survival([0, 0, 1], [True, True, True])
    assert s.survival == pytest.approx([1.0, 1 / 3, 0.0])
    assert math.isnan(s.variance[2]) and math.isnan(s.lower[2]) and math.isnan(s.upper[2])


walks_strategy = st.lists(st.tuples(st.integers(0, 12), st.booleans()), min_size=1, max_size=40)


@settings(max_examples=60, deadline=None)
@given(walks_strategy)
def test_survival_matches_scipy(walks):
    stats = pytest.importorskip("scipy.stats")
    k = np.array([w[0] for w in walks])
    f = np.array([w[1] for w in walks])
    if not f.any():
        return
    s = survival(k, f)
    attempts = k + f
    res = stats.ecdf(stats.CensoredData(uncensored=attempts[f], right=attempts[~f]))
    assert s.survival == pytest.approx(res.sf.evaluate(s.steps), abs=1e-12)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        ci = res.sf.confidence_interval(0.9, method="log-log")
    s9, lo, hi = survival(k, f, confidence=0.9), ci.low.evaluate(s.steps), ci.high.evaluate(s.steps)
    known = np.isfinite(lo)   # scipy has no band at all where S falls from 1 straight to 0, nor at 0 after a stop at 0
    np.testing.assert_allclose(s9.lower[known], lo[known], atol=1e-10)
    np.testing.assert_allclose(s9.upper[known], hi[known], atol=1e-10)
    assert np.array_equal(np.isnan(s9.lower), s9.survival == 0)


def test_survival_matches_scipy_on_censored_geometric_walks():
    stats = pytest.importorskip("scipy.stats")
    k, f = geometric_walks(np.random.default_rng(2), 0.1, 15, 60)
    s, attempts = survival(k, f), k + f
    res = stats.ecdf(stats.CensoredData(uncensored=attempts[f], right=attempts[~f]))
    ci = res.sf.confidence_interval(0.95, method="log-log")
    assert s.survival == pytest.approx(res.sf.evaluate(s.steps), abs=1e-12) and s.survival[-1] > 0
    np.testing.assert_allclose(s.lower, ci.low.evaluate(s.steps), atol=1e-12)   # finite at every step here
    np.testing.assert_allclose(s.upper, ci.high.evaluate(s.steps), atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(walks_strategy)
def test_survival_is_a_survival_curve(walks):
    s = survival([w[0] for w in walks], np.array([w[1] for w in walks]))
    assert s.survival[0] == 1 and np.all(np.diff(s.survival) <= 0) and np.all(s.survival >= 0)
    band = ~np.isnan(s.lower)
    assert np.all(s.lower[band] <= s.survival[band] + 1e-12) and np.all(s.survival[band] <= s.upper[band] + 1e-12)
    assert np.all((s.lower[band] >= 0) & (s.upper[band] <= 1))


# ------------------------------------------------------------------------------------------------ constant hazard


def test_mfpt_by_hand():
    e = mfpt_estimate([3, 10, 10, 4], [True, False, False, True])
    assert e.steps_completed == 27 and e.falls == 2 and e.walks == 4 and e.horizon == 10
    assert e.mfpt == 13.5 and e.hazard == pytest.approx(2 / 29)
    assert e.interval == "likelihood-ratio" and e.mfpt_low < e.mfpt < e.mfpt_high
    assert e.restricted_mean == pytest.approx(e.survival.survival[1:11].sum())


@settings(max_examples=80, deadline=None)
@given(st.integers(1, 5000), st.integers(1, 300), st.sampled_from([0.8, 0.9, 0.95, 0.99]))
def test_the_interval_is_the_likelihood_ratio_one(s, d, confidence):
    """At both bounds 2 (l(mu_hat) - l(mu)) is the chi-squared(1) quantile (scipy's, an independent one)."""
    stats = pytest.importorskip("scipy.stats")
    # d walks fell (their steps sum to s), one walk walked s steps more and stopped: S = 2 s, D = d
    k = np.array([s] + [0] * (d - 1) + [s])
    e = mfpt_estimate(k, np.array([True] * d + [False]), confidence)
    S, D = 2 * s, d

    def ll(mu):
        return S * math.log(mu) - (S + D) * math.log1p(mu)

    q = stats.chi2.ppf(confidence, 1)
    assert e.mfpt == pytest.approx(S / D)
    for bound in (e.mfpt_low, e.mfpt_high):
        assert 2 * (ll(S / D) - ll(bound)) == pytest.approx(q, rel=1e-7)
    assert e.mfpt_low < e.mfpt < e.mfpt_high


@pytest.mark.parametrize("hazard, steps, walks", [
    (0.05, 20, 30),      # heavy censoring
    (0.01, 200, 50),
    (0.2, 100, 20),      # almost none censored
    (0.002, 100, 20),    # few falls: about 3.6 a trial, no fall in 3 % of them (the exact bound)
    (0.3, 5, 40),
])
def test_the_interval_covers_the_truth(hazard, steps, walks):
    """Over REPS seeded trials the 95 % interval covers (1 - h) / h as often as a Binomial(REPS, 0.95) allows."""
    rng = np.random.default_rng(1000 + int(1e4 * hazard) + steps)
    truth = (1 - hazard) / hazard
    covered = 0
    for _ in range(REPS):
        e = mfpt_estimate(*geometric_walks(rng, hazard, steps, walks))
        covered += e.mfpt_low <= truth <= e.mfpt_high
    lo, hi = binomial_limits(0.95, REPS)
    assert lo <= covered / REPS <= hi, (covered / REPS, lo, hi)


def test_no_fall_gives_the_exact_one_sided_bound():
    e = mfpt_estimate(np.full(300, 100), np.zeros(300, bool))
    assert e.mfpt == math.inf and e.mfpt_high == math.inf and e.interval == "exact one-sided (no fall)"
    h = 1 / (1 + e.mfpt_low)
    assert (1 - h) ** 30000 == pytest.approx(0.05, rel=1e-9)        # P(no fall in A steps) at the bound
    assert e.mfpt_low == pytest.approx(30000 / -math.log(0.05), rel=1e-3)   # the rule of three: about A / 3
    assert e.check_p == 1 and e.constant_hazard


def test_all_fell_on_the_first_step():
    e = mfpt_estimate(np.zeros(10, int), np.ones(10, bool))
    assert e.mfpt == 0 and e.mfpt_low == 0 and e.interval == "exact one-sided (all fell on step 1)"
    h = 1 / (1 + e.mfpt_high)
    assert h**10 == pytest.approx(0.05)


def test_the_check_catches_a_transient():
    """Walks that fall with probability 0.3 in each of their first 3 steps, then 0.001: not geometric."""
    rng = np.random.default_rng(7)
    k, fell = [], []
    for _ in range(100):
        for step in range(100):
            if rng.random() < (0.3 if step < 3 else 0.001):
                k.append(step)
                fell.append(True)
                break
        else:
            k.append(100)
            fell.append(False)
    e = mfpt_estimate(np.array(k), np.array(fell))
    assert e.check_p < 1e-6 and not e.constant_hazard
    assert e.hazard_early > 20 * e.hazard_late
    assert mfpt_estimate(np.array(k), np.array(fell), split=3).check_p < e.check_p   # the transient's own length


def test_the_check_rarely_cries_wolf():
    """Under a constant hazard the check's false alarms stay within a Binomial(REPS, level) (the test is exact and
    conservative, so fewer are fine)."""
    rng = np.random.default_rng(11)
    p = np.array([mfpt_estimate(*geometric_walks(rng, 0.05, 40, 30)).check_p for _ in range(REPS)])
    for level in (0.05, HAZARD_CHECK_LEVEL):
        assert np.mean(p < level) <= binomial_limits(level, REPS)[1], (level, np.mean(p < level))


@settings(max_examples=40, deadline=None)
@given(walks_strategy)
def test_the_check_is_fishers_exact_test(walks):
    stats = pytest.importorskip("scipy.stats")
    k, f = np.array([w[0] for w in walks]), np.array([w[1] for w in walks])
    if not (k.any() or f.any()):
        return
    e = mfpt_estimate(k, f)
    n, d = e.survival.at_risk[1:], e.survival.falls[1:]
    a1, d1, a2, d2 = n[:e.split].sum(), d[:e.split].sum(), n[e.split:].sum(), d[e.split:].sum()
    if a1 == 0 or a2 == 0:
        assert math.isnan(e.check_p)
    else:
        assert e.check_p == pytest.approx(stats.fisher_exact([[d1, a1 - d1], [d2, a2 - d2]]).pvalue, rel=1e-6)


# ------------------------------------------------------------------------------------------------ Markov chain


def test_chain_closed_forms():
    p = 0.05
    one = chain_mfpt([[1 - p, p], [0, 1]])
    assert one.mfpt[0] == pytest.approx((1 - p) / p) and one.lambda2 == pytest.approx(1 - p)
    assert one.byl_tedrake_mfpt == pytest.approx(1 / p)            # Byl & Tedrake count the fatal step
    a, b, c, d = 0.6, 0.3, 0.25, 0.7                                 # falls 0.1 and 0.05
    two = chain_mfpt([[a, b, 1 - a - b], [c, d, 1 - c - d], [0, 0, 1]], start=[1.0, 0.0])
    det = (1 - a) * (1 - d) - b * c                                  # (I - Q)^-1 1 by Cramer's rule
    t = np.array([(1 - d) + b, (1 - a) + c]) / det
    assert two.mfpt == pytest.approx(t - 1) and two.mfpt_start == pytest.approx(t[0] - 1)
    assert two.lambda2 == pytest.approx((a + d) / 2 + math.sqrt(((a - d) / 2) ** 2 + b * c))
    qs = chain_mfpt(two.matrix)                                      # from the quasi-stationary distribution
    assert qs.mfpt_start == pytest.approx(qs.byl_tedrake_mfpt - 1)


def test_chain_that_may_never_fall():
    c = chain_mfpt([[0.9, 0, 0.1], [0, 1, 0], [0, 0, 1]])
    assert c.mfpt[0] == pytest.approx(9) and c.mfpt[1] == math.inf and c.lambda2 == 1
    c = chain_mfpt([[1, 0, 0], [0.5, 0.4, 0.1], [0, 0, 1]], start=[0, 1])
    assert c.mfpt.tolist() == [math.inf, math.inf] and c.mfpt_start == math.inf


@settings(max_examples=50, deadline=None)
@given(st.integers(1, 6), st.integers(0, 2**31))
def test_chain_solves_its_equations(k, seed):
    rng = np.random.default_rng(seed)
    raw = rng.random((k, k + 1)) + 0.01
    p = np.vstack([raw / raw.sum(1, keepdims=True), np.eye(k + 1)[k]])
    c = chain_mfpt(p)
    q = p[:k, :k]
    assert np.allclose((np.eye(k) - q) @ c.mfpt, q.sum(1))          # m = Q (1 + m)
    assert 0 <= c.lambda2 < 1 and np.all(c.mfpt >= 0)
    assert c.mfpt_start == pytest.approx(c.byl_tedrake_mfpt - 1, rel=1e-8)


def test_transitions_from_walks_by_hand():
    x = np.full((4, 3, 2), np.nan)
    x[0] = [[1, 1], [2, 2], [3, 3]]             # completed its 3 steps
    x[1, :1] = [[1, 1]]                         # fell in step 2
    x[3, :2] = [[5, 5], [6, 6]]                 # diverged in step 3: censored, not a fall
    t = transitions_from_walks(x, ["completed", "fell", "lift_off", "diverged"], [0.0, 0.0])   # walk 2: step 1
    assert t.steps_walked.tolist() == [3, 1, 0, 2] and t.walk_fell.tolist() == [False, True, True, False]
    assert t.pre[:, 0].tolist() == [0, 1, 2, 0, 1, 0, 0, 5]
    np.testing.assert_array_equal(t.post[:, 0], [1, 2, 3, 1, np.nan, np.nan, 5, 6])
    for status in (np.array([False, True, True, False]),   # bools, and WalkBatch.status: an object array of str
                   np.array(["completed", "fell", "lift_off", "diverged"], dtype=object)):
        same = transitions_from_walks(x, status, np.zeros((4, 2)))
        np.testing.assert_array_equal(same.post, t.post)
    with pytest.raises(dataclasses.FrozenInstanceError):
        t.pre = None
    with pytest.raises(ValueError):
        t.pre[0, 0] = 1.0


def test_one_cell_is_the_constant_hazard_estimate():
    """With one mesh cell the chain is geometric: its MFPT from the start is exactly steps completed / falls."""
    rng = np.random.default_rng(3)
    k, fell = geometric_walks(rng, 0.04, 50, 200)
    x = np.full((200, 50, 3), np.nan)
    for i, ki in enumerate(k):
        x[i, :ki] = rng.normal(size=(ki, 3))
    t = transitions_from_walks(x, fell, np.zeros(3))
    m = markov_mfpt(t.pre, t.post, start=t.start, cells=1)
    e = mfpt_estimate(t.steps_walked, t.walk_fell)
    assert m.chain.mfpt_start == pytest.approx(e.mfpt, rel=1e-12) and m.samples[0] == k.sum() + fell.sum()


#: a known chain of three post-impact states, the second coordinate on another scale (a rate against an angle)
POINTS = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 100.0]])
CHAIN = np.array([[0.50, 0.30, 0.15, 0.05],
                  [0.20, 0.60, 0.18, 0.02],
                  [0.30, 0.30, 0.30, 0.10],
                  [0.00, 0.00, 0.00, 1.00]])


def chain_walks(rng, walks: int, steps: int):
    """Walks on CHAIN from state 0, each post-impact state its point plus 2 % noise of each coordinate's scale."""
    noise = 0.02 * np.array([1.0, 100.0])
    x = np.full((walks, steps, 2), np.nan)
    state, alive = np.zeros(walks, int), np.ones(walks, bool)
    cum = CHAIN.cumsum(1)
    for j in range(steps):
        nxt = (rng.random(walks)[:, None] > cum[state]).sum(1)
        alive &= nxt < 3
        state = np.where(alive, nxt, 0)
        x[alive, j] = POINTS[state[alive]] + noise * rng.normal(size=(int(alive.sum()), 2))
    return transitions_from_walks(x, ~alive, POINTS[0])


def test_the_mesh_estimate_converges_to_the_chain():
    """The cells' MFPTs from walks on CHAIN: k-means finds the three states, and the largest relative error, averaged
    over 4 seeds, shrinks with 30 times the walks (about 1/sqrt: 9 % to 2 %) to within 3.5 %."""
    truth = chain_mfpt(CHAIN).mfpt
    mean_error = []
    for walks in (100, 3000):
        errors = []
        for seed in range(4):
            t = chain_walks(np.random.default_rng([walks, seed]), walks, 60)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)       # a few sparse cells at 100 walks
                m = markov_mfpt(t.pre, t.post, start=t.start, cells=3, seed=seed)
            order = [int(np.argmin(np.abs(POINTS - c).sum(1))) for c in m.mesh]
            assert sorted(order) == [0, 1, 2], m.mesh                 # one cell per state
            assert m.chain.start[order.index(0)] == 1                 # every walk starts in state 0
            errors.append(np.max(np.abs(m.chain.mfpt - truth[order]) / truth[order]))
        mean_error.append(np.mean(errors))
    assert mean_error[1] < 0.035 and mean_error[1] < mean_error[0] / 2, mean_error
    assert m.chain.mfpt_start == pytest.approx(truth[0], rel=0.05)


def test_a_given_mesh_drops_points_nothing_starts_from():
    t = chain_walks(np.random.default_rng(5), 300, 30)
    mesh = np.vstack([POINTS, [[50.0, 50.0]]])          # the last point is far from every state
    m = markov_mfpt(t.pre, t.post, mesh=mesh, start=t.start)
    assert m.mesh_index.tolist() == [0, 1, 2] and np.array_equal(m.mesh, POINTS)
    assert m.samples.sum() == len(t.pre) and m.falls.sum() == t.walk_fell.sum()
    assert np.allclose(m.chain.matrix.sum(1), 1) and not m.sparse.any()
    rows = np.array([0] * 30 + [1] * 30)                  # steps from mesh points 0 and 1, given as mesh[rows]
    by_index = markov_mfpt(mesh[rows], np.tile(POINTS[1], (60, 1)), mesh=mesh)
    assert by_index.samples.tolist() == [30, 30] and by_index.mesh_index.tolist() == [0, 1]


def test_sparse_cells_are_flagged():
    pre = np.array([[0.0], [0.0], [1.0]] + [[1.0]] * 20)
    post = np.array([[1.0], [np.nan], [0.0]] + [[1.0]] * 20)
    with pytest.warns(UserWarning, match="1 of 2 mesh cells have fewer than 10"):
        m = markov_mfpt(pre, post, cells=2)
    assert m.sparse.tolist() == [True, False] or m.sparse.tolist() == [False, True]


def test_kmeans_is_seeded():
    t = chain_walks(np.random.default_rng(9), 200, 30)
    a, b = (markov_mfpt(t.pre, t.post, cells=7, seed=4) for _ in range(2))
    assert np.array_equal(a.mesh, b.mesh) and np.array_equal(a.chain.mfpt, b.chain.mfpt)
    few = markov_mfpt(np.zeros((20, 2)), np.zeros((20, 2)), cells=5)     # one distinct state: one cell
    assert len(few.mesh) == 1 and few.chain.mfpt[0] == math.inf


# ------------------------------------------------------------------------------------------------ refusals

_OK = np.zeros((12, 2))
_NAN_ROW = np.array([[0.0, np.nan]] + [[0.0, 0.0]] * 11)
_WALKS = np.zeros((2, 3, 2))


@pytest.mark.parametrize("call, name", [
    (lambda: survival([1.0, 2.0], [True, False]), "steps_walked"),
    (lambda: survival([], []), "steps_walked"),
    (lambda: survival([-1], [True]), "steps_walked"),
    (lambda: survival([MAX_STEPS + 1], [False]), "steps_walked"),
    (lambda: survival([1, 2], [1, 0]), "fell"),
    (lambda: survival([1, 2], [True]), "fell"),
    (lambda: survival([1], [True], confidence=1.0), "confidence"),
    (lambda: mfpt_estimate([0, 0], [False, False]), "steps_walked"),
    (lambda: mfpt_estimate([10], [True], split=10), "split"),
    (lambda: mfpt_estimate([10], [True], split=0), "split"),
    (lambda: mfpt_estimate([10], [True], confidence=0), "confidence"),
    (lambda: chain_mfpt([[0.5, 0.6], [0, 1]]), "matrix"),
    (lambda: chain_mfpt([[0.5, 0.5], [0.5, 0.5]]), "matrix"),
    (lambda: chain_mfpt(np.eye(3)[:2]), "matrix"),
    (lambda: chain_mfpt([[-0.1, 1.1], [0, 1]]), "matrix"),
    (lambda: chain_mfpt(np.eye(MAX_CELLS + 2)), "matrix"),
    (lambda: chain_mfpt([[0.9, 0.1], [0, 1]], start=[0.5]), "start"),
    (lambda: markov_mfpt(_OK, np.zeros((12, 3))), "post"),
    (lambda: markov_mfpt(_OK, np.zeros((11, 2))), "post"),
    (lambda: markov_mfpt(_OK + np.nan, _OK), "pre"),
    (lambda: markov_mfpt(np.zeros(12), _OK), "pre"),
    (lambda: markov_mfpt(_OK, _NAN_ROW), "post"),
    (lambda: markov_mfpt(_OK, _OK, cells=0), "cells"),
    (lambda: markov_mfpt(_OK, _OK, cells=MAX_CELLS + 1), "cells"),
    (lambda: markov_mfpt(_OK, _OK, cells=2.0), "cells"),
    (lambda: markov_mfpt(_OK, _OK, seed=-1), "seed"),
    (lambda: markov_mfpt(_OK, _OK, scale=[1.0, 0.0]), "scale"),
    (lambda: markov_mfpt(_OK, _OK, scale=[1.0]), "scale"),
    (lambda: markov_mfpt(_OK, _OK, mesh=np.zeros((3, 3))), "pre"),
    (lambda: markov_mfpt(_OK, _OK, mesh=np.zeros((MAX_CELLS + 1, 2))), "mesh"),
    (lambda: markov_mfpt(_OK, _OK, start=np.zeros((2, 3))), "start"),
    (lambda: transitions_from_walks(np.zeros((2, 3)), ["completed"] * 2, [0.0]), "post_states"),
    (lambda: transitions_from_walks(np.where([[[True, False]] * 3] * 2, np.nan, _WALKS), ["fell"] * 2, [0.0, 0.0]),
     "post_states"),
    (lambda: transitions_from_walks(np.concatenate([np.full((2, 1, 2), np.nan), _WALKS[:, 1:]], 1), ["fell"] * 2,
                                    [0.0, 0.0]), "post_states"),
    (lambda: transitions_from_walks(_WALKS, ["completed", "slipped"], [0.0, 0.0]), "status"),
    (lambda: transitions_from_walks(_WALKS, ["completed"], [0.0, 0.0]), "status"),
    (lambda: transitions_from_walks(_WALKS, [1, 0], [0.0, 0.0]), "status"),
    (lambda: transitions_from_walks(_WALKS, ["completed"] * 2, [0.0]), "initial"),
    (lambda: transitions_from_walks(_WALKS, ["completed"] * 2, [np.inf, 0.0]), "initial"),
])
def test_bad_inputs_name_the_parameter(call, name):
    with pytest.raises(ParameterError, match=f"`{name}`"):
        call()
