"""Checkers of parameter values by type and range, shared by the parameter dataclasses, configs and the walk engines.

Every checker raises :class:`ParameterError` with a one-line message that names the parameter, the value received
and the limit. Types are strict: a bool is not a number (``True`` would silently be 1), a string is not a number nor a
bool (``"false"`` is truthy), and a float is not an integer (``2.5`` steps, and ``2.0`` too: a TOML ``2.0`` is a
float and an integer field should say so). Real numbers are ``int``, ``float`` and the numpy integer and floating
scalars (``np.float32(3)`` is fine); complex numbers, strings and None are refused.

The limits are module constants, each with its reason; configs and the Python API share them.
"""

from __future__ import annotations

import math
import numbers
import types
import typing
from collections.abc import Iterable
from typing import Any, Literal

import numpy as np

from workbench.core.errors import ParameterError

__all__ = [
    "is_real", "is_integer", "check_real", "check_int", "check_bool", "check_choice", "check_vector", "check_type",
    "validate_steps", "validate_allocation", "MAX_STEPS", "MAX_ALLOCATION_BYTES", "MAX_STEP_TIME_FACTOR",
    "SAMPLES_PER_CHUNK_MIN", "SAMPLES_PER_CHUNK_MAX", "CHUNK_MIN", "CHUNK_MAX", "IMPACT_WINDOW_MIN", "TOL_MIN",
    "TOL_MAX", "PHI_MIN", "GAIN_MAX", "TORQUE_MAX",
]

#: Most steps one walk may request. 100 000 steps are 12.5 hours of walking at the paper's 0.45 s step, far beyond
#: any convergence study (the paper walks 120), and keep the per-step tables of a walk (about 30 doubles a step, plus
#: 16 scuff slots) in tens of MB. A count like 1e8 would otherwise reach numpy as a MemoryError.
MAX_STEPS = 100_000
#: Largest single buffer a walk may preallocate (bytes). The compiled walk preallocates its output samples for every
#: step (steps x samples per step x 24 doubles); 4 GiB is a large share of a workstation's memory. Beyond it, walk
#: fewer steps, sample more coarsely, or walk without samples.
MAX_ALLOCATION_BYTES = 4 * 1024**3
#: Largest ``max_step_time_factor`` (times the gait's step time): each step's sample buffer is sized for the longest
#: step, so the factor scales the whole walk's allocation; a step 20x longer than planned has long since failed.
MAX_STEP_TIME_FACTOR = 20.0
#: ``samples_per_chunk`` bounds: two points make a chunk's grid; each chunk is one integrator call with that many
#: output times (and a map of that size in the CVODES path), so 1000 (1 us at the finest chunk) is the ceiling.
SAMPLES_PER_CHUNK_MIN = 2
#: Most output samples per chunk (see ``SAMPLES_PER_CHUNK_MIN``).
SAMPLES_PER_CHUNK_MAX = 1000
#: ``chunk`` bounds (s): below 0.1 ms the walk is per-call overhead (t_max / chunk calls a step); above 1 s a step
#: (0.45 s in the paper) would be a single chunk whose samples are the only checks of a fall.
CHUNK_MIN = 1e-4
#: Longest ``chunk`` (s), see ``CHUNK_MIN``.
CHUNK_MAX = 1.0
#: Shortest ``impact_window`` (s): its grid impact_window / samples_per_chunk must stay well above the integrators'
#: smallest steps; the window must also not exceed ``chunk`` (it is meant to be sampled finer than a chunk).
IMPACT_WINDOW_MIN = 1e-6
#: Integration tolerance bounds (``rtol``, ``atol``): below 1e-14 (about 50 eps) double precision cannot meet the
#: error test and the integrators give up; 0.1 (10 %) is already too coarse to place a touchdown.
TOL_MIN = 1e-14
#: Loosest integration tolerance, see ``TOL_MIN``.
TOL_MAX = 0.1
#: Smallest boundary layer ``phi`` (1/s). The layer's rate k/phi (k of eq 34) must stay representable and the
#: integrator's step bounded: a subnormal phi makes k/phi overflow to inf and sat(s/phi) NaN-prone, and any phi
#: below 1e-9 asks the integrators to resolve rates above 1e9 1/s.
PHI_MIN = 1e-9
#: Largest magnitude of a surface gain (lam_a, lam0, alpha0, eta, phi): a surface time constant below a microsecond
#: is beyond any actuator, and with F0 <= TORQUE_MAX and phi >= PHI_MIN it keeps k and k/phi finite.
GAIN_MAX = 1e6
#: Largest torque bound or push (N m), for ``F0`` and ``push.torque``: the paper pushes with 700 N m and bounds it by
#: F0 = 1500; 1e7 N m is four orders above any actuator and keeps k = eta + |alpha0| F0 / D00 far from overflow.
TORQUE_MAX = 1e7


def is_real(value: Any) -> bool:
    """Whether ``value`` is a real number: int, float, a numpy integer or floating scalar (or a 0-d array of them).

    Parameters
    ----------
    value : object
        Anything.

    Returns
    -------
    bool
        False for a bool, a complex number, a string, None and arrays with more than one element.

    Examples
    --------
    >>> is_real(np.float32(3)), is_real(True), is_real("1")
    (True, False, False)
    """
    if isinstance(value, (bool, np.bool_)):
        return False
    if isinstance(value, np.ndarray):
        return value.ndim == 0 and value.dtype.kind in "iuf"
    return isinstance(value, numbers.Real)


def is_integer(value: Any) -> bool:
    """Whether ``value`` is an integer: an int or a numpy integer; not a bool, not a float (not even 2.0).

    Parameters
    ----------
    value : object
        Anything.

    Returns
    -------
    bool
        The verdict.
    """
    return isinstance(value, numbers.Integral) and not isinstance(value, (bool, np.bool_))


def _kind(value: Any) -> str:
    return type(value).__name__


def _fmt(x: float) -> str:
    if isinstance(x, int):
        return str(x)
    return "pi" if x == math.pi else f"{x:g}"


def _range_text(lo, hi, lo_open: bool, hi_open: bool) -> str:
    if lo is not None and hi is not None:
        return f"in {'(' if lo_open else '['}{_fmt(lo)}, {_fmt(hi)}{')' if hi_open else ']'}"
    if lo is not None:
        return f"{'>' if lo_open else '>='} {_fmt(lo)}"
    if hi is not None:
        return f"{'<' if hi_open else '<='} {_fmt(hi)}"
    return ""


def _in_range(v, lo, hi, lo_open: bool, hi_open: bool) -> bool:
    if lo is not None and not (v > lo if lo_open else v >= lo):
        return False
    return not (hi is not None and not (v < hi if hi_open else v <= hi))


def _suffix(unit: str, limit: str) -> tuple[str, str]:
    return (f" {unit}" if unit else ""), (f" ({limit})" if limit else "")


def check_real(name: str, value: Any, lo: float | None = None, hi: float | None = None, *, lo_open: bool = False,
               hi_open: bool = False, finite: bool = True, optional: bool = False, unit: str = "",
               limit: str = "") -> float | None:
    """``value`` as a float after checking it is a real number (finite unless ``finite=False``) within the bounds.

    Parameters
    ----------
    name : str
        The parameter's name, as the messages show it.
    value : object
        The value received.
    lo, hi : float, optional
        The bounds; None: unbounded on that side.
    lo_open, hi_open : bool, optional
        Whether a bound itself is excluded (default: included).
    finite : bool, optional
        Whether infinities are refused (default True; NaN always is).
    optional : bool, optional
        Whether None is accepted (and returned).
    unit : str, optional
        Follows the value in the message (``"N m"``).
    limit : str, optional
        Names the constant(s) that set a bound, in the message (``"PHI_MIN"``).

    Returns
    -------
    float or None
        ``float(value)``, or None when ``optional`` and ``value`` is None.

    Raises
    ------
    ParameterError
        Naming the parameter, the value and the limit.

    Examples
    --------
    >>> check_real("phi", 0.01, PHI_MIN, GAIN_MAX)
    0.01
    >>> check_real("phi", True)
    Traceback (most recent call last):
    ...
    workbench.core.errors.ParameterError: `phi`=True must be a real number (got bool)
    """
    if value is None and optional:
        return None
    u, lim = _suffix(unit, limit)
    rng = _range_text(lo, hi, lo_open, hi_open)
    what = ("a finite number" if finite else "a real number") + (f" {rng}" if rng else "")
    if not is_real(value):
        alt = " (or None)" if optional else ""
        raise ParameterError(f"`{name}`={value!r}{u} must be a real number{alt} (got {_kind(value)})")
    try:
        v = float(value)
    except OverflowError:  # an int beyond float's range (a 400-digit number in a JSON file)
        v = math.inf if value > 0 else -math.inf
    if (finite and not math.isfinite(v)) or math.isnan(v) or not _in_range(v, lo, hi, lo_open, hi_open):
        raise ParameterError(f"`{name}`={_shown(value)}{u} must be {what}{lim}")
    return v


def _shown(value: Any) -> str:
    """``repr(value)``, a huge integer cut to its first digits and its length."""
    text = repr(value)
    return text if len(text) <= 40 else f"{text[:20]}... ({len(text)} characters)"


def check_int(name: str, value: Any, lo: int | None = None, hi: int | None = None, *, limit: str = "") -> int:
    """``value`` as an int after checking it is an integer (not a bool, not a float) within [lo, hi].

    Parameters
    ----------
    name : str
        The parameter's name, as the messages show it.
    value : object
        The value received.
    lo, hi : int, optional
        The inclusive bounds; None: unbounded on that side.
    limit : str, optional
        Names the constant(s) that set a bound, in the message.

    Returns
    -------
    int
        ``int(value)``.

    Raises
    ------
    ParameterError
        Not an integer (``2.0`` neither), or out of range.

    Examples
    --------
    >>> check_int("steps", 2.0)
    Traceback (most recent call last):
    ...
    workbench.core.errors.ParameterError: `steps`=2.0 must be an integer (got float)
    """
    _, lim = _suffix("", limit)
    rng = _range_text(lo, hi, False, False)
    what = "an integer" + (f" {rng}" if rng else "")
    if not is_integer(value):
        raise ParameterError(f"`{name}`={value!r} must be an integer (got {_kind(value)})")
    v = int(value)
    if not _in_range(v, lo, hi, False, False):
        raise ParameterError(f"`{name}`={value!r} must be {what}{lim}")
    return v


def check_bool(name: str, value: Any) -> bool:
    """``value`` as a bool after checking it is one (bool or numpy bool; not "false", not 0 or 1).

    Parameters
    ----------
    name : str
        The parameter's name, as the messages show it.
    value : object
        The value received.

    Returns
    -------
    bool
        ``bool(value)``.

    Raises
    ------
    ParameterError
        Anything but a bool.
    """
    if not isinstance(value, (bool, np.bool_)):
        raise ParameterError(f"`{name}`={value!r} must be true or false (got {_kind(value)})")
    return bool(value)


def check_choice(name: str, value: Any, choices: Iterable[str]) -> str:
    """``value`` after checking it is a string among ``choices``.

    Parameters
    ----------
    name : str
        The parameter's name, as the messages show it.
    value : object
        The value received.
    choices : iterable of str
        The allowed strings.

    Returns
    -------
    str
        ``value``.

    Raises
    ------
    ParameterError
        Listing the choices.

    Examples
    --------
    >>> check_choice("method", "lsoda", ("compiled", "cvodes"))
    Traceback (most recent call last):
    ...
    workbench.core.errors.ParameterError: `method`='lsoda' must be one of ['compiled', 'cvodes']
    """
    choices = list(choices)
    if not (isinstance(value, str) and value in choices):
        got = "" if isinstance(value, str) else f" (got {_kind(value)})"
        raise ParameterError(f"`{name}`={value!r} must be one of {choices}{got}")
    return value


def check_vector(name: str, value: Any, n: int, lo: float | None = None, hi: float | None = None, *,
                 lo_open: bool = False, hi_open: bool = False, unit: str = "", limit: str = "") -> tuple:
    """``value`` as a tuple of ``n`` finite floats within the bounds; a real scalar is broadcast to all ``n``.

    A scalar's errors name ``name``; a sequence's name the entry (``name[i]``) and show the whole value.

    Parameters
    ----------
    name : str
        The parameter's name, as the messages show it.
    value : object
        A real number or a sequence of ``n`` of them.
    n : int
        The length wanted.
    lo, hi : float, optional
        The bounds of every entry; None: unbounded on that side.
    lo_open, hi_open : bool, optional
        Whether a bound itself is excluded (default: included).
    unit : str, optional
        Follows the value in the message.
    limit : str, optional
        Names the constant(s) that set a bound, in the message.

    Returns
    -------
    tuple of float
        ``n`` floats.

    Raises
    ------
    ParameterError
        Not a number nor a sequence of numbers, the wrong length, or an entry out of range.

    Examples
    --------
    >>> check_vector("eta", 40, 4)
    (40.0, 40.0, 40.0, 40.0)
    >>> check_vector("eta", (1, 2, -3, 4), 4, 0.0, lo_open=True)
    Traceback (most recent call last):
    ...
    workbench.core.errors.ParameterError: `eta[2]`=-3 must be a finite number > 0; eta=(1, 2, -3, 4)
    """
    if is_real(value):
        return (check_real(name, value, lo, hi, lo_open=lo_open, hi_open=hi_open, unit=unit, limit=limit),) * n
    if isinstance(value, (str, bytes, dict)) or value is None or not isinstance(value, Iterable):
        raise ParameterError(f"`{name}`={value!r} must be a number or {n} numbers (got {_kind(value)})")
    items = list(value)
    if len(items) != n:
        raise ParameterError(f"`{name}`={value!r} must have {n} entries (one per actuated joint), got {len(items)}")
    out = []
    for i, x in enumerate(items):
        try:
            out.append(check_real(f"{name}[{i}]", x, lo, hi, lo_open=lo_open, hi_open=hi_open, unit=unit,
                                  limit=limit))
        except ParameterError as err:
            shown = tuple(items) if not isinstance(value, tuple) else value
            raise ParameterError(f"{err}; {name}={shown!r}") from None
    return tuple(out)


def _check_real_type(name: str, value: Any) -> None:
    if not is_real(value):
        raise ParameterError(f"`{name}`={value!r} must be a real number (got {_kind(value)})")


def check_type(name: str, value: Any, hint: Any) -> None:
    """Check the TYPE of ``value`` against a dataclass field's type hint (ranges are the dataclass's business).

    Handles float, int, bool, str, tuple (a number or a sequence of numbers), ``Literal[...]`` and ``X | None``.

    Parameters
    ----------
    name : str
        The field's name, as the messages show it.
    value : object
        The value received (from a config file, a JSON object).
    hint : type or typing construct
        The field's resolved type hint (``typing.get_type_hints``).

    Raises
    ------
    ParameterError
        ``value`` is not of that type (a bool for a float, a float for an int, a string for a bool, ...).
    TypeError
        A type hint this function does not handle (a programming error, not a user's).
    """
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(hint)
        if value is None and type(None) in args:
            return
        rest = [a for a in args if a is not type(None)]
        if len(rest) == 1:
            check_type(name, value, rest[0])
            return
        raise TypeError(f"check_type: unsupported type hint {hint!r} of `{name}`")
    if origin is Literal:
        check_choice(name, value, typing.get_args(hint))
    elif hint is bool:
        check_bool(name, value)
    elif hint is int:
        check_int(name, value)
    elif hint is float:
        _check_real_type(name, value)
    elif hint is str:
        if not isinstance(value, str):
            raise ParameterError(f"`{name}`={value!r} must be a string (got {_kind(value)})")
    elif hint is tuple:
        if is_real(value):
            return
        if isinstance(value, (str, bytes, dict)) or value is None or not isinstance(value, Iterable):
            raise ParameterError(f"`{name}`={value!r} must be a number or a list of numbers (got {_kind(value)})")
        for i, x in enumerate(value):
            _check_real_type(f"{name}[{i}]", x)
    else:
        raise TypeError(f"check_type: unsupported type hint {hint!r} of `{name}`")


def validate_steps(steps: Any) -> int:
    """The number of steps of a walk as an int in [1, MAX_STEPS], checked before anything is allocated.

    Called by ``Walker.walk``, ``FastWalk.walk`` and ``load_config``.

    Parameters
    ----------
    steps : object
        The value received.

    Returns
    -------
    int
        ``steps``.

    Raises
    ------
    ParameterError
        Not an integer, or outside [1, MAX_STEPS].
    """
    return check_int("steps", steps, 1, MAX_STEPS, limit="MAX_STEPS")


def validate_allocation(what: str, count: int, item_bytes: int, hint: str = "") -> None:
    """Refuse to preallocate ``count`` items of ``item_bytes`` bytes for ``what`` beyond MAX_ALLOCATION_BYTES.

    For the walk engines' buffers sized from user input (the compiled walk's samples: steps x samples per step x
    24 doubles), so the user gets a message naming the sizes and the limit instead of numpy's MemoryError.

    Parameters
    ----------
    what : str
        The buffer, as the message names it (``"the sample buffer"``).
    count : int
        How many items.
    item_bytes : int
        Bytes per item.
    hint : str, optional
        What to do instead, appended to the message.

    Raises
    ------
    ParameterError
        ``count * item_bytes`` exceeds MAX_ALLOCATION_BYTES.

    Examples
    --------
    >>> validate_allocation("the sample buffer", 10**9, 192, hint="walk fewer steps")
    Traceback (most recent call last):
    ...
    workbench.core.errors.ParameterError: the sample buffer of 1000000000 x 192 bytes (179 GiB) exceeds ...
    """
    total = int(count) * int(item_bytes)
    if total > MAX_ALLOCATION_BYTES:
        more = f"; {hint}" if hint else ""
        raise ParameterError(
            f"{what} of {int(count)} x {int(item_bytes)} bytes ({total / 1024**3:.3g} GiB) exceeds "
            f"MAX_ALLOCATION_BYTES = {MAX_ALLOCATION_BYTES / 1024**3:g} GiB{more}")
