"""Where a sweep's rows go: a folder of atomically written Parquet chunks, merged into one table at the end.

The folder of one sweep (``workbench sweep --out DIR``)::

    DIR/sweep.json        the spec (normalized), its identity (sha256), versions, columns, progress of each run
    DIR/spec.toml         the spec file as given
    DIR/chunks/part-*.parquet   rows written while the sweep runs, each file written atomically
    DIR/results.parquet   every row, sorted by point, with the spec and versions in its metadata (when complete)
    DIR/quarantine/       damaged chunks moved aside (their points are walked again)
    DIR/sweep.lock        held (flock) while a sweep runs in the folder: a second one is refused (removed when done)

A sweep started again on the same folder with the same spec (and the same workbench, CasADi and NumPy versions)
skips the points already in a chunk or in ``results.parquet``; any other spec, or other versions, is refused
(:class:`SweepFolderError`) so rows of two specs are never mixed. A kill (SIGINT, SIGKILL) loses at most the rows
not yet in a chunk, which the next run walks again.

**Integrity.** Every chunk and ``results.parquet`` carries a seal in its Parquet metadata (``SEAL_KEY``): the spec's
identity, the chunk's point indices, and the sha256 of all that and of its rows (:func:`rows_sha256`). Each file is
checked when the folder is reused and again at the final merge:

- a chunk that cannot be read (cut short, emptied, flipped bytes) or whose rows do not match its sha256 is damaged:
  it is moved to ``DIR/quarantine/``, named in one line on stderr, and its points are walked again;
- a readable chunk of another spec, one without a seal, or one whose points or axis values are not this spec's is
  refused (:class:`SweepFolderError`, naming the file): it was put there, and is left for a person to look at;
- a ``results.parquet`` that cannot be read, does not match its seal (an edited table) or has neither a seal nor
  sweep metadata (rewritten by another program), or a ``sweep.json`` that is not a JSON object of the expected
  fields, is refused naming the file.

A file without a seal but with this spec's identity in its sweep metadata was written before sweeps sealed their
files (the committed envelope tables, an interrupted run of an older workbench): its points and axis values are
checked against the spec, one line says so, and the merge seals it. :func:`read_results` reads sealed tables only.

Every refusal is one line naming the file; the command's exit status is 2.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import os
import platform
import re
import sys
import time
from pathlib import Path

from workbench.core.errors import ConfigError, WorkbenchError
from workbench.core.fileio import atomic_path, atomic_write_json, atomic_write_text, check_writable_dir
from workbench.sweep.evaluate import COLUMNS
from workbench.sweep.spec import SweepSpec

__all__ = ["SweepFolderError", "SweepStore", "versions", "read_results", "rows_sha256", "METADATA_KEY", "SEAL_KEY",
           "RESULTS", "INFO", "QUARANTINE"]

#: The Parquet metadata key holding the sweep's JSON (spec, identity, versions, columns).
METADATA_KEY = b"workbench.sweep.run"
#: The Parquet metadata key holding a file's seal: JSON ``identity``, ``points`` (a chunk's point indices; None for
#: ``results.parquet``), ``rows`` and ``sha256`` (of the identity, the points, the ``METADATA_KEY`` text and the
#: rows: :func:`rows_sha256`).
SEAL_KEY = b"workbench.sweep.seal"
#: The merged table's file name.
RESULTS = "results.parquet"
#: The sweep's description file.
INFO = "sweep.json"
#: The folder (in the sweep's) where damaged chunks are moved.
QUARANTINE = "quarantine"


class SweepFolderError(WorkbenchError, RuntimeError):
    """The results folder belongs to another spec or other versions, or another sweep is running in it."""


def _rows_of(pq, rows: int):
    """A check for ``fileio.atomic_path``: the parquet file written reads back (its footer, so not cut short) with
    ``rows`` rows."""
    def verify(tmp: Path) -> None:
        got = pq.read_metadata(tmp).num_rows
        if got != rows:
            raise ValueError(f"{got} rows read back where {rows} were written")
    return verify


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
        try:
            fields.append(pa.field(key, pa.array([p[key] for p in points]).type))
        except (pa.ArrowException, OverflowError, TypeError, ValueError) as err:  # parse_spec refuses these first
            raise ConfigError(f"{spec.source}: [sweep.axes] \"{key}\": its values do not make one column "
                              f"({str(err).splitlines()[0] if str(err) else type(err).__name__})") from None
    return pa.schema(fields)


def rows_sha256(table, head: dict | None = None) -> str:
    """The sha256 of a table's rows: every column's name, type, validity and values (independent of how the table is
    split into record batches or how Parquet compressed it), after ``head`` as canonical JSON.

    Parameters
    ----------
    table : pyarrow.Table
        The rows.
    head : dict, optional
        JSON-ready data hashed first (a seal's identity and points).

    Returns
    -------
    str
        The hex digest.
    """
    import numpy as np

    pa, _ = _pyarrow()
    h = hashlib.sha256(json.dumps(head or {}, sort_keys=True, separators=(",", ":")).encode())
    h.update(json.dumps([table.num_rows, table.column_names]).encode())
    for name in table.column_names:
        column = table.column(name)
        arr = column.combine_chunks() if column.num_chunks != 1 else column.chunk(0)
        h.update(f"\0{name}\0{arr.type}\0".encode())
        h.update(np.packbits(np.asarray(arr.is_valid().to_numpy(zero_copy_only=False), dtype=bool)).tobytes())
        t = arr.type
        if pa.types.is_boolean(t) or pa.types.is_integer(t) or pa.types.is_floating(t):
            filled = arr.fill_null(False if pa.types.is_boolean(t) else 0)
            h.update(np.ascontiguousarray(filled.to_numpy(zero_copy_only=False)).tobytes())
        else:  # strings, lists (a vector axis): their plain values
            h.update(json.dumps(arr.to_pylist(), allow_nan=True).encode())
    return h.hexdigest()


class _Damaged(Exception):
    """A file that cannot be read, or whose rows do not match its seal (the reason is the message)."""


def _first_line(err: BaseException) -> str:
    text = (str(err) or type(err).__name__).strip().splitlines()
    line = text[0] if text else type(err).__name__
    return re.sub(r"^Could not open Parquet input source '[^']*': ", "", line)


def _read_sealed(path: Path):
    """A file's table and its seal (None: it has none), checked against the seal: :class:`_Damaged` otherwise."""
    _, pq = _pyarrow()
    try:
        with open(path, "rb") as fh:
            table = pq.read_table(fh)
    except Exception as err:  # noqa: BLE001 - any way a damaged file fails to read (ArrowInvalid, OSError, ...)
        raise _Damaged(f"cannot be read: {_first_line(err)}") from None
    raw = (table.schema.metadata or {}).get(SEAL_KEY)
    if raw is None:
        return table, None
    try:
        seal = json.loads(raw)
        ok = (isinstance(seal, dict) and isinstance(seal.get("identity"), str)
              and isinstance(seal.get("sha256"), str) and isinstance(seal.get("rows"), int)
              and (seal.get("points") is None or isinstance(seal.get("points"), list)))
    except ValueError:
        ok = False
    if not ok:
        raise _Damaged("its seal is malformed")
    try:
        digest = rows_sha256(table, _seal_head(table, seal["identity"], seal["points"]))
    except Exception as err:  # noqa: BLE001 - bytes that decode to no valid column (a name that is not UTF-8, ...)
        raise _Damaged(f"cannot be read: {_first_line(err)}") from None
    if seal["rows"] != table.num_rows or digest != seal["sha256"]:
        raise _Damaged("its rows do not match the sha256 in its seal")
    return table, seal


def _unsealed_identity(table) -> str | None:
    """The spec identity in the sweep metadata of a file without a seal (written before sweeps sealed their
    files), or None (no sweep metadata: not a sweep's file)."""
    meta = table.schema.metadata or {}
    for key in (METADATA_KEY, _OLD_METADATA_KEY):
        try:
            identity = json.loads(meta[key]).get("identity")
        except (KeyError, ValueError, AttributeError):
            continue
        if isinstance(identity, str):
            return identity
    return None


def _seal_head(table, identity: str, points: list | None) -> dict:
    """What a seal's sha256 covers besides the rows: the identity, the points and the sweep's metadata (the spec)."""
    meta = (table.schema.metadata or {}).get(METADATA_KEY, b"")
    return {"identity": identity, "points": points, "metadata": hashlib.sha256(meta).hexdigest()}


def _with_seal(table, identity: str, points: list | None):
    """``table`` with its seal added to the schema's metadata."""
    seal = {"identity": identity, "points": points, "rows": table.num_rows,
            "sha256": rows_sha256(table, _seal_head(table, identity, points))}
    return table.replace_schema_metadata({**(table.schema.metadata or {}), SEAL_KEY: json.dumps(seal)})


def read_results(folder: str | os.PathLike):
    """The merged table of a finished sweep, with its description (checked against its seal).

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

    Raises
    ------
    SweepFolderError
        ``results.parquet`` cannot be read, has no seal or does not match it (edited or damaged).
    """
    path = Path(folder) / RESULTS
    try:
        table, seal = _read_sealed(path)
    except _Damaged as err:
        raise SweepFolderError(f"{path} is damaged ({err})") from None
    if seal is None:
        raise SweepFolderError(f"{path} carries no seal (the sha256 of its rows): edited, or written before sweeps "
                               f"sealed their files (then `workbench sweep SPEC.toml --out {folder}` checks it "
                               f"against its spec and seals it)")
    if seal["points"] is not None or METADATA_KEY not in table.schema.metadata:
        raise SweepFolderError(f"{path} is not a sweep's merged table (a chunk's seal, or no sweep metadata)")
    return table, json.loads(table.schema.metadata[METADATA_KEY])


#: The sweep metadata key of the files written before ``METADATA_KEY`` (read for their identity only).
_OLD_METADATA_KEY = b"workbench.sweep"
#: The fields of ``sweep.json`` a run relies on, and their JSON types.
_INFO_FIELDS = {"identity": str, "columns": dict, "versions": dict, "runs": list, "quarantined": list}
_PART = re.compile(r"part-(\d+)\.parquet")


def _stderr(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


class SweepStore:
    """A sweep's results folder: checks that it belongs to the spec, records finished rows, merges them.

    Parameters
    ----------
    folder : str or os.PathLike
        The folder (created if missing).
    spec : SweepSpec
        The spec whose rows it holds.
    notice : callable, optional
        Called with one line when a damaged chunk is moved aside (default: printed on stderr).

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
    notice : callable
        Where the one-line notices go.
    quarantined : list of dict
        The chunks this run moved to ``quarantine/`` (``file``, ``moved_to``, ``reason``).
    """

    def __init__(self, folder: str | os.PathLike, spec: SweepSpec, notice=None):
        self.folder = Path(folder)
        self.spec = spec
        self.info = {"identity": spec.identity(), "source": spec.source, "spec": spec.normalized(),
                     "versions": versions(), "points": len(spec),
                     "columns": {k: v[1] for k, v in COLUMNS.items()} | {k: "axis" for k in spec.axis_names}}
        meta = {k: self.info[k] for k in ("identity", "spec", "versions", "columns")}
        self.schema = _schema(spec).with_metadata({METADATA_KEY: json.dumps(meta)})
        self.notice = notice or _stderr
        self.quarantined: list[dict] = []
        self._unsealed: list[Path] = []
        self._told_unsealed = False
        self._lock = None
        self._seq = 0

    @property
    def chunks(self) -> Path:
        """The folder of the chunk files."""
        return self.folder / "chunks"

    def open(self) -> set[int]:
        """Lock the folder, check it belongs to this spec (or make it), and return the points already done.

        Every chunk and the merged table are checked against their seals: a damaged chunk is moved to
        ``quarantine/`` (its points are not done), anything else wrong is refused.

        Returns
        -------
        set of int
            Points with a row in a chunk or in the merged table.

        Raises
        ------
        SweepFolderError
            Another spec's or other versions' rows are in the folder, a file of it is foreign, damaged beyond a
            chunk or malformed (the message names it), or another sweep holds its lock.
        OutputError
            The folder cannot be created or written in.
        """
        check_writable_dir(self.folder)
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
            self.info["quarantined"] = old.get("quarantined", [])
        else:
            self.info["runs"] = []
        self.chunks.mkdir(exist_ok=True)
        for stale in self.chunks.glob(".part-*"):  # temporary files of a killed run (we hold the lock)
            stale.unlink(missing_ok=True)
        done: set[int] = set()
        for _, table in self._parts():
            done.update(table.column("point").to_pylist())
        if self.spec.text:
            atomic_write_text(self.folder / "spec.toml", self.spec.text)
        self.info["state"] = "running"
        atomic_write_json(self.folder / INFO, self.info)
        numbers = [_PART.fullmatch(p.name) for p in self.chunks.glob("part-*.parquet")]
        self._seq = max((int(m.group(1)) for m in numbers if m), default=0)
        return done

    def _old_info(self) -> dict | None:
        path = self.folder / INFO
        if not path.exists():
            if (self.folder / RESULTS).exists() or any(self.folder.glob("chunks/part-*.parquet")):
                raise SweepFolderError(f"`--out`={str(self.folder)!r} holds sweep results without {INFO}; "
                                       "give another --out")
            return None
        fix = "remove the folder to start over, or give another --out"
        try:
            old = json.loads(path.read_text())
        except (OSError, ValueError) as err:
            raise SweepFolderError(f"{path} cannot be read ({_first_line(err)}): {fix}") from None
        if not isinstance(old, dict):
            raise SweepFolderError(f"{path} holds a JSON {type(old).__name__}, not a sweep's description (an "
                                   f"object): {fix}")
        bad = [f"{k} is not a JSON {'string' if t is str else 'object' if t is dict else 'array'}"
               for k, t in _INFO_FIELDS.items() if (k in old or k in ("identity", "columns", "versions"))
               and not isinstance(old.get(k), t)]
        if bad:
            raise SweepFolderError(f"{path} is malformed ({'; '.join(bad)}): {fix}")
        return old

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

    def _parts(self) -> list:
        """The merged table and every chunk, each checked against its seal and this spec: ``(path, table)`` pairs.
        A damaged chunk is moved to ``quarantine/`` and left out; anything else wrong raises SweepFolderError."""
        out, self._unsealed = [], []
        results = self.folder / RESULTS
        if results.exists():
            out.append((results, self._check(results, "merged")))
        for path in sorted(self.chunks.glob("part-*.parquet")):
            table = self._check(path, "chunk")
            if table is not None:
                out.append((path, table))
        if self._unsealed and not self._told_unsealed:
            self._told_unsealed = True
            self.notice(f"workbench: note: {len(self._unsealed)} file(s) of {self.folder} carry no seal (written "
                        f"before sweeps sealed their files, e.g. {self._unsealed[0].name}): their points and axis "
                        f"values match this spec, and the merge seals them")
        return out

    def _check(self, path: Path, kind: str):
        """One part checked (see the module docstring): its table; None for a damaged chunk, now moved aside."""
        fix = ("remove it (its points are then walked again), or give another --out" if kind == "chunk"
               else "remove the folder to walk the sweep again, or give another --out")
        try:
            table, seal = _read_sealed(path)
        except _Damaged as err:
            if kind == "chunk":
                self._quarantine(path, str(err))
                return None
            raise SweepFolderError(f"{path} is damaged ({err}): {fix}") from None
        identity = seal["identity"] if seal is not None else _unsealed_identity(table)
        if identity is None:
            what = "not a chunk of this sweep" if kind == "chunk" else "not this sweep's merged table"
            raise SweepFolderError(f"{path} is {what}: it carries no sweep seal (the sha256 of its rows) and no "
                                   f"sweep metadata, so it was edited or written by another program; {fix}")
        ours = self.info["identity"]
        if identity != ours:
            what = "a chunk of another sweep" if kind == "chunk" else "the merged table of another spec"
            raise SweepFolderError(f"{path} is {what} (identity {identity[:12]}; this spec's is {ours[:12]}): {fix}")
        if [(f.name, str(f.type)) for f in table.schema] != [(f.name, str(f.type)) for f in self.schema]:
            raise SweepFolderError(f"{path} has other columns than this sweep's table: {fix}")
        points = table.column("point").to_pylist()
        wrong = None
        if seal is not None and (kind == "chunk") != (seal["points"] is not None):
            wrong = "its seal is a chunk's" if kind != "chunk" else "its seal is a merged table's"
        elif seal is not None and kind == "chunk" and points != seal["points"]:
            wrong = "its rows' points differ from the point indices in its seal"
        else:
            wrong = self._wrong_rows(table, points)
        if wrong:
            raise SweepFolderError(f"{path} does not match this sweep ({wrong}): {fix}")
        if seal is None:
            self._unsealed.append(path)
        return table

    def _wrong_rows(self, table, points: list) -> str | None:
        """Why rows are not this spec's (points out of range, axis values not the points'), or None."""
        spec_points = self.spec.points()
        if any(not isinstance(k, int) or not 0 <= k < len(spec_points) for k in points):
            return f"it has points outside 0..{len(spec_points) - 1}"
        axes = {key: table.column(key).to_pylist() for key in self.spec.axis_names}
        for i, k in enumerate(points):
            if any(axes[a][i] != spec_points[k][a] for a in axes):
                return f"the axis values of point {k} are not this spec's"
        return None

    def _quarantine(self, path: Path, reason: str) -> None:
        folder = self.folder / QUARANTINE
        folder.mkdir(exist_ok=True)
        dest, n = folder / path.name, 1
        while dest.exists():
            dest, n = folder / f"{path.stem}.{n}{path.suffix}", n + 1
        os.replace(path, dest)
        self.quarantined.append({"file": str(path), "moved_to": str(dest), "reason": reason})
        self.info.setdefault("quarantined", []).append(
            {"file": path.name, "moved_to": str(dest.relative_to(self.folder)), "reason": reason,
             "when": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())})
        self.notice(f"workbench: warning: {path} is damaged ({reason}): moved to {dest}; its points will be "
                    f"walked again")

    def write(self, rows: list[dict]) -> Path | None:
        """Write rows as one new chunk file, atomically (a kill leaves the whole file or none of it), sealed.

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
        table = _with_seal(table, self.info["identity"], table.column("point").to_pylist())
        with atomic_path(path, verify=_rows_of(pq, table.num_rows)) as tmp:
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
        """Merge every row into ``results.parquet`` (sorted by point, one row per point, sealed), then drop the
        chunks. Every part is checked against its seal again first.

        Returns
        -------
        pathlib.Path
            The merged table.

        Raises
        ------
        SweepFolderError
            Points are missing (the sweep is not complete, or a chunk was found damaged now and moved aside), or a
            part is foreign or damaged (see :meth:`open`).
        """
        pa, pq = _pyarrow()
        parts = self._parts()
        tables = [t.cast(self.schema) for _, t in parts]
        table = pa.concat_tables(tables) if tables else self.schema.empty_table()
        table = table.sort_by("point")
        points = table.column("point").to_pylist()
        keep = [i for i, k in enumerate(points) if i == 0 or points[i - 1] != k]  # a row written twice: once
        if len(keep) != len(points):
            table = table.take(pa.array(keep))
        missing = len(self.spec) - table.num_rows
        if missing:
            if self.quarantined:
                atomic_write_json(self.folder / INFO, self.info)
            raise SweepFolderError(f"{self.folder}: {missing} points have no row yet; run the sweep again")
        table = _with_seal(table.replace_schema_metadata(self.schema.metadata), self.info["identity"], None)
        out = self.folder / RESULTS
        with atomic_path(out, verify=_rows_of(pq, table.num_rows)) as tmp:
            pq.write_table(table, tmp)
        for p, _ in parts:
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
