"""The Sobol analysis (jaxpd.studies.sobol) on synthetic stochastic models with known indices.

Each model is g_r(X) = f(X, ω_r): seed r's noise ω_r is drawn once and is the same at every
sample, as in Algorithm 1, and the dummy γ enters nothing.
"""

import shlex

import numpy as np
import pytest
from SALib import ProblemSpec

from jaxpd import ParameterError
from jaxpd.cli import main
from jaxpd.figures.sobol import plot_convergence
from jaxpd.studies import sobol, sobol_study
from jaxpd.studies.design import TABLE1
from jaxpd.studies.index_warnings import outlier_warnings, point_values
from jaxpd.studies.runner import RunOptions
from jaxpd.studies.sobol import NAMES, D

LO = np.array([1.01, 0.3, 0.0, 0.0])
HI = np.array([1.15, 1.0, 1.0, 1.0])
N = 1024  # C = 6144; every analysis below takes well under a second


def unit(X):
    return (np.asarray(X) - LO) / (HI - LO)


def ishigami_seeds(R, seed=0):
    """Per-seed Ishigami coefficients a_r, b_r and an affine change g -> s_r g + c_r (which leaves
    the indices alone): a noisy Ishigami of (δ, α, β) mapped to [-π, π]^3."""
    rng = np.random.default_rng(seed)
    a = 7.0 * (1 + 0.1 * rng.standard_normal(R))
    b = 0.1 * (1 + 0.1 * rng.standard_normal(R))
    return a, b, rng.uniform(0.5, 2.0, R), rng.normal(0.0, 3.0, R)


def ishigami_run(X, R=16, seed=0):
    a, b, s, c = (v[:, None] for v in ishigami_seeds(R, seed))
    x = -np.pi + 2 * np.pi * unit(X)[:, :3]
    f = np.sin(x[:, 0]) + a * np.sin(x[:, 1]) ** 2 + b * x[:, 2] ** 4 * np.sin(x[:, 0])
    return s * f + c


def ishigami_indices(a, b):
    """Analytic first-order and total indices (δ, α, β, γ) of Ishigami(a, b)."""
    V1 = 0.5 * (1 + b * np.pi**4 / 5) ** 2
    V2 = a**2 / 8
    V13 = 8 * b**2 * np.pi**8 / 225
    V, zero = V1 + V2 + V13, 0 * V1
    return np.array([V1, V2, zero, zero]) / V, np.array([V1 + V13, V2, V13, zero]) / V


def interacting_run(X, w):
    """g_r = α + 4 w_r (δ - ½)(β - ½) on the unit cube: the seed noise w_r switches a pure δ-β
    interaction on with a random sign, which averaging over seeds (Method 1) cancels."""
    u = unit(X)
    return u[:, 1][None] + 4 * w[:, None] * (u[:, 0] - 0.5)[None] * (u[:, 2] - 0.5)[None]


@pytest.fixture(scope="module")
def design():
    return sobol.sample(N)


@pytest.fixture(scope="module")
def ishigami(design):
    g = ishigami_run(design)
    return g, sobol.analyze_method2(g)


def test_method2_recovers_analytic_indices(ishigami):
    g, res = ishigami
    S, T = ishigami_indices(*ishigami_seeds(len(g))[:2])
    for j, n in enumerate(NAMES):
        assert res["S1"][n] == pytest.approx(S[j].mean(), abs=0.03), n
        assert res["ST"][n] == pytest.approx(T[j].mean(), abs=0.03), n
        # the spread over seeds follows that of the analytic per-seed indices
        assert res["ST_std"][n] == pytest.approx(T[j].std(ddof=1), abs=0.02), n
    assert res["n_seeds_used"] == len(g) and res["n_failed"] == 0
    assert len(res["S1_seeds"]["alpha"]) == len(g)


def test_dummy_within_confidence_of_zero_and_T_at_least_S(ishigami, design):
    _, m2 = ishigami
    m1 = sobol.analyze_method1(ishigami_run(design))
    for res in (m1, m2):
        assert abs(res["S1"]["dummy"]) <= res["S1_conf"]["dummy"] + 1e-12
        assert abs(res["ST"]["dummy"]) <= res["ST_conf"]["dummy"] + 1e-12
        for n in NAMES:
            assert res["ST"][n] >= res["S1"][n] - res["S1_conf"][n] - res["ST_conf"][n], n
    # a parameter that matters is well above the dummy threshold
    assert m2["ST"]["beta"] - m2["ST_conf"]["beta"] > m2["ST"]["dummy"] + m2["ST_conf"]["dummy"]


def test_method2_confidence_is_student_t_half_width(ishigami):
    _, res = ishigami
    R = res["n_seeds_used"]
    seeds = res["S1_seeds"]["alpha"]
    assert res["S1"]["alpha"] == pytest.approx(seeds.mean())
    from scipy import stats

    half = stats.t.ppf(0.975, R - 1) * seeds.std(ddof=1) / np.sqrt(R)
    assert res["S1_conf"]["alpha"] == pytest.approx(half)


def test_t_half_width_analytic_and_single_seed():
    from jaxpd.studies.seeds import t_half_width

    # three seeds 1, 2, 3: s = 1, t_2(0.975) = 4.302653; per column over the leading axis
    x = np.array([[1.0, 10.0], [2.0, 10.0], [3.0, 10.0]])
    np.testing.assert_allclose(t_half_width(x), [4.302653 / np.sqrt(3), 0.0], rtol=1e-6)
    assert t_half_width([1.0, 2.0, 3.0], conf_level=0.5) == pytest.approx(0.8164966 / np.sqrt(3), rel=1e-6)
    assert np.isnan(t_half_width([0.3]))  # one seed: no sampling interval, unless told what stands for it
    np.testing.assert_array_equal(t_half_width(np.ones((1, 2, 2)), single=0.0), np.zeros((2, 2)))


def test_failed_blocks_and_rows_are_excluded_and_counted(design, ishigami):
    """A failed simulation drops its Saltelli block (D + 2 columns) from its seed's analysis;
    a seed with fewer than 2 complete blocks is dropped whole."""
    g, _ = ishigami
    bad = g.copy()
    bad[2, 5] = np.nan  # block 0 of seed 2
    bad[7, :] = np.nan
    res = sobol.analyze_method2(bad)
    assert res["n_failed"] == 1 and res["n_seeds_used"] == len(g) - 1 and res["n_blocks_dropped"] == 1
    rest = sobol.analyze_method2(np.delete(g, [2, 7], axis=0))
    alone = sobol.analyze_method2(g[2, D + 2 :])
    for n in NAMES:
        assert np.isfinite(res["S1"][n]) and np.isfinite(res["ST"][n])
        pooled = np.append(rest["ST_seeds"][n][:2], [alone["ST"][n], *rest["ST_seeds"][n][2:]])
        np.testing.assert_allclose(res["ST_seeds"][n], pooled, atol=1e-12)
    with pytest.raises(ValueError, match="no seed row"):
        sobol.analyze_method2(np.full_like(g, np.nan))


def test_method1_averages_over_converged_seeds(ishigami):
    g, _ = ishigami
    bad = g.copy()
    bad[0, [3, 10]] = np.nan
    bad[4, 10] = np.nan
    res = sobol.analyze_method1(bad)
    assert res["n_failed"] == 2
    ref = sobol.analyze_method1(np.nanmean(bad, axis=0)[None])
    assert all(res["ST"][n] == pytest.approx(ref["ST"][n], abs=1e-12) for n in NAMES)
    bad[:, 7] = np.nan
    with pytest.raises(ValueError, match="no converged seed"):
        sobol.analyze_method1(bad)


def test_method1_loses_noise_interaction_that_method2_keeps(design):
    w = np.random.default_rng(3).standard_normal(32)
    g = interacting_run(design, w)
    m1, m2 = sobol.analyze_method1(g), sobol.analyze_method2(g)

    # analytic: Var(α) = 1/12, Var(interaction) = 16 w² / 144 = w² / 9 (pure interaction)
    def share(v):
        return v / 9 / (1 / 12 + v / 9)

    expect_T2, expect_T1 = share(w**2).mean(), share(w.mean() ** 2)
    for n in ("delta", "beta"):
        assert m2["ST"][n] == pytest.approx(expect_T2, abs=0.03)
        assert m1["ST"][n] == pytest.approx(expect_T1, abs=0.03)
        assert m2["ST"][n] > m1["ST"][n] + 0.2  # Table B.1: Method 1 loses T_δ, T_β
        assert abs(m2["S1"][n]) < 0.03 and abs(m1["S1"][n]) < 0.03
    assert m1["S1"]["alpha"] > m2["S1"]["alpha"] + 0.2  # and overstates S_α
    assert m2["S1"]["alpha"] == pytest.approx((1 - share(w**2)).mean(), abs=0.03)


@pytest.mark.parametrize("bad", [0, 3, 100, 250, -4, 2.0, True])
def test_sample_rejects_non_power_of_two(bad):
    with pytest.raises(ParameterError, match="N="):
        sobol.sample(bad)


def test_sample_shape_bounds_and_prefix_design(design):
    assert design.shape == (6 * N, 4)
    assert np.all(design >= LO) and np.all(design <= HI)
    for n in (16, 128):
        assert np.array_equal(design[: 6 * n], sobol.sample(n))
    assert not np.array_equal(sobol.sample(16, seed=1), sobol.sample(16))
    # the prefix's analysis is the analysis of the smaller design
    g = ishigami_run(design, R=4)
    small = sobol.analyze_method2(g[:, : 6 * 128])
    direct = sobol.analyze_method2(ishigami_run(sobol.sample(128), R=4))
    assert small["ST"] == pytest.approx(direct["ST"], abs=1e-12)


def test_problemspec_interop(design):
    sp = ProblemSpec(sobol.problem())
    sp.sample_sobol(256, calc_second_order=False, seed=0)
    assert np.array_equal(sp.samples, sobol.sample(256))
    sp.evaluate(sobol.salib_model(lambda X: ishigami_run(X, R=3)))
    assert sp.results.shape == (6 * 256, 3)
    sp.analyze_sobol(calc_second_order=False, seed=1)
    res = sobol.analyze_method2(ishigami_run(sp.samples, R=3))
    for r, out in enumerate(sp["outputs"]):
        for j, n in enumerate(NAMES):
            assert sp.analysis[out]["S1"][j] == pytest.approx(res["S1_seeds"][n][r], abs=1e-12)
            assert sp.analysis[out]["ST"][j] == pytest.approx(res["ST_seeds"][n][r], abs=1e-12)


def test_convergence_and_plot(design, tmp_path):
    g = ishigami_run(design, R=8)
    conv = sobol.convergence(g, Ns=[64, 256, N], Rs=[2, 4, 8])
    assert list(conv["C"]) == [384, 1536, 6 * N] and list(conv["R"]) == [2, 4, 8]
    assert (conv["R_all"], conv["C_all"]) == (8, 6 * N)
    full = sobol.analyze_method2(g)
    assert conv["by_N"]["ST"]["delta"][-1] == pytest.approx(full["ST"]["delta"])
    assert conv["by_N"]["ST"]["delta"][0] == pytest.approx(sobol.analyze_method2(g[:, :384])["ST"]["delta"])
    assert conv["by_R"]["S1"]["alpha"][-1] == pytest.approx(full["S1"]["alpha"])
    assert conv["by_R"]["S1"]["alpha"][0] == pytest.approx(sobol.analyze_method2(g[:2])["S1"]["alpha"])
    with pytest.raises(ValueError):
        sobol.convergence(g, Ns=[2 * N], Rs=[1])
    path = tmp_path / "fig4.png"
    plot_convergence(conv, path)
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000


def test_table_has_paper_numbers(ishigami, design):
    _, m2 = ishigami
    m1 = sobol.analyze_method1(ishigami_run(design))
    text = sobol.table(m1, m2)
    rows = {line.split()[0]: line for line in text.splitlines()[2:]}
    assert list(rows) == ["T_δ", "S_δ", "T_α", "S_α", "T_β", "S_β", "T_γ", "S_γ"]
    paper = {
        "T_δ": ("0.08", "0.31"),
        "S_δ": ("0.03", "0.03"),
        "T_α": ("0.94", "0.90"),
        "S_α": ("0.90", "0.67"),
        "T_β": ("0.02", "0.24"),
        "S_β": ("0.02", "0.02"),
        "T_γ": ("0.00", "0.00"),
        "S_γ": ("0.00", "0.00"),
    }
    for key, (p1, p2) in paper.items():
        assert rows[key].split()[-2:] == [p1, p2], key
    assert f"{m2['ST']['delta']:.2f} ± {m2['ST_conf']['delta']:.2f}" in rows["T_δ"]
    assert f"{m1['S1']['alpha']:.2f} ± {m1['S1_conf']['alpha']:.2f}" in rows["S_α"]


def test_run_is_the_study_the_command_line_prints(tmp_path, monkeypatch):
    """sobol_study.run_sobol_study: the simulations, both methods and the files, returned as written."""
    import json

    from jaxpd import Settings

    study = sobol_study.run_sobol_study(4, 2, 0.5, Settings(rings=1), tmp_path, options=RunOptions(progress=False))
    assert study.ok and study.g.shape == study.status.shape == (2, 24) and study.samples.shape == (24, 4)
    assert study.files == (tmp_path / "g.npz", tmp_path / "indices.json", tmp_path / "convergence.png")
    assert all(f.exists() for f in study.files)
    record = json.loads((tmp_path / "indices.json").read_text())
    assert record["method2"]["ST"] == study.record["method2"]["ST"] == {n: study.method2["ST"][n] for n in NAMES}
    assert record["n_failed"] == int(np.sum(study.status != 0)) and record["C"] == 24
    with np.load(tmp_path / "g.npz") as f:
        np.testing.assert_array_equal(f["g"], study.g)
    assert record["warnings"] == list(study.warnings)
    # the rerun command of a warning gives that simulation again (every simulation an "outlier" here)
    point = lambda c: point_values(TABLE1, study.samples[c], 0.5)  # noqa: E731
    found = outlier_warnings(study.g, "g", study.seeds, point, Settings(rings=1), limit=0.0)
    monkeypatch.chdir(tmp_path)
    for w in found[:2]:
        assert main(shlex.split(w["command"])[1:]) in (0, 3)
        rerun = json.loads((tmp_path / f"out/rerun_{w['sample']}_{w['seed']}" / "result.json").read_text())
        assert rerun["g"] == w["value"] == study.g[list(study.seeds).index(w["seed"]), w["sample"]]


def dominant_run(X):
    """On the unit cube, g = u_α + ½ u_δ u_β, whose indices are known:
    V = 1/12 + 7/576; S_α = 48/55, S_δ = S_β = 3/55, T_δ = T_β = 4/55, the dummy 0 (a large first-order
    index and two small ones, as in the 91-cell model)."""
    u = unit(X)
    return u[:, 1] + 0.5 * u[:, 0] * u[:, 2]


DOMINANT_S1 = np.array([3, 48, 3, 0]) / 55


def iid_design(n, seed):
    """A Saltelli design in SALib's block order from independent uniform A and B (no Sobol
    sequence, so the bootstrap's independence assumption holds exactly)."""
    rng = np.random.default_rng(seed)
    A, B = LO + (HI - LO) * rng.random((2, n, D))
    blocks = np.repeat(A[:, None], D + 2, axis=1)
    for j in range(D):
        blocks[:, 1 + j, j] = B[:, j]
    blocks[:, -1] = B
    return blocks.reshape(-1, D)


def test_combined_first_order_is_sharper_where_the_index_is_large_and_never_worse():
    X = sobol.sample(N)
    y = dominant_run(X)[None]
    salib = sobol.analyze_method1(y, num_resamples=200)
    comb = sobol.analyze_method1(y, num_resamples=200, first_order="combined")
    for j, n in enumerate(NAMES):
        assert comb["S1"][n] == pytest.approx(DOMINANT_S1[j], abs=max(3 * comb["S1_conf"][n], 1e-9)), n
        assert comb["S1_conf"][n] <= 1.1 * salib["S1_conf"][n] + 1e-12, n  # the better of the two, or close
    assert comb["S1_conf"]["alpha"] < salib["S1_conf"]["alpha"] / 3  # Janon's estimator carries S_α ≈ 0.87
    assert comb["S1_weight"]["alpha"] < 0.2 and comb["S1_weight"]["dummy"] == 1.0
    assert comb["ST"] == salib["ST"]  # the totals stay SALib's (Jansen)


def test_combined_first_order_intervals_cover_the_analytic_indices():
    """95% intervals from 200 independent designs of N = 256: the weights are fitted on the same
    bootstrap that gives the interval, so this is where an optimistic interval would show."""
    inside = np.zeros(D)
    runs = 200
    for s in range(runs):
        res = sobol.first_order_combined(dominant_run(iid_design(256, s)), num_resamples=100, seed=s)
        inside += np.abs(res["S1"] - DOMINANT_S1) <= res["S1_conf"] + 1e-12
    rate = inside / runs
    assert np.all(rate[:3] >= 0.90), rate  # Binomial(200, 0.95): 0.90 is 3.2 sd below
    assert rate[3] == 1.0  # the dummy's index is exactly 0 with a zero interval


def test_first_order_estimator_arguments_are_checked():
    y = dominant_run(sobol.sample(16))[None]
    with pytest.raises(ValueError, match="first_order must be one of saltelli, combined"):
        sobol.analyze_method1(y, first_order="janon")
    with pytest.raises(ValueError, match="num_resamples >= 50"):
        sobol.analyze_method2(np.repeat(y, 2, axis=0), first_order="combined")


def _convergence_record(names, R_values, scale=1.0):
    """A convergence record (:func:`jaxpd.studies.sobol.convergence`'s layout) of made-up indices."""
    x = {"C": np.array([24, 48]), "R": np.array(R_values)}
    panel = lambda n: {  # noqa: E731
        k: {name: np.full(n, scale * (i + 1) / len(names)) for i, name in enumerate(names)}
        for k in ("S1", "ST", "S1_conf", "ST_conf")
    }
    return {**x, "N": x["C"] // 6, "by_N": panel(2), "by_R": panel(len(R_values)), "R_all": R_values[-1], "C_all": 48}


def test_convergence_figure_draws_any_input_by_its_table_symbol(tmp_path, monkeypatch):
    """s_max in a design: math text of the table's symbol, no raw name (it was "S_s_max", which
    matplotlib refused); a panel of one R is points with intervals; the axis holds every estimate."""
    from matplotlib.mathtext import MathTextParser

    from jaxpd.figures import sobol as figures
    from jaxpd.model.inputs import symbols

    parser = MathTextParser("agg")
    for name, symbol in symbols().items():
        parser.parse(figures._index_label("T", name, None))  # raises on a label math text refuses
        assert figures.math_symbol(symbol) == symbol.replace("_", "_{", 1) + ("}" if "_" in symbol else "")
    conv = _convergence_record(["s_max", "nu", "dummy"], [1], scale=6.0)  # estimates up to 6 ± 6
    drawn = {}
    original = figures.Figure

    def capture(*args, **kwargs):
        drawn["fig"] = original(*args, **kwargs)
        return drawn["fig"]

    monkeypatch.setattr(figures, "Figure", capture)
    figures.plot_convergence(conv, tmp_path / "c.png")
    upper, lower = drawn["fig"].axes
    assert upper.get_ylim()[1] >= 6.0 and lower.get_ylim()[1] >= 12.0  # the estimates, and 6 + 6 where drawn
    labels = [t.get_text() for t in upper.get_legend().get_texts()]
    assert "$S_{s_{max}}$" in labels and "$T_{ν}$" in labels
    assert len(lower.containers) == 6  # one R: each index a point with its interval (errorbar)
    assert len({round(float(c.lines[0].get_xdata()[0]), 6) for c in lower.containers}) == 6  # side by side
    assert (tmp_path / "c.png").stat().st_size > 10_000
