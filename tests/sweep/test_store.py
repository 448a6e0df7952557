"""A sweep folder cannot be poisoned or broken for good: a foreign or mismatched chunk is refused naming it; a
damaged chunk (cut short, emptied, flipped bytes) is moved to quarantine/ and its points walked again; an edited,
unsealed or damaged results.parquet and a malformed sweep.json are one line naming the file, exit 2."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

pa = pytest.importorskip("pyarrow")
pq = pytest.importorskip("pyarrow.parquet")

from workbench.cli import main  # noqa: E402
from workbench.sweep.evaluate import evaluate_batch  # noqa: E402
from workbench.sweep.run import read_results  # noqa: E402
from workbench.sweep.spec import parse_spec  # noqa: E402
from workbench.sweep.store import SEAL_KEY, SweepFolderError, SweepStore, _with_seal  # noqa: E402

# 4 walks of 2 steps
TINY = """steps = 2
[gains]
F0 = 1500.0
[sweep]
batch = 1
chunk = 1
[sweep.axes]
"push.torque" = [0.0, 100.0, 200.0, 300.0]
"""
OTHER = TINY.replace("[0.0, 100.0, 200.0, 300.0]", "[0.0, 50.0, 250.0, 300.0]")


def _spec(text: str):
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        import tomli as tomllib
    return parse_spec(tomllib.loads(text), source="spec.toml", text=text)


def _interrupted(folder: Path, text: str, points=(0, 1)) -> list[Path]:
    """A folder as a killed run leaves it: sweep.json and one chunk per point of ``points``, no results."""
    spec = _spec(text)
    store = SweepStore(folder, spec)
    store.open()
    try:
        rows = evaluate_batch(spec.normalized(), [(k, spec.points()[k]) for k in points])
        return [store.write([row]) for row in rows]
    finally:
        store.close()


def _sweep(tmp_path: Path, folder: Path, capsys, text: str = TINY) -> tuple[int, str]:
    spec = tmp_path / "spec.toml"
    spec.write_text(text)
    code = main(["sweep", str(spec), "--out", str(folder), "--workers", "0", "--quiet"])
    return code, capsys.readouterr().err.strip()


def _rows(folder: Path) -> list[dict]:
    return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in read_results(folder)[0].to_pylist()]


def _one_error(code: int, err: str, name: str) -> None:
    assert code == 2, (code, err)
    assert err.startswith("workbench: error:") and len(err.splitlines()) == 1, err
    assert name in err, f"the message does not name {name}: {err}"


def test_a_chunk_of_another_spec_is_refused_on_resume_and_at_the_merge(tmp_path, capsys):
    ours, theirs = tmp_path / "ours", tmp_path / "theirs"
    _interrupted(ours, TINY)
    foreign = _interrupted(theirs, OTHER, points=(1,))[0]
    planted = ours / "chunks" / "part-000009.parquet"
    shutil.copy(foreign, planted)
    code, err = _sweep(tmp_path, ours, capsys)
    _one_error(code, err, str(planted))
    assert "another sweep" in err and not (ours / "results.parquet").exists()
    # planted while a run is going: the final merge refuses it
    planted.unlink()
    store = SweepStore(ours, _spec(TINY))
    store.open()
    try:
        shutil.copy(foreign, planted)
        with pytest.raises(SweepFolderError, match="another sweep") as caught:
            store.finish()
        assert str(planted) in str(caught.value)
    finally:
        store.close()
    assert not (ours / "results.parquet").exists()


def test_an_unsealed_or_mismatched_chunk_is_refused(tmp_path, capsys):
    folder = tmp_path / "out"
    chunk = _interrupted(folder, TINY, points=(1,))[0]
    table = pq.read_table(chunk)
    # the same spec's identity, re-sealed, but point 1 carrying point 2's torque
    values = table.column("push.torque").to_pylist()
    forged = table.set_column(table.schema.get_field_index("push.torque"), "push.torque",
                              pa.array([200.0] * len(values)))
    meta = {k: v for k, v in table.schema.metadata.items() if k != SEAL_KEY}
    forged = _with_seal(forged.replace_schema_metadata(meta), json.loads(table.schema.metadata[SEAL_KEY])["identity"],
                        [1])
    pq.write_table(forged, chunk)
    code, err = _sweep(tmp_path, folder, capsys)
    _one_error(code, err, str(chunk))
    assert "does not match" in err
    pq.write_table(pa.Table.from_pylist(table.to_pylist()), chunk)  # no seal, no sweep metadata: put there
    code, err = _sweep(tmp_path, folder, capsys)
    _one_error(code, err, str(chunk))
    assert "no sweep seal" in err


def test_files_written_before_seals_are_checked_against_the_spec_and_sealed(tmp_path, capsys):
    folder = tmp_path / "out"
    chunk = _interrupted(folder, TINY, points=(1,))[0]
    table = pq.read_table(chunk)
    unsealed = table.replace_schema_metadata({k: v for k, v in table.schema.metadata.items() if k != SEAL_KEY})
    pq.write_table(unsealed, chunk)  # as a run of the workbench before seals left it: resumed, not walked again
    code, err = _sweep(tmp_path, folder, capsys)
    assert code == 0 and len(err.splitlines()) == 1 and "carry no seal" in err and "match this spec" in err, err
    assert json.loads((folder / "sweep.json").read_text())["runs"][-1]["skipped"] == 1
    results = folder / "results.parquet"
    sealed = pq.read_table(results)
    pq.write_table(sealed.replace_schema_metadata({k: v for k, v in sealed.schema.metadata.items()
                                                  if k != SEAL_KEY}), results)
    with pytest.raises(SweepFolderError, match="carries no seal"):
        read_results(folder)
    assert _sweep(tmp_path, folder, capsys)[0] == 0  # checked, merged again, sealed
    assert read_results(folder)[0].num_rows == 4


def _truncate(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def _empty(path: Path) -> None:
    path.write_bytes(b"")


def _flip(path: Path) -> None:
    data = bytearray(path.read_bytes())
    for i in range(len(data) // 3, len(data) // 3 + 16):  # in the column data, away from the footer
        data[i] ^= 0xFF
    path.write_bytes(bytes(data))


def _edit(path: Path) -> None:
    table = pq.read_table(path)  # a valid Parquet file whose rows no longer match its seal
    pq.write_table(table.set_column(table.schema.get_field_index("steps_requested"), "steps_requested",
                                    pa.array([24] * table.num_rows, pa.int64())), path)


@pytest.mark.parametrize("damage", [_truncate, _empty, _flip, _edit], ids=lambda f: f.__name__[1:])
def test_a_damaged_chunk_is_quarantined_and_its_points_walked_again(tmp_path, capsys, damage):
    folder = tmp_path / "out"
    chunks = _interrupted(folder, TINY, points=(0, 1))
    damage(chunks[1])
    code, err = _sweep(tmp_path, folder, capsys)
    assert code == 0, err
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("workbench: warning:") and str(chunks[1]) in lines[0], err
    assert (folder / "quarantine" / chunks[1].name).exists() and "quarantine" in lines[0]
    assert [r["point"] for r in _rows(folder)] == [0, 1, 2, 3]
    info = json.loads((folder / "sweep.json").read_text())
    assert info["state"] == "complete" and info["quarantined"][0]["file"] == chunks[1].name
    assert info["runs"][-1]["walked"] == 3 and info["runs"][-1]["skipped"] == 1
    fresh = tmp_path / "fresh"
    assert _sweep(tmp_path, fresh, capsys)[0] == 0
    assert _rows(folder) == _rows(fresh)


def test_an_edited_unsealed_or_damaged_results_table_is_refused(tmp_path, capsys):
    folder = tmp_path / "out"
    assert _sweep(tmp_path, folder, capsys)[0] == 0
    results = folder / "results.parquet"
    good = results.read_bytes()
    table = pq.read_table(results)
    steps = table.column("steps_requested").to_pylist()
    edited = table.set_column(table.schema.get_field_index("steps_requested"), "steps_requested",
                              pa.array([24] * len(steps), pa.int64()))
    for what, write in (("edited", lambda: pq.write_table(edited, results)),  # its old seal kept
                        ("rewritten", lambda: pq.write_table(pa.Table.from_pylist(edited.to_pylist()), results)),
                        ("cut short", lambda: results.write_bytes(good[: len(good) // 2])),
                        ("emptied", lambda: results.write_bytes(b""))):
        write()
        code, err = _sweep(tmp_path, folder, capsys)
        _one_error(code, err, str(results))
        with pytest.raises(SweepFolderError, match="results.parquet"):
            read_results(folder)
        assert what
    results.write_bytes(good)
    assert _sweep(tmp_path, folder, capsys) == (0, "")


@pytest.mark.parametrize("text", ["[1, 2, 3]", '"sweep"', "{not json", "", '{"identity": "x", "columns": [],'
                                  ' "versions": {}}', None], ids=["list", "string", "malformed", "empty",
                                                                  "columns-a-list", "runs-a-number"])
def test_a_malformed_sweep_json_is_one_line_naming_it(tmp_path, capsys, text):
    folder = tmp_path / "out"
    _interrupted(folder, TINY, points=(0,))
    info = folder / "sweep.json"
    if text is None:
        text = json.dumps(dict(json.loads(info.read_text()), runs=3))
    info.write_text(text)
    code, err = _sweep(tmp_path, folder, capsys)
    _one_error(code, err, str(info))
