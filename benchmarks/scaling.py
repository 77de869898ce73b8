"""How the cost of a simulation scales with the number of cells and with the batch size.

Writes ``benchmarks/results/scaling.json`` (or ``--out``) and prints tables:

1. ``neighbours``: one horizon measurement (:func:`jaxpd.model.neighbours.measure_horizon`) with the
   dense method and with the cell list, for one lane and for a batch of lanes (as the load
   steps of a batch are taken), with the scratch memory XLA allocates for each.
2. ``cells``: whole simulations against the number of cells (hexagonal scenes of ``rings``
   rings, ``N = 1 + 3 rings (rings + 1)``) at fixed parameters, each seed on its own lane:
   wall seconds, load steps, relaxations, relaxation iterations, seconds per iteration, and the
   time of the load-step transitions (horizon measurement, bonds, fictitious density), timed
   apart and subtracted to give the net time of a relaxation iteration.
3. ``fits``: exponents ``p`` of ``cost ∝ N^p`` (log-log least squares) of the wall time per
   simulation, the time per relaxation iteration and the iterations per simulation, over all
   ``N`` and over ``N ≥ 500``. ``exponent`` is that of the wall time per simulation for
   ``N ≥ 500`` (all ``N`` when fewer than two points reach 500).
4. ``lanes``: cost per simulation against the batch size (worker lanes) at a fixed scene.
5. ``simulation_dense_vs_cells``: whole simulations with the horizon measured densely against
   the cell list (the same ``g`` is expected: both give the same neighbour lists).

Settings are the defaults of :class:`jaxpd.Settings` except ``max_iterations`` (200,000 per
relaxation: from ~470 cells some relaxations need more than the default 100,000 at the default
``tol``, and a run stopped at the cap measures nothing; ``--tol`` and ``--max-iterations``
change them). Compilation is excluded: every compiled shape is warmed up by a short job first
(α = 1, β = 0: one load step). Run ``python -m benchmarks.scaling`` (about 10 minutes on 2
idle CPU cores) or ``--quick`` (about a minute).
"""

from __future__ import annotations

if __name__ == "__main__" and not __package__:  # run as a file: its imports name the package
    raise SystemExit("run it from the repository root as: python -m benchmarks.scaling")

import argparse
import dataclasses
import time

import jax
import jax.numpy as jnp
import numpy as np

import jaxpd.solve.death
from benchmarks.common import add_out, load_average, timings, write_record
from jaxpd import Settings, draw_noise, noises_for_seeds, run_jobs
from jaxpd.model.neighbours import CELL_LIST_MIN_CELLS, default_capacity, measure_horizon, uses_cell_list
from jaxpd.model.packing import hex_lattice, n_cells_for_rings
from jaxpd.model.params import Params
from jaxpd.model.scene import Noise
from jaxpd.model.status import Status
from jaxpd.solve.batch import flatten_design
from jaxpd.solve.state import Jobs


def _timeit(fn, *args, repeat=5):
    """Best wall time of ``fn(*args)`` over ``repeat`` calls (compiled and warmed up first;
    the minimum is the least disturbed by other work on the machine)."""
    jax.block_until_ready(fn(*args))
    return float(np.min(timings(fn, repeat, *args)))


def _temp_bytes(fn, *args):
    try:
        return int(fn.lower(*args).compile().memory_analysis().temp_size_in_bytes)
    except Exception:  # memory analysis is not offered by every backend
        return None


def _perturbed_scene(rings, lanes, seed=0):
    """Relaxed-looking scenes: a lattice with small displacements, sizes of a grown population
    with a few shrunken cells, a tenth removed."""
    r = np.random.default_rng(seed)
    n = n_cells_for_rings(rings)
    y = hex_lattice(rings)[None] + r.normal(scale=0.5, size=(lanes, n, 2))
    size = r.uniform(1.0, 1.26, size=(lanes, n))
    size = np.where(r.uniform(size=(lanes, n)) < 0.2, r.uniform(0.5, 1.0, size=(lanes, n)), size)
    alive = r.uniform(size=(lanes, n)) >= 0.1
    return jnp.asarray(y), jnp.asarray(size), jnp.asarray(alive)


def bench_neighbours(rings_list, lanes_list, delta, repeat):
    rows = []
    for lanes in lanes_list:
        for rings in rings_list:
            y, size, alive = _perturbed_scene(rings, lanes)
            n = y.shape[1]
            capacity = default_capacity(n)
            row = {
                "rings": rings,
                "n": n,
                "lanes": lanes,
                "capacity": capacity,
                "auto_method": "cells" if uses_cell_list(n, capacity) else "dense",
            }
            outs = {}
            for method in ("dense", "cells"):
                fn = jax.jit(
                    jax.vmap(lambda y, s, a, m=method: measure_horizon(y, s, a, delta, 5.0, capacity, method=m))
                )
                row[f"{method}_s"] = _timeit(fn, y, size, alive, repeat=repeat)
                row[f"{method}_s_per_lane"] = row[f"{method}_s"] / lanes
                row[f"{method}_temp_bytes"] = _temp_bytes(fn, y, size, alive)
                outs[method] = fn(y, size, alive)
            row["speedup"] = row["dense_s"] / row["cells_s"]
            row["identical"] = all(bool(jnp.array_equal(a, b)) for a, b in zip(outs["dense"], outs["cells"]))
            rows.append(row)
            print(
                f"  N={n:5d} lanes={lanes:3d}  dense {row['dense_s'] * 1e3:9.3f} ms  cells "
                f"{row['cells_s'] * 1e3:8.3f} ms  x{row['speedup']:6.2f}  scratch "
                f"{_mib(row['dense_temp_bytes'])} / {_mib(row['cells_temp_bytes'])} MiB  "
                f"identical={row['identical']}",
                flush=True,
            )
    return rows


def _mib(b):
    return "   ?" if b is None else f"{b / 2**20:7.2f}"


def _jobs(n, seeds, delta, alpha, beta, d):
    return flatten_design([[delta, alpha, beta]], noises_for_seeds(seeds, n, d))


def _run(params, noise, settings, lanes):
    t = time.perf_counter()
    batch = run_jobs(params, noise, settings, lanes=lanes)
    jax.block_until_ready(batch.result.g)
    return batch, time.perf_counter() - t


def _warm_up(n, settings, lanes, delta, d):
    """Compile the shapes of a timed run with a cheap job (α = 1, β = 0: one load step)."""
    params, noise = _jobs(n, range(lanes), delta, 1.0, 0.0, d)
    _run(params, noise, settings, lanes)


def _transition_seconds(settings, n, delta, alpha, beta, d, seed, repeat):
    """Seconds of one load-step transition of one lane (horizon, increment, bonds, fictitious
    density), as the loop takes it (a vmap over the lanes that converged: one here)."""
    try:
        y0 = jnp.asarray(hex_lattice(settings.rings), settings.dtype)
        z = draw_noise(seed, n, d)
        const = jaxpd.solve.death.job_consts(
            Jobs(
                Params(np.array([delta]), np.array([alpha]), np.array([beta])),
                Noise(np.asarray(z.omega)[None], np.asarray(z.dying)[None]),
                None,
            ),
            settings.dtype,
        )
        capacity = settings.capacity or default_capacity(n)
        lane = jax.vmap(lambda c: jaxpd.solve.death.lane_init(y0, c, 0, settings, capacity))(const)
        step = jax.jit(jax.vmap(lambda s: jaxpd.solve.death.lane_transition(s, settings, capacity)))
        return _timeit(step, lane, repeat=repeat)
    except Exception as exc:  # internals changed: report the rest without this split
        print(f"  (transition timing unavailable: {type(exc).__name__}: {exc})", flush=True)
        return None


def bench_cells(rings_list, seeds, delta, alpha, beta, d, repeat, base: Settings):
    rows = []
    for rings in rings_list:
        n = n_cells_for_rings(rings)
        settings = dataclasses.replace(base, rings=rings)
        _warm_up(n, settings, 1, delta, d)
        t_tr = _transition_seconds(settings, n, delta, alpha, beta, d, seeds[0], repeat)
        for seed in seeds:
            params, noise = _jobs(n, [seed], delta, alpha, beta, d)
            batch, wall = _run(params, noise, settings, 1)
            r = batch.result
            its, relax = int(r.dr_iterations[0]), int(r.relaxations[0])
            loops = int(np.sum(batch.loop_iterations))
            transitions = None if t_tr is None else relax * t_tr
            row = {
                "rings": rings,
                "n": n,
                "seed": seed,
                "wall_s": wall,
                "load_steps": int(r.load_steps[0]),
                "relaxations": relax,
                "dr_iterations": its,
                "loop_iterations": loops,
                "overflow_reruns": int(len(batch.loop_iterations) - 1),
                "s_per_iteration": wall / max(its, 1),
                "transition_s": t_tr,
                "transitions_s": transitions,
                "transition_share": None if transitions is None else transitions / wall,
                "s_per_iteration_net": None if transitions is None else max(wall - transitions, 0.0) / max(its, 1),
                "neighbour_method": "cells" if uses_cell_list(n, settings.capacity or default_capacity(n)) else "dense",
                "status": Status.of(int(r.status[0])).name.lower(),
                "g": float(r.g[0]),
                "max_neighbours": int(r.max_neighbours[0]),
            }
            rows.append(row)
            net = row["s_per_iteration_net"]
            print(
                f"  N={n:5d} seed={seed}  {wall:7.2f} s  steps {row['load_steps']:3d}  its {its:6d}  "
                f"{row['s_per_iteration'] * 1e6:7.1f} us/it  net {'   ?' if net is None else f'{net * 1e6:7.1f}'} "
                f"us/it  transition {'?' if t_tr is None else f'{t_tr * 1e3:.2f} ms'}  {row['status']}",
                flush=True,
            )
    return rows


def _fit(x, y):
    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = np.isfinite(y) & (y > 0)
    if ok.sum() < 2 or np.ptp(np.log(x[ok])) == 0:
        return {"exponent": None, "points": int(ok.sum())}
    p, c = np.polyfit(np.log(x[ok]), np.log(y[ok]), 1)
    return {
        "exponent": float(p),
        "prefactor": float(np.exp(c)),
        "points": int(ok.sum()),
        "n_min": int(x[ok].min()),
        "n_max": int(x[ok].max()),
    }


def per_n(rows):
    out = []
    for n in sorted({r["n"] for r in rows}):
        sel = [r for r in rows if r["n"] == n]
        mean = lambda k: float(np.mean([r[k] for r in sel])) if all(r[k] is not None for r in sel) else None  # noqa: E731
        out.append(
            {
                "n": n,
                "rings": sel[0]["rings"],
                "seeds": len(sel),
                "wall_s_per_sim": mean("wall_s"),
                "load_steps": mean("load_steps"),
                "relaxations": mean("relaxations"),
                "dr_iterations": mean("dr_iterations"),
                "s_per_iteration": float(
                    np.sum([r["wall_s"] for r in sel]) / np.sum([r["dr_iterations"] for r in sel])
                ),
                "s_per_iteration_net": mean("s_per_iteration_net"),
                "transition_s": sel[0]["transition_s"],
                "transition_share": mean("transition_share"),
            }
        )
    return out


def fits(points):
    n = [p["n"] for p in points]
    big = [i for i, v in enumerate(n) if v >= 500]
    out = {}
    for key in (
        "wall_s_per_sim",
        "s_per_iteration",
        "s_per_iteration_net",
        "dr_iterations",
        "load_steps",
        "transition_s",
    ):
        vals = [np.nan if p[key] is None else p[key] for p in points]
        out[key] = {"all": _fit(n, vals), "n_ge_500": _fit([n[i] for i in big], [vals[i] for i in big])}
    return out


def bench_lanes(rings, lanes_list, delta, alpha, beta, d, base: Settings):
    rows = []
    n = n_cells_for_rings(rings)
    settings = dataclasses.replace(base, rings=rings)
    for lanes in lanes_list:
        _warm_up(n, settings, lanes, delta, d)
        params, noise = _jobs(n, range(lanes), delta, alpha, beta, d)
        batch, wall = _run(params, noise, settings, lanes)
        r = batch.result
        its = int(np.sum(r.dr_iterations))
        loops = int(np.sum(batch.loop_iterations))
        row = {
            "rings": rings,
            "n": n,
            "lanes": lanes,
            "jobs": lanes,
            "wall_s": wall,
            "wall_s_per_sim": wall / lanes,
            "dr_iterations_per_sim": its / lanes,
            "loop_iterations": loops,
            "s_per_loop_iteration": wall / max(loops, 1),
            "s_per_iteration": wall / max(its, 1),
            "lane_utilisation": float(batch.lane_utilisation),
            "converged": int(np.sum(np.asarray(r.status) == Status.CONVERGED)),
        }
        rows.append(row)
        print(
            f"  N={n:5d} lanes={lanes:3d}  {wall:7.2f} s  {row['wall_s_per_sim']:6.3f} s/sim  "
            f"{row['s_per_iteration'] * 1e6:7.1f} us per lane-iteration  utilisation {row['lane_utilisation']:.2f}  "
            f"converged {row['converged']}/{lanes}",
            flush=True,
        )
    return rows


def bench_dense_vs_cells(rings_list, seed, delta, alpha, beta, d, base: Settings):
    """Whole simulations with the horizon measured densely (``method="dense"`` patched into
    :mod:`jaxpd.solve.death`, where every horizon is measured, and compiled under distinct static
    settings) against the default cell list."""
    rows = []
    original = jaxpd.solve.death.measure_horizon
    for rings in rings_list:
        n = n_cells_for_rings(rings)
        row = {"rings": rings, "n": n, "seed": seed}
        cells_settings = dataclasses.replace(base, rings=rings)
        dense_settings = dataclasses.replace(cells_settings, max_iterations=base.max_iterations + 1)  # own compile
        for method, settings in (("cells", cells_settings), ("dense", dense_settings)):
            if method == "dense":
                jaxpd.solve.death.measure_horizon = lambda *a, **k: original(*a, **k, method="dense")
            try:
                _warm_up(n, settings, 1, delta, d)
                params, noise = _jobs(n, [seed], delta, alpha, beta, d)
                batch, wall = _run(params, noise, settings, 1)
            finally:
                jaxpd.solve.death.measure_horizon = original
            row[f"{method}_wall_s"] = wall
            row[f"{method}_g"] = float(batch.result.g[0])
            row[f"{method}_dr_iterations"] = int(batch.result.dr_iterations[0])
        row["speedup"] = row["dense_wall_s"] / row["cells_wall_s"]
        row["same_g"] = row["dense_g"] == row["cells_g"]
        rows.append(row)
        print(
            f"  N={n:5d}  dense {row['dense_wall_s']:7.2f} s  cells {row['cells_wall_s']:7.2f} s  "
            f"x{row['speedup']:5.2f}  g {row['dense_g']:.6f} / {row['cells_g']:.6f}",
            flush=True,
        )
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a one-minute smoke run")
    add_out(ap, "scaling.json")
    ap.add_argument("--rings", type=int, nargs="+", help="scenes of the N scan (default 3 ... 15)")
    ap.add_argument("--seeds", type=int, default=None, help="seeds per scene (default 2; 1 with --quick)")
    ap.add_argument("--delta", type=float, default=1.08)
    ap.add_argument("--alpha", type=float, default=0.5)
    ap.add_argument("--beta", type=float, default=0.5)
    ap.add_argument("--d", type=float, default=0.5)
    ap.add_argument("--tol", type=float, default=Settings().tol, help="relaxation tolerance (default: Settings())")
    ap.add_argument(
        "--max-iterations",
        type=int,
        default=200_000,
        help="iteration cap per relaxation (default 200000, above Settings().max_iterations: "
        "large scenes at tol 1e-7 need more, and a capped run measures nothing)",
    )
    ap.add_argument(
        "--skip",
        nargs="+",
        default=[],
        choices=["neighbours", "lanes", "dense"],
        help="sections to leave out (the N scan always runs)",
    )
    args = ap.parse_args(argv)
    quick = args.quick
    rings = args.rings or ([2, 4] if quick else [3, 5, 7, 9, 11, 13, 14, 15])
    seeds = list(range(args.seeds or (1 if quick else 2)))
    nb_rings = [] if "neighbours" in args.skip else [8] if quick else [3, 5, 6, 8, 10, 12, 15]
    nb_lanes = [1, 4] if quick else [1, 16]
    lane_counts = [] if "lanes" in args.skip else [1, 4] if quick else [1, 2, 4, 8, 16]
    lane_rings = 2 if quick else 5
    dense_rings = [] if quick or "dense" in args.skip else [15]
    model = dict(delta=args.delta, alpha=args.alpha, beta=args.beta, d=args.d)
    base = Settings(tol=args.tol, max_iterations=args.max_iterations)
    t0 = time.perf_counter()
    load0 = load_average()

    print(f"neighbour search, one measurement (auto: cell list from N >= {CELL_LIST_MIN_CELLS})", flush=True)
    neighbours = bench_neighbours(nb_rings, nb_lanes, args.delta, repeat=3 if quick else 7)
    print(f"simulations against N (seeds {seeds}, {model})", flush=True)
    cells = bench_cells(rings, seeds, **model, repeat=3 if quick else 5, base=base)
    points = per_n(cells)
    fit = fits(points)
    print(f"simulations against lanes (rings={lane_rings})", flush=True)
    lanes = bench_lanes(lane_rings, lane_counts, **model, base=base)
    dense_vs_cells = []
    if dense_rings:
        print("whole simulations, dense horizon against the cell list", flush=True)
        dense_vs_cells = bench_dense_vs_cells(dense_rings, seeds[0], **model, base=base)

    def pick(key):
        f = fit[key]
        return f["n_ge_500"]["exponent"] if f["n_ge_500"]["exponent"] is not None else f["all"]["exponent"]

    out = {
        "what": "cost per simulation against cells N and lanes; exponents of cost ∝ N^p (log-log least squares)",
        "exponent": pick("wall_s_per_sim"),
        "exponent_basis": "wall_s_per_sim, N >= 500"
        if fit["wall_s_per_sim"]["n_ge_500"]["exponent"] is not None
        else "wall_s_per_sim, all N",
        "exponent_all": fit["wall_s_per_sim"]["all"]["exponent"],
        "exponent_per_iteration": pick("s_per_iteration"),
        "exponent_per_iteration_all": fit["s_per_iteration"]["all"]["exponent"],
        "exponent_per_iteration_net": pick("s_per_iteration_net"),
        "exponent_iterations": pick("dr_iterations"),
        "exponent_iterations_all": fit["dr_iterations"]["all"]["exponent"],
        "fits": fit,
        "per_n": points,
        "cells": cells,
        "lanes": lanes,
        "neighbours": neighbours,
        "simulation_dense_vs_cells": dense_vs_cells,
        "parameters": model
        | {
            "seeds": seeds,
            "rings": rings,
            "settings": {k: v for k, v in dataclasses.asdict(base).items() if k not in ("rings", "material")},
        },
        "load_average_start": load0,
        "load_average_end": load_average(),
        "quick": quick,
        "total_s": time.perf_counter() - t0,
    }
    write_record(args.out, out, argv)

    print("\nper N (mean over seeds)")
    print(
        f"{'N':>6} {'s/sim':>8} {'steps':>6} {'iterations':>10} {'us/it':>8} {'net us/it':>9} {'trans ms':>9} {'share':>6}"
    )
    for p in points:
        net = "?" if p["s_per_iteration_net"] is None else f"{p['s_per_iteration_net'] * 1e6:.1f}"
        tr = "?" if p["transition_s"] is None else f"{p['transition_s'] * 1e3:.2f}"
        sh = "?" if p["transition_share"] is None else f"{p['transition_share']:.2f}"
        print(
            f"{p['n']:6d} {p['wall_s_per_sim']:8.2f} {p['load_steps']:6.0f} {p['dr_iterations']:10.0f} "
            f"{p['s_per_iteration'] * 1e6:8.1f} {net:>9} {tr:>9} {sh:>6}"
        )
    print("\nexponents p of cost ∝ N^p      all N     N >= 500")
    for key in ("wall_s_per_sim", "s_per_iteration", "s_per_iteration_net", "dr_iterations", "transition_s"):
        a, b = fit[key]["all"]["exponent"], fit[key]["n_ge_500"]["exponent"]
        fmt = lambda v: "      -" if v is None else f"{v:7.3f}"  # noqa: E731
        print(f"  {key:<26} {fmt(a)}    {fmt(b)}")
    print(f"\n{out['total_s']:.0f} s (load average {load0} -> {load_average()})")
    return out


if __name__ == "__main__":
    main()
