"""How many simulations give Sobol indices to ±H? The adaptive study on the default 91-cell scene.

Two parts:

1. **Scaling** (no simulation): the half-widths of both methods on prefixes ``N' ≤ N``, ``R' ≤ R``
   of an existing full study (``jaxpd sobol --N 128 --R 4``: its checkpoint folder, read only,
   ``--scaling-from``), the variance terms of :mod:`jaxpd.studies.adaptive` measured at the largest
   prefix, the half-widths those terms predict for the smaller prefixes (the check of the
   scaling law), and the design the adaptive rule is predicted to need for ``--predict-ci``
   (0.05) on every Method 1 index and the first-order Method 2 indices, and on every index.
2. **Adaptive study** (simulates, resumable: cache ``--cache``): :func:`jaxpd.studies.adaptive.run_adaptive_study`
   with ``--target-ci`` and ``--budget`` (set them to what the machine's time allows, from part 1);
   the designs the rule predicts for ``--predict-ci`` from its last step; and its ``g`` against
   the full study of part 1 where they overlap (the blocks must give the same numbers).

Writes ``--out`` (default ``benchmarks/results/adaptive_sobol.json``) and the trajectory plot
next to it (``.png``); prints markdown tables.
"""

from __future__ import annotations

if __name__ == "__main__" and not __package__:  # run as a file: its imports name the package
    raise SystemExit("run it from the repository root as: python -m benchmarks.adaptive_sobol")

import argparse
import json
import shutil
import time
from pathlib import Path

import numpy as np

from benchmarks.common import RESULTS, ROOT, write_record
from jaxpd import Settings
from jaxpd.studies import adaptive as ad
from jaxpd.studies import adaptive_rule as rule
from jaxpd.studies.fingerprint import fingerprint
from jaxpd.studies.sobol import NAMES

REQUIRED = ("method1.S1", "method1.ST", "method2.S1")  # every Method 1 index, Method 2's first order


def read_study(folder: Path):
    """``g`` ``(R, C)`` of a run_study folder, NaN where a chunk is not (yet) on disk; read only."""
    meta = json.loads((folder / "study.json").read_text())
    R, C, size = meta["n_seeds"], meta["n_samples"], meta["chunk_size"]
    flat = np.full(R * C, np.nan)
    for k in range(meta["n_chunks"]):
        path = folder / "chunks" / f"chunk_{k:05d}.npz"
        if path.exists():
            with np.load(path) as f:
                g = np.where(f["status"] == 0, f["g"], np.nan)
                flat[k * size : k * size + len(g)] = g
    return flat.reshape(R, C)


def scaling(g, predict_ci: float) -> dict:
    """Half-widths on every complete prefix (N' powers of two from 16, R' = 2, 4, …), terms at
    the largest, their predictions for the others, and the predicted design for ``predict_ci``."""
    complete_rows = int(np.sum(np.isfinite(g).mean(axis=1) > 0.95))
    R_max = 2 ** int(np.log2(max(complete_rows, 1)))
    N_max = g.shape[1] // 6
    Ns = [n for n in (16, 32, 64, 128, 256, 512, 1024) if n <= N_max]
    Rs = [r for r in (2, 4, 8, 16, 32) if r <= R_max]
    points = []
    for R in Rs:
        for N in Ns:
            res = rule.analyse(g[:R, : 6 * N])
            points.append(
                {
                    "N": N,
                    "R": R,
                    "simulations": 6 * N * R,
                    "half_widths": res["half_widths"],
                    "indices": res["indices"],
                    "terms": res["terms"],
                }
            )
    last = points[-1]
    for p in points:
        p["predicted_from_largest"] = rule.predict(last["terms"], p["N"], p["R"])
    check = {}
    for m in ("method1", "method2"):
        ratios = [
            p["half_widths"][m][k][n] / p["predicted_from_largest"][m][k][n]
            for p in points[:-1]
            for k in ("S1", "ST")
            for n in NAMES[:3]
            if p["predicted_from_largest"][m][k][n] > 0
        ]
        check[m] = {
            "median": float(np.median(ratios)),
            "q10": float(np.quantile(ratios, 0.1)),
            "q90": float(np.quantile(ratios, 0.9)),
            "n": len(ratios),
        }
    plans = {
        name: rule.plan(last["terms"], last["N"], last["R"], predict_ci, targets)
        for name, targets in (("required", REQUIRED), ("all", rule.TARGETS))
    }
    return {
        "points": points,
        "fitted_at": {"N": last["N"], "R": last["R"]},
        "predict_ci": predict_ci,
        "measured_over_predicted": check,
        "plans": plans,
    }


def table(points, key) -> str:
    cols = [f"{m}.{k}.{n}" for m in ("method1", "method2") for k in ("S1", "ST") for n in NAMES if n != "dummy"]
    head = (
        "| N | R | sims | "
        + " | ".join(c.replace("method", "M").replace(".S1.", " S ").replace(".ST.", " T ") for c in cols)
        + " |"
    )
    lines = [head, "|" + "---|" * (3 + len(cols))]
    for p in points:
        vals = []
        for c in cols:
            m, k, n = c.split(".")
            vals.append(f"{p[key][m][k][n]:.3f}")
        lines.append(f"| {p['N']} | {p['R']} | {p['simulations']} | " + " | ".join(vals) + " |")
    return "\n".join(lines)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", type=Path, default=RESULTS / "adaptive_sobol.json")
    p.add_argument(
        "--cache",
        type=Path,
        default=ROOT / "out" / "adaptive_sobol_bench",
        help="cache of the adaptive study: a folder in it per N0, R0, d, settings and physics code (resumes if rerun)",
    )
    p.add_argument(
        "--scaling-from",
        type=Path,
        default=Path("out/sobol_n128_r4/study"),
        help="run_study folder of a full study at the same scene (read only); skipped if absent",
    )
    p.add_argument("--predict-ci", type=float, default=0.05)
    p.add_argument("--target-ci", type=float, default=0.05)
    p.add_argument("--budget", type=int, default=100000)
    p.add_argument("--targets", nargs="+", default=list(REQUIRED), choices=rule.TARGETS)
    p.add_argument("--N0", type=int, default=16)
    p.add_argument("--R0", type=int, default=2)
    p.add_argument("--rings", type=int, default=Settings().rings)
    p.add_argument("--d", type=float, default=0.5)
    p.add_argument("--skip-study", action="store_true", help="part 1 only")
    args = p.parse_args(argv)
    settings = Settings(rings=args.rings)
    record = {
        "settings": {"rings": args.rings, "d": args.d, "defaults": "Settings()"},
        "paper_simulations": ad.PAPER_SIMULATIONS,
    }
    # the study's folder is keyed by what its blocks' numbers depend on (not the target or the
    # budget, so a rerun with a larger one resumes), with the physics code: an edit makes a new one
    key = fingerprint("adaptive_sobol", args.d, settings, args.N0, args.R0)
    cache = args.cache / f"N0{args.N0}-R0{args.R0}-{key[:12]}"
    if args.scaling_from.is_dir():
        g = read_study(args.scaling_from)
        record["scaling"] = scaling(g, args.predict_ci) | {"source": str(args.scaling_from)}
        sc = record["scaling"]
        print(f"## Half-widths on prefixes of {args.scaling_from} (measured)\n")
        print(table(sc["points"], "half_widths"))
        print(f"\n## Predicted from the terms at N = {sc['fitted_at']['N']}, R = {sc['fitted_at']['R']}\n")
        print(table(sc["points"], "predicted_from_largest"))
        for m, c in sc["measured_over_predicted"].items():
            print(
                f"\n{m}: measured / predicted half-width over the smaller prefixes: median {c['median']:.2f} "
                f"(10-90%: {c['q10']:.2f}-{c['q90']:.2f}, {c['n']} values)"
            )
        for name, path in sc["plans"].items():
            end = path[-1]
            print(
                f"\npredicted for ±{args.predict_ci} ({name}): N = {end['N']}, R = {end['R']}, "
                f"{end['simulations']} simulations ({end['simulations'] / ad.PAPER_SIMULATIONS:.2f} × the paper's "
                f"{ad.PAPER_SIMULATIONS}); path {[(s['N'], s['R']) for s in path]}"
            )
        write_record(args.out, record, argv)
    if not args.skip_study:
        t0 = time.perf_counter()
        study = ad.run_adaptive_study(
            args.target_ci, args.budget, args.d, settings, cache, start=(args.N0, args.R0), targets=args.targets
        )
        rec = study.record
        record["adaptive"] = rec | {"wall_seconds_this_call": time.perf_counter() - t0}
        print(f"\n## Adaptive study (target ±{args.target_ci} on {', '.join(args.targets)}, budget {args.budget})\n")
        print("| N | R | simulations | new | compute s | worst / target | worst index | next |")
        print("|---|---|---|---|---|---|---|---|")
        for s in rec["steps"]:
            print(
                f"| {s['N']} | {s['R']} | {s['simulations']} | {s['new_simulations']} | {s['compute_seconds']:.0f} "
                f"| {s['worst_ratio']:.2f} | {s['worst_index']} | {s['next'] or rec['reason']} |"
            )
        print(
            f"\nstopped on {rec['reason']}: {rec['simulations']} simulations, {rec['compute_seconds']:.0f} s of "
            f"simulation ({rec['simulations'] / ad.PAPER_SIMULATIONS:.3f} × the paper's {ad.PAPER_SIMULATIONS})"
        )
        terms = rec["steps"][-1]["terms"]
        record["adaptive"]["plans"] = {
            name: rule.plan(terms, rec["N"], rec["R"], args.predict_ci, targets)
            for name, targets in (("required", REQUIRED), ("all", rule.TARGETS))
        }
        for name, path in record["adaptive"]["plans"].items():
            end = path[-1]
            print(
                f"from the last step's terms, predicted for ±{args.predict_ci} ({name}): N = {end['N']}, "
                f"R = {end['R']}, {end['simulations']} simulations; path {[(s['N'], s['R']) for s in path]}"
            )
        if "scaling" in record:  # the blocks against the one full study of the same samples and seeds
            ref = read_study(args.scaling_from)
            R, C = min(len(ref), len(study.g)), min(ref.shape[1], study.g.shape[1])
            a, b = study.g[:R, :C], ref[:R, :C]
            record["adaptive"]["against_full_study"] = {
                "R": R,
                "C": C,
                "identical": bool(np.array_equal(a, b, equal_nan=True)),
                "max_abs_difference": float(np.nanmax(np.abs(a - b))),
            }
            print(
                f"the blocks' g at R = {R}, C = {C} against {args.scaling_from}: "
                f"{'bit-identical' if record['adaptive']['against_full_study']['identical'] else 'different'}"
            )
        shutil.copyfile(cache / "adaptive.png", args.out.with_suffix(".png"))
        write_record(args.out, record, argv)


if __name__ == "__main__":
    main()
