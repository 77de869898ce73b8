"""The posterior of ``α`` (or of ``(δ, α, β)``) given observed population shrinkage ``g``: which
values are consistent with the observation, and how sure that is.

Likelihood (Gaussian). An observation ``y_i`` of ``g`` at death fraction ``d_i`` (one value, or a
curve over distinct ``d_i`` from the same tissues) is the model's ``g`` of ``n`` independent
tissues averaged (``observed_n``, default 1: one tissue), plus a measurement error of standard
error ``observed_se`` (default 0: none beyond the tissue-to-tissue variability). So

    y ~ N(μ(θ, d), Σ(θ)),   Σ_ij = ρ_ij s_i(θ) s_j(θ) / n + δ_ij (e_i² + observed_se²)

with ``μ`` the seed mean of ``g``, ``s`` its standard deviation over seeds (the seed spread: the
model is stochastic, and one tissue is one seed), ``ρ`` the correlation of ``g`` across the
``d_i`` over seeds (the dying subsets of one seed are nested across ``d``, so a curve's errors are
correlated; pooled over the design), and ``e²`` the emulator's own error: the held-out error of the
surrogate of ``μ`` (it contains the standard error of the simulated seed means as well as the
lack of fit). ``μ`` and ``s`` are fitted to simulations: here Chebyshev surrogates
(:mod:`jaxpd.inference.surrogate`) over ``α`` and ``d``; for ``(δ, α, β)`` jointly, or any design's
names, the Gaussian processes of the one emulator (:mod:`jaxpd.inference.emulator`, whose predictive
variance is then ``e²``) and :func:`jaxpd.inference.design_posterior.posterior_from_emulator`, with the
same :func:`log_likelihood`. The prior is uniform on the α bounds.

* :func:`alpha_posterior`: ``α`` alone (``δ``, ``β`` fixed) on a grid (:func:`grid_posterior`).

It returns the one result type :class:`jaxpd.inference.result.Posterior`, with the intervals of
:data:`jaxpd.inference.result.INTERVAL`; the observations are
:class:`jaxpd.inference.observations.Observations` of ``g`` at each ``d``.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..checks import ParameterError
from ..studies.seeds import SeedMeans, pooled_correlation, seed_spread
from .observations import _columns, g_curve, reach
from .result import INTERVAL, Posterior, prior_sd
from .surrogate import Surrogate, chebyshev_eval, fit_surrogate

__all__ = ["AlphaModel", "log_likelihood", "grid_posterior", "alpha_model", "alpha_posterior", "Posterior"]


# --------------------------------------------------------------------------- likelihood and grid


def log_likelihood(mean, seed_sd, corr, emulator_var, observed, observed_var, observed_n):
    """``log N(observed; mean, Σ)``, ``Σ = corr ∘ (s sᵀ) / n + diag(emulator_var + observed_var)``
    (the module docstring), by Cholesky (JAX, differentiable, vmappable)."""
    cov = corr * jnp.outer(seed_sd, seed_sd) / observed_n + jnp.diag(emulator_var + observed_var)
    chol = jnp.linalg.cholesky(cov)
    z = jax.scipy.linalg.solve_triangular(chol, observed - mean, lower=True)
    return -0.5 * z @ z - jnp.sum(jnp.log(jnp.diag(chol))) - 0.5 * z.shape[0] * np.log(2 * np.pi)


def _quantiles(x, cdf, qs):
    return [float(np.interp(q, cdf, x)) for q in qs]


def grid_posterior(log_density, grid):
    """Normalised density of ``exp(log_density(grid))`` (a vectorised function) on ``grid`` by the
    trapezoid rule, its median, :data:`jaxpd.inference.result.INTERVAL`, mean and standard
    deviation."""
    grid = np.asarray(grid, float)
    logp = np.asarray(log_density(jnp.asarray(grid)), float)
    if not np.any(np.isfinite(logp)):
        raise ParameterError("the observation has zero likelihood everywhere on the grid")
    p = np.exp(logp - np.nanmax(logp))
    p = np.where(np.isfinite(p), p, 0.0)
    p /= np.trapezoid(p, grid)
    cdf = np.concatenate([[0.0], np.cumsum(0.5 * (p[1:] + p[:-1]) * np.diff(grid))])
    cdf /= cdf[-1]
    median, lo, hi = _quantiles(grid, cdf, (0.5, *INTERVAL))
    mean = np.trapezoid(p * grid, grid)
    sd = float(np.sqrt(np.trapezoid(p * (grid - mean) ** 2, grid)))
    return p, median, [lo, hi], float(mean), sd


# --------------------------------------------------------------------------- α alone


class AlphaModel(NamedTuple):
    """Seed mean ``mean`` and seed spread ``spread`` of ``g`` over ``(α, d)`` (Chebyshev
    surrogates), the pooled correlation ``corr`` across ``d`` (D, D), the emulator variance
    ``emulator_var`` (the mean surrogate's held-out RMSE²) and the simulated ``means``."""

    mean: Surrogate
    spread: Surrogate
    corr: np.ndarray
    emulator_var: float
    means: SeedMeans


def alpha_model(means: SeedMeans) -> AlphaModel:
    """Fit the surrogates of the seed mean and the seed spread to the simulations ``means``."""
    mean = fit_surrogate(means, kind="chebyshev")
    spread = fit_surrogate(seed_spread(means), kind="chebyshev", degree_alpha=min(3, len(means.alpha) - 2))
    return AlphaModel(mean, spread, pooled_correlation(means.per_seed), float(mean.holdout_rmse) ** 2, means)


def _alpha_terms(alpha, fits, dd):
    """Seed mean and seed spread (A, D) at ``alpha`` (A,) × ``dd`` (D,)."""
    mean_coef, spread_coef, lo, hi = fits
    x = jnp.stack(jnp.broadcast_arrays(alpha[:, None], dd[None, :]), axis=-1)
    return chebyshev_eval(mean_coef, lo, hi, x), jnp.maximum(chebyshev_eval(spread_coef, lo, hi, x), 1e-6)


@jax.jit
def _alpha_log_density(alpha, data):
    """``log_likelihood`` at every α of ``alpha``; ``data = (fits, d, observed, observed_var, corr, n, e²)``."""
    fits, dd, y, ov, corr, n, ev = data
    mu, s = _alpha_terms(alpha, fits, dd)
    return jax.vmap(lambda m, sd: log_likelihood(m, sd, corr, ev, y, ov, n))(mu, s)


def alpha_posterior(
    model: AlphaModel, observed, d, *, observed_se=None, observed_n: int = 1, bounds=None, points: int = 801
) -> Posterior:
    """The grid posterior of ``α`` (uniform prior on ``bounds``, default the simulated α range)
    given ``observed`` g at death fractions ``d`` (the module docstring for the likelihood)."""
    obs = g_curve(observed, d, observed_se, observed_n)
    n, cols = obs.n, _columns(model.means.d, obs.d)
    corr = jnp.asarray(model.corr[np.ix_(cols, cols)])
    lo, hi = model.mean.alpha_range if bounds is None else map(float, bounds)
    fits = (
        model.mean.coef,
        model.spread.coef,
        jnp.asarray([model.mean.alpha_range[0], model.mean.d_range[0]]),
        jnp.asarray([model.mean.alpha_range[1], model.mean.d_range[1]]),
    )
    data = (fits, jnp.asarray(obs.d), jnp.asarray(obs.values), jnp.asarray(obs.variances), corr, float(n))
    data = (*data, model.emulator_var)
    _, s_grid = _alpha_terms(jnp.asarray(model.means.alpha), fits, data[1])
    sd_total = np.sqrt(np.asarray(s_grid).max(axis=0) ** 2 / n + model.emulator_var + obs.variances)
    records = reach(obs, model.means.g[:, cols].T, sd_total)
    grid = np.linspace(lo, hi, points)
    density, median, ci, mean, sd = grid_posterior(lambda a: _alpha_log_density(a, data), grid)
    _, s_med = _alpha_terms(jnp.asarray([median]), fits, data[1])
    likelihood = {
        "observed_n": n,
        "observed_se": np.sqrt(obs.variances),
        "emulator_sd": np.sqrt(model.emulator_var),
        "seed_sd_at_median": np.asarray(s_med)[0],
        "corr_across_d": model.corr[np.ix_(cols, cols)],
        "prior": {"alpha": [lo, hi]},
    }
    one = lambda v: {"alpha": v}  # noqa: E731
    return Posterior(
        ("alpha",),
        *map(one, (median, ci, mean, sd, prior_sd(lo, hi))),
        obs,
        likelihood,
        {"grid_points": points},
        [],
        records,
        grid=grid,
        density=density,
    )
