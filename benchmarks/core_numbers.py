"""The core simulator's headline numbers on the default scene: compile and run time of one
simulation, load steps and relaxation iterations, and g (mean ± std over 10 seeds) at two
points of Table 1. Prints them and writes benchmarks/results/core_numbers.json (or --out)."""

if __name__ == "__main__" and not __package__:  # run as a file: its imports name the package
    raise SystemExit("run it from the repository root as: python -m benchmarks.core_numbers")

import argparse
import dataclasses
import time

import numpy as np

from benchmarks.common import add_out, timings, write_record
from jaxpd import Params, Settings, Status, draw_noise, noises_for_seeds, simulate, simulate_batch
from jaxpd.model.packing import n_cells_for_rings
from jaxpd.studies.seeds import seed_stats

POINTS = ((1.08, 0.5, 0.5), (1.15, 0.3, 1.0))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--rings", type=int, default=5)
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--repeats", type=int, default=3)
    add_out(ap, "core_numbers.json")
    args = ap.parse_args(argv)
    settings = Settings(rings=args.rings)
    n = n_cells_for_rings(args.rings)
    noise = draw_noise(0, n, 0.5)
    p = Params(*POINTS[0])
    t0 = time.perf_counter()
    r = simulate(p, noise, settings)
    float(r.g)
    first = time.perf_counter() - t0
    run_s = float(np.median(timings(lambda: simulate(p, noise, settings).g, args.repeats)))
    record = {
        "benchmark": "core_numbers",
        "settings": dataclasses.asdict(settings),
        "dtype": settings.dtype,
        "n_cells": n,
        "compile_s": first - run_s,
        "run_s": run_s,
        "repeats": args.repeats,
        "reference_point": {
            "params": list(POINTS[0]),
            "seed": 0,
            "g": float(r.g),
            "load_steps": int(r.load_steps),
            "relaxations": int(r.relaxations),
            "dr_iterations": int(r.dr_iterations),
            "status": Status.of(r.status).name.lower(),
        },
        "seeds": list(range(args.seeds)),
        "seed_means": {},
    }
    noises = noises_for_seeds(range(args.seeds), n, 0.5)
    for point in POINTS:
        b = simulate_batch(np.array([point]), noises, settings)
        g = np.asarray(b.result.g)[:, 0]
        mean, std, n_ok, n_failed = seed_stats(g, np.asarray(b.result.status)[:, 0])  # the converged seeds
        record["seed_means"][str(point)] = {
            "mean": float(mean),
            "std": float(std),
            "n": int(n_ok),
            "n_failed": int(n_failed),
            "g": g.tolist(),
        }
    print(f"{n} cells; compile {record['compile_s']:.1f} s; one simulation {run_s:.2f} s (median of {args.repeats})")
    rp = record["reference_point"]
    print(
        f"{POINTS[0]} seed 0: g = {rp['g']:.5f}, {rp['load_steps']} load steps, "
        f"{rp['relaxations']} relaxations, {rp['dr_iterations']} relaxation iterations"
    )
    for k, v in record["seed_means"].items():
        print(f"{k}: g = {v['mean']:.4f} ± {v['std']:.4f} over {v['n']} seeds ({v['n_failed']} failed)")
    write_record(args.out, record, argv)


if __name__ == "__main__":
    main()
