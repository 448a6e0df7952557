"""``workbench export``: the C library, staged and published as one set."""

from __future__ import annotations

import argparse
import shutil

from workbench.codegen.cache import CompileError
from workbench.export.library import GOLDEN_CASES_MAX, build_export, export_c, load_gains
from workbench.model.control import TORSO_ACCELERATIONS

__all__ = ["add_cli"]


def _run_cli(args: argparse.Namespace) -> int:
    """Inputs, destination and (with --check) make are checked before the work; the files are staged and published
    into --out as one set (fileio.staged_folder), so an interrupted export leaves the previous one complete."""
    import sys

    from workbench.cli.common import EXIT_FAILED, EXIT_OK
    from workbench.core.fileio import check_writable_dir

    gains = load_gains(args.gains)
    if args.check and not shutil.which("make"):
        raise CompileError("--check: `make` was not found on PATH")
    out = check_writable_dir(args.out)
    result = export_c(out, gains=gains, golden_cases=args.golden_cases, seed=args.seed,
                      stability=not args.no_stability, torso_acceleration=args.torso_acceleration)
    print(result.report())
    if args.check:
        try:
            proc = build_export(out)
        except CompileError as exc:
            print(f"workbench: the export does not build or fails its golden test: {exc}", file=sys.stderr)
            return EXIT_FAILED
        verdict = [line for line in proc.stdout.splitlines() if "failures" in line]
        print(verdict[-1] if verdict else "built")
    return EXIT_OK


def add_cli(subparsers) -> None:
    """Register ``workbench export``.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        The ``workbench`` parser's subcommands.
    """
    from workbench.cli.common import bounded_int

    p = subparsers.add_parser(
        "export", help="write the model and controller as a self-contained C library",
        description="Write the biped model, the sliding-mode controller (gains as runtime parameters), the "
                    "reference gait and the stability quantities as C code with a header, Makefile, CMakeLists.txt, "
                    "example and golden test, into the folder --out (published as one set, MANIFEST.json last). "
                    "Exit 0 on success, 3 if --check finds the build or golden test failing, 2 on a usage error.")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="output folder (created; existing export files are replaced, other files kept)")
    p.add_argument("--gains", default=None, help="JSON file of SurfaceGains.to_dict() (default: the paper's gains)")
    p.add_argument("--golden-cases", type=bounded_int(1, GOLDEN_CASES_MAX), default=3,
                   help=f"random golden test states per function, 1..{GOLDEN_CASES_MAX} (default 3)")
    p.add_argument("--seed", type=bounded_int(0, 2**63 - 1), default=0, help="seed of the golden test states")
    p.add_argument("--no-stability", action="store_true", help="leave out A(t) and the Hurwitz quantities")
    p.add_argument("--torso-acceleration", choices=TORSO_ACCELERATIONS, default="model",
                   help="eq 26's torso acceleration: the model's eq 25 prediction (default) or the measured one, "
                        "which biped_sliding_mode_law then takes as its fifth input ddq0")
    p.add_argument("--check", action="store_true", help="build with make and run the golden test and example")
    p.set_defaults(func=_run_cli)
