"""A(t), the characteristic polynomial and the Routh-Hurwitz quantities: independent routes must agree."""

from __future__ import annotations

import json

import casadi as ca
import numpy as np
import pytest

from workbench.core.errors import ParameterError
from workbench.model import reduced
from workbench.model.control import SurfaceGains
from workbench.stability import frozen as st
from workbench.stability import hurwitz


@pytest.fixture(scope="module")
def S(gait, biped):
    return st.stability_analysis(gait, biped)


def _verdicts(S, A):
    n = A.shape[0]
    b = np.array(S.charpoly.map(n)(A.transpose(1, 0, 2).reshape(6, n * 6))).reshape(7, n).T
    with np.errstate(divide="ignore", invalid="ignore"):
        h = np.array(S.routh.map(n)(b.T)).T
    return b, h, st.hurwitz_verdict(h)


def _random_spectrum_matrices(rng, n, shift):
    """Matrices with chosen spectra (real and complex pairs), max Re eig = shift exactly, then a random similarity."""
    out, rightmost = [], []
    for k in range(n):
        re = -rng.uniform(0.0, 30.0, 3)
        im = rng.uniform(0.0, 20.0, 3) * (rng.random(3) < 0.5)
        re[rng.integers(3)] = 0.0
        blocks = np.zeros((6, 6))
        for j in range(3):
            blocks[2 * j:2 * j + 2, 2 * j:2 * j + 2] = [[re[j] + shift[k], im[j]], [-im[j], re[j] + shift[k]]]
            if im[j] == 0.0:
                blocks[2 * j + 1, 2 * j + 1] -= rng.uniform(0.5, 20.0)
        V = rng.standard_normal((6, 6)) + 3 * np.eye(6)
        out.append(V @ blocks @ np.linalg.inv(V))
        rightmost.append(shift[k])
    return np.array(out), np.array(rightmost)


def test_routh_agrees_with_eigenvalues_random(S, rng):
    scale = rng.uniform(0.1, 10.0, (3000, 1, 1))
    A = rng.standard_normal((3000, 6, 6)) * scale - rng.uniform(0, 6, (3000, 1, 1)) * np.eye(6)
    sigma = st.margin_of_matrices(A)
    keep = np.abs(sigma) > 1e-6 * np.abs(np.linalg.eigvals(A)).max(axis=1)
    _, _, verdict = _verdicts(S, A[keep])
    assert 200 < np.sum(sigma[keep] > 0) < keep.sum() - 200, "test set should mix stable and unstable matrices"
    bad = np.flatnonzero(verdict != (sigma[keep] > 0))
    assert bad.size == 0, (f"Routh verdict disagrees with eigenvalues at {bad.size} matrices, "
                           f"e.g. sigma={sigma[keep][bad[:3]]}")


def test_routh_agrees_near_the_boundary(S, rng):
    shift = rng.choice([-1, 1], 2000) * 10 ** rng.uniform(-4, 0, 2000)
    A, rightmost = _random_spectrum_matrices(rng, 2000, shift)
    _, h, verdict = _verdicts(S, A)
    bad = np.flatnonzero(verdict != (rightmost < 0))
    assert bad.size == 0, f"near the boundary the Routh verdict is wrong for max Re eig = {rightmost[bad[:5]]}"


def test_routh_on_structured_A_with_random_gains(S, rng):
    data = S.data(S.sample_times(40))
    for trial in range(25):
        g = SurfaceGains(rng.uniform(1, 80, 4), rng.uniform(-300, 300, 4), rng.uniform(-40, 40, 4), check_sign=False)
        A = S.matrices(data, g)
        sigma = st.margin_of_matrices(A)
        b, _, verdict = _verdicts(S, A)
        ok = np.abs(sigma) > 1e-7
        assert np.all(verdict[ok] == (sigma[ok] > 0)), f"trial {trial}: Routh vs eigenvalues for gains {g}"
        ref = np.array([np.poly(a) for a in A])
        np.testing.assert_allclose(b, ref, rtol=1e-8, atol=1e-8 * np.abs(ref).max(),
                                   err_msg=f"trial {trial}: b vs poly")


def test_charpoly_matches_numpy_poly(S, rng):
    A = rng.standard_normal((200, 6, 6)) * 5
    b, _, _ = _verdicts(S, A)
    ref = np.array([np.poly(a) for a in A])
    np.testing.assert_allclose(b, ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max(axis=1, keepdims=True).max())


def test_A_matches_finite_differences_of_the_field(S, gait):
    g = SurfaceGains.paper().as_vector()
    for t in (0.0, 0.13, 0.31, gait.step_time):
        A = np.array(S.A_reference(t, g))
        eps = 1e-6
        fd = np.column_stack([(np.array(S.field(t, eps * e, g)) - np.array(S.field(t, -eps * e, g))).ravel() / (2 * eps)
                              for e in np.eye(6)])
        np.testing.assert_allclose(A, fd, rtol=1e-6, atol=1e-5, err_msg=f"A(t) vs central differences at t={t}")
        assert np.allclose(A[:4, :4], -np.diag(g[:4])) and np.allclose(A[4], [0, 0, 0, 0, 0, 1]), f"eq 36 rows, t={t}"


def test_fast_path_equals_reference_path(S, rng):
    ts = np.linspace(0, S.gait.step_time, 30)
    for _ in range(5):
        g = SurfaceGains(rng.uniform(1, 80, 4), rng.uniform(-300, 300, 4), rng.uniform(-40, 40, 4), check_sign=False)
        A_ref = np.array(S.A_reference.map(ts.size)(ts, g.as_vector())).reshape(6, ts.size, 6).transpose(1, 0, 2)
        np.testing.assert_allclose(S.matrices(S.data(ts), g), A_ref, rtol=1e-10, atol=1e-9)


def test_walk_path_at_reference_states_equals_reference(S):
    ts = np.linspace(0, S.gait.step_time, 7)
    ref = S.gait.reference.map(7)(t=ts)
    q, dq = np.array(ref["q_d"]).T, np.array(ref["dq_d"]).T
    res_w = S.along_walk(ts, q, dq, np.ones(7, int))
    res_r = S.along_reference(ts=ts)
    np.testing.assert_allclose(res_w.A, res_r.A, rtol=1e-10, atol=1e-9)
    np.testing.assert_allclose(res_w.t_step, ts)


def test_time_in_step_restarts_at_each_step():
    t = np.array([0.0, 0.1, 0.2, 0.2, 0.3, 0.5])
    step = np.array([1, 1, 1, 2, 2, 2])
    np.testing.assert_allclose(st._time_in_step(t, step), [0, 0.1, 0.2, 0, 0.1, 0.3])


def test_margin_shift_and_monotonic(S):
    r = S.along_reference(samples=50)
    for c in (-2.0, 0.5, 3.0):
        np.testing.assert_allclose(st.margin_of_matrices(r.A - c * np.eye(6)), r.sigma + c, atol=1e-8)
    sig, h_shift = r.margin, []
    p = S.data(S.sample_times(50))[:, r.argmin]
    for s in (sig - 1.0, sig - 1e-3, sig + 1e-3, sig + 1.0):
        h = np.array(S.hurwitz(p=p, gains=r.gains.as_vector(), sigma=s)["h"]).ravel()
        h_shift.append(bool(st.hurwitz_verdict(h)))
    assert h_shift == [True, True, False, False], f"A + sigma I Hurwitz exactly for sigma < margin; got {h_shift}"
    fast = S.margin_fn(50)
    assert fast(r.gains) == pytest.approx(r.margin, abs=1e-10)


def test_paper_gains_result_and_io(S, tmp_path):
    r = st.hurwitz_along_reference(SurfaceGains.paper(), samples=60)
    assert r.agree and r.h.shape == (60, 13) and r.b.shape == (60, 7)
    assert np.all(r.scale > 0)
    s = r.summary()
    assert json.loads(json.dumps(s, allow_nan=False)) == s, "summary() is JSON-ready"
    assert s["margin"] == r.margin and s["argmin"] == r.argmin and s["samples"] == 60 and s["step_min"] is None
    assert s["all_hurwitz"] is False and s["agree"] is True and s["gains"] == r.gains.to_dict()
    assert list(s["h_min"]) == [f"h{i}" for i in range(1, 14)]
    report = r.report()
    assert f"margin sigma_min = {r.margin:+.4g} 1/s at t = {r.t[r.argmin]:.4g} s" in report
    assert "some frozen A(t) has an eigenvalue with Re >= 0" in report
    r.save(tmp_path / "h.npz")
    r2 = st.HurwitzResult.load(tmp_path / "h.npz")
    np.testing.assert_array_equal(r2.h, r.h)
    assert r2.gains == r.gains


def test_bad_inputs_name_the_parameter(S):
    with pytest.raises(ParameterError, match="`q` has shape"):
        S.along_walk(np.zeros(3), np.zeros((3, 4)), np.zeros((3, 5)), np.ones(3))
    with pytest.raises(ParameterError, match="`samples`=1"):
        S.sample_times(1)
    with pytest.raises(ParameterError, match="`gains` vector has 3"):
        S.margin_fn(5)(np.zeros(3))


def test_fig2_png(S, tmp_path):
    from workbench.plots import plot_hurwitz_fig2

    ts = np.linspace(0, S.gait.step_time, 20)
    ref = S.gait.reference.map(20)(t=ts)
    q, dq = np.array(ref["q_d"]).T, np.array(ref["dq_d"]).T
    walk = S.along_walk(np.r_[ts, ts + ts[-1]], np.r_[q, q], np.r_[dq, dq], np.r_[np.ones(20), 2 * np.ones(20)])
    s = walk.summary()
    assert s["source"] == "walk" and s["step_min"] == int(walk.step[walk.argmin]) and s["samples"] == 40
    assert f"(step {s['step_min']})" in walk.report()
    fig = plot_hurwitz_fig2(S.along_reference(samples=20), walk, tmp_path / "fig2.png")
    assert (tmp_path / "fig2.png").stat().st_size > 1000 and len(fig.axes) == 2


def test_charpoly_expr_symbolic():
    A = ca.SX.sym("A", 3, 3)
    b = ca.Function("b", [A], [st.charpoly_expr(A)])
    M = np.array([[1.0, 2, 0], [0, 3, 1], [4, 0, 5]])
    np.testing.assert_allclose(np.array(b(M)).ravel(), np.poly(M), atol=1e-12)


def test_closed_form_A_and_polynomial_equal_the_law_route(S, rng):
    ts = S.sample_times(40)
    data, coef = S.data(ts), S.coefficients(ts)
    for trial in range(20):
        g = SurfaceGains.paper().as_vector()
        if trial:
            g[:12] = np.r_[rng.uniform(1, 60, 4), rng.uniform(-300, 300, 4), rng.uniform(-40, 40, 4)]
        A_law = S.matrices(data, g)
        A_cf = np.array(S.A_compact.map(40)(coef, g)).reshape(6, 40, 6).transpose(1, 0, 2)
        assert np.allclose(A_cf, A_law, rtol=1e-10, atol=1e-10 * np.abs(A_law).max()), f"A differs, gains {g[:12]}"
        for k in (0, 17, 39):
            sig = rng.uniform(-5, 5)
            ref = np.poly(A_law[k] + sig * np.eye(6))
            got = np.array(S.charpoly_compact(coef[:, k], g, sig)).ravel()
            assert np.allclose(got, ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max()), f"poly at sample {k}"


def test_certified_margin_equals_all_eigenvalues(S, rng):
    fast, full = S.margin_fn(200), S.margin_fn(200, method="eig")
    for trial in range(200):
        g = SurfaceGains.paper().as_vector()
        if trial:
            g[:12] = np.r_[rng.uniform(1, 60, 4), rng.uniform(-300, 300, 4), rng.uniform(-40, 40, 4)]
        assert fast(g) == pytest.approx(full(g), abs=1e-9), f"certified margin differs for gains {g[:12]}"
    assert full(SurfaceGains.paper()) == pytest.approx(st.hurwitz_margin(samples=200), abs=1e-9)


def test_names_moved_out_are_still_importable_from_stability():
    """The split into reduced.py and hurwitz.py keeps ``from workbench.stability.frozen import X`` for every name."""
    for name in st.__all__:
        assert hasattr(st, name), name
    for module in (hurwitz, reduced):
        for name in set(st.__all__) & set(module.__all__):
            assert getattr(st, name) is getattr(module, name), name


def test_charpoly_and_routh_functions_are_shared(S):
    charpoly, routh = hurwitz.polynomial_functions()
    assert S.charpoly is charpoly and S.routh is routh
    assert (S.charpoly.name_in(), S.charpoly.name_out(), S.routh.name_out()) == (["A"], ["b"], ["h"])
