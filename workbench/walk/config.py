"""Walk configurations: TOML files with ``steps`` and the tables plant, model, gait, gains, push, options and
controller, each checked key by key (``workbench simulate --config``, in ``workbench.cli.simulate``, runs one)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from workbench.model.control import ControllerOptions, SurfaceGains
from workbench.model.params import BipedParams, GaitParams
from workbench.walk.options import PushParams, SimOptions

__all__ = ["load_config"]

_CONFIG_SECTIONS = {"plant": BipedParams, "model": BipedParams, "gait": GaitParams, "gains": SurfaceGains,
                    "push": PushParams, "options": SimOptions, "controller": ControllerOptions}


def load_config(path: str | Path) -> dict[str, Any]:
    """Read a TOML walk configuration, checking every key and value before anything is built.

    The file holds a top-level ``steps`` (default 120) and the tables ``[plant]`` and ``[model]`` (``BipedParams``:
    the robot simulated and the controller's estimate of it), ``[gait]`` (``GaitParams``), ``[gains]``
    (``SurfaceGains``), ``[push]`` (``PushParams``), ``[options]`` (``SimOptions``) and ``[controller]``
    (``ControllerOptions``: ``robust_gain`` "eq34" or "coupled", ``torso_acceleration`` "model" or "measured"), each
    holding fields of that dataclass. Unknown tables or keys are an error.

    Parameters
    ----------
    path : str or pathlib.Path
        The TOML file.

    Returns
    -------
    dict
        ``"steps"`` (int) and one dataclass instance per table present, keyed by the table's name.

    Raises
    ------
    ConfigError
        The file cannot be read or parsed, or has an unknown table or key, or a value of the wrong type.
    ParameterError
        A value of the right type out of its range (``steps`` included).

    Examples
    --------
    >>> import pathlib, tempfile
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     path = pathlib.Path(folder, "walk.toml")
    ...     _ = path.write_text("steps = 50\\n[gains]\\nF0 = 1500.0\\n[options]\\npinned = true\\n")
    ...     cfg = load_config(path)
    >>> cfg["steps"], cfg["gains"].F0, cfg["options"].pinned
    (50, 1500.0, True)
    """
    from workbench.core.errors import ConfigError
    from workbench.model.params import from_dict

    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        import tomli as tomllib
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as err:
        raise ConfigError(f"cannot read config `{path}`: {err}") from None
    unknown = sorted(set(data) - set(_CONFIG_SECTIONS) - {"steps"})
    if unknown:
        raise ConfigError(f"unknown key(s) {unknown} in `{path}`; known: steps, {', '.join(_CONFIG_SECTIONS)}")
    cfg: dict[str, Any] = {"steps": _config_steps(data, path)}
    for name, cls in _CONFIG_SECTIONS.items():
        if name in data:
            if not isinstance(data[name], dict):
                raise ConfigError(f"`{name}` in `{path}` must be a table ([{name}]), got {data[name]!r}")
            cfg[name] = from_dict(cls, data[name], where=f"[{name}] of {path}")
    return cfg


def _config_steps(data: dict[str, Any], path: Path) -> int:
    """The config's ``steps`` (default 120): an integer (``true`` or ``2.0`` is a ConfigError) in [1, MAX_STEPS]
    (a ParameterError), checked here so nothing is built or allocated for a walk that cannot run."""
    from workbench.core.errors import ConfigError, ParameterError
    from workbench.core.validate import check_type, validate_steps

    steps = data.get("steps", 120)
    try:
        check_type("steps", steps, int)
    except ParameterError as err:
        raise ConfigError(f"{path}: {err}") from None
    try:
        return validate_steps(steps)
    except ParameterError as err:
        raise ParameterError(f"{path}: {err}") from None
