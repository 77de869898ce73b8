"""Emulated Sobol indices and DGSM on a function with known indices; refusals; the CLI."""

import json

import numpy as np
import pytest

import jaxpd  # noqa: F401
from jaxpd.cli import main
from jaxpd.inference import emulated_sobol as es
from jaxpd.model.params import ParameterError
from jaxpd.studies import sobol
from jaxpd.studies.seeds import seed_mean

COEF = np.array([0.3, 1.0, 0.5, 0.0])  # on the unit-scaled δ, α, β, γ: an additive linear model


def linear_g(X, R=2, noise=0.0, seed=0):
    b = np.asarray(sobol.problem()["bounds"])
    U = (X - b[:, 0]) / (b[:, 1] - b[:, 0])
    rng = np.random.default_rng(seed)
    return np.stack([U @ COEF + noise * rng.normal(size=len(X)) for _ in range(R)])


@pytest.fixture(scope="module")
def linear():
    X = sobol.sample(8)
    g = linear_g(X, noise=1e-3)
    return X, g, es.emulated_indices(g, X, N_eval=256, n_draws=4, n_features=256)


def test_emulated_indices_of_a_linear_model(linear):
    """S_i = T_i = c_i² / Σ c² for independent uniform inputs."""
    _, _, rec = linear
    exact = COEF**2 / np.sum(COEF**2)
    for m in ("method1", "method2"):
        for key in ("S1", "ST"):
            got = np.array([rec[m][key][n] for n in sobol.NAMES])
            np.testing.assert_allclose(got, exact, atol=0.05)
            conf = np.array([rec[m][key + "_conf"][n] for n in sobol.NAMES])
            assert np.all(conf >= np.array([rec[m][key + "_conf_emulator"][n] for n in sobol.NAMES]))
    assert rec["validation"]["seed_mean"]["rmse"] < 0.01


def test_dgsm_bound_of_a_linear_model(linear):
    """For g = Σ c_i u_i, ν_i = (c_i / (b_i − a_i))², V = Σ c²/12, so the bound is 12/π² · S_Ti."""
    _, _, rec = linear
    exact = COEF**2 / np.sum(COEF**2)
    bound = np.array([rec["dgsm"]["method1"]["bound_ST"][n] for n in sobol.NAMES])
    np.testing.assert_allclose(bound, 12 / np.pi**2 * exact, rtol=0.1, atol=0.01)  # ν from a GP fit to 48 runs
    assert np.all(bound + 1e-6 >= np.array([rec["method1_smooth"]["ST"][n] for n in sobol.NAMES]) - 0.02)


def white(X, sd, seed=0):
    """A function of the physical coordinates (δ, α, β) with independent N(0, sd²) values at any two
    points that differ in one of them, and blind to the dummy: the seed remainder's model."""
    _, inverse = np.unique(np.asarray(X)[:, :3], axis=0, return_inverse=True)
    return sd * np.random.default_rng(seed).normal(size=inverse.max() + 1)[inverse.ravel()]


def test_seed_remainder_is_what_saltelli_estimates():
    """The transform of with_seed_remainder against SALib on m + e, e white over (δ, α, β)."""
    X = sobol.sample(2048, seed=3)
    m = linear_g(X, R=1)[0]
    sd = 0.15  # Var m = Σc²/12 = 0.112, so the remainder's share is 0.17
    smooth = sobol.analyze_method1(m[None], num_resamples=2)
    direct = sobol.analyze_method1((m + white(X, sd))[None], num_resamples=2)
    got = es.with_seed_remainder(smooth, float(np.var(m)), sd**2)
    for key in ("S1", "ST"):
        np.testing.assert_allclose([got[key][n] for n in sobol.NAMES], [direct[key][n] for n in sobol.NAMES], atol=0.03)
    assert direct["ST"]["delta"] > smooth["ST"]["delta"] + 0.1  # the shift is real, not inside the tolerance
    assert got["ST"]["dummy"] == pytest.approx(0, abs=1e-9)
    with pytest.raises(ParameterError, match="remainder_var"):
        es.with_seed_remainder(smooth, 1.0, -1.0)


def test_emulated_method1_carries_the_seed_remainder():
    """Two seeds of a linear model, each with its own white remainder (sd 0.1): the seed-mean GP's
    noise variance finds the remainder of the mean (0.005), and ``method1`` (the R-seed mean) matches
    the simulated Method 1 on a large design where ``method1_smooth`` (R → ∞) does not."""
    X = sobol.sample(16)
    g = linear_g(X, R=2) + np.stack([white(X, 0.1, seed=s) for s in (1, 2)])
    rec = es.emulated_indices(g, X, N_eval=512, n_draws=4, n_features=256)
    assert 0.0025 < rec["seed_remainder"]["noise_variance"] < 0.01
    Xe = sobol.sample(2048, seed=5)
    simulated = sobol.analyze_method1(
        linear_g(Xe, R=2) + np.stack([white(Xe, 0.1, seed=s) for s in (1, 2)]), num_resamples=2
    )
    for n in ("delta", "beta"):
        emulated, smooth, sim = rec["method1"]["ST"][n], rec["method1_smooth"]["ST"][n], simulated["ST"][n]
        assert abs(emulated - sim) < 0.02 < abs(smooth - sim)
    assert abs(rec["method1"]["ST"]["dummy"]) < 0.01


def test_seed_mean_skips_failed_seeds():
    g = np.array([[1.0, np.nan, 3.0], [3.0, 2.0, np.nan]])
    np.testing.assert_allclose(seed_mean(g), [2.0, 2.0, 3.0])


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"train_samples": np.ones((48, 3))}, "train_samples"),
        ({"train_g": np.ones((2, 47))}, "train_g"),
        ({"seeds": [0, 1, 2]}, "seeds"),
        ({"N_eval": 100}, "N_eval"),
        ({"n_draws": 0}, "n_draws"),
        ({"train_g": np.full((2, 48), np.nan)}, "fewer than 8 converged"),
    ],
)
def test_refusals_name_the_argument(kwargs, name):
    X = sobol.sample(8)
    args = {"train_g": linear_g(X), "train_samples": X, "seeds": None, "N_eval": 64} | kwargs
    with pytest.raises(ParameterError, match=name):
        es.emulated_indices(
            args.pop("train_g"), args.pop("train_samples"), args.pop("seeds"), args.pop("N_eval"), **args
        )


@pytest.mark.parametrize("flag, value", [("--train-N", "3"), ("--train-N", "1"), ("--N-eval", "100")])
def test_cli_refuses_before_any_simulation(tmp_path, capsys, flag, value):
    out = tmp_path / "emu"
    assert main(["sobol", "--emulator", flag, value, "--R", "2", "--rings", "1", "--out", str(out)]) == 2
    assert flag in capsys.readouterr().err
    assert not out.exists()


def test_cli_emulated_study_writes_and_resumes(tmp_path, capsys):
    out = tmp_path / "emu"
    argv = ["sobol", "--emulator", "--train-N", "2", "--N-eval", "64", "--R", "2", "--rings", "1", "--out", str(out)]
    assert main(argv) == 0
    rec = json.loads((out / "emulated.json").read_text())
    assert rec["settings"]["train_C"] == 12 and rec["settings"]["C_eval"] == 384
    for m in ("method1", "method2"):
        assert set(rec[m]["ST"]) == set(sobol.NAMES)
        assert abs(rec[m]["ST"]["dummy"]) < 0.05  # the dummy enters nothing
    assert all(len(rec[m][k + "_interval"]["alpha"]) == 2 for m in ("method1", "method2") for k in ("S1", "ST"))
    printed = capsys.readouterr().out
    assert "DGSM" in printed and "T_δ [" in printed
    chunks = sorted((out / "study" / "chunks").glob("*.npz"))
    mtimes = [c.stat().st_mtime_ns for c in chunks]
    assert main(argv) == 0  # resumes: no chunk recomputed
    assert [c.stat().st_mtime_ns for c in chunks] == mtimes


def test_bounded_interval_adds_the_unexplained_share_to_physical_inputs_only():
    iv = es.bounded_interval([0.5, 0.1], [0.1, 0.0], 0.2, [True, False])
    np.testing.assert_allclose(iv, [[0.32, 0.68], [0.08, 0.08]])
    np.testing.assert_allclose(es.bounded_interval([0.5], [0.1], 0.0, [True]), [[0.4, 0.6]])


def test_intervals_cover_a_model_with_jumps_the_emulator_cannot_see():
    """Four seeds of a smooth model plus each seed's own white remainder (a quarter of the
    variance): the smooth emulators miss the remainder's share of the totals (T_δ is about twice
    the smooth one), and every interval of both methods still holds the simulated index."""

    def model(X, R=4):
        return linear_g(X, R=R) + np.stack([white(X, 0.19, seed=10 + s) for s in range(R)])

    X = sobol.sample(16)
    rec = es.emulated_indices(model(X), X, N_eval=512, n_draws=4, n_features=256)
    Xe = sobol.sample(1024, seed=5)
    g = model(Xe)
    simulated = {"method2": sobol.analyze_method2(g), "method1": sobol.analyze_method1(g, num_resamples=2)}
    assert 0.1 < rec["unexplained_share"]["method2"] < 0.5
    assert simulated["method2"]["ST"]["delta"] > rec["method2"]["ST"]["delta"] + 0.1  # the point misses
    for m in ("method1", "method2"):
        for key in ("S1", "ST"):
            for n in sobol.NAMES:
                lo, hi = rec[m][key + "_interval"][n]
                assert lo - 0.01 <= simulated[m][key][n] <= hi + 0.01, (m, key, n, lo, hi, simulated[m][key][n])
