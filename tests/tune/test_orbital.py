"""The orbital tuner: its exact first derivatives, and a short search that improves on the paper's cycle."""

import numpy as np
import pytest

from workbench.core import layout as L
from workbench.core.errors import ParameterError
from workbench.stability.orbit import StepMap, smoothed_spectral_radius
from workbench.tune.orbital import CONSTRAINTS, OrbitalOptions, _Problem, tune_orbital


@pytest.fixture(scope="module")
def problem(walker):
    return _Problem(StepMap(walker), OrbitalOptions())


def _path_values(problem, u):
    """The path constraints at every point they are checked at (the cycle's samples and touchdown, the transient's
    samples): fixed sample times, so a central difference there is fair."""
    e = problem.evaluate(u, False)
    g = problem.gains(u)
    x, t, _, _ = problem._rows(g, e["orbit"], e["orbit"].fixed_point_gains[:, :L.SURFACE.size])
    r = np.array(problem.ref(t[None, :]))
    return np.array(problem.path(x.T, r, g.as_vector())), t


def test_path_constraint_gradients(problem):
    """At the worst point of each constraint (the cycle's touchdown included, whose time moves; the transient from
    the reference start included, whose steps' start states move), the exact gradient agrees with a central
    difference of the constraint at that same point."""
    u = np.ones(L.SURFACE.size)
    e = problem.evaluate(u, True)
    c0, t0 = _path_values(problem, u)
    worst = np.argmin(c0, axis=1)
    for j in (0, 5, 9):
        h = 1e-5
        up, dn = u.copy(), u.copy()
        up[j] += h
        dn[j] -= h
        (cu, tu), (cd, td) = _path_values(problem, up), _path_values(problem, dn)
        assert len(tu) == len(td) == len(t0)  # the same points (the cycle's touchdown time moves)
        fd = (cu[np.arange(len(CONSTRAINTS)), worst] - cd[np.arange(len(CONSTRAINTS)), worst]) / (2 * h)
        scale = np.abs(fd).max(initial=1.0)
        assert np.abs(e["dc"][:, j] - fd).max() / scale < 1e-3, (j, e["dc"][:, j], fd)


def test_objective_gradient(problem):
    u = np.ones(L.SURFACE.size)
    e = problem.evaluate(u, True)
    for j in (1, 4, 10):
        h = 1e-4
        up, dn = u.copy(), u.copy()
        up[j] += h
        dn[j] -= h
        eu, ed = problem.evaluate(up, False), problem.evaluate(dn, False)  # one cycle each side for f and m
        fd = (eu["f"] - ed["f"]) / (2 * h)
        assert e["df"][j] == pytest.approx(fd, rel=1e-4, abs=1e-6)
        fdm = (eu["m"] - ed["m"]) / (2 * h)
        assert np.allclose(e["dm"][:, j], fdm, rtol=1e-3, atol=1e-5)


def test_short_search_improves_the_cycle():
    r = tune_orbital(OrbitalOptions(starts=1, max_iter=6), workers=1)
    assert r.success and r.orbit.stable
    assert r.orbit.spectral_radius < 0.7285 - 0.05  # the paper's cycle: 0.7285
    c = r.starts[0].constraints
    assert set(c) == set(CONSTRAINTS) and min(c.values()) >= -1e-6
    assert "start 0" in r.report()


@pytest.mark.parametrize("field, value", [("objective", "fastest"), ("mu", 0.0), ("torque_max", -1.0),
                                          ("starts", 0), ("rtol", 1.0)])
def test_bad_options_name_the_field(field, value):
    with pytest.raises(ParameterError, match=field):
        OrbitalOptions(**{field: value})


def test_smoothed_radius_solves_the_stein_equation():
    rng = np.random.default_rng(1)
    J = rng.normal(size=(6, 6)) * 0.3
    for bound in (50.0, 1e3, 1e5):
        r = smoothed_spectral_radius(J, bound)
        A = J / r
        P = np.linalg.solve(np.eye(36) - np.kron(A.T, A.T), np.eye(6).ravel()).reshape(6, 6)
        assert np.trace(P) == pytest.approx(bound, rel=1e-8)
        assert r > np.abs(np.linalg.eigvals(J)).max()
    with pytest.raises(ParameterError, match="trace_bound"):
        smoothed_spectral_radius(J, 3.0)
