"""A sweep of any model input: one output (or several) against ``x``, one curve per value of
another input, the rest fixed, through :func:`jaxpd.studies.runner.run_study` with a
:class:`jaxpd.studies.design.Design` whose columns are the swept inputs.

:func:`sweep` runs every point × every seed as one study (cached on disk like the Figs. 5–6
sweeps: a rerun computes nothing, an interrupted one resumes), and returns per output and per
curve the mean ± standard error over the seeds that converged (:func:`jaxpd.studies.seeds.seed_stats`),
with the failures counted. The seeds are common random numbers: seed ``r`` gives every point the
same noise, and a sweep of ``d`` takes each seed's dying cells from its one death order, so the
dying sets are nested along ``d`` (the fraction that actually dies is ``round(d N) / N``,
``x_effective``). :func:`jaxpd.figures.plots.plot_sweep` draws it.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ..checks import ParameterError
from ..model.params import Settings
from ..model.scene import scene_cells, scene_dim
from ..model.status import status_counts
from .design import ALLOWED, MODEL_INPUTS, Design, _inside, _interval, check_outputs
from .fingerprint import fingerprint
from .outputs import OUTPUTS
from .runner import LARGE_CHUNK, run_study
from .seeds import seed_stats
from .sweeps import _seeds, _SweepRun

__all__ = ["LABELS", "SweepLine", "DesignSweep", "check_sweep", "sweep_design", "sweep_dir", "sweep", "record_sweep"]

LABELS = ("x", "x_values", "curves", "curve_values", "output")
"""How the refusals name the arguments of :func:`sweep` (the command line passes its options')."""


class SweepLine(NamedTuple):
    """One output along ``x`` at one curve value: ``mean``, ``se`` (standard error, NaN where
    fewer than two seeds converged) and ``std`` over the converged seeds, ``n_ok`` and
    ``n_failed`` seeds per point, and the per-seed values and statuses (R, len(x))."""

    x: np.ndarray
    mean: np.ndarray
    se: np.ndarray
    std: np.ndarray
    n_ok: np.ndarray
    n_failed: np.ndarray
    per_seed: np.ndarray
    status: np.ndarray


@dataclasses.dataclass(frozen=True)
class DesignSweep(_SweepRun):
    """A sweep of ``x`` over ``x_values`` (``x_effective``: the dying fraction ``round(d N) / N``
    when ``x`` is ``d``, else the values), one curve per ``curve_values`` of ``curves`` (``None``:
    one curve, key ``None``), the other inputs at ``fixed`` (and ``d``). ``lines[output][value]``
    is a :class:`SweepLine`; ``design`` the study's design; ``dim`` the scene's dimension (2 or 3)."""

    x: str
    x_values: np.ndarray
    x_effective: np.ndarray
    curves: str | None
    curve_values: tuple
    outputs: tuple
    fixed: dict
    d: float
    design: Design
    lines: dict
    dim: int = 2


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
        if not _inside(name, float(v)):
            raise ParameterError(f"{label}: {name} ({ALLOWED[name][4]}) must lie in {_interval(name)}, got {v:g}")
    return a


def _outputs(label: str, output) -> tuple:
    outputs = (output,) if isinstance(output, str) else tuple(output)
    if not outputs:
        raise ParameterError(f"{label}: name at least one output; the outputs are {', '.join(OUTPUTS)}")
    try:
        return check_outputs(outputs)
    except ParameterError as exc:
        raise ParameterError(f"{label}: {str(exc).removeprefix('outputs: ')}") from None


def _fixed(fixed, x: str, curves: str | None) -> dict:
    fixed = dict(fixed or {})
    for name in (x, curves):
        if name is not None and name in fixed:
            raise ParameterError(
                f"fixed: {name} is swept, so it cannot also be fixed; leave it out of the fixed values"
            )
    return fixed


def check_sweep(x, x_values, curves=None, curve_values=None, output="g", fixed=None, labels=LABELS):
    """Every argument of a sweep checked before any work: ``(x, x_values, curves, curve_values,
    outputs, fixed)`` cleaned, or :class:`jaxpd.ParameterError` naming the argument (as ``labels``
    call them) and the allowed range or names."""
    lx, lxv, lc, lcv, lo = labels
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
    return x, x_values, curves, curve_values, _outputs(lo, output), _fixed(fixed, x, curves)


def sweep_design(x: str, x_values, curves, curve_values, outputs, fixed) -> tuple[Design, np.ndarray]:
    """The study's design (columns ``x`` then ``curves``, bounds the values' extent, no dummy) and
    its samples, curve-major: row ``i len(x_values) + j`` is curve value ``i`` at ``x_values[j]``.
    A single curve value is fixed rather than a column (a design's bounds need two ends)."""
    grid = [(xv, cv) for cv in curve_values for xv in x_values]
    names, bounds, fixed = [x], [(float(np.min(x_values)), float(np.max(x_values)))], dict(fixed)
    if curves is not None and len(curve_values) > 1:
        names.append(curves)
        bounds.append((float(min(curve_values)), float(max(curve_values))))
    elif curves is not None:
        fixed[curves] = curve_values[0]
    samples = np.asarray([row[: len(names)] for row in grid], dtype=float)
    design = Design(
        names=tuple(names), bounds=tuple(bounds), outputs=tuple(outputs), fixed=tuple(fixed.items()), dummy=False
    )
    return design, samples


def sweep_dir(cache, design: Design, samples, seeds, d: float, settings: Settings, chunk_size: int, lanes=None):
    """The folder under ``cache`` of a sweep's study, named by a hash of the design, samples,
    seeds, ``d``, settings, chunk size, lanes and the physics code; ``None`` without a cache."""
    if cache is None:
        return None
    key = fingerprint(
        "sweep",
        design.key(),
        np.round(np.asarray(samples, np.float64), 12),
        np.asarray(seeds, np.int64),
        float(d),
        settings,
        int(chunk_size),
        None if lanes is None else int(lanes),
    )
    return Path(cache) / f"sweep-{'-'.join(design.names)}-{key[:12]}"


# --------------------------------------------------------------------------- running


def _line(x, values, status) -> SweepLine:
    mean, std, n_ok, n_failed = seed_stats(values, status)
    se = np.where(n_ok > 1, std / np.sqrt(np.maximum(n_ok, 1)), np.nan)
    return SweepLine(np.asarray(x, float), mean, se, std, n_ok, n_failed, np.asarray(values, float), np.asarray(status))


def sweep(
    x,
    x_values,
    curves=None,
    curve_values=None,
    output="g",
    seeds=8,
    settings: Settings = Settings(),
    cache=None,
    *,
    fixed=None,
    d: float = 0.5,
    chunk_size: int = LARGE_CHUNK,
    lanes: int | None = None,
    progress: bool = False,
    **run_options,
) -> DesignSweep:
    """``output`` (a name of :data:`jaxpd.studies.outputs.OUTPUTS`, or several) against the model
    input ``x`` at ``x_values``, one curve per value of the input ``curves`` (``curve_values``;
    none: one curve), the other inputs at ``fixed`` (a dict, else their defaults; ``d`` the
    death fraction unless swept or fixed), with the noise of ``seeds`` (a count: seeds
    ``0 … R−1``, or a list). Every point × every seed runs in one study, in a folder under
    ``cache`` (``None``: nothing on disk) that a rerun reads instead of computing;
    ``run_options`` (``layout``, ``workers``, ``devices``, ``repair``, ...) go to
    :func:`jaxpd.studies.runner.run_study`. Everything is checked before any work
    (:func:`check_sweep`)."""
    x, x_values, curves, curve_values, outputs, fixed = check_sweep(x, x_values, curves, curve_values, output, fixed)
    seeds = _seeds(seeds)
    settings.validate()
    design, samples = sweep_design(x, x_values, curves, curve_values, outputs, fixed)
    d = float(design.fixed_values().get("d", d))
    if not _inside("d", d):
        raise ParameterError(f"d ({ALLOWED['d'][4]}) must lie in {_interval('d')}, got {d:g}")
    n = scene_cells(settings)
    t0 = time.perf_counter()
    study = run_study(
        samples,
        seeds,
        d,
        settings,
        sweep_dir(cache, design, samples, seeds, d, settings, chunk_size, lanes),
        chunk_size=chunk_size,
        lanes=lanes,
        progress=progress,
        design=design,
        **run_options,
    )
    values = design.output_values(study.data, samples, d, n, outputs)
    status = study.data["status"]
    shape = (len(seeds), len(curve_values), len(x_values))
    x_eff = np.round(x_values * n) / n if x == "d" else x_values
    lines = {}
    for o in outputs:
        lines[o] = {
            cv: _line(x_eff, values[o].reshape(shape)[:, i], status.reshape(shape)[:, i])
            for i, cv in enumerate(curve_values)
        }
    return DesignSweep(
        x=x,
        x_values=x_values,
        x_effective=x_eff,
        curves=curves,
        curve_values=curve_values,
        outputs=outputs,
        fixed=fixed,
        d=d,
        design=design,
        lines=lines,
        seeds=seeds,
        n_cells=n,
        failed_by_status=status_counts(status),
        n_chunks=study.n_chunks,
        computed_chunks=study.computed_chunks,
        seconds=time.perf_counter() - t0,
        dim=scene_dim(settings),
    )


# --------------------------------------------------------------------------- records


def record_sweep(s: DesignSweep) -> dict:
    """JSON-able numbers of a sweep: per output, one entry per curve with the points' means,
    standard errors, counts and per-seed values."""

    def line(cv, ln: SweepLine) -> dict:
        return {
            s.curves or "curve": cv,
            "mean": ln.mean,
            "se": ln.se,
            "std": ln.std,
            "n_ok": ln.n_ok,
            "n_failed": ln.n_failed,
            "per_seed": ln.per_seed,
            "status_per_seed": ln.status,
        }

    first = next(iter(s.lines.values()))
    return {
        "x": s.x,
        "x_values": s.x_values,
        "x_effective": s.x_effective,
        "curves": s.curves,
        "curve_values": list(s.curve_values),
        "outputs": list(s.outputs),
        "fixed": s.fixed,
        "d": s.d,
        "design": s.design.record(),
        "seeds": s.seeds,
        "n_cells": s.n_cells,
        "dim": s.dim,
        "lines": {o: [line(cv, ln) for cv, ln in per.items()] for o, per in s.lines.items()},
        "n_failed": int(sum(int(ln.n_failed.sum()) for ln in first.values())),
        "failed_by_status": s.failed_by_status,
        "n_chunks": s.n_chunks,
        "computed_chunks": s.computed_chunks,
        "seconds": s.seconds,
    }
