"""The studies in 3-D: the sweeps (Figs. 5 and 6, and of any input), the emulated Sobol study and
the calibration run a 3-D scene, count its cells as the ball's and draw A2 = (1 − d)^(1/3) − 1.
Scenes of 13 cells (the FCC ball of one shell), two seeds."""

import dataclasses
import json

import numpy as np
import pytest
from matplotlib.figure import Figure

from jaxpd import Settings
from jaxpd.cli import main
from jaxpd.figures.plots import _a2_curve, plot_fig6
from jaxpd.io import to_jsonable
from jaxpd.model.scene import scene_cells, scene_dim
from jaxpd.studies import sweeps
from jaxpd.studies.sweeps import record_sweep, sweep

BALL = Settings(packing="fcc", shells=1)  # 13 cells
DS = (0.2, 0.4)
D_EFF = np.round(np.array(DS) * 13) / 13  # 3/13, 5/13


def test_scene_cells_and_dim_follow_the_packing():
    assert (scene_cells(BALL), scene_dim(BALL)) == (13, 3)
    assert (scene_cells(Settings(packing="disordered3d", shells=2)), scene_dim(Settings(packing="disordered3d"))) == (
        55,
        3,
    )
    assert (scene_cells(Settings(rings=2)), scene_dim(Settings(rings=2))) == (19, 2)


@pytest.fixture(scope="module")
def fig6():
    return sweeps.sweep_death(DS, (0.5, 1.0), 2, BALL, None)


def test_fig6_sweep_on_the_ball_records_the_cube_root_a2(fig6, tmp_path):
    assert fig6.n_cells == 13 and fig6.dim == 3
    np.testing.assert_allclose(fig6.x_effective, D_EFF, rtol=0, atol=1e-15)
    rec = json.loads(json.dumps(to_jsonable(sweeps.record_sweep(fig6))))
    assert rec["dim"] == 3 and rec["n_cells"] == 13
    np.testing.assert_allclose(rec["A2"], np.cbrt(1.0 - D_EFF) - 1.0, rtol=1e-14)
    assert np.all(np.asarray(rec["A2"]) > np.sqrt(1.0 - D_EFF) - 1.0 + 0.03)  # not the 2-D curve
    assert plot_fig6(fig6, None, tmp_path / "fig6.png").stat().st_size > 10_000


def test_below_a2_compares_with_the_curve_of_the_scenes_dimension(fig6):
    """A seed mean between the two curves (below the cube root's, above the square root's) lies
    below A2 in 3-D and not in 2-D."""
    x = fig6.x_effective
    between = 0.5 * ((np.cbrt(1 - x) - 1) + (np.sqrt(1 - x) - 1))
    se, std, n_ok, n_failed = np.full(2, 0.01 / np.sqrt(2)), np.full(2, 0.01), np.full(2, 2), np.zeros(2, int)
    curve = sweeps.Curve(x, between, se, std, n_ok, n_failed, np.stack([between] * 2), np.zeros((2, 2), int))
    ball = dataclasses.replace(fig6, lines={"g": {0.5: curve}})
    below = sweeps.below_a2(ball)
    assert [b["d"] for b in below] == pytest.approx(list(x))
    assert [b["a2"] for b in below] == pytest.approx(list(np.cbrt(1 - x) - 1), rel=1e-14)
    assert sweeps.below_a2(dataclasses.replace(ball, dim=2)) == []


def test_the_a2_curve_is_drawn_with_the_dimensions_label():
    ax = Figure().subplots()
    dd = np.linspace(0.0, 0.9, 5)
    _a2_curve(ax, dd, 3, "k-")
    _a2_curve(ax, dd, 2, "k--")
    cube, square = ax.get_lines()
    assert cube.get_label() == "A2: g = (1 − d)^(1/3) − 1" and "√" in square.get_label()
    np.testing.assert_allclose(cube.get_ydata(), np.cbrt(1 - dd) - 1)
    np.testing.assert_allclose(square.get_ydata(), np.sqrt(1 - dd) - 1)


def test_a_sweep_of_any_input_on_the_ball_counts_its_cells():
    s = sweep("d", [0.2, 0.5], seeds=2, settings=BALL)
    assert s.n_cells == 13 and s.dim == 3
    np.testing.assert_allclose(s.x_effective, np.round(np.array([0.2, 0.5]) * 13) / 13)
    assert record_sweep(s)["dim"] == 3


def test_sweep_command_runs_fig5_on_the_ball(tmp_path):
    out = tmp_path / "sweep"
    assert (
        main(
            [
                "sweep",
                "--figure",
                "5",
                "--packing",
                "fcc",
                "--shells",
                "1",
                "--seeds",
                "2",
                "--alphas",
                "0.5,1",
                "--deltas",
                "1.08",
                "--betas",
                "0.5",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    rec = json.loads((out / "sweep.json").read_text())
    assert rec["size"] == {"shells": 1, "seeds": [0, 1]}
    assert rec["fig5"]["delta"]["n_cells"] == 13 and rec["fig5"]["beta"]["dim"] == 3
    assert np.shape(rec["fig5"]["delta"]["lines"]["g"][0]["per_seed"]) == (2, 2)
    assert (out / "sweep_fig5.png").exists()


def test_emulated_sobol_command_runs_on_the_ball(tmp_path):
    out = tmp_path / "emu"
    assert (
        main(
            [
                "sobol",
                "--emulator",
                "--packing",
                "fcc",
                "--shells",
                "1",
                "--train-N",
                "2",
                "--N-eval",
                "64",
                "--R",
                "2",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    rec = json.loads((out / "emulated.json").read_text())
    assert rec["settings"]["train_C"] == 12 and rec["settings"]["C_eval"] == 384
    assert all(len(rec[m][k + "_interval"]["alpha"]) == 2 for m in ("method1", "method2") for k in ("S1", "ST"))
    with np.load(out / "g.npz") as z:
        assert z["g"].shape == (2, 12) and np.isfinite(z["g"]).sum() >= 20


def test_calibrate_command_fits_alpha_on_the_ball(tmp_path):
    out = tmp_path / "fit"
    assert (
        main(
            [
                "calibrate",
                "--packing",
                "fcc",
                "--shells",
                "1",
                "--observed-g",
                "-0.05",
                "--d",
                "0.5",  # at 0.3 g's range over alpha on this ball came from runs now non_affine
                "--seeds",
                "4",
                "--grid",
                "6",
                "--steps",
                "20",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    rec = json.loads((out / "fit.json").read_text())
    assert rec["converged"] is True and 0.3 < rec["alpha"] < 1.0
    assert min(r["g_min"] for r in rec["reachable"]) < -0.05 < max(r["g_max"] for r in rec["reachable"])
