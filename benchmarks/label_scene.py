"""What a label image costs to become a scene: a 2-D label image of about 1,000 touching discs (a
hexagonal sheet, radii 9.5 ± 0.3 px, drawn with scikit-image) and a 3-D stack of a few hundred
balls, each read by :func:`jaxpd.scene_from_labels` (the API) and by the whole ``jaxpd scene``
command in this process (the image read from ``.npy``, the scene, its ``.json`` and picture
written). Wall seconds, the median of 3 after one untimed run; the issue's target is a
1,000-cell image in under 10 s (docs/own_tissue.md).

    python -m benchmarks.label_scene [--out benchmarks/results/label_scene.json]

About a minute on two cores.
"""

from __future__ import annotations

if __name__ == "__main__" and not __package__:  # run as a file: its imports name the package
    raise SystemExit("run it from the repository root as: python -m benchmarks.label_scene")

import argparse
import contextlib
import io
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks.common import add_out, write_record

REPEATS = 3
SPACING_PX, RADIUS_PX, SPREAD_PX = 20.0, 9.5, 0.3
PIXEL_UM, VOXEL_UM = 0.5, (1.0, 0.5, 0.5)
BALL_UM, BALL_STEP_UM = 2.5, 4.9


def sheet(cells: int, seed: int = 0) -> np.ndarray:
    """A 2-D label image of the ``cells`` discs of a hexagonal sheet nearest its centre (touching:
    :data:`SPACING_PX` apart, radius :data:`RADIUS_PX` ± :data:`SPREAD_PX`), labels 1 … cells."""
    from skimage.draw import disk

    rng = np.random.default_rng(seed)
    k = int(np.ceil(np.sqrt(cells))) + 4
    i, j = np.meshgrid(np.arange(-k, k + 1), np.arange(-k, k + 1), indexing="ij")
    centres = np.stack([np.sqrt(3) / 2 * i.ravel(), j.ravel() + 0.5 * i.ravel()], axis=1) * SPACING_PX
    centres = centres[np.argsort(np.linalg.norm(centres, axis=1), kind="stable")[:cells]]
    centres -= centres.min(axis=0) - 2 * SPACING_PX
    a = np.zeros(tuple(np.ceil(centres.max(axis=0) + 2 * SPACING_PX).astype(int)), np.int32)
    for label, centre in enumerate(centres, start=1):
        rr, cc = disk(tuple(centre), RADIUS_PX + rng.normal(0.0, SPREAD_PX), shape=a.shape)
        a[rr, cc] = label
    return a


def stack(side: int) -> np.ndarray:
    """A 3-D label stack of ``side³`` balls of radius :data:`BALL_UM` on a cubic grid
    :data:`BALL_STEP_UM` apart (slightly closer than touching: where two balls meet, each voxel goes
    to the nearer centre), on voxels of :data:`VOXEL_UM` (Z twice as deep), labels 1 … side³."""
    from scipy.spatial import cKDTree

    voxel = np.asarray(VOXEL_UM)
    centres = (np.stack(np.meshgrid(*[np.arange(side)] * 3, indexing="ij"), -1).reshape(-1, 3) + 1) * BALL_STEP_UM
    shape = np.ceil((side + 1) * BALL_STEP_UM / voxel).astype(int)
    grid = (np.stack(np.meshgrid(*[np.arange(n) for n in shape], indexing="ij"), -1).reshape(-1, 3) + 0.5) * voxel
    distance, nearest = cKDTree(centres).query(grid)
    return np.where(distance < BALL_UM, nearest + 1, 0).reshape(tuple(shape)).astype(np.int32)


def _median_seconds(fn) -> tuple[float, list]:
    """The median wall time of :data:`REPEATS` calls of ``fn()`` after one untimed call."""
    fn()
    walls = []
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        fn()
        walls.append(time.perf_counter() - t0)
    return statistics.median(walls), walls


def _row(name: str, labels: np.ndarray, spacing, folder: Path) -> dict:
    """The API's and the command's seconds for one label image."""
    from jaxpd import scene_from_labels
    from jaxpd.cli import main

    path = folder / f"{name}.npy"
    np.save(path, labels)
    size = ["--pixel-size", str(spacing)] if labels.ndim == 2 else ["--voxel-size", ",".join(map(str, spacing))]
    argv = ["scene", "--labels", str(path), *size, "--out", str(folder / f"{name}_scene.npz")]
    quiet = lambda: contextlib.redirect_stdout(io.StringIO())  # noqa: E731  (the command's report, not timed apart)
    with quiet():
        if main(argv) != 0:  # the images are one piece each: the command writes the scene
            raise SystemExit(f"jaxpd scene refused {name}")
    api, api_walls = _median_seconds(lambda: scene_from_labels(labels, spacing))
    with quiet():
        cli, cli_walls = _median_seconds(lambda: main(argv))
    cells = len(scene_from_labels(labels, spacing).labels)
    shape = "×".join(map(str, labels.shape))
    return {"image": name, "shape": shape, "cells": cells, "api_s": api, "command_s": cli} | {
        "api_walls": api_walls,
        "command_walls": cli_walls,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    add_out(ap, "label_scene.json")
    args = ap.parse_args(argv)
    from benchmarks.tables import render

    with tempfile.TemporaryDirectory() as tmp:
        rows = [_row("sheet_1000", sheet(1000), PIXEL_UM, Path(tmp)), _row("stack_343", stack(7), VOXEL_UM, Path(tmp))]
    record = {"repeats": REPEATS, "target_s": 10.0, "rows": rows}
    write_record(args.out, record, argv)
    print(render("label_scene", record))
    return 0


if __name__ == "__main__":
    sys.exit(main())
