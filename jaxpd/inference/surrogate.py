"""Fitted models of the seed mean ``g(α, d)`` of the paper's model, and the simulations of the
seed-mean grids they are fitted to.

Per seed the paper's model is piecewise constant in ``α`` (docs/model.md, "Path dependence and
multistability"), but its mean over seeds rises smoothly. :func:`fit_surrogate` fits one
:class:`Surrogate` to seed means (a :class:`SeedMeans` grid, or a Fig. 6
:class:`jaxpd.studies.sweeps.Sweep`), of one of two kinds, each with its error on points it never saw:

* ``kind="chebyshev"`` (calibration, posterior): a tensor-product Chebyshev polynomial in ``α``
  (and ``d`` when several death fractions are simulated), fitted in JAX by weighted least
  squares; JAX-differentiable. :func:`_chebyshev_lstsq` / :func:`chebyshev_eval` are the same fit
  in any number of inputs (the joint posterior's ``(δ, α, β, d)``).
* ``kind="rbf"`` (Fig. 6 lower): a smoothing radial-basis-function fit (SciPy's
  ``RBFInterpolator``, thin-plate spline) in place of the paper's MARS model (py-earth does not
  install), smoothing chosen by leave-one-out error; NumPy only, not differentiable.

The seed statistics they are fitted to live in :mod:`jaxpd.studies.seeds`.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from ..checks import ParameterError
from ..model.params import Params, Settings
from ..model.scene import Noise, scene_cells
from ..solve.batch import flatten_design, noises_for_seeds
from ..solve.driver import run_jobs
from ..studies.runner import CHUNK, RunOptions, run_study
from ..studies.seeds import SeedMeans, finite_mean, masked_moments, sweep_means

__all__ = ["Surrogate", "seed_means", "simulate_design", "fit_surrogate", "chebyshev_eval"]

QUIET = RunOptions(progress=False)
"""The run options of the seed-mean grids by default: no progress bar, the chunking of :func:`simulate_design`."""


def simulate_design(
    samples, d, seeds, settings: Settings = Settings(), *, options: RunOptions = QUIET, scene=None
) -> np.ndarray:
    """``g`` of every sample ``(δ, α, β)`` of ``samples`` (C, 3) at every death fraction of ``d``
    (D,) with every seed: (R, C, D), NaN where a simulation did not converge.

    One study of :func:`jaxpd.studies.runner.run_study` over every death fraction, run as
    ``options`` says (nothing on disk; by default one chunk of ``D × R × C`` jobs, one job queue,
    or chunks of :data:`jaxpd.studies.runner.CHUNK` on ``options.executor``, a Dask client, so the
    cluster shares them out). With ``Settings(derivatives=True)`` (the experimental relaxed
    calibration) it also returns ``∂g/∂α`` (R, C, D), from one job queue of ``options.lanes``.
    ``scene`` (a :class:`jaxpd.studies.study_scene.StudyScene`): every seed on a scene file's cells."""
    samples = np.atleast_2d(np.asarray(samples, float))
    d = np.atleast_1d(np.asarray(d, float))
    seeds = np.asarray(seeds, int)
    if not settings.derivatives:
        jobs = len(d) * len(seeds) * len(samples)
        chunk = options.chunk_size or (jobs if options.executor is None else min(jobs, CHUNK))
        options = dataclasses.replace(options, chunk_size=chunk)
        study = run_study(samples, seeds, d, settings, None, options=options, scene=scene)
        return np.asarray(study.data["g"]).transpose(1, 2, 0)  # (D, R, C) -> (R, C, D)
    if scene is not None:
        raise ParameterError("the derivatives (Settings(derivatives=True)) run on the packing only, not on a scene")
    n = scene_cells(settings)
    noises = [noises_for_seeds(seeds, n, dd, settings.packing, settings.material.r0) for dd in d]  # each (R, N)
    R, C, D = len(seeds), len(samples), len(d)
    jobs = [flatten_design(samples, z) for z in noises]  # per d: (R C) jobs, seed-major
    params = Params(*(np.concatenate(v) for v in zip(*(p for p, _ in jobs))))  # (D R C)
    noise = Noise(*(None if v[0] is None else np.concatenate(v) for v in zip(*(z for _, z in jobs))))
    batch = run_jobs(params, noise, settings, lanes=options.lanes)
    g = np.asarray(batch.result.g).reshape(D, R, C).transpose(1, 2, 0)
    dg = np.asarray(batch.result.dg)[:, 1].reshape(D, R, C).transpose(1, 2, 0)
    return g, np.where(np.isfinite(g), dg, np.nan)


def seed_means(
    alpha, d, seeds, delta=1.08, beta=0.5, settings: Settings = Settings(), *, options: RunOptions = QUIET, scene=None
) -> SeedMeans:
    """Simulate every ``(α, d)`` of the grid with every seed (:func:`simulate_design`, run as
    ``options`` says, on ``scene``'s cells where one is given) and average."""
    alpha = np.atleast_1d(np.asarray(alpha, float))
    samples = np.stack([np.full_like(alpha, delta), alpha, np.full_like(alpha, beta)], axis=1)
    out = simulate_design(samples, d, seeds, settings, options=options, scene=scene)
    g, dg = out if settings.derivatives else (out, None)
    means = SeedMeans.of(alpha, d, g)
    if np.any(np.isfinite(g).sum(axis=0) == 0):
        raise ParameterError("some grid point has no converged simulation; change the grid or the settings")
    return means if dg is None else means._replace(dg_dalpha=finite_mean(dg)[0])


# --------------------------------------------------------------------------- Chebyshev (JAX)


def _chebyshev_basis(x, lo, hi, degree):
    """Chebyshev polynomials ``T_0 … T_degree`` of ``x`` mapped from ``[lo, hi]`` to ``[-1, 1]``
    (a trailing axis of ``degree + 1``)."""
    t = 2.0 * (x - lo) / (hi - lo) - 1.0
    out = [jnp.ones_like(t), t]
    for _ in range(2, degree + 1):
        out.append(2.0 * t * out[-1] - out[-2])
    return jnp.stack(out[: degree + 1], axis=-1)


def _tensor_design(x, lo, hi, degrees):
    """Rows ``Π_k T_{i_k}(x_k)`` over the multi-indices ``i`` in row-major order of ``degrees + 1``."""
    x = jnp.atleast_2d(jnp.asarray(x))
    design = jnp.ones((x.shape[0], 1))
    for k, deg in enumerate(degrees):
        b = _chebyshev_basis(x[:, k], lo[k], hi[k], deg)
        design = (design[:, :, None] * b[:, None, :]).reshape(x.shape[0], -1)
    return design


def chebyshev_eval(coef, lo, hi, x):
    """``Σ_i coef[i] Π_k T_{i_k}(x_k)`` at the points ``x`` (..., K): a tensor-product Chebyshev
    polynomial in ``K`` inputs, degrees ``coef.shape − 1`` (JAX, differentiable in ``x``)."""
    x = jnp.asarray(x)
    flat = _tensor_design(x.reshape(-1, x.shape[-1]), lo, hi, [n - 1 for n in coef.shape]) @ coef.reshape(-1)
    return flat.reshape(x.shape[:-1])


def _chebyshev_lstsq(x, y, lo, hi, degrees, weights=None):
    """Coefficients (``degrees + 1``) of the tensor-product Chebyshev polynomial of
    :func:`chebyshev_eval` fitted to ``y`` at ``x`` (P, K) by (weighted) least squares."""
    design = _tensor_design(x, lo, hi, degrees)
    w = jnp.ones(design.shape[0]) if weights is None else jnp.asarray(weights).reshape(-1)
    coef, *_ = jnp.linalg.lstsq(design * w[:, None], jnp.asarray(y).reshape(-1) * w)
    return coef.reshape(tuple(d + 1 for d in degrees))


# --------------------------------------------------------------------------- the surrogate


class Surrogate(NamedTuple):
    """A fitted model of the seed mean ``g(α, d)``; call it as ``surrogate(alpha, d)`` (arrays,
    broadcast; JAX and differentiable for ``kind == "chebyshev"``, NumPy for ``"rbf"``).

    ``coef``: the Chebyshev coefficients ``c_ij`` of ``g ≈ Σ c_ij T_i(α) T_j(d)`` (``"chebyshev"``),
    or the fitted ``RBFInterpolator`` on inputs scaled to the unit square (``"rbf"``).
    ``holdout_rmse`` / ``holdout_max``: its error on points left out of a second fit;
    ``fit_error``: those numbers with the details of the kind (for ``"rbf"``: the held-out points,
    ``n_train``/``n_test``, the smoothing, the leave-one-out RMSE of the final fit)."""

    kind: str
    coef: object
    alpha_range: tuple
    d_range: tuple
    holdout_rmse: float
    holdout_max: float
    fit_error: dict

    @property
    def degree_alpha(self) -> int:
        return int(self.coef.shape[0]) - 1

    @property
    def degree_d(self) -> int:
        return int(self.coef.shape[1]) - 1

    @property
    def smoothing(self):
        return self.fit_error.get("smoothing")

    @property
    def kernel(self):
        return self.fit_error.get("kernel")

    def __call__(self, alpha, d=None):
        if self.kind == "rbf":
            aa, dd = np.broadcast_arrays(
                np.asarray(alpha, float),
                np.full(np.shape(alpha), self.d_range[0]) if d is None else np.asarray(d, float),
            )
            lo = np.array([self.d_range[0], self.alpha_range[0]])
            span = np.maximum(np.array([self.d_range[1], self.alpha_range[1]]) - lo, 1e-12)
            q = (np.stack([dd.reshape(-1), aa.reshape(-1)], axis=1) - lo) / span
            return self.coef(q).reshape(dd.shape)
        alpha = jnp.asarray(alpha)
        d = jnp.full_like(alpha, self.d_range[0]) if d is None else jnp.asarray(d)
        alpha, d = jnp.broadcast_arrays(alpha, d)
        return chebyshev_eval(
            self.coef,
            (self.alpha_range[0], self.d_range[0]),
            (self.alpha_range[1], self.d_range[1]),
            jnp.stack([alpha, d], axis=-1),
        )


def fit_surrogate(means, kind: str | None = None, **options) -> Surrogate:
    """Fit a :class:`Surrogate` of ``kind`` ``"chebyshev"`` (:func:`fit_chebyshev`; the default for a
    :class:`SeedMeans`) or ``"rbf"`` (:func:`fit_rbf`; the default for a Fig. 6
    :class:`jaxpd.studies.sweeps.Sweep`) to the seed means ``means``; ``options`` go to that fit."""
    is_sweep = not isinstance(means, SeedMeans)
    kind = ("rbf" if is_sweep else "chebyshev") if kind is None else kind
    means = sweep_means(means) if is_sweep else means
    if kind == "chebyshev":
        return fit_chebyshev(means, **options)
    if kind == "rbf":
        return fit_rbf(means, **options)
    raise ParameterError(f"kind must be 'chebyshev' or 'rbf', got {kind!r}")


def _grid_lstsq(alpha, d, g, se, lo, hi, degrees):
    aa, dd = np.meshgrid(alpha, d, indexing="ij")
    return _chebyshev_lstsq(
        np.stack([aa.ravel(), dd.ravel()], axis=1),
        np.asarray(g).ravel(),
        lo,
        hi,
        degrees,
        weights=1.0 / np.maximum(np.asarray(se).ravel(), 1e-6),
    )


def fit_chebyshev(means: SeedMeans, degree_alpha: int = 4, degree_d: int | None = None) -> Surrogate:
    """Weighted least squares (weights ``1 / se``) in JAX; the error is measured by refitting
    without every other α column and predicting the columns left out."""
    A, D = means.g.shape
    degree_d = (0 if D == 1 else min(3, D - 1)) if degree_d is None else degree_d
    if A < degree_alpha + 2:
        raise ParameterError(f"need at least degree_alpha + 2 = {degree_alpha + 2} α values, got {A}")
    a_rng = (float(means.alpha.min()), float(means.alpha.max()))
    d_rng = (float(means.d.min()), float(means.d.max()) if D > 1 else float(means.d.min()) + 1.0)
    lo, hi = (a_rng[0], d_rng[0]), (a_rng[1], d_rng[1])
    coef = _grid_lstsq(means.alpha, means.d, means.g, means.se, lo, hi, (degree_alpha, degree_d))
    train = np.arange(A) % 2 == 0
    train[-1] = True
    held = ~train
    sub = _grid_lstsq(
        means.alpha[train],
        means.d,
        means.g[train],
        means.se[train],
        lo,
        hi,
        (min(degree_alpha, int(train.sum()) - 2), degree_d),
    )
    if held.any():
        aa, ddd = np.meshgrid(means.alpha[held], means.d, indexing="ij")
        err = np.asarray(chebyshev_eval(sub, lo, hi, np.stack([aa, ddd], axis=-1))) - means.g[held]
        rmse, worst = float(np.sqrt(np.mean(err**2))), float(np.max(np.abs(err)))
    else:
        rmse = worst = float("nan")
    fit_error = {
        "holdout_rmse": rmse,
        "holdout_max_abs": worst,
        "degree_alpha": degree_alpha,
        "degree_d": degree_d,
        "what": "weighted least-squares Chebyshev fit of seed means g(alpha, d); every other alpha column "
        "held out of a second fit",
    }
    return Surrogate("chebyshev", coef, a_rng, d_rng, rmse, worst, fit_error)


# --------------------------------------------------------------------------- RBF (SciPy)

_SMOOTHINGS = (0.0, 1e-4, 1e-3, 1e-2, 1e-1, 1.0)


def _rbf(points, values, kernel, smoothing):
    from scipy.interpolate import RBFInterpolator

    return RBFInterpolator(points, values, kernel=kernel, smoothing=smoothing, degree=1)


def _loo_rmse(points, values, kernel, smoothing) -> float:
    errs = []
    for i in range(len(points)):
        keep = np.arange(len(points)) != i
        try:
            pred = _rbf(points[keep], values[keep], kernel, smoothing)(points[i : i + 1])[0]
        except (np.linalg.LinAlgError, ValueError):
            return np.inf
        errs.append(pred - values[i])
    return float(np.sqrt(np.mean(np.square(errs))))


def fit_rbf(
    means: SeedMeans, *, kernel: str = "thin_plate_spline", holdout: float = 0.2, seed: int = 0, smoothings=_SMOOTHINGS
) -> Surrogate:
    """Fit ``g(d, α)`` to the seed means (grid points with at least one converged seed), inputs
    scaled to the unit square. A random ``holdout`` fraction of the points (at least one;
    ``seed`` fixes which) is held out; the smoothing is the one of ``smoothings`` with the least
    leave-one-out error on the rest, and the error reported on the held-out points is of a fit
    that never saw them. The returned surrogate is refitted on every point with that smoothing.
    Needs at least 5 points with a mean (4 to fit, 1 to test)."""
    mean, var, n = masked_moments(means.per_seed, np.isfinite(means.per_seed))
    aa, dd = np.meshgrid(means.alpha, means.d, indexing="ij")  # alpha-major, as the sweep's curves
    keep = (n > 0).ravel()
    a, d, m = aa.ravel()[keep], dd.ravel()[keep], mean.ravel()[keep]
    se = np.where(n > 1, np.sqrt(var / np.maximum(n, 1)), np.nan).ravel()[keep]
    if len(m) < 5:
        raise ValueError(f"the surrogate needs at least 5 sweep points with a mean, got {len(m)}")
    lo = np.array([d.min(), a.min()])
    span = np.maximum(np.array([d.max(), a.max()]) - lo, 1e-12)
    pts = (np.stack([d, a], axis=1) - lo) / span
    rng = np.random.default_rng(seed)
    n_test = max(1, int(round(holdout * len(m))))
    test = np.zeros(len(m), bool)
    test[rng.permutation(len(m))[:n_test]] = True
    train = ~test

    def choose(p, v):
        errs = [_loo_rmse(p, v, kernel, s) for s in smoothings]
        k = int(np.argmin(errs))
        return float(smoothings[k]), float(errs[k])

    s_train, _ = choose(pts[train], m[train])
    pred = _rbf(pts[train], m[train], kernel, s_train)(pts[test])
    err = pred - m[test]
    smoothing, loo = choose(pts, m)
    fit_error = {
        "holdout_rmse": float(np.sqrt(np.mean(err**2))),
        "holdout_max_abs": float(np.max(np.abs(err))),
        "holdout_standard_error": float(np.nanmean(se[test])) if np.any(np.isfinite(se[test])) else None,
        "holdout_points": [
            {"d": float(x), "alpha": float(y), "mean": float(v), "predicted": float(p)}
            for x, y, v, p in zip(d[test], a[test], m[test], pred)
        ],
        "holdout_smoothing": s_train,
        "n_train": int(train.sum()),
        "n_test": int(test.sum()),
        "loo_rmse_all_points": loo,
        "kind": "scipy.interpolate.RBFInterpolator",
        "kernel": kernel,
        "smoothing": smoothing,
        "degree": 1,
        "what": "RBF fit of seed means g(d, alpha), inputs scaled to [0, 1]^2; held-out points were never fitted",
    }
    return Surrogate(
        "rbf",
        _rbf(pts, m, kernel, smoothing),
        (float(a.min()), float(a.max())),
        (float(d.min()), float(d.max())),
        fit_error["holdout_rmse"],
        fit_error["holdout_max_abs"],
        fit_error,
    )
