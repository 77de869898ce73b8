"""How far is a segmented tissue from the model's equilibrium? Label images of jittered hexagonal
sheets of touching discs (as a segmenter gives them: centres jittered by ``JITTER`` px, radii
9.5 ± ``SPREAD`` px) are read by :func:`jaxpd.scene_from_labels` and scaled to the model's r0
(:func:`jaxpd.model.labels.in_model_units`); the motion from those measured positions to the
reference ``Y0`` of Eq. (11) (after the initial growth's relaxations, no cell dying) is given in
units of r0, RMS and largest, at the default β and at β = 0, and the pieces the horizon splits
each sheet into (accepted here: a lone cell feels no force and stays) (docs/own_tissue.md).

    python -m benchmarks.tissue_equilibrium [--out benchmarks/results/tissue_equilibrium.json]

About a minute on two cores.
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


def _row(seed: int, beta: float) -> dict:
    """The motion from the measured positions to Y0 of one sheet at one β, in units of r0."""
    from jaxpd import Params, Settings, scene_from_labels, simulate
    from jaxpd.model.labels import in_model_units
    from jaxpd.model.scene import Noise
    from jaxpd.model.status import Status

    r0 = Settings().material.r0
    scene = in_model_units(scene_from_labels(_sheet(seed), 0.5, allow_pieces=True), r0)
    noise = Noise(omega=scene.noise.omega, dying=np.zeros(len(scene.labels), bool))
    result = simulate(Params(beta=beta), noise, Settings(), scene.positions)
    move = np.linalg.norm(np.asarray(result.reference_positions) - scene.positions, axis=1) / r0
    return {
        "seed": seed,
        "beta": beta,
        "cells": len(scene.labels),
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

    rows = [_row(seed, beta) for beta in (Params().beta, 0.0) for seed in SEEDS]
    write_record(args.out, {"jitter_px": JITTER, "radius_spread_px": SPREAD, "rows": rows}, argv)
    table = [
        [r["seed"], r["beta"], r["cells"], r["pieces"], f"{r['rms']:.3f}", f"{r['max']:.3f}", r["status"]] for r in rows
    ]
    print(markdown_table(["seed", "β", "cells", "pieces", "RMS motion / r0", "largest / r0", "status"], table))
    return 0


if __name__ == "__main__":
    sys.exit(main())
