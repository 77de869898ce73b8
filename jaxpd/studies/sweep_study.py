"""The study behind a sweep (:mod:`jaxpd.studies.sweeps`): its arguments checked before any work,
the design and samples of its points, and the folder of its cache.

A sweep is one or more panels (:class:`SweepArgs`: an input on the x-axis, one curve per value of
another, the rest fixed); all the panels of one sweep run as one study
(:func:`jaxpd.studies.runner.run_study`), every distinct point once. Every swept input,
the death fraction ``d`` included, is a column of the study's :class:`jaxpd.studies.design.Design`,
so a sweep of ``d`` is one study over all ``d`` (each seed's dying cells taken from its one death
order: the dying sets are nested along ``d``, common random numbers). Each study lives in a
folder under the cache named by a hash of its arguments and of the physics code
(:func:`study_dir`), so a rerun reads every chunk from disk and a changed argument computes
afresh in a new folder.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ..checks import ParameterError
from .design import ALLOWED, DEFAULT_VALUES, MODEL_INPUTS, TABLE1, Design, check_outputs
from .fingerprint import fingerprint
from .outputs import OUTPUTS
from .runner import LARGE_CHUNK, RunOptions, run_study

__all__ = [
    "SweepArgs",
    "check_value",
    "check_panel",
    "check_sweep",
    "check_seeds",
    "study_design",
    "study_dir",
    "cached_study",
]

_LABELS = ("x", "x_values", "curves", "curve_values", "output", "fixed")
"""How the refusals name the arguments of a sweep (the command line passes its options')."""


class SweepArgs(NamedTuple):
    """One panel of a sweep, checked: the input ``x`` at ``x_values``, one curve per value of
    ``curves`` (``curve_values``; ``curves=None``: one curve, value ``None``), the other inputs at
    ``fixed`` (a dict; an input neither swept nor fixed keeps its default)."""

    x: str
    x_values: np.ndarray
    curves: str | None
    curve_values: tuple
    fixed: dict


# --------------------------------------------------------------------------- checks


def _name(label: str, name, other: str | None = None) -> str:
    if name not in MODEL_INPUTS:
        raise ParameterError(f"{label}: unknown input {name!r}; the inputs are {', '.join(MODEL_INPUTS)}")
    if other is not None and name == other:
        raise ParameterError(f"{label}: {name} is already on the x-axis; draw curves of another input")
    return str(name)


def _points(label: str, name: str, values, least: int) -> np.ndarray:
    """``values`` of input ``name``: finite numbers, distinct, at least ``least``, inside the range
    the model allows ``name`` (:data:`jaxpd.studies.design.ALLOWED`)."""
    try:
        a = np.asarray(values, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ParameterError(f"{label}: the values of {name} must be numbers, got {values!r}") from None
    if a.size < least or not np.all(np.isfinite(a)):
        raise ParameterError(
            f"{label}: {name} needs at least {least} finite value{'s' if least > 1 else ''}, got {values!r}"
        )
    if len(np.unique(a)) != len(a):
        raise ParameterError(f"{label}: each value of {name} may appear once, got {a.tolist()}")
    for v in a:
        check_value(label, name, v)
    return a


def _outputs(label: str, output) -> tuple:
    outputs = (output,) if isinstance(output, str) else tuple(output)
    if not outputs:
        raise ParameterError(f"{label}: name at least one output; the outputs are {', '.join(OUTPUTS)}")
    try:
        return check_outputs(outputs)
    except ParameterError as exc:
        raise ParameterError(f"{label}: {str(exc).removeprefix('outputs: ')}") from None


def _fixed(label: str, fixed, x: str, curves: str | None) -> dict:
    fixed = dict(fixed or {})
    for name in (x, curves):
        if name is not None and name in fixed:
            raise ParameterError(
                f"{label}: {name} is swept, so it cannot also be fixed; leave it out of the fixed values"
            )
    for name, value in fixed.items():
        _name(label, name)
        fixed[name] = check_value(label, name, value)
    return fixed


def check_value(label: str, name: str, value) -> float:
    """``value`` of the model input ``name`` as a float, or :class:`jaxpd.ParameterError` naming
    ``label`` and the range the model allows (:data:`jaxpd.studies.design.ALLOWED`)."""
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{label}: {name} must be a number, got {value!r}") from None
    lo, hi, lo_in, hi_in, what = ALLOWED[name]
    if not ((value > lo or (lo_in and value == lo)) and (value < hi or (hi_in and value == hi))):  # NaN too
        interval = f"{'[' if lo_in else '('}{lo:g}, {hi:g}{']' if hi_in else ')'}"
        raise ParameterError(f"{label}: {name} ({what}) must lie in {interval}, got {value:g}")
    return value


def check_panel(x, x_values, curves=None, curve_values=None, fixed=None, labels=_LABELS) -> SweepArgs:
    """One panel's arguments checked before any work, or :class:`jaxpd.ParameterError` naming
    the argument (as ``labels`` call them) and the allowed range or names."""
    lx, lxv, lc, lcv, _, lf = labels
    x = _name(lx, x)
    x_values = _points(lxv, x, x_values, 2)
    if curves is None:
        if curve_values is not None:
            raise ParameterError(f"{lcv}: curve values need {lc}, the input they are values of")
        curve_values = (None,)
    else:
        curves = _name(lc, curves, x)
        if curve_values is None:
            raise ParameterError(f"{lc}: give the values of {curves} ({lcv}), one curve each")
        curve_values = tuple(float(v) for v in _points(lcv, curves, curve_values, 1))
    return SweepArgs(x, x_values, curves, curve_values, _fixed(lf, fixed, x, curves))


def check_sweep(x, x_values, curves=None, curve_values=None, output="g", fixed=None, labels=_LABELS):
    """Every argument of a sweep checked before any work: its panel (:class:`SweepArgs`) and its
    outputs, or :class:`jaxpd.ParameterError` naming the argument (as ``labels`` call them)."""
    return check_panel(x, x_values, curves, curve_values, fixed, labels), _outputs(labels[4], output)


def check_seeds(seeds) -> np.ndarray:
    """``seeds`` as an array: a count ``R`` gives seeds ``0 … R−1``; a list, distinct integers >= 0."""
    if isinstance(seeds, (int, np.integer)) and not isinstance(seeds, bool):
        if seeds < 1:
            raise ParameterError(f"seeds must be >= 1 (a count) or a list of seeds, got {seeds}")
        return np.arange(int(seeds))
    s = np.asarray(seeds)
    if s.ndim != 1 or s.size == 0 or not np.issubdtype(s.dtype, np.integer) or np.any(s < 0):
        raise ParameterError(f"seeds must be a count >= 1 or a non-empty list of integers >= 0, got {seeds!r}")
    if len(np.unique(s)) != len(s):
        raise ParameterError(f"seeds must be distinct, got {seeds!r}")
    return s.astype(np.int64)


# --------------------------------------------------------------------------- the study's design


def _points_of(panel: SweepArgs) -> list[dict]:
    """The inputs of every point of ``panel`` that it names (``x``, the curves' input, the fixed
    ones), curve-major: point ``i len(x_values) + j`` is curve value ``i`` at ``x_values[j]``."""
    curve = (lambda cv: {}) if panel.curves is None else (lambda cv: {panel.curves: cv})
    return [{panel.x: float(xv), **curve(cv), **panel.fixed} for cv in panel.curve_values for xv in panel.x_values]


def study_design(panels, outputs, d: float) -> tuple[Design, np.ndarray, list]:
    """The one study of all ``panels`` (:class:`SweepArgs`): its design, whose columns are the
    inputs that take two values or more over the points (``x`` first, then the curves' input, in
    the order the panels name them; those with one value are fixed, as a design's bounds need two
    ends), its samples, every distinct point once in the order first met, and per panel the
    sample of each of its points.
    An input one panel names and another does not takes its default there (``d``: ``d``)."""
    points = [_points_of(p) for p in panels]
    named = list(dict.fromkeys(k for each in points for point in each for k in point))
    default = {**DEFAULT_VALUES, "d": float(d)}
    full = [[tuple(point.get(k, default[k]) for k in named) for point in each] for each in points]
    distinct = list(dict.fromkeys(row for each in full for row in each))
    where = {row: i for i, row in enumerate(distinct)}
    table = np.asarray(distinct, dtype=float).reshape(len(distinct), len(named))
    varied = [i for i, k in enumerate(named) if len(np.unique(table[:, i])) > 1]
    fixed = tuple((k, float(table[0, i])) for i, k in enumerate(named) if i not in varied)
    bounds = tuple((float(table[:, i].min()), float(table[:, i].max())) for i in varied)
    design = Design(
        names=tuple(named[i] for i in varied), bounds=bounds, outputs=tuple(outputs), fixed=fixed, dummy=False
    )
    return design, table[:, varied], [np.asarray([where[row] for row in each]) for each in full]


# --------------------------------------------------------------------------- the cache


def study_dir(cache, tag, samples, seeds, d, settings, chunk_size, lanes=None, design=None, scene=None):
    """The folder under ``cache`` of a sweep's study: ``tag`` and the first 12 hex digits of its
    fingerprint (:func:`jaxpd.studies.fingerprint.fingerprint`: the samples, seeds, ``d``,
    settings, chunk size, ``lanes``, since the queue layout's numbers depend on its width,
    ``design`` and the key of a scene file where one is given); ``None`` without a cache."""
    if cache is None:
        return None
    parts = (
        tag,
        np.round(np.asarray(samples, np.float64), 12),
        np.asarray(seeds, np.int64),
        float(d),
        settings,
        int(chunk_size),
    )
    parts += () if lanes is None else (int(lanes),)
    parts += () if design is None else (design.key(),)
    parts += () if scene is None else (scene.key(),)
    return Path(cache) / f"{tag}-{fingerprint(*parts)[:12]}"


def cached_study(
    samples,
    seeds,
    d,
    settings,
    cache,
    tag,
    options: RunOptions = RunOptions(progress=False),
    *,
    design=None,
    scene=None,
):
    """:func:`jaxpd.studies.runner.run_study` in the folder :func:`study_dir` names under ``cache``
    (``cache=None``: nothing on disk), run as ``options`` says (chunk size default
    :data:`jaxpd.studies.runner.LARGE_CHUNK`; the folder's name holds the chunk size and the
    lanes); ``design`` names the columns of ``samples`` (default Table 1's); an executor (a Dask
    client) computes its chunks on a cluster (the folder is the same: the numbers are); ``scene``
    (a :class:`jaxpd.studies.study_scene.StudyScene`): every seed on a scene file's cells."""
    options = dataclasses.replace(options, chunk_size=options.chunk_size or LARGE_CHUNK)
    out = study_dir(cache, tag, samples, seeds, d, settings, options.chunk_size, options.lanes, design, scene)
    design = TABLE1 if design is None else design
    return run_study(samples, seeds, d, settings, out, options=options, design=design, scene=scene)
