"""Parameter sweeps of Section 4.2 (Figs. 5 and 6), batched through :func:`jaxpd.studies.runner.run_study`.

* :func:`sweep_alpha` (Fig. 5): ``g`` against ``α`` for several ``δ`` at a fixed ``β`` and for
  several ``β`` at a fixed ``δ``, ``d = 0.5``; every distinct ``(δ, α, β)`` runs once, all in
  one study (one ``run_study`` call, cached on disk).
* :func:`sweep_death` (Fig. 6 upper): ``g`` against the dying fraction ``d`` for several ``α``
  at ``δ = 1.08``, ``β = 0.5``. ``d`` changes the noise (the dying subset), so every ``d`` is
  its own ``run_study`` call. The dying subsets of one seed are nested across ``d`` (the noise
  draws one permutation per seed and takes its first ``round(d N)`` cells), so the sweep uses
  common random numbers along ``d``. The fraction that actually dies is ``round(d N) / N``
  (``d_effective``); the curves and ``A1``/``A2`` are drawn against it.
* Fig. 6 lower: ``jaxpd.inference.surrogate.fit_surrogate(sweep)`` (``kind="rbf"``, the default for a
  sweep), a smoothing radial-basis-function fit of the seed means ``g(d, α)`` in place of the
  paper's MARS model, with its error on held-out sweep points it never saw.

Seeds use :func:`jaxpd.solve.batch.noises_for_seeds` (inside ``run_study``): seed ``r`` gives the same
ω(r) to every sample. A simulation that did not converge (any status but ``CONVERGED``) is
counted per point (``n_failed``, and by status) and left out of the means and standard
deviations (:func:`jaxpd.studies.seeds.seed_stats`), never averaged in.

Each study lives in its own folder under ``cache`` named by a hash of its arguments and of the
physics code (:func:`jaxpd.studies.fingerprint.fingerprint`), so a rerun with the same arguments reads every
chunk from disk (``computed_chunks == 0``), and a run with different arguments, or after an edit
of the physics, computes afresh in a new folder instead of colliding with (or being refused by)
an old one. :func:`jaxpd.figures.plots.plot_fig5` and :func:`jaxpd.figures.plots.plot_fig6` draw the figures.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ..checks import ParameterError, check_fraction
from ..model.deformation import a1, a2
from ..model.params import Params, Settings, validate_params
from ..model.scene import scene_cells, scene_dim
from ..model.status import status_counts
from .fingerprint import fingerprint
from .runner import LARGE_CHUNK, run_study
from .seeds import seed_stats

__all__ = [
    "FIG5_ALPHAS",
    "FIG5_DELTAS",
    "FIG5_BETAS",
    "FIG6_DS",
    "FIG6_ALPHAS",
    "Curve",
    "AlphaSweep",
    "DeathSweep",
    "sweep_alpha",
    "sweep_death",
    "below_a2",
    "cached_study",
    "study_dir",
    "record_alpha",
    "record_death",
]

FIG5_ALPHAS = tuple(np.round(np.linspace(0.3, 1.0, 8), 4))
FIG5_DELTAS = (1.01, 1.08, 1.15)
FIG5_BETAS = (0.0, 0.5, 1.0)
FIG6_DS = tuple(np.round(np.linspace(0.1, 0.9, 9), 4))
FIG6_ALPHAS = (0.3, 0.5, 0.7, 1.0)


class Curve(NamedTuple):
    """One curve of a sweep: ``x`` the swept values, ``mean``/``std`` (ddof 1) of ``g`` over the
    seeds that converged at each point (NaN where none / fewer than two did), ``n_ok`` and
    ``n_failed`` seeds per point, and the per-seed ``g`` and ``status`` of shape (R, len(x))."""

    x: np.ndarray
    mean: np.ndarray
    std: np.ndarray
    n_ok: np.ndarray
    n_failed: np.ndarray
    g: np.ndarray
    status: np.ndarray


@dataclasses.dataclass(frozen=True)
class _SweepRun:
    """What every sweep records about its run: the seeds, the scene size, the non-converged
    simulations by status, and the study's chunks (``computed_chunks`` of ``n_chunks`` computed
    in this call, the rest read from the cache) and seconds."""

    seeds: np.ndarray
    n_cells: int
    failed_by_status: dict
    n_chunks: int
    computed_chunks: int
    seconds: float


@dataclasses.dataclass(frozen=True)
class AlphaSweep(_SweepRun):
    """Fig. 5: ``delta_curves[δ]`` (β = ``beta_fixed``) and ``beta_curves[β]`` (δ = ``delta_fixed``),
    each a :class:`Curve` over ``alphas``; ``dim`` the scene's dimension (2 or 3)."""

    alphas: np.ndarray
    d: float
    delta_fixed: float
    beta_fixed: float
    delta_curves: dict
    beta_curves: dict
    dim: int = 2


@dataclasses.dataclass(frozen=True)
class DeathSweep(_SweepRun):
    """Fig. 6 upper: ``curves[α]`` a :class:`Curve` over ``d_effective`` (``ds`` as asked),
    at ``delta``, ``beta``; ``dim`` the scene's dimension (2 or 3), which A2 takes."""

    ds: np.ndarray
    d_effective: np.ndarray
    alphas: np.ndarray
    delta: float
    beta: float
    curves: dict
    dim: int = 2


# --------------------------------------------------------------------------- statistics


def _curve(x, g, status) -> Curve:
    mean, std, n_ok, n_failed = seed_stats(g, status)
    return Curve(np.asarray(x, float), mean, std, n_ok, n_failed, np.asarray(g, float), np.asarray(status))


# --------------------------------------------------------------------------- running


def _values(name, values) -> np.ndarray:
    try:
        a = np.asarray(values, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a list of numbers, got {values!r}") from None
    if a.size == 0 or not np.all(np.isfinite(a)):
        raise ParameterError(f"{name} must be a non-empty list of finite numbers, got {values!r}")
    return a


def _seeds(seeds) -> np.ndarray:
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


def study_dir(cache, tag, samples, seeds, d, settings, chunk_size, lanes=None):
    """The folder under ``cache`` of a sweep's study: ``tag`` and the first 12 hex digits of its
    fingerprint (:func:`jaxpd.studies.fingerprint.fingerprint`; ``lanes`` is part of it, since the
    queue layout's numbers depend on its width); ``None`` without a cache."""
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
    key = fingerprint(*parts) if lanes is None else fingerprint(*parts, int(lanes))
    return Path(cache) / f"{tag}-{key[:12]}"


def cached_study(
    samples, seeds, d, settings, cache, tag, chunk_size=LARGE_CHUNK, lanes=None, progress=False, executor=None
):
    """:func:`jaxpd.studies.runner.run_study` in a folder under ``cache`` named by ``tag`` and a hash of the
    arguments and of the physics code (``cache=None``: nothing on disk); ``executor`` (a Dask
    client) computes its chunks on a cluster (the folder is the same: the numbers are)."""
    out = study_dir(cache, tag, samples, seeds, d, settings, chunk_size, lanes)
    return run_study(
        samples, seeds, d, settings, out, chunk_size=chunk_size, lanes=lanes, progress=progress, executor=executor
    )


def sweep_alpha(
    alphas=FIG5_ALPHAS,
    deltas=FIG5_DELTAS,
    betas=FIG5_BETAS,
    seeds=8,
    settings: Settings = Settings(),
    cache=None,
    *,
    d: float = 0.5,
    delta_fixed: float = 1.08,
    beta_fixed: float = 0.5,
    chunk_size: int = LARGE_CHUNK,
    lanes: int | None = None,
    progress: bool = False,
    executor=None,
) -> AlphaSweep:
    """Fig. 5: ``g`` against ``alphas`` for each of ``deltas`` (at ``β = beta_fixed``) and each of
    ``betas`` (at ``δ = delta_fixed``), with the noise of ``seeds`` (a count: seeds ``0 … R−1``, or
    a list) and dying fraction ``d``. ``cache`` (a folder, or ``None`` for nothing on disk) keeps
    the study's chunks; rerunning with the same arguments recomputes nothing. ``executor`` (a Dask
    client) computes them on a cluster."""
    alphas, deltas, betas = _values("alphas", alphas), _values("deltas", deltas), _values("betas", betas)
    seeds = _seeds(seeds)
    check_fraction(d)
    settings.validate()
    rows = [(dl, a, beta_fixed) for dl in deltas for a in alphas] + [(delta_fixed, a, b) for b in betas for a in alphas]
    rows = np.asarray(rows, dtype=float)
    validate_params(Params(rows[:, 0], rows[:, 1], rows[:, 2]))
    samples, inverse = np.unique(rows, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    t0 = time.perf_counter()
    study = cached_study(samples, seeds, d, settings, cache, "fig5", chunk_size, lanes, progress, executor)
    g, status = study.data["g"][:, inverse], study.data["status"][:, inverse]
    n_a = len(alphas)
    delta_curves = {
        float(dl): _curve(alphas, g[:, i * n_a : (i + 1) * n_a], status[:, i * n_a : (i + 1) * n_a])
        for i, dl in enumerate(deltas)
    }
    off = len(deltas) * n_a
    beta_curves = {
        float(b): _curve(
            alphas, g[:, off + i * n_a : off + (i + 1) * n_a], status[:, off + i * n_a : off + (i + 1) * n_a]
        )
        for i, b in enumerate(betas)
    }
    return AlphaSweep(
        alphas=alphas,
        d=float(d),
        delta_fixed=float(delta_fixed),
        beta_fixed=float(beta_fixed),
        delta_curves=delta_curves,
        beta_curves=beta_curves,
        seeds=seeds,
        n_cells=scene_cells(settings),
        failed_by_status=status_counts(study.data["status"]),
        n_chunks=study.n_chunks,
        computed_chunks=study.computed_chunks,
        seconds=time.perf_counter() - t0,
        dim=scene_dim(settings),
    )


def sweep_death(
    ds=FIG6_DS,
    alphas=FIG6_ALPHAS,
    seeds=8,
    settings: Settings = Settings(),
    cache=None,
    *,
    delta: float = 1.08,
    beta: float = 0.5,
    chunk_size: int = LARGE_CHUNK,
    lanes: int | None = None,
    progress: bool = False,
    executor=None,
) -> DeathSweep:
    """Fig. 6 upper: ``g`` against the dying fraction for each of ``ds`` and each of ``alphas``
    at ``delta``, ``beta``; one ``run_study`` per ``d`` (the noise depends on ``d``)."""
    ds, alphas = _values("ds", ds), _values("alphas", alphas)
    for d in ds:
        check_fraction(d)
    seeds = _seeds(seeds)
    settings.validate()
    samples = np.asarray([(delta, a, beta) for a in alphas], dtype=float)
    validate_params(Params(samples[:, 0], samples[:, 1], samples[:, 2]))
    n = scene_cells(settings)
    t0 = time.perf_counter()
    g, status, n_chunks, computed = [], [], 0, 0
    for d in ds:
        study = cached_study(
            samples, seeds, float(d), settings, cache, f"fig6-d{float(d):.4f}", chunk_size, lanes, progress, executor
        )
        g.append(study.data["g"])
        status.append(study.data["status"])
        n_chunks += study.n_chunks
        computed += study.computed_chunks
    g, status = np.stack(g, axis=-1), np.stack(status, axis=-1)  # (R, n_alpha, n_d)
    d_eff = np.round(ds * n) / n
    curves = {float(a): _curve(d_eff, g[:, i], status[:, i]) for i, a in enumerate(alphas)}
    return DeathSweep(
        ds=ds,
        d_effective=d_eff,
        alphas=alphas,
        delta=float(delta),
        beta=float(beta),
        curves=curves,
        seeds=seeds,
        n_cells=n,
        failed_by_status=status_counts(status),
        n_chunks=n_chunks,
        computed_chunks=computed,
        seconds=time.perf_counter() - t0,
        dim=scene_dim(settings),
    )


def below_a2(sweep: DeathSweep) -> list:
    """The points whose seed mean lies below A2 (``g < sqrt(1 − d) − 1``; in 3-D
    ``cbrt(1 − d) − 1``, :func:`jaxpd.model.deformation.a2` of the sweep's ``dim``): each with ``alpha``,
    ``d`` (effective), ``mean``, ``a2``, ``margin = a2 − mean`` and ``z`` = margin / standard error
    (the crossing is clear of seed noise when ``z > 2``)."""
    out = []
    for alpha, c in sweep.curves.items():
        for x, mean, std, n in zip(c.x, c.mean, c.std, c.n_ok):
            ref = float(a2(x, dim=sweep.dim))
            if np.isfinite(mean) and mean < ref:
                se = std / np.sqrt(n) if n > 1 and np.isfinite(std) else np.nan
                out.append(
                    {
                        "alpha": alpha,
                        "d": float(x),
                        "mean": float(mean),
                        "a2": ref,
                        "margin": ref - float(mean),
                        "z": float((ref - mean) / se) if se > 0 else None,
                    }
                )
    return out


# --------------------------------------------------------------------------- records


def _curve_record(c: Curve, **labels) -> dict:
    return {
        **labels,
        "x": c.x,
        "mean": c.mean,
        "std": c.std,
        "n_ok": c.n_ok,
        "n_failed": c.n_failed,
        "g_per_seed": c.g,
        "status_per_seed": c.status,
    }


def record_alpha(s: AlphaSweep) -> dict:
    """JSON-able numbers of a Fig. 5 sweep."""
    return {
        "alphas": s.alphas,
        "d": s.d,
        "seeds": s.seeds,
        "n_cells": s.n_cells,
        "dim": s.dim,
        "delta_curves": [_curve_record(c, delta=dl, beta=s.beta_fixed) for dl, c in s.delta_curves.items()],
        "beta_curves": [_curve_record(c, delta=s.delta_fixed, beta=b) for b, c in s.beta_curves.items()],
        "n_failed": int(sum(int(c.n_failed.sum()) for c in (*s.delta_curves.values(), *s.beta_curves.values()))),
        "failed_by_status_distinct_samples": s.failed_by_status,
        "n_chunks": s.n_chunks,
        "computed_chunks": s.computed_chunks,
        "seconds": s.seconds,
    }


def record_death(s: DeathSweep, surrogate=None) -> dict:
    """JSON-able numbers of a Fig. 6 sweep (and the fit error of ``surrogate``, a fitted
    :class:`jaxpd.inference.surrogate.Surrogate`, when given)."""
    rec = {
        "ds": s.ds,
        "d_effective": s.d_effective,
        "alphas": s.alphas,
        "delta": s.delta,
        "beta": s.beta,
        "seeds": s.seeds,
        "n_cells": s.n_cells,
        "dim": s.dim,
        "curves": [_curve_record(c, alpha=a) for a, c in s.curves.items()],
        "A1": a1(s.d_effective),
        "A2": a2(s.d_effective, dim=s.dim),
        "below_A2": below_a2(s),
        "n_failed": int(sum(int(c.n_failed.sum()) for c in s.curves.values())),
        "failed_by_status": s.failed_by_status,
        "n_chunks": s.n_chunks,
        "computed_chunks": s.computed_chunks,
        "seconds": s.seconds,
    }
    if surrogate is not None:
        rec["surrogate"] = dict(surrogate.fit_error)
    return rec
