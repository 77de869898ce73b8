"""How the cost of a 3-D simulation scales with the number of cells, beside the 2-D one.

Writes ``benchmarks/results/scaling3d.json`` (or ``--out``) and prints a table. Whole simulations
at fixed parameters (δ = 1.08, α = 0.5, β = 0.5, d = 0.5), one job at a time on one worker
(``layout="cores"``, ``workers=1``), on

- the face-centred-cubic ball (:func:`jaxpd.model.packing3d.fcc_ball`, the ``n_cells`` sites
  nearest the centre) of about 90, 180, 500 and 1000 cells, and, measured in the same run,
- the 2-D hexagonal lattice of 5, 7, 12 and 18 rings (91, 169, 469, 1027 cells).

For each scene and seed the first run compiles (every shape it needs, slots grown on overflow
included) and is not timed; the next ``--repeat`` runs of the same job are timed and their median
is reported: simulations per second, μs per relaxation iteration (the median wall time over the
job's relaxation iterations), the iterations, load steps and relaxations, and the slots
(neighbour capacities) the job ran with (``capacities``: the start and any grown on overflow)
beside the most horizon partners any cell had. ``fits``: exponents ``p`` of ``cost ∝ N^p``
(log-log least squares over the sizes) of the time per simulation, per iteration and of the
iterations, per dimension; ``ratio_3d_over_2d`` pairs the sizes in order (about the same ``N``).

Settings are :class:`jaxpd.Settings`'s defaults except ``max_iterations`` (200,000, as in
``benchmarks/scaling.py``: a capped run measures nothing). Run ``python -m benchmarks.scaling3d``
(an estimate: about 40 minutes on 2 idle CPU cores, most of it the two largest scenes) or
``--quick`` (two small scenes per dimension, one timed run: a smoke test, not a timing).
"""

from __future__ import annotations

if __name__ == "__main__" and not __package__:  # run as a file: its imports name the package
    raise SystemExit("run it from the repository root as: python -m benchmarks.scaling3d")

import argparse
import dataclasses
import time

import numpy as np

from benchmarks.common import add_out, load_average, timings, write_record
from benchmarks.scaling import _fit
from jaxpd import Settings, noises_for_seeds, run_jobs
from jaxpd.model.packing import hex_lattice
from jaxpd.model.packing3d import fcc_ball
from jaxpd.model.status import Status
from jaxpd.solve.batch import flatten_design

CELLS_3D = (90, 180, 500, 1000)
RINGS_2D = (5, 7, 12, 18)  # 91, 169, 469, 1027 cells
QUICK_CELLS_3D = (19, 55)
QUICK_RINGS_2D = (2, 4)  # 19, 61 cells


def _scenes(cells_3d, rings_2d, r0):
    """``(dim, label, positions)`` of every scene, the 2-D ones first."""
    out = [(2, {"rings": int(r)}, hex_lattice(int(r), r0)) for r in rings_2d]
    out += [(3, {"n_cells": int(n)}, fcc_ball(n_cells=int(n), r0=r0)) for n in cells_3d]
    return out


def bench_scene(dim, label, positions, seeds, model, settings, repeat):
    """Rows of one scene, one per seed (module docstring)."""
    n = len(positions)
    rows = []
    for seed in seeds:
        params, noise = flatten_design(
            [[model["delta"], model["alpha"], model["beta"]]], noises_for_seeds([seed], n, model["d"])
        )

        def run():
            return run_jobs(params, noise, settings, positions, layout="cores", workers=1)

        t = time.perf_counter()
        batch = run()  # compiles every shape the job needs; not timed
        first = time.perf_counter() - t
        walls = timings(lambda: run().result.g, repeat)
        r = batch.result
        wall = float(np.median(walls))
        its = int(r.dr_iterations[0])
        row = {
            "dim": dim,
            **label,
            "n": n,
            "seed": int(seed),
            "first_run_s": first,
            "walls_s": walls,
            "wall_s": wall,
            "sims_per_s": 1.0 / wall,
            "dr_iterations": its,
            "us_per_iteration": 1e6 * wall / max(its, 1),
            "load_steps": int(r.load_steps[0]),
            "relaxations": int(r.relaxations[0]),
            "capacities": list(batch.capacities),
            "max_neighbours": int(r.max_neighbours[0]),
            "status": Status.of(int(r.status[0])).name.lower(),
            "g": float(r.g[0]),
        }
        rows.append(row)
        print(
            f"  {dim}-D N={n:5d} seed={seed}  {wall:8.2f} s (median of {len(walls)})  {row['sims_per_s']:8.3f} sims/s  "
            f"its {its:7d}  {row['us_per_iteration']:8.1f} us/it  slots {row['capacities']}  "
            f"partners {row['max_neighbours']}  {row['status']}",
            flush=True,
        )
    return rows


def per_n(rows):
    """The rows of one scene averaged over its seeds (seconds per iteration: total over total)."""
    out = []
    for dim, n in sorted({(r["dim"], r["n"]) for r in rows}):
        sel = [r for r in rows if (r["dim"], r["n"]) == (dim, n)]
        wall = float(np.mean([r["wall_s"] for r in sel]))
        out.append(
            {
                "dim": dim,
                "n": n,
                "seeds": len(sel),
                "wall_s_per_sim": wall,
                "sims_per_s": 1.0 / wall,
                "dr_iterations": float(np.mean([r["dr_iterations"] for r in sel])),
                "us_per_iteration": 1e6 * sum(r["wall_s"] for r in sel) / max(sum(r["dr_iterations"] for r in sel), 1),
                "capacities": sorted({c for r in sel for c in r["capacities"]}),
                "max_neighbours": max(r["max_neighbours"] for r in sel),
                "converged": sum(r["status"] == "converged" for r in sel),
            }
        )
    return out


def fits(points):
    out = {}
    for dim in (2, 3):
        sel = [p for p in points if p["dim"] == dim]
        n = [p["n"] for p in sel]
        out[f"{dim}d"] = {
            key: _fit(n, [p[key] for p in sel]) for key in ("wall_s_per_sim", "us_per_iteration", "dr_iterations")
        }
    return out


def ratios(points):
    """3-D over 2-D, the sizes paired in order."""
    two, three = ([p for p in points if p["dim"] == d] for d in (2, 3))
    return [
        {
            "n_2d": a["n"],
            "n_3d": b["n"],
            "wall_s_per_sim": b["wall_s_per_sim"] / a["wall_s_per_sim"],
            "us_per_iteration": b["us_per_iteration"] / a["us_per_iteration"],
            "dr_iterations": b["dr_iterations"] / max(a["dr_iterations"], 1),
        }
        for a, b in zip(two, three)
    ]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a smoke run: two small scenes per dimension, one timed run")
    add_out(ap, "scaling3d.json")
    ap.add_argument("--cells-3d", type=int, nargs="+", help=f"3-D ball sizes (default {' '.join(map(str, CELLS_3D))})")
    ap.add_argument(
        "--rings-2d", type=int, nargs="+", help=f"2-D lattice rings (default {' '.join(map(str, RINGS_2D))})"
    )
    ap.add_argument("--seeds", type=int, default=1, help="seeds per scene (default 1)")
    ap.add_argument(
        "--repeat", type=int, default=None, help="timed runs per job, their median reported (default 3; 1 with --quick)"
    )
    ap.add_argument("--max-iterations", type=int, default=200_000, help="iteration cap per relaxation (default 200000)")
    args = ap.parse_args(argv)
    quick = args.quick
    cells_3d = args.cells_3d or (QUICK_CELLS_3D if quick else CELLS_3D)
    rings_2d = args.rings_2d or (QUICK_RINGS_2D if quick else RINGS_2D)
    repeat = args.repeat or (1 if quick else 3)
    seeds = list(range(args.seeds))
    model = {"delta": 1.08, "alpha": 0.5, "beta": 0.5, "d": 0.5}
    settings = Settings(max_iterations=args.max_iterations)
    t0, load0 = time.perf_counter(), load_average()

    rows = []
    print(f"whole simulations, one job at a time (seeds {seeds}, median of {repeat} timed runs, {model})", flush=True)
    for dim, label, positions in _scenes(cells_3d, rings_2d, settings.material.r0):
        rows += bench_scene(dim, label, positions, seeds, model, settings, repeat)
    points = per_n(rows)
    fit = fits(points)
    paired = ratios(points)
    out = {
        "what": "3-D (FCC ball) against 2-D (hexagonal lattice) simulations: sims/s, us per relaxation iteration, "
        "slots; exponents of cost ∝ N^p",
        "exponent_3d": fit["3d"]["wall_s_per_sim"]["exponent"],
        "exponent_2d": fit["2d"]["wall_s_per_sim"]["exponent"],
        "exponent_per_iteration_3d": fit["3d"]["us_per_iteration"]["exponent"],
        "exponent_per_iteration_2d": fit["2d"]["us_per_iteration"]["exponent"],
        "fits": fit,
        "per_n": points,
        "ratio_3d_over_2d": paired,
        "runs": rows,
        "parameters": model
        | {
            "seeds": seeds,
            "repeat": repeat,
            "cells_3d": list(cells_3d),
            "rings_2d": list(rings_2d),
            "layout": "cores",
            "workers": 1,
            "settings": {
                k: v for k, v in dataclasses.asdict(settings).items() if k not in ("rings", "shells", "material")
            },
        },
        "load_average_start": load0,
        "load_average_end": load_average(),
        "quick": quick,
        "total_s": time.perf_counter() - t0,
    }
    write_record(args.out, out, argv)

    print(
        f"\n{'dim':>3} {'N':>6} {'s/sim':>9} {'sims/s':>9} {'iterations':>10} {'us/it':>8} {'slots':>12} {'partners':>8}"
    )
    for p in points:
        print(
            f"{p['dim']:>3} {p['n']:6d} {p['wall_s_per_sim']:9.3f} {p['sims_per_s']:9.3f} {p['dr_iterations']:10.0f} "
            f"{p['us_per_iteration']:8.1f} {','.join(map(str, p['capacities'])):>12} {p['max_neighbours']:8d}"
        )
    print("\n3-D over 2-D at about the same N")
    for q in paired:
        print(
            f"  N {q['n_2d']:5d} / {q['n_3d']:5d}: s/sim x{q['wall_s_per_sim']:.2f}, us/it x{q['us_per_iteration']:.2f}, "
            f"iterations x{q['dr_iterations']:.2f}"
        )
    fmt = lambda v: "      -" if v is None else f"{v:7.3f}"  # noqa: E731
    print("\nexponents p of cost ∝ N^p        2-D      3-D")
    for key in ("wall_s_per_sim", "us_per_iteration", "dr_iterations"):
        print(f"  {key:<28} {fmt(fit['2d'][key]['exponent'])}  {fmt(fit['3d'][key]['exponent'])}")
    print(f"\n{out['total_s']:.0f} s (load average {load0} -> {load_average()})")
    return out


if __name__ == "__main__":
    main()
