"""A smooth, differentiable surrogate of the seed-mean ``g(α, d)`` of the paper's model.

Per seed the paper's model is piecewise constant in ``α`` (docs/model.md, "Path dependence and
multistability"), but its mean over seeds rises smoothly. The surrogate is a tensor-product Chebyshev polynomial in ``α`` (and ``d`` when
several death fractions are simulated), fitted in JAX by weighted least squares to seed means
of batched simulations, with its error on held-out points. Calibration differentiates it.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from .batch import flatten_design, noises_for_seeds
from .params import ParameterError, Params, Settings
from .scene import Noise, n_cells_for_rings
from .simulate import run_jobs

__all__ = ["Surrogate", "SeedMeans", "seed_means", "finite_mean", "masked_moments", "fit_surrogate"]


class SeedMeans(NamedTuple):
    """Seed means ``g`` (A, D) of the paper's model on the grid ``alpha`` (A,) × ``d`` (D,),
    their standard errors ``se``, and the per-seed values ``per_seed`` (R, A, D) (NaN where a
    simulation did not converge; those are left out of the means and counted in ``n_failed``).
    With ``Settings(derivatives=True)``, ``dg_dalpha`` (A, D) is the seed mean of the AD
    derivative ``∂g/∂α`` (over the seeds where it is finite), else ``None``."""

    alpha: np.ndarray
    d: np.ndarray
    g: np.ndarray
    se: np.ndarray
    per_seed: np.ndarray
    n_failed: int
    dg_dalpha: np.ndarray | None = None

    def select(self, seeds=None, d=None) -> "SeedMeans":
        """The means over a subset of the seeds (row indices into ``per_seed``) and/or at the death
        fractions ``d`` only (the nearest of ``self.d``). ``dg_dalpha`` is kept (sliced in ``d``)
        only when every seed is kept."""
        per_seed, dg = self.per_seed, self.dg_dalpha
        d_values = self.d
        if d is not None:
            cols = [int(np.argmin(np.abs(self.d - x))) for x in np.atleast_1d(d)]
            per_seed, d_values = per_seed[:, :, cols], self.d[cols]
            dg = None if dg is None else dg[:, cols]
        if seeds is not None:
            per_seed, dg = per_seed[np.asarray(seeds)], None
        mean, se, _ = finite_mean(per_seed)
        return self._replace(d=d_values, g=mean, se=se, per_seed=per_seed, dg_dalpha=dg,
                             n_failed=int((~np.isfinite(per_seed)).sum()))


def masked_moments(values, ok):
    """Mean and variance (ddof 1) over the leading (seed) axis of the entries where ``ok``, and
    their count: the one computation behind every seed mean (:func:`finite_mean`,
    :func:`jaxpd.sweeps.seed_stats`). Mean 0 where nothing counts, variance 0 where fewer than
    two entries do; callers mark those as they need."""
    values = np.asarray(values, dtype=float)
    count = ok.sum(axis=0)
    mean = np.where(ok, values, 0).sum(axis=0) / np.maximum(count, 1)
    var = np.where(ok, (values - mean) ** 2, 0).sum(axis=0) / np.maximum(count - 1, 1)
    return mean, var, count


def finite_mean(values):
    """Mean over the leading (seed) axis of the finite entries, its standard error and the count
    (mean 0 and standard error 0 where nothing is finite)."""
    mean, var, count = masked_moments(values, np.isfinite(values))
    return mean, np.sqrt(var / np.maximum(count, 1)), count


def seed_means(alpha, d, seeds, delta=1.08, beta=0.5, settings: Settings = Settings(), *, lanes=None) -> SeedMeans:
    """Simulate every ``(α, d)`` of the grid with every seed (one job queue) and average."""
    alpha = np.atleast_1d(np.asarray(alpha, float))
    d = np.atleast_1d(np.asarray(d, float))
    seeds = np.asarray(seeds, int)
    n = n_cells_for_rings(settings.rings)
    noises = [noises_for_seeds(seeds, n, dd) for dd in d]  # each (R, N)
    R, A, D = len(seeds), len(alpha), len(d)
    samples = np.stack([np.full_like(alpha, delta), alpha, np.full_like(alpha, beta)], axis=1)
    jobs = [flatten_design(samples, z) for z in noises]  # per d: (R A) jobs, seed-major
    params = Params(*(np.concatenate(v) for v in zip(*(p for p, _ in jobs))))  # (D R A)
    noise = Noise(*(np.concatenate(v) for v in zip(*(z for _, z in jobs))))

    batch = run_jobs(params, noise, settings, lanes=lanes)
    g = np.asarray(batch.result.g).reshape(D, R, A).transpose(1, 2, 0)  # (R, A, D)
    mean, se, count = finite_mean(g)
    if np.any(count == 0):
        raise ParameterError("some grid point has no converged simulation; change the grid or the settings")
    slope = None
    if settings.derivatives:
        dg = np.asarray(batch.result.dg)[:, 1].reshape(D, R, A).transpose(1, 2, 0)
        slope = finite_mean(np.where(np.isfinite(g), dg, np.nan))[0]
    return SeedMeans(alpha=alpha, d=d, g=mean, se=se, per_seed=g, n_failed=int((~np.isfinite(g)).sum()),
                     dg_dalpha=slope)


def _chebyshev(x, lo, hi, degree):
    """Chebyshev polynomials ``T_0 … T_degree`` of ``x`` mapped from ``[lo, hi]`` to ``[-1, 1]``."""
    t = 2.0 * (x - lo) / (hi - lo) - 1.0
    out = [jnp.ones_like(t), t]
    for _ in range(2, degree + 1):
        out.append(2.0 * t * out[-1] - out[-2])
    return jnp.stack(out[: degree + 1], axis=-1)


class Surrogate(NamedTuple):
    """``g ≈ Σ c_ij T_i(α) T_j(d)``; ``holdout_rmse`` / ``holdout_max`` its error on grid
    points left out of a second fit; call it as ``surrogate(alpha, d)`` (JAX, differentiable)."""

    coef: jnp.ndarray
    alpha_range: tuple
    d_range: tuple
    degree_alpha: int
    degree_d: int
    holdout_rmse: float
    holdout_max: float

    def __call__(self, alpha, d=None):
        alpha = jnp.asarray(alpha)
        d = jnp.full_like(alpha, self.d_range[0]) if d is None else jnp.asarray(d)
        ba = _chebyshev(alpha, *self.alpha_range, self.degree_alpha)
        if self.degree_d == 0:
            return ba @ self.coef[:, 0]
        bd = _chebyshev(d, *self.d_range, self.degree_d)
        return jnp.einsum("...i,ij,...j->...", ba, self.coef, bd)


def _lstsq(alpha, d, g, se, alpha_range, d_range, da, dd):
    ba = _chebyshev(jnp.asarray(alpha), *alpha_range, da)
    bd = _chebyshev(jnp.asarray(d), *d_range, dd) if dd else jnp.ones((len(d), 1))
    design = jnp.einsum("ai,dj->adij", ba, bd).reshape(len(alpha) * len(d), -1)
    w = 1.0 / jnp.maximum(jnp.asarray(se).reshape(-1), 1e-6)
    coef, *_ = jnp.linalg.lstsq(design * w[:, None], jnp.asarray(g).reshape(-1) * w)
    return coef.reshape(da + 1, max(dd, 0) + 1)


def fit_surrogate(means: SeedMeans, degree_alpha: int = 4, degree_d: int | None = None) -> Surrogate:
    """Weighted least squares (weights ``1 / se``) in JAX; the error is measured by refitting
    without every other α column and predicting the columns left out."""
    A, D = means.g.shape
    degree_d = (0 if D == 1 else min(3, D - 1)) if degree_d is None else degree_d
    if A < degree_alpha + 2:
        raise ParameterError(f"need at least degree_alpha + 2 = {degree_alpha + 2} α values, got {A}")
    a_rng = (float(means.alpha.min()), float(means.alpha.max()))
    d_rng = (float(means.d.min()), float(means.d.max()) if D > 1 else float(means.d.min()) + 1.0)
    coef = _lstsq(means.alpha, means.d, means.g, means.se, a_rng, d_rng, degree_alpha, degree_d)
    train = np.arange(A) % 2 == 0
    train[-1] = True
    held = ~train
    sub = _lstsq(means.alpha[train], means.d, means.g[train], means.se[train], a_rng, d_rng,
                 min(degree_alpha, int(train.sum()) - 2), degree_d)
    probe = Surrogate(sub, a_rng, d_rng, sub.shape[0] - 1, degree_d, np.nan, np.nan)
    if held.any():
        aa, ddd = np.meshgrid(means.alpha[held], means.d, indexing="ij")
        err = np.asarray(probe(aa, ddd)) - means.g[held]
        rmse, worst = float(np.sqrt(np.mean(err**2))), float(np.max(np.abs(err)))
    else:
        rmse = worst = float("nan")
    return Surrogate(coef, a_rng, d_rng, degree_alpha, degree_d, rmse, worst)
