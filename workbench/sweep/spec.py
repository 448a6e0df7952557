"""The spec of a ``workbench sweep``: a walk config (the base) plus a ``[sweep]`` table of axes, checked whole.

The format is documented in ``workbench.sweep.run`` (its module docstring) and the README's "Sweeps" section.
:func:`load_spec` reads a TOML file, :func:`parse_spec` a dict; both refuse a bad spec (an unknown key, a value of
the wrong type, a value out of its range at any point of the sweep) before any work, with one line naming the key.
A :class:`SweepSpec` lists its points in a fixed order (a grid's product, first axis slowest, or seeded random
draws) and has an identity (:meth:`SweepSpec.identity`, its sha256) that a results folder keeps, so a changed spec
is never mixed into an old folder.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import typing
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from workbench.core.errors import ConfigError, ParameterError
from workbench.core.validate import MAX_STEPS, is_real
from workbench.model.control import ControllerOptions, SurfaceGains
from workbench.model.params import BipedParams, GaitParams, from_dict
from workbench.walk.options import PushParams, SimOptions

__all__ = ["TABLES", "MEASURES", "KINDS", "MAX_POINTS", "SweepSpec", "load_spec", "parse_spec"]

#: The tables of a walk config a sweep may set or vary, and the dataclass of each.
TABLES = {"plant": BipedParams, "model": BipedParams, "gait": GaitParams, "gains": SurfaceGains,
          "push": PushParams, "options": SimOptions, "controller": ControllerOptions}
#: What each point computes besides its walk: ``floquet`` the walking cycle's spectral radius
#: (``poincare.floquet``), ``margin`` the frozen-time margin (``atlas.MarginBatch``).
MEASURES = ("walk", "floquet", "margin")
#: How the points are made: the Cartesian product of the axes, or ``samples`` seeded random draws.
KINDS = ("grid", "random")
#: Most points in one sweep.
MAX_POINTS = 2_000_000
#: The distributions of a random axis, each with its two numbers.
DISTRIBUTIONS = ("uniform", "loguniform", "factor")
#: Keys of the [sweep] table: what decides the rows (the identity) and how the work is run (never in the identity).
_SWEEP_KEYS = {"kind", "samples", "seed", "axes", "measures", "last", "series", "floquet_steps"}
_RUN_KEYS = {"batch", "chunk"}


def build_table(name: str, data: dict, where: str):
    """One table of a point: its dataclass instance (``TABLES``).

    Parameters
    ----------
    name : str
        A key of ``TABLES``.
    data : dict
        Field name to value.
    where : str
        What the messages call it.

    Returns
    -------
    object
        The dataclass instance.
    """
    data = dict(data)
    if name == "push" and "sign" in data:
        sign = _check_sign(data.pop("sign"), where)
        torque = data.get("torque", PushParams().torque)
        if is_real(torque) and math.isfinite(float(torque)):  # anything else: from_dict names `torque`
            data["torque"] = sign * abs(float(torque))
    return from_dict(TABLES[name], data, where=where)


def _check_sign(sign, where: str) -> float:
    """``push.sign`` is +1 or -1 (an int or a float; not true, not 3, not "x")."""
    if not is_real(sign):
        raise ConfigError(f"{where}: `sign`={_short(sign)} must be +1 or -1 (the push's direction: torque = sign * "
                          f"|torque|), got {type(sign).__name__}")
    if float(sign) not in (1.0, -1.0):
        raise ParameterError(f"{where}: `sign`={_short(sign)} must be +1 or -1 (the push's direction: torque = sign "
                             f"* |torque|)")
    return float(sign)


def _short(value, width: int = 60) -> str:
    """``repr(value)`` cut to about ``width`` characters (a 400-digit integer as its first digits and its length)."""
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 10**18:
        digits = str(abs(value))
        return f"{'-' if value < 0 else ''}{digits[:6]}...({len(digits)} digits)"
    text = repr(value)
    return text if len(text) <= width else text[:width - 3] + "..."


def _plain(value):
    """A TOML value as plain JSON-ready Python (tuples as lists)."""
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    return value


@dataclass
class SweepSpec:
    """A checked sweep spec: the base tables, the axes and how the points are drawn.

    Attributes
    ----------
    steps : int
        Steps per walk.
    base : dict
        Table name to its fields (plain values), as in a walk config.
    kind : str
        ``"grid"`` or ``"random"``.
    axes : list of tuple
        ``(key, values)`` in the spec's order; ``key`` is ``"table.field"``; grid: the list of values; random: a
        ``{"uniform": [lo, hi]}`` / ``{"loguniform": ...}`` / ``{"factor": ...}`` dict or a list to choose from.
    samples : int
        Random: the number of points.
    seed : int
        Random: the seed of ``numpy.random.default_rng``.
    measures : tuple of str
        ``MEASURES`` computed at each point (``walk`` always).
    last : int
        Steps averaged for ``mean_torso_deg``.
    series : bool
        Record the walk's time series (needed for every headline figure but the verdict and step data); False:
        ``DriverOptions(samples=False)``, the fastest classification.
    floquet_steps : int
        Steps walked to the cycle before the Floquet linearisation.
    batch : int
        Points per task (0: chosen from the number of points and workers). Not part of the identity.
    chunk : int
        Rows per results chunk file at most. Not part of the identity.
    source : str
        Where the spec came from (for messages).
    text : str
        The spec file's text ('' for a dict).
    """

    steps: int
    base: dict
    kind: str
    axes: list
    samples: int = 0
    seed: int = 0
    measures: tuple = ("walk",)
    last: int = 10
    series: bool = True
    floquet_steps: int = 120
    batch: int = 0
    chunk: int = 2000
    source: str = "spec"
    text: str = ""

    @property
    def axis_names(self) -> list[str]:
        """The axes' keys (``"table.field"``), in the spec's order."""
        return [k for k, _ in self.axes]

    def normalized(self) -> dict:
        """Everything that decides the rows, as plain JSON (the identity's content).

        Returns
        -------
        dict
            ``steps``, ``base``, ``kind``, ``axes`` (a list of [key, values] pairs: their order numbers the points),
            ``samples``, ``seed``, ``measures``, ``last``, ``series``, ``floquet_steps``.
        """
        return {"steps": self.steps, "base": _plain(self.base), "kind": self.kind,
                "axes": [[k, _plain(v)] for k, v in self.axes], "samples": self.samples, "seed": self.seed,
                "measures": list(self.measures), "last": self.last, "series": self.series,
                "floquet_steps": self.floquet_steps}

    def identity(self) -> str:
        """The sha256 of :meth:`normalized` (canonical JSON): equal for specs that give the same rows.

        Returns
        -------
        str
            The hex digest.
        """
        text = json.dumps(self.normalized(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()

    def points(self) -> list[dict]:
        """Every point's axis values, in the sweep's order (point k is entry k).

        Returns
        -------
        list of dict
            Axis key to value (plain Python: float, int, bool, str or list).
        """
        cached = self.__dict__.get("_points_cache")  # made once (a spec is not changed after parsing)
        if cached is None:
            cached = self.__dict__["_points_cache"] = _make_points(self)
        return cached

    def __len__(self) -> int:
        return len(self.points())

    def point_tables(self, values: dict) -> dict:
        """The tables of one point as dicts of fields: the base with the point's axis values set.

        Parameters
        ----------
        values : dict
            Axis key to value (an entry of :meth:`points`).

        Returns
        -------
        dict
            Table name to its fields; a table is present if the base or an axis sets it.
        """
        tables = {name: dict(fields) for name, fields in self.base.items()}
        for key, value in values.items():
            table, name = key.split(".", 1)
            tables.setdefault(table, {})[name] = value
        return tables

    def point_config(self, values: dict, where: str = "") -> dict:
        """The dataclasses of one point (``plant``, ``model``, ``gait``, ``gains``, ``push``, ``options``, and
        ``controller``), checked.

        Parameters
        ----------
        values : dict
            Axis key to value.
        where : str, optional
            Prefix of the messages.

        Returns
        -------
        dict
            Table name to instance, for the tables present.
        """
        return {name: build_table(name, data, f"{where}[{name}]")
                for name, data in self.point_tables(values).items()}


def _make_points(spec: SweepSpec) -> list[dict]:
    names = spec.axis_names
    if spec.kind == "grid":
        if not names:
            return [{}]
        return [dict(zip(names, combo)) for combo in itertools.product(*(v for _, v in spec.axes))]
    rng = np.random.default_rng(spec.seed)
    columns = {}
    for key, dist in spec.axes:  # in the spec's order, one draw of `samples` per axis
        if isinstance(dist, list):
            idx = rng.integers(0, len(dist), spec.samples)
            columns[key] = [dist[i] for i in idx]
            continue
        (how, (lo, hi)), = dist.items()
        if how == "uniform":
            columns[key] = rng.uniform(lo, hi, spec.samples).tolist()
        elif how == "loguniform":
            columns[key] = np.exp(rng.uniform(math.log(lo), math.log(hi), spec.samples)).tolist()
        else:  # factor: the base value times a uniform factor
            table, name = key.split(".", 1)
            base = float(_base_value(spec.base, table, name))
            columns[key] = (base * rng.uniform(lo, hi, spec.samples)).tolist()
    return [{k: columns[k][i] for k in names} for i in range(spec.samples)]


def _base_value(base: dict, table: str, name: str):
    """The value a ``factor`` axis multiplies: the base table's, else the dataclass default."""
    if name in base.get(table, {}):
        return base[table][name]
    return getattr(TABLES[table](), name)


def _fail(source: str, key: str, message: str, cls=ConfigError):
    raise cls(f"{source}: {key}: {message}")


def _field_kind(table: str, name: str) -> str:
    """What values a field takes: ``"real"`` (a float, or float | None), ``"vector"`` (a number or 4 numbers),
    ``"sign"`` (``push.sign``: +1 or -1), ``"int"``, ``"bool"`` or ``"other"`` (a string, a choice)."""
    if table == "push" and name == "sign":
        return "sign"
    hint = typing.get_type_hints(TABLES[table]).get(name)
    args = [a for a in typing.get_args(hint) if a is not type(None)] if typing.get_origin(hint) is not None else []
    if hint is float or (typing.get_origin(hint) is not typing.Literal and args == [float]):
        return "real"
    return {tuple: "vector", int: "int", bool: "bool"}.get(hint, "other")


def _check_axis_key(source: str, key: str) -> str:
    """Check an axis's key (``"table.field"`` of a known table and field); return the field's kind
    (:func:`_field_kind`)."""
    table, _, name = key.partition(".")
    if table not in TABLES or not name:
        _fail(source, f'[sweep.axes] "{key}"', f"an axis is \"table.field\" with a table of {list(TABLES)}")
    known = [f for f in TABLES[table].__dataclass_fields__ if f != "check_sign"]
    if table == "push":
        known.append("sign")
    if name not in known:
        _fail(source, f'[sweep.axes] "{key}"', f"unknown field {name!r} of [{table}]; known: {known}")
    return _field_kind(table, name)


def _number_pair(source: str, key: str, how: str, pair) -> tuple[float, float]:
    ok = (isinstance(pair, list) and len(pair) == 2
          and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in pair))
    if not ok or pair[0] > pair[1]:
        _fail(source, f'[sweep.axes] "{key}"',
              f"{how} = {_short(pair)} must be two finite numbers [low, high], low <= high")
    lo, hi = float(pair[0]), float(pair[1])
    if how in ("loguniform", "factor") and lo <= 0:
        _fail(source, f'[sweep.axes] "{key}"', f"{how} = {_short(pair)} needs low > 0", ParameterError)
    if how == "uniform" and not math.isfinite(hi - lo):
        _fail(source, f'[sweep.axes] "{key}"', f"uniform = {_short(pair)}: high - low overflows a float",
              ParameterError)
    return lo, hi


def _check_values(source: str, key: str, kind: str, values: list) -> None:
    """The values of a list axis make one column: a vector field's are all numbers or all lists of one length."""
    if kind != "vector":
        return
    shapes = {len(v) if isinstance(v, list) else None for v in values}
    if len(shapes) > 1:
        _fail(source, f'[sweep.axes] "{key}"',
              f"{_short(values)} mixes numbers and lists (or lists of other lengths): give every value as one "
              f"number (the same for the four joints) or every value as a list of 4 numbers")


def _grid_values(source: str, key: str, kind: str, value) -> list:
    if isinstance(value, list):
        if not value:
            _fail(source, f'[sweep.axes] "{key}"', "an empty list of values")
        _check_values(source, key, kind, value)
        return _plain(value)
    if isinstance(value, dict) and set(value) == {"start", "stop", "num"}:
        start, stop, num = value["start"], value["stop"], value["num"]
        if not (isinstance(num, int) and not isinstance(num, bool) and 1 <= num <= MAX_POINTS):
            _fail(source, f'[sweep.axes] "{key}"', f"num = {_short(num)} must be an integer in 1..{MAX_POINTS}")
        for end in (start, stop):
            if not (isinstance(end, (int, float)) and not isinstance(end, bool) and math.isfinite(end)):
                _fail(source, f'[sweep.axes] "{key}"',
                      f"start, stop = {_short(start)}, {_short(stop)} must be finite numbers")
        if kind not in ("real", "vector"):
            _fail(source, f'[sweep.axes] "{key}"', f"{{start, stop, num}} makes real numbers, but {key} is "
                  f"{_KIND_NAMES[kind]}: give a list of values")
        if not math.isfinite(float(stop) - float(start)):
            _fail(source, f'[sweep.axes] "{key}"', f"start, stop = {start!r}, {stop!r}: stop - start overflows a float",
                  ParameterError)
        return [float(v) for v in np.linspace(start, stop, num)]
    _fail(source, f'[sweep.axes] "{key}"',
          f"{_short(value)}: a grid axis is a list of values or {{start = a, stop = b, num = n}}")


#: What the messages call each kind of field (``_field_kind``).
_KIND_NAMES = {"real": "a real number", "vector": "a number or 4 numbers", "sign": "+1 or -1 (the push's sign)",
               "int": "an integer", "bool": "true or false", "other": "a string or a choice"}


def _random_axis(source: str, key: str, kind: str, value, base: dict):
    if isinstance(value, list):
        if not value:
            _fail(source, f'[sweep.axes] "{key}"', "an empty list to choose from")
        _check_values(source, key, kind, value)
        return _plain(value)
    if isinstance(value, dict) and len(value) == 1 and next(iter(value)) in DISTRIBUTIONS:
        how, pair = next(iter(value.items()))
        real = kind == "real" or (kind == "vector" and how != "factor")
        if not real:
            what = "multiplies a real-valued field" if how == "factor" else "draws real numbers"
            _fail(source, f'[sweep.axes] "{key}"', f"{{{how} = ...}} {what}, but {key} is {_KIND_NAMES[kind]}: "
                  f"give a list to choose from" + (" ([1, -1])" if kind == "sign" else ""))
        lo, hi = _number_pair(source, key, how, pair)
        if how == "factor":
            table, name = key.split(".", 1)
            b = _base_value(base, table, name)
            if not (is_real(b) and math.isfinite(float(b)) and float(b) != 0.0):
                _fail(source, f'[sweep.axes] "{key}"', f"{{factor = ...}} multiplies the base value, which is "
                      f"{_short(b)}: set {name} in [{table}] or use {{uniform = [a, b]}}")
            if not (math.isfinite(float(b) * hi) and math.isfinite(float(b) * lo)):
                _fail(source, f'[sweep.axes] "{key}"', f"factor = {_short(pair)} times the base value {b!r} "
                      f"overflows a float", ParameterError)
        return {how: [lo, hi]}
    _fail(source, f'[sweep.axes] "{key}"', f"{_short(value)}: a random axis is a list to choose from or one of "
          f"{{uniform = [a, b]}}, {{loguniform = [a, b]}}, {{factor = [a, b]}} (the base value times a factor)")


#: Integers a spec may hold: what a 64-bit integer (a Parquet column, numpy) takes.
_INT_LIMIT = 2**63 - 1


def _check_numbers(source: str, data, path: tuple = ()) -> None:
    """Refuse an integer that overflows 64 bits anywhere in the document (a 400-digit ``torque``), naming its key,
    before anything converts it to a float (which raises OverflowError) or a column."""
    if isinstance(data, dict):
        for key, value in data.items():
            _check_numbers(source, value, (*path, str(key)) if len(path) < 3 else path)
    elif isinstance(data, list):
        for value in data:
            _check_numbers(source, value, path)
    elif isinstance(data, int) and not isinstance(data, bool) and abs(data) > _INT_LIMIT:
        _fail(source, _key_name(path), f"{_short(data)} overflows: integers in a sweep spec are at most "
              f"2**63 - 1 = {_INT_LIMIT:.3g} in magnitude", ParameterError)


def _key_name(path: tuple) -> str:
    """A key of the document as the messages name it: `steps`, [push] torque, [sweep] seed, [sweep.axes] "a.b"."""
    if len(path) == 1:
        return f"`{path[0]}`"
    if path[:2] == ("sweep", "axes") and len(path) > 2:
        return f'[sweep.axes] "{path[2]}"'
    return f"[{path[0]}] {path[1]}"


def _int(source: str, key: str, value, lo: int, hi: int) -> int:
    if not isinstance(value, int) or isinstance(value, bool):
        _fail(source, key, f"{value!r} must be an integer")
    if not lo <= value <= hi:
        _fail(source, key, f"{value} must be in {lo}..{hi}", ParameterError)
    return value


def parse_spec(data: dict, source: str = "spec", text: str = "") -> SweepSpec:
    """Check a sweep spec (a parsed TOML document) whole: keys, types, and every point's values in range.

    Parameters
    ----------
    data : dict
        The document: ``steps``, the walk config's tables (the base) and ``[sweep]``.
    source : str, optional
        What the messages call it (the file name).
    text : str, optional
        The file's text, kept with the results.

    Returns
    -------
    SweepSpec
        The spec, its points made and checked.

    Raises
    ------
    ConfigError
        An unknown table or key, a value of the wrong type or shape; one line naming the key.
    ParameterError
        A value out of its range (at the base or at some point, which the message names).

    Examples
    --------
    >>> spec = parse_spec({"steps": 12, "gains": {"F0": 1500.0},
    ...                    "sweep": {"axes": {"push.torque": [100.0, 200.0], "options.pinned": [True, False]}}})
    >>> len(spec), spec.points()[1]
    (4, {'push.torque': 100.0, 'options.pinned': False})
    >>> parse_spec({"sweep": {"axes": {"push.torqe": [1.0]}}})
    Traceback (most recent call last):
    ...
    workbench.core.errors.ConfigError: spec: [sweep.axes] "push.torqe": unknown field 'torqe' of [push]; known: [...]
    """
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: a sweep spec is a TOML document, got {type(data).__name__}")
    _check_numbers(source, data)
    unknown = sorted(set(data) - set(TABLES) - {"steps", "sweep"})
    if unknown:
        _fail(source, f"key(s) {unknown}", f"unknown; known: steps, sweep, {', '.join(TABLES)}")
    steps = _int(source, "`steps`", data.get("steps", 120), 1, MAX_STEPS)
    base = {}
    for name in TABLES:
        if name in data:
            if not isinstance(data[name], dict):
                _fail(source, f"`{name}`", f"must be a table ([{name}]), got {data[name]!r}")
            build_table(name, data[name], f"{source}: [{name}]")
            base[name] = _plain(data[name])
    sweep = data.get("sweep")
    if not isinstance(sweep, dict):
        _fail(source, "[sweep]", "missing: a sweep spec needs a [sweep] table with [sweep.axes]")
    unknown = sorted(set(sweep) - _SWEEP_KEYS - _RUN_KEYS)
    if unknown:
        _fail(source, f"[sweep] key(s) {unknown}", f"unknown; known: {sorted(_SWEEP_KEYS | _RUN_KEYS)}")
    kind = sweep.get("kind", "grid")
    if not isinstance(kind, str) or kind not in KINDS:
        _fail(source, "[sweep] kind", f"{_short(kind)} must be one of {list(KINDS)}")
    axes_in = sweep.get("axes", {})
    if not isinstance(axes_in, dict):
        _fail(source, "[sweep.axes]", f"must be a table of \"table.field\" = values, got {_short(axes_in)}")
    if not axes_in:
        _fail(source, "[sweep.axes]", f"{'empty' if 'axes' in sweep else 'missing'}: a sweep varies at least one "
              f"field, \"table.field\" = values (e.g. \"push.torque\" = [0.0, 300.0])")
    axes = []
    for key, value in axes_in.items():
        field_kind = _check_axis_key(source, key)
        axes.append((key, _grid_values(source, key, field_kind, value) if kind == "grid"
                     else _random_axis(source, key, field_kind, value, base)))
    if kind == "random":
        samples = _int(source, "[sweep] samples", sweep.get("samples", 0), 1, MAX_POINTS)
        seed = _int(source, "[sweep] seed", sweep.get("seed", 0), 0, 2**63 - 1)
    else:
        for key in ("samples", "seed"):
            if key in sweep:
                _fail(source, f"[sweep] {key}", "is for kind = \"random\" only")
        samples, seed = 0, 0
        n = math.prod(len(v) for _, v in axes)
        if n > MAX_POINTS:
            _fail(source, "[sweep.axes]", f"the grid has {n} points, above MAX_POINTS = {MAX_POINTS}",
                  ParameterError)
    measures = sweep.get("measures", ["walk"])
    if not isinstance(measures, list) or any(m not in MEASURES for m in measures):
        _fail(source, "[sweep] measures", f"{measures!r} must be a list of {list(MEASURES)}")
    series = sweep.get("series", True)
    if not isinstance(series, bool):
        _fail(source, "[sweep] series", f"{series!r} must be true or false")
    spec = SweepSpec(
        steps=steps, base=base, kind=kind, axes=axes, samples=samples, seed=seed,
        measures=tuple(["walk"] + sorted(set(measures) - {"walk"}, key=MEASURES.index)),
        last=_int(source, "[sweep] last", sweep.get("last", 10), 1, MAX_STEPS),
        series=series, floquet_steps=_int(source, "[sweep] floquet_steps", sweep.get("floquet_steps", 120), 1,
                                          MAX_STEPS),
        batch=_int(source, "[sweep] batch", sweep.get("batch", 0), 0, 100_000),
        chunk=_int(source, "[sweep] chunk", sweep.get("chunk", 2000), 1, 1_000_000), source=source, text=text)
    _check_points(spec)
    return spec


def _check_points(spec: SweepSpec) -> None:
    """Build every point's tables once, so a value out of range anywhere is refused before the work.

    Distinct table contents are built once each (a grid repeats them)."""
    import warnings

    seen: set = set()
    with warnings.catch_warnings():  # the sign guideline's warning at every point of a sweep crossing it
        warnings.simplefilter("ignore", UserWarning)
        _build_each(spec, seen)


def _build_each(spec: SweepSpec, seen: set) -> None:
    for k, values in enumerate(spec.points()):
        for name, data in spec.point_tables(values).items():
            key = (name, json.dumps(data, sort_keys=True))
            if key in seen:
                continue
            seen.add(key)
            try:
                build_table(name, data, f"[{name}]")
            except (ConfigError, ParameterError) as err:
                axes = {a: values[a] for a in spec.axis_names if a.startswith(name + ".")}
                raise type(err)(f"{spec.source}: point {k} {axes}: {err}") from None


def load_spec(path: str | Path) -> SweepSpec:
    """Read and check a sweep spec file (TOML).

    Parameters
    ----------
    path : str or pathlib.Path
        The file.

    Returns
    -------
    SweepSpec
        The checked spec.

    Raises
    ------
    ConfigError
        The file cannot be read or parsed, or the spec is malformed (see :func:`parse_spec`).
    ParameterError
        A value out of range.
    """
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        import tomli as tomllib
    path = Path(path)
    try:
        text = path.read_text()
        data = tomllib.loads(text)
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as err:
        raise ConfigError(f"cannot read sweep spec `{path}`: {err}") from None
    return parse_spec(data, source=str(path), text=text)
