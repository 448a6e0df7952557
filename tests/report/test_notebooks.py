"""The notebooks (jupytext percent files, numbered in reading order) run headless in short mode without a cell error,
and write their figures where the full-size run collects them."""

from __future__ import annotations

from pathlib import Path

import pytest

from workbench.report.notebooks import NOTEBOOKS, notebooks_folder, run_notebook

FOLDER = Path(__file__).resolve().parents[2] / "notebooks"
PRESENT = [n for n in NOTEBOOKS if (FOLDER / f"{n}.py").is_file()]


def test_every_notebook_file_is_listed():
    """The reading order names every notebook in notebooks/ (a notebook nothing runs rots)."""
    on_disk = {p.stem for p in notebooks_folder().glob("*.py")}
    assert on_disk <= set(NOTEBOOKS), f"not in NOTEBOOKS: {on_disk - set(NOTEBOOKS)}"


@pytest.mark.notebook
@pytest.mark.parametrize("name", PRESENT)
def test_notebook_runs_in_short_mode(name, tmp_path):
    pytest.importorskip("jupytext")
    pytest.importorskip("nbclient")
    figures = tmp_path / "figures"
    figures.mkdir()
    seconds = run_notebook(FOLDER / f"{name}.py", tmp_path, short=True, figures=figures)
    pngs = sorted(figures.glob("*.png"))
    assert pngs, f"{name} wrote no figure to $WORKBENCH_FIGURES"
    for png in pngs:
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", f"{png.name} is not a PNG"
    print(f"{name}: {seconds:.1f} s, {len(pngs)} figures")


def test_a_failing_cell_names_the_notebook(tmp_path):
    pytest.importorskip("jupytext")
    pytest.importorskip("nbclient")
    from workbench.report.notebooks import NotebookError

    bad = tmp_path / "bad.py"
    bad.write_text("# %%\nraise ValueError('boom in a cell')\n")
    with pytest.raises(NotebookError, match="bad.py: a cell failed: .*boom in a cell"):
        run_notebook(bad, tmp_path, short=True, figures=tmp_path)


@pytest.mark.slow  # a kernel start: about 5 s
def test_the_kernel_talks_over_ipc_not_unencrypted_tcp(tmp_path, capfd):
    """The issue "Reliability": each kernel ran over TCP, and Jupyter warned its traffic was unencrypted. Now its
    sockets are Unix sockets in a private folder, removed afterwards."""
    pytest.importorskip("jupytext")
    pytest.importorskip("nbclient")
    import glob
    import tempfile

    before = set(glob.glob(str(Path(tempfile.gettempdir()) / "wb-kernel-*")))
    nb = tmp_path / "ipc.py"
    nb.write_text("# %%\nfrom ipykernel.kernelapp import IPKernelApp\n\napp = IPKernelApp.instance()\n"
                  "assert app.transport == 'ipc', app.transport\nassert app.ip.startswith('/'), app.ip\n")
    run_notebook(nb, tmp_path, short=True, figures=tmp_path)
    err = capfd.readouterr().err
    assert "without encryption" not in err and "over TCP" not in err, err
    assert set(glob.glob(str(Path(tempfile.gettempdir()) / "wb-kernel-*"))) == before, "socket folder left behind"
