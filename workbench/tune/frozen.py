"""Search of the surface parameters (lam_a, lam0, alpha0) that maximise the minimum frozen-time margin (Ipopt).

``tune(gait, model, options)`` runs a multi-start over the NLP of ``workbench.tune.nlp`` (the epigraph form with the
division-free Routh-Hurwitz conditions, solved by sample exchange), re-checks the best start by eigenvalues on a
dense grid and then sets eta by the rule of ``workbench.tune.options`` (eta does not enter A(t)). It returns a
:class:`TuneResult` (``summary()`` a JSON-ready dict, ``report()`` the text). The settings, ``TuneOptions``,
``TuneBounds`` and ``EtaRule``, and ``eta_rule`` live in ``workbench.tune.options``, the NLP (``TuneProblem``) in
``workbench.tune.nlp``; both are re-exported here. ``workbench tune`` is the command (``add_cli``).

A frozen-time margin is not a proof of walking stability: check the gains by walking them (``--verify``).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np

from workbench.core.errors import ParameterError
from workbench.core.layout import SURFACE
from workbench.core.progress import notify
from workbench.core.result import Result
from workbench.model.biped import Biped
from workbench.model.control import SurfaceGains
from workbench.model.gait import Gait
from workbench.stability.frozen import stability_analysis
from workbench.tune.gains_result import GainsResult
from workbench.tune.nlp import SampleGrid, TuneProblem, cached_problem, solve_on_grid
from workbench.tune.options import EtaRule, TuneBounds, TuneOptions, eta_rule

__all__ = ["tune", "TuneOptions", "EtaRule", "TuneResult", "TuneStart", "TuneProblem", "TuneBounds", "eta_rule"]

_NZ = SURFACE.size  # the tuned gains: the first _NZ of the 21 (lam_a, lam0, alpha0)


@dataclass
class TuneStart(Result):
    """One start of the multi-start: where it began, how Ipopt ended and the margin it reached (a ``Result``).

    Attributes
    ----------
    x0 : numpy.ndarray
        (12,) the start [lam_a, lam0, alpha0].
    status : str
        Ipopt's return status of the last round (or "Grid_Not_Satisfied").
    success : bool
        Converged, feasible at all N samples, and gains that ``SurfaceGains`` accepts.
    iterations : int
        Ipopt iterations over all exchange rounds.
    wall_time_s : float
        Seconds in Ipopt.
    sigma : float
        The epigraph variable reached on the N samples (1/s).
    margin_dense : float
        The gains' margin by eigenvalues on the dense grid (1/s; NaN if the gains were refused).
    gains : SurfaceGains or None
        The gains reached (eta, phi, F0: the paper's), None if refused.
    rounds : int
        Sample-exchange rounds.
    """

    x0: np.ndarray
    status: str
    success: bool
    iterations: int
    wall_time_s: float
    sigma: float
    margin_dense: float
    gains: SurfaceGains | None
    rounds: int = 1

    kind = "tune start"

    @property
    def message(self) -> str:
        """One line: Ipopt's status, the iterations and the margins reached."""
        return (f"{self.status} after {self.iterations} iterations in {self.rounds} exchange round(s): sigma "
                f"{self.sigma:+.4g} 1/s, dense margin {self.margin_dense:+.4g} 1/s"
                + ("" if self.success else " (not accepted)"))

    def summary(self) -> dict:
        """The start's record.

        Returns
        -------
        dict
            Strict-JSON-safe: the vocabulary, then x0, iterations, rounds, sigma, margin_dense (1/s) and gains
            (``to_dict``, or None).
        """
        return self._summary({"x0": self.x0, "iterations": int(self.iterations), "rounds": int(self.rounds),
                              "sigma": self.sigma, "margin_dense": self.margin_dense,
                              "gains": self.gains.to_dict() if self.gains is not None else None})


@dataclass
class TuneResult(GainsResult):
    """The tuned gains and how they were found (``tune``'s result, a ``workbench.core.result.Result``); a failed
    search is a result, not an exception.

    Attributes
    ----------
    gains : SurfaceGains or None
        The tuned gains with eta from ``eta_rule``; None when no start converged.
    margin : float
        Their margin re-checked with eigenvalues on ``dense_samples`` reference samples (1/s; NaN on failure).
    sigma : float
        The epigraph variable Ipopt reached on the N samples (1/s).
    status : str
        Ipopt's status of the best start, or "failed".
    success : bool
        Whether ``gains`` were found.
    message : str
        One line: what was found, or why not.
    iterations : int
        Ipopt iterations of the best start.
    starts : list of TuneStart
        Every start, in order.
    samples, dense_samples : int
        N of the NLP, and of the eigenvalue re-check.
    paper_margin : float
        The paper's gains' margin on the dense grid (1/s), for comparison.
    det_M_range : (float, float)
        det M over the dense grid with the tuned gains.
    eta_info : dict
        ``eta_rule``'s info.
    build_time_s : float
        Seconds spent building the NLP (0 when cached) and the sample grid.
    wall_time_s : float
        Seconds of the whole search (the build, every start and the re-checks).
    """

    gains: SurfaceGains | None
    margin: float
    sigma: float
    status: str
    success: bool
    message: str
    iterations: int
    starts: list = field(default_factory=list)
    samples: int = 0
    dense_samples: int = 0
    paper_margin: float = float("nan")
    det_M_range: tuple = (float("nan"), float("nan"))
    eta_info: dict = field(default_factory=dict)
    build_time_s: float = 0.0
    wall_time_s: float = 0.0

    kind = "tune"

    @property
    def solve_times(self) -> list:
        """Seconds in Ipopt of each start."""
        return [s.wall_time_s for s in self.starts]

    def summary(self) -> dict:
        """The headline numbers; ``report()`` formats them.

        Returns
        -------
        dict
            Strict-JSON-safe: status, success, message, wall_time_s, margin, sigma, paper_margin (1/s), samples,
            dense_samples, starts (count), build_time_s, solve_time_s (per start), det_M_range, gains (``to_dict``,
            or None), eta_rule (``eta_info``).
        """
        g = self.gains
        return self._summary({"margin": self.margin, "sigma": self.sigma, "paper_margin": self.paper_margin,
                              "samples": self.samples, "dense_samples": self.dense_samples,
                              "starts": len(self.starts), "build_time_s": self.build_time_s,
                              "solve_time_s": self.solve_times, "det_M_range": list(self.det_M_range),
                              "gains": g.to_dict() if g is not None else None, "eta_rule": self.eta_info})

    def report(self) -> str:
        """``summary()`` as text, one line per start.

        Returns
        -------
        str
            Several lines, the first ``tune: <status>: <message>``.
        """
        lines = [f"tune: {self.status}: {self.message}",
                 f"  samples N = {self.samples}, starts = {len(self.starts)}, NLP build {self.build_time_s:.2f} s, "
                 f"solve time per start {np.mean(self.solve_times) if self.starts else float('nan'):.2f} s "
                 f"(max {max(self.solve_times, default=float('nan')):.2f} s), {self.wall_time_s:.1f} s in all",
                 f"  paper's gains margin (dense eigenvalues): {self.paper_margin:+.4g} 1/s"]
        if self.gains is not None:
            g = self.gains
            lines += [f"  tuned margin (dense eigenvalues, {self.dense_samples} samples): {self.margin:+.4g} 1/s; "
                      f"epigraph sigma on the N samples {self.sigma:+.4g} 1/s",
                      f"  lam_a = {np.round(g.lam_a, 3).tolist()}, lam0 = {np.round(g.lam0, 3).tolist()}, "
                      f"alpha0 = {np.round(g.alpha0, 3).tolist()}, eta = {np.round(g.eta, 2).tolist()}",
                      f"  det M over the gait in [{self.det_M_range[0]:.3g}, {self.det_M_range[1]:.3g}]"]
        for i, s in enumerate(self.starts):
            lines.append(f"  start {i}: {s.status}, {s.iterations} it, {s.wall_time_s:.2f} s, sigma {s.sigma:+.4g}, "
                         f"dense {s.margin_dense:+.4g}")
        lines.append("  (a frozen-time margin is not a proof of walking stability: check by walking, --verify)")
        return "\n".join(lines)


def _random_start(rng: np.random.Generator, lo: np.ndarray, hi: np.ndarray, same_sign: bool) -> np.ndarray:
    lam_a = np.exp(rng.uniform(np.log(lo[0]), np.log(hi[0]), 4))
    mag0 = np.exp(rng.uniform(np.log(max(1.0, 1e-3 * hi[4])), np.log(hi[4]), 4))
    maga = np.exp(rng.uniform(np.log(max(0.1, 1e-3 * hi[8])), np.log(hi[8]), 4))
    sign0 = rng.choice([-1.0, 1.0], 4)
    signa = sign0 if same_sign else rng.choice([-1.0, 1.0], 4)
    return np.clip(np.r_[lam_a, sign0 * mag0, signa * maga], lo, hi)


def tune(gait: Gait | None = None, model: Biped | None = None, options: TuneOptions | None = None, x0=None,
         progress=None) -> TuneResult:
    """Maximise the minimum frozen-time margin over ``options.samples`` gait samples (Ipopt), multi-start.

    Starts: the paper's gains (clipped into ``options.bounds``), the paper's with lam0 and alpha0 negated, then
    seeded random points; ``options.starts`` counts them all. Switchable constraints: ``same_sign`` (lam0_i alpha0_i
    >= 0), ``det_M_min`` (|det M| >= det_M_min at every sample, on the side of det M's sign at the start; None: off),
    ``bounds`` (every gain). Each start solves the N-sample problem by sample exchange in an NLP of ``slots`` samples
    (``tune_nlp.solve_on_grid``; ``compiled``: its functions as cached C). The best converged start is re-checked by
    eigenvalues on ``dense_samples`` samples, and eta is set by ``eta_rule`` with ``options.eta``.

    Parameters
    ----------
    gait : Gait, optional
        The reference (default: the paper's).
    model : Biped, optional
        The controller's model (default: the gait's biped).
    options : TuneOptions, optional
        The settings (default: ``TuneOptions()``).
    x0 : array_like, optional
        12 gains [lam_a, lam0, alpha0] replacing the first start (clipped into the bounds).
    progress : callable, optional
        A ``workbench.core.progress`` callback (``print`` works), after each phase and start.

    Returns
    -------
    TuneResult
        The gains and the record of every start; ``success`` False (``gains`` None) when no start converged.
    """
    o = options or TuneOptions()
    if not isinstance(o, TuneOptions):
        raise ParameterError(f"`options` must be a TuneOptions, got a {type(o).__name__}")
    samples, starts, seed, same_sign, det_M_min = o.samples, o.starts, o.seed, o.same_sign, o.det_M_min
    bounds, dense_samples, slots = o.bounds, o.dense_samples, o.slots

    def say(message: str, done: int | None = None, total: int | None = None) -> None:
        notify(progress, message, done, total)

    started = time.perf_counter()
    gait = gait or Gait()
    S = stability_analysis(gait, model)
    lo, hi = bounds.arrays()
    say(f"tune: building the NLP ({slots} sample slots) ...")
    prob, build_time = cached_problem(S, slots, o.frequency_scale, o.hessian, o.max_iter, o.compiled)
    t0 = time.perf_counter()
    grid = SampleGrid(S, samples)
    build_time += time.perf_counter() - t0
    say(f"tune: NLP ready ({build_time:.2f} s; {prob.message})")
    margin_dense = S.margin_fn(dense_samples)
    paper_vector = SurfaceGains.paper().as_vector()
    paper, rest = paper_vector[:_NZ], paper_vector[_NZ:]
    rng = np.random.default_rng(seed)
    points = [np.clip(paper, lo, hi), np.clip(paper * np.r_[np.ones(4), -np.ones(8)], lo, hi)]
    if x0 is not None:
        points[0] = np.clip(np.asarray(x0, dtype=float).ravel()[:_NZ], lo, hi)
    while len(points) < starts:
        points.append(_random_start(rng, lo, hi, same_sign))
    points = points[:starts]
    records = []
    for i, g0 in enumerate(points):
        zz, status, ok, iters, el, rounds = solve_on_grid(prob, grid, g0, lo, hi, det_M_min, same_sign)
        gains = None
        dense = float("nan")
        try:
            gains = SurfaceGains.from_vector(np.r_[zz[:_NZ], rest], check_sign=False)
            dense = margin_dense(gains.as_vector())
        except ParameterError:
            ok = False
        records.append(TuneStart(g0, status, ok, iters, el, float(zz[-1]), dense, gains, rounds))
        say(f"tune: start {i + 1}/{len(points)}: {status}, {iters} iterations in {rounds} exchange round(s), "
            f"{el:.2f} s, sigma {zz[-1]:+.4g}, dense margin {dense:+.4g} 1/s", i + 1, len(points))
    paper_margin = margin_dense(paper_vector)
    good = [r for r in records if r.success and np.isfinite(r.margin_dense)]
    if not good:
        return TuneResult(None, float("nan"), float("nan"), "failed", False,
                          "no start converged: " + "; ".join(r.status for r in records), 0, records, samples,
                          dense_samples, paper_margin, build_time_s=build_time,
                          wall_time_s=time.perf_counter() - started)
    best = max(good, key=lambda r: r.margin_dense)
    eta, info = eta_rule(best.gains, gait, S.model, o.eta)
    gains = dataclasses.replace(best.gains, eta=tuple(eta))
    dets = np.array(S.det_M_compact.map(dense_samples)(S.coefficients(S.sample_times(dense_samples)),
                                                      gains.as_vector())).ravel()
    msg = (f"best of {len(good)} converged start(s): margin {best.margin_dense:+.4g} 1/s by eigenvalues on "
           f"{dense_samples} samples (Ipopt sigma {best.sigma:+.4g} on {samples})")
    if best.margin_dense < best.sigma - 1e-3 * max(1.0, abs(best.sigma)):
        msg += "; the dense grid finds a smaller margin than the N samples: raise `samples`"
    return TuneResult(gains, best.margin_dense, best.sigma, best.status, True, msg, best.iterations, records,
                      samples, dense_samples, paper_margin, (float(dets.min()), float(dets.max())), info, build_time,
                      time.perf_counter() - started)


# ---------------------------------------------------------------------------------------------------------------
# CLI
# ---------------------------------------------------------------------------------------------------------------
