"""Do the emulated intervals cover? Every index of both methods, emulated from ``--train-N`` 16,
32 and 64 base samples × 4 seeds, against the project's most precise simulated study.

The reference is the last step of the adaptive study (``benchmarks/results/adaptive_sobol.json``:
N = 2048, R = 8, 98,304 simulations of the 91-cell scene, d = 0.5). The training designs are
prefixes of one simulated study, ``jaxpd sobol --N 64 --R 4 --out out/sobol_n64_r4`` (1,536
simulations, run when ``--study`` is missing): ``design.sample(16)`` and ``design.sample(32)`` are
its first 96 and 192 samples (checked here), so each train-N sees exactly the simulations that
``jaxpd sobol --emulator --train-N N --R 4`` would run. For each, the emulated indices
(:func:`jaxpd.inference.emulated_sobol.emulated_indices`, ``N_eval = 4096``, as the command) and
their intervals ``<index>_interval``; an interval covers when the reference point lies in it.

    python -m benchmarks.emulated_coverage [--study out/sobol_n64_r4] [--out benchmarks/results/emulated_coverage.json]
"""

from __future__ import annotations

if __name__ == "__main__" and not __package__:  # run as a file: its imports name the package
    raise SystemExit("run it from the repository root as: python -m benchmarks.emulated_coverage")

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks.common import RESULTS, ROOT, add_out, write_record

TRAIN_NS = (16, 32, 64)
METHODS = ("method1", "method2")
KEYS = ("S1", "ST")


def reference(path: Path) -> dict:
    """The adaptive study's last step: its N, R, simulations, indices and half-widths."""
    last = json.loads(path.read_text())["adaptive"]["steps"][-1]
    return {k: last[k] for k in ("N", "R", "simulations", "indices", "half_widths")}


def study(path: Path, R: int) -> dict:
    """The training study's g, samples and seeds, simulated first where it is missing."""
    if not (path / "g.npz").exists():
        from jaxpd.cli import main as jaxpd_main

        if jaxpd_main(["sobol", "--N", str(max(TRAIN_NS)), "--R", str(R), "--out", str(path)]) != 0:
            raise SystemExit(f"jaxpd sobol --N {max(TRAIN_NS)} --R {R} --out {path} failed")
    d = np.load(path / "g.npz")
    return {"g": d["g"], "samples": d["samples"], "seeds": d["seeds"]}


def coverage(train: dict, ref: dict, train_N: int) -> dict:
    """Emulated indices from the first ``train_N`` base samples, each with its interval, the
    reference value and whether the interval holds it."""
    from jaxpd.inference import emulated_sobol as es
    from jaxpd.studies.design import TABLE1

    C = train_N * (TABLE1.D + 2)
    if not np.array_equal(TABLE1.sample(train_N), train["samples"][:C]):
        raise SystemExit(f"the study's first {C} samples are not design.sample({train_N}): another sample seed?")
    t0 = time.perf_counter()
    rec = es.emulated_indices(train["g"][:, :C], train["samples"][:C], train["seeds"])
    rows = []
    for m in METHODS:
        for k in KEYS:
            for name in TABLE1.columns:
                lo, hi = rec[m][k + "_interval"][name]
                value = ref["indices"][m][k][name]
                rows.append(
                    {
                        "method": m,
                        "index": k,
                        "name": name,
                        "point": rec[m][k][name],
                        "half_width": rec[m][k + "_conf"][name],
                        "interval": [lo, hi],
                        "reference": value,
                        "reference_half_width": ref["half_widths"][m][k][name],
                        "covers": bool(lo <= value <= hi),
                    }
                )
    return {
        "train_N": train_N,
        "simulations": int(C * train["g"].shape[0]),
        "rows": rows,
        "covered": int(sum(r["covers"] for r in rows)),
        "indices": len(rows),
        "unexplained_share": rec["unexplained_share"],
        "seconds": time.perf_counter() - t0,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--study",
        type=Path,
        default=ROOT / "out" / "sobol_n64_r4",
        help="the simulated N = 64, R = 4 study whose prefixes train the emulators",
    )
    ap.add_argument(
        "--reference",
        type=Path,
        default=RESULTS / "adaptive_sobol.json",
        help="the precise study (its last adaptive step)",
    )
    ap.add_argument("--R", type=int, default=4, help="seeds of the training study (default 4)")
    add_out(ap, "emulated_coverage.json")
    args = ap.parse_args(argv)
    ref = reference(args.reference)
    train = study(args.study, args.R)
    runs = [coverage(train, ref, n) for n in TRAIN_NS]
    record = {
        "reference": {k: ref[k] for k in ("N", "R", "simulations")},
        "runs": runs,
        "covered": sum(r["covered"] for r in runs),
        "indices": sum(r["indices"] for r in runs),
    }
    write_record(args.out, record, argv)
    from benchmarks.tables import render

    print(render("emulated_coverage", record))
    return 0


if __name__ == "__main__":
    sys.exit(main())
