"""``jaxpd simulate``: one simulation; prints ``g`` and writes ``result.json`` and ``population.png``.
Every option is checked before any work (:func:`jaxpd.simulate` does the simulation)."""

from __future__ import annotations

import time
from pathlib import Path

from .checks import _check_memory, _out, _scene_size, _settings, _settings_record
from .options import point_args, settings_args

__all__ = ["HELP", "add_arguments", "cmd_simulate"]

HELP = "one simulation: prints g and writes result.json, population.png"


def add_arguments(p) -> None:
    """The options of ``jaxpd simulate``: the parameters and seed, a scene file, the folder, the settings."""
    point_args(p)
    p.add_argument(
        "--scene",
        type=Path,
        default=None,
        help=".npz with positions (N×2 or N×3, μm), omega, dying and optionally radius (each cell's radius "
        "over r0 = 5 μm; without it every cell has r0), as jaxpd scene writes it (replaces packing and seed)",
    )
    p.add_argument(
        "--scene-seed",
        type=int,
        default=None,
        metavar="S",
        help="with --scene: draw ω and the death order of seed S over the scene's cells, the dying cells from "
        "--d, as a study on this scene (--scene) does for its seed S (default: the file's own ω and dying cells, "
        "--seed unused)",
    )
    p.add_argument(
        "--scene-dying",
        action="store_true",
        help="with --scene-seed: keep the file's dying cells, as a study's --scene-dying does (--d must then be "
        "the file's fraction; default: drawn from --d)",
    )
    p.add_argument("--out", type=Path, default=Path("out"), help="output folder (default ./out)")
    settings_args(p)


def _inputs(args):
    """The checked :class:`jaxpd.Params` and :class:`jaxpd.MaterialParams` of the flags, each field
    the flag of its row in the table of inputs (a value outside its range refused, naming it)."""
    from ..model.inputs import check_inputs, rows_entering
    from ..model.mechanisms import MECHANISMS
    from ..model.params import MaterialParams, Params, validate_material, validate_params

    params = validate_params(Params(**{r.name: getattr(args, r.name) for r in rows_entering("Params")}))
    material = MaterialParams(**{r.name: getattr(args, r.name) for r in rows_entering("MaterialParams")})
    check_inputs({name: getattr(args, name) for name in MECHANISMS})
    return params, validate_material(material)


def _mechanisms(args, noise, settings, positions):
    """The seed's ``noise`` with the mechanisms of the flags (``--alpha-spread``, ...) applied
    (:func:`jaxpd.model.mechanisms.with_mechanisms`; all neutral: the noise as drawn)."""
    import numpy as np

    from ..model.mechanisms import MECHANISMS, active, with_mechanisms
    from ..model.scene import shared_positions

    values = {name: np.array([getattr(args, name)]) for name in MECHANISMS}
    if not active(values):
        return noise
    where = positions if positions is not None or noise.positions is not None else shared_positions(settings)
    return with_mechanisms(noise.select(np.newaxis), values, where, settings.material.r0).select(0)


def _scene(args):
    """The checked settings, positions (``None``: the packing's), noise and death fraction of the
    simulation: from ``--scene FILE``, or drawn from the packing with ``--seed`` and ``--d``."""
    import numpy as np

    from ..checks import ParameterError
    from ..model.scene import draw_noise, load_scene, scene_cells

    if args.scene is None:
        if args.scene_seed is not None or args.scene_dying:
            raise ParameterError("--scene-seed and --scene-dying draw over a scene file's cells: give --scene FILE")
        settings = _settings(args)
        _check_memory(scene_cells(settings), settings)
        noise = draw_noise(args.seed, scene_cells(settings), args.d, settings.packing, settings.material.r0)
        return settings, None, noise, args.d
    if args.packing != "hex":
        raise ParameterError("--scene gives the positions itself; leave out --packing with it")
    if args.shells is not None:
        raise ParameterError("--scene gives the positions itself; leave out --shells with it")
    positions, noise = load_scene(args.scene)
    settings = _settings(args, positions.shape[-1])
    if args.scene_seed is not None:
        return settings, positions, *_scene_seed(args, positions, noise)
    if args.scene_dying:
        raise ParameterError(
            "--scene-dying keeps the file's dying cells for the seed of --scene-seed; give --scene-seed S"
        )
    return settings, positions, noise, float(np.mean(noise.dying))


def _scene_seed(args, positions, noise):
    """The noise of seed ``--scene-seed`` over the scene file's cells and its death fraction, as a
    study on the scene draws it (:func:`jaxpd.studies.study_scene.scene_seed_noise`)."""
    from ..checks import check_integer
    from ..solve.batch import noises_for_seeds
    from ..studies.study_scene import StudyScene, scene_seed_noise

    check_integer("--scene-seed", args.scene_seed, 0)
    d = StudyScene(positions, noise, args.scene_dying, str(args.scene)).check_d(args.d, "--d")
    drawn = noises_for_seeds([args.scene_seed], len(positions), d)
    return scene_seed_noise(noise, drawn, args.scene_dying).select(0), d


def _record(args, result, noise, settings, d: float, seconds: float) -> dict:
    """``result.json``: ``g``, its status, the inputs, the scene, the solver's counts, the settings."""
    import numpy as np

    from ..model.inputs import model_inputs
    from ..model.status import Status

    status = Status.of(result.status)
    if args.scene:
        scene = str(args.scene)
    elif settings.packing == "hex":
        scene = f"hexagonal lattice, rings={settings.rings}"
    else:
        scene = f"{settings.packing} packing, {_scene_size(settings)}"
    return {
        "g": float(result.g),
        "status": status.name.lower(),
        "message": status.message,
        "params": {**{n: getattr(args, n) for n in model_inputs()}, "d": d},
        "seed": args.scene_seed if args.scene else args.seed,
        "scene": scene,
        "dimension": int(np.shape(result.positions)[-1]),
        "n_cells": len(noise.omega),
        "cell_radii": "r0" if noise.radius is None else "the scene's own (its radius array, over r0)",
        "n_dying": int(np.sum(noise.dying)),
        "n_survivors": int(np.sum(result.alive)),
        "load_steps": int(result.load_steps),
        "relaxations": int(result.relaxations),
        "dr_iterations": int(result.dr_iterations),
        "residual": float(result.residual),
        "F": np.asarray(result.F),
        "J": float(result.J),
        "fit_residual": float(result.fit_residual),
        "connectivity": float(result.connectivity),
        "reference_connectivity": float(result.reference_connectivity),
        "max_neighbours": int(result.max_neighbours),
        "settings": _settings_record(settings),
        "seconds": seconds,
    }


def cmd_simulate(args) -> int:
    """``jaxpd simulate``: 0 when the simulation converged, 3 when its ``g`` is undefined."""
    import numpy as np

    from ..figures.plots import plot_population
    from ..io import write_json
    from ..model.status import Status
    from ..solve.driver import simulate

    params, material = _inputs(args)  # refused before the scene is drawn or read
    settings, positions, noise, d = _scene(args)
    noise = _mechanisms(args, noise, settings, positions)
    n_cells = len(noise.omega)
    if positions is not None:
        _check_memory(n_cells, settings, positions, what=f"scene file {args.scene}")
    _out(args.out)
    out = args.out
    t0 = time.perf_counter()
    result = simulate(params, noise, settings, positions, material)
    record = _record(args, result, noise, settings, d, time.perf_counter() - t0)
    write_json(out / "result.json", record)
    title = f"δ={args.delta}, α={args.alpha}, β={args.beta}, d={d:.2f}"
    plot_population(result, noise.dying, out / "population.png", title=title)
    status, g = Status.of(result.status), record["g"]
    g_text = f"{g:.6f}" if np.isfinite(g) else "undefined (NaN)"
    print(f"g = {g_text}   status: {status.name.lower()} ({status.message})")
    print(
        f"{n_cells} cells, {record['n_survivors']} survivors, {record['load_steps']} load steps, "
        f"{record['dr_iterations']} relaxation iterations, {record['seconds']:.2f} s"
    )
    print(f"wrote {out / 'result.json'} and {out / 'population.png'}")
    return 0 if status.ok else 3
