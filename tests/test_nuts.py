"""The NUTS sampler and its diagnostics on densities whose answer is known: a correlated 4-D
Gaussian (mean and covariance), the same Gaussian truncated to a box (every draw inside, the
truncated moments), chains that cannot mix (R̂ must say so), and every refusal before anything
compiles.

All of them are one family, a mixture of two Gaussians whose means, precision and weights are
the sampler's ``data``, so the whole file compiles the sampler once (compiling it is most of the
cost). Tolerances are Monte Carlo standard errors from the bulk ESS: a mean within 4 se, a
covariance within 5 se (for a Gaussian, var(S_ij) ≈ (Σ_ii Σ_jj + Σ_ij²) / ESS)."""

import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.stats import truncnorm

from jaxpd import ParameterError
from jaxpd.inference import nuts
from jaxpd.inference.diagnostics import MIN_ESS_PER_CHAIN, R_HAT_LIMIT, bulk_ess, split_r_hat
from jaxpd.inference.nuts import sample_nuts

MEAN = np.array([1.0, -1.0, 0.0, 2.0])
COV = np.array([[1.0, 0.8, 0.0, 0.0], [0.8, 1.0, 0.3, 0.0], [0.0, 0.3, 2.0, -0.5], [0.0, 0.0, -0.5, 0.5]])
CHAINS, WARMUP, DRAWS = 4, 500, 2000


def two_gaussians(x, data):
    """log(w₁ N(x; m₁, P⁻¹) + w₂ N(x; m₂, P⁻¹)) up to a constant; ``data = (means (2, k), P, log w (2,))``."""
    means, precision, log_w = data
    r = x - means
    return jax.scipy.special.logsumexp(log_w - 0.5 * jnp.einsum("ci,ij,cj->c", r, precision, r))


def one_gaussian(mean, cov):
    return np.stack([mean, mean]), np.linalg.inv(cov), np.log([0.5, 0.5])


def _sample(starts, key, data, bounds=None):
    return sample_nuts(two_gaussians, starts, WARMUP, DRAWS, jax.random.key(key), bounds=bounds, data=data)


def _check_mixed(result):
    assert result.samples.shape == (CHAINS, DRAWS, 4)
    assert np.all(result.r_hat < R_HAT_LIMIT), result.r_hat
    assert np.all(result.ess > MIN_ESS_PER_CHAIN * CHAINS), result.ess
    assert result.divergences == 0 and 0.6 < result.acceptance < 0.99 and result.problems() == []
    assert result.step_size.shape == (CHAINS,) and np.all(result.step_size > 0)


@pytest.fixture(scope="module")
def compiled_before():
    return nuts._run._cache_size()


def test_a_correlated_gaussian(compiled_before):
    starts = MEAN + 2.0 * np.random.default_rng(0).standard_normal((CHAINS, 4))  # dispersed starts
    result = _sample(starts, 0, one_gaussian(MEAN, COV))
    _check_mixed(result)
    x = result.samples.reshape(-1, 4)
    sd = np.sqrt(np.diag(COV))
    np.testing.assert_array_less(np.abs(x.mean(axis=0) - MEAN), 4 * sd / np.sqrt(result.ess))
    cov_se = np.sqrt((np.outer(np.diag(COV), np.diag(COV)) + COV**2) / result.ess.min())
    np.testing.assert_array_less(np.abs(np.cov(x.T) - COV), 5 * cov_se)


def test_a_gaussian_truncated_to_a_box_stays_inside_with_the_truncated_moments(compiled_before):
    """Independent N(m_i, s_i²) on boxes from 0.5 sd below the mean to 3 above (mass piled at the
    lower edge), ±1 sd, wholly below the mean (the density rising to the upper edge), and none."""
    sd = np.array([1.0, 0.5, 2.0, 1.0])
    a, b = np.array([-0.5, -1.0, -3.0, -np.inf]), np.array([3.0, 1.0, -1.0, np.inf])  # in sd from the mean
    bounds = np.stack([MEAN + a * sd, MEAN + b * sd], axis=1)
    starts = MEAN + sd * np.random.default_rng(1).uniform(np.maximum(a, -3), np.minimum(b, 3), (CHAINS, 4))
    result = _sample(starts, 1, one_gaussian(MEAN, np.diag(sd**2)), bounds=bounds)
    _check_mixed(result)
    x = result.samples.reshape(-1, 4)
    assert np.all((x > bounds[:, 0]) & (x < bounds[:, 1]))
    mean, var = truncnorm.stats(a, b, loc=MEAN, scale=sd, moments="mv")
    np.testing.assert_array_less(np.abs(x.mean(axis=0) - mean), 4 * np.sqrt(var / result.ess))
    np.testing.assert_allclose(x.std(axis=0), np.sqrt(var), rtol=0.05)


def test_chains_in_separate_modes_fail_the_diagnostics(compiled_before):
    """Two narrow modes 20 sd apart, two chains started in each: no chain can cross, so R̂ is far
    above 1.01 and the problems name it."""
    means = np.stack([np.full(4, 3.0), np.full(4, -3.0)])
    starts = np.repeat(means, 2, axis=0)
    result = _sample(starts, 2, (means, np.eye(4) / 0.3**2, np.log([0.5, 0.5])))
    chain_means = result.samples[:, :, 0].mean(axis=1)
    assert np.all(chain_means[:2] > 2) and np.all(chain_means[2:] < -2)
    assert np.all(result.r_hat > 1.5)
    assert re.fullmatch(
        r"the chains did not mix: R-hat of (alpha|beta|d|nu) = \d\.\d{3} > 1\.01 \(4 of 4 names above\): they may "
        r"sit in different modes, so the intervals may miss one",
        result.problems(names=["alpha", "beta", "d", "nu"])[0],
    )


def test_the_three_runs_compiled_once(compiled_before):
    """Other observations, a box or none: all are ``data`` and traced bounds, no recompile."""
    assert nuts._run._cache_size() == compiled_before + 1


def test_the_one_r_hat_is_arviz_stats_rank_normalised_split_r_hat():
    """The package's own R̂ (numpy and scipy, so the random walk needs no extra) is arviz-stats'."""
    from arviz_stats.base import array_stats

    rng = np.random.default_rng(5)
    x = rng.standard_normal((4, 500, 3))
    x[:, :, 2] += 0.3 * np.arange(4)[:, None]  # one dimension's chains apart
    want = array_stats.rhat(x, chain_axis=0, draw_axis=1, method="rank")
    np.testing.assert_allclose(split_r_hat(x), want, rtol=1e-10)


def test_the_diagnostics_on_independent_and_on_shifted_draws():
    x = np.random.default_rng(4).standard_normal((4, 1000, 2))
    assert np.all(split_r_hat(x) < 1.01) and np.all(np.abs(bulk_ess(x) / 4000 - 1) < 0.2)
    x[0] += 1.0  # one chain off by one sd
    assert np.all(split_r_hat(x) > 1.05)
    trend = x[1:] + np.linspace(0, 3, 1000)[None, :, None]  # every chain drifting: the split sees it
    assert np.all(split_r_hat(trend) > 1.05)


def _flat(x):
    return -0.5 * jnp.sum(x**2)


GOOD = dict(logdensity=_flat, initial_positions=np.full((2, 2), 0.5), n_warmup=20, n_samples=10, key=jax.random.key(0))


@pytest.mark.parametrize(
    "change, message",
    [
        (dict(logdensity="not a function"), "logdensity must be a function"),
        (dict(initial_positions=np.zeros(3)), r"initial_positions must be an array \(chains, dim\) with chains >= 2"),
        (dict(initial_positions=np.zeros((1, 3))), "chains >= 2"),
        (dict(initial_positions=np.array([[0.0, np.nan], [0.0, 0.0]])), "initial_positions must be finite"),
        (dict(initial_positions=np.array([["a", "b"], ["c", "d"]])), "initial_positions must hold real numbers"),
        (dict(n_warmup=5), "n_warmup must be an integer >= 20, got 5"),
        (dict(n_samples=2.5), "n_samples must be an integer >= 10"),
        (dict(key=0), r"key must be one JAX random key \(jax.random.key\(seed\)\)"),
        (dict(key=jax.random.split(jax.random.key(0), 3)), "key must be one JAX random key"),
        (dict(target_acceptance=1.0), r"target_acceptance must be a number in \(0, 1\), got 1.0"),
        (dict(bounds=np.zeros((3, 2))), r"bounds must be \(dim, 2\) = \(2, 2\)"),
        (dict(bounds=[[0, 1], [1, 1]]), r"bounds\[1\] must be finite with lo < hi .*got \[1.0, 1.0\]"),
        (
            dict(bounds=[[0, 1], [0, np.inf]]),
            r"bounds\[1\] must be finite with lo < hi \(or \[-inf, inf\]: unbounded\)",
        ),
        (
            dict(bounds=[[0, 1], [0, 0.5]]),
            r"initial_positions\[0, 1\] = 0.5 must lie strictly inside bounds\[1\] = \(0.0, 0.5\)",
        ),
        (dict(logdensity=lambda x: jnp.where(x[0] > 0, -jnp.inf, 0.0)), "logdensity must be finite at every start"),
        (dict(logdensity=lambda x: x), "logdensity must return one number per position"),
    ],
)
def test_bad_arguments_are_refused_before_anything_compiles(change, message):
    compiled = nuts._run._cache_size()
    with pytest.raises(ParameterError, match=message):
        sample_nuts(**(GOOD | change))
    assert nuts._run._cache_size() == compiled


def test_progress_shows_warm_up_then_sampling_and_changes_no_number(capsys):
    """``progress=True``: a bar of every chain's warm-up steps, then one of its draws, on stderr;
    the draws are those of the run without it (the callback only counts). Off: no bar."""
    starts, data = MEAN + np.zeros((CHAINS, 4)), one_gaussian(MEAN, COV)
    quiet = _sample(starts, 3, data)  # the file's compilation
    assert "NUTS" not in capsys.readouterr().err
    shown = sample_nuts(two_gaussians, starts, WARMUP, DRAWS, jax.random.key(3), data=data, progress=True)
    err = capsys.readouterr().err
    warm, draws = f"{CHAINS * WARMUP}/{CHAINS * WARMUP}", f"{CHAINS * DRAWS}/{CHAINS * DRAWS}"
    assert re.search(f"NUTS warm-up: 100%.*{warm}", err) and re.search(f"NUTS sampling: 100%.*{draws}", err), err
    assert err.index("NUTS warm-up") < err.index("NUTS sampling")
    np.testing.assert_array_equal(shown.samples, quiet.samples)
    assert nuts._ACTIVE is None  # the bar is closed and detached after the run
