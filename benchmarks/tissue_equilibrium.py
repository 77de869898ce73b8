"""How far is a segmented tissue from the model's equilibrium? Label images of jittered hexagonal
sheets of touching discs (as a segmenter gives them: centres jittered by ``JITTER`` px, radii
9.5 ± ``SPREAD`` px, 0.5 μm pixels) are read by :func:`jaxpd.scene_from_labels`, each cell at its
own measured radius (``radii="own"``, the default of ``jaxpd scene``) or every cell at the model's
r0 with the scene scaled to it (``"one"``, :func:`jaxpd.model.labels.in_model_units`, ``jaxpd scene
--one-radius``). Given: the RMS strain of the measured bonds against their force-free lengths
(``(rj + rk)``, or ``2 r0``), and the motion from those measured positions to the reference ``Y0``
of Eq. (11) (after the initial growth's relaxations, no cell dying; at β = 0 the first relaxation
makes all of it) in units of r0, RMS and largest, and the pieces the horizons split each sheet
into (accepted here: a lone cell feels no force and stays) (docs/own_tissue.md).

    python -m benchmarks.tissue_equilibrium [--out benchmarks/results/tissue_equilibrium.json]

About two minutes on two cores.
"""

from __future__ import annotations

if __name__ == "__main__" and not __package__:  # run as a file: its imports name the package
    raise SystemExit("run it from the repository root as: python -m benchmarks.tissue_equilibrium")

import argparse
import sys

import numpy as np

from benchmarks.common import add_out, markdown_table, write_record

JITTER, SPREAD, SEEDS = 1.0, 0.7, (0, 1, 2)


def _sheet(seed: int) -> np.ndarray:
    """A label image of a hexagonal sheet of touching discs 20 px apart, jittered (seed ``seed``)."""
    from skimage.draw import disk

    rng = np.random.default_rng(seed)
    a = np.zeros((260, 260), np.int32)
    for i in range(-5, 6):
        for j in range(-5, 6):
            x, y = 130 + 20 * (j + 0.5 * i), 130 + 20 * np.sqrt(3) / 2 * i
            if np.hypot(x - 130, y - 130) <= 95:
                centre = (y + rng.normal(0, JITTER), x + rng.normal(0, JITTER))
                rr, cc = disk(centre, 9.5 + rng.normal(0, SPREAD), shape=a.shape)
                a[rr, cc] = a.max() + 1
    return a


def _bond_strain(positions: np.ndarray, radii: np.ndarray, delta: float) -> tuple[float, float]:
    """The mean and RMS strain ``|x_j − x_k| / (r_j + r_k) − 1`` of the pairs that the horizons link
    (closer than ``2 δ max(r_j, r_k)``): how far the measured positions are from force-free bonds."""
    from scipy.spatial import cKDTree

    pairs = cKDTree(positions).query_pairs(2.0 * delta * float(np.max(radii)), output_type="ndarray")
    gap = np.linalg.norm(positions[pairs[:, 0]] - positions[pairs[:, 1]], axis=-1)
    linked = gap < 2.0 * delta * np.maximum(radii[pairs[:, 0]], radii[pairs[:, 1]])
    strain = gap[linked] / (radii[pairs[linked, 0]] + radii[pairs[linked, 1]]) - 1.0
    return float(np.mean(strain)), float(np.sqrt(np.mean(strain**2)))


def _non_affine(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Each point's distance from the affine map of ``x`` onto ``y`` fitted by least squares: the
    motion that is not a uniform expansion, contraction or shear of the sheet."""
    design = np.column_stack([x, np.ones(len(x))])
    fit, *_ = np.linalg.lstsq(design, y, rcond=None)
    return np.linalg.norm(design @ fit - y, axis=1)


def _row(seed: int, beta: float, radii: str) -> dict:
    """The bonds' strain and the motion from the measured positions to Y0 of one sheet at one β,
    each cell at its own radius (``radii="own"``) or all at r0 (``"one"``), in units of r0."""
    from jaxpd import Params, Settings, scene_from_labels, simulate
    from jaxpd.model.labels import in_model_units
    from jaxpd.model.status import Status

    r0 = Settings().material.r0
    scene = scene_from_labels(_sheet(seed), 0.5, allow_pieces=True)
    scene = in_model_units(scene, r0) if radii == "one" else scene
    noise = scene.noise._replace(dying=np.zeros(len(scene.labels), bool))
    result = simulate(Params(beta=beta), noise, Settings(), scene.positions)
    y_ref = np.asarray(result.reference_positions)
    move = np.linalg.norm(y_ref - scene.positions, axis=1) / r0
    own = r0 * (np.ones(len(scene.labels)) if noise.radius is None else noise.radius)
    mean_strain, rms_strain = _bond_strain(scene.positions, own, Params().delta)
    return {
        "seed": seed,
        "radii": radii,
        "beta": beta,
        "cells": len(scene.labels),
        "median_radius_um": float(np.median(scene.radii)),
        "bond_strain_mean": mean_strain,
        "bond_strain_rms": rms_strain,
        "non_affine_rms": float(np.sqrt(np.mean(_non_affine(scene.positions, y_ref) ** 2)) / r0),
        "pieces": len(scene.pieces),
        "rms": float(np.sqrt(np.mean(move**2))),
        "max": float(move.max()),
        "status": Status.of(result.status).name.lower(),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    add_out(ap, "tissue_equilibrium.json")
    args = ap.parse_args(argv)
    from jaxpd import Params

    cases = [("one", Params().beta), ("one", 0.0), ("own", 0.0)]
    rows = [_row(seed, beta, radii) for radii, beta in cases for seed in SEEDS]
    write_record(args.out, {"jitter_px": JITTER, "radius_spread_px": SPREAD, "rows": rows}, argv)
    table = [
        [r["radii"], r["seed"], r["beta"], r["cells"], r["pieces"]]
        + [f"{r[k]:.3f}" for k in ("bond_strain_mean", "bond_strain_rms", "rms", "max", "non_affine_rms")]
        + [r["status"]]
        for r in rows
    ]
    head = ["radii", "seed", "β", "cells", "pieces", "mean bond strain", "RMS bond strain", "RMS motion / r0"]
    head += ["largest / r0", "RMS non-affine / r0", "status"]
    print(markdown_table(head, table))
    return 0


if __name__ == "__main__":
    sys.exit(main())
