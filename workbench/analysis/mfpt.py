"""The mean first-passage time (MFPT): how many steps a walker takes, on average, before it falls.

After Byl & Tedrake (IJRR 2009) and Saglam & Byl (ICRA 2013, ISRR 2015); pure numpy. K is the number of steps a
walker *completes* before it falls (K = 0: it fell in its first step); MFPT = E[K]. Under a constant per-step hazard
h, P(K = k) = (1 - h)^k h and MFPT = (1 - h) / h. Byl & Tedrake's 1 / (1 - lambda_2) counts the fatal step too: it
is the quasi-stationary walker's MFPT + 1 in these terms. From walks: :func:`survival`, :func:`mfpt_estimate`; from
step-to-step transitions (:func:`transitions_from_walks`): :func:`markov_mfpt` (Saglam & Byl), :func:`chain_mfpt`.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from statistics import NormalDist

import numpy as np

from workbench.core.errors import ParameterError
from workbench.core.validate import MAX_STEPS, check_int, check_real
from workbench.core.verdict import STATUSES

__all__ = ["Survival", "survival", "MfptEstimate", "mfpt_estimate", "Transitions", "transitions_from_walks",
           "ChainMfpt", "chain_mfpt", "MarkovMfpt", "markov_mfpt", "HAZARD_CHECK_LEVEL", "MIN_CELL_SAMPLES",
           "MAX_CELLS", "CENSORED_STATUSES"]

#: p-value below which ``MfptEstimate.constant_hazard`` is False: 1 %, so that checking many gain sets rarely cries
#: wolf (the exact test is conservative besides), while a transient that fells a few percent of walks is not missed.
HAZARD_CHECK_LEVEL = 0.01
#: Fewer transitions than this from a mesh cell flag it (``MarkovMfpt.sparse``): a fall probability estimated from
#: under 10 samples is 0 or at least 0.1, too coarse for an MFPT of hundreds of steps.
MIN_CELL_SAMPLES = 10
#: Most mesh cells: the chain is dense (cells x cells, solved and diagonalised, O(cells^3)); 2000 take seconds.
MAX_CELLS = 2000
#: Walk statuses that end a walk without a fall (censored at the steps completed): ``diverged`` stopped for the
#: integrator, not the robot, and counting it as a fall would bias the MFPT down.
CENSORED_STATUSES = frozenset({"completed", "diverged"})
_CHUNK = 65536  # rows per block of the nearest-centre search (a distance block of a few MB)
_LLOYD = 30     # most Lloyd iterations of the k-means (a mesh needs no converged clustering)
_FIT = 20       # the k-means is fitted on a seeded sample of 20 pre-states per cell (at least 20 000): speed


def _readonly(a) -> np.ndarray:
    a = np.array(a)
    a.flags.writeable = False
    return a


def _walks(steps_walked, fell) -> tuple[np.ndarray, np.ndarray]:
    k, f = np.asarray(steps_walked), np.asarray(fell)
    if k.ndim != 1 or k.size == 0 or k.dtype.kind not in "iu" or k.min() < 0 or k.max() > MAX_STEPS:
        span = f", {k.min()} to {k.max()}" if k.size and k.dtype.kind in "iuf" else ""
        raise ParameterError(f"`steps_walked` must be (n,) integers in [0, {MAX_STEPS}] (MAX_STEPS), n >= 1 (got "
                             f"shape {k.shape}, dtype {k.dtype}{span})")
    if f.shape != k.shape or f.dtype.kind != "b":
        raise ParameterError(f"`fell` must be bools of shape {k.shape} (got shape {f.shape}, dtype {f.dtype})")
    return k.astype(np.int64), f.astype(bool)


@dataclass(frozen=True)
class Survival:
    """The Kaplan-Meier survival S(k) = P(K >= k) of right-censored walks (:func:`survival`).

    Attributes
    ----------
    steps, survival, at_risk, falls : numpy.ndarray
        (m+1,) k = 0..m (m: the most steps a walk attempted), S(k) the chance to complete at least k steps, the
        walks that attempted step k and those that fell in it (index 0: all walks, no fall).
    variance, lower, upper : numpy.ndarray
        (m+1,) Greenwood's variance of S(k) and the pointwise band (1 before the first fall); NaN where S is 0
        (every walk at risk fell: undefined, as in scipy.stats.ecdf).
    confidence : float
        The band's level; the band is log-log (Greenwood on log(-log S): in [0, 1], better near 0 and 1 than S +- z sd).
    """

    steps: np.ndarray
    survival: np.ndarray
    at_risk: np.ndarray
    falls: np.ndarray
    variance: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    confidence: float


def survival(steps_walked, fell, confidence: float = 0.95) -> Survival:
    """Kaplan-Meier estimate of the chance to complete at least k steps, from right-censored walks.

    A walk that fell after k completed steps was at risk for k + 1 steps, a censored one for k.

    Parameters
    ----------
    steps_walked, fell : array_like
        (n,) ints, the steps completed per walk in [0, MAX_STEPS], and bools, whether it fell (else censored).
    confidence : float, optional
        The band's level, in (0, 1).

    Returns
    -------
    Survival
        S(k) for k = 0..m, its variance and band.

    Raises
    ------
    ParameterError
        Arrays of the wrong type, shape or range; a bad ``confidence``.

    Examples
    --------
    >>> survival([0, 2, 3, 3], [True, True, False, False]).survival.tolist()
    [1.0, 0.75, 0.75, 0.5]
    """
    k, f = _walks(steps_walked, fell)
    c = check_real("confidence", confidence, 0.0, 1.0, lo_open=True, hi_open=True)
    attempts = k + f
    m = int(attempts.max())
    n = np.bincount(attempts, minlength=m + 1)[::-1].cumsum()[::-1]   # n[j] = #{attempts >= j}
    d = np.bincount(attempts[f], minlength=m + 1)
    z = NormalDist().inv_cdf(0.5 + c / 2)
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.cumprod(1.0 - d / np.maximum(n, 1))
        v = np.cumsum(np.where(d > 0, d / (n * (n - d.astype(float))), 0.0))
        var = np.where(s > 0, s**2 * v, np.nan)
        sigma = np.sqrt(v) / np.abs(np.log(s))     # Greenwood's sd of log(-log S)
        lo, hi = s ** np.exp(z * sigma), s ** np.exp(-z * sigma)
    lo[v == 0] = hi[v == 0] = 1.0        # no fall yet: S = 1 exactly
    lo[s == 0] = hi[s == 0] = np.nan
    return Survival(*(_readonly(a) for a in (np.arange(m + 1), s, n, d, var, lo, hi)), c)


def _fisher(d1: int, a1: int, d2: int, a2: int) -> float:
    """Two-sided p of Fisher's exact test of [[d1, a1 - d1], [d2, a2 - d2]]: the tables no likelier than this one."""
    lg = np.frompyfunc(math.lgamma, 1, 1)
    x = np.arange(max(0, d1 + d2 - a2), min(d1 + d2, a1) + 1, dtype=float)
    y = d1 + d2 - x
    logp = (-lg(x + 1) - lg(a1 - x + 1) - lg(y + 1) - lg(a2 - y + 1)).astype(float)
    p = np.exp(logp - logp.max())
    return float(min(p[logp <= logp[int(d1 - x[0])] + 1e-7].sum() / p.sum(), 1.0))


@dataclass(frozen=True)
class MfptEstimate:
    """The MFPT of walks under a constant per-step hazard (:func:`mfpt_estimate`).

    Attributes
    ----------
    walks, falls, steps_completed : int
        Walks, those that fell, and S, the steps they completed (they attempted S + falls).
    hazard, mfpt, mfpt_low, mfpt_high : float
        h = falls / (S + falls); MFPT = E[K] = (1 - h) / h = S / falls (inf when no walk fell) and its interval.
    confidence, interval : float, str
        The interval's level and kind: ``"likelihood-ratio"``, ``"exact one-sided (no fall)"`` (mfpt_high inf)
        or ``"exact one-sided (all fell on step 1)"`` (mfpt_low 0).
    horizon, split : int
        N, the most steps a walk completed, and the last step of the check's early phase.
    restricted_mean : float
        E[min(K, N)], the area under the Kaplan-Meier curve over steps 1..N: it assumes no constant hazard, and it
        is below the MFPT (equal to it only if every walk fell by step N).
    hazard_early, hazard_late, check_p : float
        Falls / steps at risk in steps 1..split and after (NaN: none at risk), and Fisher's exact test of their
        equality given the steps at risk (NaN: untested).
    survival : Survival
        The Kaplan-Meier curve.
    """

    walks: int
    falls: int
    steps_completed: int
    hazard: float
    mfpt: float
    mfpt_low: float
    mfpt_high: float
    confidence: float
    interval: str
    horizon: int
    restricted_mean: float
    split: int
    hazard_early: float
    hazard_late: float
    check_p: float
    survival: Survival

    @property
    def constant_hazard(self) -> bool:
        """False when the check rejects a constant hazard (``check_p`` < HAZARD_CHECK_LEVEL: a transient, and
        ``mfpt`` is not to be trusted); True otherwise, untested included."""
        return not self.check_p < HAZARD_CHECK_LEVEL


def _lr_bound(s: int, d: int, q: float, upward: bool) -> float:
    """The mu on one side of mu_hat = s / d where 2 (l(mu_hat) - l(mu)) = q (bisection in log mu)."""
    def ll(u):   # l = S log mu - A log(1 + mu), u = log mu
        return s * u - (s + d) * (max(u, 0.0) + math.log1p(math.exp(-abs(u))))

    u0 = math.log(s / d)
    top, step = ll(u0) - q / 2, (1.0 if upward else -1.0)
    while ll(u0 + step) > top:
        step *= 2
    near, far = u0, u0 + step
    for _ in range(100):
        mid = 0.5 * (near + far)
        near, far = (mid, far) if ll(mid) > top else (near, mid)
    return math.exp(0.5 * (near + far))


def mfpt_estimate(steps_walked, fell, confidence: float = 0.95, split: int | None = None) -> MfptEstimate:
    """The MFPT (expected steps completed before the fall) of walks under a constant per-step hazard.

    A walk that fell after k completed steps was at risk for k + 1 steps, a censored one for k: the likelihood is
    h^D (1 - h)^S (D falls, S steps completed), h = D / (S + D), MFPT = (1 - h) / h = S / D. The interval is the
    likelihood-ratio one, {mu : 2 (l(mu_hat) - l(mu)) <= chi2_1(confidence)}; at the boundary, where that
    undercovers, the exact one-sided bound: no fall, (1 - h)^A >= 1 - confidence (the rule of three: h <= about 3/A
    at 95 %, MFPT >= about A/3, no upper bound); all fallen in their first step, h^D >= 1 - confidence. The check
    (steps 1..split against the rest) catches a transient, where a geometric MFPT is meaningless.

    Parameters
    ----------
    steps_walked, fell : array_like
        (n,) ints, the steps completed per walk in [0, MAX_STEPS], and bools, whether it fell (else censored).
    confidence : float, optional
        The interval's level, in (0, 1).
    split : int, optional
        The check's early phase ends here, in [1, max(N - 1, 1)]; default N / 2 rounded up.

    Returns
    -------
    MfptEstimate
        The MFPT, its interval, the restricted mean, the check.

    Raises
    ------
    ParameterError
        Bad arrays or no step attempted; a bad ``confidence`` or ``split``.

    Examples
    --------
    >>> e = mfpt_estimate([3, 10, 10, 4], [True, False, False, True])
    >>> e.mfpt, e.falls, e.interval
    (13.5, 2, 'likelihood-ratio')
    >>> round(mfpt_estimate([100] * 10, [False] * 10).mfpt_low, 1)   # 1000 steps, no fall: about 1000 / 3
    333.3
    """
    k, f = _walks(steps_walked, fell)
    if not (k.any() or f.any()):
        raise ParameterError("`steps_walked` are all 0 and no walk fell: no step was attempted")
    curve = survival(k, f, confidence)
    c, s, d, horizon = curve.confidence, int(k.sum()), int(f.sum()), int(k.max())
    split = check_int("split", max(1, -(-horizon // 2)) if split is None else split, 1, max(horizon - 1, 1))
    if d == 0:
        hazard, h_lo, h_hi, interval = 0.0, 0.0, -math.expm1(math.log1p(-c) / s), "exact one-sided (no fall)"
    elif s == 0:
        hazard, h_lo, h_hi, interval = 1.0, (1 - c) ** (1 / d), 1.0, "exact one-sided (all fell on step 1)"
    else:
        q = NormalDist().inv_cdf(0.5 + c / 2) ** 2
        hazard, h_lo, h_hi = d / (s + d), 1 / (1 + _lr_bound(s, d, q, True)), 1 / (1 + _lr_bound(s, d, q, False))
        interval = "likelihood-ratio"

    def mu(h):
        return math.inf if h == 0 else (1 - h) / h

    n, dd = curve.at_risk[1:], curve.falls[1:]
    a1, d1, a2, d2 = int(n[:split].sum()), int(dd[:split].sum()), int(n[split:].sum()), int(dd[split:].sum())
    return MfptEstimate(int(k.size), d, s, hazard, mu(hazard), mu(h_hi), mu(h_lo), c, interval,
                        horizon, float(curve.survival[1:horizon + 1].sum()), split,
                        d1 / a1 if a1 else math.nan, d2 / a2 if a2 else math.nan,
                        _fisher(d1, a1, d2, a2) if a1 and a2 else math.nan, curve)


@dataclass(frozen=True)
class Transitions:
    """Step-to-step transitions of walks (:func:`transitions_from_walks`): the input of :func:`markov_mfpt`.

    Attributes
    ----------
    pre, post : numpy.ndarray
        (n, d) the state each step started from (the walk's initial state, then post-impact states) and the
        post-impact state it ended in (a NaN row where the step fell).
    start : numpy.ndarray
        (n_walks, d) each walk's initial state: the start distribution.
    steps_walked, walk_fell : numpy.ndarray
        (n_walks,) steps completed and whether the walk fell: :func:`mfpt_estimate`'s input.
    """

    pre: np.ndarray
    post: np.ndarray
    start: np.ndarray
    steps_walked: np.ndarray
    walk_fell: np.ndarray


def transitions_from_walks(post_states, status, initial) -> Transitions:
    """The step-to-step transitions of walks recorded as their post-impact states.

    Walk i's row j is its post-impact state after step j + 1, NaN after its last completed step. Its transitions:
    initial -> row 0 -> row 1 -> ... and, if it fell, its last state -> fall; none out of a censored walk's last.

    Parameters
    ----------
    post_states : array_like
        (n_walks, steps, d) post-impact states: finite rows, then NaN rows.
    status : array_like of str or of bool
        (n_walks,) walk statuses (``workbench.core.verdict.STATUSES``, as ``WalkBatch.status``; those in
        CENSORED_STATUSES are censored, the others falls), or bools (True: fell).
    initial : array_like
        (d,) or (n_walks, d) the state each walk started from.

    Returns
    -------
    Transitions
        The transitions, in walk order.

    Raises
    ------
    ParameterError
        Shapes that disagree, a row partly NaN, a finite row after a NaN one, an unknown status.

    Examples
    --------
    >>> x = np.array([[[1.0], [2.0]], [[1.0], [np.nan]]])    # 2 walks, 2 steps, 1 coordinate
    >>> t = transitions_from_walks(x, ["completed", "fell"], [0.0])
    >>> t.pre.ravel().tolist(), t.post.ravel().tolist(), t.steps_walked.tolist(), t.walk_fell.tolist()
    ([0.0, 1.0, 0.0, 1.0], [1.0, 2.0, 1.0, nan], [2, 1], [False, True])
    """
    x = np.asarray(post_states, dtype=float)
    if x.ndim != 3 or x.shape[0] == 0 or x.shape[2] == 0:
        raise ParameterError(f"`post_states` must be (n_walks, steps, d), n_walks and d >= 1 (got shape {x.shape})")
    w, steps, dim = x.shape
    finite = np.isfinite(x).all(2)
    k = finite.sum(1)
    rows_ok = (finite | np.isnan(x).all(2)) & (finite == (np.arange(steps) < k[:, None]))
    if not rows_ok.all():
        raise ParameterError(f"`post_states`[{np.argwhere(~rows_ok)[0].tolist()}] breaks the rule: finite rows, then "
                             "all-NaN rows (a row partly NaN, or finite after a NaN one)")
    st = np.asarray(status)
    st = st.astype(str) if st.dtype.kind == "O" and all(isinstance(v, str) for v in st.flat) else st   # WalkBatch
    unknown = sorted(set(st.tolist()) - set(STATUSES)) if st.dtype.kind == "U" else []
    if st.shape != (w,) or st.dtype.kind not in "bU" or unknown:
        raise ParameterError(f"`status` must be ({w},) bools or statuses among {sorted(STATUSES)} (got shape "
                             f"{st.shape}, dtype {st.dtype}{', unknown ' + str(unknown) if unknown else ''})")
    fell = st.astype(bool) if st.dtype.kind == "b" else ~np.isin(st, sorted(CENSORED_STATUSES))
    if np.shape(initial) not in ((dim,), (w, dim)) or not np.isfinite(np.asarray(initial, dtype=float)).all():
        raise ParameterError(f"`initial` must be finite, of shape ({dim},) or ({w}, {dim}) (got {np.shape(initial)})")
    x0 = np.broadcast_to(np.asarray(initial, dtype=float), (w, dim))
    y = np.concatenate([x0[:, None], x, np.full((w, 1, dim), np.nan)], axis=1)   # (w, steps + 2, d)
    j = np.arange(steps + 1)
    falls = (j == k[:, None]) & fell[:, None]
    keep = (j < k[:, None]) | falls
    post = np.where(falls[..., None], np.nan, y[:, 1:])
    return Transitions(*(_readonly(a) for a in (y[:, :-1][keep], post[keep], x0, k, fell)))


@dataclass(frozen=True)
class ChainMfpt:
    """First passage to the fall of a Markov chain over mesh cells (:func:`chain_mfpt`).

    Attributes
    ----------
    matrix : numpy.ndarray
        (k+1, k+1) row-stochastic; the last state, the fall, absorbs. Q is its top-left (k, k) block.
    mfpt : numpy.ndarray
        (k,) from each cell the expected steps completed before the fall, (I - Q)^-1 Q 1 = (I - Q)^-1 1 - 1 (the
        transitions to absorption less the fatal one; inf: it may never fall).
    lambda2, byl_tedrake_mfpt : float
        The second-largest eigenvalue of ``matrix`` (Q's spectral radius; the largest, 1, is the fall's), and Byl &
        Tedrake's 1 / (1 - lambda2): the MFPT from the quasi-stationary distribution plus 1 (the fatal step).
    quasi_stationary, start : numpy.ndarray
        (k,) Q's left Perron vector summing to 1 (where a walker that has not fallen is, after the transient), and
        the start distribution used.
    mfpt_start : float
        start . mfpt
    """

    matrix: np.ndarray
    mfpt: np.ndarray
    lambda2: float
    byl_tedrake_mfpt: float
    quasi_stationary: np.ndarray
    start: np.ndarray
    mfpt_start: float


def _closure(seed: np.ndarray, edges: np.ndarray) -> np.ndarray:
    while True:   # the cells from which a cell of ``seed`` can be reached along ``edges``
        grown = seed | (edges & seed).any(1)
        if (grown == seed).all():
            return seed
        seed = grown


def chain_mfpt(matrix, start=None) -> ChainMfpt:
    """Expected steps completed before the fall from every cell of a chain whose last state is the absorbing fall.

    A step from cell i completes into j with probability Q_ij, then m_j more follow: m = Q (1 + m), so
    m = (I - Q)^-1 Q 1 = (I - Q)^-1 1 - 1. A cell that can reach cells that never lead to the fall has m = inf
    (and lambda2 is 1).

    Parameters
    ----------
    matrix : array_like
        (k+1, k+1), 1 <= k <= MAX_CELLS, rows summing to 1 within 1e-9, the last state absorbing.
    start : array_like, optional
        (k,) the start distribution (non-negative, summing to 1); default the quasi-stationary one, from which
        mfpt_start = lambda2 / (1 - lambda2).

    Returns
    -------
    ChainMfpt
        The MFPT per cell and from the start, lambda2.

    Raises
    ------
    ParameterError
        A matrix not square, not stochastic, not absorbing in its last state, too large; a bad ``start``.

    Examples
    --------
    >>> p = 0.1   # one cell that falls with probability p per step: K geometric, MFPT (1 - p) / p
    >>> chain_mfpt([[1 - p, p], [0, 1]]).mfpt.round(9).tolist()
    [9.0]
    """
    p = np.asarray(matrix, dtype=float)
    if p.ndim != 2 or p.shape[0] != p.shape[1] or not 2 <= p.shape[0] <= MAX_CELLS + 1:
        raise ParameterError(f"`matrix` must be (k+1, k+1) with 1 <= k <= {MAX_CELLS} (MAX_CELLS) (got {p.shape})")
    k = p.shape[0] - 1
    off = float(np.abs(p.sum(1) - 1).max()) if np.isfinite(p).all() else math.inf
    if off > 1e-9 or p.min() < 0:
        raise ParameterError(f"`matrix` must be finite, non-negative, its rows summing to 1 (a row off by {off:g})")
    if p[k, k] != 1:
        raise ParameterError(f"`matrix`[{k}, {k}]={p[k, k]} must be 1: the last state, the fall, absorbs")
    q = p[:k, :k]
    never = ~_closure(p[:k, k] > 0, q > 0)
    ok = ~_closure(never, q > 0)
    t = np.full(k, math.inf)
    if ok.any():
        t[ok] = np.linalg.solve(np.eye(int(ok.sum())) - q[np.ix_(ok, ok)], np.ones(int(ok.sum())))
    values, vectors = np.linalg.eig(q.T)
    qsd = np.abs(vectors[:, int(np.argmax(values.real))].real)
    qsd /= qsd.sum()
    lam = 1.0 if never.any() else float(min(np.abs(values).max(), 1.0))
    pi = qsd if start is None else np.asarray(start, dtype=float)
    if pi.shape != (k,) or not np.isfinite(pi).all() or pi.min() < 0 or abs(pi.sum() - 1) > 1e-9:
        raise ParameterError(f"`start` must be ({k},) non-negative numbers summing to 1 (got shape {pi.shape})")
    m_start = math.inf if (pi[~ok] > 0).any() else float(pi[ok] @ (t[ok] - 1))
    return ChainMfpt(*(_readonly(a) for a in (p, t - 1)), lam, math.inf if lam >= 1 else 1 / (1 - lam),
                     _readonly(qsd), _readonly(pi), m_start)


@dataclass(frozen=True)
class MarkovMfpt:
    """Saglam & Byl's meshed MFPT from sampled step-to-step transitions (:func:`markov_mfpt`).

    Attributes
    ----------
    chain : ChainMfpt
        The chain over the cells and the fall, and its MFPTs.
    mesh, mesh_index : numpy.ndarray
        (k, d) the cells' points (the states' units), and their rows in the given mesh or the k-means centres
        (points no transition starts from are dropped, so that every row of the matrix is estimated).
    scale : numpy.ndarray
        (d,) distances are measured on state / scale.
    samples, falls : numpy.ndarray
        (k,) transitions from each cell and those that fell.
    """

    chain: ChainMfpt
    mesh: np.ndarray
    mesh_index: np.ndarray
    scale: np.ndarray
    samples: np.ndarray
    falls: np.ndarray

    @property
    def sparse(self) -> np.ndarray:
        """(k,) bool: cells with fewer than MIN_CELL_SAMPLES transitions (their row of the matrix is coarse)."""
        return self.samples < MIN_CELL_SAMPLES


def _nearest(z: np.ndarray, centres: np.ndarray) -> np.ndarray:
    out = np.empty(len(z), dtype=np.int64)
    norms = (centres**2).sum(1)
    for s in range(0, len(z), _CHUNK):
        out[s:s + _CHUNK] = (norms - 2 * z[s:s + _CHUNK] @ centres.T).argmin(1)
    return out


def _kmeans(z: np.ndarray, cells: int, seed: int) -> np.ndarray:
    """Seeded k-means++ then Lloyd's iterations: at most ``cells`` centres (fewer with fewer distinct points)."""
    rng = np.random.default_rng(seed)
    fit = max(20_000, _FIT * cells)
    z = z[rng.choice(len(z), fit, replace=False)] if len(z) > fit else z
    c = [z[rng.integers(len(z))]]
    d2 = ((z - c[0]) ** 2).sum(1)
    while len(c) < cells and d2.sum() > 0:
        c.append(z[rng.choice(len(z), p=d2 / d2.sum())])
        d2 = np.minimum(d2, ((z - c[-1]) ** 2).sum(1))
    c = np.array(c)
    labels = _nearest(z, c)
    for _ in range(_LLOYD):
        counts = np.bincount(labels, minlength=len(c))
        sums = np.stack([np.bincount(labels, weights=col, minlength=len(c)) for col in z.T], axis=1)
        c = np.where(counts[:, None] > 0, sums / np.maximum(counts, 1)[:, None], c)   # an emptied centre stays
        new = _nearest(z, c)
        if (new == labels).all():
            break
        labels = new
    return c


def _states(name: str, value, dim: int | None, finite: bool = True, rows: int | None = None) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    if a.ndim != 2 or not 1 <= a.shape[0] <= (rows or a.shape[0]) or a.shape[1] == 0 or dim not in (None, a.shape[1]):
        limit = f", n <= {rows} (MAX_CELLS)" if rows else ""
        raise ParameterError(f"`{name}` must be (n, {dim or 'd'}) states, n >= 1{limit} (got shape {a.shape})")
    if finite and not np.isfinite(a).all():
        raise ParameterError(f"`{name}` must be finite (a fall is a NaN row of `post`)")
    return a


def markov_mfpt(pre, post, *, start=None, mesh=None, cells: int = 50, scale=None, seed: int = 0) -> MarkovMfpt:
    """The MFPT of a walker from sampled step-to-step transitions, through a mesh of states (Saglam & Byl).

    Each transition gets the cell of its pre-state and of its post-state (the nearest mesh point in scaled
    distance) or the fall; the counts give the transition matrix, :func:`chain_mfpt` the MFPT. The mesh is the
    given points or seeded k-means++ centres of the pre-states; points no transition starts from are dropped (a
    post-state goes to the nearest kept one). A warning counts the cells with under MIN_CELL_SAMPLES transitions.

    Parameters
    ----------
    pre : array_like
        (n, d) the states the steps started from (``mesh[i]`` for a step from mesh point i).
    post : array_like
        (n, d) the post-impact states the steps ended in; an all-NaN row is a fall.
    start : array_like, optional
        (m, d) states walks start from: their cells' histogram is the start distribution. Default: the
        quasi-stationary distribution.
    mesh : array_like, optional
        (k, d) mesh points, k <= MAX_CELLS; default k-means.
    cells : int, optional
        The k-means centres, in [1, MAX_CELLS] (fewer if the pre-states have fewer distinct points).
    scale : array_like, optional
        (d,) positive per-coordinate scales; default each coordinate's standard deviation over the states (1 where
        it is 0), so that angles and rates weigh alike.
    seed : int, optional
        The k-means seed, >= 0.

    Returns
    -------
    MarkovMfpt
        The mesh, the counts, the chain and its MFPTs.

    Raises
    ------
    ParameterError
        Shapes that disagree, non-finite states, a partly NaN ``post`` row, a bad ``cells``, ``scale`` or ``seed``.
    """
    cells, seed = check_int("cells", cells, 1, MAX_CELLS, limit="MAX_CELLS"), check_int("seed", seed, 0)
    points = None if mesh is None else _states("mesh", mesh, None, rows=MAX_CELLS)
    xpre = _states("pre", pre, None if points is None else points.shape[1])
    n, dim = xpre.shape
    xpost = _states("post", post, dim, finite=False)
    if len(xpost) != n:
        raise ParameterError(f"`pre` and `post` must hold as many transitions (got {n} and {len(xpost)})")
    fell = np.isnan(xpost).all(1)
    if not (fell | np.isfinite(xpost).all(1)).all():
        raise ParameterError("`post` rows must be all finite or all NaN (a fall)")
    if scale is None:
        sd = np.concatenate([a for a in (xpre, xpost[~fell], points) if a is not None]).std(0)
        sc = np.where(sd > 0, sd, 1.0)
    elif np.shape(scale) != (dim,) or not (np.isfinite(sc := np.asarray(scale, dtype=float)).all() and sc.min() > 0):
        raise ParameterError(f"`scale`={np.asarray(scale).tolist()} must be ({dim},) positive finite numbers")
    points = _kmeans(xpre / sc, cells, seed) * sc if points is None else points
    z = points / sc
    used, pre_cell = np.unique(_nearest(xpre / sc, z), return_inverse=True)
    k = len(used)
    post_cell = np.full(n, k)
    post_cell[~fell] = _nearest(xpost[~fell] / sc, z[used])
    counts = np.bincount(pre_cell * (k + 1) + post_cell, minlength=k * (k + 1)).reshape(k, k + 1)
    samples = counts.sum(1)
    matrix = np.vstack([counts / samples[:, None], np.eye(k + 1)[k]])
    xs = None if start is None else _states("start", start, dim)
    pi = None if xs is None else np.bincount(_nearest(xs / sc, z[used]), minlength=k) / len(xs)
    result = MarkovMfpt(chain_mfpt(matrix, pi), *(_readonly(a) for a in (points[used], used, sc, samples,
                                                                          counts[:, k])))
    if result.sparse.any():
        warnings.warn(f"{int(result.sparse.sum())} of {k} mesh cells have fewer than {MIN_CELL_SAMPLES} transitions "
                      "(MarkovMfpt.sparse): their rows of the transition matrix are coarse", stacklevel=2)
    return result
