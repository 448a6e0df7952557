"""``workbench bench``'s figures of the C export (``workbench.export.library``): generating and building it."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

__all__ = ["bench_export"]


def bench_export(out_dir=None, cflags: str | None = None) -> dict:
    """Seconds to generate the export and to build it with its Makefile, and whether its golden test passed.

    Parameters
    ----------
    out_dir : str or os.PathLike, optional
        Where to export (default: a temporary folder, removed afterwards).
    cflags : str, optional
        make's ``CFLAGS`` (default: the Makefile's).

    Returns
    -------
    dict
        ``functions``, ``source_bytes`` (biped.c), ``generate_time_s``, ``make_time_s``, ``cflags``,
        ``golden_passed``, ``golden_cases``.
    """
    from workbench.export.library import build_export, export_c

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(out_dir) if out_dir is not None else Path(tmp) / "export"
        t0 = time.perf_counter()
        result = export_c(out)
        t1 = time.perf_counter()
        build_export(out, targets=((f"CFLAGS={cflags}",) if cflags else ()) + ("all",))
        t2 = time.perf_counter()
        proc = build_export(out, targets=("test",))
        return {"functions": len(result.functions), "source_bytes": (out / "biped.c").stat().st_size,
                "generate_time_s": t1 - t0, "make_time_s": t2 - t1, "cflags": cflags or "Makefile default",
                "golden_passed": " 0 failures" in proc.stdout, "golden_cases": result.golden_cases}
