"""``jaxpd animate``: one simulation recording its relaxed states (``Result.frames``), drawn as a GIF
and a before/after picture (:func:`jaxpd.figures.animation.animate`); nothing is re-run."""

from __future__ import annotations

from .checks import _check_memory, _finite, _integer, _out, _settings
from .options import folder_args, point_args

__all__ = ["HELP", "DESCRIPTION", "add_arguments", "cmd_animate"]

HELP = "a GIF of one death process and a before/after picture"
DESCRIPTION = "One simulation recording its relaxed states (Result.frames); nothing is re-run."


def add_arguments(p) -> None:
    """The options of ``jaxpd animate``: the parameters and seed, the GIF's frames, the folders, the settings."""
    point_args(p, material=False)  # the animation runs the default material
    p.add_argument(
        "--frames", type=int, default=24, help="frames of the GIF (default 24; fewer if fewer were recorded)"
    )
    p.add_argument("--frame-every", type=int, default=1, help="record every k-th death load step (default 1)")
    p.add_argument("--fps", type=float, default=6.0, help="GIF frames per second (default 6)")
    p.add_argument(
        "--still", type=int, default=None, help="GIF frame saved as animation_frame.png (default the middle)"
    )
    folder_args(p, "out/animate", "", "the GIF and PNGs")


def cmd_animate(args) -> int:
    """``jaxpd animate``: 0 when the simulation converged, 3 when its ``g`` is undefined."""
    import numpy as np

    from ..checks import ParameterError
    from ..figures.animation import animate
    from ..io import write_json
    from ..model.params import Params, validate_params
    from ..model.scene import draw_noise, scene_cells
    from ..model.status import Status

    settings = _settings(args)
    validate_params(Params(args.delta, args.alpha, args.beta))
    _integer(args, "frames", 2)
    _integer(args, "frame-every", 1)
    if not (_finite(args, "fps") > 0):
        raise ParameterError(f"--fps must be > 0, got {args.fps}")
    if args.still is not None and not -args.frames <= args.still < args.frames:
        raise ParameterError(
            f"--still must index one of the at most {args.frames} GIF frames "
            f"(-{args.frames} … {args.frames - 1}), got {args.still}"
        )
    _check_memory(scene_cells(settings), settings, workers=1)
    noise = draw_noise(args.seed, scene_cells(settings), args.d, settings.packing, settings.material.r0)
    figures = _out(args.figures, "figures") if args.figures else args.out
    _out(args.out)
    a = animate(
        Params(args.delta, args.alpha, args.beta),
        noise,
        settings,
        figures,
        n_frames=args.frames,
        fps=args.fps,
        frame_every=args.frame_every,
        still=args.still,
    )
    status = Status.of(a.result.status)
    g = float(a.result.g)
    write_json(
        args.out / "animation.json",
        {
            "g": g,
            "status": status.name.lower(),
            "params": {"delta": args.delta, "alpha": args.alpha, "beta": args.beta, "d": args.d},
            "seed": args.seed,
            "rings": settings.rings,
            "n_cells": len(noise.omega),
            "n_frames": a.n_frames,
            "frame_load_steps": a.load_steps,
            "load_steps": int(a.result.load_steps),
            "files": [str(a.gif), str(a.snapshot), str(a.frame)],
        },
    )
    g_text = f"{g:.6f}" if np.isfinite(g) else "undefined (NaN)"
    print(
        f"g = {g_text}   status: {status.name.lower()};  {a.n_frames} frames over {int(a.result.load_steps)} load steps"
    )
    print(f"wrote {a.gif}, {a.snapshot}, {a.frame}, {args.out / 'animation.json'}")
    return 0 if status.ok else 3
