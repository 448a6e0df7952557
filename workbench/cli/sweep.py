"""``workbench sweep``: a sweep spec (or the envelopes, or the sweep benchmark) on local processes or Dask."""

from __future__ import annotations

import sys
from pathlib import Path

from workbench.core.errors import ConfigError
from workbench.sweep.run import NO_WORKER_TIMEOUT, ProgressBar, SweepWorkersLost, default_workers, run_sweep
from workbench.sweep.spec import load_spec

__all__ = ["add_cli"]


def add_cli(sub) -> None:
    """Register ``workbench sweep``.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The ``workbench`` parser's subcommands.
    """
    from workbench.cli.common import bounded_int

    p = sub.add_parser("sweep", help="walk a grid or random sample of config fields in parallel into a Parquet table",
                       description="Walk every point of a sweep spec (a walk config plus a [sweep] table of axes: "
                                   "see `python -c 'import workbench.sweep.run; help(workbench.sweep.run)'` or "
                                   "the README) on "
                                   "local worker processes or a Dask cluster, one row per walk in DIR/results.parquet. "
                                   "Started again with the same spec and --out it skips the finished points. "
                                   "--envelopes runs the robustness envelopes of sweeps/envelopes/ and writes their "
                                   "tables and figures into results/envelopes/. Exit 0 done (failed walks are rows), "
                                   "2 a bad spec or folder, 3 no Dask worker left (--no-worker-timeout), "
                                   "130 interrupted.")
    p.add_argument("spec", nargs="?", metavar="SPEC.toml", help="the sweep spec")
    p.add_argument("--out", metavar="DIR", help="results folder (default: the spec's name with .sweep, in the "
                                                "working folder; --envelopes: results/envelopes)")
    p.add_argument("--workers", type=bounded_int(0, 1024), metavar="N",
                   help=f"local worker processes (default: one per core, here {default_workers()}; 0: this process)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="run on this Dask scheduler (tcp://host:8786; the dask "
                                                          "extra) instead of local processes")
    p.add_argument("--no-worker-timeout", type=_seconds, default=NO_WORKER_TIMEOUT,
                   metavar="SECONDS", help=f"with --scheduler: fail (exit 3) after this long with no live Dask "
                                           f"worker while points are left, instead of waiting (default "
                                           f"{NO_WORKER_TIMEOUT:g})")
    p.add_argument("--envelopes", action="store_true", help="run the envelope sweeps and draw their figures")
    p.add_argument("--bench", action="store_true", help="measure walks per second on 1 and 2 workers (workbench."
                                                        "bench.sweep) into --out (default results/envelopes/"
                                                        "bench_sweep.json)")
    p.add_argument("--scale", choices=("full", "quick", "tiny"), default="full",
                   help="with --envelopes: full (as in the specs), quick or tiny (coarser grids, fewer walks); "
                        "with --bench: quick or tiny run 200 walks per run instead of 4000")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_run_cli)


def _seconds(text: str) -> float:
    """argparse type: a finite number of seconds > 0."""
    import argparse

    from workbench.cli.common import finite_float

    value = finite_float(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be > 0 (seconds)")
    return value


def _run_cli(args) -> int:
    """Check the spec, the folder and the scheduler before any work; run; print what was done. A Dask cluster left
    without workers is a failure verdict (exit 3), not a usage error."""
    from workbench.cli.common import EXIT_FAILED

    try:
        return _run(args)
    except SweepWorkersLost as err:
        print(f"workbench: error: {err}", file=sys.stderr)
        return EXIT_FAILED


#: The loggers kept off stderr below CRITICAL when the command runs on a Dask scheduler: reconnect attempts and the
#: tracebacks of results lost with a cluster going away (also while the process exits); the command says what
#: happened in one line, and the cluster's own logs keep the details.
DASK_LOGGERS = ("distributed.client", "distributed.utils", "distributed.comm", "tornado.application")


def _run(args) -> int:
    import logging

    from workbench.cli.common import EXIT_OK

    if args.scheduler and not getattr(args, "debug", False):
        try:
            import distributed  # noqa: F401 - first: importing it sets its loggers' levels
        except ImportError:  # run_sweep says what to install
            pass
        for name in DASK_LOGGERS:
            logging.getLogger(name).setLevel(logging.CRITICAL)
    progress = None if args.quiet else ProgressBar()
    if args.bench:
        if args.spec or args.envelopes:
            raise ConfigError("--bench runs its own sweep: give no SPEC.toml and no --envelopes")
        from workbench.bench.sweep import run_bench

        run_bench(args.out or "results/envelopes/bench_sweep.json", quick=args.scale != "full",
                  progress=None if args.quiet else print)
        return EXIT_OK
    if args.envelopes:
        if args.spec:
            raise ConfigError("give either SPEC.toml or --envelopes, not both")
        from workbench.sweep.envelopes import run_envelopes

        run_envelopes(args.out or "results/envelopes", workers=args.workers, scheduler=args.scheduler,
                      progress=progress, scale=args.scale)
        return EXIT_OK
    if not args.spec:
        raise ConfigError("give a sweep spec SPEC.toml (or --envelopes)")
    spec = load_spec(args.spec)
    # --out is created (and checked) by run_sweep once the spec and its table are known to be sound
    out = Path(args.out or Path(args.spec).with_suffix(".sweep").name)
    report = run_sweep(spec, out, args.workers, args.scheduler, progress, no_worker_timeout=args.no_worker_timeout)
    print(report.report())
    return EXIT_OK
