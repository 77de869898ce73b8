"""The GP emulator: fits analytic functions, interpolates without noise, AD gradients against
finite differences, posterior paths against the predictive moments, refusals."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxpd  # noqa: F401  (64-bit mode)
from jaxpd.inference.gp import KERNELS, fit_gp, gp_mean, gp_predict, gp_sample_paths
from jaxpd.model.params import ParameterError

BOUNDS = [[1.0, 2.0], [-1.0, 1.0], [0.0, 10.0]]  # the last input enters nothing


def f(X):
    X = np.asarray(X)
    return np.sin(3.0 * X[:, 0]) + 0.5 * X[:, 1] ** 2


def design(n, seed):
    rng = np.random.default_rng(seed)
    lo, hi = np.array(BOUNDS).T
    return lo + (hi - lo) * rng.uniform(size=(n, 3))


@pytest.fixture(scope="module")
def fitted():
    X = design(50, 0)
    return X, {k: fit_gp(X, f(X), BOUNDS, kernel=k) for k in KERNELS}


@pytest.mark.parametrize("kernel", KERNELS)
def test_fits_an_analytic_function(fitted, kernel):
    _, gps = fitted
    gp = gps[kernel]
    Xt = design(400, 1)
    mean, var = gp_predict(gp, Xt)
    rmse = float(np.sqrt(np.mean((np.asarray(mean) - f(Xt)) ** 2)))
    assert rmse < 0.05 * f(Xt).std()
    assert np.all(np.asarray(var) >= 0)
    # ARD: the input that enters nothing gets the longest length scale (relative to its box)
    rel = gp.length_scales / (np.array(BOUNDS)[:, 1] - np.array(BOUNDS)[:, 0])
    assert rel[2] > 3 * max(rel[0], rel[1])


def test_no_noise_interpolates_with_zero_variance():
    X = design(30, 2)
    y = f(X)
    gp = fit_gp(X, y, BOUNDS, noise=0.0)
    mean, var = gp_predict(gp, X)
    assert np.max(np.abs(np.asarray(mean) - y)) < 1e-4 * y.std()
    assert np.max(np.asarray(var)) < 1e-6 * y.var()
    # away from the data the variance is not 0
    assert np.max(np.asarray(gp_predict(gp, design(50, 3))[1])) > 1e-4 * np.max(np.asarray(var)) + 1e-12


@pytest.mark.parametrize("kernel", KERNELS)
def test_gradient_matches_finite_differences(fitted, kernel):
    X, gps = fitted
    gp = gps[kernel]
    pts = jnp.asarray(np.vstack([design(3, 4), X[:1]]))  # including a training point (r = 0)
    grad = jax.vmap(jax.grad(lambda x: gp_mean(gp, x[None])[0]))(pts)
    assert np.isfinite(np.asarray(grad)).all()
    h = 1e-5
    for j in range(3):
        e = np.zeros(3)
        e[j] = h * (BOUNDS[j][1] - BOUNDS[j][0])
        fd = (np.asarray(gp_mean(gp, pts + e)) - np.asarray(gp_mean(gp, pts - e))) / (2 * e[j])
        np.testing.assert_allclose(np.asarray(grad[:, j]), fd, rtol=1e-4, atol=1e-6)


def test_jit_gives_the_same_numbers(fitted):
    _, gps = fitted
    gp = gps["matern52"]
    Xt = jnp.asarray(design(20, 5))
    np.testing.assert_allclose(np.asarray(jax.jit(gp_mean)(gp, Xt)), np.asarray(gp_mean(gp, Xt)), rtol=1e-8)


def test_posterior_paths_match_the_predictive_moments():
    X = design(40, 6)
    y = f(X) + 0.1 * np.random.default_rng(7).normal(size=len(X))
    gp = fit_gp(X, y, BOUNDS)
    assert 0.003 < gp.noise_variance < 0.03  # the 0.01 put in
    Xt = design(200, 8)
    mean, var = (np.asarray(a) for a in gp_predict(gp, Xt))
    paths = np.asarray(gp_sample_paths(gp, Xt, jax.random.key(0), n_draws=120, n_features=512))
    assert paths.shape == (120, 200)
    assert np.max(np.abs(paths.mean(0) - mean) / np.sqrt(var)) < 0.4  # 120 draws: 0.09 per point
    assert 0.8 < np.mean(paths.var(0) / var) < 1.2
    # the observed-noise interval covers noisy held-out data most of the time (σ_n² from 40 points is low by up to half)
    yt = f(Xt) + 0.1 * np.random.default_rng(9).normal(size=len(Xt))
    _, var_obs = gp_predict(gp, Xt, observed=True)
    assert 0.75 < np.mean(np.abs(yt - mean) < 1.96 * np.sqrt(np.asarray(var_obs))) <= 1.0


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"X": np.ones(5)}, "X"),
        ({"X": np.full((4, 3), np.nan)}, "X"),
        ({"y": np.ones(3)}, "y"),
        ({"y": np.array([1.0, np.nan, 2.0, 3.0])}, "y"),
        ({"bounds": [[0, 1], [1, 0], [0, 1]]}, "bounds"),
        ({"bounds": [[0, 1]]}, "bounds"),
        ({"noise": -1.0}, "noise"),
        ({"kernel": "cubic"}, "kernel"),
        ({"steps": 0}, "steps"),
        ({"restarts": 1.5}, "restarts"),
    ],
)
def test_refusals_name_the_argument(kwargs, name):
    args = {"X": design(4, 0), "y": np.arange(4.0), "bounds": BOUNDS} | kwargs
    with pytest.raises(ParameterError, match=name):
        fit_gp(args.pop("X"), args.pop("y"), args.pop("bounds"), **args)


def test_prediction_refuses_the_wrong_width(fitted):
    _, gps = fitted
    with pytest.raises(ParameterError, match="X"):
        gp_mean(gps["rbf"], np.ones((2, 2)))
    with pytest.raises(ParameterError, match="n_draws"):
        gp_sample_paths(gps["rbf"], np.ones((2, 3)), jax.random.key(0), n_draws=0)


def test_leave_one_out_equals_refitting_without_the_point(fitted):
    """Eq. 5.12 against the explicit computation with the same hyperparameters."""
    from jaxpd.inference.gp import GP, covariance, gp_loo

    X, gps = fitted
    gp = gps["rbf"]
    mean, var = (np.asarray(a) for a in gp_loo(gp))
    i = 7
    keep = np.arange(len(X)) != i
    U = gp.U[keep]
    K = covariance(U, U, gp.log_ls, gp.log_sf2, gp.matern) + (jnp.exp(gp.log_sn2) + 1e-8) * jnp.eye(len(U))
    L = jnp.linalg.cholesky(K)
    w = jax.scipy.linalg.cho_solve((L, True), gp.y_std[keep])
    sub = GP(U, L, w, gp.y_std[keep], *gp[4:])
    m_i, v_i = gp_predict(sub, X[i : i + 1], observed=True)
    np.testing.assert_allclose(mean[i], float(m_i[0]), rtol=1e-6)
    np.testing.assert_allclose(var[i], float(v_i[0]), rtol=1e-4)


def test_leaving_a_group_out_equals_refitting_without_it(fitted):
    """The block form of Eq. 5.12 (a Saltelli block held out at once) against the explicit
    prediction from the other points with the same hyperparameters; it differs from one-by-one."""
    from jaxpd.inference.gp import GP, covariance, gp_loo

    X, gps = fitted
    gp = gps["rbf"]
    groups = np.arange(len(X)) // 4
    mean, var = (np.asarray(a) for a in gp_loo(gp, groups))
    out = groups == 1
    U = gp.U[~out]
    K = covariance(U, U, gp.log_ls, gp.log_sf2, gp.matern) + (jnp.exp(gp.log_sn2) + 1e-8) * jnp.eye(len(U))
    L = jnp.linalg.cholesky(K)
    w = jax.scipy.linalg.cho_solve((L, True), gp.y_std[~out])
    sub = GP(U, L, w, gp.y_std[~out], *gp[4:])
    m_b, v_b = gp_predict(sub, X[out], observed=True)
    np.testing.assert_allclose(mean[out], np.asarray(m_b), rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(var[out], np.asarray(v_b), rtol=1e-4)
    assert not np.allclose(mean[out], np.asarray(gp_loo(gp)[0])[out], rtol=1e-6)
    with pytest.raises(ParameterError, match="groups"):
        gp_loo(gp, groups[:-1])
