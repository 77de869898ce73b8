"""The plane against space: the plane's answers to the paper's questions, asked of cells in 3-D.

1. **A2 in 3-D.** The seed mean of g (± standard error) at δ = 1.08, β = 0.5, α = 0.3 and 0.5,
   d = 0.3, 0.5, 0.7 on both 3-D packings (the face-centred-cubic ball and the disordered
   ball of its own per seed) and its margin above A2 = (1 − d)^(1/3) − 1, from
   ``jaxpd sweep --figure 6 --packing fcc|disordered3d --shells S --seeds 64 --ds 0.3,0.5,0.7
   --fig6-alphas 0.3,0.5`` (:data:`DS_3D`: not d = 0.9): the FCC ball of 3 and 2 shells (177 and 55 cells) and the disordered
   ball of 55 cells (``--a2``), run into ``out/sweep6_fcc_s3_64`` and so on where they hold no
   sweep.json (the sweeps resume from their own checkpoints).
2. **Table B.1 in 3-D.** Both methods' indices of Table 1's design on the FCC ball from
   ``jaxpd sobol --N 32 --R 4 --packing fcc --shells 3`` (simulated), and the emulated indices
   with their intervals from the emulators trained on its first ``--train-N`` base points (the
   same simulations; :func:`jaxpd.inference.emulated_sobol.emulated_indices`), beside the
   plane's N = 128, R = 4 study of ``benchmarks/results/fidelity.json`` (91 cells, hex).

    .venv/bin/python -m benchmarks.fidelity3d [--out benchmarks/results/fidelity3d.json]

prints the tables, writes the JSON (every per-seed g and status) and ``fidelity3d_a2.png``
beside it. About an hour on 2 cores when nothing is simulated yet.
"""

from __future__ import annotations

if __name__ == "__main__" and not __package__:  # run as a file: its imports name the package
    raise SystemExit("run it from the repository root as: python -m benchmarks.fidelity3d")

import argparse
import json
import time
from pathlib import Path

import numpy as np

from benchmarks import fidelity, tables
from benchmarks.common import RESULTS, ROOT, add_out, write_record

PACKINGS_3D = ("fcc", "disordered3d")
DS_3D = (0.3, 0.5, 0.7)
"""The plane's A2 fractions but d = 0.9: at 177 cells, 128 simulations there (159 cells dying)
had not finished after 33 minutes on 2 cores, and the process had begun to fail to compile
("LLVM compilation error: Cannot allocate memory"), so this benchmark stops at d = 0.7."""
FOLDER_NAMES = {"fcc": "fcc", "disordered3d": "dis3d"}


def a2_sweep(packing: str, shells: int, seeds: int, folder: Path, ds=DS_3D) -> dict:
    """The 3-D A2 points of one packing at the fractions ``ds``, simulated into ``folder`` where
    it holds none."""
    command = [
        "sweep",
        "--figure",
        "6",
        "--packing",
        packing,
        "--shells",
        str(shells),
        "--seeds",
        str(seeds),
        "--ds",
        ",".join(map(str, ds)),
        "--fig6-alphas",
        ",".join(map(str, fidelity.ALPHAS)),
        "--fig6-delta",
        str(fidelity.DELTA),
        "--fig6-beta",
        str(fidelity.BETA),
    ]
    return fidelity.fig6_stage(fidelity._made(folder, "sweep.json", command), packing)


def sobol_space(folder: Path, shells: int, N: int, R: int, train_Ns) -> dict:
    """Both methods' indices of the simulated study in ``folder`` (run into it where it holds no
    g.npz) and the emulated ones from each of its prefixes of ``train_Ns`` base points."""
    from jaxpd.inference import emulated_sobol as es
    from jaxpd.studies.design import TABLE1

    fidelity._made(
        folder, "g.npz", ["sobol", "--N", str(N), "--R", str(R), "--packing", "fcc", "--shells", str(shells)]
    )
    stage = fidelity.sobol_stage(folder, "fcc")
    simulated = fidelity.sobol_indices(stage)
    g = fidelity._none_to_nan(stage["g"])  # NaN where a simulation failed, as the simulated indices see it
    samples, seeds = np.asarray(stage["samples"]), np.asarray(stage["seeds"])
    emulated = {}
    for train_N in train_Ns:
        C = train_N * (TABLE1.D + 2)
        if not np.array_equal(TABLE1.sample(train_N), samples[:C]):
            raise SystemExit(f"{folder}: its first {C} samples are not the design's {train_N} base points")
        t = time.perf_counter()
        rec = es.emulated_indices(g[:, :C], samples[:C], seeds)
        emulated[str(train_N)] = {
            m: {
                name: {k: float(rec[m][k][name]) for k in ("S1", "ST")}
                | {f"{k}_interval": [float(v) for v in rec[m][f"{k}_interval"][name]] for k in ("S1", "ST")}
                for name in TABLE1.columns
            }
            for m in ("method1", "method2")
        }
        emulated[str(train_N)]["simulations"] = int(C * g.shape[0])
        emulated[str(train_N)]["unexplained_share"] = rec["unexplained_share"]
        emulated[str(train_N)]["seconds"] = time.perf_counter() - t
    return {
        "n_cells": stage["n_cells"],
        "N": stage["N"],
        "R": stage["R"],
        "d": stage["d"],
        "folder": str(folder),
        "simulation_seconds": stage["simulation_seconds"],
        "n_failed": int(np.sum(np.asarray(stage["status"]) != 0)),
        "simulated": simulated,
        "emulated": emulated,
    }


def sobol_plane(path: Path) -> dict | None:
    """The plane's Table B.1 study (the ``sobol_hex`` stage of fidelity.json), where it is there."""
    if not path.exists():
        return None
    doc = json.loads(path.read_text())
    stage = doc.get("stages", {}).get("sobol_hex")
    if stage is None:
        return None
    data = stage["data"]
    return {
        "n_cells": data["n_cells"],
        "N": data["N"],
        "R": data["R"],
        "d": data["d"],
        "indices": doc.get("sobol", {}).get("hex") or fidelity.sobol_indices(data),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    add_out(ap, "fidelity3d.json")
    ap.add_argument("--seeds", type=int, default=64, help="seeds per A2 point (default 64)")
    ap.add_argument(
        "--a2",
        nargs="+",
        default=["fcc:3", "fcc:2", "disordered3d:2"],
        metavar="PACKING:SHELLS",
        help="the A2 scenes, a 3-D packing and its shells each (default fcc:3 fcc:2 disordered3d:2: 177 and 55 cells)",
    )
    ap.add_argument("--sobol-shells", type=int, default=3, help="FCC shells of the Sobol study (default 3: 177 cells)")
    ap.add_argument("--sobol-N", type=int, default=32, help="Saltelli base points of the simulated study (default 32)")
    ap.add_argument("--sobol-R", type=int, default=4, help="seeds of the Sobol study (default 4)")
    ap.add_argument(
        "--train-N",
        type=int,
        nargs="+",
        default=[16],
        help="base points that train the emulators (prefixes of the simulated study; default 16)",
    )
    ap.add_argument(
        "--plane",
        type=Path,
        default=RESULTS / "fidelity.json",
        help="the plane's fidelity record, for its Table B.1 study",
    )
    ap.add_argument("--work", type=Path, default=ROOT / "out", help="where the sweeps and the study are run")
    args = ap.parse_args(argv)
    for name in ("seeds", "sobol_shells", "sobol_R"):
        if getattr(args, name) < 1:
            ap.error(f"--{name.replace('_', '-')} must be a positive integer, got {getattr(args, name)}")
    scenes = []
    for text in args.a2:
        packing, _, shells = text.partition(":")
        if packing not in PACKINGS_3D or not shells.isdigit() or int(shells) < 1:
            ap.error(
                f"--a2 takes PACKING:SHELLS with PACKING one of {', '.join(PACKINGS_3D)} and SHELLS a positive "
                f"integer, got {text!r}"
            )
        scenes.append((packing, int(shells)))
    if any(n > args.sobol_N for n in args.train_N):
        ap.error(f"--train-N must not exceed --sobol-N ({args.sobol_N}), got {args.train_N}")

    t0 = time.perf_counter()
    doc = {
        "benchmark": "fidelity3d",
        "config": {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items() if k != "out"},
    }
    stages, rows = {}, []
    for packing, shells in scenes:
        folder = args.work / f"sweep6_{FOLDER_NAMES[packing]}_s{shells}_{args.seeds}"
        print(f"A2, {packing}, {shells} shells: {folder}", flush=True)
        stages[f"{packing}_s{shells}"] = stage = a2_sweep(packing, shells, args.seeds, folder, DS_3D)
        rows += fidelity.a2_table(fidelity.a2_from_fig6(stage))
    doc["a2_stages"] = stages
    doc["a2"] = rows
    print("\n" + tables.render("fidelity3d_a2", doc))
    print(
        "\nmean below A2 by more than 2 se: "
        + (
            ", ".join(
                f"{r['packing']} {r['n_cells']} cells α={r['alpha']} d={r['d']}" for r in rows if r["margin_se"] < -2
            )
            or "nowhere"
        )
    )
    png = args.out.with_name("fidelity3d_a2.png")
    fidelity.plot_a2(rows, png)
    print(f"figure: {png}")

    folder = args.work / f"sobol3d_fcc_s{args.sobol_shells}_n{args.sobol_N}_r{args.sobol_R}"
    print(f"\nTable B.1 in 3-D: {folder}", flush=True)
    doc["sobol"] = {
        "space": sobol_space(folder, args.sobol_shells, args.sobol_N, args.sobol_R, args.train_N),
        "plane": sobol_plane(args.plane),
    }
    print("\n" + tables.render("fidelity3d_sobol", doc))
    doc["seconds_this_run"] = time.perf_counter() - t0
    write_record(args.out, doc, argv)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
