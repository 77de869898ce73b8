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
lack of fit). ``μ`` and ``s`` are fitted to simulations: Chebyshev surrogates
(:mod:`jaxpd.inference.surrogate`) over ``α`` (and ``d``), or for the joint posterior Gaussian processes
(:mod:`jaxpd.inference.gp`) over ``(δ, α, β, d)``, whose predictive variance is then ``e²``. The prior is
uniform on the design box (Table 1, :data:`jaxpd.studies.design.PARAM_RANGES`).

* :func:`alpha_posterior`: ``α`` alone (``δ``, ``β`` fixed) on a grid (:func:`grid_posterior`).
* :func:`joint_posterior`: ``(δ, α, β)`` by random-walk Metropolis in JAX (:func:`jaxpd.inference.mcmc.metropolis`).
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..checks import ParameterError
from ..studies.design import INPUTS, PARAM_RANGES
from ..studies.seeds import SeedMeans, masked_moments, pooled_correlation, seed_spread
from .gp import fit_gp, gp_mean, gp_predict
from .mcmc import R_HAT_LIMIT, metropolis, mixed
from .observations import _check_observed_n, _columns, check_observed, check_observed_se
from .surrogate import Surrogate, chebyshev_eval, chebyshev_lstsq, fit_surrogate

__all__ = [
    "Posterior",
    "AlphaModel",
    "JointModel",
    "log_likelihood",
    "grid_posterior",
    "alpha_model",
    "alpha_posterior",
    "joint_model",
    "joint_posterior",
    "NAMES",
]

NAMES = INPUTS  # the posterior's parameters: Table 1's inputs


class Posterior(NamedTuple):
    """``names`` the parameters; ``median``, ``ci90`` (equal-tailed 90% interval ``[lo, hi]``),
    ``sd`` per name; ``prior_sd`` (uniform prior); ``grid``/``density`` (1-D) or ``samples`` (S, k)
    (joint); ``likelihood`` the noise terms used; ``diagnostics`` of the sampler (acceptance,
    ``r_hat``)."""

    names: tuple
    median: dict
    ci90: dict
    sd: dict
    prior_sd: dict
    grid: np.ndarray | None
    density: np.ndarray | None
    samples: np.ndarray | None
    observed: np.ndarray
    d: np.ndarray
    likelihood: dict
    diagnostics: dict

    def mixing_warning(self) -> str | None:
        """A sentence for the user when the joint sampler's chains did not mix (``R̂`` above
        :data:`jaxpd.inference.mcmc.R_HAT_LIMIT`: the chains sit in different modes and the intervals may
        miss one); ``None`` when they mixed or for a grid posterior."""
        diag = self.diagnostics or {}
        if "r_hat" not in diag or diag.get("mixed", True):
            return None
        worst = max(diag["r_hat"], key=lambda n: diag["r_hat"][n])
        return (
            f"the sampler's chains did not mix (R-hat of {worst} = {diag['r_hat'][worst]:.2f} > "
            f"{diag.get('r_hat_limit', R_HAT_LIMIT)}): they sit in different modes, so the intervals may "
            "miss one; look at posterior.png"
        )

    def record(self) -> dict:
        """The JSON keys of ``posterior.json``: ``<name>_median``, ``<name>_ci90``, ``<name>_sd``,
        ``<name>_sd_over_prior_sd`` (near 1: the observation does not identify the parameter)."""
        rec = {
            "parameters": list(self.names),
            "observed": {"d": self.d, "g": self.observed},
            "likelihood": self.likelihood,
            "diagnostics": self.diagnostics,
        }
        for n in self.names:
            rec.update(
                {
                    f"{n}_median": self.median[n],
                    f"{n}_ci90": self.ci90[n],
                    f"{n}_sd": self.sd[n],
                    f"{n}_sd_over_prior_sd": self.sd[n] / self.prior_sd[n],
                }
            )
        if self.grid is not None:
            rec.update(grid=self.grid, density=self.density)
        return rec


def prior_sd(lo, hi) -> float:
    """Standard deviation of the uniform prior on ``[lo, hi]``."""
    return float((hi - lo) / np.sqrt(12.0))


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
    trapezoid rule, its median, equal-tailed 90% interval and standard deviation."""
    grid = np.asarray(grid, float)
    logp = np.asarray(log_density(jnp.asarray(grid)), float)
    if not np.any(np.isfinite(logp)):
        raise ParameterError("the observation has zero likelihood everywhere on the grid")
    p = np.exp(logp - np.nanmax(logp))
    p = np.where(np.isfinite(p), p, 0.0)
    p /= np.trapezoid(p, grid)
    cdf = np.concatenate([[0.0], np.cumsum(0.5 * (p[1:] + p[:-1]) * np.diff(grid))])
    cdf /= cdf[-1]
    median, lo, hi = _quantiles(grid, cdf, (0.5, 0.05, 0.95))
    mean = np.trapezoid(p * grid, grid)
    sd = float(np.sqrt(np.trapezoid(p * (grid - mean) ** 2, grid)))
    return p, median, [lo, hi], sd


def _summary(names, samples, box):
    med = {n: float(np.median(samples[:, i])) for i, n in enumerate(names)}
    ci = {
        n: [float(np.quantile(samples[:, i], 0.05)), float(np.quantile(samples[:, i], 0.95))]
        for i, n in enumerate(names)
    }
    sd = {n: float(np.std(samples[:, i], ddof=1)) for i, n in enumerate(names)}
    return med, ci, sd, {n: prior_sd(*box[n]) for n in names}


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
    observed, d = np.atleast_1d(np.asarray(observed, float)), np.atleast_1d(np.asarray(d, float))
    obs_var = check_observed_se(observed_se, len(observed))
    n = _check_observed_n(observed_n)
    cols = _columns(model.means.d, d)
    corr = jnp.asarray(model.corr[np.ix_(cols, cols)])
    lo, hi = model.mean.alpha_range if bounds is None else map(float, bounds)
    fits = (
        model.mean.coef,
        model.spread.coef,
        jnp.asarray([model.mean.alpha_range[0], model.mean.d_range[0]]),
        jnp.asarray([model.mean.alpha_range[1], model.mean.d_range[1]]),
    )
    data = (fits, jnp.asarray(d), jnp.asarray(observed), jnp.asarray(obs_var), corr, float(n), model.emulator_var)
    _, s_grid = _alpha_terms(jnp.asarray(model.means.alpha), fits, data[1])
    sd_total = np.sqrt(np.asarray(s_grid).max(axis=0) ** 2 / n + model.emulator_var + obs_var)
    check_observed(observed, d, model.means.g[:, cols].T, sd_total)
    grid = np.linspace(lo, hi, points)
    density, median, ci, sd = grid_posterior(lambda a: _alpha_log_density(a, data), grid)
    _, s_med = _alpha_terms(jnp.asarray([median]), fits, data[1])
    likelihood = {
        "observed_n": n,
        "observed_se": np.sqrt(obs_var),
        "emulator_sd": np.sqrt(model.emulator_var),
        "seed_sd_at_median": np.asarray(s_med)[0],
        "corr_across_d": model.corr[np.ix_(cols, cols)],
        "prior": {"alpha": [lo, hi]},
    }
    return Posterior(
        ("alpha",),
        {"alpha": median},
        {"alpha": ci},
        {"alpha": sd},
        {"alpha": prior_sd(lo, hi)},
        grid,
        density,
        None,
        observed,
        d,
        likelihood,
        {"grid_points": points},
    )


# --------------------------------------------------------------------------- (δ, α, β) jointly


class JointModel(NamedTuple):
    """Seed mean and seed spread of ``g`` over ``x = (δ, α, β, d)``, of ``kind`` ``"gp"`` (GPs of
    :mod:`jaxpd.inference.gp`: ``mean_fit``, ``spread_fit``; the emulator's error is the mean GP's
    predictive variance at ``x``) or ``"chebyshev"`` (tensor Chebyshev coefficients on the box
    ``lo``/``hi``; the error is the held-out mean-squared error ``emulator_var``); ``corr`` across
    the design's ``d``; the design ``samples`` (C, 3), ``d`` (D,), ``per_seed`` (R, C, D);
    ``fit_error`` the errors on design points never fitted."""

    kind: str
    mean_fit: object
    spread_fit: object
    lo: np.ndarray
    hi: np.ndarray
    emulator_var: float
    corr: np.ndarray
    samples: np.ndarray
    d: np.ndarray
    per_seed: np.ndarray
    fit_error: dict

    def predict(self, x):
        """Seed mean, emulator variance and seed spread of ``g`` at ``x`` (..., 4) (JAX)."""
        return _predict(self.kind, self._fits(), x)

    def _fits(self):
        return (self.mean_fit, self.spread_fit, jnp.asarray(self.lo), jnp.asarray(self.hi), self.emulator_var)


def _predict(kind, fits, x):
    mean_fit, spread_fit, lo, hi, emulator_var = fits
    if kind == "gp":
        flat = jnp.reshape(x, (-1, 4))
        m, v = gp_predict(mean_fit, flat)
        s = gp_mean(spread_fit, flat)
        m, v, s = (jnp.reshape(t, jnp.shape(x)[:-1]) for t in (m, v, s))
    else:
        m, s = (chebyshev_eval(c, lo, hi, x) for c in (mean_fit, spread_fit))
        v = jnp.full(jnp.shape(m), emulator_var)
    return m, v, jnp.maximum(s, 1e-6)


def _joint_log_density(kind, theta, data):
    """``log_likelihood`` at ``theta = (δ, α, β)``; ``data = (fits, d, observed, observed_var, corr, n)``."""
    fits, dd, y, ov, corr, n = data
    m, v, sd = _predict(kind, fits, jnp.concatenate([jnp.broadcast_to(theta, (dd.shape[0], 3)), dd[:, None]], axis=1))
    return log_likelihood(m, sd, corr, v, y, ov, n)


_LOG_DENSITY = {kind: functools.partial(_joint_log_density, kind) for kind in ("gp", "chebyshev")}


def _design_points(samples, d):
    C, D = len(samples), len(d)
    return np.concatenate([np.repeat(samples, D, axis=0), np.tile(d, C)[:, None]], axis=1)  # (C D, 4)


def _fit_pair(kind, x, y, s, w, lo, hi, degrees):
    """Mean and spread fits of ``kind`` to seed means ``y`` and spreads ``s`` at ``x``."""
    if kind == "gp":
        bounds = np.stack([lo, hi], axis=1)
        return fit_gp(x, y, bounds), fit_gp(x, s, bounds)
    return chebyshev_lstsq(x, y, lo, hi, degrees, w), chebyshev_lstsq(x, s, lo, hi, tuple(min(k, 2) for k in degrees))


def joint_model(
    samples, d, per_seed, *, kind: str = "gp", degrees=(2, 3, 1, None), holdout: float = 0.2, seed: int = 0
) -> JointModel:
    """Fit the joint model to simulations ``per_seed`` (R, C, D) at design ``samples`` (C, 3) ×
    death fractions ``d`` (D,): GPs of the seed means and seed spreads (``kind="gp"``), or weighted
    least squares (weights ``1/se``) of tensor Chebyshev polynomials of ``degrees`` in ``(δ, α, β,
    d)`` (``None``: ``D − 1``; lowered to fewer coefficients than half the points). First fitted
    without a random ``holdout`` fraction of the design points, to measure its error on them."""
    if kind not in ("gp", "chebyshev"):
        raise ParameterError(f"kind must be 'gp' or 'chebyshev', got {kind!r}")
    samples, d, per_seed = np.asarray(samples, float), np.asarray(d, float), np.asarray(per_seed, float)
    mean, var, n = masked_moments(per_seed, np.isfinite(per_seed))  # (C, D)
    ok = (n > 1).ravel()
    se = np.sqrt(var / np.maximum(n, 1)).ravel()
    x, y, s = _design_points(samples, d), mean.ravel(), np.sqrt(var).ravel()
    lo = np.array([*(PARAM_RANGES[k][0] for k in NAMES), d.min()])
    hi = np.array([*(PARAM_RANGES[k][1] for k in NAMES), d.max() if len(d) > 1 else d.min() + 1.0])
    degrees = tuple(len(d) - 1 if k is None else k for k in degrees)
    while np.prod(np.add(degrees, 1)) >= 0.5 * ok.sum() and max(degrees) > 1:
        degrees = tuple(max(k - 1, 1) if k == max(degrees) else k for k in degrees)
    test_c = np.zeros(len(samples), bool)
    test_c[np.random.default_rng(seed).permutation(len(samples))[: max(1, int(round(holdout * len(samples))))]] = True
    test, train, w = np.repeat(test_c, len(d)) & ok, ~np.repeat(test_c, len(d)) & ok, 1.0 / np.maximum(se, 1e-6)
    probe = JointModel(
        kind,
        *_fit_pair(kind, x[train], y[train], s[train], w[train], lo, hi, degrees),
        lo,
        hi,
        0.0,
        None,
        samples,
        d,
        per_seed,
        {},
    )
    m_test, v_test, _ = probe.predict(jnp.asarray(x[test]))
    err = np.asarray(m_test) - y[test]
    rmse = float(np.sqrt(np.mean(err**2)))
    fit_error = {
        "kind": kind,
        "holdout_rmse": rmse,
        "holdout_max_abs": float(np.max(np.abs(err))),
        **(
            {"holdout_z_rms": float(np.sqrt(np.mean(err**2 / (np.asarray(v_test) + se[test] ** 2))))}
            if kind == "gp"
            else {}
        ),
        "n_test_points": int(test.sum()),
        "seed_se_median": float(np.median(se[ok])),
    }
    if kind == "chebyshev":
        fit_error["degrees"] = list(degrees)
    return JointModel(
        kind,
        *_fit_pair(kind, x[ok], y[ok], s[ok], w[ok], lo, hi, degrees),
        lo,
        hi,
        rmse**2 if kind == "chebyshev" else 0.0,
        pooled_correlation(per_seed),
        samples,
        d,
        per_seed,
        fit_error,
    )


def joint_posterior(
    model: JointModel,
    observed,
    d,
    *,
    observed_se=None,
    observed_n: int = 1,
    key=None,
    chains: int = 4,
    warmup: int = 1500,
    samples: int = 3000,
) -> Posterior:
    """The posterior of ``(δ, α, β)`` (uniform on Table 1's box) given ``observed`` g at death
    fractions ``d``, sampled by :func:`jaxpd.inference.mcmc.metropolis`."""
    observed, d = np.atleast_1d(np.asarray(observed, float)), np.atleast_1d(np.asarray(d, float))
    obs_var = check_observed_se(observed_se, len(observed))
    n = _check_observed_n(observed_n)
    cols = _columns(model.d, d)
    corr = jnp.asarray(model.corr[np.ix_(cols, cols)])
    mean, _, _ = masked_moments(model.per_seed, np.isfinite(model.per_seed))
    _, v_design, s_design = (
        np.asarray(t)
        for t in model.predict(jnp.asarray(_design_points(model.samples, d).reshape(len(model.samples), len(d), 4)))
    )
    sd_total = np.sqrt(s_design.max(axis=0) ** 2 / n + v_design.max(axis=0) + obs_var)
    check_observed(observed, d, mean[:, cols].T, sd_total)
    data = (model._fits(), jnp.asarray(d), jnp.asarray(observed), jnp.asarray(obs_var), corr, float(n))
    box = {k: PARAM_RANGES[k] for k in NAMES}
    key = jax.random.PRNGKey(0) if key is None else key
    draws, acc, r_hat = metropolis(
        _LOG_DENSITY[model.kind],
        model.lo[:3],
        model.hi[:3],
        key=key,
        data=data,
        chains=chains,
        warmup=warmup,
        samples=samples,
    )
    med, ci, sd, psd = _summary(NAMES, draws, box)
    likelihood = {
        "observed_n": n,
        "observed_se": np.sqrt(obs_var),
        "emulator": model.fit_error,
        "corr_across_d": model.corr[np.ix_(cols, cols)],
        "prior": {k: list(v) for k, v in box.items()},
    }
    diagnostics = {
        "sampler": "random-walk Metropolis (jax.lax.scan)",
        "chains": chains,
        "warmup": warmup,
        "samples_per_chain": samples,
        "acceptance": acc,
        "r_hat": dict(zip(NAMES, map(float, r_hat))),
        "mixed": mixed(r_hat),
        "r_hat_limit": R_HAT_LIMIT,
    }
    return Posterior(NAMES, med, ci, sd, psd, None, None, draws, observed, d, likelihood, diagnostics)
