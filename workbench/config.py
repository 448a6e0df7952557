"""Walk configurations (TOML files with ``steps`` and the tables plant, model, gait, gains, push, options,
controller) and the ``workbench simulate`` command that runs one."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from typing import Any

from .control import ROBUST_GAINS, TORSO_ACCELERATIONS, ControllerOptions, SurfaceGains
from .options import PushParams, SimOptions
from .params import BipedParams, GaitParams
from .simulate import simulate

__all__ = ["load_config", "add_cli"]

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
    from .errors import ConfigError
    from .params import from_dict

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
    from .errors import ConfigError, ParameterError
    from .validate import check_type, validate_steps

    steps = data.get("steps", 120)
    try:
        check_type("steps", steps, int)
    except ParameterError as err:
        raise ConfigError(f"{path}: {err}") from None
    try:
        return validate_steps(steps)
    except ParameterError as err:
        raise ParameterError(f"{path}: {err}") from None


def add_cli(sub) -> None:
    """Add the ``simulate`` command to the ``workbench`` command line.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        What ``ArgumentParser.add_subparsers()`` returned.
    """
    from .cli import finite_float, positive_int

    p = sub.add_parser("simulate", help="walk the biped and print the summary",
                       description="Walk the biped under the sliding-mode law; write the result into the folder "
                                   "--out: walk.npz (arrays) and walk.json (parameters, status, summary, the arrays' "
                                   "sha256), published together. Exit 0 if the walk completed, 3 if it ended in a "
                                   "failure status, 2 on a usage or input error.")
    p.add_argument("--config", help="TOML file: steps and [plant], [model], [gait], [gains], [push], [options], "
                                    "[controller]")
    p.add_argument("--steps", type=positive_int, help="number of steps (overrides the config; default 120)")
    p.add_argument("--gains", help="gains JSON (SurfaceGains.to_dict format, e.g. from `workbench tune`)")
    p.add_argument("--push", type=finite_float, metavar="NM", help="push the torso with this couple (N m) in step 4")
    p.add_argument("--F0", type=finite_float, help="the controller's disturbance bound F0 (N m)")
    p.add_argument("--pinned", action="store_true", help="continue as if the stance foot were pinned")
    p.add_argument("--robust-gain", choices=ROBUST_GAINS,
                   help="how k is sized from F0 (overrides [controller]; default eq34, the paper's)")
    p.add_argument("--torso-acceleration", choices=TORSO_ACCELERATIONS,
                   help="eq 26's torso acceleration: the model's eq 25 prediction or the plant's measured one "
                        "(overrides [controller]; default model)")
    p.add_argument("--out", default="walk", metavar="DIR",
                   help="output folder, created if missing (default: walk/ -> walk/walk.npz, walk/walk.json)")
    p.set_defaults(func=_run_cli)


#: The files ``workbench simulate`` writes into its --out folder.
SIMULATE_FILES = ("walk.npz", "walk.json")


def _run_cli(args) -> int:
    """Inputs first, then the destination, then the walk; the pair of files is published as one set."""
    from .cli import EXIT_FAILED, EXIT_OK
    from .fileio import check_writable_dir, staged_folder

    cfg = load_config(args.config) if args.config else {"steps": 120}
    if args.steps is not None:
        cfg["steps"] = args.steps
    if args.gains:
        cfg["gains"] = SurfaceGains.load(args.gains)
    if args.F0 is not None:
        cfg["gains"] = replace(cfg.get("gains") or SurfaceGains.paper(), F0=args.F0)
    if args.push is not None:
        cfg["push"] = replace(cfg.get("push") or PushParams.paper(), torque=args.push)
    if args.pinned:
        cfg["options"] = replace(cfg.get("options") or SimOptions(), pinned=True)
    controller = cfg.get("controller") or ControllerOptions()
    if args.robust_gain is not None:
        controller = replace(controller, robust_gain=args.robust_gain)
    if args.torso_acceleration is not None:
        controller = replace(controller, torso_acceleration=args.torso_acceleration)
    created = not Path(args.out).exists()
    out = check_writable_dir(args.out)

    def progress(p):
        if p.done is None or p.done % 10 == 0 or p.done == p.total:
            print(f"  {p}", flush=True)

    try:
        result = simulate(cfg["steps"], cfg.get("gains"), cfg.get("push"), cfg.get("plant"), cfg.get("gait"),
                          cfg.get("model"), cfg.get("options"), progress=progress,
                          robust_gain=controller.robust_gain, torso_acceleration=controller.torso_acceleration)
    except BaseException:
        if created and out.is_dir() and not any(out.iterdir()):
            out.rmdir()  # a refused input (an unreachable gait, ...) leaves no empty destination behind
        raise
    with staged_folder(out, owned=SIMULATE_FILES) as stage:
        result.save(stage / SIMULATE_FILES[0])
    print(json.dumps(result.summary(), indent=2))
    print(f"wrote {out / SIMULATE_FILES[0]} and {out / SIMULATE_FILES[1]}")
    return EXIT_OK if result.success else EXIT_FAILED
