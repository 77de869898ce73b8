"""A study of a question the paper did not ask, from its design file: Sobol indices of ``g`` and
of the anisotropy of the shrinkage over (δ, α, β, d, ν), simulated and emulated.

The design (``docs/designs/own_question.toml``, Table 1's ranges plus ``d ∈ [0.3, 0.7]`` and
``ν ∈ [0.3, 0.49]``) is simulated as a fixed study (``jaxpd.studies.sobol_study.run_sobol_study``: ``--N``
base points × ``--R`` seeds, resumable in ``--study``); the emulators
(``jaxpd.inference.emulated_sobol.emulated_indices``) are trained on its first ``--train-N`` base
points alone, a prefix of the same design (the training set ``jaxpd sobol --design … --emulator
--train-N`` simulates), and evaluated on ``--N-eval`` base points. The record sets both
methods' indices of every output side by side, says where the emulated and simulated intervals
overlap, and draws ``own_study.png``.

    python -m benchmarks.own_study   # ~25 min on 2 cores for the default 91-cell study

writes ``benchmarks/results/own_study.json`` and ``own_study.png`` beside it, and prints the tables.
The worked study of the mechanisms beyond the paper (docs/mechanisms_study.md) is the same script
on another design:

    python -m benchmarks.own_study --design docs/designs/mechanisms.toml --study out/mechanisms \
        --N 16 --train-N 8 --out benchmarks/results/mechanisms_study.json
"""

from __future__ import annotations

if __name__ == "__main__" and not __package__:  # run as a file: its imports name the package
    raise SystemExit("run it from the repository root as: python -m benchmarks.own_study")

import argparse
import time
from pathlib import Path

import numpy as np

from benchmarks.common import ROOT, add_out, write_record


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--design", type=Path, default=ROOT / "docs" / "designs" / "own_question.toml")
    p.add_argument("--N", type=int, default=32, help="simulated base points (C = N (D + 2))")
    p.add_argument("--train-N", type=int, default=16, help="emulator training base points (a prefix of --N)")
    p.add_argument("--N-eval", type=int, default=4096, help="emulated base points")
    p.add_argument("--R", type=int, default=4, help="seeds")
    p.add_argument("--rings", type=int, default=5, help="hexagonal rings (5: 91 cells)")
    p.add_argument("--study", type=Path, default=Path("out/own_question"), help="the simulated study's folder")
    add_out(p, "own_study.json")
    return p.parse_args(argv)


def _pm(m: dict, key: str, n: str) -> str:
    if key not in m:
        return "undefined"
    return f"{m[key][n]:.2f} ± {m[key + '_conf'][n]:.2f}".replace("-", "−")


def _overlap(a: dict, b: dict, key: str, n: str) -> bool | None:
    if key not in a or key not in b:
        return None
    lo = max(a[key][n] - a[key + "_conf"][n], b[key][n] - b[key + "_conf"][n])
    hi = min(a[key][n] + a[key + "_conf"][n], b[key][n] + b[key + "_conf"][n])
    return bool(lo <= hi)


def main(argv=None):
    from jaxpd import Settings
    from jaxpd.figures.sobol import plot_indices
    from jaxpd.inference.emulated_sobol import emulated_indices
    from jaxpd.studies.design import SYMBOLS
    from jaxpd.studies.design_file import load_design
    from jaxpd.studies.sobol_study import run_sobol_study

    args = parse_args(argv)
    design = load_design(args.design)
    settings = Settings(rings=args.rings)
    t0 = time.perf_counter()
    study = run_sobol_study(args.N, args.R, 0.5, settings, args.study, design=design)
    simulated_seconds = time.perf_counter() - t0
    train_C = args.train_N * (design.D + 2)
    seeds = np.arange(args.R)
    outputs, tables, panels = {}, [], {}
    for o in design.outputs:
        sim = study.analyses[o]
        if "constant" in sim:
            outputs[o] = {"constant": sim["constant"]}
            panels[o] = f"{o} is constant: {sim['constant']:.4g}"
            continue
        y = study.outputs[o]
        emu = emulated_indices(y[:, :train_C], study.samples[:train_C], seeds, args.N_eval, n_draws=16, design=design)
        rows, agree = [], {}
        for n in design.columns:
            for key, letter in (("ST", "T"), ("S1", "S")):
                cells = [_pm(src[m], key, n) for m in ("method1", "method2") for src in (sim, emu)]
                ok = [_overlap(sim[m], emu[m], key, n) for m in ("method1", "method2")]
                agree[f"{key}.{n}"] = ok
                rows.append(f"| {letter}_{SYMBOLS.get(n, n)} | " + " | ".join(cells) + " |")
        head = f"| {o} | simulated M1 | emulated M1 | simulated M2 | emulated M2 |\n| --- | --- | --- | --- | --- |"
        tables.append(head + "\n" + "\n".join(rows))
        outputs[o] = {
            "simulated": {m: sim[m] for m in ("method1", "method2")},
            "emulated": {m: {k: emu[m][k] for k in ("S1", "S1_conf", "ST", "ST_conf")} for m in ("method1", "method2")},
            "emulated_method1_smooth_ST": emu["method1_smooth"]["ST"],
            "seed_remainder_share": emu["seed_remainder"]["share"],
            "validation": {
                "per_seed_rmse": emu["validation"]["per_seed_rmse"],
                "seed_mean_rmse": emu["validation"]["seed_mean"]["rmse"],
            },
            "dgsm_bound_ST": emu["dgsm"]["method1"]["bound_ST"],
            "intervals_overlap": agree,
            "overlap_count": [int(sum(bool(v[i]) for v in agree.values())) for i in (0, 1)],
            "indices": 2 * design.D,
        }
        panels[o] = {
            label: m
            for label, m in (
                (f"simulated M2 (N={args.N})", sim["method2"]),
                (f"emulated M2 (N={args.train_N})", emu["method2"]),
                (f"simulated M1 (N={args.N})", sim["method1"]),
                (f"emulated M1 (N={args.train_N})", emu["method1"]),
            )
            if "ST" in m
        }
    figure = Path(args.out).with_suffix(".png")  # beside its record: one script serves several designs
    plot_indices(
        panels,
        figure,
        SYMBOLS,
        f"{', '.join(SYMBOLS.get(n, n) for n in design.names)}: {settings.rings} rings, R = {args.R}",
    )
    record = {
        "design": design.record(),
        "design_file": str(args.design.relative_to(ROOT)) if args.design.is_relative_to(ROOT) else str(args.design),
        "N": args.N,
        "train_N": args.train_N,
        "N_eval": args.N_eval,
        "R": args.R,
        "rings": args.rings,
        "simulations": int(study.g.size),
        "training_simulations": int(train_C * args.R),
        "n_failed": study.record["n_failed"],
        "simulated_seconds": simulated_seconds,
        "outputs": outputs,
    }
    write_record(args.out, record)
    print("\n\n".join(tables))
    for o, r in outputs.items():
        if "overlap_count" in r:
            print(
                f"{o}: emulated and simulated intervals overlap for {r['overlap_count'][0]} of {r['indices']} "
                f"Method 1 and {r['overlap_count'][1]} of {r['indices']} Method 2 indices"
            )


if __name__ == "__main__":
    main()
