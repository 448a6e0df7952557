"""``workbench bench``: the speed figures into results/bench.json."""

from __future__ import annotations

from workbench.bench import MAX_REPEATS, bench

__all__ = ["add_cli"]


def add_cli(sub) -> None:
    """Register ``workbench bench``.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The ``workbench`` parser's subcommands.
    """
    from workbench.cli.common import bounded_int

    p = sub.add_parser("bench", help="measure the compiled walk, the baseline, dynamics, tuner and compile times",
                       description="Measure the compiled walk, the baseline, dynamics, tuner and compile times; write "
                                   "the figures to the JSON file --out (an exact file name, checked before the work, "
                                   "written atomically). Exit 0, or 2 on a usage error.")
    p.add_argument("--out", default="results/bench.json", metavar="FILE",
                   help="JSON output file (default results/bench.json)")
    p.add_argument("--quick", action="store_true", help="10-step walks and single repeats")
    p.add_argument("--repeats", type=bounded_int(1, MAX_REPEATS),
                   help=f"repeats per timing (default 3, quick 1; at most {MAX_REPEATS})")
    p.add_argument("--only", choices=("robustness",), default=None,
                   help="run only this section and replace its key in --out (the other sections keep their run; the "
                        "section records its own machine and time)")
    p.set_defaults(func=_run_cli)


def _run_cli(args) -> int:
    """Check --out before the minutes of measuring; ``bench`` writes it in one atomic step."""
    from workbench.cli.common import EXIT_OK
    from workbench.core.fileio import check_writable_file

    out = check_writable_file(args.out)
    if args.only:
        import json
        from pathlib import Path

        from workbench.bench import bench_robustness, machine_info
        from workbench.core.errors import ConfigError
        from workbench.core.fileio import atomic_write_json

        try:
            res = json.loads(Path(out).read_text()) if Path(out).exists() else {}
        except ValueError as err:
            raise ConfigError(f"{out}: not a bench JSON ({err}); run the whole bench") from None
        section = bench_robustness(*((40, 1, 400) if args.quick else (400, 3, 10_000)), progress=print)
        res[args.only] = dict(section, machine=machine_info(), quick=args.quick)
        atomic_write_json(out, res, default=float)
        print(f"wrote the {args.only} section of {out}")
        return EXIT_OK
    bench(out, args.quick, args.repeats)
    return EXIT_OK
