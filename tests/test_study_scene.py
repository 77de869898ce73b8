"""A scene file in every study kind (``--scene`` on ``jaxpd sobol``, ``sweep``, ``calibrate``): a
scene of the lattice's own positions gives the lattice's numbers, a kept dying set is every
seed's, two scenes never share a cache, and the refusals come before any work."""

import json
import shlex

import numpy as np
import pytest

from jaxpd import Noise, Settings, save_scene
from jaxpd.cli import main
from jaxpd.model.packing import hex_lattice
from jaxpd.model.packing3d import fcc_ball
from jaxpd.model.scene import dying_for
from jaxpd.solve.batch import noises_for_seeds
from jaxpd.studies.design import TABLE1, Design
from jaxpd.studies.index_warnings import point_values, rerun_command
from jaxpd.studies.runner import RunOptions, _study_jobs, run_study
from jaxpd.studies.study_scene import StudyScene, load_study_scene, scene_seed_noise
from jaxpd.studies.sweep_study import study_dir

QUIET = RunOptions(progress=False)
DYING_2D = [1, 5, 9, 12]  # 4 of the 19 cells of 2 rings


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    """The 2-ring hexagonal lattice (19 cells, 4 marked dying) and the 1-shell fcc ball (13 cells,
    3 marked dying) as scene files, with the packing options that give the same positions."""
    folder = tmp_path_factory.mktemp("scenes")
    flat, ball = hex_lattice(2), fcc_ball(shells=1)
    files = {}
    for name, positions, dying, options in (
        ("2d", flat, DYING_2D, ["--rings", "2"]),
        ("3d", ball, [0, 1, 2], ["--packing", "fcc", "--shells", "1"]),
    ):
        marked = np.zeros(len(positions), bool)
        marked[dying] = True
        save_scene(folder / f"{name}.npz", positions, Noise(np.full(len(positions), 0.5), marked))
        files[name] = (str(folder / f"{name}.npz"), options)
    return files


def test_a_kept_dying_set_is_every_seeds_with_its_death_order_first():
    n = 19
    marked = np.zeros(n, bool)
    marked[DYING_2D] = True
    seeds = noises_for_seeds([0, 1, 2], n, 0.5)
    kept = scene_seed_noise(Noise(np.zeros(n), marked), seeds, keep_dying=True)
    assert np.array_equal(kept.dying, np.broadcast_to(marked, (3, n)))
    assert np.array_equal(dying_for(kept.rank, 4 / n), kept.dying)  # the file's cells first in every order
    for r in range(3):  # each seed's own order within the dying cells and within the others
        for group in (marked, ~marked):
            assert np.array_equal(np.argsort(kept.rank[r][group]), np.argsort(seeds.rank[r][group]))
    assert np.array_equal(kept.omega, seeds.omega)  # ω stays each seed's own
    drawn = scene_seed_noise(Noise(np.zeros(n), marked), seeds)
    assert np.array_equal(drawn.dying, seeds.dying) and np.array_equal(drawn.rank, seeds.rank)


def test_two_scenes_never_share_a_cache():
    p = hex_lattice(2)
    marked = np.zeros(19, bool)
    marked[DYING_2D] = True
    noise = Noise(np.full(19, 0.5), marked)
    moved = StudyScene(p * 1.01, noise)
    keys = {StudyScene(p, noise).key(), moved.key(), StudyScene(p, noise, keep_dying=True).key()}
    other = StudyScene(p, noise._replace(dying=np.roll(marked, 1)), keep_dying=True)
    assert len(keys | {other.key()}) == 4
    assert StudyScene(p, noise).key() == StudyScene(p, noise._replace(dying=np.roll(marked, 1))).key()  # drawn from d
    folder = lambda scene: study_dir("c", "t", np.ones((2, 3)), [0], 0.5, Settings(), 8, scene=scene)  # noqa: E731
    assert len({folder(None), folder(StudyScene(p, noise)), folder(moved)}) == 3


def test_a_scenes_own_radii_reach_every_seeds_jobs_and_its_cache_key(tmp_path):
    p = hex_lattice(2)
    radius = np.where(np.arange(19) % 2 == 0, 1.0, 0.8)
    save_scene(tmp_path / "radii.npz", p, Noise(np.full(19, 0.5), np.zeros(19, bool), radius=radius))
    scene = load_study_scene(tmp_path / "radii.npz")
    assert np.array_equal(scene.noise.radius, radius)
    assert scene.key() != scene._replace(noise=scene.noise._replace(radius=None)).key()
    jobs, _, _ = _study_jobs(np.array([[1.08, 0.5, 0.5]]), [0, 1, 2], 0.3, Settings(), None, TABLE1, scene)
    assert np.array_equal(jobs.noise.radius, np.tile(radius, (3, 1)))  # every seed's job, the file's radii


def test_a_scene_of_the_lattice_runs_as_the_lattice_and_keeps_its_dying_set(scenes):
    samples = np.array([[1.08, 0.5, 0.5], [1.1, 0.8, 0.2]])
    lattice = run_study(samples, [0, 1], 0.3, Settings(rings=2), options=QUIET)
    scene = load_study_scene(scenes["2d"][0])
    on_scene = run_study(samples, [0, 1], 0.3, Settings(), options=QUIET, scene=scene)
    assert np.array_equal(lattice.data["g"], on_scene.data["g"])
    jobs, positions, _ = _study_jobs(samples, [0, 1], 4 / 19, Settings(), None, TABLE1, scene._replace(keep_dying=True))
    assert np.array_equal(positions, hex_lattice(2)) and np.array_equal(
        jobs.noise.dying, np.tile(scene.noise.dying, (4, 1))
    )


def test_a_scene_studys_rerun_command_reproduces_its_simulation(scenes, tmp_path):
    scene = load_study_scene(scenes["2d"][0], keep_dying=True)
    samples = np.array([[1.08, 0.6, 0.5]])
    study = run_study(samples, [0, 3], scene.d, Settings(), options=QUIET, scene=scene)
    command = rerun_command(point_values(TABLE1, samples[0], scene.d), 3, Settings(), str(tmp_path / "rerun"), scene)
    assert "--scene-seed 3 --scene " in command and "--scene-dying" in command and "--rings" not in command
    assert main(shlex.split(command)[1:]) == 0
    assert json.loads((tmp_path / "rerun" / "result.json").read_text())["g"] == study.data["g"][1, 0]


@pytest.mark.parametrize("dim", ["2d", "3d"])
def test_sweep_on_a_scene_file_of_the_lattice_gives_the_lattices_numbers(scenes, dim, tmp_path):
    path, packing = scenes[dim]
    common = ["sweep", "--x", "alpha", "--values", "0.5,0.9", "--seeds", "2"]
    assert main([*common, "--scene", path, "--out", str(tmp_path / "scene")]) == 0
    assert main([*common, *packing, "--out", str(tmp_path / "packing")]) == 0
    scene, packed = (json.loads((tmp_path / f / "sweep.json").read_text()) for f in ("scene", "packing"))
    assert scene["size"]["scene"] == path and scene["sweep"]["dim"] == int(dim[0])
    assert scene["sweep"]["lines"]["g"][0]["per_seed"] == packed["sweep"]["lines"]["g"][0]["per_seed"]


@pytest.mark.parametrize("dim, keep", [("2d", True), ("3d", False)])
def test_sobol_runs_on_a_scene_file(scenes, dim, keep, tmp_path):
    path, _ = scenes[dim]
    argv = ["sobol", "--scene", path, *(["--scene-dying"] if keep else ["--d", "0.25"]), "--N", "2", "--R", "2"]
    assert main([*argv, "--out", str(tmp_path)]) == 0
    record = json.loads((tmp_path / "indices.json").read_text())
    assert record["packing"] == f"scene {path}" and record["n_cells"] == (19 if dim == "2d" else 13)
    assert record["d"] == (pytest.approx(4 / 19) if keep else 0.25)


@pytest.mark.parametrize("dim, d", [("2d", "0.3"), ("3d", "0.5")])
def test_calibrate_fits_alpha_on_a_scene_file(scenes, dim, d, tmp_path):
    path, _ = scenes[dim]
    argv = ["calibrate", "--scene", path, "--observed-g", "-0.1", "--d", d, "--seeds", "4", "--grid", "6"]
    assert main([*argv, "--out", str(tmp_path)]) == 0
    fit = json.loads((tmp_path / "fit.json").read_text())
    assert fit["scene"] == path and 0 < fit["alpha"] <= 1


ALPHA_BETA = Design(("alpha", "beta"), ((0.3, 1.0), (0.0, 1.0)), outputs=("g",), dummy=False)


@pytest.mark.slow  # the training design's simulations, two GP fits and a NUTS compilation
def test_the_design_posterior_runs_on_a_scene_file_that_keeps_its_dying_set(scenes, tmp_path, capsys):
    (tmp_path / "a.toml").write_text(ALPHA_BETA.to_toml())
    argv = ["calibrate", "--study-design", str(tmp_path / "a.toml"), "--observe", "g=-0.1:0.05"]
    argv += ["--scene", scenes["2d"][0], "--scene-dying", "--seeds", "2", "--train-N", "4"]
    argv += ["--chains", "2", "--warmup", "50", "--draws", "50", "--out", str(tmp_path / "out")]
    assert main(argv) == 0
    assert f"seeds of the scene {scenes['2d'][0]} (19 cells)" in capsys.readouterr().out
    record = json.loads((tmp_path / "out" / "posterior.json").read_text())
    assert record["names"] == ["alpha", "beta"]
    manifest = json.loads(next((tmp_path / "out" / "study").glob("*.json")).read_text())
    assert manifest["d"] == pytest.approx(4 / 19)  # the scene's own fraction, simulated


@pytest.mark.parametrize(
    "argv, words",
    [
        (["sobol", "--packing", "disordered"], ["--scene gives the positions", "--packing"]),
        (["sweep", "--rings", "3"], ["--scene gives the positions", "--rings"]),
        (["calibrate", "--shells", "2", "--observed-g", "-0.1"], ["--scene gives the positions", "--shells"]),
        (["sobol", "--scene-dying", "--d", "0.3"], ["--d 0.3", "keeps its own dying set", "d = 0.210526"]),
        (["sweep", "--scene-dying", "--figure", "6"], ["--scene-dying", "a sweep over d has one point"]),
        (
            [
                "sweep",
                "--scene-dying",
                "--x",
                "alpha",
                "--values",
                "0.5,0.9",
                "--curves",
                "d",
                "--curve-values",
                "0.1,0.2",
            ],
            ["one point"],
        ),
        (["sobol", "--target-ci", "0.1", "--budget", "1000"], ["adaptive"]),
        (["calibrate", "--scene-dying", "--observed-g", "-0.1", "--d", "0.5"], ["--d 0.5", "own dying set"]),
        (["calibrate", "--scene-dying", "--study-design", "{t}/d.toml", "--observe", "g=-0.1"], ["design file sets d"]),
        (
            ["calibrate", "--scene-dying", "--study-design", "{t}/a.toml", "--observe", "g@0.3=-0.1"],
            ["d 0.3", "own dying"],
        ),
        (["simulate", "--scene-dying"], ["give --scene-seed S"]),
        (["simulate", "--scene-seed", "1", "--scene-dying"], ["--d 0.5", "own dying set"]),
    ],
)
def test_scene_refusals_are_one_line_before_any_work(scenes, argv, words, tmp_path, capsys):
    out = tmp_path / "out"
    (tmp_path / "d.toml").write_text(Design(("alpha", "d"), ((0.3, 1.0), (0.2, 0.6)), dummy=False).to_toml())
    (tmp_path / "a.toml").write_text(ALPHA_BETA.to_toml())
    argv = [word.replace("{t}", str(tmp_path)) for word in argv]
    assert main([argv[0], "--scene", scenes["2d"][0], *argv[1:], "--out", str(out)]) == 2
    lines = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith(f"jaxpd {argv[0]}: error: ")
    assert all(word in lines[0] for word in words), lines[0]
    assert not out.exists()


def test_scene_dying_needs_a_scene(capsys, tmp_path):
    assert main(["sweep", "--scene-dying", "--out", str(tmp_path / "out")]) == 2
    assert "give --scene FILE" in capsys.readouterr().err
