"""Surrogate of the seed mean and calibration of α (small scenes; the full check is in
benchmarks/calibration.py)."""

import json

import numpy as np
import pytest

from jaxpd import ParameterError, Settings
from jaxpd.inference.calibrate import AlphaFit, calibrate
from jaxpd.inference.surrogate import fit_surrogate, seed_means
from jaxpd.studies.runner import RunOptions

S = Settings(rings=2)
SEEDS = np.arange(12)


@pytest.fixture(scope="module")
def means():
    return seed_means(
        np.linspace(0.3, 1.0, 8), [0.3, 0.6], SEEDS, settings=S, options=RunOptions(lanes=64, progress=False)
    )


def test_seed_means_fall_with_alpha_and_the_surrogate_fits(means):
    assert means.g.shape == (8, 2) and means.per_seed.shape == (12, 8, 2)
    assert np.all(np.diff(means.g[:, 1]) > -2 * means.se[1:, 1])  # g rises with α (within noise)
    assert means.g[-1, 1] - means.g[0, 1] > 0.1
    sur = fit_surrogate(means)
    assert sur.holdout_rmse < 0.03
    fitted = np.asarray(sur(means.alpha, np.full(8, 0.6)))
    assert np.max(np.abs(fitted - means.g[:, 1])) < 3 * np.max(means.se[:, 1]) + 0.01


@pytest.mark.parametrize("alpha_true", [0.45, 0.8])
def test_calibration_recovers_alpha_from_the_surrogate_curve(means, alpha_true):
    """Observations made by the fitted surrogate itself: the optimiser must find α exactly."""
    sur = fit_surrogate(means)
    d = np.array([0.3, 0.6])
    observed = np.asarray(sur(np.full(2, alpha_true), d))
    fit = calibrate(observed, d, means=means, settings=S, seeds=SEEDS)
    assert abs(fit.alpha - alpha_true) < 2e-3 and fit.converged and fit.steps <= 50
    assert 0.3 <= min(fit.history["alpha"]) and max(fit.history["alpha"]) <= 1.0
    assert np.isfinite(fit.alpha_std) and len(fit.group_alphas) == 4


def test_calibration_from_held_out_seeds_of_the_paper_model(means):
    """A single g at d = 0.6 from 12 other seeds at α = 0.6; tiny scene, so a loose tolerance."""
    observed = seed_means(
        [0.6], [0.6], np.arange(500, 512), settings=S, options=RunOptions(lanes=12, progress=False)
    ).g[0, 0]
    fit = calibrate(observed, 0.6, means=means, settings=S, seeds=SEEDS)
    assert abs(fit.alpha - 0.6) < 0.12
    # the optimiser moved from its start (0.65, itself within 0.12) to where the surrogate meets
    # the observation: a fit that never moved has a misfit far above this
    assert fit.converged and fit.steps >= 1 and fit.history["alpha"][0] != fit.alpha
    assert abs(float(fit.surrogate(fit.alpha, 0.6)) - observed) < 1e-4 and fit.loss < 1e-8


def test_reachable_range_is_the_simulated_one(means):
    fit = calibrate(means.g[3, 1], 0.6, means=means, settings=S, seeds=SEEDS)
    (reach,) = fit.reachable
    assert reach["g_min"] == means.g[:, 1].min() and reach["g_max"] == means.g[:, 1].max()


def test_a_surrogate_too_poor_to_calibrate_with_is_refused(means):
    """Seed means that zigzag in alpha (as with very few seeds on a tiny scene): no smooth
    surrogate predicts the held-out points, so there is nothing to calibrate with."""
    from jaxpd.inference.calibrate import CalibrationError

    g = means.g.copy()
    g[1::2] += 0.3
    zigzag = means._replace(g=g, per_seed=means.per_seed + (np.arange(8) % 2 == 1)[None, :, None] * 0.3)
    with pytest.raises(CalibrationError, match="too poor to calibrate with"):
        calibrate(-0.1, 0.6, means=zigzag, settings=S, seeds=SEEDS)


def test_unreachable_observation_names_the_range(means):
    with pytest.raises(ParameterError, match="outside the range the model reaches"):
        calibrate(0.3, 0.6, means=means, settings=S, seeds=SEEDS)
    with pytest.raises(ParameterError, match="pair up"):
        calibrate([0.1, 0.2, 0.3], [0.3, 0.6], means=means, settings=S, seeds=SEEDS)
    with pytest.raises(ParameterError, match="method"):
        AlphaFit(method="grid")
    with pytest.raises(ParameterError, match="alpha_bounds"):
        AlphaFit(alpha_bounds=(0.5, 0.4))


RELAXED = Settings(rings=2, removal_window=0.2, horizon_edge=0.1)


def test_relaxed_calibration_reports_that_its_gradient_vanishes():
    """Method "relaxed": AD through the relaxation, averaged over the seeds. Its seed-mean
    ∂g/∂α is ~0 (the relaxation does not carry α into the final equilibrium), although the seed
    mean rises with α (test above); the fit must say so instead of claiming convergence."""
    fit = calibrate(-0.2, 0.5, seeds=8, settings=RELAXED, fit=AlphaFit(method="relaxed", steps=5))
    assert fit.method == "relaxed" and fit.surrogate is None and not fit.converged
    assert "does not carry alpha" in fit.message and fit.steps == 0
    assert abs(fit.history["dloss_dalpha"][0]) < 1e-6 and fit.reachable == []


def test_command_line_calibrates_through_the_surrogate_only(tmp_path, capsys):
    """The relaxed route is experimental (jaxpd.experimental): the API has it, the command line
    does not. A fit that did not converge is written and exits 3: alpha is undefined."""
    from jaxpd.cli import main

    for option in (["--method", "relaxed"], ["--removal-window", "0.2"], ["--horizon-edge", "0.1"]):
        with pytest.raises(SystemExit) as exc:
            main(["calibrate", "--observed-g", "-0.2", *option])
        assert exc.value.code == 2 and "unrecognized arguments" in capsys.readouterr().err
    out = tmp_path / "fit"
    assert (
        main(
            [
                "calibrate",
                "--observed-g",
                "-0.15",
                "--d",
                "0.6",
                "--seeds",
                "4",
                "--grid",
                "6",
                "--rings",
                "2",
                "--steps",
                "1",
                "--out",
                str(out),
            ]
        )
        == 3
    )
    assert "the fit did not converge" in capsys.readouterr().err
    assert (out / "fit.png").stat().st_size > 10_000
    record = json.loads((out / "fit.json").read_text())
    assert record["converged"] is False and record["method"] == "surrogate" and record["steps"] == 1


def test_relaxed_calibration_needs_a_relaxation():
    with pytest.raises(ParameterError, match="removal_window"):
        calibrate(-0.2, 0.5, seeds=8, settings=S, fit=AlphaFit(method="relaxed"))
    with pytest.raises(ParameterError, match="below 2 x"):
        calibrate(-0.2, 0.5, seeds=8, settings=Settings(rings=2, removal_window=0.7), fit=AlphaFit(method="relaxed"))
