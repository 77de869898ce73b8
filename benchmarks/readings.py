"""Which reading of the paper gives its Method 2 T_δ = 0.31? Table B.1's study under each
alternative reading of what the paper leaves open (``docs/model.md``), beside jaxpd's own.

Every reading is Table 1's Saltelli design at ``N = 128`` (331 cells at ``N = 16``, whose
simulations cost about eight times as much) × seeds 0–3, d = 0.5, simulated through
:func:`jaxpd.studies.sobol_study.run_sobol_study` into ``out/readings/<reading>`` (resumable: a rerun computes
only what is missing). The same samples and seeds are used by every reading, so the change of
each seed's T_δ against jaxpd's reading is paired (its mean ± the t half-width over the seeds;
the 331-cell reading is paired with the first 16 base samples of jaxpd's, which are its design).
Two readings change no simulation, only the estimator of the total index on jaxpd's own
simulations: Homma & Saltelli's (Sobol' 2007) ``E[f_A (f_A − f_ABi)] / V`` in place of Jansen's,
and the variance over every seed's samples (the seeds' spread included) as the denominator.

    python -m benchmarks.readings [--only NAME ...] [--recompute] [--out benchmarks/results/readings.json]
"""

from __future__ import annotations

if __name__ == "__main__" and not __package__:  # run as a file: its imports name the package
    raise SystemExit("run it from the repository root as: python -m benchmarks.readings")

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks.common import ROOT, add_out, write_record

R = 4
BASE = "jaxpd"
READINGS = {
    # name: (what it changes, Settings fields, N)
    BASE: ("jaxpd's readings: hex lattice, 91 cells, g_inc −0.02, tol 1e-7, growth in 5 steps", {}, 128),
    "cells_37": ("37 cells (3 rings)", {"rings": 3}, 128),
    "g_inc_0.05": ("shrink increment g_inc = −0.05", {"g_inc": -0.05}, 128),
    "tol_1e-5": ("relaxation tolerance 1e-5", {"tol": 1e-5}, 128),
    "growth_at_once": ("initial growth of Eq. (8) applied at once (1 step)", {"growth_steps": 1}, 128),
    "g_inc_0.01": ("shrink increment g_inc = −0.01", {"g_inc": -0.01}, 128),
    "disordered": ("disordered packing, every seed its own", {"packing": "disordered"}, 128),
    "cells_331": ("331 cells (10 rings)", {"rings": 10}, 16),
}
ESTIMATORS = {
    "estimator_sobol2007": "total index by Homma & Saltelli (Sobol' 2007) instead of Jansen, jaxpd's simulations",
    "pooled_variance": "each seed's Jansen numerator over the variance of every seed's samples, jaxpd's simulations",
}


def simulate(name: str, out: Path, recompute: bool = False) -> dict:
    """The reading's study (run or resumed) → its g (R, C), status, samples and seconds. A
    finished study's ``g.npz`` of the right size is read as it is unless ``recompute`` (a study
    resumes only under the physics code that began it: its fingerprint; the 2-D results are
    bit-identical across code changes that keep ``tests/test_regression.py``)."""
    from jaxpd.model.params import Settings
    from jaxpd.studies import sobol_study
    from jaxpd.studies.runner import RunOptions

    _, fields, N = READINGS[name]
    done = out / name / "g.npz"
    if done.exists() and not recompute:
        d = np.load(done)
        if d["g"].shape == (R, N * 6):
            print(f"{name}: read {done}", flush=True)
            return {"g": d["g"], "status": d["status"], "N": N, "n_cells": None, "seconds": None}
    settings = dataclasses.replace(Settings(), **fields)
    t0 = time.perf_counter()
    study = sobol_study.run_sobol_study(N, R, 0.5, settings, out / name, options=RunOptions(progress=True))
    return {
        "g": np.asarray(study.g),
        "status": np.asarray(study.status),
        "N": N,
        "n_cells": int(study.record.get("n_cells", 0)),
        "seconds": time.perf_counter() - t0,
    }


def _blocks(g, D=4):
    return g.reshape(len(g), -1, D + 2)  # (R, N, D + 2): A, AB_1 … AB_D, B


def total_index(g, estimator: str = "jansen", pooled: bool = False):
    """Per seed and input (R, D) the total index of the Saltelli design ``g (R, N(D + 2))``:
    Jansen's ``E[(f_A − f_ABi)²] / 2`` or Homma & Saltelli's ``E[f_A (f_A − f_ABi)]``, over the
    variance of the seed's A and B samples (``pooled``: of every seed's); incomplete blocks left out."""
    b = _blocks(np.asarray(g, float))
    D = b.shape[2] - 2
    out = np.full((len(b), D), np.nan)
    AB = np.concatenate([b[:, :, 0], b[:, :, -1]], axis=1)
    pooled_var = np.nanvar(AB)
    for r in range(len(b)):
        ok = np.isfinite(b[r]).all(axis=1)
        A, Bm = b[r, ok, 0], b[r, ok, -1]
        V = pooled_var if pooled else np.var(np.concatenate([A, Bm]))
        for i in range(D):
            ABi = b[r, ok, 1 + i]
            num = np.mean((A - ABi) ** 2) / 2 if estimator == "jansen" else np.mean(A * (A - ABi))
            out[r, i] = num / V
    return out


def _t_half(x):
    from jaxpd.studies.seeds import t_half_width

    return float(t_half_width(x))


def summarise(name: str, what: str, g, status, N: int, base_g, seconds=None, ST=None) -> dict:
    """Both methods' indices of one reading, and its T_δ against jaxpd's seed by seed."""
    from jaxpd.model.status import failure_record
    from jaxpd.studies import sobol
    from jaxpd.studies.design import NAMES

    m2, m1 = sobol.analyze_method2(g), sobol.analyze_method1(g)
    ST = np.array([m2["ST_seeds"][n] for n in NAMES]).T if ST is None else ST  # (R, D)
    base = base_g[:, : g.shape[1]]
    base_ST = np.array([sobol.analyze_method2(base)["ST_seeds"][n] for n in NAMES]).T
    delta = ST[:, 0] - base_ST[:, 0]
    pick = lambda rec: {k: {n: float(rec[k][n]) for n in NAMES} for k in ("S1", "ST", "S1_conf", "ST_conf")}  # noqa: E731
    return {
        "reading": name,
        "what": what,
        "N": N,
        "R": int(len(g)),
        "simulations": int(g.size),
        "T_delta": float(np.mean(ST[:, 0])),
        "T_delta_half_width": _t_half(ST[:, 0]),
        "T_delta_seeds": ST[:, 0].tolist(),
        "T": {n: float(ST[:, i].mean()) for i, n in enumerate(NAMES)},
        "change": float(delta.mean()),
        "change_half_width": _t_half(delta),
        "method2": pick(m2),
        "method1": pick(m1),
        "mean_g": float(np.nanmean(g)),
        **failure_record(status),
        "seconds": seconds,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--only",
        action="append",
        choices=list(READINGS),
        metavar="NAME",
        help=f"simulate only these readings (repeatable; jaxpd's is always run): {', '.join(READINGS)}",
    )
    ap.add_argument("--cache", type=Path, default=ROOT / "out" / "readings", help="the studies' folder")
    ap.add_argument("--recompute", action="store_true", help="simulate again the readings whose studies are finished")
    add_out(ap, "readings.json")
    args = ap.parse_args(argv)
    names = [n for n in READINGS if n == BASE or not args.only or n in args.only]
    runs = {n: simulate(n, args.cache, args.recompute) for n in names}
    base = runs[BASE]["g"]
    rows = [summarise(n, READINGS[n][0], r["g"], r["status"], r["N"], base, r["seconds"]) for n, r in runs.items()]
    for name, what in ESTIMATORS.items():
        ST = total_index(base, "sobol2007") if name == "estimator_sobol2007" else total_index(base, pooled=True)
        rows.append(summarise(name, what, base, runs[BASE]["status"], READINGS[BASE][2], base, ST=ST))
    record = {"paper_T_delta": 0.31, "R": R, "d": 0.5, "rows": rows}
    write_record(args.out, record, argv)
    from benchmarks.tables import render

    print(render("readings", record))
    return 0


if __name__ == "__main__":
    sys.exit(main())
