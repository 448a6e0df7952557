"""Where a sweep's rows go: a folder of atomically written Parquet chunks, merged into one table at the end.

The folder of one sweep (``workbench sweep --out DIR``)::

    DIR/sweep.json        the spec (normalized), its identity (sha256), versions, columns, progress of each run
    DIR/spec.toml         the spec file as given
    DIR/chunks/part-*.parquet   rows written while the sweep runs, each file written atomically
    DIR/results.parquet   every row, sorted by point, with the spec and versions in its metadata (when complete)
    DIR/sweep.lock        held (flock) while a sweep runs in the folder: a second one is refused (removed when done)

A sweep started again on the same folder with the same spec (and the same workbench, CasADi and NumPy versions)
skips the points already in a chunk or in ``results.parquet``; any other spec, or other versions, is refused
(:class:`SweepFolderError`) so rows of two specs are never mixed. A kill (SIGINT, SIGKILL) loses at most the rows
not yet in a chunk, which the next run walks again.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import platform
import time
from pathlib import Path

from workbench.core.errors import WorkbenchError
from workbench.core.fileio import atomic_path, atomic_write_json, atomic_write_text
from workbench.sweep.evaluate import COLUMNS
from workbench.sweep.spec import SweepSpec

__all__ = ["SweepFolderError", "SweepStore", "versions", "read_results", "METADATA_KEY", "RESULTS", "INFO"]

#: The Parquet metadata key holding the sweep's JSON (spec, identity, versions, columns).
METADATA_KEY = b"workbench.sweep.run"
#: The merged table's file name.
RESULTS = "results.parquet"
#: The sweep's description file.
INFO = "sweep.json"


class SweepFolderError(WorkbenchError, RuntimeError):
    """The results folder belongs to another spec or other versions, or another sweep is running in it."""


def _pyarrow():
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ModuleNotFoundError as err:
        raise SweepFolderError(f"workbench sweep writes Parquet and needs pyarrow: pip install -e '.[sweep]' "
                               f"({err})") from None
    return pa, pq


def versions() -> dict:
    """The versions a sweep's rows depend on (and, for the record, Python's and pyarrow's).

    Returns
    -------
    dict
        ``workbench``, ``casadi``, ``numpy`` (checked on resume), ``pyarrow``, ``python``, ``platform``.
    """
    import casadi as ca
    import numpy as np

    from workbench._version import __version__

    pa, _ = _pyarrow()
    return {"workbench": __version__, "casadi": ca.__version__, "numpy": np.__version__, "pyarrow": pa.__version__,
            "python": platform.python_version(), "platform": platform.platform()}


#: The versions that must agree for a run to continue a folder.
_CHECKED_VERSIONS = ("workbench", "casadi", "numpy")


def _schema(spec: SweepSpec):
    pa, _ = _pyarrow()
    types = {"int64": pa.int64(), "float64": pa.float64(), "string": pa.string(), "bool": pa.bool_()}
    fields = [pa.field(name, types[t]) for name, (t, _) in COLUMNS.items()]
    points = spec.points()
    for key in spec.axis_names:
        fields.append(pa.field(key, pa.array([p[key] for p in points]).type))
    return pa.schema(fields)


def read_results(folder: str | os.PathLike):
    """The merged table of a finished sweep, with its description.

    Parameters
    ----------
    folder : str or os.PathLike
        The sweep's folder.

    Returns
    -------
    table : pyarrow.Table
        One row per point, sorted by ``point`` (``table.to_pandas()`` or ``polars.from_arrow(table)``).
    info : dict
        The metadata: ``identity``, ``spec``, ``versions``, ``columns``.
    """
    _, pq = _pyarrow()
    table = pq.read_table(Path(folder) / RESULTS)
    return table, json.loads(table.schema.metadata[METADATA_KEY])


class SweepStore:
    """A sweep's results folder: checks that it belongs to the spec, records finished rows, merges them.

    Parameters
    ----------
    folder : str or os.PathLike
        The folder (created if missing).
    spec : SweepSpec
        The spec whose rows it holds.

    Attributes
    ----------
    folder : pathlib.Path
        As given.
    spec : SweepSpec
        As given.
    schema : pyarrow.Schema
        The table's columns (``COLUMNS`` then the axes), with the metadata.
    info : dict
        What ``sweep.json`` holds.
    """

    def __init__(self, folder: str | os.PathLike, spec: SweepSpec):
        self.folder = Path(folder)
        self.spec = spec
        self.info = {"identity": spec.identity(), "source": spec.source, "spec": spec.normalized(),
                     "versions": versions(), "points": len(spec),
                     "columns": {k: v[1] for k, v in COLUMNS.items()} | {k: "axis" for k in spec.axis_names}}
        meta = {k: self.info[k] for k in ("identity", "spec", "versions", "columns")}
        self.schema = _schema(spec).with_metadata({METADATA_KEY: json.dumps(meta)})
        self._lock = None
        self._seq = 0

    @property
    def chunks(self) -> Path:
        """The folder of the chunk files."""
        return self.folder / "chunks"

    def open(self) -> set[int]:
        """Lock the folder, check it belongs to this spec (or make it), and return the points already done.

        Returns
        -------
        set of int
            Points with a row in a chunk or in the merged table.

        Raises
        ------
        SweepFolderError
            Another spec's or other versions' rows are in the folder, or another sweep holds its lock.
        """
        self.folder.mkdir(parents=True, exist_ok=True)
        self._lock = open(self.folder / "sweep.lock", "a+")  # noqa: SIM115 - held until close()
        try:
            fcntl.flock(self._lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            self._lock.close()
            self._lock = None
            raise SweepFolderError(f"`--out`={str(self.folder)!r}: another sweep is running in this folder") from None
        old = self._old_info()
        if old is not None:
            self._check_same(old)
            self.info["runs"] = old.get("runs", [])
        else:
            self.info["runs"] = []
        self.chunks.mkdir(exist_ok=True)
        for stale in self.chunks.glob(".part-*"):  # temporary files of a killed run (we hold the lock)
            stale.unlink(missing_ok=True)
        if self.spec.text:
            atomic_write_text(self.folder / "spec.toml", self.spec.text)
        self.info["state"] = "running"
        atomic_write_json(self.folder / INFO, self.info)
        done = self._done_points()
        parts = sorted(self.chunks.glob("part-*.parquet"))
        self._seq = max((int(p.stem.split("-")[1]) for p in parts), default=0)
        return done

    def _old_info(self) -> dict | None:
        path = self.folder / INFO
        if not path.exists():
            if (self.folder / RESULTS).exists() or any(self.folder.glob("chunks/part-*.parquet")):
                raise SweepFolderError(f"`--out`={str(self.folder)!r} holds sweep results without {INFO}; "
                                       "give another --out")
            return None
        try:
            return json.loads(path.read_text())
        except (OSError, ValueError) as err:
            raise SweepFolderError(f"{path} cannot be read ({err}); give another --out") from None

    def _check_same(self, old: dict) -> None:
        if old.get("identity") != self.info["identity"]:
            raise SweepFolderError(
                f"`--out`={str(self.folder)!r} holds the rows of another spec ({old.get('source')!r}, identity "
                f"{str(old.get('identity'))[:12]}; this spec's is {self.info['identity'][:12]}): give another --out, "
                f"or remove the folder to start over")
        if list(old.get("columns", {})) != list(self.info["columns"]):
            raise SweepFolderError(f"`--out`={str(self.folder)!r} was written with other columns (this workbench's "
                                   f"table has changed): its rows would mix; give another --out")
        was, now = old.get("versions", {}), self.info["versions"]
        differ = [f"{k} {was.get(k)} -> {now[k]}" for k in _CHECKED_VERSIONS if was.get(k) != now[k]]
        if differ:
            raise SweepFolderError(f"`--out`={str(self.folder)!r} was started with other versions "
                                   f"({', '.join(differ)}): its rows would mix; give another --out")

    def _done_points(self) -> set[int]:
        _, pq = _pyarrow()
        done: set[int] = set()
        for path in [self.folder / RESULTS, *sorted(self.chunks.glob("part-*.parquet"))]:
            if path.exists():
                done.update(pq.read_table(path, columns=["point"]).column("point").to_pylist())
        return done

    def write(self, rows: list[dict]) -> Path | None:
        """Write rows as one new chunk file, atomically (a kill leaves the whole file or none of it).

        Parameters
        ----------
        rows : list of dict
            Rows of ``evaluate_batch``.

        Returns
        -------
        pathlib.Path or None
            The chunk written (None for no rows).
        """
        if not rows:
            return None
        pa, pq = _pyarrow()
        self._seq += 1
        path = self.chunks / f"part-{self._seq:06d}.parquet"
        table = pa.Table.from_pylist(rows, schema=self.schema)
        with atomic_path(path) as tmp:
            pq.write_table(table, tmp)
        return path

    def record_run(self, run: dict) -> None:
        """Append one run's description (route, workers, points walked, seconds) to ``sweep.json``.

        Parameters
        ----------
        run : dict
            JSON-ready.
        """
        self.info["runs"].append(run)
        atomic_write_json(self.folder / INFO, self.info)

    def finish(self) -> Path:
        """Merge every row into ``results.parquet`` (sorted by point, one row per point), then drop the chunks.

        Returns
        -------
        pathlib.Path
            The merged table.

        Raises
        ------
        SweepFolderError
            Points are missing (the sweep is not complete).
        """
        pa, pq = _pyarrow()
        parts = [p for p in [self.folder / RESULTS, *sorted(self.chunks.glob("part-*.parquet"))] if p.exists()]
        tables = [pq.read_table(p).cast(self.schema) for p in parts]
        table = pa.concat_tables(tables) if tables else self.schema.empty_table()
        table = table.sort_by("point")
        points = table.column("point").to_pylist()
        keep = [i for i, k in enumerate(points) if i == 0 or points[i - 1] != k]  # a row written twice: once
        if len(keep) != len(points):
            table = table.take(pa.array(keep))
        missing = len(self.spec) - table.num_rows
        if missing:
            raise SweepFolderError(f"{self.folder}: {missing} points have no row yet; run the sweep again")
        table = table.replace_schema_metadata(self.schema.metadata)
        out = self.folder / RESULTS
        with atomic_path(out) as tmp:
            pq.write_table(table, tmp)
        for p in parts:
            if p != out:
                p.unlink(missing_ok=True)
        self.info["state"] = "complete"
        self.info["finished"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
        atomic_write_json(self.folder / INFO, self.info)
        return out

    def close(self) -> None:
        """Release the folder's lock (a finished sweep's lock file is removed: the folder holds only its results)."""
        if self._lock is not None:
            if self.info.get("state") == "complete":
                (self.folder / "sweep.lock").unlink(missing_ok=True)
                with contextlib.suppress(OSError):
                    self.chunks.rmdir()  # empty once merged
            with contextlib.suppress(OSError):
                fcntl.flock(self._lock, fcntl.LOCK_UN)
            self._lock.close()
            self._lock = None
