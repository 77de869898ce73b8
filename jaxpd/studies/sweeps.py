"""Sweeps: any output against any model input, one curve per value of another input, the rest
fixed, batched through :func:`jaxpd.studies.runner.run_study`; Figs. 5 and 6 of Section 4.2 are
two presets of it.

* :func:`sweep`: ``output`` (one name of :data:`jaxpd.studies.outputs.OUTPUTS`, or several) against
  ``x`` at ``x_values``, one curve per value of ``curves``.
* :func:`sweep_alpha` (Fig. 5): ``g`` against ``α`` for several ``δ`` at a fixed ``β`` and for
  several ``β`` at a fixed ``δ``, ``d = 0.5``: two sweeps (two panels) run as one study.
* :func:`sweep_death` (Fig. 6 upper): ``g`` against the dying fraction ``d`` for several ``α``
  at ``δ = 1.08``, ``β = 0.5``, one study over all ``d``. The fraction that actually dies is
  ``round(d N) / N`` (``x_effective``); the curves and ``A1``/``A2`` are drawn against it.
* Fig. 6 lower: ``jaxpd.inference.surrogate.fit_surrogate(sweep)`` (``kind="rbf"``, the default for a
  sweep), a smoothing radial-basis-function fit of the seed means ``g(d, α)`` in place of the
  paper's MARS model, with its error on held-out sweep points it never saw.

Every sweep returns :class:`Sweep` (one per panel) and is written by :func:`record_sweep`.
Seeds use :func:`jaxpd.solve.batch.noises_for_seeds` (inside ``run_study``): seed ``r`` gives
every point the same noise, and a sweep of ``d`` takes each seed's dying cells from its one
death order, so the dying sets are nested along ``d`` (common random numbers). A simulation that
did not converge (any status but ``CONVERGED``) is counted per point (``n_failed``, and by
status) and left out of the means and standard deviations
(:func:`jaxpd.studies.seeds.seed_stats`), never averaged in. The study lives in a folder under
``cache`` named by a hash of its arguments and of the physics code
(:func:`jaxpd.studies.sweep_study.study_dir`): a rerun reads every chunk from disk
(``computed_chunks == 0``). :func:`jaxpd.figures.plots.plot_fig5`,
:func:`jaxpd.figures.plots.plot_fig6` and :func:`jaxpd.figures.plots.plot_sweep` draw them.
"""

from __future__ import annotations

import dataclasses
import time
from typing import NamedTuple

import numpy as np

from ..checks import ParameterError
from ..model.deformation import a1, a2
from ..model.params import Settings
from ..model.status import status_counts
from .design import Design
from .runner import RunOptions
from .seeds import seed_stats
from .study_scene import study_cells, study_dim
from .sweep_study import SweepArgs, cached_study, check_panel, check_seeds, check_sweep, check_value, study_design

__all__ = [
    "FIG5_ALPHAS",
    "FIG5_DELTAS",
    "FIG5_BETAS",
    "FIG6_DS",
    "FIG6_ALPHAS",
    "Curve",
    "Sweep",
    "sweep",
    "sweep_alpha",
    "sweep_death",
    "fig5_panels",
    "fig6_panel",
    "a2_margin",
    "below_a2",
    "record_sweep",
    "cached_study",
]

FIG5_ALPHAS = tuple(np.round(np.linspace(0.3, 1.0, 8), 4))
FIG5_DELTAS = (1.01, 1.08, 1.15)
FIG5_BETAS = (0.0, 0.5, 1.0)
FIG6_DS = tuple(np.round(np.linspace(0.1, 0.9, 9), 4))
FIG6_ALPHAS = (0.3, 0.5, 0.7, 1.0)


class Curve(NamedTuple):
    """One output along ``x`` at one curve value: ``mean``, ``se`` (standard error, NaN where
    fewer than two seeds converged) and ``std`` (ddof 1) over the converged seeds, ``n_ok`` and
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
class Sweep:
    """A sweep of ``x`` over ``x_values`` (``x_effective``: the dying fraction ``round(d N) / N``
    when ``x`` is ``d``, else the values), one curve per ``curve_values`` of ``curves`` (``None``:
    one curve, key ``None``), the other inputs at ``fixed`` (and ``d``). ``lines[output][value]``
    is a :class:`Curve`; ``design`` the design of the study it ran in; ``seeds``, ``n_cells`` and
    ``dim`` (2 or 3, which A2 takes) the scene's; ``failed_by_status`` its non-converged
    simulations; ``n_chunks``, ``computed_chunks`` (in this call, the rest read from the cache)
    and ``seconds`` those of its study."""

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
    seeds: np.ndarray
    n_cells: int
    failed_by_status: dict
    n_chunks: int
    computed_chunks: int
    seconds: float
    dim: int = 2

    @property
    def n_failed(self) -> int:
        """Simulations that did not converge (counted once, whatever the number of outputs)."""
        first = next(iter(self.lines.values()))
        return int(sum(int(c.n_failed.sum()) for c in first.values()))


# --------------------------------------------------------------------------- running


def _curve(x, values, status) -> Curve:
    mean, std, n_ok, n_failed = seed_stats(values, status)
    se = np.where(n_ok > 1, std / np.sqrt(np.maximum(n_ok, 1)), np.nan)
    return Curve(np.asarray(x, float), mean, se, std, n_ok, n_failed, np.asarray(values, float), np.asarray(status))


def _panel(p: SweepArgs, rows, values, status, n: int) -> dict:
    """The fields of the :class:`Sweep` of panel ``p`` whose points are the study's ``rows``."""
    shape = (status.shape[0], len(p.curve_values), len(p.x_values))
    mine = status[:, rows].reshape(shape)
    x_eff = np.round(p.x_values * n) / n if p.x == "d" else p.x_values
    lines = {
        o: {cv: _curve(x_eff, v[:, rows].reshape(shape)[:, i], mine[:, i]) for i, cv in enumerate(p.curve_values)}
        for o, v in values.items()
    }
    return dict(p._asdict(), x_effective=x_eff, lines=lines, failed_by_status=status_counts(mine))


def _run(panels, outputs, seeds, settings: Settings, cache, d, options: RunOptions, scene=None) -> tuple:
    """The sweeps of ``panels`` (:class:`SweepArgs`), all in one study run as ``options`` says
    (:func:`jaxpd.studies.sweep_study.cached_study`; ``scene``: on a scene file's cells): one
    :class:`Sweep` each."""
    seeds = check_seeds(seeds)
    settings.validate()
    design, samples, rows = study_design(panels, outputs, d)
    d = float(design.fixed_values().get("d", d))
    check_value("d", "d", d)  # the death fraction where no panel sets it
    n = study_cells(settings, scene)
    t0 = time.perf_counter()
    tag = "sweep-" + "-".join(design.names)
    study = cached_study(samples, seeds, d, settings, cache, tag, options, design=design, scene=scene)
    values = design.output_values(study.data, samples, d, n, outputs)
    common = dict(
        outputs=tuple(outputs),
        d=d,
        design=design,
        seeds=seeds,
        n_cells=n,
        n_chunks=study.n_chunks,
        computed_chunks=study.computed_chunks,
        seconds=time.perf_counter() - t0,
        dim=study_dim(settings, scene),
    )
    return tuple(Sweep(**_panel(p, r, values, study.data["status"], n), **common) for p, r in zip(panels, rows))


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
    options: RunOptions = RunOptions(progress=False),
    scene=None,
) -> Sweep:
    """``output`` (a name of :data:`jaxpd.studies.outputs.OUTPUTS`, or several) against the model
    input ``x`` at ``x_values``, one curve per value of the input ``curves`` (``curve_values``;
    none: one curve), the other inputs at ``fixed`` (a dict, else their defaults; ``d`` the
    death fraction unless swept or fixed), with the noise of ``seeds`` (a count: seeds
    ``0 … R−1``, or a list). Every point × every seed runs in one study, in a folder under
    ``cache`` (``None``: nothing on disk) that a rerun reads instead of computing, run as
    ``options`` says (:class:`jaxpd.studies.runner.RunOptions`; chunk size default
    :data:`jaxpd.studies.runner.LARGE_CHUNK`, no progress bar); ``scene`` (a
    :class:`jaxpd.studies.study_scene.StudyScene`) puts every seed on a scene file's cells.
    Everything is checked before any work (:func:`jaxpd.studies.sweep_study.check_sweep`)."""
    panel, outputs = check_sweep(x, x_values, curves, curve_values, output, fixed)
    (s,) = _run((panel,), outputs, seeds, settings, cache, d, options, scene)
    return s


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
    options: RunOptions = RunOptions(progress=False),
    scene=None,
) -> tuple[Sweep, Sweep]:
    """Fig. 5: ``g`` against ``alphas`` for each of ``deltas`` (at ``β = beta_fixed``; the upper
    panel) and each of ``betas`` (at ``δ = delta_fixed``; the lower), with the noise of ``seeds``
    (a count: seeds ``0 … R−1``, or a list) and dying fraction ``d``: the two :class:`Sweep`\\ s,
    one study (every distinct ``(δ, α, β)`` once). ``cache``, ``options``, ``scene``: as :func:`sweep`."""
    panels = fig5_panels(alphas, deltas, betas, delta_fixed, beta_fixed)
    return _run(panels, ("g",), seeds, settings, cache, d, options, scene)


def sweep_death(
    ds=FIG6_DS,
    alphas=FIG6_ALPHAS,
    seeds=8,
    settings: Settings = Settings(),
    cache=None,
    *,
    delta: float = 1.08,
    beta: float = 0.5,
    options: RunOptions = RunOptions(progress=False),
    scene=None,
) -> Sweep:
    """Fig. 6 upper: ``g`` against the dying fraction for each of ``ds`` and each of ``alphas``
    at ``delta``, ``beta``, one study over all ``d`` (:func:`sweep` with ``x="d"``,
    ``curves="alpha"``); ``cache``, ``options``, ``scene``: as :func:`sweep` (a scene that keeps
    its own dying set is refused: it has one ``d``)."""
    panel = fig6_panel(ds, alphas, delta, beta)
    (s,) = _run((panel,), ("g",), seeds, settings, cache, 0.5, options, scene)
    return s


def fig5_panels(alphas, deltas, betas, delta_fixed, beta_fixed, labels=None) -> tuple[SweepArgs, SweepArgs]:
    """The two panels of Fig. 5 checked (:func:`jaxpd.studies.sweep_study.check_panel`): ``g``
    against ``alphas`` per ``deltas`` at ``beta_fixed``, and per ``betas`` at ``delta_fixed``;
    ``labels`` name the arguments in the refusals (``alphas``, ``deltas``, ``betas``,
    ``delta_fixed, beta_fixed`` unless given, as a dict with those keys)."""
    labels = {**{k: k for k in ("alphas", "deltas", "betas")}, "fixed": "delta_fixed, beta_fixed", **(labels or {})}
    a, dl, b, f = labels["alphas"], labels["deltas"], labels["betas"], labels["fixed"]
    upper = check_panel("alpha", alphas, "delta", deltas, {"beta": beta_fixed}, (a, a, dl, dl, "", f))
    lower = check_panel("alpha", alphas, "beta", betas, {"delta": delta_fixed}, (a, a, b, b, "", f))
    return upper, lower


def fig6_panel(ds, alphas, delta, beta, labels=None) -> SweepArgs:
    """The panel of Fig. 6 checked: ``g`` against ``ds`` per ``alphas`` at ``delta``, ``beta``;
    ``labels`` as for :func:`fig5_panels` (keys ``ds``, ``alphas``, ``fixed``)."""
    labels = {"ds": "ds", "alphas": "alphas", "fixed": "delta, beta", **(labels or {})}
    d, a = labels["ds"], labels["alphas"]
    return check_panel("d", ds, "alpha", alphas, {"delta": delta, "beta": beta}, (d, d, a, a, "", labels["fixed"]))


# --------------------------------------------------------------------------- A2 and records


def a2_margin(d, mean, se, dim: int = 2):
    """How far seed means ``mean`` lie above curve A2 at the death fractions ``d`` (the effective
    ones, ``round(d N) / N``), in ``dim`` dimensions: ``(a2, margin, z)`` with ``a2`` the curve
    (:func:`jaxpd.model.deformation.a2`, Eq. 16), ``margin = mean − a2`` (below 0: the population
    shrinks more than the volume it lost) and ``z = margin / se``, the margin in standard errors
    (NaN where ``se`` is not positive). The one computation behind :func:`below_a2` and every
    benchmark's A2 table, elementwise over arrays or on scalars."""
    ref = a2(d, dim=dim)
    margin = mean - ref
    se = np.asarray(se, dtype=float)
    z = np.where(se > 0, margin / np.where(se > 0, se, 1.0), np.nan)
    return ref, margin, z


def below_a2(s: Sweep) -> list:
    """The points of a sweep of ``g`` along ``d`` whose seed mean lies below A2 (``g < sqrt(1 −
    d) − 1``; in 3-D ``cbrt(1 − d) − 1``, :func:`jaxpd.model.deformation.a2` of the sweep's
    ``dim``): each with the curve value (keyed by the curves' input, e.g. ``alpha``), ``d``
    (effective), ``mean``, ``a2``, ``margin = a2 − mean`` and ``z`` = margin / standard error
    (the crossing is clear of seed noise when ``z > 2``)."""
    if s.x != "d" or "g" not in s.lines:
        raise ParameterError(f"below_a2 needs a sweep of g along d, got {', '.join(s.outputs)} along {s.x}")
    out = []
    for cv, c in s.lines["g"].items():
        for x, mean, ref, margin, z in zip(c.x, c.mean, *a2_margin(c.x, c.mean, c.se, s.dim)):
            if np.isfinite(mean) and margin < 0:
                point = {"d": float(x), "mean": float(mean), "a2": float(ref), "margin": -float(margin)}
                point["z"] = None if np.isnan(z) else -float(z)
                out.append({s.curves or "curve": cv, **point})
    return out


def _curve_record(key: str, cv, c: Curve) -> dict:
    return {
        key: cv,
        "mean": c.mean,
        "se": c.se,
        "std": c.std,
        "n_ok": c.n_ok,
        "n_failed": c.n_failed,
        "per_seed": c.per_seed,
        "status_per_seed": c.status,
    }


def record_sweep(s: Sweep, surrogate=None) -> dict:
    """JSON-able numbers of a sweep: per output, one entry per curve with the points' means,
    standard errors, counts and per-seed values; for ``g`` along ``d`` also ``A1``, ``A2`` and
    the points below A2 (:func:`below_a2`), and the fit error of ``surrogate`` (a fitted
    :class:`jaxpd.inference.surrogate.Surrogate`) when given."""
    key = s.curves or "curve"
    rec = {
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
        "lines": {o: [_curve_record(key, cv, c) for cv, c in per.items()] for o, per in s.lines.items()},
        "n_failed": s.n_failed,
        "failed_by_status": s.failed_by_status,
        "n_chunks": s.n_chunks,
        "computed_chunks": s.computed_chunks,
        "seconds": s.seconds,
    }
    if s.x == "d" and "g" in s.lines:
        rec.update(A1=a1(s.x_effective), A2=a2(s.x_effective, dim=s.dim), below_A2=below_a2(s))
    if surrogate is not None:
        rec["surrogate"] = dict(surrogate.fit_error)
    return rec
