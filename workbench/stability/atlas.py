"""Maps of gain space: 2-D slices evaluated in batch (frozen-time margin, det M of eq 31, walk outcome, Floquet).

A :class:`GainSlice` is a 2-D grid of gain sets: two axes (e.g. ``"lam0"``, the same value on all four joints, or
``"alpha0_1"``, joint 1 only) over a base gain set (the paper's). Its :meth:`GainSlice.matrix` is the (K, 21) stack
of packed gain vectors, row k = grid point ``np.unravel_index(k, shape)``.

- :class:`MarginBatch`: the frozen-time margin sigma = min over the step of -max Re eig A(t) (section 5) of K gain
  sets in one call: ``Stability.margin_functions``' compiled maps over the gait samples, mapped once more over
  the gain sets (``casadi.Function.map``; no Python loop per gain set), then the certified route of
  ``hurwitz.margin_function`` vectorised: eigenvalues at the seed samples give sigma_c per gain set, the Routh
  first column of A + sigma_c I at every sample excludes most samples, eigenvalues are taken at the rest (A there
  from a compiled map over (sample, gain set) pairs). The same values as ``Stability.margin_fn``; only those
  matrices cross into numpy (converting CasADi's outputs, not evaluating them, is what costs).
  :meth:`MarginBatch.det_M` maps det M of eq 31 the same way.
- :func:`margin_slice`: those maps over a slice, with the same-sign guideline lam0_i alpha0_i >= 0 (``SliceMaps``).

The walk-based maps (``walk_outcomes``, ``spectral_radii``, ``compare_criteria``, ``WalkOutcomes``, ``OUTCOMES``)
live in ``workbench.stability.atlas_walks`` and are re-exported here.
"""

from __future__ import annotations

import re
import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from workbench.core.errors import ParameterError
from workbench.core.layout import GAINS
from workbench.core.result import CompletedResult
from workbench.core.validate import check_choice, check_int
from workbench.model.control import SurfaceGains
from workbench.model.reduced import N_STATES, gain_vector
from workbench.stability.atlas_walks import OUTCOMES, WalkOutcomes, compare_criteria, spectral_radii, walk_outcomes
from workbench.stability.hurwitz import MARGIN_METHODS, margin_of_matrices

__all__ = ["AXIS_BLOCKS", "OUTCOMES", "axis_columns", "GainSlice", "MarginBatch", "SliceMaps", "margin_slice",
           "WalkOutcomes", "walk_outcomes", "spectral_radii", "compare_criteria"]  # the last five: atlas_walks

#: The gain blocks a slice axis may name: ``"lam0"`` (all four joints) or ``"lam0_2"`` (joint 2, 1-based).
AXIS_BLOCKS = ("lam_a", "lam0", "alpha0", "eta", "phi")



def axis_columns(name: str) -> list[int]:
    """The columns of the packed 21-vector (``layout.GAINS``) that a slice axis sets.

    Parameters
    ----------
    name : str
        A block of ``AXIS_BLOCKS`` (every joint: ``"lam0"``) or a block and a joint 1..4 (``"lam_a2"``,
        ``"alpha0_1"``; the underscore is optional after ``lam_a``, needed after ``lam0`` and ``alpha0``).

    Returns
    -------
    list of int
        The column indices.

    Raises
    ------
    ParameterError
        An unknown name.

    Examples
    --------
    >>> axis_columns("lam0"), axis_columns("lam_a2"), axis_columns("alpha0_1")
    ([4, 5, 6, 7], [1], [8])
    """
    m = re.fullmatch(r"(lam_a|lam0|alpha0|eta|phi)(?:_?([1-4]))?", str(name))
    if m is None or (m.group(2) and m.group(1) != "lam_a" and f"{m.group(1)}_{m.group(2)}" != name):
        raise ParameterError(f"slice axis `{name}` must be one of {list(AXIS_BLOCKS)}, optionally with a joint 1-4 "
                             "(lam_a2, lam0_1, alpha0_3)")
    cols = list(range(GAINS[m.group(1)].start, GAINS[m.group(1)].stop))
    return [cols[int(m.group(2)) - 1]] if m.group(2) else cols


@dataclass(frozen=True)
class GainSlice:
    """A 2-D grid of gain sets: ``x_name`` and ``y_name`` varied over ``x`` and ``y``, the rest at ``base``.

    Parameters
    ----------
    x_name, y_name : str
        The axes (``axis_columns``), on different columns.
    x, y : array_like
        The axes' values (1-D, at least 1 each).
    base : SurfaceGains
        The gains off the axes (default: the paper's).

    Examples
    --------
    >>> sl = GainSlice("lam0", [0.0, 100.0, 200.0], "alpha0", [5.0, 14.0])
    >>> sl.shape, sl.matrix().shape
    ((2, 3), (6, 21))
    >>> sl.gains(1, 2).lam0, sl.gains(1, 2).alpha0       # row 1 (y = 14), column 2 (x = 200)
    ((200.0, 200.0, 200.0, 200.0), (14.0, 14.0, 14.0, 14.0))
    >>> sl.contains(SurfaceGains.paper()), sl.contains(SurfaceGains.paper(), exact=True)
    (True, False)
    """

    x_name: str
    x: np.ndarray
    y_name: str
    y: np.ndarray
    base: SurfaceGains = field(default_factory=SurfaceGains.paper)

    def __post_init__(self) -> None:
        for name in ("x", "y"):
            v = np.asarray(getattr(self, name), dtype=float).ravel()
            if v.size < 1 or not np.all(np.isfinite(v)):
                raise ParameterError(f"slice axis `{name}` must hold at least one finite value")
            object.__setattr__(self, name, v)
        if set(axis_columns(self.x_name)) & set(axis_columns(self.y_name)):
            raise ParameterError(f"slice axes `{self.x_name}` and `{self.y_name}` set the same gains")
        if not isinstance(self.base, SurfaceGains):
            raise ParameterError(f"`base` must be a SurfaceGains, got a {type(self.base).__name__}")

    @property
    def shape(self) -> tuple[int, int]:
        """(len(y), len(x)): rows follow y, columns x (``pcolormesh(x, y, values)``)."""
        return (self.y.size, self.x.size)

    def matrix(self) -> np.ndarray:
        """The packed gain vectors of every grid point, row-major over :attr:`shape`.

        Returns
        -------
        numpy.ndarray
            (K, 21), K = len(y) len(x).
        """
        yy, xx = np.meshgrid(self.y, self.x, indexing="ij")
        G = np.tile(self.base.as_vector(), (xx.size, 1))
        G[:, axis_columns(self.x_name)] = xx.reshape(-1, 1)
        G[:, axis_columns(self.y_name)] = yy.reshape(-1, 1)
        return G

    def gains(self, i: int, j: int) -> SurfaceGains:
        """The gains at row ``i`` (y[i]) and column ``j`` (x[j]).

        Parameters
        ----------
        i, j : int
            Row and column.

        Returns
        -------
        SurfaceGains
            Without the same-sign warning (``check_sign=False``).
        """
        v = self.base.as_vector()
        v[axis_columns(self.x_name)] = self.x[j]
        v[axis_columns(self.y_name)] = self.y[i]
        return SurfaceGains.from_vector(v, check_sign=False)

    def coordinates(self, gains) -> tuple[np.ndarray, np.ndarray]:
        """Where a gain set falls on the slice's axes: one (x, y) per column of the axes.

        Parameters
        ----------
        gains : SurfaceGains or array_like
            The gains (or their packed vector).

        Returns
        -------
        xs, ys : numpy.ndarray
            The gains' values on the x and on the y columns; for an all-joint axis one per joint (four equal values
            when the gains are equal on the joints), so per-joint gains show as four points.
        """
        v = gain_vector(gains)
        xs, ys = v[axis_columns(self.x_name)], v[axis_columns(self.y_name)]
        n = max(xs.size, ys.size)
        return np.broadcast_to(xs, n).copy(), np.broadcast_to(ys, n).copy()

    def contains(self, gains, exact: bool = False) -> bool:
        """Whether a gain set lies on the slice's plane (off-axis gains equal to ``base``, equal values on each axis).

        Parameters
        ----------
        gains : SurfaceGains or array_like
            The gains.
        exact : bool
            Also require the point to be a grid node.

        Returns
        -------
        bool
            True on the plane (and on a node with ``exact``).
        """
        v, b = gain_vector(gains), self.base.as_vector()
        cx, cy = axis_columns(self.x_name), axis_columns(self.y_name)
        off = np.setdiff1d(np.arange(v.size), cx + cy)
        if not (np.allclose(v[off], b[off]) and np.ptp(v[cx]) < 1e-12 and np.ptp(v[cy]) < 1e-12):
            return False
        return not exact or bool(np.isclose(self.x, v[cx[0]]).any() and np.isclose(self.y, v[cy[0]]).any())


class MarginBatch:
    """The frozen-time margin (and det M of eq 31) of many gain sets per call, through compiled mapped Functions.

    Parameters
    ----------
    stability : Stability, optional
        The analysis (default ``stability_analysis()``: the paper's gait and model).
    samples : int, optional
        Equally spaced reference samples over the step (default 200, as ``Stability.margin_fn``).
    method : {"certified", "eig"}, optional
        As ``hurwitz.margin_function``: the same value; "eig" takes every eigenvalue.
    ts : array_like, optional
        The sample times (s) instead of ``samples`` equally spaced ones.
    chunk : int, optional
        Gain sets per call of the mapped Functions (default 100,000 // n: 500 for n = 200; building a map over
        more samples takes longer).

    Attributes
    ----------
    stability : Stability
        The analysis.
    ts : numpy.ndarray
        The sample times (s).
    method : str
        As given.
    chunk : int
        As given.

    Examples
    --------
    >>> batch = MarginBatch(samples=50)
    >>> G = np.tile(SurfaceGains.paper().as_vector(), (3, 1))
    >>> G[1, 4:8] = 100.0                                     # lam0 = 100 on every joint
    >>> m = batch(G)
    >>> m.shape, bool(abs(m[0] - batch.stability.margin_fn(50)(G[0])) < 1e-12)
    ((3,), True)
    """

    def __init__(self, stability=None, samples: int = 200, method: str = "certified", ts=None,
                 chunk: int | None = None):
        from workbench.stability.frozen import stability_analysis

        check_choice("method", method, MARGIN_METHODS)
        self.stability = stability or stability_analysis()
        self.ts = self.stability.sample_times(samples) if ts is None else np.asarray(ts, dtype=float).ravel()
        self.method = method
        n = self.ts.size
        self.chunk = check_int("chunk", max(1, 100_000 // n) if chunk is None else chunk, 1, 1_000_000)
        coef = self.stability.coefficients(self.ts)
        self._coef, self._c = coef, ca.DM(coef)
        stride = max(1, n // 16)  # the seed samples of hurwitz.margin_function
        self._seed = np.unique(np.r_[np.arange(0, n, stride), n - 1])
        self._c_seed = ca.DM(coef[:, self._seed])
        self._maps: dict = {}

    def _map(self, what: str):
        """The mapped Functions, built on first use (building a map of an external over n k samples takes time).

        Compiled maps over the samples (``Stability.margin_functions``), mapped again over ``chunk`` gain sets (c,
        the gait numbers, shared): "A" at every sample ("eig", ``matrices``), "A_seed" at the seed samples,
        "routh" the Routh column at every sample, "A_pairs" A at ``chunk`` (sample, gain set) pairs for the samples
        the Routh test cannot exclude, "det" det M at every sample.
        """
        if what not in self._maps:
            S, n, k = self.stability, self.ts.size, self.chunk
            if what == "A":
                f = S.margin_functions(n)["A"].map(f"A_batch_{n}_{k}", "serial", k, [0], [])
            elif what == "A_seed":
                f = S.margin_functions(self._seed.size)["A"].map(f"A_seed_{n}_{k}", "serial", k, [0], [])
            elif what == "routh":
                f = S.margin_functions(n)["routh"].map(f"routh_batch_{n}_{k}", "serial", k, [0], [])
            elif what == "A_pairs":
                f = S.margin_functions(1)["A"].map(f"A_pairs_{k}", "serial", k, [], [])
            else:
                det_n = S.det_M_compact.map(f"det_M_{n}", "serial", n, [1], [])
                f = det_n.map(f"det_M_batch_{n}_{k}", "serial", k, [0], [])
            self._maps[what] = f
        return self._maps[what]

    def _chunks(self, gains):
        G = np.atleast_2d(np.asarray(gains, dtype=float))
        if G.ndim != 2 or G.shape[1] != GAINS.size:
            raise ParameterError(f"`gains` must be a (K, {GAINS.size}) matrix of packed gain vectors, got {G.shape}")
        for s in range(0, G.shape[0], self.chunk):
            block = G[s:s + self.chunk]
            pad = np.vstack([block, np.repeat(block[-1:], self.chunk - block.shape[0], axis=0)])
            yield block.shape[0], pad.T

    def matrices(self, gains) -> np.ndarray:
        """A(t) at every sample for every gain set.

        Parameters
        ----------
        gains : array_like
            (K, 21) packed gain vectors.

        Returns
        -------
        numpy.ndarray
            (K, n, 6, 6).
        """
        n = self.ts.size
        out = []
        for m, Gt in self._chunks(gains):
            A = np.array(self._map("A")(self._c, Gt)).reshape(N_STATES, self.chunk, n, N_STATES).transpose(1, 2, 0, 3)
            out.append(A[:m])
        return np.concatenate(out)

    def __call__(self, gains) -> np.ndarray:
        """The margin sigma = min over the samples of -max Re eig A(t), per gain set (1/s).

        Parameters
        ----------
        gains : array_like
            (K, 21) packed gain vectors (``GainSlice.matrix``), or one vector.

        Returns
        -------
        numpy.ndarray
            (K,) margins; > 0 where every frozen A(t) is Hurwitz.
        """
        n, k, ns = self.ts.size, self.chunk, self._seed.size
        out = []
        for m, Gt in self._chunks(gains):
            if self.method == "eig":
                A = np.array(self._map("A")(self._c, Gt)).reshape(N_STATES, k, n, N_STATES).transpose(1, 2, 0, 3)[:m]
                out.append(margin_of_matrices(A).min(axis=1))
                continue
            A = np.array(self._map("A_seed")(self._c_seed, Gt)).reshape(N_STATES, k, ns, N_STATES).transpose(1, 2, 0, 3)
            sig_c = margin_of_matrices(A[:m]).min(axis=1)
            shift = np.zeros(k)
            shift[:m] = sig_c + 1e-6 * (1.0 + np.abs(sig_c))
            with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
                r = np.array(self._map("routh")(self._c, Gt, shift[None, :])).reshape(N_STATES, k, n)[:, :m]
            rows, cols = np.nonzero(~np.all(np.isfinite(r) & (r > 0), axis=0))
            sig = sig_c.copy()
            for s in range(0, rows.size, k):  # A at the samples not excluded, k (sample, gain set) pairs per call
                kk, ii = rows[s:s + k], cols[s:s + k]
                pad = np.r_[np.arange(kk.size), np.zeros(k - kk.size, dtype=int)]
                C, Gp = self._coef[:, ii[pad]], Gt[:, kk[pad]]
                Ap = np.array(self._map("A_pairs")(C, Gp)).reshape(N_STATES, k, N_STATES).transpose(1, 0, 2)[:kk.size]
                np.minimum.at(sig, kk, margin_of_matrices(Ap))
            out.append(sig)
        return np.concatenate(out)

    def det_M(self, gains) -> np.ndarray:
        """det M of eq 31 at every sample for every gain set (only alpha0 enters).

        Parameters
        ----------
        gains : array_like
            (K, 21) packed gain vectors.

        Returns
        -------
        numpy.ndarray
            (K, n).
        """
        n = self.ts.size
        return np.concatenate([np.array(self._map("det")(self._c, Gt)).reshape(self.chunk, n)[:m]
                               for m, Gt in self._chunks(gains)])

    def det_M_range(self, gains) -> np.ndarray:
        """The smallest and largest det M of eq 31 over the gait's samples, per gain set.

        M is singular somewhere along the gait where the range holds 0 (``min <= 0 <= max``); the contours
        min = 0 and max = 0 bound that region even between grid nodes.

        Parameters
        ----------
        gains : array_like
            (K, 21) packed gain vectors.

        Returns
        -------
        numpy.ndarray
            (K, 2): [min, max].
        """
        d = self.det_M(gains)
        return np.stack([d.min(axis=1), d.max(axis=1)], axis=1)


@dataclass
class SliceMaps(CompletedResult):
    """The frozen-time maps of one :class:`GainSlice` (``margin_slice``), each of the slice's ``shape`` (a
    ``workbench.core.result.Result`` whose ``status`` is ``"completed"``: every point evaluated).

    Attributes
    ----------
    slice : GainSlice
        The slice.
    margin : numpy.ndarray
        The frozen-time margin (1/s).
    det_M_min, det_M_max : numpy.ndarray
        The smallest and largest det M of eq 31 over the gait (M singular somewhere where they bracket 0).
    same_sign : numpy.ndarray
        Whether lam0_i alpha0_i >= 0 on every joint (the paper's guideline), bool.
    wall_time_s : float
        Wall time of the margins and det M.
    """

    slice: GainSlice
    margin: np.ndarray
    det_M_min: np.ndarray
    det_M_max: np.ndarray
    same_sign: np.ndarray
    wall_time_s: float

    kind = "gain slice"

    @property
    def message(self) -> str:
        """One line: the slice's axes and points, and how many are frozen-time Hurwitz."""
        sl = self.slice
        return (f"{self.points} gain sets over {sl.x_name} x {sl.y_name}: {int(np.sum(self.margin > 0))} frozen-time "
                f"Hurwitz, {int(np.sum(self.min_abs_det_M == 0))} with det M changing sign")

    def summary(self) -> dict:
        """The maps' headline numbers, for strict JSON.

        Returns
        -------
        dict
            The vocabulary, then the axes (x_name, y_name), shape, points, hurwitz_points (margin > 0),
            singular_points (det M changes sign), margin_max (1/s) and same_sign_points.
        """
        sl = self.slice
        return self._summary({"x_name": sl.x_name, "y_name": sl.y_name, "shape": list(sl.shape),
                              "points": self.points, "hurwitz_points": int(np.sum(self.margin > 0)),
                              "singular_points": int(np.sum(self.min_abs_det_M == 0)),
                              "margin_max": float(np.nanmax(self.margin)) if np.isfinite(self.margin).any()
                              else None, "same_sign_points": int(np.sum(self.same_sign))})

    @property
    def min_abs_det_M(self) -> np.ndarray:
        """min over the gait of |det M|: 0 where det M changes sign (M singular), the slice's ``shape``."""
        return np.where(self.det_M_min * self.det_M_max <= 0, 0.0,
                        np.minimum(np.abs(self.det_M_min), np.abs(self.det_M_max)))

    @property
    def points(self) -> int:
        """How many gain sets the slice holds."""
        return int(self.margin.size)


def margin_slice(gain_slice: GainSlice, batch: MarginBatch | None = None) -> SliceMaps:
    """The margin, min |det M| and the same-sign guideline over a slice, in batch.

    Parameters
    ----------
    gain_slice : GainSlice
        The slice.
    batch : MarginBatch, optional
        The evaluator (default ``MarginBatch()``).

    Returns
    -------
    SliceMaps
        The maps and the time taken.
    """
    batch = batch or MarginBatch()
    G = gain_slice.matrix()
    t0 = time.perf_counter()
    margin = batch(G)
    det = batch.det_M_range(G)
    wall = time.perf_counter() - t0
    same = np.all(G[:, GAINS["lam0"]] * G[:, GAINS["alpha0"]] >= 0, axis=1)
    shape = gain_slice.shape
    return SliceMaps(gain_slice, margin.reshape(shape), det[:, 0].reshape(shape), det[:, 1].reshape(shape),
                     same.reshape(shape), wall)
