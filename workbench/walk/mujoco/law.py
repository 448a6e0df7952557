"""The sliding-mode law's two evaluators at a sample: the CasADi Function through bound buffers (``FunctionLaw``) and
the exported C library (``workbench export``) through ctypes, as a robot's code would call it (``ExportedLaw``).

Both are called ``law(t, q, dq) -> (tau, s)`` with the gains (and the model) bound once. ``workbench export --out
DIR`` writes ``biped.c``/``biped.h`` and a Makefile; ``make -C DIR libbiped.so`` builds the shared library.
:class:`ExportedLaw` loads it and calls ``biped_sliding_mode_law(arg, res, iw, w, mem)`` with ``arg = [t, q, dq,
gains, model]`` (the controller's model as ``BipedParams.as_vector()``), the work arrays sized by
``biped_sliding_mode_law_work`` and the outputs' shapes read from the library (``_sparsity_out``), so nothing of the
export's Python is imported: only the files a user of the export has. The export's ``export.json`` (beside the
library) is read to check that its reference gait is the walk's (the gait is a constant of the generated code) and
that its law takes the model's torso acceleration.
"""

from __future__ import annotations

import ctypes
import json
from pathlib import Path

import numpy as np

from workbench.core.errors import ParameterError
from workbench.model.params import BipedParams, GaitParams, to_dict

__all__ = ["FunctionLaw", "ExportedLaw", "LIBRARY_NAME"]

#: The shared library's file name in an export folder.
LIBRARY_NAME = "libbiped.so"


class _BoundLaw:
    """What both evaluators share: inputs t, q, dq and outputs bound once; a subclass evaluates them (``_evaluate``)."""

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    out: list

    def __call__(self, t: float, q, dq) -> tuple[np.ndarray, np.ndarray]:
        """The torques and the sliding variables at one sample.

        Parameters
        ----------
        t : float
            The time in the step (s).
        q, dq : array_like
            (5,) the measured state.

        Returns
        -------
        tau, s : numpy.ndarray
            (4,) each.
        """
        self.t[0] = t
        self.q[:] = q
        self.dq[:] = dq
        self._evaluate()
        return self.out[0].copy(), self.out[1].copy()

    def _evaluate(self) -> None:
        raise NotImplementedError


class FunctionLaw(_BoundLaw):
    """``Controller.law`` evaluated through CasADi's buffer interface: the inputs and outputs are numpy arrays bound
    once, so a call costs the law's own evaluation (about 30 us) instead of the marshalling of a Python call (about
    200 us), with the same numbers.

    Parameters
    ----------
    law : casadi.Function
        ``Controller.law``: ``law(t, q, dq, gains) -> (tau, s, u, k, det_M)``.
    gains : array_like
        The packed gains (21).

    Attributes
    ----------
    buffer, trigger
        CasADi's buffer and the call that evaluates it.
    t, q, dq, gains : numpy.ndarray
        The bound inputs.
    out : list of numpy.ndarray
        The bound outputs.
    """

    def __init__(self, law, gains):
        self.buffer, self.trigger = law.buffer()
        self.t, self.q, self.dq, self.gains = np.zeros(1), np.zeros(5), np.zeros(5), np.array(gains, dtype=float)
        self.out = [np.zeros(law.nnz_out(i)) for i in range(law.n_out())]
        for i, a in enumerate((self.t, self.q, self.dq, self.gains)):
            self.buffer.set_arg(i, memoryview(a))
        for i, a in enumerate(self.out):
            self.buffer.set_res(i, memoryview(a))

    def _evaluate(self) -> None:
        self.trigger()


class ExportedLaw(_BoundLaw):
    """``biped_sliding_mode_law`` of a built export, called through ctypes with bound buffers.

    Parameters
    ----------
    path : str or pathlib.Path
        The export folder (holding ``libbiped.so`` and ``export.json``) or the library itself.
    gains : array_like
        The packed gains (21, ``SurfaceGains.as_vector()``).
    model : BipedParams
        The controller's model: the law's run-time ``model`` input.
    gait : GaitParams, optional
        The walk's reference gait, checked against the export's (default: the paper's).

    Attributes
    ----------
    path : pathlib.Path
        The library loaded.
    manifest : dict
        The export's ``export.json`` ({} when there is none beside the library).
    t, q, dq, gains, model : numpy.ndarray
        The bound inputs (the C side holds pointers to them).
    out : list of numpy.ndarray
        The bound outputs.

    Raises
    ------
    ParameterError
        The library is missing or cannot be loaded, its law is not the model-acceleration one, or the export's gait
        differs from ``gait``.
    RuntimeError
        At a call: the C function returned an error code.

    Examples
    --------
    >>> law = ExportedLaw("export/", SurfaceGains.paper().as_vector(), BipedParams.paper())   # doctest: +SKIP
    >>> tau, s = law(0.2, q, dq)                                                               # doctest: +SKIP
    """

    def __init__(self, path, gains, model: BipedParams, gait: GaitParams | None = None):
        path = Path(path)
        lib_path = path / LIBRARY_NAME if path.is_dir() else path
        if not lib_path.is_file():
            raise ParameterError(f"`law_library`={str(path)!r}: no {LIBRARY_NAME} there; build the export with "
                                 f"`make -C {path if path.is_dir() else path.parent} {LIBRARY_NAME}`")
        manifest_path = lib_path.parent / "export.json"
        self.manifest = json.loads(manifest_path.read_text()) if manifest_path.is_file() else {}
        gait = gait or GaitParams.paper()
        if self.manifest.get("gait") not in (None, to_dict(gait)):
            raise ParameterError(f"`law_library`={str(path)!r} was exported for the gait {self.manifest['gait']}, "
                                 f"not the walk's {to_dict(gait)}: export it with the walk's gait")
        if self.manifest.get("torso_acceleration", "model") != "model":
            raise ParameterError(f"`law_library`={str(path)!r} reads the measured torso acceleration; the MuJoCo loop "
                                 "evaluates the model's (export without --torso-acceleration measured)")
        prefix = self.manifest.get("prefix", "biped_")
        try:
            self._lib = ctypes.CDLL(str(lib_path.resolve()))
            fn = getattr(self._lib, f"{prefix}sliding_mode_law")
            work = getattr(self._lib, f"{prefix}sliding_mode_law_work")
            n_in = getattr(self._lib, f"{prefix}sliding_mode_law_n_in")
            n_out = getattr(self._lib, f"{prefix}sliding_mode_law_n_out")
            sparsity = getattr(self._lib, f"{prefix}sliding_mode_law_sparsity_out")
        except (OSError, AttributeError) as exc:
            raise ParameterError(f"`law_library`={str(lib_path)!r} cannot be loaded as an export ({exc})") from None
        self.path = lib_path
        c_int, dbl_p = ctypes.c_longlong, ctypes.POINTER(ctypes.c_double)
        n_in.restype = n_out.restype = c_int
        sparsity.argtypes, sparsity.restype = [c_int], ctypes.POINTER(c_int)
        if n_in() != 5:
            raise ParameterError(f"`law_library`={str(lib_path)!r}: its sliding_mode_law takes {n_in()} inputs, "
                                 "expected 5 (t, q, dq, gains, model)")
        sizes = [c_int() for _ in range(4)]
        if work(*[ctypes.byref(v) for v in sizes]) != 0:
            raise ParameterError(f"`law_library`={str(lib_path)!r}: sliding_mode_law_work failed")
        sz_arg, sz_res, sz_iw, sz_w = (int(v.value) for v in sizes)
        self.t, self.q, self.dq = np.zeros(1), np.zeros(5), np.zeros(5)
        self.gains = np.ascontiguousarray(gains, dtype=float)
        self.model = np.ascontiguousarray(model.as_vector(), dtype=float)
        self.out = [np.zeros(sparsity(j)[0] * sparsity(j)[1]) for j in range(n_out())]
        self._ins = (self.t, self.q, self.dq, self.gains, self.model)  # kept alive: the C side holds pointers
        self._arg = (dbl_p * sz_arg)(*[a.ctypes.data_as(dbl_p) for a in self._ins])
        self._res = (dbl_p * sz_res)(*[o.ctypes.data_as(dbl_p) for o in self.out])
        self._iw, self._w = (c_int * max(sz_iw, 1))(), (ctypes.c_double * max(sz_w, 1))()
        fn.argtypes = [ctypes.c_void_p] * 4 + [ctypes.c_int]
        fn.restype = ctypes.c_int
        self._fn = fn

    def _evaluate(self) -> None:
        if self._fn(self._arg, self._res, self._iw, self._w, 0) != 0:
            raise RuntimeError(f"{self.path}: sliding_mode_law returned an error")
