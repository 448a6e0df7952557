"""``workbench mujoco``: one walk of the sampled law on the MuJoCo physics engine, its summary, files and video."""

from __future__ import annotations

import json
from dataclasses import replace

from workbench.model.control import SurfaceGains
from workbench.walk.options import PushParams

__all__ = ["add_cli"]


def add_cli(sub) -> None:
    """Add the ``mujoco`` command to the ``workbench`` command line.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        What ``ArgumentParser.add_subparsers()`` returned.
    """
    from workbench.cli.common import finite_float, positive_int

    p = sub.add_parser(
        "mujoco", help="walk the biped on the MuJoCo physics engine under the sampled law and print the summary",
        description="Walk the biped on MuJoCo (compliant point-foot contact, friction, optional torque limits) with "
                    "the sliding-mode law evaluated at a fixed rate on the sampled state, its torques held between "
                    "samples (docs/mujoco.md). Needs the mujoco extra: pip install -e '.[mujoco]'. Prints the "
                    "summary of `workbench simulate`; --out writes FILE.npz and FILE.json, --video a GIF. Exit 0 if "
                    "the walk completed, 3 if it ended in a failure status, 2 on a usage or input error.")
    p.add_argument("--steps", type=positive_int, default=120, help="number of steps (default 120)")
    p.add_argument("--gains", help="gains JSON (SurfaceGains.to_dict format, e.g. from `workbench tune`)")
    p.add_argument("--F0", type=finite_float, help="the controller's disturbance bound F0 (N m)")
    p.add_argument("--rate", type=finite_float, default=1000.0, metavar="HZ",
                   help="the control rate (Hz; default 1000)")
    p.add_argument("--timestep", type=finite_float, default=1e-4, metavar="S",
                   help="MuJoCo's longest physics time step (s; default 1e-4)")
    p.add_argument("--torque-max", type=finite_float, metavar="NM",
                   help="clip every torque to +-NM (the motors' ctrlrange; default unlimited)")
    p.add_argument("--push", type=finite_float, metavar="NM",
                   help="push the torso with this couple (N m, + forward), by default the paper's window: 0.02 s "
                        "from 0.10 s into step 4")
    p.add_argument("--push-step", type=positive_int, metavar="K", help="the push's step (default 4)")
    p.add_argument("--push-start", type=finite_float, metavar="S", help="the push's onset into its step (s; 0.10)")
    p.add_argument("--push-duration", type=finite_float, metavar="S", help="how long the push acts (s; 0.02)")
    p.add_argument("--timeconst", type=finite_float, metavar="S",
                   help="the contact's time constant, solref[0] (s; default 0.005: smaller is stiffer)")
    p.add_argument("--dampratio", type=finite_float, help="the contact's damping ratio, solref[1] (default 1)")
    p.add_argument("--friction", type=finite_float, metavar="MU", help="foot-ground friction (default 0.6)")
    p.add_argument("--touchdown-force", type=finite_float, metavar="N",
                   help="the swing foot's normal force that switches the stance (N; default 50)")
    p.add_argument("--noise-q", type=finite_float, metavar="RAD", help="sensor noise on q, standard deviation")
    p.add_argument("--noise-dq", type=finite_float, metavar="RAD_S", help="sensor noise on dq, standard deviation")
    p.add_argument("--seed", type=int, help="the noise's seed (default 0)")
    p.add_argument("--delay", action="store_true", help="apply each sample's torques one sample late")
    p.add_argument("--law-library", metavar="DIR",
                   help="evaluate the law with the C library of `workbench export --out DIR` (built with `make -C DIR "
                        "libbiped.so`) through ctypes, instead of the CasADi Function")
    p.add_argument("--out", metavar="FILE.npz", help="write the walk: FILE.npz (arrays) and FILE.json (summary)")
    p.add_argument("--video", metavar="FILE.gif", help="render the walk offscreen (MUJOCO_GL, default egl) as a GIF")
    p.add_argument("--video-fps", type=finite_float, default=25.0, metavar="FPS",
                   help="the video's frames per second of walk time (default 25)")
    p.add_argument("--study", metavar="DIR",
                   help="instead of one walk, run the MuJoCo study into DIR (results/mujoco: the gain sets against "
                        "the rigid model, the stiffness convergence, the rate study, the push; "
                        "workbench.report.mujoco_study); the walk's flags are not read")
    p.add_argument("--workers", type=positive_int, default=2, help="with --study: processes walking (default 2)")
    p.set_defaults(func=_run_cli)


def _options(args):
    """The loop's options from the flags (each checked by its dataclass: one line naming the flag's field)."""
    from workbench.walk.mujoco.loop import LoopOptions
    from workbench.walk.mujoco.mjcf import ContactParams

    contact = {k: getattr(args, k) for k in ("timeconst", "dampratio", "friction") if getattr(args, k) is not None}
    loop = {k: getattr(args, k) for k in ("touchdown_force", "noise_q", "noise_dq", "seed")
            if getattr(args, k) is not None}
    return LoopOptions(rate=args.rate, timestep=args.timestep, torque_max=args.torque_max, delay=args.delay,
                       contact=ContactParams(**contact), **loop)


def _push(args) -> PushParams | None:
    given = {k: getattr(args, f"push_{k}") for k in ("step", "start", "duration") if getattr(args, f"push_{k}")
             is not None}
    if args.push is None:
        if given:
            from workbench.core.errors import ParameterError

            raise ParameterError(f"--push-{next(iter(given))} needs --push NM (the couple)")
        return None
    return PushParams(torque=args.push, **given)


def _run_cli(args) -> int:
    """Inputs and destinations first (one line, exit 2), then the walk, its files and its summary."""
    from workbench.cli.common import EXIT_FAILED, EXIT_OK
    from workbench.core.fileio import check_writable_file
    from workbench.walk.mujoco import require_mujoco
    from workbench.walk.mujoco.video import GifRecorder

    if args.study:
        return _run_study(args)
    options, push = _options(args), _push(args)
    gains = SurfaceGains.load(args.gains) if args.gains else SurfaceGains.paper()
    if args.F0 is not None:
        gains = replace(gains, F0=args.F0)
    out = check_writable_file(args.out) if args.out else None
    video = None
    if args.video:
        video = GifRecorder(check_writable_file(args.video, "--video"), fps=args.video_fps)
    require_mujoco()  # MUJOCO_GL=egl unless chosen, then the import: one line naming the extra if it is missing
    from workbench.walk.mujoco.loop import MujocoWalk

    walker = MujocoWalk(law_library=args.law_library)
    if video is not None:  # a renderer that cannot open fails here, before the walk
        from workbench.walk.mujoco.video import open_renderer

        open_renderer(walker.mujoco_model(options), 16, 16).close()

    def progress(p):
        if p.done is None or p.done % 10 == 0 or p.done == p.total:
            print(f"  {p}", flush=True)

    try:
        result = walker.walk(args.steps, gains, push, options=options, progress=progress, frames=video)
    finally:
        if video is not None:
            video.close()
    summary = result.summary()
    print(json.dumps(summary, indent=2))
    if summary.get("push_applied") is False:
        print(f"the push never acted: {summary['push_never_acted']}")
    if out is not None:
        npz = result.save(out)
        print(f"wrote {npz} and {npz.with_suffix('.json')}")
    if video is not None:
        print(f"wrote {video.save()} ({len(video.frames)} frames at {video.fps:g} fps)")
    return EXIT_OK if result.success else EXIT_FAILED


def _run_study(args) -> int:
    """``--study DIR``: the study's walks, progress lines on the way, the folder written as one set."""
    from workbench.cli.common import EXIT_OK
    from workbench.core.fileio import check_writable_dir
    from workbench.report.mujoco_study import mujoco_study
    from workbench.walk.mujoco import require_mujoco

    out = check_writable_dir(args.study, "--study")
    require_mujoco()
    summary = mujoco_study(out, progress=lambda p: print(f"  {p}", flush=True), workers=args.workers)
    print(f"wrote {out} ({', '.join(summary['figures'])}, summary.json, README.md) in "
          f"{summary['wall_time_s'] / 60:.1f} min")
    return EXIT_OK
