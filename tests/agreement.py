"""What the engine-agreement tests share: near-paper gain sets and the one-verdict check (imported by test files;
``tests/`` is on the path, see pyproject.toml)."""

from __future__ import annotations

import math
import re

import numpy as np

from workbench.model.control import SurfaceGains

#: touchdown times, compiled (rtol 3e-7) vs CVODES (1e-10): measured up to 5.0e-6 s over 200 near-paper gain sets
#: of 3 steps (stiff boundary layers, phi down to 0.003), 2e-6 s over 60 sets of 10 steps; the compiled path's
#: tolerance sets it (the worst set: 5.0e-6 s at rtol 3e-7, 2.6e-7 s at 1e-8, 6.4e-8 s at 1e-9)
TOUCHDOWN_TOL = 2e-5


def near_paper(rng: np.random.Generator) -> SurfaceGains:
    """Every gain of the paper's set scaled by a log-uniform factor in [1/2, 2] (phi: [1/3, 3])."""
    p = SurfaceGains.paper()

    def scale(v, lo=0.5, hi=2.0):
        return tuple(float(x) * math.exp(rng.uniform(math.log(lo), math.log(hi))) for x in v)

    return SurfaceGains(lam_a=scale(p.lam_a), lam0=scale(p.lam0), alpha0=scale(p.alpha0), eta=scale(p.eta),
                        phi=scale(p.phi, 1 / 3, 3), check_sign=False)


def _masked(message: str) -> str:
    """The message with its numbers replaced (they agree to the engines' tolerances, not to the last digit)."""
    return re.sub(r"-?\d+\.\d+", "#", message)


def assert_same_verdict(a, b, tol=TOUCHDOWN_TOL):
    where = f"compiled: {a.status} ({a.message}) | cvodes: {b.status} ({b.message})"
    assert a.status == b.status, where
    assert a.detail == b.detail == a.meta["detail"], where
    assert a.steps_completed == b.steps_completed, where
    assert _masked(a.message) == _masked(b.message), where
    dt = np.abs(a.steps.touchdown_time - b.steps.touchdown_time)
    assert dt.size == 0 or dt.max() < tol, f"touchdown times differ by {dt.max():.2e} s; {where}"
    if not a.success:
        t_end_a, t_end_b = a.t[-1], b.t[-1]
        assert abs(t_end_a - t_end_b) < tol, f"the stop is at t = {t_end_a} vs {t_end_b} s; {where}"
    return dt.max(initial=0.0)
