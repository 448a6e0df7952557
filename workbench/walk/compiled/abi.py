"""The compiled walk's C interface seen from Python: the call struct and the entry points, typed for ctypes from
``workbench.core.layout`` (``DRIVER_CALL``, ``DRIVER_ENTRIES``), the description the driver's header is generated
from, so the two sides are written once. ``FastWalk`` and ``workbench.stability.orbit.StepMap`` call the driver
only through :class:`Driver` and :class:`CallBuffers`.
"""

from __future__ import annotations

import ctypes

import numpy as np

from workbench.core import layout as L

__all__ = ["Call", "Driver", "CallBuffers", "LAYOUT_CHECK", "scuff_capacity"]

_CTYPES = {"int": ctypes.c_int, "long": ctypes.c_long}


def _structure(desc: L.CStruct) -> type[ctypes.Structure]:
    # pointers as c_void_p: the callers hand numpy addresses (ints) or None, with no per-call conversion
    fields = [(name, _CTYPES.get(ctype, ctypes.c_void_p)) for name, ctype, _ in desc.members]
    doc = f"The driver's ``{desc.c_name}`` (``layout.DRIVER_CALL``): " + ", ".join(desc.names) + "."
    return type(desc.c_name, (ctypes.Structure,), {"_fields_": fields, "__doc__": doc})


#: the ctypes twin of the header's ``fastwalk_call``
Call = _structure(L.DRIVER_CALL)
#: what the driver must report from ``fastwalk_layout``: the ABI version, the sizes of the state, reference, gains,
#: events and options, the disturbance row's and theta's widths, the buffers' row widths and
#: ``sizeof(fastwalk_call)``
LAYOUT_CHECK = (L.DRIVER_ABI, L.STATE.size, L.REFERENCE.size, L.GAINS.size, L.EVENTS.size, len(L.DRIVER_OPTIONS),
                L.DISTURBANCE.size, L.THETA.size, L.COUNTS.size, L.SAMPLE.size, L.STEP.size, L.SCUFF.size,
                L.INFO.size, L.STATS.size, L.TRACE.size, ctypes.sizeof(Call))


def _ctype(name: str):
    if name in _CTYPES:
        return _CTYPES[name]
    if name == f"const {L.DRIVER_CALL.c_name} *":
        return ctypes.POINTER(Call)
    return ctypes.c_void_p


class Driver:
    """The entry points of a loaded driver library, each typed once from ``layout.DRIVER_ENTRIES``.

    Parameters
    ----------
    lib : ctypes.CDLL
        The library (``FastWalk``'s).

    Attributes
    ----------
    run, run_sens : ctypes function
        ``fastwalk_run`` and ``fastwalk_run_sens``: ``(ctypes.byref(call)) -> status code``.
    outputs : ctypes function
        ``fastwalk_outputs``: ``(ctypes.byref(call)) -> rows computed`` (the samples' tau, s, grf, on demand).
    time_parts : ctypes function
        ``fastwalk_time_parts``: ``(ctypes.byref(call), reps, seconds) -> 0`` (``layout.PART_TIMES``).
    """

    def __init__(self, lib: ctypes.CDLL):
        for name, ret, args in L.DRIVER_ENTRIES:
            fn = getattr(lib, name)
            fn.restype, fn.argtypes = _ctype(ret), [_ctype(a) for a in args]
            setattr(self, name.removeprefix("fastwalk_"), fn)

    def compiled_layout(self) -> tuple[int, ...]:
        """What the library was compiled with, in ``LAYOUT_CHECK``'s order (a mismatch is a stale library).

        Returns
        -------
        tuple of int
            The values ``fastwalk_layout`` reports.
        """
        n = self.layout(None, 0)
        out = np.zeros(n, dtype=np.intc)
        self.layout(out.ctypes.data, n)
        return tuple(int(v) for v in out)


def scuff_capacity(steps: int) -> int:
    """Rows of the scuff buffer (a scuff or two per step is the most seen; the driver counts those that do not fit).

    Parameters
    ----------
    steps : int
        Steps of the walk.

    Returns
    -------
    int
        ``16 steps + 16``.
    """
    return 16 * steps + 16


def _vp(a: np.ndarray | None) -> int | None:
    return None if a is None else a.ctypes.data


class CallBuffers:
    """Fresh buffers of one driver call and the ``Call`` pointing into them (``call``; ``ref`` to pass it).

    The struct holds raw addresses: keep this object (and the input arrays given to :meth:`inputs`) alive while the
    driver runs and while its arrays are read. The large buffers are ``np.empty``: the driver writes every row it
    reports, and the pages beyond the filled rows are never touched, so never resident.

    Parameters
    ----------
    steps : int
        Steps of the walk (rows of ``steps`` and, with ``sens_opt``, of ``sens``).
    cap_samples, cap_table, cap_trace : int
        Rows of the sample, reference-table and trace buffers (0: none used; the trace is then NULL).
    sens_opt : numpy.ndarray, optional
        ``layout.SENS_OPTIONS`` for ``fastwalk_run_sens``: allocates ``sens`` and, with ``cap_mesh``, ``mesh``.
    cap_mesh : int
        Rows of the mesh record (0: NULL).

    Attributes
    ----------
    samples, steps, scuffs, counts, info, stats, x_end, trace, table, sens, mesh, n_mesh : numpy.ndarray
        The buffers (``sens``, ``mesh`` and ``n_mesh`` only with ``sens_opt``).
    sens_opt : numpy.ndarray
        As given (only with ``sens_opt``).
    call : Call
        The struct.
    ref : ctypes byref
        ``ctypes.byref(call)``, the entry points' argument.
    """

    def __init__(self, steps: int, cap_samples: int = 0, cap_table: int = 0, cap_trace: int = 0, *,
                 sens_opt: np.ndarray | None = None, cap_mesh: int = 0):
        self.samples = np.empty((max(cap_samples, 1), L.SAMPLE.size))
        self.steps = np.empty((steps, L.STEP.size))
        self.scuffs = np.empty((scuff_capacity(steps), L.SCUFF.size))
        self.counts = np.zeros(L.COUNTS.size, dtype=np.intc)
        self.info = np.zeros(L.INFO.size)
        self.stats = np.zeros(L.STATS.size, dtype=np.int_)
        self.x_end = np.zeros(L.STATE.size)
        self.trace = np.zeros((max(cap_trace, 1), L.TRACE.size))
        self.table = np.empty((max(cap_table, 1), L.REFERENCE.size))
        self.call = Call(n_steps=steps, samples=_vp(self.samples), cap_samples=cap_samples, steps=_vp(self.steps),
                         scuffs=_vp(self.scuffs), cap_scuffs=len(self.scuffs), counts=_vp(self.counts),
                         info=_vp(self.info), stats=_vp(self.stats), x_end=_vp(self.x_end),
                         trace=_vp(self.trace) if cap_trace else None, cap_trace=cap_trace,
                         ref_table=_vp(self.table) if cap_table else None, cap_table=cap_table)
        if sens_opt is not None:
            self.sens_opt = sens_opt
            self.sens = np.zeros((steps, L.SENS_STEP.size))
            self.mesh = np.zeros((max(cap_mesh, 1), L.SENS_MESH.size))
            self.n_mesh = np.zeros(1, dtype=np.int_)
            self.call.sens_opt, self.call.sens = _vp(sens_opt), _vp(self.sens)
            self.call.mesh, self.call.cap_mesh = (_vp(self.mesh) if cap_mesh else None), cap_mesh
            self.call.n_mesh = _vp(self.n_mesh)
        self.ref = ctypes.byref(self.call)

    def inputs(self, x0: np.ndarray, gains: np.ndarray, dist: np.ndarray, theta: np.ndarray,
               opt: np.ndarray) -> CallBuffers:
        """Point the call at the walk's inputs (float64, C-contiguous; kept alive by the caller).

        Parameters
        ----------
        x0, gains, dist, theta, opt : numpy.ndarray
            The start state (``layout.STATE``), the gains (``layout.GAINS``), the disturbance table (a
            ``layout.DISTURBANCE`` row per step), the plant's and model's parameters (``layout.THETA``) and the
            option vector (``layout.DRIVER_OPTIONS``).

        Returns
        -------
        CallBuffers
            ``self``.
        """
        c = self.call
        c.x0, c.gains, c.dist, c.theta, c.opt = (a.ctypes.data for a in (x0, gains, dist, theta, opt))
        return self
