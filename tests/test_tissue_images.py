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
    ],
)
def test_scene_command_refuses_before_writing(tmp_path, capsys, extra, message):
    from jaxpd.cli import main

    np.save(tmp_path / "labels.npy", _discs((80, 100), CENTRES[:3], 9.0))
    out = tmp_path / "scene.npz"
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
