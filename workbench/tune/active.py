"""Which constraints of the frozen-time tuner (``workbench.tune.frozen``) are active at its optimum.

The tuner maximises the epigraph variable sigma subject to, at every gait sample, A(t) + sigma I Hurwitz; to the
bounds of ``TuneBounds``; to |det M| >= ``det_M_min`` (eq 31, on the side of det M's sign at the start); and to
the same-sign guideline lam0_i alpha0_i >= 0. :func:`active_constraints` inspects a ``TuneResult``: the gains at a
bound, det M's distance from its bound, the joints whose lam0_i alpha0_i is at zero, and the gait samples where the
margin sigma(t) = -max Re eig A(t) is at its minimum (the active epigraph constraints).
"""

from __future__ import annotations

import numpy as np

from workbench.core.errors import ParameterError
from workbench.stability.hurwitz import margin_of_matrices
from workbench.tune.options import TuneOptions

__all__ = ["active_constraints"]


def active_constraints(result, options: TuneOptions | None = None, stability=None, samples: int = 2000,
                       rtol: float = 1e-4, sigma_tol: float = 2e-3) -> dict:
    """The constraints of the tuner's NLP that hold with equality at ``result.gains``.

    Parameters
    ----------
    result : TuneResult
        A successful ``workbench.tune.frozen.tune`` result.
    options : TuneOptions, optional
        The options it was run with (default ``TuneOptions()``).
    stability : Stability, optional
        The analysis it tuned (default ``stability_analysis()``).
    samples : int, optional
        Equally spaced gait samples for det M and sigma(t) (default 2000).
    rtol : float, optional
        A constraint is active when its slack is below ``rtol`` times its scale (the bound's width for the bounds,
        ``det_M_min`` for det M, the product of the lam0 and alpha0 bounds' widths for the sign).
    sigma_tol : float, optional
        A local minimum of sigma(t) is an active epigraph constraint when it is within ``sigma_tol`` (|margin| + 1)
        of the margin (the NLP's own samples are not the dense ones, so its minima differ slightly).

    Returns
    -------
    dict
        ``bounds``: one entry per gain at a bound: ``{"gain", "joint" (1-4), "value", "side", "bound"}``;
        ``det_M``: ``{"min_abs", "bound", "active", "t_min" (s)}`` (``bound`` None when the constraint is off);
        ``same_sign``: ``{"enforced", "products" (lam0_i alpha0_i), "active_joints"}``;
        ``samples``: ``{"margin", "active_times" (s), "count"}``: the local minima of sigma(t) within tolerance of
        the margin;
        ``minima``: the local minima of sigma(t) as ``(t, sigma)`` pairs, lowest first (the candidates for the
        active epigraph constraints: several near-equal minima show the max-min balance);
        ``t``, ``sigma``, ``det_M_t``: the sample times (s), sigma(t) (1/s) and det M along them.

    Raises
    ------
    ParameterError
        ``result`` holds no gains.
    """
    from workbench.stability.frozen import stability_analysis

    if getattr(result, "gains", None) is None:
        raise ParameterError("`result` holds no gains (the search failed): nothing to inspect")
    o = options or TuneOptions()
    S = stability or stability_analysis()
    g = result.gains
    lo, hi = o.bounds.arrays()
    z = g.as_vector()[:lo.size]
    width = hi - lo
    names = ["lam_a"] * 4 + ["lam0"] * 4 + ["alpha0"] * 4
    bounds = []
    for k, v in enumerate(z):
        for side, b in (("lower", lo[k]), ("upper", hi[k])):
            if abs(v - b) <= rtol * width[k]:
                bounds.append({"gain": names[k], "joint": k % 4 + 1, "value": float(v), "side": side,
                               "bound": float(b)})
    ts = S.sample_times(samples)
    c = S.coefficients(ts)
    det = np.array(S.det_M_compact.map(samples)(c, g.as_vector())).ravel()
    k = int(np.argmin(np.abs(det)))
    det_active = o.det_M_min is not None and bool(abs(abs(det[k]) - o.det_M_min) <= rtol * max(o.det_M_min, 1e-12))
    det_info = {"min_abs": float(np.abs(det[k])), "bound": o.det_M_min, "t_min": float(ts[k]), "active": det_active}
    products = np.asarray(g.lam0) * np.asarray(g.alpha0)
    scale = width[4] * width[8]  # the product in units of the two bounds' widths
    sign_active = [i + 1 for i in range(4) if o.same_sign and abs(products[i]) <= rtol * scale]
    A = np.array(S.A_compact.map(samples)(c, g.as_vector())).reshape(6, samples, 6).transpose(1, 0, 2)
    sigma = margin_of_matrices(A)
    m = float(sigma.min())
    inner = np.flatnonzero((sigma[1:-1] <= sigma[:-2]) & (sigma[1:-1] <= sigma[2:])) + 1
    ends = [i for i in (0, samples - 1) if sigma[i] <= sigma[1 if i == 0 else samples - 2]]
    minima = sorted(((float(ts[i]), float(sigma[i])) for i in np.r_[inner, ends].astype(int)), key=lambda p: p[1])
    active = sorted(t for t, v in minima if v - m <= sigma_tol * (abs(m) + 1.0))
    return {"bounds": bounds, "det_M": det_info,
            "same_sign": {"enforced": o.same_sign, "products": [float(p) for p in products],
                          "active_joints": sign_active},
            "samples": {"margin": m, "active_times": active, "count": len(active)},
            "minima": minima,
            "t": ts, "sigma": sigma, "det_M_t": det}
