"""``workbench notebooks``: execute the notebooks of ``notebooks/`` headless and publish their figures.

The notebooks are jupytext percent-format ``.py`` files (the source of truth, no committed outputs), numbered in
reading order. Each reads two environment variables: ``WORKBENCH_SHORT=1`` shrinks its grids and walks (the test
suite runs them so), and ``WORKBENCH_FIGURES`` names the folder its figures go to (``figure_path``). The full-size
run, ``workbench notebooks``, executes every notebook in a temporary folder and publishes their figures into
``results/notebooks/`` as one set, with each notebook's time in ``timings.json``.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import time
from pathlib import Path

from workbench.core.errors import WorkbenchError
from workbench.core.fileio import atomic_write_json, check_writable_dir, staged_folder
from workbench.core.progress import notify

__all__ = ["NOTEBOOKS", "notebooks_folder", "figure_path", "short_mode", "run_notebook", "run_notebooks"]

#: The notebooks in reading order (file stems in ``notebooks/``).
NOTEBOOKS = ("01_model_and_gait", "02_walk", "03_stability_regions", "04_tuning", "05_robustness", "06_c_export")


class NotebookError(WorkbenchError, RuntimeError):
    """A notebook cell raised, or the notebooks (or the packages that run them) are not there."""


def notebooks_folder() -> Path:
    """The ``notebooks/`` folder of the source checkout this package runs from.

    Returns
    -------
    Path
        The folder (raises ``NotebookError`` in an installed copy without it).
    """
    folder = Path(__file__).resolve().parents[2] / "notebooks"
    if not folder.is_dir():
        raise NotebookError(f"no notebooks folder at {folder}: run from a source checkout of the workbench")
    return folder


def short_mode() -> bool:
    """Whether the notebooks run in short mode (``WORKBENCH_SHORT=1``, as the tests run them).

    Returns
    -------
    bool
        True in short mode.
    """
    return os.environ.get("WORKBENCH_SHORT", "") not in ("", "0")


def figure_path(name: str) -> Path:
    """Where a notebook writes its figure ``name``: in ``$WORKBENCH_FIGURES`` (the full-size run), else here.

    Parameters
    ----------
    name : str
        File name, e.g. ``"03_margin_lam0_alpha0.png"``.

    Returns
    -------
    Path
        The path to pass to ``workbench.plots.save_figure``.
    """
    return Path(os.environ.get("WORKBENCH_FIGURES", ".")) / name


def run_notebook(path: str | os.PathLike, workdir: str | os.PathLike, *, short: bool, figures: str | os.PathLike,
                 timeout: float = 3600.0) -> float:
    """Execute one notebook headless in ``workdir``; raise ``NotebookError`` naming the first failing cell.

    Parameters
    ----------
    path : str or Path
        The jupytext ``.py`` notebook.
    workdir : str or Path
        The working folder of its kernel.
    short : bool
        Short mode (``WORKBENCH_SHORT``).
    figures : str or Path
        The folder its figures go to (``WORKBENCH_FIGURES``).
    timeout : float
        Seconds one cell may take.

    Returns
    -------
    float
        Wall time (s).
    """
    try:
        import jupytext
        import nbclient
        from jupyter_client.manager import KernelManager
        from traitlets.config import Config
    except ImportError as exc:
        raise NotebookError(f"running notebooks needs the notebooks extra (pip install -e '.[notebooks]'): {exc}"
                            ) from None
    env = {"WORKBENCH_SHORT": "1" if short else "0", "WORKBENCH_FIGURES": str(Path(figures).resolve()),
           "MPLBACKEND": "Agg"}
    saved = {k: os.environ.get(k) for k in env}
    os.environ.update(env)  # the kernel inherits this process's environment
    try:
        nb = jupytext.read(Path(path))
        # the kernel talks over Unix sockets in a private folder (IPC), not unencrypted TCP on localhost; the socket
        # path is absolute, as the kernel runs in `workdir`
        sockets = tempfile.mkdtemp(prefix="wb-kernel-")  # mode 0700: only this user reaches the sockets
        try:
            ipc = Config({"KernelManager": {"transport": "ipc", "ip": os.path.join(sockets, "k")}})
            client = nbclient.NotebookClient(nb, timeout=int(timeout), kernel_name="python3", config=ipc,
                                             kernel_manager_class=KernelManager,
                                             resources={"metadata": {"path": str(workdir)}})
            t0 = time.perf_counter()
            client.execute()
        except nbclient.exceptions.CellExecutionError as exc:
            first = str(exc).strip().splitlines()[-1] if str(exc).strip() else type(exc).__name__
            raise NotebookError(f"{Path(path).name}: a cell failed: {first}") from None
        finally:
            shutil.rmtree(sockets, ignore_errors=True)
        return time.perf_counter() - t0
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def run_notebooks(out: str | os.PathLike = "results/notebooks", names=NOTEBOOKS, short: bool = False,
                  progress=print) -> dict:
    """Execute ``names`` in order and publish their figures and ``timings.json`` into ``out`` as one set.

    Parameters
    ----------
    out : str or Path
        The figures' folder (checked before any notebook runs).
    names : sequence of str
        Notebook stems (default: all, in reading order).
    short : bool
        Short mode.
    progress : callable, optional
        A ``workbench.core.progress`` callback (default ``print``).

    Returns
    -------
    dict
        Seconds per notebook.
    """
    import tempfile

    folder = notebooks_folder()
    paths = [folder / f"{n}.py" for n in names]
    missing = [str(p) for p in paths if not p.is_file()]
    if missing:
        raise NotebookError(f"notebooks not found: {missing}")
    out = check_writable_dir(out)
    timings = {}
    with staged_folder(out) as stage, tempfile.TemporaryDirectory() as work:
        for i, p in enumerate(paths, 1):
            notify(progress, f"notebook {p.stem} ({'short' if short else 'full-size'}) ...", i - 1, len(paths))
            timings[p.stem] = round(run_notebook(p, work, short=short, figures=stage), 1)
            notify(progress, f"  {p.stem}: {timings[p.stem]} s", i, len(paths))
        atomic_write_json(stage / "timings.json", {"short": short, "seconds": timings})
    notify(progress, f"wrote {out}/ ({sum(timings.values()):.0f} s)")
    return timings
