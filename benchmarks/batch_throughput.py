"""Simulations per second of the batched study call against a loop of jitted runs, the NumPy
baseline and the bare ADR kernel, all measured in one process, one after the other.

On one scene (``--rings``, default 5: 91 cells), the default :class:`jaxpd.Settings` (float64,
``tol = 1e-7``, ``g_inc = -0.02``) and one Saltelli design of Table 1's box
(``jaxpd.studies.sobol.sample(N)``, dummy column ignored) times ``R`` seeds (death fraction 0.5):

(a) ``batch``: the whole ``R × C`` design in one ``jaxpd.simulate_batch`` call in the automatic
    layout (on a CPU: ``"cores"``, the lean loop on one host thread per core);
(b) ``loop``:  a Python loop over ``jaxpd.simulate`` (one jitted simulation per call, one core)
    on a subset of the same pairs;
(c) ``numpy``: the serial NumPy baseline (``benchmarks/numpy_baseline.py``) on a subset of (b);
(d) ``bare``:  the floor, ``force_density`` + ``residual`` + ``adr_step`` in one while loop and
    nothing else, on one relaxation problem at the slots the batch used, at lane widths 1, 2, 4
    (vmapped), in μs per lane-iteration: the width the cores layout should use;
(e) ``queue``: optionally (``--queue-jobs``), the wide queue layout on a subset, for comparison.

Compilation is excluded (every path is warmed up on the same shapes first). Reported: sims/s,
μs per relaxation iteration, medians of ``--repeats`` runs, the layout and cores used, the
paper-size study (105,000 simulations) projected, the load average before and after, and the
per-seed agreement of (a) with g of the code before the fast path
(``results/g_before_fast_path.json``: the same design, N = 16, seeds 0–3, when it applies).

Run ``python -m benchmarks.batch_throughput`` (~5 min on 2 cores). Writes
``benchmarks/results/batch_throughput.json`` (or ``--out``).
"""

from __future__ import annotations

if __name__ == "__main__" and not __package__:  # run as a file: its imports name the package
    raise SystemExit("run it from the repository root as: python -m benchmarks.batch_throughput")

import argparse
import dataclasses
import json
import os
import time

import jax
import jax.numpy as jnp
import numpy as np

import jaxpd
from benchmarks import tables
from benchmarks.common import RESULTS, add_out, load_average, timings, write_record
from benchmarks.numpy_baseline import simulate_numpy
from jaxpd import Noise, Params, Settings, Status
from jaxpd.model.forces import bonds, force_density, residual, stiffness_bound
from jaxpd.model.neighbours import measure_horizon
from jaxpd.model.packing import hex_lattice, n_cells_for_rings
from jaxpd.solve.adr import adr_init, adr_step
from jaxpd.solve.driver import grown_capacity
from jaxpd.studies import sobol

BEFORE = RESULTS / "g_before_fast_path.json"
PAPER_SIMS = 70 * 1500  # R = 70 seeds × C = 1500 Saltelli samples (paper, Table B.1)


def _busy_cores(seconds=1.0):
    """CPU cores kept busy by other processes over ``seconds`` (from /proc/stat), before timing."""

    def snap():
        with open("/proc/stat") as f:
            v = [int(x) for x in f.readline().split()[1:]]
        return sum(v), v[3] + v[4]

    try:
        t0, i0 = snap()
        time.sleep(seconds)
        t1, i1 = snap()
        return round((1.0 - (i1 - i0) / max(t1 - t0, 1)) * (os.cpu_count() or 1), 2)
    except OSError:  # pragma: no cover
        return None


def measure_batch(samples, noises, settings, repeats, **layout):
    jaxpd.simulate_batch(samples, noises, settings, **layout)  # warm-up: compiles every capacity it meets
    times, last = [], None
    for i in range(repeats):
        t0 = time.perf_counter()
        b = jaxpd.simulate_batch(samples, noises, settings, **layout)
        g = np.asarray(b.result.g)
        times.append(time.perf_counter() - t0)
        if last is not None:
            assert np.array_equal(g, np.asarray(last.result.g), equal_nan=True), "batch not repeatable"
        last = b
        print(
            f"  batch {b.layout} run {i + 1}/{repeats}: {times[-1]:.2f} s ({g.size / times[-1]:.2f} sims/s)", flush=True
        )
    r = last.result
    it = int(np.sum(np.asarray(r.dr_iterations)))
    med = float(np.median(times))
    return last, {
        "layout": last.layout,
        "workers": last.workers,
        "lanes": last.lanes,
        "n_sims": int(np.asarray(r.g).size),
        "times_s": times,
        "median_s": med,
        "sims_per_s": np.asarray(r.g).size / med,
        "dr_iterations_total": it,
        "us_per_iteration": 1e6 * med / it,
        "core_utilisation": last.core_utilisation,
        "lane_utilisation": last.lane_utilisation,
        "capacities": list(last.capacities),
        "non_converged": int(np.sum(np.asarray(r.status) != Status.CONVERGED)),
        "max_neighbours": int(np.max(np.asarray(r.max_neighbours))),
    }


def measure_serial(run, pairs, repeats, label):
    """``run(pair) -> (g, status, iterations)`` over ``pairs``, ``repeats`` passes; per pair the
    median over passes."""
    per = np.zeros((repeats, len(pairs)))
    g = np.zeros(len(pairs))
    its = np.zeros(len(pairs), dtype=np.int64)
    for rep in range(repeats):
        for i, pair in enumerate(pairs):
            t0 = time.perf_counter()
            g[i], _, its[i] = run(pair)
            per[rep, i] = time.perf_counter() - t0
        print(f"  {label} pass {rep + 1}/{repeats}: {per[rep].sum():.2f} s for {len(pairs)} sims", flush=True)
    total = float(np.sum(np.median(per, axis=0)))
    return {
        "n_sims": len(pairs),
        "repeats": repeats,
        "pass_s": per.sum(axis=1).tolist(),
        "total_s": total,
        "sims_per_s": len(pairs) / total,
        "dr_iterations_total": int(its.sum()),
        "us_per_iteration": 1e6 * total / max(int(its.sum()), 1),
        "g": g.tolist(),
    }


def bare_kernel(rings, capacity, widths, iterations, repeats):
    """μs per lane-iteration of the bare ADR kernel at each lane width (one relaxation problem:
    the lattice at δ = 1.08 with sizes 1 + 0.1 U(0, 1), ``iterations`` steps)."""
    mat = Settings().material
    y0 = jnp.asarray(hex_lattice(rings, mat.r0))
    n = y0.shape[0]
    size = jnp.asarray(1.0 + 0.1 * np.random.default_rng(0).uniform(size=n))
    alive = jnp.ones(n, bool)
    nb = measure_horizon(y0, jnp.ones(n), alive, 1.08, mat.r0, capacity)
    b = bonds(size, alive, nb, mat)
    lam = 0.25 * 1.5 * stiffness_bound(y0, force_density(y0, b, mat), b, mat)

    def one(y):
        def body(c):
            y, adr, L, _ = c
            y, adr = adr_step(y, L, adr, alive)
            L = force_density(y, b, mat).L
            return y, adr, L, residual(L, size, alive, mat)

        L = force_density(y, b, mat).L
        c = (y, adr_init(y, lam), L, residual(L, size, alive, mat))
        return jax.lax.while_loop(lambda c: c[1].it < iterations, body, c)[0]

    out = {}
    for w in widths:
        run = jax.jit(jax.vmap(one)) if w > 1 else jax.jit(one)
        arg = jnp.broadcast_to(y0, (w,) + y0.shape) if w > 1 else y0
        run(arg).block_until_ready()
        out[w] = 1e6 * float(np.median(timings(run, repeats, arg))) / (iterations * w)
    return out


def lean_overhead(pairs, b, params_of, noise_of, rings, repeats, capacity=12):
    """The loop of jitted ``simulate`` at a fixed ``capacity`` on the pairs that never need
    more (every relaxation iteration then runs at those slots), against the bare kernel at the
    same slots, the two timed in turn ``repeats`` times: μs per relaxation iteration of each and
    their ratio (the cost of everything that is not the ADR step: transitions, host calls)."""
    most = np.asarray(b.result.max_neighbours)
    fit = [rc for rc in pairs if most[rc] <= capacity - 2][:8]
    settings = Settings(rings=rings, capacity=capacity)
    for rc in fit:
        jaxpd.simulate(params_of(rc), noise_of(rc), settings)
    loop_us, bare_us = [], []
    for _ in range(repeats):
        t0, its = time.perf_counter(), 0
        for rc in fit:
            its += int(jaxpd.simulate(params_of(rc), noise_of(rc), settings).dr_iterations)
        loop_us.append(1e6 * (time.perf_counter() - t0) / its)
        bare_us.append(bare_kernel(rings, capacity, (1,), 20000, 1)[1])
    return {
        "capacity": capacity,
        "pairs": fit,
        "loop_us_per_iteration": loop_us,
        "bare_us_per_iteration": bare_us,
        "ratio": float(np.median(loop_us) / np.median(bare_us)),
    }


def agreement_with_before(samples, g, settings, rings):
    """Per (sample, seed): g of this code against the stored g of the code before the fast path."""
    if not BEFORE.exists():
        return None
    ref = json.loads(BEFORE.read_text())
    if ref["rings"] != rings or len(samples) != 6 * ref["N"]:
        return None
    rows = [r for r in ref["rows"] if r["seed"] < g.shape[0]]
    old = np.array([r["g"] for r in rows])
    new = np.array([g[r["seed"], r["sample"]] for r in rows])
    d = np.abs(new - old)
    big = [
        dict(seed=r["seed"], sample=r["sample"], params=r["params"], g_before=r["g"], g_now=float(x), abs_diff=float(e))
        for r, x, e in zip(rows, new, d)
        if e > 1e-4
    ]
    failed = [
        dict(seed=r["seed"], sample=r["sample"], params=r["params"], status_before=r["status"])
        for r, x in zip(rows, new)
        if not (np.isfinite(x) and np.isfinite(r["g"]))
    ]
    seeds = sorted({r["seed"] for r in rows})
    both = np.isfinite(new) & np.isfinite(old)
    seed_of = np.array([r["seed"] for r in rows])
    mean_diff = [float(np.mean(new[both & (seed_of == s)]) - np.mean(old[both & (seed_of == s)])) for s in seeds]
    return {
        "reference_commit": ref["commit"],
        "n": len(rows),
        "n_both_converged": int(both.sum()),
        "share_within_1e-4": float(np.mean(d[both] <= 1e-4)),
        "max_abs_diff": float(np.max(d[both])),
        "median_abs_diff": float(np.median(d[both])),
        "mean_g_diff_over_all": float(np.mean(new[both]) - np.mean(old[both])),
        "seed_mean_diff_per_seed": mean_diff,
        "larger_than_1e-4": big,
        "not_converged": failed,
    }


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--N", type=int, default=16, help="Saltelli base samples (C = 6 N)")
    p.add_argument("--R", type=int, default=4, help="seeds: the batch holds R × C simulations")
    p.add_argument("--rings", type=int, default=5, help="hexagonal rings (5: 91 cells)")
    p.add_argument("--loop", type=int, default=32, help="pairs for the loop of jaxpd.simulate")
    p.add_argument("--numpy", type=int, default=8, help="pairs (a subset of the loop's) for the NumPy baseline")
    p.add_argument("--repeats", type=int, default=3, help="timed repeats of every path")
    p.add_argument("--queue-jobs", type=int, default=0, help="also time the queue layout on this many jobs (0: no)")
    add_out(p, "batch_throughput.json")
    return p.parse_args(argv)


def main(argv=None):
    args = parse_args(argv)
    t_start = time.perf_counter()
    settings = Settings(rings=args.rings)
    n_cells = n_cells_for_rings(args.rings)
    samples = sobol.sample(args.N)
    seeds = list(range(args.R))
    noises = jaxpd.noises_for_seeds(seeds, n_cells, 0.5)
    quiet = {"load_average_before": load_average(), "cores_busy_before": _busy_cores()}
    print(
        f"batch throughput: {n_cells} cells, {settings.dtype}, tol {settings.tol}; {len(samples)} samples x "
        f"{args.R} seeds = {len(samples) * args.R} sims; jax {jax.__version__}; quiet check {quiet}",
        flush=True,
    )

    print("(a) simulate_batch, automatic layout", flush=True)
    b, batch = measure_batch(samples, noises, settings, args.repeats)
    g_batch = np.asarray(b.result.g)
    its = np.asarray(b.result.dr_iterations)

    # the subsets: spread evenly over the jobs ordered by their iterations
    pairs = [(r, c) for r in range(args.R) for c in range(len(samples))]
    by_cost = np.argsort([its[r, c] for r, c in pairs], kind="stable")
    pick = lambda order, n: [order[i] for i in np.unique(np.floor((np.arange(n) + 0.5) * len(order) / n).astype(int))]  # noqa: E731
    loop_pairs = [pairs[i] for i in pick(list(by_cost), min(args.loop, len(pairs)))]
    numpy_pairs = pick(loop_pairs, min(args.numpy, len(loop_pairs)))
    params_of = lambda rc: Params(*(float(v) for v in samples[rc[1], :3]))  # noqa: E731
    noise_of = lambda rc: Noise(noises.omega[rc[0]], noises.dying[rc[0]])  # noqa: E731

    def jax_one(rc):
        r = jaxpd.simulate(params_of(rc), noise_of(rc), settings)
        return float(r.g), int(r.status), int(r.dr_iterations)

    def numpy_one(rc):
        r = simulate_numpy(params_of(rc), noise_of(rc), settings)
        return r["g"], r["status"], r["dr_iterations"]

    print(f"(b) loop over jaxpd.simulate, {len(loop_pairs)} pairs", flush=True)
    for rc in loop_pairs:
        jax_one(rc)  # warm-up: every capacity these pairs meet
    loop = measure_serial(jax_one, loop_pairs, args.repeats, "loop")
    print(f"(c) NumPy baseline, {len(numpy_pairs)} pairs", flush=True)
    npy = measure_serial(numpy_one, numpy_pairs, args.repeats, "numpy")
    print("(b2) lean-loop overhead at fixed slots, interleaved with the bare kernel", flush=True)
    overhead = lean_overhead(loop_pairs, b, params_of, noise_of, args.rings, args.repeats)
    print("(d) bare kernel", flush=True)
    caps = sorted(set(batch["capacities"]))
    bare = {str(k): bare_kernel(args.rings, k, (1, 2, 4), 20000, args.repeats) for k in caps}
    queue = None
    if args.queue_jobs:
        print(f"(e) queue layout, {args.queue_jobs} jobs", flush=True)
        sub = samples[: -(-args.queue_jobs // args.R)]
        _, queue = measure_batch(sub, noises, settings, 1, layout="queue")

    # the loop's own per-iteration cost against the bare kernel: a job runs at the start
    # capacity and then at most at the one its most partners call for, so the floor lies
    # between the bare kernel at the smallest and at each job's last capacity
    start, n = min(caps), n_cells
    last = []
    for r, c in loop_pairs:
        k, most = start, int(np.asarray(b.result.max_neighbours)[r, c])
        while most > k:
            k = grown_capacity(k, most, n)
        last.append(k)
    weights = [its[r, c] for r, c in loop_pairs]
    floor_us = float(np.average([bare[str(k)][1] for k in last], weights=weights))
    floor_low_us = bare[str(start)][1]
    g_loop = np.array(loop["g"])
    g_np = np.array(npy["g"])
    agree = {
        "max_abs_dg_batch_vs_loop": float(np.nanmax(np.abs(g_loop - np.array([g_batch[r, c] for r, c in loop_pairs])))),
        "max_abs_dg_loop_vs_numpy": float(
            np.nanmax(np.abs(g_np - np.array([g_loop[loop_pairs.index(p)] for p in numpy_pairs])))
        ),
        "before_fast_path": agreement_with_before(samples, g_batch, settings, args.rings),
    }
    out = {
        "benchmark": "batch_throughput",
        "speedup_vs_numpy": batch["sims_per_s"] / npy["sims_per_s"],
        "speedup_vs_loop": batch["sims_per_s"] / loop["sims_per_s"],
        "loop_over_bare_kernel": overhead["ratio"],
        "lean_overhead": overhead,
        "loop_over_bare_kernel_at_last_capacities": loop["us_per_iteration"] / floor_us,
        "loop_over_bare_kernel_at_start_capacity": loop["us_per_iteration"] / floor_low_us,
        "paper_study_projected_h": PAPER_SIMS / batch["sims_per_s"] / 3600.0,
        "batch": batch,
        "loop": loop,
        "numpy": npy,
        "queue": queue,
        "bare_kernel_us_per_lane_iteration": bare,
        "bare_kernel_floor_for_loop_us": floor_us,
        "bare_kernel_at_start_capacity_us": floor_low_us,
        "agreement": agree,
        "quiet": quiet | {"load_average_after": load_average()},
        "dtype": settings.dtype,
        "settings": dataclasses.asdict(settings),
        "seeds": seeds,
        "scene": {"rings": args.rings, "n_cells": n_cells, "d": 0.5},
        "design": {"N": args.N, "C": len(samples), "R": args.R},
        "batch_size": len(samples) * args.R,
        "repeats": args.repeats,
        "loop_pairs": loop_pairs,
        "numpy_pairs": numpy_pairs,
        "wall_s_total": time.perf_counter() - t_start,
    }
    write_record(args.out, out, argv)
    print_table(json.loads(args.out.read_text()))
    return out


def print_table(o):
    """The docs' table of the record (as written), then what docs/speed.md says of it in prose."""
    b = o["batch"]
    print()
    print(
        f"{o['scene']['n_cells']} cells, {o['dtype']}, tol {o['settings']['tol']}, batch {o['batch_size']} sims; "
        f"{o['machine']['cpu_model']}, {o['machine']['cpus_usable']} cores; jax {o['jax_version']}; "
        f"medians of {o['repeats']}; quiet check {o['quiet']}"
    )
    print(tables.render("batch_throughput", o))
    print(
        f"bare kernel floor (one lane, the loop's slots): {o['bare_kernel_floor_for_loop_us']:.1f} μs/iteration "
        f"({o['bare_kernel_at_start_capacity_us']:.1f} at the start capacity)"
    )
    lo = o["lean_overhead"]
    print(
        f"lean loop at {lo['capacity']} fixed slots ({len(lo['pairs'])} pairs): "
        f"{np.median(lo['loop_us_per_iteration']):.2f} μs/iteration against the bare kernel's "
        f"{np.median(lo['bare_us_per_iteration']):.2f}: {lo['ratio']:.2f}×"
    )
    print(
        f"batch / loop {o['speedup_vs_loop']:.2f}×; loop / bare kernel at the loop's last slots "
        f"{o['loop_over_bare_kernel_at_last_capacities']:.2f}× "
        f"({o['loop_over_bare_kernel_at_start_capacity']:.2f}× against the start capacity); "
        f"core utilisation {b['core_utilisation']:.2f}; capacities {b['capacities']}; "
        f"paper study projected {o['paper_study_projected_h']:.2f} h"
    )
    print(
        "bare kernel μs per lane-iteration by slots and lane width:",
        {k: {w: round(v, 2) for w, v in d.items()} for k, d in o["bare_kernel_us_per_lane_iteration"].items()},
    )
    a = o["agreement"]
    print(
        f"max |dg| batch vs loop {a['max_abs_dg_batch_vs_loop']:.1e}, loop vs NumPy {a['max_abs_dg_loop_vs_numpy']:.1e}"
    )
    bf = a["before_fast_path"]
    if bf:
        print(
            f"against the code before the fast path ({bf['reference_commit'][:7]}, {bf['n']} sims): "
            f"{100 * bf['share_within_1e-4']:.0f}% within 1e-4, median |dg| {bf['median_abs_diff']:.1e}, "
            f"max {bf['max_abs_diff']:.2e}; seed means differ by {bf['seed_mean_diff_per_seed']}"
        )
        for x in bf["larger_than_1e-4"]:
            print(
                f"  seed {x['seed']} sample {x['sample']} {np.round(x['params'], 3).tolist()}: "
                f"{x['g_before']:.5f} -> {x['g_now']:.5f}"
            )


if __name__ == "__main__":
    main()
