"""The packed vectors, named once: every slice of a state, reference, gain or driver buffer comes from here.

A :class:`Layout` is an ordered list of named blocks. Python code slices with ``GAINS["lam0"]`` (a ``slice``) or
``GAINS.part(v, "lam0")``; the compiled walk's C driver gets the same offsets as ``#define`` lines generated from these
objects (:func:`driver_header`), so the driver's ABI is written in this one place. So is the driver's call: the
members of the struct its entry points take (:class:`CStruct`, ``DRIVER_CALL``) and the entry points' prototypes
(``DRIVER_ENTRIES``), declared in the same header and typed for ctypes from the same objects
(``workbench.walk.compiled.abi``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from workbench.core.verdict import CVODES_ONLY, DETAILS, GROUND_TOL, STATUSES

__all__ = ["Layout", "STATE", "Q", "Q0", "FLOATING", "REFERENCE", "GAINS", "SURFACE", "EVENTS", "PLANT", "THETA",
           "DISTURBANCE", "COUNTS", "SAMPLE", "STEP", "SCUFF", "INFO", "STATS", "PART_TIMES", "TRACE", "DRIVER_OPTIONS",
           "DRIVER_STATUS", "DRIVER_DETAILS", "SAMPLE_KINDS", "DRIVER_ABI", "SENS_COLUMNS", "SENS_STEP",
           "SENS_OPTIONS", "SENS_MESH", "CStruct", "DRIVER_CALL", "DRIVER_ENTRIES", "driver_header"]


@dataclass(frozen=True)
class Layout:
    """Named contiguous blocks of a flat vector: ``Layout("gains", [("lam_a", 4), ...])``.

    Frozen; block names are unique. Index with a block's name to get its ``slice``; :meth:`part` and :meth:`split`
    cut numpy arrays (on the last axis) and CasADi column vectors alike, so Python and generated code slice the same
    way, and :meth:`c_defines` gives the same offsets to C.

    Parameters
    ----------
    name : str
        The vector's name, for messages.
    blocks : sequence of (str, int)
        Each block's name and width, in order.

    Attributes
    ----------
    name : str
        The vector's name.
    blocks : tuple of (str, int)
        The blocks, in order.

    Raises
    ------
    ValueError
        Two blocks with the same name.

    Examples
    --------
    >>> import numpy as np
    >>> gains = Layout("gains", [("lam_a", 4), ("lam0", 4), ("F0", 1)])
    >>> gains.size, gains.names
    (9, ('lam_a', 'lam0', 'F0'))
    >>> gains["lam0"]
    slice(4, 8, None)
    >>> v = np.arange(9.0)
    >>> gains.part(v, "lam0").tolist(), float(gains.part(v, "F0"))   # a one-wide block drops its axis
    ([4.0, 5.0, 6.0, 7.0], 8.0)
    >>> gains.c_defines("G")
    ['#define G_LAM_A 0', '#define G_LAM0 4', '#define G_F0 8', '#define G_W 9']
    """

    name: str
    blocks: tuple[tuple[str, int], ...]

    def __init__(self, name: str, blocks: Sequence[tuple[str, int]]):
        object.__setattr__(self, "name", name)
        object.__setattr__(self, "blocks", tuple((str(n), int(k)) for n, k in blocks))
        names = [n for n, _ in self.blocks]
        if len(set(names)) != len(names):
            raise ValueError(f"layout {name}: duplicate block names {names}")

    @property
    def size(self) -> int:
        """The vector's length: the sum of the widths."""
        return sum(k for _, k in self.blocks)

    @property
    def names(self) -> tuple[str, ...]:
        """The blocks' names, in order."""
        return tuple(n for n, _ in self.blocks)

    def offset(self, name: str) -> int:
        """Where a block starts.

        Parameters
        ----------
        name : str
            The block.

        Returns
        -------
        int
            Its first index in the vector.

        Raises
        ------
        KeyError
            No such block (the message lists the blocks).
        """
        start = 0
        for n, k in self.blocks:
            if n == name:
                return start
            start += k
        raise KeyError(f"layout {self.name} has no block {name!r}; blocks: {list(self.names)}")

    def width(self, name: str) -> int:
        """How many entries a block has.

        Parameters
        ----------
        name : str
            The block.

        Returns
        -------
        int
            Its width.

        Raises
        ------
        KeyError
            No such block.
        """
        if name not in self.names:
            raise KeyError(f"layout {self.name} has no block {name!r}; blocks: {list(self.names)}")
        return dict(self.blocks)[name]

    def __getitem__(self, name: str) -> slice:
        start = self.offset(name)
        return slice(start, start + dict(self.blocks)[name])

    def index(self, name: str) -> int:
        """The position of a one-wide block.

        Parameters
        ----------
        name : str
            The block.

        Returns
        -------
        int
            Its index in the vector.

        Raises
        ------
        KeyError
            No such block, or one wider than 1.
        """
        if dict(self.blocks).get(name) != 1:
            raise KeyError(f"block {name!r} of layout {self.name} is not a scalar")
        return self.offset(name)

    def part(self, v, name: str):
        """Block ``name`` of ``v``: the last axis of a numpy array, the rows of a CasADi column vector.

        Parameters
        ----------
        v : numpy.ndarray or casadi.SX, casadi.MX, casadi.DM
            The packed vector (numpy: any leading axes, the layout on the last one).
        name : str
            The block.

        Returns
        -------
        numpy.ndarray or casadi.SX, casadi.MX, casadi.DM
            The block's entries; a one-wide block drops the axis (a numpy scalar, a CasADi scalar).
        """
        s = self[name]
        scalar = s.stop - s.start == 1
        if _is_casadi(v):
            return v[s.start] if scalar else v[s]
        return v[..., s.start] if scalar else v[..., s]

    def split(self, v) -> dict:
        """Every block of ``v``, by name (as :meth:`part`).

        Parameters
        ----------
        v : numpy.ndarray or casadi.SX, casadi.MX, casadi.DM
            The packed vector.

        Returns
        -------
        dict
            Block name to its part of ``v``.
        """
        return {n: self.part(v, n) for n in self.names}

    def c_defines(self, prefix: str) -> list[str]:
        """The layout as C preprocessor lines: each block's offset, then the size.

        Parameters
        ----------
        prefix : str
            Prefix of the macro names (``"G"`` gives ``G_LAM0``).

        Returns
        -------
        list of str
            ``#define PREFIX_BLOCK offset`` for each block and ``#define PREFIX_W size``.
        """
        lines = [f"#define {prefix}_{n.upper()} {self.offset(n)}" for n in self.names]
        return lines + [f"#define {prefix}_W {self.size}"]


def _is_casadi(v) -> bool:
    return type(v).__module__.startswith("casadi")


#: q = [q1 stance knee, q2 stance hip, q3 swing hip, q4 swing knee, q0 torso] (see docs/conventions.md)
Q = Layout("q", [("q1", 1), ("q2", 1), ("q3", 1), ("q4", 1), ("q0", 1)])
#: the torso angle's index in q
Q0 = Q.index("q0")
#: the state x = [q, dq]
STATE = Layout("state", [("q", 5), ("dq", 5)])
#: the impact's floating coordinates q_c = [q (5), stance foot (x, y)] (and their rates)
FLOATING = Layout("floating", [("q", 5), ("foot", 2)])
#: the reference r = [q_d, dq_d, ddq_d] at one time
REFERENCE = Layout("reference", [("q_d", 5), ("dq_d", 5), ("ddq_d", 5)])
#: the surface gains of ``SurfaceGains.as_vector()`` (eqs 27-35)
GAINS = Layout("gains", [("lam_a", 4), ("lam0", 4), ("alpha0", 4), ("eta", 4), ("phi", 4), ("F0", 1)])
#: the surface parameters (the first blocks of GAINS): all the frozen-time analysis and the tuner depend on
SURFACE = Layout("surface", GAINS.blocks[:3])
#: the plant's parameters as the compiled walk reads them at run time (``BipedParams.as_vector()``): masses (kg),
#: centre-of-mass distances from the proximal joint (m), CENTRAL inertias (kg m^2), link lengths (m) and g (m/s^2)
PLANT = Layout("plant", [("m_torso", 1), ("m_femur", 1), ("m_tibia", 1), ("com_torso", 1), ("com_femur", 1),
                         ("com_tibia", 1), ("inertia_torso", 1), ("inertia_femur", 1), ("inertia_tibia", 1),
                         ("len_torso", 1), ("len_femur", 1), ("len_tibia", 1), ("gravity", 1)])
#: the run-time parameters of a compiled walk: the simulated plant's and the controller's model's (PLANT each)
THETA = Layout("theta", [("plant", PLANT.size), ("model", PLANT.size)])
#: the event values the generated ``evt``/``jac`` functions give the driver
EVENTS = Layout("events", [("height", 1), ("ahead", 1), ("hip_y", 1), ("grf_y", 1), ("foot_vy", 1)])

# ----------------------------------------------------------------------------------- the compiled walk's buffers
#: one step's disturbance (a row per step of the walk): a torso couple (N m, 0: none) over t_step in
#: [start, start + duration), and the rise of the foothold the step lands on above its stance foot (m)
DISTURBANCE = Layout("disturbance", [("torque", 1), ("start", 1), ("duration", 1), ("rise", 1)])
#: how many rows the driver filled in each buffer
COUNTS = Layout("counts", [("samples", 1), ("steps", 1), ("scuffs", 1), ("trace", 1)])
#: one output sample (row of the sample buffer): the walk writes t .. x and the couple it integrated with there;
#: tau, s and grf are filled on demand, from those, by ``fastwalk_outputs``
SAMPLE = Layout("sample", [("t", 1), ("t_step", 1), ("step", 1), ("kind", 1), ("x", 10), ("tau", 4), ("s", 4),
                           ("grf", 2), ("couple", 1)])
#: one recorded step (row of the step buffer)
STEP = Layout("step", [("step", 1), ("t_start", 1), ("t_touchdown", 1), ("duration", 1), ("x_pre", 10),
                       ("x_post", 10), ("impulse", 2), ("length", 1), ("n_accepted", 1), ("n_rejected", 1)])
#: one scuff
SCUFF = Layout("scuff", [("step", 1), ("t", 1), ("t_step", 1), ("depth", 1), ("ahead", 1)])
#: how the walk ended
INFO = Layout("info", [("status", 1), ("t", 1), ("t_step", 1), ("step", 1), ("detail", 1), ("value", 1),
                       ("samples_dropped", 1), ("scuffs_dropped", 1)])
#: counters of the run (``ref`` and ``refd``: evaluations of the reference alone and with its rate)
STATS = Layout("stats", [("accepted", 1), ("rejected", 1), ("rhs", 1), ("jacobian", 1), ("lu", 1), ("outputs", 1),
                         ("events", 1), ("event_iterations", 1), ("hidden_crossings", 1),
                         ("ref", 1), ("refd", 1)])
#: seconds per call of the pieces of an integration step (``fastwalk_time_parts``, for ``workbench bench``): the
#: model's functions, and one LU of the Schur complement with the 8 stage solves of a Rosenbrock step
PART_TIMES = Layout("part_times", [("rhs", 1), ("jacobian", 1), ("events", 1), ("outputs", 1), ("ref", 1),
                                   ("refd", 1), ("lu", 1)])
#: one attempted integration step, when traced
TRACE = Layout("trace", [("t", 1), ("t_step", 1), ("h", 1), ("err", 1), ("accepted", 1), ("step", 1)])
#: the columns of the variational equations' sensitivity matrix (``fastwalk_run_sens``): d/d of the step's start
#: state, of the gains (GAINS' order) and of the amplitude of a torso couple over the disturbance window
SENS_COLUMNS = Layout("sens_columns", [("x", STATE.size), ("gains", GAINS.size), ("couple", 1)])
#: one step's linearisation (row of the sensitivity buffer), each matrix column-major (10 x SENS_COLUMNS.size):
#: the post-impact state's, the pre-impact state's (touchdown time's variation included), the step time's and the
#: step length's
SENS_STEP = Layout("sens_step", [("dx_plus", STATE.size * SENS_COLUMNS.size),
                                 ("dx_minus", STATE.size * SENS_COLUMNS.size),
                                 ("duration", SENS_COLUMNS.size), ("length", SENS_COLUMNS.size)])
#: one point of the sensitivity's record along the walk (the start of each step, every sample time and each
#: touchdown): Phi = d x(t_step) / d SENS_COLUMNS, column-major, before the touchdown-time correction
SENS_MESH = Layout("sens_mesh", [("step", 1), ("t_step", 1), ("x", STATE.size),
                                 ("phi", STATE.size * SENS_COLUMNS.size)])
#: the disturbance window (step time) of the couple column, and how many leading columns to compute (the state's
#: alone, STATE.size, or all, SENS_COLUMNS.size; the others are left zero)
SENS_OPTIONS = Layout("sens_options", [("d_start", 1), ("d_duration", 1), ("columns", 1)])
#: the driver's option vector, in order
DRIVER_OPTIONS = ("rtol", "atol", "h_init", "h_max", "h_min", "dt_out", "impact_window", "dt_fine", "max_step_time",
                  "min_step_time", "min_hip_height", "max_torso_angle", "pinned", "step_time", "event_tol",
                  "max_steps", "samples", "velocity_tol")
#: status names, indexed by the driver's return code (-1: an input out of range)
DRIVER_STATUS = tuple(STATUSES)  # every status: both engines give each (``workbench.core.verdict``)
#: detail names, indexed by info["detail"]: '' (completed) and ``verdict.DETAILS`` but the CVODES-only ones
DRIVER_DETAILS = ("", *(d for d in DETAILS if d not in CVODES_ONLY))
#: sample kinds, indexed by sample["kind"]
SAMPLE_KINDS = ("grid", "fine", "touchdown", "stop")


@dataclass(frozen=True)
class CStruct:
    """A C struct shared by Python and the driver: its members in order, each with its C type and meaning.

    The driver's header declares it (:meth:`c_declaration`) and ``workbench.walk.compiled.abi`` builds the ctypes
    ``Structure`` from the same members, so the two cannot drift apart; both sides also compare its size at load.

    Parameters
    ----------
    c_name : str
        The C type's name (a ``typedef``).
    members : sequence of (str, str, str)
        Each member's name, C type (``int``, ``long`` or a pointer to ``double``, ``int`` or ``long``) and meaning.

    Attributes
    ----------
    c_name : str
        As given.
    members : tuple of (str, str, str)
        As given.

    Raises
    ------
    ValueError
        Two members with the same name, or a C type outside the list above.
    """

    c_name: str
    members: tuple[tuple[str, str, str], ...]

    #: the C types a member may have (what ctypes and C agree on without padding surprises)
    C_TYPES = ("int", "long", "double *", "const double *", "int *", "long *")

    def __init__(self, c_name: str, members: Sequence[tuple[str, str, str]]):
        object.__setattr__(self, "c_name", c_name)
        object.__setattr__(self, "members", tuple((str(n), str(t), str(d)) for n, t, d in members))
        names = [n for n, _, _ in self.members]
        if len(set(names)) != len(names):
            raise ValueError(f"struct {c_name}: duplicate member names {names}")
        bad = [t for _, t, _ in self.members if t not in self.C_TYPES]
        if bad:
            raise ValueError(f"struct {c_name}: C types {bad} are not among {self.C_TYPES}")

    @property
    def names(self) -> tuple[str, ...]:
        """The members' names, in order."""
        return tuple(n for n, _, _ in self.members)

    def c_declaration(self) -> list[str]:
        """The ``typedef struct {...} c_name;`` lines, one member a line with its meaning as a comment.

        Returns
        -------
        list of str
            The declaration's lines.
        """
        body = [f"    {t}{'' if t.endswith('*') else ' '}{n}; /* {d} */" for n, t, d in self.members]
        return ["typedef struct {", *body, f"}} {self.c_name};"]


#: the one argument of the driver's entry points: every input, buffer and capacity of a walk; the sensitivity
#: members are read by fastwalk_run_sens only (fastwalk_run ignores them). Rows are C-contiguous, a row per record.
DRIVER_CALL = CStruct("fastwalk_call", [
    ("x0", "const double *", "the start state (STATE)"),
    ("gains", "const double *", "the surface gains (GAINS)"),
    ("theta", "const double *", "the plant's and the controller's model's parameters (THETA)"),
    ("dist", "const double *", "n_steps rows of DISTURBANCE: each step's couple and the rise it lands on"),
    ("opt", "const double *", "the options (DRIVER_OPTIONS, indices O_*)"),
    ("n_steps", "int", "steps to walk, >= 1"),
    ("samples", "double *", "out: cap_samples rows of SAMPLE"),
    ("cap_samples", "int", "rows of samples (0 with opt[O_SAMPLES] off)"),
    ("steps", "double *", "out: n_steps rows of STEP, one per touchdown"),
    ("scuffs", "double *", "out: cap_scuffs rows of SCUFF"),
    ("cap_scuffs", "int", "rows of scuffs"),
    ("counts", "int *", "out: the rows filled (COUNTS)"),
    ("info", "double *", "out: how the walk ended (INFO)"),
    ("stats", "long *", "out: the counters (STATS)"),
    ("x_end", "double *", "out: the state at the end (STATE)"),
    ("trace", "double *", "out: cap_trace rows of TRACE, or NULL"),
    ("cap_trace", "int", "rows of trace"),
    ("ref_table", "double *", "work of fastwalk_outputs: cap_table rows of REFERENCE (the sample grids' "
                               "reference), or NULL"),
    ("cap_table", "int", "rows of ref_table"),
    ("sens_opt", "const double *", "fastwalk_run_sens: SENS_OPTIONS"),
    ("sens", "double *", "fastwalk_run_sens, out: n_steps rows of SENS_STEP"),
    ("mesh", "double *", "fastwalk_run_sens, out: cap_mesh rows of SENS_MESH, or NULL"),
    ("cap_mesh", "long", "fastwalk_run_sens: rows of mesh"),
    ("n_mesh", "long *", "fastwalk_run_sens, out: the rows mesh needed (more than cap_mesh: the rest not written)"),
])
#: the driver's entry points: (name, return type, parameter types), declared in its header, typed for ctypes by
#: ``workbench.walk.compiled.abi``
DRIVER_ENTRIES = (
    ("fastwalk_abi_version", "int", ()),
    ("fastwalk_layout", "int", ("int *", "int")),
    ("fastwalk_run", "int", (f"const {DRIVER_CALL.c_name} *",)),
    ("fastwalk_run_sens", "int", (f"const {DRIVER_CALL.c_name} *",)),
    ("fastwalk_outputs", "int", (f"const {DRIVER_CALL.c_name} *",)),
    ("fastwalk_time_parts", "int", (f"const {DRIVER_CALL.c_name} *", "int", "double *")),
)
#: bump when anything above that the driver reads changes
DRIVER_ABI = 11


def _enum(prefix: str, names: Sequence[str]) -> list[str]:
    return [f"#define {prefix}_{(n or 'none').upper()} {i}" for i, n in enumerate(names)]


def driver_header() -> str:
    """The C header ``fastwalk_layout.h``: every offset, width and code the driver shares with
    ``workbench.walk.compiled.fastwalk``, the call struct and the entry points' prototypes.

    Returns
    -------
    str
        The header's text; its ``ABI_VERSION`` is ``DRIVER_ABI``.
    """
    lines = ["/* Generated by workbench/core/layout.py (driver_header): the compiled walk's ABI. Do not edit. */",
             "#ifndef FASTWALK_LAYOUT_H", "#define FASTWALK_LAYOUT_H", f"#define ABI_VERSION {DRIVER_ABI}",
             f"#define NX {STATE.size}", f"#define NQ {STATE.width('q')}", f"#define NR {REFERENCE.size}",
             f"#define NEV {EVENTS.size}", f"#define NG {GAINS.size}", f"#define Q_Q0 {Q.index('q0')}",
             f"#define GROUND_TOL {GROUND_TOL!r}"]
    lines += STATE.c_defines("X") + REFERENCE.c_defines("R") + GAINS.c_defines("G") + EVENTS.c_defines("EV")
    buffers = ((PLANT, "PL"), (THETA, "TH"), (DISTURBANCE, "DST"), (COUNTS, "CNT"),
               (SAMPLE, "SMP"), (STEP, "STP"), (SCUFF, "SCF"), (INFO, "INF"),
               (STATS, "STA"), (TRACE, "TRC"), (SENS_COLUMNS, "SNC"), (SENS_STEP, "SNS"), (SENS_OPTIONS, "SNO"),
               (SENS_MESH, "SNM"), (PART_TIMES, "PRT"))
    for layout, prefix in buffers:
        lines += layout.c_defines(prefix)
    lines += [f"#define O_{n.upper()} {i}" for i, n in enumerate(DRIVER_OPTIONS)]
    lines += [f"#define N_OPT {len(DRIVER_OPTIONS)}"]
    lines += _enum("S", DRIVER_STATUS) + ["#define S_INVALID (-1)"]
    lines += _enum("D", DRIVER_DETAILS) + _enum("K", SAMPLE_KINDS)
    lines += ["/* the one argument of fastwalk_run and fastwalk_run_sens (the sens* and mesh members: the latter's) */"]
    lines += DRIVER_CALL.c_declaration()
    lines += [f"{ret} {name}({', '.join(args) or 'void'});" for name, ret, args in DRIVER_ENTRIES]
    lines += ["#endif", ""]
    return "\n".join(lines)
