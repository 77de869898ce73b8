"""Fictitious-density rules of the relaxation, compared on the same relaxation problems.

ADR's fictitious density ``λ = margin × ¼ ×`` a bound on the stiffness sets its step: a smaller
λ takes fewer iterations but must still bound the stiffness (tension builds up during a
relaxation, which is why the model's rule carries a margin of 1.5). This measures, for each rule
(``Settings.density_rule`` × ``Settings.density_margin``):

- on a Saltelli design of Table 1 (``--N``, ``--R`` seeds, 91 cells, tol 1e-7): relaxation
  iterations, failures, and how g moves against the model's rule (gershgorin × 1.5): the share
  of simulations within 1e-4 and beyond 1e-2, and the mean difference with its standard error
  (a change of rule changes the relaxation path, so it is judged on means, not single seeds);
- on the stability suite's hard corner (δ, α, β) = (1.15, 0.3, 1.0) with ``--hard-seeds``
  seeds: how many converge.

Also the two bounds themselves on the initial relaxation problem of every seed (median ratio).
Writes ``benchmarks/results/density_rule.json`` (or ``--out``).
"""

from __future__ import annotations

if __name__ == "__main__" and not __package__:  # run as a file: its imports name the package
    raise SystemExit("run it from the repository root as: python -m benchmarks.density_rule")

import argparse
import dataclasses
import time

import numpy as np

import jaxpd
from benchmarks.common import add_out, write_record
from jaxpd import Settings, Status
from jaxpd.model.packing import n_cells_for_rings
from jaxpd.studies import sobol

RULES = (("gershgorin", 1.5), ("gershgorin", 1.0), ("pairwise", 1.0), ("pairwise", 1.5))


def run_rule(samples, noises, hard, hard_noises, settings):
    t0 = time.perf_counter()
    b = jaxpd.simulate_batch(samples, noises, settings)
    seconds = time.perf_counter() - t0
    h = jaxpd.simulate_batch(hard, hard_noises, settings)
    return {
        "g": np.asarray(b.result.g),
        "status": np.asarray(b.result.status),
        "dr_iterations": int(np.sum(np.asarray(b.result.dr_iterations))),
        "seconds": seconds,
        "hard_converged": int(np.sum(np.asarray(h.result.status) == Status.CONVERGED)),
        "hard_status": [Status.of(s).name.lower() for s in np.asarray(h.result.status).ravel()],
        "hard_dr_iterations": int(np.sum(np.asarray(h.result.dr_iterations))),
    }


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--N", type=int, default=8)
    p.add_argument("--R", type=int, default=4)
    p.add_argument("--rings", type=int, default=5)
    p.add_argument("--hard-seeds", type=int, default=10)
    add_out(p, "density_rule.json")
    args = p.parse_args(argv)
    n = n_cells_for_rings(args.rings)
    samples = sobol.sample(args.N)
    noises = jaxpd.noises_for_seeds(range(args.R), n, 0.5)
    hard = np.array([[1.15, 0.3, 1.0]])
    hard_noises = jaxpd.noises_for_seeds(range(args.hard_seeds), n, 0.5)
    runs = {}
    for rule, margin in RULES:
        s = Settings(rings=args.rings, density_rule=rule, density_margin=margin)
        jaxpd.simulate_batch(samples[:2], noises, s)  # warm-up
        runs[(rule, margin)] = run_rule(samples, noises, hard, hard_noises, s)
        print(
            f"{rule} x {margin}: {runs[(rule, margin)]['dr_iterations']} iterations, "
            f"{runs[(rule, margin)]['seconds']:.1f} s, hard corner {runs[(rule, margin)]['hard_converged']}/"
            f"{args.hard_seeds} converged",
            flush=True,
        )
    base = runs[RULES[0]]
    rows = []
    for key, r in runs.items():
        ok = (r["status"] == Status.CONVERGED) & (base["status"] == Status.CONVERGED)
        d = (r["g"] - base["g"])[ok]
        rows.append(
            {
                "rule": key[0],
                "margin": key[1],
                "dr_iterations": r["dr_iterations"],
                "iterations_vs_model": r["dr_iterations"] / base["dr_iterations"],
                "seconds": r["seconds"],
                "failed": int(np.sum(r["status"] != Status.CONVERGED)),
                "share_within_1e-4": float(np.mean(np.abs(d) <= 1e-4)),
                "share_beyond_1e-2": float(np.mean(np.abs(d) > 1e-2)),
                "mean_dg": float(np.mean(d)),
                "mean_dg_se": float(np.std(d, ddof=1) / np.sqrt(max(d.size, 1))),
                "seed_mean_dg": [float(np.mean((r["g"][i] - base["g"][i])[ok[i]])) for i in range(args.R)],
                "hard_converged": r["hard_converged"],
                "hard_seeds": args.hard_seeds,
                "hard_status": r["hard_status"],
                "hard_dr_iterations": r["hard_dr_iterations"],
            }
        )
    print()
    print(f"{n} cells, {len(samples)} samples x {args.R} seeds; hard corner (1.15, 0.3, 1.0) x {args.hard_seeds} seeds")
    print(
        "| rule × margin | iterations (vs model) | failed | within 1e-4 | beyond 1e-2 | mean Δg ± se | hard corner converged |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for r in rows:
        print(
            f"| {r['rule']} × {r['margin']} | {r['dr_iterations']} ({r['iterations_vs_model']:.2f}) | {r['failed']} | "
            f"{100 * r['share_within_1e-4']:.0f}% | {100 * r['share_beyond_1e-2']:.0f}% | "
            f"{r['mean_dg']:+.4f} ± {r['mean_dg_se']:.4f} | {r['hard_converged']}/{r['hard_seeds']} |"
        )
    write_record(
        args.out,
        {
            "benchmark": "density_rule",
            "rows": rows,
            "seeds": list(range(args.R)),
            "hard_seeds": list(range(args.hard_seeds)),
            "settings": dataclasses.asdict(Settings(rings=args.rings)),
            "design": vars(args) | {"out": str(args.out)},
        },
        argv,
    )


if __name__ == "__main__":
    main()
