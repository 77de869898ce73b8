"""Gaussian-process emulator of a simulation output, in JAX (the paper's future work: a cheap
surrogate mapping the input parameters, and an instance of noise, to ``g``).

A zero-mean GP prior on the standardised output ``(y − ȳ) / s_y`` over inputs scaled to the unit
box, ``u = (x − a) / (b − a)``, with an ARD kernel

    k(u, u') = σ_f² ρ(r),   r² = Σ_i (u_i − u'_i)² / ℓ_i²,

``ρ(r) = exp(−r²/2)`` (``"rbf"``) or ``(1 + √5 r + 5 r²/3) exp(−√5 r)`` (``"matern52"``), and
Gaussian observation noise ``σ_n²`` (the nugget: what the smooth part cannot follow, such as the
jumps of one seed's ``g``, goes there or into short length scales, as the likelihood decides). The
hyperparameters ``ℓ, σ_f², σ_n²`` maximise the
log marginal likelihood (Rasmussen & Williams 2006, Eq. 2.30)

    log p(y | X) = −½ yᵀ K_y⁻¹ y − ½ log |K_y| − n/2 log 2π,   K_y = K + σ_n² I,

by L-BFGS-B on their logarithms (within fixed boxes) from a few starts, on the jitted value and
gradient of the likelihood. The predictive mean and variance are
Eqs. 2.25–2.26, ``m(x) = k(x, X) K_y⁻¹ y`` and ``v(x) = k(x, x) − k(x, X) K_y⁻¹ k(X, x)``.
Everything is a pure function of a :class:`GP` pytree, jit-able and differentiable in ``x``
(DGSM); :func:`gp_sample_paths` draws whole posterior functions (random Fourier features with
pathwise conditioning, Wilson et al. 2020) so that an index computed on a large design can carry
the emulator's own uncertainty.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..checks import ParameterError, is_integer

__all__ = ["GP", "KERNELS", "covariance", "fit_gp", "gp_mean", "gp_predict", "gp_loo", "gp_sample_paths"]

KERNELS = ("rbf", "matern52")
_JITTER = 1e-8  # added to the diagonal (standardised units) so that K_y stays positive definite
_LOG_LS = (np.log(1e-2), np.log(1e2))  # length scales in the unit box
_LOG_SN2 = (np.log(1e-8), np.log(1.0))  # noise variance in standardised units


class GP(NamedTuple):
    """A fitted GP: training inputs in the unit box ``U (n, D)``, the Cholesky factor ``L`` of
    ``K_y`` and ``w = K_y⁻¹ y_std``, hyperparameters ``log_ls (D,)``, ``log_sf2``, ``log_sn2``
    (standardised units), the box ``lo``, ``width`` ``(D,)``, the output's ``y_mean``, ``y_scale``
    and ``matern`` (1.0 for ``"matern52"``, 0.0 for ``"rbf"``, a number so that the tuple is an
    ordinary pytree). ``y_std`` keeps the standardised training outputs for path sampling."""

    U: jnp.ndarray
    L: jnp.ndarray
    w: jnp.ndarray
    y_std: jnp.ndarray
    log_ls: jnp.ndarray
    log_sf2: jnp.ndarray
    log_sn2: jnp.ndarray
    lo: jnp.ndarray
    width: jnp.ndarray
    y_mean: jnp.ndarray
    y_scale: jnp.ndarray
    matern: jnp.ndarray

    @property
    def length_scales(self) -> np.ndarray:
        """ARD length scales in the input's own units."""
        return np.asarray(jnp.exp(self.log_ls) * self.width)

    @property
    def noise_variance(self) -> float:
        """σ_n² in the output's own units."""
        return float(jnp.exp(self.log_sn2) * self.y_scale**2)


def _rho(r2, matern):
    """The kernel's correlation at squared scaled distance ``r2``. The Matérn branch takes the root
    of ``max(r2, tiny)``, so its derivative at ``r = 0`` is 0 (as ρ's is), never NaN."""
    r = jnp.sqrt(jnp.maximum(r2, 1e-30))
    m52 = (1.0 + jnp.sqrt(5.0) * r + 5.0 / 3.0 * r2) * jnp.exp(-jnp.sqrt(5.0) * r)
    return jnp.where(matern > 0.5, m52, jnp.exp(-0.5 * r2))


def covariance(A, B, log_ls, log_sf2, matern):
    """The kernel matrix ``k(A_i, B_j) = σ_f² ρ(‖(A_i − B_j) / ℓ‖²)`` (squared exponential, or
    Matérn 5/2 when ``matern``) between points in the unit box, with log length scales ``log_ls``
    and log signal variance ``log_sf2``."""
    ls = jnp.exp(log_ls)
    diff = A[:, None, :] / ls - B[None, :, :] / ls
    return jnp.exp(log_sf2) * _rho(jnp.sum(diff**2, axis=-1), matern)


def _clip(theta):
    log_ls, log_sf2, log_sn2 = theta
    return jnp.clip(log_ls, *_LOG_LS), jnp.clip(log_sf2, -6.0, 6.0), jnp.clip(log_sn2, *_LOG_SN2)


def _log_marginal_likelihood(theta, U, y, matern, fixed_sn2=-1.0, mask=None):
    """Eq. 2.30 of Rasmussen & Williams for ``theta = (log_ls, log_sf2, log_sn2)`` (clipped to
    their ranges), unit-box inputs ``U`` and standardised outputs ``y``; ``fixed_sn2 >= 0``
    replaces the noise variance. ``mask`` (1 for a point, 0 for padding) makes padded rows an
    identity block with ``y = 0``, which leaves the likelihood of the real points unchanged (so
    one compiled fit serves every training size up to the padded one)."""
    log_ls, log_sf2, log_sn2 = _clip(theta)
    sn2 = jnp.where(fixed_sn2 >= 0, fixed_sn2, jnp.exp(log_sn2))
    mask = jnp.ones(len(U)) if mask is None else mask
    K = covariance(U, U, log_ls, log_sf2, matern) * mask[:, None] * mask[None, :]
    K = K + jnp.diag(jnp.where(mask > 0, sn2 + _JITTER, 1.0))
    L = jnp.linalg.cholesky(K)
    a = jax.scipy.linalg.cho_solve((L, True), y * mask)
    return -0.5 * (y * mask) @ a - jnp.sum(jnp.log(jnp.diag(L))) - 0.5 * jnp.sum(mask) * jnp.log(2 * jnp.pi)


_PAD = 64  # training sizes are padded to a multiple of this inside the fit (one compilation each)


def _check_X(X, name, D=None) -> np.ndarray:
    X = np.asarray(X, dtype=float)
    if X.ndim != 2 or X.shape[0] < 1 or X.shape[1] < 1:
        raise ParameterError(f"{name} must be a 2-D array (n, D) with n >= 1, got shape {X.shape}")
    if D is not None and X.shape[1] != D:
        raise ParameterError(f"{name} must have D = {D} columns (as the training inputs), got {X.shape[1]}")
    if not np.isfinite(X).all():
        raise ParameterError(f"{name} must be finite (drop failed simulations before fitting)")
    return X


def _check_fit_args(X, y, bounds, noise, kernel, steps, restarts):
    X = _check_X(X, "X")
    y = np.asarray(y, dtype=float)
    if y.shape != (len(X),):
        raise ParameterError(f"y must have shape ({len(X)},) to match X, got {y.shape}")
    if len(X) < 2:
        raise ParameterError(f"X must hold at least 2 training points, got {len(X)}")
    if not np.isfinite(y).all():
        raise ParameterError("y must be finite (drop failed simulations before fitting)")
    if bounds is None:
        bounds = np.stack([X.min(axis=0), X.max(axis=0)], axis=1)
    bounds = np.asarray(bounds, dtype=float)
    if bounds.shape != (X.shape[1], 2) or not np.isfinite(bounds).all() or not (bounds[:, 1] > bounds[:, 0]).all():
        raise ParameterError(
            f"bounds must be {X.shape[1]} finite pairs (a_i, b_i) with a_i < b_i, got {bounds.tolist()}"
        )
    if noise is not None and not (np.isfinite(noise) and 0 <= noise <= 1):
        raise ParameterError(f"noise must be None (fitted) or a variance in [0, 1] (standardised units), got {noise!r}")
    if kernel not in KERNELS:
        raise ParameterError(f"kernel must be one of {KERNELS}, got {kernel!r}")
    for name, v, low in (("steps", steps, 1), ("restarts", restarts, 1)):
        if not is_integer(v) or v < low:
            raise ParameterError(f"{name} must be an integer >= {low}, got {v!r}")
    return X, y, bounds


def fit_gp(
    X, y, bounds=None, *, noise: float | None = None, kernel: str = "matern52", steps: int = 200, restarts: int = 3
) -> GP:
    """Fit a GP to training inputs ``X (n, D)`` and outputs ``y (n,)``.

    ``bounds (D, 2)``: the input box ``[a_i, b_i]`` mapped to the unit box (default: the data's
    range). ``noise``: ``None`` fits the nugget ``σ_n²`` (standardised units, in [1e-8, 1]); a
    number fixes it (``0`` interpolates). ``restarts`` starts of L-BFGS-B (at most ``steps``
    iterations each) from length scales spread in [0.2, 1] of the box; the start with the
    highest marginal likelihood is kept. Bad arguments raise :class:`ParameterError` naming them."""
    X, y, bounds = _check_fit_args(X, y, bounds, noise, kernel, steps, restarts)
    lo, width = bounds[:, 0], bounds[:, 1] - bounds[:, 0]
    U = jnp.asarray((X - lo) / width)
    y_mean = float(y.mean())
    y_scale = float(y.std()) or 1.0
    ys = jnp.asarray((y - y_mean) / y_scale)
    matern = jnp.asarray(1.0 if kernel == "matern52" else 0.0)
    fixed = -1.0 if noise is None else float(noise)
    n, D = X.shape
    ls0 = np.log(np.linspace(0.2, 1.0, restarts)) if restarts > 1 else np.log([0.5])
    starts = [np.r_[np.full(D, ell), 0.0, np.log(1e-2)] for ell in ls0]
    pad = (-n) % _PAD
    Up = jnp.pad(U, ((0, pad), (0, 0)), constant_values=0.5)
    mask = jnp.asarray(np.r_[np.ones(n), np.zeros(pad)])
    best = _optimise(starts, Up, jnp.pad(ys, (0, pad)), mask, matern, jnp.asarray(fixed), int(steps))
    log_ls, log_sf2, log_sn2 = _clip(best)
    if noise is not None:
        log_sn2 = jnp.log(jnp.maximum(jnp.asarray(fixed), 1e-300))
    K = covariance(U, U, log_ls, log_sf2, matern) + (jnp.exp(log_sn2) + _JITTER) * jnp.eye(n)
    L = jnp.linalg.cholesky(K)
    w = jax.scipy.linalg.cho_solve((L, True), ys)
    return GP(
        U,
        L,
        w,
        ys,
        log_ls,
        log_sf2,
        log_sn2,
        jnp.asarray(lo),
        jnp.asarray(width),
        jnp.asarray(y_mean),
        jnp.asarray(y_scale),
        matern,
    )


@jax.jit
def _nll_and_grad(flat, U, ys, mask, matern, fixed):
    def nll(flat):
        theta = (flat[:-2], flat[-2], flat[-1])
        return -_log_marginal_likelihood(theta, U, ys, matern, fixed, mask)

    value, grad = jax.value_and_grad(nll)(flat)
    ok = jnp.isfinite(value) & jnp.all(jnp.isfinite(grad))
    return jnp.where(ok, value, 1e10), jnp.where(ok, grad, 0.0)


def _optimise(starts, U, ys, mask, matern, fixed, steps):
    """Minimise the negative log marginal likelihood from each start by L-BFGS-B (scipy) on the
    jitted value and gradient, within the clip box of the log-parameters; the best start wins."""
    from scipy.optimize import minimize

    D = U.shape[1]
    box = [_LOG_LS] * D + [(-6.0, 6.0), _LOG_SN2]
    best = None
    for x0 in starts:
        res = minimize(
            lambda f: tuple(np.asarray(a, dtype=float) for a in _nll_and_grad(f, U, ys, mask, matern, fixed)),
            x0,
            jac=True,
            method="L-BFGS-B",
            bounds=box,
            options={"maxiter": steps},
        )
        if best is None or res.fun < best.fun:
            best = res
    return jnp.asarray(best.x[:-2]), jnp.asarray(best.x[-2]), jnp.asarray(best.x[-1])


def _scaled(gp: GP, X):
    X = jnp.asarray(X)
    if X.ndim != 2 or X.shape[1] != gp.U.shape[1]:
        raise ParameterError(f"X must have shape (m, {gp.U.shape[1]}), got {X.shape}")
    return (X - gp.lo) / gp.width


def gp_mean(gp: GP, X) -> jnp.ndarray:
    """Predictive mean ``m(x)`` (Eq. 2.25) at ``X (m, D)``, in the output's units; differentiable
    in ``X`` (``jax.grad`` of a sum gives the gradient field used by DGSM)."""
    Ks = covariance(_scaled(gp, X), gp.U, gp.log_ls, gp.log_sf2, gp.matern)
    return gp.y_mean + gp.y_scale * (Ks @ gp.w)


def gp_predict(gp: GP, X, observed: bool = False):
    """Predictive mean and variance (Eqs. 2.25–2.26) at ``X (m, D)``: the variance of the latent
    function, or with ``observed`` that of a new observation (``+ σ_n²`` and the jitter, as in
    ``K_y``), in the output's units."""
    U = _scaled(gp, X)
    Ks = covariance(U, gp.U, gp.log_ls, gp.log_sf2, gp.matern)
    v = jax.scipy.linalg.solve_triangular(gp.L, Ks.T, lower=True)
    var = jnp.exp(gp.log_sf2) - jnp.sum(v**2, axis=0)
    var = jnp.maximum(var, 0.0) + jnp.where(observed, jnp.exp(gp.log_sn2) + _JITTER, 0.0)
    return gp.y_mean + gp.y_scale * (Ks @ gp.w), gp.y_scale**2 * var


def gp_loo(gp: GP, groups=None):
    """Leave-one-out predictions at the training points for the fitted hyperparameters
    (Rasmussen & Williams Eq. 5.12): ``μ_i = y_i − [K_y⁻¹ y]_i / [K_y⁻¹]_ii`` and the variance of
    the held-out observation ``σ_i² = 1 / [K_y⁻¹]_ii``, in the output's units; no refit.

    ``groups`` (n,) leaves out a whole group at a time instead (a Saltelli block, whose points
    differ in one input each, so that one of them predicts the next too well): for the group
    ``B``, ``μ_B = y_B − ([K_y⁻¹]_BB)⁻¹ [K_y⁻¹ y]_B`` and the variances are the diagonal of
    ``([K_y⁻¹]_BB)⁻¹``."""
    Kinv = jax.scipy.linalg.cho_solve((gp.L, True), jnp.eye(len(gp.U)))
    if groups is None:
        d = jnp.diag(Kinv)
        return gp.y_mean + gp.y_scale * (gp.y_std - gp.w / d), gp.y_scale**2 / d
    groups = np.asarray(groups)
    if groups.shape != (len(gp.U),):
        raise ParameterError(f"groups must have one entry per training point ({len(gp.U)}), got shape {groups.shape}")
    Kinv, w, y = np.asarray(Kinv), np.asarray(gp.w), np.asarray(gp.y_std)
    mean, var = np.empty(len(y)), np.empty(len(y))
    for b in np.unique(groups):
        idx = np.flatnonzero(groups == b)
        cov = np.linalg.inv(Kinv[np.ix_(idx, idx)])
        mean[idx], var[idx] = y[idx] - cov @ w[idx], np.diag(cov)
    return gp.y_mean + gp.y_scale * jnp.asarray(mean), gp.y_scale**2 * jnp.asarray(var)


def gp_sample_paths(gp: GP, X, key, n_draws: int = 64, n_features: int = 2048) -> jnp.ndarray:
    """``n_draws`` functions drawn from the GP posterior, evaluated at ``X (m, D)`` → ``(n_draws, m)``.

    Pathwise conditioning (Wilson et al. 2020, Eq. 13): ``f*(x) = f(x) + k(x, X) K_y⁻¹ (y − f(X) − ε)``
    with ``f`` a prior draw by ``n_features`` random Fourier features (spectral density Gaussian for
    ``"rbf"``, Student-t with 5 degrees of freedom for ``"matern52"``) and ``ε ~ N(0, σ_n² I)``.
    The draws are consistent across any number of points ``m`` at cost ``O(m n_features)``, so a
    Saltelli design of tens of thousands of points costs no ``m × m`` matrix."""
    if not is_integer(n_draws) or n_draws < 1:
        raise ParameterError(f"n_draws must be an integer >= 1, got {n_draws!r}")
    if not is_integer(n_features) or n_features < 1:
        raise ParameterError(f"n_features must be an integer >= 1, got {n_features!r}")
    U = _scaled(gp, X)
    keys = jax.random.split(key, n_draws)
    return jnp.stack([_path(gp, U, k, int(n_features)) for k in keys])


_BLOCK = 4096  # points per block of the prior draw (bounds the m × n_features cosine matrix)


@functools.partial(jax.jit, static_argnums=(3,))
def _path(gp, U, key, n_features):
    D = gp.U.shape[1]
    k1, k2, k3, k4, k5 = jax.random.split(key, 5)
    z = jax.random.normal(k1, (n_features, D))
    chi = 2.0 * jax.random.gamma(k2, 2.5, (n_features, 1))  # χ² with 5 degrees of freedom
    omega = jnp.where(gp.matern > 0.5, z * jnp.sqrt(5.0 / chi), z) / jnp.exp(gp.log_ls)
    phase = jax.random.uniform(k3, (n_features,), maxval=2 * jnp.pi)
    weights = jax.random.normal(k4, (n_features,))
    amp = jnp.sqrt(2.0 * jnp.exp(gp.log_sf2) / n_features)

    def prior(A):
        m = A.shape[0]
        b = min(m, _BLOCK)
        blocks = jnp.pad(A, ((0, (-m) % b), (0, 0))).reshape(-1, b, D)
        f = jax.lax.map(lambda B: amp * (jnp.cos(B @ omega.T + phase) @ weights), blocks)
        return f.reshape(-1)[:m]

    eps = jnp.sqrt(jnp.exp(gp.log_sn2) + _JITTER) * jax.random.normal(k5, (len(gp.U),))
    coef = jax.scipy.linalg.cho_solve((gp.L, True), gp.y_std - prior(gp.U) - eps)
    Ks = covariance(U, gp.U, gp.log_ls, gp.log_sf2, gp.matern)
    return gp.y_mean + gp.y_scale * (prior(U) + Ks @ coef)
