"""Sweeps of Section 4.2 (Figs. 5–6) and the animation, on numbers (not pixels), at tiny size.

Every run_study call here has 12 jobs per chunk on the 19-cell scene, so the whole module
compiles the simulation once (plus once for the recorded frames of the animation)."""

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
from jaxpd.studies.seeds import seed_stats

SETTINGS = Settings(rings=2)  # 19 cells
SEEDS = 6
ALPHAS = (0.3, 0.65, 1.0)
CHUNK = 12  # = 2 alphas × 6 seeds: every chunk of every study has the same shape


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("sweep_cache")


@pytest.fixture(scope="module")
def fig5(cache):
    return sweeps.sweep_alpha(ALPHAS, (1.08,), (0.0, 0.5), SEEDS, SETTINGS, cache, chunk_size=CHUNK)


@pytest.fixture(scope="module")
def fig6(cache):
    return sweeps.sweep_death((0.3, 0.5, 0.7), (0.5, 1.0), SEEDS, SETTINGS, cache, chunk_size=CHUNK)


def test_g_decreases_as_alpha_decreases(fig5):
    for curve in (fig5.delta_curves[1.08], fig5.beta_curves[0.0]):
        assert np.all(curve.n_ok == SEEDS)
        assert np.all(np.diff(curve.mean) > 0), curve.mean  # seed means fall as alpha falls
        # every step is clear of the seed noise: the seeds are common random numbers (the same
        # noise at every alpha), so compare paired differences with their standard error
        diff = np.diff(curve.g, axis=1)
        se = diff.std(axis=0, ddof=1) / np.sqrt(SEEDS)
        assert np.all(diff.mean(axis=0) > 3 * se), (diff.mean(axis=0), se)


def test_beta_zero_alpha_one_gives_zero(fig5):
    c = fig5.beta_curves[0.0]
    assert c.x[-1] == 1.0
    np.testing.assert_allclose(c.g[:, -1], 0.0, atol=1e-12)
    assert c.n_failed[-1] == 0


def test_alpha_one_stays_near_a1(fig6):
    c = fig6.curves[1.0]
    d = c.x
    assert np.all(c.n_ok == SEEDS)
    assert np.all(np.abs(c.mean - a1(d)) < 0.05)
    # much nearer A1 than A2 at every d, and below alpha = 0.5's curve
    assert np.all(np.abs(c.mean - a1(d)) < 0.25 * np.abs(a2(d)))
    assert np.all(fig6.curves[0.5].mean < c.mean)


def test_fig6_effective_fraction_surrogate_and_record(fig6):
    np.testing.assert_allclose(fig6.d_effective, np.round(np.array([0.3, 0.5, 0.7]) * 19) / 19)
    sur = fit_surrogate(fig6, holdout=0.2)
    e = sur.fit_error
    assert e["n_test"] >= 1 and e["n_train"] + e["n_test"] == 6
    assert np.isfinite(e["holdout_rmse"]) and e["holdout_rmse"] < 0.2
    # better than the constant that knows the training means: the surrogate resolves g(d, alpha)
    held = {(h["d"], h["alpha"]) for h in e["holdout_points"]}
    points = [(x, a, m) for a, c in fig6.curves.items() for x, m in zip(c.x, c.mean)]
    constant = np.mean([m for x, a, m in points if (float(x), float(a)) not in held])
    constant_rmse = np.sqrt(np.mean([(h["mean"] - constant) ** 2 for h in e["holdout_points"]]))
    assert e["holdout_rmse"] < 0.75 * constant_rmse, (e["holdout_rmse"], constant_rmse)
    rec = json.loads(json.dumps(to_jsonable(sweeps.record_death(fig6, sur))))
    assert rec["surrogate"]["holdout_rmse"] == pytest.approx(e["holdout_rmse"])
    assert np.shape(rec["curves"][0]["g_per_seed"]) == (SEEDS, 3)


def test_non_converged_are_counted_not_averaged():
    g = np.array([[1.0, 2.0], [3.0, np.nan], [100.0, 4.0]])
    status = np.array([[0, 0], [0, 1], [1, 0]])  # 1: MAX_ITERATIONS
    mean, std, n_ok, n_failed = seed_stats(g, status)
    np.testing.assert_allclose(mean, [2.0, 3.0])
    np.testing.assert_array_equal(n_ok, [2, 2])
    np.testing.assert_array_equal(n_failed, [1, 1])
    assert np.isfinite(std).all()


def test_rerun_computes_nothing(fig5, fig6, cache):
    again5 = sweeps.sweep_alpha(ALPHAS, (1.08,), (0.0, 0.5), SEEDS, SETTINGS, cache, chunk_size=CHUNK)
    again6 = sweeps.sweep_death((0.3, 0.5, 0.7), (0.5, 1.0), SEEDS, SETTINGS, cache, chunk_size=CHUNK)
    # the fixtures ran first on an empty cache: they computed every chunk, the reruns none
    assert fig5.computed_chunks == fig5.n_chunks > 0 and fig6.computed_chunks == fig6.n_chunks > 0
    assert again5.computed_chunks == 0 and again6.computed_chunks == 0
    np.testing.assert_array_equal(again5.delta_curves[1.08].g, fig5.delta_curves[1.08].g)
    np.testing.assert_array_equal(again6.curves[0.5].g, fig6.curves[0.5].g)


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
    before = sweeps.study_dir(tmp_path, "t", samples, [0], 0.5, SETTINGS, CHUNK)
    assert sweeps.study_dir(tmp_path, "t", samples, [0], 0.5, SETTINGS, CHUNK) == before
    monkeypatch.setattr(fingerprint, "code_hash", lambda: "an edited physics module")
    assert sweeps.study_dir(tmp_path, "t", samples, [0], 0.5, SETTINGS, CHUNK) != before  # recomputes, not refused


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
    assert rec["fig5"]["computed_chunks"] == 0 and rec["fig6"]["computed_chunks"] == 0  # the fixtures' cache
    assert rec["fig6"]["surrogate"]["holdout_rmse"] is not None
    assert rec["fig5"]["delta_curves"][0]["mean"] == pytest.approx(list(fig5.delta_curves[1.08].mean))
    for name in ("sweep_fig5.png", "sweep_fig6.png"):
        assert (tmp_path / name).stat().st_size > 10_000
    refused = tmp_path / "refused"
    assert main(["sweep", "--rings", "2", "--ds", "0.5,1.5", "--out", str(refused)]) == 2
    assert not refused.exists()  # refused before Fig. 5 ran: nothing computed, nothing written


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
