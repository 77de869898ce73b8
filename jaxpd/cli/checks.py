"""The argument checks and shared steps of the ``jaxpd`` commands (one module each, e.g.
:mod:`jaxpd.cli.simulate`): settings from the options, integer and finite checks, the memory
estimate, output folders and CSV observations. Each refusal raises
:class:`jaxpd.ParameterError` with one line naming the option."""

from __future__ import annotations

from ..checks import ParameterError, check_finite, check_integer, check_integers


def _settings(args, dim: int | None = None):
    """The :class:`jaxpd.Settings` of the options. ``dim``: the scene's dimension when a scene
    file gives it (else the packing's). A size option of the other dimension is refused:
    ``--rings`` sizes the 2-D packings, ``--shells`` the 3-D ones."""
    from ..model.packing import PACKING_DIMS
    from ..model.params import Settings

    dim = PACKING_DIMS.get(args.packing, 2) if dim is None else dim
    rings, shells = getattr(args, "rings", None), getattr(args, "shells", None)
    if dim == 3 and rings is not None:
        raise ParameterError(
            "--rings sizes the 2-D packings (hex, disordered); a 3-D scene is sized by --shells "
            "(packings fcc, disordered3d) or by its scene file"
        )
    if dim == 2 and shells is not None:
        raise ParameterError("--shells sizes the 3-D packings (fcc, disordered3d); a 2-D scene is sized by --rings")
    defaults = Settings()
    return Settings(
        g_inc=args.g_inc,
        tol=args.tol,
        max_iterations=args.max_iterations,
        capacity=args.capacity,
        rings=getattr(args, "rings_default", defaults.rings) if rings is None else rings,
        shells=defaults.shells if shells is None else shells,
        packing=args.packing,
        dtype=args.dtype,
    ).validate()


def _scene_size(settings) -> str:
    """The size of the packing ``settings`` describe, in words: ``5 rings`` or ``2 shells``."""
    from ..model.packing import PACKING_DIMS

    if PACKING_DIMS[settings.packing] == 3:
        return f"{settings.shells} shell{'' if settings.shells == 1 else 's'}"
    return f"{settings.rings} rings"


def _size_record(settings) -> dict:
    """The size of the packing ``settings`` describe, for a record: ``{"rings": 5}`` or
    ``{"shells": 2}``."""
    from ..model.scene import scene_dim

    return {"shells": settings.shells} if scene_dim(settings) == 3 else {"rings": settings.rings}


def _settings_record(settings) -> dict:
    """The settings that shape the numbers, as ``result.json`` and ``sweep.json`` record them."""
    return {
        "g_inc": settings.g_inc,
        "tol": settings.tol,
        "max_iterations": settings.max_iterations,
        "dtype": settings.dtype,
        "capacity": settings.capacity,
    }


def _integer(args, name: str, minimum: int):
    """``--name`` (attribute ``name`` with ``-`` as ``_``) must be an integer >= ``minimum``."""
    return check_integer(f"--{name}", getattr(args, name.replace("-", "_")), minimum)


def _finite(args, name: str):
    """``--name`` must be a finite number."""
    value = getattr(args, name.replace("-", "_"))
    check_finite(f"--{name}", value)
    return value


def _check_memory(n_cells: int, settings, positions=None, *, workers=None, lanes=None, what=None):
    """Refuse, before anything is built, a scene too large for this machine's memory."""
    import os

    from ..model.neighbours import default_capacity
    from ..model.params import check_memory, most_partners

    capacity = settings.capacity or default_capacity(n_cells)
    if positions is not None:  # crowded scenes get more slots automatically
        capacity = max(capacity, min(most_partners(positions, settings.material.r0), n_cells - 1))
    parallel = lanes or workers or os.cpu_count() or 1
    check_memory(
        n_cells,
        capacity,
        min(parallel, 64),
        what=what or ("the scene" if positions is not None else _size_option(settings)),
    )


def _size_option(settings) -> str:
    """The option that sized the packing ``settings`` describe: ``--rings 5`` or ``--shells 2``."""
    from ..model.packing import PACKING_DIMS

    if PACKING_DIMS[settings.packing] == 3:
        return f"--shells {settings.shells}"
    return f"--rings {settings.rings}"


def _counts(args, **minimums) -> None:
    """Each option named (``sample_seed`` for ``--sample-seed``) that is given must be an integer
    >= its minimum, checked in one call; one left out (``None``) takes its default downstream."""
    given = {attr: getattr(args, attr, None) for attr in minimums}
    check_integers({"--" + a.replace("_", "-"): (v, minimums[a]) for a, v in given.items() if v is not None})


def _layout_check(args):
    """``--workers`` and ``--lanes``, where given, integers >= 1."""
    _counts(args, workers=1, lanes=1)


def _out(path, name="out"):
    from ..io import check_output_dir

    return check_output_dir(path, name)


def _read_csv(path):
    """Observations from a CSV file with a header line ``d,g`` and at least one row of numbers."""
    import warnings

    import numpy as np

    if not path.is_file():
        raise ParameterError(f"--csv {path} is not a readable file")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # an empty file or a ragged row is an error, not a warning
            table = np.genfromtxt(path, delimiter=",", names=True, dtype=float, encoding="utf-8")
        d, observed = np.atleast_1d(table["d"]), np.atleast_1d(table["g"])
    except Exception as exc:
        raise ParameterError(
            f"--csv {path} must be a CSV file with a header line 'd,g' and rows of numbers "
            f"({str(exc).splitlines()[0] if str(exc) else type(exc).__name__})"
        ) from None
    if d.size == 0:
        raise ParameterError(f"--csv {path} holds no observations (a header line 'd,g', then one row per d)")
    if not (np.all(np.isfinite(d)) and np.all(np.isfinite(observed))):
        raise ParameterError(f"--csv {path}: every d and g must be a number (found an empty or non-numeric cell)")
    return observed, d


def _design(args):
    """The study design of ``--design FILE`` (Table 1 without it) and the death fraction ``d``:
    ``--d`` (default 0.5), unless the design fixes or varies ``d``, which a ``--d`` then contradicts."""
    from ..checks import check_fraction
    from ..studies.design import TABLE1
    from ..studies.design_file import load_design

    design = TABLE1 if getattr(args, "design", None) is None else load_design(args.design)
    fixed = design.fixed_values()
    if args.d is not None and ("d" in design.names or "d" in fixed):
        how = "varies" if "d" in design.names else "fixes"
        raise ParameterError(f"--d {args.d}: the design file {args.design} {how} d; leave --d out")
    return design, check_fraction(fixed.get("d", 0.5 if args.d is None else args.d))


def _study_scene(args):
    """The settings and the scene file of a study's options: ``(settings, scene)``, the scene a
    :class:`jaxpd.studies.study_scene.StudyScene` of ``--scene FILE`` (``None`` without it). A scene
    gives the positions itself, so ``--packing``, ``--rings`` and ``--shells`` are refused beside it."""
    from ..studies.study_scene import load_study_scene

    if args.scene is None:
        if args.scene_dying:
            raise ParameterError("--scene-dying keeps the dying cells of a scene file: give --scene FILE with it")
        return _settings(args), None
    given = {"--packing": args.packing != "hex", "--rings": args.rings is not None, "--shells": args.shells is not None}
    for flag in (flag for flag, on in given.items() if on):
        raise ParameterError(f"--scene gives the positions itself; leave out {flag} with it")
    scene = load_study_scene(args.scene, args.scene_dying)
    return _settings(args, scene.dim), scene


def _scene_d(scene, given, d, design=None):
    """The death fraction of a study: ``d`` (from ``--d`` or the design), or with ``--scene-dying``
    the scene file's own fraction, where ``given`` (the ``--d`` given, ``None`` if left out) must be
    that fraction and the design (``--design FILE``) must neither vary nor fix ``d``."""
    if scene is None or not scene.keep_dying:
        return d
    if design is not None and ("d" in design.names or "d" in design.fixed_values()):
        raise ParameterError(
            f"--scene-dying keeps the dying cells of {scene.name} (d = {scene.d:.6g}) for every seed, but the "
            "design file sets d; leave d out of the design, or --scene-dying out"
        )
    return scene.check_d(given, "--d")


def _study_size(settings, scene=None) -> str:
    """The scene of a study in words: ``5 rings``, ``2 shells`` or ``the scene FILE (N cells)``."""
    return _scene_size(settings) if scene is None else f"the scene {scene.name} ({scene.n_cells} cells)"


def _check_study_memory(settings, scene=None, **layout) -> None:
    """:func:`_check_memory` of a study's every job: on the packing ``settings`` describe or on the scene."""
    from ..model.scene import scene_cells

    if scene is None:
        return _check_memory(scene_cells(settings), settings, **layout)
    _check_memory(scene.n_cells, settings, scene.positions, what=f"scene file {scene.name}", **layout)
