"""Sweeps (:mod:`jaxpd.studies.sweeps`, ``jaxpd sweep``): Figs. 5–6 of Section 4.2, a sweep of any
input, and the animation, on numbers (not pixels), at tiny size.

The figures' studies have 12 jobs per chunk on the 19-cell scene and the sweeps of any input 6
(3 points × 2 seeds), so the module compiles the simulation twice (plus once for the recorded
frames of the animation)."""

import json

import numpy as np
import pytest
from PIL import Image

from jaxpd import ParameterError, Params, Settings, draw_noise
from jaxpd.cli import main
from jaxpd.figures.animation import animate
from jaxpd.inference.surrogate import fit_surrogate
from jaxpd.io import to_jsonable
from jaxpd.model.deformation import a1, a2
from jaxpd.studies import sweeps
from jaxpd.studies.runner import RunOptions, run_study
from jaxpd.studies.seeds import seed_stats, standard_error
from jaxpd.studies.sweep_study import check_sweep, study_dir
from jaxpd.studies.sweeps import sweep

SETTINGS = Settings(rings=2)  # 19 cells
SEEDS = 6
ALPHAS = (0.3, 0.65, 1.0)
CHUNK = 12  # = 2 alphas × 6 seeds: every chunk of every study has the same shape
RUN = RunOptions(chunk_size=CHUNK, progress=False)


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("sweep_cache")


@pytest.fixture(scope="module")
def fig5(cache):
    return sweeps.sweep_alpha(ALPHAS, (1.08,), (0.0, 0.5), SEEDS, SETTINGS, cache, options=RUN)


@pytest.fixture(scope="module")
def fig6(cache):
    return sweeps.sweep_death((0.3, 0.5, 0.7), (0.5, 1.0), SEEDS, SETTINGS, cache, options=RUN)


def test_g_decreases_as_alpha_decreases(fig5):
    upper, lower = fig5
    assert (upper.curves, lower.curves) == ("delta", "beta")
    # one study: the 6 distinct (δ, α, β) points (β = 0.5 is in both panels) × 6 seeds, 12 a chunk
    assert upper.design == lower.design and upper.n_chunks == lower.n_chunks == 3
    for curve in (upper.lines["g"][1.08], lower.lines["g"][0.0]):
        assert np.all(curve.n_ok == SEEDS)
        assert np.all(np.diff(curve.mean) > 0), curve.mean  # seed means fall as alpha falls
        # every step is clear of the seed noise: the seeds are common random numbers (the same
        # noise at every alpha), so compare paired differences with their standard error
        diff = np.diff(curve.per_seed, axis=1)
        se = diff.std(axis=0, ddof=1) / np.sqrt(SEEDS)
        assert np.all(diff.mean(axis=0) > 3 * se), (diff.mean(axis=0), se)


def test_beta_zero_alpha_one_gives_zero(fig5):
    c = fig5[1].lines["g"][0.0]
    assert c.x[-1] == 1.0
    np.testing.assert_allclose(c.per_seed[:, -1], 0.0, atol=1e-12)
    assert c.n_failed[-1] == 0


def test_alpha_one_stays_near_a1(fig6):
    c = fig6.lines["g"][1.0]
    d = c.x
    assert np.all(c.n_ok == SEEDS)
    assert np.all(np.abs(c.mean - a1(d)) < 0.05)
    # much nearer A1 than A2 at every d, and below alpha = 0.5's curve
    assert np.all(np.abs(c.mean - a1(d)) < 0.25 * np.abs(a2(d)))
    assert np.all(fig6.lines["g"][0.5].mean < c.mean)


def test_fig6_is_one_study_with_the_numbers_of_one_study_per_d(fig6):
    assert fig6.design.names == ("d", "alpha") and fig6.n_chunks == 3  # 36 jobs in chunks of 12
    samples = np.array([[1.08, 0.5, 0.5], [1.08, 1.0, 0.5]])
    for j, d in enumerate((0.3, 0.5, 0.7)):
        alone = run_study(samples, np.arange(SEEDS), d, SETTINGS, None, options=RUN)
        for i, alpha in enumerate((0.5, 1.0)):  # bit for bit: the dying sets are each seed's, nested along d
            np.testing.assert_array_equal(fig6.lines["g"][alpha].per_seed[:, j], alone.data["g"][:, i])
            np.testing.assert_array_equal(fig6.lines["g"][alpha].status[:, j], alone.data["status"][:, i])


def test_fig6_effective_fraction_surrogate_and_record(fig6):
    np.testing.assert_allclose(fig6.x_effective, np.round(np.array([0.3, 0.5, 0.7]) * 19) / 19)
    sur = fit_surrogate(fig6, holdout=0.2)
    e = sur.fit_error
    assert e["n_test"] >= 1 and e["n_train"] + e["n_test"] == 6
    assert np.isfinite(e["holdout_rmse"]) and e["holdout_rmse"] < 0.2
    # better than the constant that knows the training means: the surrogate resolves g(d, alpha)
    held = {(h["d"], h["alpha"]) for h in e["holdout_points"]}
    points = [(x, a, m) for a, c in fig6.lines["g"].items() for x, m in zip(c.x, c.mean)]
    constant = np.mean([m for x, a, m in points if (float(x), float(a)) not in held])
    constant_rmse = np.sqrt(np.mean([(h["mean"] - constant) ** 2 for h in e["holdout_points"]]))
    assert e["holdout_rmse"] < 0.75 * constant_rmse, (e["holdout_rmse"], constant_rmse)
    rec = json.loads(json.dumps(to_jsonable(sweeps.record_sweep(fig6, sur))))
    assert rec["surrogate"]["holdout_rmse"] == pytest.approx(e["holdout_rmse"])
    assert np.shape(rec["lines"]["g"][0]["per_seed"]) == (SEEDS, 3)
    np.testing.assert_array_equal(rec["A2"], a2(fig6.x_effective))
    assert rec["below_A2"] == sweeps.below_a2(fig6)


def test_a2_margin_is_the_mean_above_a2_in_standard_errors():
    d = np.array([0.3, 0.5, 0.5, 0.7])
    mean, se = np.array([-0.1, -0.4, np.nan, -0.2]), np.array([0.01, 0.02, 0.01, 0.0])
    ref, margin, z = sweeps.a2_margin(d, mean, se)
    np.testing.assert_array_equal(ref, np.sqrt(1 - d) - 1)
    np.testing.assert_array_equal(margin, mean - ref)
    np.testing.assert_allclose(z[:2], margin[:2] / se[:2])
    assert np.isnan(z[2]) and np.isnan(z[3])  # no mean; no standard error
    ref3, margin3, z3 = (float(v) for v in sweeps.a2_margin(0.5, -0.1, 0.05, dim=3))  # scalars, in 3-D
    assert ref3 == pytest.approx(np.cbrt(0.5) - 1) and margin3 == pytest.approx(-0.1 - ref3)
    assert z3 == pytest.approx(margin3 / 0.05)


def test_below_a2_lists_the_points_of_a_negative_margin():
    from types import SimpleNamespace

    x = np.array([0.3, 0.5, 0.7])
    mean, se = np.sqrt(1 - x) - 1 + np.array([0.01, -0.03, -0.01]), np.array([0.01, 0.01, 0.0])
    curve = sweeps.Curve(x, mean, se, se * 2, np.full(3, 4), np.zeros(3, int), np.zeros((4, 3)), np.zeros((4, 3)))
    s = SimpleNamespace(x="d", lines={"g": {0.3: curve}}, outputs=("g",), dim=2, curves="alpha")
    below = sweeps.below_a2(s)
    _, margin, z = sweeps.a2_margin(x, mean, se)
    assert [p["d"] for p in below] == [0.5, 0.7] and [p["alpha"] for p in below] == [0.3, 0.3]
    assert [p["margin"] for p in below] == [-margin[1], -margin[2]]  # a2 − mean: positive below the curve
    assert below[0]["z"] == -z[1] and below[1]["z"] is None  # no standard error: no z


def test_standard_error_of_the_converged_seeds():
    g = np.array([[1.0, 2.0, 5.0], [3.0, np.nan, 6.0], [100.0, 4.0, 7.0]])
    status = np.array([[0, 0, 0], [0, 1, 1], [1, 0, 1]])
    _, std, n_ok, _ = seed_stats(g, status)
    se = standard_error(std, n_ok)
    np.testing.assert_array_equal(se[:2], std[:2] / np.sqrt(2))
    assert np.isnan(se[2])  # one seed converged: no spread, no standard error
    assert float(standard_error(0.3, 9)) == pytest.approx(0.1)


def test_non_converged_are_counted_not_averaged():
    g = np.array([[1.0, 2.0], [3.0, np.nan], [100.0, 4.0]])
    status = np.array([[0, 0], [0, 1], [1, 0]])  # 1: MAX_ITERATIONS
    mean, std, n_ok, n_failed = seed_stats(g, status)
    np.testing.assert_allclose(mean, [2.0, 3.0])
    np.testing.assert_array_equal(n_ok, [2, 2])
    np.testing.assert_array_equal(n_failed, [1, 1])
    assert np.isfinite(std).all()


def test_rerun_computes_nothing(fig5, fig6, cache):
    again5 = sweeps.sweep_alpha(ALPHAS, (1.08,), (0.0, 0.5), SEEDS, SETTINGS, cache, options=RUN)
    again6 = sweeps.sweep_death((0.3, 0.5, 0.7), (0.5, 1.0), SEEDS, SETTINGS, cache, options=RUN)
    # the fixtures ran first on an empty cache: they computed every chunk, the reruns none
    assert fig6.computed_chunks == fig6.n_chunks > 0
    assert fig5[0].computed_chunks == fig5[0].n_chunks > 0
    assert again5[0].computed_chunks == 0 and again5[1].computed_chunks == 0 and again6.computed_chunks == 0
    np.testing.assert_array_equal(again5[0].lines["g"][1.08].per_seed, fig5[0].lines["g"][1.08].per_seed)
    np.testing.assert_array_equal(again6.lines["g"][0.5].per_seed, fig6.lines["g"][0.5].per_seed)


def test_physics_code_is_in_the_cache_key(monkeypatch, tmp_path):
    from jaxpd.studies import fingerprint

    paths = {p.relative_to(p.parents[1]).as_posix() for p in fingerprint.physics_modules()}
    assert {
        "solve/adr.py",
        "model/forces.py",
        "solve/death.py",
        "solve/wide_queue.py",
        "solve/driver.py",
        "model/weights.py",
        "model/__init__.py",
    } <= paths
    assert {p.split("/")[0] for p in paths} == {"model", "solve"}  # studies, inference, figures, cli are not physics
    samples = np.array([[1.08, 0.5, 0.5]])
    before = study_dir(tmp_path, "t", samples, [0], 0.5, SETTINGS, CHUNK)
    assert study_dir(tmp_path, "t", samples, [0], 0.5, SETTINGS, CHUNK) == before
    monkeypatch.setattr(fingerprint, "code_hash", lambda: "an edited physics module")
    assert study_dir(tmp_path, "t", samples, [0], 0.5, SETTINGS, CHUNK) != before  # recomputes, not refused


def test_sweep_cli_writes_json_and_pictures(tmp_path, fig5, fig6, cache, capsys):
    args = [
        "sweep",
        "--rings",
        "2",
        "--seeds",
        str(SEEDS),
        "--alphas",
        "0.3,0.65,1",
        "--deltas",
        "1.08",
        "--betas",
        "0,0.5",
        "--ds",
        "0.3,0.5,0.7",
        "--fig6-alphas",
        "0.5,1",
        "--chunk-size",
        str(CHUNK),
        "--cache",
        str(cache),
        "--out",
        str(tmp_path),
    ]
    assert main(args) == 0
    rec = json.loads((tmp_path / "sweep.json").read_text())
    assert rec["fig5"]["delta"]["computed_chunks"] == 0 and rec["fig6"]["computed_chunks"] == 0  # the fixtures' cache
    assert rec["fig6"]["surrogate"]["holdout_rmse"] is not None
    assert rec["fig5"]["delta"]["lines"]["g"][0]["mean"] == list(fig5[0].lines["g"][1.08].mean)  # bit for bit
    assert rec["fig5"]["beta"]["lines"]["g"][1]["per_seed"] == fig5[1].lines["g"][0.5].per_seed.tolist()
    out = capsys.readouterr().out
    assert "Fig. 5: 3 alphas × (1 deltas + 2 betas)" in out and "points with the seed mean below A2" in out
    for name in ("sweep_fig5.png", "sweep_fig6.png"):
        assert (tmp_path / name).stat().st_size > 10_000
    refused = tmp_path / "refused"
    assert main(["sweep", "--rings", "2", "--ds", "0.5,1.5", "--out", str(refused)]) == 2
    assert not refused.exists()  # refused before Fig. 5 ran: nothing computed, nothing written
    assert "--ds: d (the fraction of dying cells) must lie in [0, 1], got 1.5" in capsys.readouterr().err
    assert main(["sweep", "--rings", "2", "--fig6-beta", "-1", "--out", str(refused)]) == 2
    assert "--fig6-delta, --fig6-beta: beta" in capsys.readouterr().err and not refused.exists()


def test_animation_writes_gif_with_requested_frames(tmp_path):
    noise = draw_noise(1, 19, 0.5)
    a = animate(Params(1.08, 0.5, 0.5), noise, SETTINGS, tmp_path, n_frames=7, fps=5)
    with Image.open(a.gif) as im:
        assert im.n_frames == 7
    assert a.n_frames == 7 and a.load_steps[0] == 0
    assert a.load_steps == sorted(a.load_steps) and a.load_steps[-1] == int(a.result.load_steps)
    assert a.snapshot.stat().st_size > 10_000 and a.frame.stat().st_size > 5_000
    # the frames are the simulation's own: its last recorded state is the final one
    last = np.flatnonzero(np.asarray(a.result.frames.load_step) >= 0)[-1]
    np.testing.assert_array_equal(np.asarray(a.result.frames.alive)[last], np.asarray(a.result.alive))
    np.testing.assert_allclose(np.asarray(a.result.frames.y)[last], np.asarray(a.result.positions))

    # the command line (same scene, so the same compiled simulation): GIF, PNGs and a JSON
    out = tmp_path / "cli"
    assert main(["animate", "--rings", "2", "--seed", "1", "--frames", "7", "--out", str(out)]) == 0
    rec = json.loads((out / "animation.json").read_text())
    assert rec["n_frames"] == 7 and rec["frame_load_steps"] == a.load_steps and rec["g"] == float(a.result.g)
    with Image.open(out / "animation.gif") as im:
        assert im.n_frames == 7
    assert (out / "animation_before_after.png").exists() and (out / "animation_frame.png").exists()
    assert main(["animate", "--rings", "2", "--frames", "1", "--out", str(out)]) == 2
    # a still beyond the frames actually recorded is refused after the simulation, before any file
    again = tmp_path / "again"
    recorded = len(np.flatnonzero(np.asarray(a.result.frames.load_step) >= 0))
    assert recorded < 200
    with pytest.raises(ParameterError, match=f"still must index one of the {recorded} GIF frames"):
        animate(Params(1.08, 0.5, 0.5), noise, SETTINGS, again, n_frames=200, still=recorded)
    assert not any(again.glob("*.gif")) and not any(again.glob("*.png"))


# --------------------------------------------------------------------------- a sweep of any input

ANY_SEEDS = 2
ANY_CHUNK = 6  # = 3 points × 2 seeds: every chunk of these studies has the same shape
ANY_RUN = RunOptions(chunk_size=ANY_CHUNK, progress=False)
ANY_DS = (0.2, 0.5, 0.8)
DELTAS = (1.01, 1.08)
N = 19


@pytest.fixture(scope="module")
def any_cache(tmp_path_factory):
    return tmp_path_factory.mktemp("any_sweep_cache")


@pytest.fixture(scope="module")
def death(any_cache):
    outputs = ("survivors", "g")
    return sweep("d", ANY_DS, output=outputs, seeds=ANY_SEEDS, settings=SETTINGS, cache=any_cache, options=ANY_RUN)


@pytest.fixture(scope="module")
def alpha(any_cache):
    return sweep("alpha", ALPHAS, "delta", DELTAS, seeds=ANY_SEEDS, settings=SETTINGS, cache=any_cache, options=ANY_RUN)


def test_survivors_along_d_is_one_minus_the_dying_fraction(death):
    line = death.lines["survivors"][None]
    expected = 1.0 - np.round(np.array(ANY_DS) * N) / N
    ok = line.n_ok == ANY_SEEDS
    assert ok.any()
    np.testing.assert_array_equal(line.mean[ok], expected[ok])
    np.testing.assert_array_equal(death.x_effective, np.round(np.array(ANY_DS) * N) / N)
    assert death.design.names == ("d",) and not death.design.dummy


def test_alpha_with_delta_curves_equals_the_fig5_sweep(alpha, any_cache):
    # Fig. 5 runs its two panels as one study over (alpha, delta, beta): the same numbers
    upper, lower = sweeps.sweep_alpha(ALPHAS, DELTAS, (0.0, 0.5), ANY_SEEDS, SETTINGS, any_cache, options=ANY_RUN)
    assert upper.design.names == ("alpha", "delta", "beta")
    for delta in DELTAS:
        mine, paper = alpha.lines["g"][delta], upper.lines["g"][delta]
        np.testing.assert_array_equal(mine.per_seed, paper.per_seed)  # bit for bit: same samples, same noise
        np.testing.assert_array_equal(mine.status, paper.status)
        np.testing.assert_array_equal(mine.mean, paper.mean)
        ok = mine.n_ok > 1
        np.testing.assert_array_equal(mine.se[ok], paper.std[ok] / np.sqrt(mine.n_ok[ok]))
    np.testing.assert_array_equal(lower.lines["g"][0.5].per_seed, alpha.lines["g"][1.08].per_seed)  # the shared point
    assert alpha.design.names == ("alpha", "delta") and alpha.design.bounds == ((0.3, 1.0), (1.01, 1.08))


def test_any_rerun_computes_nothing(death, alpha, any_cache):
    again = sweep(
        "alpha", ALPHAS, "delta", DELTAS, seeds=ANY_SEEDS, settings=SETTINGS, cache=any_cache, options=ANY_RUN
    )
    assert again.computed_chunks == 0 and again.n_chunks == alpha.n_chunks > 0
    np.testing.assert_array_equal(again.lines["g"][1.08].per_seed, alpha.lines["g"][1.08].per_seed)
    other = sweep(
        "alpha",
        ALPHAS,
        "delta",
        DELTAS,
        seeds=ANY_SEEDS,
        settings=SETTINGS,
        cache=any_cache,
        options=ANY_RUN,
        fixed={"beta": 0.0},
    )  # another design: its own folder, never the old one's chunks
    assert other.computed_chunks == other.n_chunks


@pytest.mark.parametrize(
    "kwargs, words",
    [
        (dict(x="foo", x_values=(1, 2)), ("x: unknown input 'foo'", "delta, alpha")),
        (dict(x="alpha", x_values=(0.3, 1.6)), ("x_values: alpha", "(0, 1.5]", "1.6")),
        (dict(x="alpha", x_values=(0.3,)), ("x_values: alpha needs at least 2",)),
        (dict(x="alpha", x_values=(0.3, 0.3)), ("once",)),
        (dict(x="d", x_values=(0.2, 0.5), curves="d", curve_values=(0.1,)), ("curves: d is already on the x-axis",)),
        (dict(x="d", x_values=(0.2, 0.5), curves="nu", curve_values=(0.5,)), ("curve_values: nu", "(-1, 0.5)")),
        (dict(x="d", x_values=(0.2, 0.5), curves="beta"), ("curves: give the values of beta",)),
        (dict(x="d", x_values=(0.2, 0.5), output="h"), ("output: unknown output 'h'", "survivors")),
        (dict(x="d", x_values=(0.2, 0.5), fixed={"d": 0.3}), ("fixed: d is swept",)),
        (dict(x="d", x_values=(0.2, 0.5), fixed={"nu": 0.7}), ("fixed: nu", "(-1, 0.5)", "0.7")),
        (dict(x="d", x_values=(0.2, 0.5), fixed={"h": 0.7}), ("fixed: unknown input 'h'",)),
    ],
)
def test_bad_any_sweeps_are_refused_before_any_work(kwargs, words, tmp_path):
    with pytest.raises(ParameterError) as exc:
        check_sweep(**kwargs)
    for w in words:
        assert w in str(exc.value)
    with pytest.raises(ParameterError):
        sweep(**kwargs, seeds=ANY_SEEDS, settings=SETTINGS, cache=tmp_path / "cache")
    assert not (tmp_path / "cache").exists()


def test_any_sweep_command_line_writes_json_and_picture(tmp_path, alpha, any_cache, capsys):
    design = tmp_path / "fixed.toml"
    design.write_text('names = ["alpha"]\nbounds = [[0.3, 1.0]]\noutputs = ["g", "J"]\n[fixed]\nbeta = 0.5\n')
    out = tmp_path / "out"
    args = [
        "sweep",
        "--x",
        "alpha",
        "--values",
        "0.3,0.65,1",
        "--curves",
        "delta",
        "--curve-values",
        "1.01,1.08",
        "--design",
        str(design),
        "--rings",
        "2",
        "--seeds",
        str(ANY_SEEDS),
        "--chunk-size",
        str(ANY_CHUNK),
        "--cache",
        str(any_cache),
        "--out",
        str(out),
    ]
    assert main(args) == 0
    record = json.loads((out / "sweep.json").read_text())["sweep"]
    assert (out / "sweep.png").stat().st_size > 0
    assert record["x"] == "alpha" and record["curves"] == "delta" and record["outputs"] == ["g", "J"]
    g = [line["per_seed"] for line in record["lines"]["g"]]
    assert "g against alpha (delta = 1.08)" in capsys.readouterr().out
    # the design file fixes β at its default: the same numbers as the API's sweep
    np.testing.assert_array_equal(np.asarray(g[1], float), alpha.lines["g"][1.08].per_seed)


@pytest.mark.parametrize(
    "extra, words",
    [
        (["--x", "alpha", "--values", "0.3,0.5", "--figure", "5"], "--x and --figure are two kinds of sweep"),
        (["--x", "alpha", "--values", "0.3,0.5", "--ds", "0.1,0.2"], "--x and --ds"),
        (["--curves", "delta", "--curve-values", "1.01"], "--curves, --curve-values: only for a sweep of any input"),
        (["--x", "alpha"], "--x alpha needs --values"),
        (["--x", "alpha", "--values", "0.3,1.6"], "--values: alpha"),
        (["--x", "nu", "--values", "0.3,0.4", "--output", "h"], "--output: unknown output 'h'"),
        (["--x", "alpha", "--values", "0.3,0.5", "--design", "missing.toml"], "missing.toml"),
    ],
)
def test_any_sweep_command_line_refusals_make_no_folder(extra, words, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["sweep", *extra, "--rings", "2", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert words in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_design_file_varying_another_input_is_refused(tmp_path, capsys):
    design = tmp_path / "d.toml"
    design.write_text('names = ["nu"]\nbounds = [[0.3, 0.45]]\n')
    out = tmp_path / "out"
    assert main(["sweep", "--x", "alpha", "--values", "0.3,0.5", "--design", str(design), "--out", str(out)]) == 2
    assert "varies nu" in capsys.readouterr().err and not out.exists()


def test_sweep_points_print_rounded_and_stay_apart():
    """0.363333 (of 0.3:0.4:4) prints as 0.363; two values alike at 3 digits get more; the values
    themselves are not rounded."""
    from jaxpd.cli.sweep import _short

    assert _short([0.3, 0.333333, 0.366667, 0.4]) == ["0.3", "0.333", "0.367", "0.4"]
    assert _short([0.5, 0.5004]) == ["0.5", "0.5004"]
    assert _short([1.0, 2.0]) == ["1", "2"]


def test_a_sweep_warns_of_its_outliers_with_the_command_of_each_point(alpha):
    """An outlier of a sweep of any input (one planted here) is named by its point and seed, and
    its command sets that point's x and curve values."""
    import dataclasses
    import shlex

    from jaxpd.studies.index_warnings import sweep_warnings

    lines = {o: dict(per) for o, per in alpha.lines.items()}
    planted = lines["g"][DELTAS[1]].per_seed.copy()
    planted[1, 2] = 5.0  # seed row 1 at α = 1.0 on the δ = 1.08 curve
    lines["g"][DELTAS[1]] = lines["g"][DELTAS[1]]._replace(per_seed=planted)
    found = sweep_warnings([dataclasses.replace(alpha, lines=lines)], SETTINGS)
    outliers = [w for w in found if w["kind"] == "outlier" and w["value"] == 5.0]
    assert len(outliers) == 1 and found[-1]["kind"] == "hint"
    w = outliers[0]
    assert (w["sample"], w["seed"]) == (len(ALPHAS) + 2, int(alpha.seeds[1]))
    words = shlex.split(w["command"])
    assert float(words[words.index("--alpha") + 1]) == ALPHAS[2]
    assert float(words[words.index("--delta") + 1]) == DELTAS[1]
    assert words[words.index("--seed") + 1] == str(int(alpha.seeds[1]))
