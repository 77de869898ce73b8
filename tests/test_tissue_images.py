"""Scenes from label images (jaxpd.model.labels, jaxpd scene): discs and balls drawn at known centres and
radii give back their centroids within half a pixel and their radii within 5 %, nuclei their
Voronoi cells as computed by hand, and bad images are refused naming what is wrong."""

import numpy as np
import pytest

from jaxpd.checks import ParameterError

draw = pytest.importorskip("skimage.draw")
tissue = pytest.importorskip("jaxpd.model.labels")

PIXEL = 0.5  # μm


def _discs(shape, centres, radius):
    """A label image of discs (labels 1, 2, ...) of ``radius`` pixels at ``centres`` (row, column)."""
    a = np.zeros(shape, np.int32)
    for i, c in enumerate(centres):
        rr, cc = draw.disk(c, radius, shape=shape)
        a[rr, cc] = i + 1
    return a


# three touching discs (centres 18 px apart), and a fourth apart from them, cut by the image's top edge
CENTRES = [(30.3, 40.7), (30.3, 58.7), (45.9, 49.7), (4.0, 49.7)]


def test_discs_give_their_centroids_and_radii():
    a = _discs((80, 100), CENTRES, 9.0)
    scene = tissue.scene_from_labels(a, PIXEL, allow_pieces=True)
    assert scene.isolated.tolist() == [4] and scene.pieces.tolist() == [3, 1]
    xy = np.array([(c * PIXEL, r * PIXEL) for r, c in CENTRES])
    inner = scene.labels != 4
    assert np.all(np.abs(scene.positions[inner] - xy[:3]) < 0.5 * PIXEL)
    assert np.allclose(scene.radii[inner], 9.0 * PIXEL, rtol=0.05)
    assert scene.border.tolist() == [4] and scene.radii[~inner][0] < 0.95 * 9.0 * PIXEL
    dropped = tissue.scene_from_labels(a, PIXEL, drop_border=True, dying=[2])
    assert dropped.labels.tolist() == [1, 2, 3] and dropped.noise.dying.tolist() == [False, True, False]
    assert len(dropped.pieces) == 1 and dropped.isolated.size == 0


def test_balls_with_anisotropic_voxels():
    voxel = np.array([2.0, 0.5, 0.5])  # Z, Y, X in μm
    z, y, x = np.meshgrid(*[np.arange(n) * s for n, s in zip((20, 60, 60), voxel)], indexing="ij")
    centres = [(20.0, 12.0, 10.3), (20.0, 12.0, 18.3)]  # x, y, z in μm: touching balls of radius 4
    a = np.zeros(z.shape, np.int32)
    for i, (cx, cy, cz) in enumerate(centres):
        a[(x - cx) ** 2 + (y - cy) ** 2 + (z - cz) ** 2 <= 4.0**2] = i + 1
    scene = tissue.scene_from_labels(a, voxel)
    assert scene.positions.shape == (2, 3)
    assert np.all(np.abs(scene.positions - np.array(centres)) < 0.5 * voxel[::-1])
    assert np.allclose(scene.radii, 4.0, rtol=0.05)


def test_nuclei_cells_are_their_clipped_voronoi_regions():
    a = _discs((120, 200), [(60, 80), (60, 110)], 3.0)  # nuclei 30 px = 15 μm apart
    reach, half = 10.0, 7.5  # μm: each cell a disc of radius 10 μm cut by the bisector 7.5 μm away
    cap = reach**2 * np.arccos(half / reach) - half * np.sqrt(reach**2 - half**2)
    area = np.pi * reach**2 - cap
    scene = tissue.scene_from_labels(a, PIXEL, "nuclei", max_radius=reach)
    assert np.allclose(scene.radii, np.sqrt(area / np.pi), rtol=0.01)


def _split():
    """Label 1 on two discs apart, label 2 on a third."""
    a = _discs((40, 90), [(20, 15), (20, 45), (20, 75)], 5)
    return np.where(a == 3, 1, a)


@pytest.mark.parametrize(
    "labels, size, kwargs, message",
    [
        (np.full((8, 8), 1.5), PIXEL, {}, "integer labels"),
        (np.zeros((8, 8), np.int32), PIXEL, {}, "empty image"),
        (_discs((40, 40), [(20, 20)], 5), PIXEL, {}, "a single cell"),
        (_split(), PIXEL, {"allow_pieces": True}, "labels [1] are not contiguous"),
        (_discs((40, 40), [(20, 15), (20, 25)], 5), 0.0, {}, "pixel size must be a positive number"),
        (np.ones((3, 8, 8), np.int32), PIXEL, {}, "3-D stack needs its voxel size"),
        (_discs((40, 40), [(20, 15), (20, 25)], 5), PIXEL, {"dying": [7]}, "dying labels [7] are not cells"),
        (_discs((40, 60), [(20, 10), (20, 48)], 5), PIXEL, {}, "falls apart into 2 pieces"),
    ],
)
def test_bad_images_are_refused_naming_what_is_wrong(labels, size, kwargs, message):
    with pytest.raises(ParameterError, match=message.replace("[", r"\[").replace("]", r"\]")):
        tissue.scene_from_labels(labels, size, **kwargs)


def test_scene_command_writes_a_scene_simulate_reads(tmp_path, capsys):
    """``jaxpd scene`` on a TIFF: the scene at the model's r0 (load_scene reads it), its record and
    picture; the dying labels as asked."""
    import json

    tifffile = pytest.importorskip("tifffile")
    from jaxpd import load_scene
    from jaxpd.cli import main

    tifffile.imwrite(tmp_path / "labels.tif", _discs((80, 100), CENTRES[:3], 9.0).astype(np.uint16))
    out = tmp_path / "scene.npz"
    args = ["scene", "--labels", str(tmp_path / "labels.tif"), "--pixel-size", "0.5", "--dying", "3", "--out", str(out)]
    assert main(args) == 0
    positions, noise = load_scene(out)
    record = json.loads(out.with_suffix(".json").read_text())
    assert noise.dying.tolist() == [False, False, True] and record["labels"] == [1, 2, 3]
    gap = np.linalg.norm(positions[0] - positions[1])
    assert gap == pytest.approx(18 * 0.5 * record["scale_to_model"]) and out.with_suffix(".png").stat().st_size > 0
    assert "jaxpd simulate --scene" in capsys.readouterr().out


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--pixel-size", "-1"], "pixel size must be a positive number"),
        (["--voxel-size", "1,1,1"], "--voxel-size is for 3-D stacks"),
        (["--pixel-size", "0.5", "--dying", "9"], "dying labels [9] are not cells"),
        (["--pixel-size", "0.5", "--dying", "2", "--d", "0.5"], "not both"),
        (["--pixel-size", "0.5", "--dying", "small.npy"], "a dying image must have the labels' shape (80, 100)"),
    ],
)
def test_scene_command_refuses_before_writing(tmp_path, capsys, extra, message):
    from jaxpd.cli import main

    np.save(tmp_path / "labels.npy", _discs((80, 100), CENTRES[:3], 9.0))
    np.save(tmp_path / "small.npy", np.ones((8, 8), np.int32))
    out = tmp_path / "scene.npz"
    extra = [str(tmp_path / e) if e.endswith(".npy") else e for e in extra]
    assert main(["scene", "--labels", str(tmp_path / "labels.npy"), *extra, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1 and not out.exists()


def test_a_file_that_is_not_an_image_is_refused(tmp_path, capsys):
    from jaxpd.cli import main

    (tmp_path / "labels.png").write_text("not an image")
    assert main(["scene", "--labels", str(tmp_path / "labels.png"), "--pixel-size", "1"]) == 2
    assert "is not a readable image" in capsys.readouterr().err


def test_without_the_extra_the_refusal_names_the_install_line(monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "skimage", None)  # import skimage fails
    with pytest.raises(ParameterError, match=r"pip install 'jaxpd\[images\]'"):
        tissue.scene_from_labels(_discs((40, 40), [(20, 15), (20, 25)], 5), PIXEL)


def _render(positions, radius, shape, pixel, keep):
    """A label image of the cells ``keep`` (labels: index + 1) drawn as discs of ``radius`` μm at
    ``positions`` (x, y in μm)."""
    a = np.zeros(shape, np.int32)
    for k in np.flatnonzero(keep):
        rr, cc = draw.disk((positions[k, 1] / pixel, positions[k, 0] / pixel), radius / pixel, shape=shape)
        a[rr, cc] = k + 1
    return a


def test_a_simulated_pair_gives_back_its_g_and_its_dying_cells(tmp_path, capsys):
    """A simulation's reference and final positions drawn as discs: ``jaxpd observe`` finds its g
    within 0.01 and exactly the cells that died, matched by label."""
    import json

    from jaxpd import Params, Settings, draw_noise, simulate
    from jaxpd.cli import main

    settings = Settings(rings=2)
    result = simulate(Params(), draw_noise(4, 19, 0.3), settings)
    assert np.isfinite(result.g)
    y0, y1 = np.asarray(result.reference_positions), np.asarray(result.positions)
    lo = np.minimum(y0.min(0), y1.min(0)) - 8.0  # μm: every disc inside the image
    y0, y1, pixel = y0 - lo, y1 - lo, 0.2
    shape = tuple((np.ceil(np.maximum(y0.max(0), y1.max(0)) / pixel) + 40).astype(int)[::-1])
    np.save(tmp_path / "before.npy", _render(y0, 3.0, shape, pixel, np.ones(19, bool)))
    np.save(tmp_path / "after.npy", _render(y1, 3.0, shape, pixel, np.asarray(result.alive)))
    died = (np.flatnonzero(~np.asarray(result.alive)) + 1).tolist()
    argv = ["observe", "--before", str(tmp_path / "before.npy"), "--after", str(tmp_path / "after.npy")]
    assert main([*argv, "--pixel-size", str(pixel), "--out", str(tmp_path / "o")]) == 0
    seen = json.loads((tmp_path / "o" / "observed.json").read_text())
    assert abs(seen["g"] - float(result.g)) < 0.01 and seen["died"] == died and seen["se"] > 0
    assert "jaxpd calibrate --d" in capsys.readouterr().out


def test_nearest_matching_undoes_the_translation():
    """Cells of a lattice shrunk by 5 % about a point and moved 4 μm, four of them gone: matched by
    nearest centroid, the labels of the after-image ignored, g is -0.05 and the gone ones died."""
    from jaxpd import hex_lattice
    from jaxpd.model.pairs import observe_pair

    before = hex_lattice(2, 5.0)
    keep = np.ones(19, bool)
    keep[[3, 8, 11, 16]] = False
    after = 0.95 * before[keep] + np.array([4.0, -3.0])
    seen = observe_pair(before, after, np.arange(1, 20), np.arange(100, 115), "nearest", reach=5.0)
    assert seen.g == pytest.approx(-0.05, abs=1e-9) and seen.died.tolist() == [4, 9, 12, 17]


def test_a_pair_with_too_few_common_cells_is_refused(tmp_path, capsys):
    from jaxpd.cli import main

    np.save(tmp_path / "before.npy", _discs((80, 100), CENTRES[:3], 9.0))
    argv = ["observe", "--before", str(tmp_path / "before.npy"), "--after", str(tmp_path / "before.npy")]
    assert main([*argv, "--pixel-size", "0.5", "--out", str(tmp_path / "o")]) == 2
    assert "3 cells in both images; at least 6 are needed" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_scene_command_reads_a_3d_stack_with_its_voxel_size(tmp_path):
    """A TIFF stack of nuclei: refused without --voxel-size, an (N, 3) scene with it."""
    tifffile = pytest.importorskip("tifffile")
    from jaxpd import load_scene
    from jaxpd.cli import main

    a = np.zeros((12, 40, 60), np.uint16)
    z, y, x = np.indices(a.shape)
    for i, cx in enumerate((18, 30)):  # voxels 2 × 0.5 × 0.5 μm: nuclei 6 μm apart, radius 2 μm
        a[(2.0 * (z - 6)) ** 2 + (0.5 * (y - 20)) ** 2 + (0.5 * (x - cx)) ** 2 <= 4.0] = i + 1
    tifffile.imwrite(tmp_path / "stack.tif", a)
    argv = ["scene", "--labels", str(tmp_path / "stack.tif"), "--kind", "nuclei", "--out", str(tmp_path / "s.npz")]
    assert main([*argv, "--pixel-size", "0.5"]) == 2
    assert main([*argv, "--voxel-size", "2,0.5,0.5"]) == 0
    positions, _ = load_scene(tmp_path / "s.npz")
    assert positions.shape == (2, 3) and (tmp_path / "s.png").exists()


@pytest.mark.parametrize("command", ["scene", "observe"])
def test_help_of_the_image_commands_speaks_to_users(command, capsys):
    from jaxpd.cli import main

    with pytest.raises(SystemExit) as exit_:
        main([command, "--help"])
    text = capsys.readouterr().out
    assert exit_.value.code == 0 and "pip install 'jaxpd[images]'" in " ".join(text.split())
    for markup in (":func:", ":mod:", ":class:", ":data:", "``"):
        assert markup not in text, markup
