"""How often are the survivors too close to a line to define F? The spread ratio (the smallest
over the largest eigenvalue of the survivors' second-moment matrix,
:func:`jaxpd.model.deformation.spread_ratio`) of each seed's survivors in the initial scene, per
packing, scene size and dying fraction: its smallest value, its 1% quantile and the share of
seeds below each candidate threshold (the status ``degenerate_reference`` uses 0.01,
:data:`jaxpd.model.deformation.DEGENERATE_RATIO`). The simulation's reference configuration is
the relaxed state after the initial growth, a small move away from these positions. No
simulation is run (seconds).

    python -m benchmarks.degenerate_reference [--seeds 2000] [--out benchmarks/results/degenerate_reference.json]
"""

from __future__ import annotations

if __name__ == "__main__" and not __package__:  # run as a file: its imports name the package
    raise SystemExit("run it from the repository root as: python -m benchmarks.degenerate_reference")

import argparse
import sys

import numpy as np

from benchmarks.common import add_out, write_record

RINGS = (1, 2, 3, 5)
DS = (0.3, 0.5, 0.7, 0.9)
THRESHOLDS = (1e-3, 1e-2, 3e-2, 1e-1)


def ratios(packing: str, rings: int, d: float, seeds: int) -> np.ndarray:
    """The spread ratio of each seed's survivors (NaN where fewer than 3 survive)."""
    import jax.numpy as jnp

    from jaxpd.model.deformation import deformation_gradient, spread_ratio
    from jaxpd.model.packing import hex_lattice, n_cells_for_rings
    from jaxpd.model.scene import draw_noise

    n, lattice = n_cells_for_rings(rings), hex_lattice(rings)
    out = np.full(seeds, np.nan)
    for s in range(seeds):
        noise = draw_noise(s, n, d, packing)
        X = lattice if noise.positions is None else noise.positions
        alive = ~noise.dying
        if alive.sum() >= 3:
            _, A = deformation_gradient(jnp.asarray(X), jnp.asarray(X), jnp.asarray(alive))
            out[s] = float(spread_ratio(A))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=2000, help="seeds per point on the lattice (default 2000)")
    ap.add_argument(
        "--disordered-seeds",
        type=int,
        default=200,
        help="seeds per point on the disordered packing, whose scenes take a relaxation each "
        "(default 200; 40 at 91 cells)",
    )
    add_out(ap, "degenerate_reference.json")
    args = ap.parse_args(argv)
    from jaxpd.model.deformation import DEGENERATE_RATIO
    from jaxpd.model.packing import n_cells_for_rings

    rows = []
    for packing in ("hex", "disordered"):
        for rings in RINGS:
            for d in DS:
                seeds = (
                    args.seeds
                    if packing == "hex"
                    else (args.disordered_seeds if rings < 5 else max(args.disordered_seeds // 5, 2))
                )
                r = ratios(packing, rings, d, seeds)
                ok = r[np.isfinite(r)]
                rows.append(
                    {
                        "packing": packing,
                        "n_cells": n_cells_for_rings(rings),
                        "d": d,
                        "seeds": seeds,
                        "too_few": int(np.isnan(r).sum()),
                        "min": float(ok.min()) if len(ok) else None,
                        "q01": float(np.quantile(ok, 0.01)) if len(ok) else None,
                        "below": {f"{t:g}": float(np.mean(ok < t)) if len(ok) else None for t in THRESHOLDS},
                    }
                )
                print(rows[-1], flush=True)
    write_record(args.out, {"threshold": DEGENERATE_RATIO, "rows": rows}, argv)
    from benchmarks.tables import render

    print(render("degenerate_reference", {"threshold": DEGENERATE_RATIO, "rows": rows}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
