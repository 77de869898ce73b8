"""When does F's affine map not describe the survivors' motion? The relative residual of
Eq. (11)'s fit (:func:`jaxpd.model.deformation.fit_residual`: the RMS of what F leaves
unexplained over the RMS spread of the survivors' final positions) of the simulations of
Table 1's design (Saltelli samples, d = 0.5, and d = 0.7 on the small scenes), per packing and
scene size, in the plane (19, 91 and 331 cells) and in space (55 and 177 cells): its
quantiles over the runs whose relaxations converged, the share above each candidate threshold
(the status ``non_affine`` uses :data:`jaxpd.model.deformation.NON_AFFINE_RESIDUAL`), and the
named rearrangements it must catch. The 91-cell hexagonal row at d = 0.5 is the first 8 of the
128 Saltelli blocks of the paper's Table B.1 study (seeds 0–3): its Method 2 indices are given
with and without the runs the status removes.

    python -m benchmarks.fit_residual [--quick] [--out benchmarks/results/fit_residual.json]

About 20 minutes on two cores (``--quick``: the 19-cell rows and the named cases only).
"""

from __future__ import annotations

if __name__ == "__main__" and not __package__:  # run as a file: its imports name the package
    raise SystemExit("run it from the repository root as: python -m benchmarks.fit_residual")

import argparse
import sys
import time

import numpy as np

from benchmarks.common import add_out, write_record

THRESHOLDS = (0.3, 0.4, 0.5, 0.6, 0.7)

# (packing, rings or shells, d, Saltelli N, seeds): sizes picked to fit ~20 minutes on two cores
SCENES = (
    ("hex", 2, 0.5, 16, 4),
    ("hex", 2, 0.7, 16, 4),
    ("disordered", 2, 0.5, 16, 4),
    ("disordered", 2, 0.7, 16, 4),
    ("hex", 5, 0.5, 8, 4),
    ("disordered", 5, 0.5, 4, 4),
    ("hex", 10, 0.5, 1, 2),
    ("disordered", 10, 0.5, 1, 2),
    ("fcc", 2, 0.5, 4, 2),
    ("disordered3d", 2, 0.5, 4, 2),
    ("fcc", 3, 0.5, 2, 2),
)
QUICK = 4  # --quick: the first four scenes (19 cells)

# The rearrangements the status must catch: (what, packing, rings or shells, seed, d, delta,
# alpha, beta, nu, s_max; None: the default)
CASES = (
    (
        "19 cells: 8 survivors into a strip (issue 33)",
        "hex",
        2,
        1,
        0.58514548,
        1.08,
        0.44783474,
        0.5,
        0.33622969,
        1.10403223,
    ),
    ("177-cell FCC ball: survivors overlap (docs/fidelity.md)", "fcc", 3, 0, 0.5, 1.129, 0.952, 0.363, None, None),
)


def _settings(packing: str, size: int):
    from jaxpd import Settings

    if packing in ("fcc", "disordered3d"):
        return Settings(packing=packing, shells=size)
    return Settings(packing=packing, rings=size)


def _run(packing, size, d, samples, seeds, names=None):
    """The batch of ``samples`` (columns ``names``, default Table 1's) × ``seeds`` on the scene:
    (fit_residual, status, g, F) ``[R, C]``."""
    from jaxpd import noises_for_seeds, simulate_batch
    from jaxpd.model.scene import scene_cells

    settings = _settings(packing, size)
    noises = noises_for_seeds(seeds, scene_cells(settings), d, packing)
    r = simulate_batch(samples, noises, settings, names=names).result
    return _old_rule(r, 3 if packing in ("fcc", "disordered3d") else 2)


def _old_rule(r, dim: int):
    """(fit_residual, status, g, F) of a batch's result, with ``g`` as the rule before the
    status ``non_affine`` gave it (``J^(1/D) − 1`` where the status is converged or non-affine)."""
    from jaxpd.model.status import Status

    status = np.asarray(r.status)
    relaxed = np.isin(status, (Status.CONVERGED, Status.NON_AFFINE))
    g = np.where(relaxed, np.cbrt(np.asarray(r.J)) if dim == 3 else np.sqrt(np.abs(np.asarray(r.J))), np.nan) - 1.0
    return np.asarray(r.fit_residual), status, g, np.asarray(r.F)


def _row(packing, size, d, N, R) -> tuple[dict, np.ndarray, np.ndarray]:
    from jaxpd.model.deformation import NON_AFFINE_RESIDUAL
    from jaxpd.model.scene import scene_cells
    from jaxpd.model.status import Status
    from jaxpd.studies import sobol

    t0 = time.perf_counter()
    res, status, g, _ = _run(packing, size, d, sobol.sample(N), list(range(R)))
    relaxed = np.isin(status, (Status.CONVERGED, Status.NON_AFFINE))  # what the old rule called converged
    v = res[relaxed]
    row = {
        "packing": packing,
        "dim": 3 if packing in ("fcc", "disordered3d") else 2,
        "n_cells": scene_cells(_settings(packing, size)),
        "d": d,
        "N": N,
        "seeds": R,
        "runs": int(status.size),
        "relaxed": int(relaxed.sum()),
        "median": float(np.median(v)),
        "q90": float(np.quantile(v, 0.9)),
        "q99": float(np.quantile(v, 0.99)),
        "max": float(v.max()),
        "above": {f"{t:g}": int(np.sum(v > t)) for t in THRESHOLDS},
        "threshold": NON_AFFINE_RESIDUAL,
        "seconds": time.perf_counter() - t0,
    }
    return row, g, res


def _method2(g) -> dict:
    from jaxpd.studies import sobol

    m2 = sobol.analyze_method2(g)
    out = {k: {p: float(x) for p, x in m2[k].items()} for k in ("S1", "ST", "S1_conf", "ST_conf")}
    return {**out, "n_blocks_dropped": m2["n_blocks_dropped"]}


def _table_b1(g, res) -> dict:
    """Method 2 on the Table B.1 subset (``g`` by the old rule), before and after the runs whose
    residual passes each candidate threshold are removed."""
    after = {f"{t:g}": {"removed": int(np.sum(res > t)), **_method2(np.where(res > t, np.nan, g))} for t in THRESHOLDS}
    return {"before": _method2(g), "after": after}


def _case(what, packing, size, seed, d, delta, alpha, beta, nu, s_max) -> dict:
    from jaxpd.model.deformation import anisotropy
    from jaxpd.model.status import Status

    material = {k: v for k, v in (("nu", nu), ("s_max", s_max)) if v is not None}
    names = ("delta", "alpha", "beta") + tuple(material)
    samples = np.array([[delta, alpha, beta, *material.values()]])
    res, status, g, F = _run(packing, size, d, samples, [seed], names)
    return {
        "case": what,
        "fit_residual": float(res[0, 0]),
        "anisotropy": float(anisotropy(F[0, 0])),
        "status": Status.of(status[0, 0]).name.lower(),
        "g_before": float(g[0, 0]) if np.isfinite(g[0, 0]) else None,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="the 19-cell rows and the named cases only (~3 minutes)")
    add_out(ap, "fit_residual.json")
    args = ap.parse_args(argv)
    from jaxpd.model.deformation import NON_AFFINE_RESIDUAL

    record = {"threshold": NON_AFFINE_RESIDUAL, "thresholds": list(THRESHOLDS), "cases": [], "rows": []}
    for case in CASES:
        record["cases"].append(_case(*case))
        print(record["cases"][-1], flush=True)
    for packing, size, d, N, R in SCENES[:QUICK] if args.quick else SCENES:
        row, g, res = _row(packing, size, d, N, R)
        record["rows"].append(row)
        print(row, flush=True)
        if (packing, size, d) == ("hex", 5, 0.5):
            record["table_b1"] = {"blocks": N, "of": 128, "seeds": R, **_table_b1(g, res)}
            print(record["table_b1"], flush=True)
    write_record(args.out, record, argv)
    from benchmarks.tables import render

    print(render("fit_residual", record))
    return 0


if __name__ == "__main__":
    sys.exit(main())
