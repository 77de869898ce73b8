"""Posterior of α and of (δ, α, β): the likelihood against analytic cases, the sampler against a
known Gaussian, every refusal, and small end-to-end runs (rings 2; the coverage study is
benchmarks/posterior.py)."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.stats import multivariate_normal, norm

from jaxpd import ParameterError, Settings
from jaxpd.cli import main
from jaxpd.inference.calibrate import AlphaFit, PosteriorRequest, calibrate
from jaxpd.inference.design_posterior import posterior_from_emulator
from jaxpd.inference.diagnostics import mixed
from jaxpd.inference.emulator import emulator_from_simulations
from jaxpd.inference.mcmc import metropolis
from jaxpd.inference.observations import check_posterior_args, g_curve
from jaxpd.inference.posterior import alpha_model, alpha_posterior, grid_posterior, log_likelihood
from jaxpd.inference.sampling import Sampler
from jaxpd.inference.surrogate import seed_means
from jaxpd.studies.runner import RunOptions
from jaxpd.studies.seeds import SeedMeans, seed_spread

S = Settings(rings=2)


def test_log_likelihood_is_the_multivariate_normal():
    mean, sd = np.array([0.1, -0.2, 0.05]), np.array([0.03, 0.05, 0.04])
    corr = np.array([[1.0, 0.6, 0.3], [0.6, 1.0, 0.5], [0.3, 0.5, 1.0]])
    y, ev, ov, n = np.array([0.12, -0.25, 0.0]), 1e-4, np.array([4e-4, 1e-4, 0.0]), 3
    cov = corr * np.outer(sd, sd) / n + np.diag(ev + ov)
    got = float(log_likelihood(mean, sd, corr, ev, y, ov, n))
    assert got == pytest.approx(multivariate_normal(mean, cov).logpdf(y), rel=1e-12)


def test_grid_posterior_of_a_linear_gaussian_model_is_the_analytic_normal():
    """g = a + b α with seed sd s: the posterior of α (flat prior, wide box) is N((y − a)/b, (s/b)²)."""
    a, b, s, y = -0.4, 0.5, 0.02, -0.1
    one = jnp.ones(1)

    def logp(alpha):
        return jax.vmap(lambda x: log_likelihood(a + b * x * one, s * one, jnp.eye(1), 0.0, y * one, 0.0 * one, 1))(
            alpha
        )

    grid = np.linspace(0.0, 1.2, 4001)
    density, median, ci, mean, sd = grid_posterior(logp, grid)
    mu, sigma = (y - a) / b, s / b
    np.testing.assert_allclose(density, norm(mu, sigma).pdf(grid), atol=1e-6 * norm(mu, sigma).pdf(mu))
    assert median == pytest.approx(mu, abs=1e-6)
    np.testing.assert_allclose(ci, norm(mu, sigma).ppf([0.05, 0.95]), atol=1e-5)
    assert sd == pytest.approx(sigma, rel=1e-4) and mean == pytest.approx(mu, abs=1e-6)


def test_metropolis_recovers_a_known_gaussian():
    """A 2-D Gaussian well inside the box: mean within 0.15 sd, sd within 10% (4 × 4000 draws)."""
    m, s = np.array([0.3, 0.6]), np.array([0.05, 0.1])
    result = metropolis(
        lambda x, data: -0.5 * jnp.sum(((x - data[0]) / data[1]) ** 2),
        np.zeros(2),
        np.ones(2),
        key=jax.random.PRNGKey(1),
        data=(m, s),
        chains=4,
        warmup=1000,
        samples=4000,
    )
    draws, acc, r_hat = result.samples.reshape(-1, 2), result.acceptance, result.r_hat
    assert draws.shape == (16000, 2) and 0.15 < acc < 0.6 and np.all(r_hat < 1.05)
    np.testing.assert_array_less(np.abs(draws.mean(axis=0) - m), 0.15 * s)
    np.testing.assert_allclose(draws.std(axis=0), s, rtol=0.1)


def test_metropolis_flags_chains_stuck_in_separate_modes():
    """Two narrow modes far apart (sd 0.01 at 0.2 and 0.8): random-walk chains started at random
    stay in the mode they find, R̂ says so, and the draws' problems name it."""

    def two_modes(x, data):
        return jnp.logaddexp(-0.5 * ((x[0] - 0.2) / 0.01) ** 2, -0.5 * ((x[0] - 0.8) / 0.01) ** 2)

    result = metropolis(
        two_modes, np.zeros(1), np.ones(1), key=jax.random.PRNGKey(0), chains=8, warmup=600, samples=1000
    )
    chain_means = result.samples[:, :, 0].mean(axis=1)
    assert (chain_means < 0.5).any() and (chain_means > 0.5).any()  # both modes found, by different chains
    assert result.r_hat[0] > 1.5 and not mixed(result.r_hat)  # rank-normalised: bounded for two modes
    assert "R-hat of alpha" in result.problems(["alpha"])[0]
    assert mixed([1.0, 1.005]) and not mixed([1.0, 1.05]) and not mixed([1.0, float("nan")])


def _toy_means(R=40, seed=0):
    """Seed means of a toy 'model': g = 0.5 (α − 1) − 0.3 d + seed noise of sd 0.03."""
    rng = np.random.default_rng(seed)
    alpha, d = np.linspace(0.3, 1.0, 8), np.array([0.3, 0.6])
    per_seed = 0.5 * (alpha[None, :, None] - 1) - 0.3 * d + 0.03 * rng.standard_normal((R, 8, 2))
    return SeedMeans.of(alpha, d, per_seed)


def test_alpha_posterior_of_the_toy_model_covers_and_carries_the_seed_spread():
    means = _toy_means()
    model = alpha_model(means)
    assert np.allclose(seed_spread(means).g, 0.03, atol=0.012)
    y = 0.5 * (0.6 - 1) - 0.3 * 0.6
    one = alpha_posterior(model, y, 0.6)
    # one tissue: sd ≈ 0.03 / 0.5 = 0.06 in α; the mean of 9 tissues is 3 times surer
    assert one.median["alpha"] == pytest.approx(0.6, abs=0.03) and one.sd["alpha"] == pytest.approx(0.06, rel=0.3)
    nine = alpha_posterior(model, y, 0.6, observed_n=9)
    assert nine.sd["alpha"] == pytest.approx(one.sd["alpha"] / 3, rel=0.3)
    noisy = alpha_posterior(model, y, 0.6, observed_se=0.05)
    assert noisy.sd["alpha"] > 1.5 * one.sd["alpha"]
    rec = json.loads(json.dumps(noisy.record(), default=lambda x: np.asarray(x).tolist()))
    assert set(rec) >= {"alpha_median", "alpha_ci90", "grid", "density"} and len(rec["alpha_ci90"]) == 2


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(observed_se=0.0), "observed-se must be positive"),
        (dict(observed_se=float("nan")), "observed-se must be positive"),
        (dict(observed_se=[0.1, 0.1]), "observed-se: give one value"),
        (dict(observed_n=0), "observed-n"),
        (dict(observed_n=1.5), "observed-n"),
    ],
)
def test_bad_noise_arguments_are_refused(kwargs, message):
    with pytest.raises(ParameterError, match=message):
        alpha_posterior(alpha_model(_toy_means()), -0.3, 0.6, **kwargs)
    with pytest.raises(ParameterError, match=message):
        check_posterior_args([-0.3], [0.6], kwargs.get("observed_se"), kwargs.get("observed_n", 1), False, 64)


def test_unreachable_and_unsimulated_observations_are_refused():
    model = alpha_model(_toy_means())
    with pytest.raises(ParameterError, match=r"observed g = 0.2 at d = 0.600 is outside what the model reaches"):
        alpha_posterior(model, 0.2, 0.6)
    with pytest.raises(ParameterError, match="must be among the simulated death fractions"):
        alpha_posterior(model, -0.3, 0.5)
    with pytest.raises(ParameterError, match="one observation per death fraction"):
        alpha_posterior(model, [-0.3, -0.31], [0.6, 0.6])
    with pytest.raises(ParameterError, match="design .* must be an integer >= 16"):
        check_posterior_args([-0.3], [0.6], None, 1, True, 8)
    with pytest.raises(ParameterError, match="posterior: needs method 'surrogate'"):
        calibrate(-0.3, 0.6, fit=AlphaFit(method="relaxed"), posterior=PosteriorRequest())


@pytest.mark.slow  # the GP fits and NUTS compile: minutes on a loaded CPU
def test_joint_posterior_of_a_toy_model_identifies_alpha_not_beta():
    """Toy g = 0.5 (α − 1) − 0.3 d + 0.2 (δ − 1.08) (β has no effect), a curve at three d on the
    one emulator of Table 1's design (GPs over δ, α, β, d): α is identified, β not, and the
    posterior says so, naming the tissues' scatter (seed sd 0.02 against an se of 0.002) as the reason."""
    rng = np.random.default_rng(3)
    samples = np.column_stack([rng.uniform(1.01, 1.15, 32), rng.uniform(0.3, 1.0, 32), rng.uniform(0, 1, 32)])
    d = np.array([0.3, 0.5, 0.7])
    mean = 0.5 * (samples[:, 1:2] - 1) - 0.3 * d + 0.2 * (samples[:, :1] - 1.08)
    per_seed = mean + 0.02 * rng.standard_normal((16, 32, 3))
    model = emulator_from_simulations(samples, d, per_seed)
    assert model.names == ("delta", "alpha", "beta") and model.box.shape == (4, 2)
    assert model.fit_error["g"]["loo_rmse"] < 0.02  # the seed means' own error is 0.02 / 4 = 0.005
    y = 0.5 * (0.6 - 1) - 0.3 * d
    obs = g_curve(y, d, observed_se=0.002)
    post = posterior_from_emulator(model, obs, sampler=Sampler("auto", 4, 300, 500, 0))  # NUTS: the extra is installed
    assert post.ci90["alpha"][0] < 0.6 < post.ci90["alpha"][1]
    assert post.sd["alpha"] / post.prior_sd["alpha"] < 0.3
    assert post.sd["beta"] / post.prior_sd["beta"] > 0.8
    assert set(post.record()) >= {"delta_median", "delta_ci90", "beta_median", "beta_ci90", "alpha_median"}
    assert post.diagnostics["mixed"] and post.draws.problems(post.names) == []
    assert post.diagnostics["sampler"].startswith("NUTS") and post.samples.shape == (4 * 500, 3)
    verdict = post.likelihood["identification"]
    assert verdict["names"]["alpha"]["identified"] and not verdict["names"]["beta"]["identified"]
    beta = [p for p in post.problems if "beta is not identified" in p]
    assert len(beta) == 1 and "is 10x the observation's se 0.002 (g at d = 0." in beta[0], post.problems
    assert "observe more tissues" in beta[0] and not any("alpha is not" in p for p in post.problems)


@pytest.fixture(scope="module")
def means():
    return seed_means(
        np.linspace(0.3, 1.0, 8), [0.3, 0.6], np.arange(12), settings=S, options=RunOptions(lanes=64, progress=False)
    )


def test_calibrate_with_a_posterior_on_the_paper_model(means):
    observed = seed_means(
        [0.6], [0.3, 0.6], np.arange(500, 504), settings=S, options=RunOptions(lanes=8, progress=False)
    ).g[0]
    fit = calibrate(
        observed, [0.3, 0.6], means=means, settings=S, seeds=np.arange(12), posterior=PosteriorRequest(observed_n=4)
    )
    lo, hi = fit.posterior.ci90["alpha"]
    assert lo < 0.6 < hi and lo < fit.alpha < hi and hi - lo < 0.6


def test_cli_posterior_writes_its_files_and_refuses_bad_se(tmp_path, capsys):
    assert (
        main(
            [
                "calibrate",
                "--posterior",
                "--observed-se",
                "-1",
                "--observed-g",
                "-0.2",
                "--d",
                "0.5",
                "--rings",
                "1",
                "--out",
                str(tmp_path / "bad"),
            ]
        )
        == 2
    )
    assert "--observed-se" in capsys.readouterr().err and not (tmp_path / "bad").exists()
    assert (
        main(
            [
                "calibrate",
                "--joint",
                "--observed-g",
                "-0.2",
                "--d",
                "0.5",
                "--rings",
                "1",
                "--out",
                str(tmp_path / "bad"),
            ]
        )
        == 2
    )
    assert "--joint needs --posterior" in capsys.readouterr().err
    out = tmp_path / "fit"
    code = main(
        [
            "calibrate",
            "--posterior",
            "--observed-g",
            "-0.25",
            "--d",
            "0.6",
            "--rings",
            "2",
            "--seeds",
            "8",
            "--grid",
            "6",
            "--out",
            str(out),
        ]
    )
    assert code in (0, 3)
    rec = json.loads((out / "posterior.json").read_text())
    assert rec["alpha_ci90"][0] <= rec["alpha_median"] <= rec["alpha_ci90"][1] and (out / "posterior.png").exists()
