"""The Routh-Hurwitz test of the frozen-time matrices A(t) (paper section 5, as pinned in ``docs/conventions.md``).

The characteristic polynomial b6 s^6 + ... + b0 of a 6x6 A (monic here, b6 = 1: the paper's b6 is a positive
configuration-dependent factor, which changes no sign) gives the 13 Hurwitz quantities h1..h13 (the Routh rows of
docs/conventions.md); sigma = -max Re eig A is the eigenvalue margin. All h > 0 exactly when sigma > 0.

Here: the symbolic pieces (:func:`charpoly_expr`, :func:`routh_expr`), the numeric verdicts
(:func:`hurwitz_verdict`, :func:`margin_of_matrices`), the fast certified margin over many samples that the tuner
calls (:func:`margin_function`), and :class:`HurwitzResult`, what an analysis along the reference or a walk returns
(``workbench.stability.frozen``).
"""

from __future__ import annotations

import functools
import json
import math
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from workbench.core.result import Result
from workbench.core.validate import check_choice
from workbench.model.control import SurfaceGains
from workbench.model.reduced import N_STATES, as_gains, gain_vector

__all__ = [
    "N_HURWITZ", "HURWITZ_LABELS", "HURWITZ_DEGREES", "ROUTH_FIRST_COLUMN", "MARGIN_METHODS", "charpoly_expr",
    "routh_expr", "polynomial_functions", "hurwitz_verdict", "margin_of_matrices", "margin_function", "HurwitzResult",
]

#: Number of Hurwitz quantities h1..h13.
N_HURWITZ = 13
#: h1..h7 = b6..b0, h8..h13 = c1, c2, d1, d2, e1, f1 (Routh rows, docs/conventions.md).
HURWITZ_LABELS = ("b6", "b5", "b4", "b3", "b2", "b1", "b0", "c1", "c2", "d1", "d2", "e1", "f1")
#: Physical degree of each h in 1/s (b_k ~ s^-(6-k)); h / omega^degree is dimensionless.
HURWITZ_DEGREES = (0, 1, 2, 3, 4, 5, 6, 2, 4, 3, 5, 4, 5)
#: Indices (0-based) of the Routh array's first column among h1..h13: b6, b5, c1, d1, e1, f1 (and b0).
ROUTH_FIRST_COLUMN = (0, 1, 7, 9, 11, 12, 6)
#: How :func:`margin_function` finds the minimum: "certified" (Routh-screened) or "eig" (every eigenvalue).
MARGIN_METHODS = ("certified", "eig")


def charpoly_expr(A):
    """Monic characteristic polynomial of a square matrix, by Faddeev-LeVerrier.

    det(sI - A) = sum_k b_k s^k, exact in exact arithmetic (only products and traces, no divisions but by k), so it
    is a smooth expression of A's entries that CasADi differentiates.

    Parameters
    ----------
    A : casadi.SX, casadi.MX or casadi.DM
        A square n x n matrix.

    Returns
    -------
    casadi.SX, casadi.MX or casadi.DM
        [b_n, ..., b_0] (n + 1), b_n = 1.

    Examples
    --------
    >>> A = ca.DM([[0, 1], [-2, -3]])           # eigenvalues -1 and -2: s^2 + 3 s + 2
    >>> np.array(charpoly_expr(A)).ravel().tolist()
    [1.0, 3.0, 2.0]
    """
    n = A.shape[0]
    coeffs = [ca.DM(1.0)]
    Mk = ca.DM.zeros(n, n)
    c_prev = ca.DM(1.0)
    for k in range(1, n + 1):
        Mk = ca.mtimes(A, Mk) + c_prev * ca.DM.eye(n)
        c_prev = -ca.trace(ca.mtimes(A, Mk)) / k
        coeffs.append(c_prev)
    return ca.vertcat(*coeffs)


def routh_expr(b):
    """The 13 Hurwitz quantities of a degree-6 polynomial, as pinned in docs/conventions.md (Routh rows, eqs 42-43).

    Parameters
    ----------
    b : casadi.SX, casadi.MX or casadi.DM
        The coefficients [b6, ..., b0] (7).

    Returns
    -------
    casadi.SX, casadi.MX or casadi.DM
        h1..h13 = b6..b0, c1, c2, d1, d2, e1, f1 (13, ``HURWITZ_LABELS``); the polynomial is Hurwitz when all are
        > 0 (``hurwitz_verdict``).

    Examples
    --------
    >>> h = np.array(routh_expr(ca.DM([1, 6, 15, 20, 15, 6, 1]))).ravel()    # (s + 1)^6
    >>> bool(hurwitz_verdict(h))
    True
    """
    b6, b5, b4, b3, b2, b1, b0 = (b[i] for i in range(7))
    c1 = (b5 * b4 - b6 * b3) / b5
    c2 = (b5 * b2 - b6 * b1) / b5
    d1 = (c1 * b3 - b5 * c2) / c1
    d2 = (c1 * b1 - b5 * b0) / c1
    e1 = (d1 * c2 - c1 * d2) / d1
    f1 = (e1 * d2 - d1 * b0) / e1
    return ca.vertcat(b6, b5, b4, b3, b2, b1, b0, c1, c2, d1, d2, e1, f1)


@functools.lru_cache(maxsize=1)
def polynomial_functions() -> tuple[ca.Function, ca.Function]:
    """The characteristic polynomial and the Routh rows of a 6x6 matrix as ``casadi.Function`` objects (built once).

    Returns
    -------
    charpoly : casadi.Function
        ``charpoly(A) -> b``: [b6..b0] of a 6x6 A, monic (:func:`charpoly_expr`).
    routh : casadi.Function
        ``routh(b) -> h``: h1..h13 of [b6..b0] (:func:`routh_expr`).
    """
    A = ca.SX.sym("A", N_STATES, N_STATES)
    b = ca.SX.sym("b", N_STATES + 1)
    return (ca.Function("charpoly", [A], [charpoly_expr(A)], ["A"], ["b"]),
            ca.Function("routh", [b], [routh_expr(b)], ["b"], ["h"]))


@functools.lru_cache(maxsize=8)
def _polynomial_maps(n: int) -> tuple[ca.Function, ca.Function]:
    return tuple(f.map(n) for f in polynomial_functions())


def hurwitz_verdict(h) -> np.ndarray:
    """True where all 13 quantities are strictly positive (and finite): the polynomial is Hurwitz.

    Parameters
    ----------
    h : array_like
        h1..h13 along the last axis, (..., 13).

    Returns
    -------
    numpy.ndarray of bool
        The verdict per row, shape (...).
    """
    h = np.asarray(h, dtype=float)
    return np.all(np.isfinite(h) & (h > 0), axis=-1)


def margin_of_matrices(A) -> np.ndarray:
    """The eigenvalue margin sigma = -max Re eig(A) of each matrix of a stack (numpy, batched LAPACK).

    Parameters
    ----------
    A : array_like
        A stack of square matrices, (..., n, n).

    Returns
    -------
    numpy.ndarray
        sigma (1/s), shape (...); > 0 where the matrix is Hurwitz.

    Examples
    --------
    >>> float(margin_of_matrices(np.diag([-1.0, -2.0])))
    1.0
    """
    return -np.linalg.eigvals(np.asarray(A, dtype=float)).real.max(axis=-1)


def margin_function(A_map: ca.Function, routh_map: ca.Function, c, method: str = "certified"):
    """A fast ``margin(gains) -> float``: the minimum over n samples of sigma = -max Re eig A.

    ``method="eig"``: numpy eigenvalues of all n matrices. ``method="certified"`` (default, same value): eigenvalues
    on every ``stride``-th sample give a candidate sigma_c; the Routh first column of A + (sigma_c + delta) I at every
    sample proves that all samples it finds Hurwitz have sigma > sigma_c + delta, so they cannot hold the minimum;
    the eigenvalues are then taken at the remaining samples (those with sigma <= sigma_c + delta, near the minimum),
    and the minimum of all eigenvalue margins computed is returned. The value is always an eigenvalue margin of one of
    the samples, and it is the minimum unless the Routh test misjudges a sample by more than delta = 1e-6 (1 +
    |sigma_c|) 1/s (tests compare with ``method="eig"`` on random gains).

    Parameters
    ----------
    A_map : casadi.Function
        ``(c, gains) -> A``: the n matrices side by side (6 x 6n), e.g. ``Stability.margin_functions(n)["A"]``.
    routh_map : casadi.Function
        ``(c, gains, sigma) -> r``: the Routh first column (b5, c1, d1, e1, f1, b0) of A + sigma I at each sample
        (6 x n), e.g. ``Stability.margin_functions(n)["routh"]``.
    c : array_like
        (N_COEF, n) the gait numbers of the n samples (``Stability.coefficients``), both maps' first input.
    method : {"certified", "eig"}, optional
        How the minimum is found (above); the same value.

    Returns
    -------
    callable
        ``margin(gains) -> float``: the minimum eigenvalue margin (1/s) for ``SurfaceGains`` or a packed 21-vector.

    Raises
    ------
    ParameterError
        An unknown ``method``.
    """
    check_choice("method", method, MARGIN_METHODS)
    coef_dm = ca.DM(np.asarray(c, dtype=float))
    n = coef_dm.shape[1]
    stride = max(1, n // 16)
    seed = np.unique(np.r_[np.arange(0, n, stride), n - 1])

    def matrices(gv):
        return np.array(A_map(coef_dm, gv)).reshape(N_STATES, n, N_STATES).transpose(1, 0, 2)

    if method == "eig":
        def margin(gains) -> float:
            return float(margin_of_matrices(matrices(gain_vector(gains))).min())
        return margin

    def margin(gains) -> float:
        gv = gain_vector(gains)
        A = matrices(gv)
        sig_c = float(margin_of_matrices(A[seed]).min())
        delta = 1e-6 * (1.0 + abs(sig_c))
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            r = np.array(routh_map(coef_dm, gv, sig_c + delta))
        rest = np.flatnonzero(~np.all(np.isfinite(r) & (r > 0), axis=0))
        if rest.size == 0:
            return sig_c
        return min(sig_c, float(margin_of_matrices(A[rest]).min()))

    return margin


def _finite(v) -> float | None:
    """A float for JSON: None where the value is NaN or infinite."""
    v = float(v)
    return v if math.isfinite(v) else None


@dataclass
class HurwitzResult(Result):
    """A(t), b, h and eigenvalues at a sequence of N samples (along the reference or a walk); a
    ``workbench.core.result.Result`` whose ``status`` is ``"hurwitz"`` (every frozen A Hurwitz: margin > 0) or
    ``"not_hurwitz"``, and ``success`` whether it is ``"hurwitz"``.

    Attributes
    ----------
    t : numpy.ndarray
        (N,) s: the time in the step for the reference, the walk's time for a walk.
    q0 : numpy.ndarray
        (N,) the torso angle (rad).
    A : numpy.ndarray
        (N, 6, 6) the frozen-time matrices.
    b : numpy.ndarray
        (N, 7) their characteristic polynomials b6..b0, monic.
    h : numpy.ndarray
        (N, 13) h1..h13 of the monic polynomials.
    eigenvalues : numpy.ndarray
        (N, 6) complex (1/s).
    sigma : numpy.ndarray
        (N,) -max Re eig (1/s): > 0 where A is Hurwitz.
    gains : SurfaceGains
        The gains analysed.
    source : str
        ``"reference"`` or ``"walk"``.
    step : numpy.ndarray or None
        (N,) the step of each sample (walk only).
    scale : numpy.ndarray or None
        (N,) |D00 det M| > 0; multiply b or h by it for the paper's denominator-cleared polynomial.
    t_step : numpy.ndarray or None
        (N,) time in the step (s), walk only.
    units : dict
        The units of ``t``, ``q0``, ``sigma`` and ``eigenvalues``.
    wall_time_s : float
        Seconds the analysis took (0 when not timed).

    Examples
    --------
    >>> from workbench.stability.frozen import hurwitz_along_reference
    >>> res = hurwitz_along_reference(samples=50)
    >>> res.A.shape, res.h.shape
    ((50, 6, 6), (50, 13))
    >>> res.agree           # the Routh-Hurwitz verdict and the eigenvalues agree at every sample
    True
    >>> s = res.summary()              # the headline numbers, JSON-ready; report() is the same as text
    >>> round(s["margin"], 2), s["all_hurwitz"], s["step_min"]
    (-3.45, False, None)
    >>> print(res.report().splitlines()[1])
      margin sigma_min = -3.446 1/s at t = ... s, q0 = 5 deg (some frozen A(t) has an eigenvalue with Re >= 0)
    """

    t: np.ndarray
    q0: np.ndarray
    A: np.ndarray
    b: np.ndarray
    h: np.ndarray
    eigenvalues: np.ndarray
    sigma: np.ndarray
    gains: SurfaceGains
    source: str
    step: np.ndarray | None = None
    scale: np.ndarray | None = None
    t_step: np.ndarray | None = None
    units: dict = field(default_factory=lambda: {"t": "s", "q0": "rad", "sigma": "1/s", "eigenvalues": "1/s"})
    wall_time_s: float = 0.0

    kind = "hurwitz"

    @classmethod
    def of_matrices(cls, A, t, q0, gains, source: str, step=None, scale=None, t_step=None,
                    started: float | None = None) -> HurwitzResult:
        """The polynomials, Hurwitz quantities and eigenvalues of a stack of frozen-time matrices.

        Parameters
        ----------
        A : numpy.ndarray
            (N, 6, 6) the matrices.
        t, q0 : array_like
            (N,) their times (s) and torso angles (rad).
        gains : SurfaceGains or array_like
            The gains they were built with (or their packed 21-vector).
        source : str
            ``"reference"`` or ``"walk"``.
        step : array_like, optional
            (N,) the step of each sample (walk only).
        scale : array_like, optional
            (N,) |D00 det M| (default ones).
        t_step : array_like, optional
            (N,) time in the step (s), walk only.
        started : float, optional
            ``time.perf_counter()`` when the analysis began: ``wall_time_s`` runs from it to the end of this call.

        Returns
        -------
        HurwitzResult
            The result.
        """
        n = A.shape[0]
        charpoly, routh = _polynomial_maps(n)
        b = np.array(charpoly(A.transpose(1, 0, 2).reshape(N_STATES, n * N_STATES))).reshape(N_STATES + 1, n).T
        with np.errstate(divide="ignore", invalid="ignore"):
            h = np.array(routh(b.T)).T
        eig = np.linalg.eigvals(A)
        return cls(t=np.asarray(t, float), q0=np.asarray(q0, float), A=A, b=b, h=h, eigenvalues=eig,
                   sigma=-eig.real.max(axis=1), gains=as_gains(gains), source=source,
                   step=None if step is None else np.asarray(step, int),
                   scale=np.ones(n) if scale is None else np.asarray(scale, float),
                   t_step=None if t_step is None else np.asarray(t_step, float),
                   wall_time_s=0.0 if started is None else time.perf_counter() - started)

    @property
    def margin(self) -> float:
        """min over the samples of sigma = -max Re eig A (1/s); > 0 means every frozen A is Hurwitz."""
        return float(self.sigma.min())

    @property
    def status(self) -> str:
        """``"hurwitz"`` (margin > 0) or ``"not_hurwitz"``."""
        return "hurwitz" if self.margin > 0 else "not_hurwitz"

    @property
    def success(self) -> bool:
        """Whether every frozen A is Hurwitz (margin > 0)."""
        return self.margin > 0

    @property
    def message(self) -> str:
        """One line: the margin, where it is, over how many samples."""
        k = self.argmin
        where = f"t = {self.t[k]:.4g} s" + (f" (step {int(self.step[k])})" if self.step is not None else "")
        verdict = "every frozen A(t) Hurwitz" if self.success else "some frozen A(t) has an eigenvalue with Re >= 0"
        return f"margin {self.margin:+.4g} 1/s at {where} over {self.t.size} samples along the {self.source}: {verdict}"

    @property
    def argmin(self) -> int:
        """Index of the sample with the smallest sigma (where the margin is)."""
        return int(np.argmin(self.sigma))

    @property
    def hurwitz(self) -> np.ndarray:
        """Routh-Hurwitz verdict per sample (all h1..h13 > 0)."""
        return hurwitz_verdict(self.h)

    @property
    def agree(self) -> bool:
        """Whether the Routh-Hurwitz verdict matches the sign of the eigenvalue margin at every sample."""
        return bool(np.all(self.hurwitz == (self.sigma > 0)))

    def h_scaled(self) -> np.ndarray:
        """h1..h13 times the positive factor |D00 det M| (same signs; h1 then varies like the paper's b6).

        Returns
        -------
        numpy.ndarray
            (N, 13).
        """
        return self.h * self.scale[:, None]

    def summary(self) -> dict:
        """The headline numbers, JSON-ready (no NaN, no numpy types); :meth:`report` formats them.

        Returns
        -------
        dict
            The vocabulary, then ``source``, ``samples``, ``gains`` (``SurfaceGains.to_dict``); ``margin`` (1/s,
            sigma_min) and where:
            ``argmin``, ``t_min`` (s), ``step_min`` (None along the reference), ``q0_min_deg``;
            ``eigenvalues_at_min`` ([re, im] pairs, 1/s, sorted); ``all_hurwitz`` (margin > 0),
            ``hurwitz_fraction`` (share of samples with all h > 0), ``agree`` (:attr:`agree`); ``h_min``: the
            smallest h1..h13 (monic) over the samples by label ``h1``..``h13`` (None where none is finite); ``units``.
        """
        k = self.argmin
        eig = np.sort_complex(self.eigenvalues[k])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # an h that is NaN at every sample: None below
            h_min = np.nanmin(self.h, axis=0)
        return self._summary({
            "source": self.source, "samples": int(self.t.size), "gains": self.gains.to_dict(),
            "margin": self.margin, "argmin": k, "t_min": float(self.t[k]),
            "step_min": None if self.step is None else int(self.step[k]),
            "q0_min_deg": float(np.degrees(self.q0[k])),
            "eigenvalues_at_min": [[float(v.real), float(v.imag)] for v in eig],
            "all_hurwitz": self.margin > 0, "hurwitz_fraction": float(np.mean(self.hurwitz)), "agree": self.agree,
            "h_min": {f"h{i + 1}": _finite(v) for i, v in enumerate(h_min)},
            "units": {"margin": "1/s", "t_min": "s", "q0_min_deg": "deg", "eigenvalues_at_min": "1/s"},
        })

    def report(self) -> str:
        """:meth:`summary` as a few lines for a person: the margin and where, the eigenvalues there, the verdicts.

        Returns
        -------
        str
            The text, lines separated by newlines.
        """
        s = self.summary()
        g = s["gains"]
        where = f"t = {s['t_min']:.4g} s" + (f" (step {s['step_min']})" if s["step_min"] is not None else "")
        eig = np.array([complex(re, im) for re, im in s["eigenvalues_at_min"]])
        verdict = "every frozen A(t) Hurwitz" if s["all_hurwitz"] else "some frozen A(t) has an eigenvalue with Re >= 0"
        lines = [
            f"Hurwitz analysis along the {s['source']}: {s['samples']} samples, gains lam_a={g['lam_a']}, "
            f"lam0={g['lam0']}, alpha0={g['alpha0']}",
            f"  margin sigma_min = {s['margin']:+.4g} 1/s at {where}, q0 = {s['q0_min_deg']:.3g} deg ({verdict})",
            f"  eigenvalues there: {np.array2string(eig, precision=3)}",
            f"  Routh-Hurwitz: all h > 0 at {100 * s['hurwitz_fraction']:.1f}% of samples; agrees with eigenvalues: "
            f"{s['agree']}",
            "  min h (monic): " + ", ".join(f"{k}={math.nan if v is None else v:.3g}" for k, v in s["h_min"].items()),
            "  (frozen-time test: necessary-style evidence only; the step-to-step map decides walking stability)",
        ]
        return "\n".join(lines)

    def save(self, path) -> Path:
        """Write the arrays, the source and the gains to one ``.npz`` file (read back by :meth:`load`).

        Parameters
        ----------
        path : str or os.PathLike
            The file; ``.npz`` is appended when the name lacks it (as numpy does); folders are created if missing.

        Returns
        -------
        pathlib.Path
            The file written.
        """
        path = Path(path)
        if path.suffix != ".npz":
            path = path.with_name(path.name + ".npz")
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays = {k: getattr(self, k) for k in ("t", "q0", "A", "b", "h", "eigenvalues", "sigma", "scale")}
        if self.step is not None:
            arrays["step"] = self.step
        if self.t_step is not None:
            arrays["t_step"] = self.t_step
        from workbench.core.fileio import atomic_write_bytes, npz_bytes

        arrays.update(source=np.asarray(self.source), gains=np.asarray(json.dumps(self.gains.to_dict())),
                      wall_time_s=np.asarray(self.wall_time_s))
        atomic_write_bytes(path, npz_bytes(arrays))  # checked and atomic, as every file written
        return path

    @classmethod
    def load(cls, path) -> HurwitzResult:
        """Read a result written by :meth:`save`.

        Parameters
        ----------
        path : str or os.PathLike
            The ``.npz`` file.

        Returns
        -------
        HurwitzResult
            The result as saved.
        """
        with np.load(path, allow_pickle=False) as z:
            kw = {k: z[k] for k in z.files if k not in ("source", "gains", "wall_time_s")}
            wall = float(z["wall_time_s"]) if "wall_time_s" in z.files else 0.0  # absent from older files
            return cls(source=str(z["source"]), gains=SurfaceGains.from_dict(json.loads(str(z["gains"]))),
                       wall_time_s=wall, **kw)
