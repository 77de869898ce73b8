"""Simulations per second of the batched study call against a Python loop and the NumPy baseline.

On one scene (``--rings``, default 5: 91 cells), one :class:`jaxpd.Settings` (the defaults:
float64, ``tol = 1e-7``, ``g_inc = -0.02``) and one Saltelli design (``jaxpd.sobol.sample(N)``:
Table 1's box, α ∈ [0.3, 1]; the dummy column is ignored) times ``R`` seeds (noise of seeds
``0 … R-1``, death fraction ``--d``), this measures

(a) ``batch``: the whole ``R × C`` design in one call, ``jaxpd.simulate_batch(samples, noises,
    settings, lanes=...)``;
(b) ``loop``:  a Python loop over ``jaxpd.simulate`` (one jitted simulation per call) on a
    subset of the same (sample, seed) pairs;
(c) ``numpy``: the serial NumPy baseline ``benchmarks/numpy_baseline.simulate_numpy`` on a
    smaller subset of the loop's pairs;

all in one process, one after the other, so that the ratios ``speedup_vs_numpy = (a)/(c)`` and
``speedup_vs_loop = (a)/(b)`` (in simulations per second) come from the same machine state.

Compilation is excluded from (a) and (b). jaxpd compiles once per (settings, lanes, number of
jobs) shape, so every batch shape is warmed up by a call of *exactly that shape* (same samples
array shape, same seeds, same lanes) whose parameters are the cheapest there are (α = 1,
β = 0: the packed lattice is at equilibrium, so every relaxation converges at once); its wall
time is reported as the compile time. Whether a timed call compiled anything is checked with
the jit cache of ``jaxpd.simulate._run_queue_jit`` (``compiles_during_timed``: 0 expected; a
rerun for neighbour overflow, which compiles a new shape, is reported too).

The subsets of (b) and (c) are spread evenly over the design ordered by the expected cost of a
job (its load steps, ``log α / log(1 + g_inc)``), so they are representative of the batch; the
mean relaxation iterations per simulation of each subset are reported beside the batch's, and
so are rates per relaxation iteration (work-normalised) next to the per-simulation rates.

Also reported: lane utilisation, while-loop iterations, relaxation iterations per simulation,
non-converged simulations, the projected wall time of the paper-size study (R = 70, C = 1500:
105,000 simulations) at the measured rate, a sweep over ``lanes`` (the best setting on this
machine), and the largest ``|Δg|`` between (a), (b) and (c) on common pairs.

Run ``python benchmarks/batch_throughput.py`` (at most ~10 minutes on 2 CPU cores) or
``--quick`` (~1 minute, 19 cells). Writes ``benchmarks/results/batch_throughput.json``.

The defaults (``--N 4 --R 1``: 24 simulations, lanes swept over 8, 16 and 24) are sized for a
2-core machine: one simulation of the 91-cell scene costs ~0.4–1 s of one core on average
(~9,000 relaxation iterations; α = 0.3 needs ~60 load steps), so a 192-simulation batch
(``--N 8 --R 4``) takes ~4 minutes per call here and its repeats and sweep would not fit in 10.
A small batch has a long tail (every lane starts at once and the longest job sets the wall
time), so its rate at many lanes is pessimistic for a 105,000-simulation study:
``paper_study_projected_s_if_fully_utilised`` is the same rate divided by the utilisation.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import importlib.metadata
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import jax  # noqa: E402

import jaxpd  # noqa: E402
from common import machine  # benchmarks/common.py (the script folder is on sys.path)
from jaxpd import Noise, Params, Settings, Status  # noqa: E402
from jaxpd import sobol  # noqa: E402
from jaxpd.io import write_json  # noqa: E402
from jaxpd.scene import n_cells_for_rings  # noqa: E402
from numpy_baseline import simulate_numpy  # noqa: E402

_simulate_module = importlib.import_module("jaxpd.simulate")  # the module (jaxpd.simulate is the function)

RESULTS = Path(__file__).resolve().parent / "results" / "batch_throughput.json"
PAPER_SIMS = 70 * 1500  # R = 70 seeds × C = 1500 Saltelli samples (paper, Table B.1)


# --------------------------------------------------------------------------- helpers


def _cache_size() -> int | None:
    """Compiled executables in the job queue's jit cache (None if this JAX hides it)."""
    try:
        return int(_simulate_module._run_queue_jit._cache_size())
    except Exception:  # pragma: no cover - private API
        return None


def _median(xs):
    return float(np.median(np.asarray(xs, dtype=float))) if len(xs) else float("nan")


def _status_counts(codes) -> dict:
    codes = np.asarray(codes).ravel()
    return {Status.of(c).name.lower(): int(np.sum(codes == c)) for c in np.unique(codes)}


def _max_abs_diff(a, b):
    """Largest |a − b| where both are finite (NaN if there is no such pair)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    both = np.isfinite(a) & np.isfinite(b)
    return float(np.max(np.abs(a[both] - b[both]))) if both.any() else float("nan")


def _git_state() -> dict:
    def run(*cmd):
        try:
            return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=10).stdout
        except Exception:
            return ""

    dirty = [line[3:] for line in run("git", "status", "--porcelain").splitlines() if len(line) > 3]
    return {"commit": run("git", "rev-parse", "HEAD").strip(), "uncommitted_paths": dirty}


def _loadavg():
    try:
        return list(os.getloadavg())
    except OSError:  # pragma: no cover
        return None


def _pick_subset(order_by_cost, n):
    """``n`` positions spread evenly over ``order_by_cost`` (mid-quantiles), distinct."""
    m = len(order_by_cost)
    n = max(0, min(n, m))
    if n == 0:
        return np.zeros(0, dtype=int)
    pos = np.unique(np.floor((np.arange(n) + 0.5) * m / n).astype(int))
    return np.asarray(order_by_cost)[pos]


# --------------------------------------------------------------------------- (a) the batch


def batch_call(samples, noises, settings, lanes):
    """One timed ``simulate_batch`` call, blocked until every result is on the host."""
    t0 = time.perf_counter()
    b = jaxpd.simulate_batch(samples, noises, settings, lanes=lanes)
    g = np.asarray(b.result.g)
    jax.block_until_ready(b.result)
    return time.perf_counter() - t0, b, g


def cheap_samples(samples):
    """The same array shape with the cheapest parameters of the box: α = 1, β = 0 (every
    relaxation converges at once, one death load step)."""
    s = np.array(samples, dtype=float, copy=True)
    s[:, 1] = 1.0
    s[:, 2] = 0.0
    return s


def measure_batch(samples, noises, settings, lanes, repeats, label=""):
    """Warm up (compile) with the exact batch shape, then ``repeats`` timed calls."""
    before = _cache_size()
    t_warm, warm, _ = batch_call(cheap_samples(samples), noises, settings, lanes)
    after_warm = _cache_size()
    times, results, gs = [], [], []
    compiles = 0
    for i in range(repeats):
        c0 = _cache_size()
        t, b, g = batch_call(samples, noises, settings, lanes)
        c1 = _cache_size()
        new = (c1 - c0) if (c0 is not None and c1 is not None) else None
        if new:
            compiles += new
        times.append(t)
        results.append(b)
        gs.append(g)
        print(f"  batch{label} lanes={b.lanes:>4}  run {i + 1}/{repeats}: {t:8.2f} s  "
              f"({g.size / t:7.3f} sims/s, utilisation {b.lane_utilisation:.3f})", flush=True)
    n = gs[0].size
    med = _median(times)
    deterministic = all(np.array_equal(gs[0], g, equal_nan=True) for g in gs[1:])
    return {
        "lanes": int(results[0].lanes),
        "n_sims": int(n),
        "compile_s": t_warm,
        "warmup_loop_iterations": np.asarray(warm.loop_iterations),
        "compiled_executables_in_warmup": (after_warm - before) if None not in (before, after_warm) else None,
        "compiles_during_timed": compiles if before is not None else None,
        "times_s": times,
        "median_s": med,
        "sims_per_s": n / med,
        "deterministic_across_repeats": bool(deterministic),
        "_last": results[-1],
        "_g": gs[-1],
    }


# --------------------------------------------------------------------------- (b), (c)


def measure_loop(pairs, params_of, noise_of, settings, repeats):
    """Python loop over ``jaxpd.simulate`` (warmed up first: a 1-job queue is its own shape)."""
    c0 = _cache_size()
    t0 = time.perf_counter()
    r = jaxpd.simulate(params_of(pairs[0]), noise_of(pairs[0]), settings)
    jax.block_until_ready(r)
    compile_s = time.perf_counter() - t0  # includes one simulation
    first_run_s = None
    c1 = _cache_size()
    per = np.zeros((repeats, len(pairs)))
    out = {"g": np.zeros(len(pairs)), "status": np.zeros(len(pairs), int), "dr_iterations": np.zeros(len(pairs), int)}
    for rep in range(repeats):
        for i, pair in enumerate(pairs):
            t = time.perf_counter()
            r = jaxpd.simulate(params_of(pair), noise_of(pair), settings)
            g = float(r.g)
            jax.block_until_ready(r)
            per[rep, i] = time.perf_counter() - t
            if rep == 0:
                out["g"][i], out["status"][i], out["dr_iterations"][i] = g, int(r.status), int(r.dr_iterations)
        if rep == 0:
            first_run_s = per[0, 0]
        print(f"  loop  pass {rep + 1}/{repeats}: {per[rep].sum():8.2f} s for {len(pairs)} sims", flush=True)
    c2 = _cache_size()
    per_sim = np.median(per, axis=0)  # median over passes, per pair
    return {
        "n_sims": len(pairs), "repeats": repeats,
        # the first call compiles the 1-job shape (and runs that simulation once)
        "compile_s": compile_s - (first_run_s or 0.0), "first_call_s": compile_s,
        "compiled_executables_in_warmup": (c1 - c0) if None not in (c0, c1) else None,
        "compiles_during_timed": (c2 - c1) if None not in (c1, c2) else None,
        "per_sim_s": per, "per_sim_median_over_repeats_s": per_sim,
        "per_sim_s_median": float(np.median(per_sim)),
        "total_s": float(per_sim.sum()), "sims_per_s": len(pairs) / float(per_sim.sum()),
        **out,
    }


def measure_numpy(pairs, params_of, noise_of, settings, repeats):
    per = np.zeros((repeats, len(pairs)))
    out = {"g": np.zeros(len(pairs)), "status": [], "dr_iterations": np.zeros(len(pairs), int)}
    for rep in range(repeats):
        for i, pair in enumerate(pairs):
            t = time.perf_counter()
            r = simulate_numpy(params_of(pair), noise_of(pair), settings)
            per[rep, i] = time.perf_counter() - t
            if rep == 0:
                out["g"][i], out["dr_iterations"][i] = r["g"], r["dr_iterations"]
                out["status"].append(r["status"])
        print(f"  numpy pass {rep + 1}/{repeats}: {per[rep].sum():8.2f} s for {len(pairs)} sims", flush=True)
    per_sim = np.median(per, axis=0)
    return {
        "n_sims": len(pairs), "repeats": repeats, "per_sim_s": per,
        "per_sim_median_over_repeats_s": per_sim, "per_sim_s_median": float(np.median(per_sim)),
        "total_s": float(per_sim.sum()), "sims_per_s": len(pairs) / float(per_sim.sum()), **out,
    }


# --------------------------------------------------------------------------- main


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--N", type=int, default=4, help="Saltelli base samples (power of two): C = 6 N samples")
    p.add_argument("--R", type=int, default=1, help="seeds: the batch holds R × C simulations")
    p.add_argument("--d", type=float, default=0.5, help="fraction of dying cells (paper: 0.5)")
    p.add_argument("--sample-seed", type=int, default=0, help="scrambling seed of the Sobol sequence")
    p.add_argument("--rings", type=int, default=5, help="hexagonal rings of the scene (5: 91 cells)")
    p.add_argument("--lanes", type=int, default=None,
                   help="worker lanes of the measured batch (default: jaxpd's, min(jobs, 128))")
    p.add_argument("--sweep-lanes", type=str, default="8,16,32,64,128",
                   help="comma-separated lanes to sweep ('' for none); values above the number of "
                        "jobs are clamped by jaxpd and measured once")
    p.add_argument("--sweep-repeats", type=int, default=1, help="timed calls per swept lanes value")
    p.add_argument("--loop", type=int, default=16, help="(sample, seed) pairs for the jaxpd.simulate loop")
    p.add_argument("--numpy", type=int, default=6, help="pairs (a subset of the loop's) for the NumPy baseline")
    p.add_argument("--repeats", type=int, default=3, help="timed repetitions of the batch and of the loop")
    p.add_argument("--numpy-repeats", type=int, default=1, help="passes of the NumPy baseline over its pairs")
    p.add_argument("--quick", action="store_true",
                   help="a ~1-minute smoke run: rings 2, N 2, R 2, loop 6, numpy 3, repeats 2, lanes 4,8,24")
    p.add_argument("--out", type=Path, default=RESULTS, help="JSON output file")
    args = p.parse_args(argv)
    if args.quick:
        args.rings, args.N, args.R, args.loop, args.numpy = 2, 2, 2, 6, 3
        args.repeats, args.numpy_repeats, args.sweep_lanes = 2, 1, "4,8,24"
    if args.repeats < 1 or args.numpy_repeats < 1 or args.sweep_repeats < 1:
        p.error("repeats must be >= 1")
    if args.loop < 1 or args.numpy < 1:
        p.error("--loop and --numpy need at least one pair each")
    return args


def main(argv=None):
    args = parse_args(argv)
    t_start = time.perf_counter()
    load_start = _loadavg()
    settings = Settings(rings=args.rings)
    n_cells = n_cells_for_rings(args.rings)
    samples = sobol.sample(args.N, seed=args.sample_seed)  # (C, 4), dummy column ignored
    C, R = samples.shape[0], args.R
    seeds = list(range(R))
    noises = jaxpd.noises_for_seeds(seeds, n_cells, args.d)
    J = R * C
    print(f"batch throughput: rings={args.rings} ({n_cells} cells), {settings.dtype}, tol={settings.tol}, "
          f"g_inc={settings.g_inc}, d={args.d}; design N={args.N} -> C={C} samples x R={R} seeds = {J} sims",
          flush=True)
    print(f"jax {jax.__version__} on {jax.devices()[0].platform}, {os.cpu_count()} CPUs, "
          f"load average at start {load_start}", flush=True)

    # pairs (r, c), ordered by the expected cost of the job (load steps ~ log α / log(1 + g_inc))
    pairs = [(r, c) for r in range(R) for c in range(C)]
    cost = np.array([np.log(samples[c, 1]) / np.log1p(settings.g_inc) for r, c in pairs])
    by_cost = np.argsort(cost, kind="stable")
    loop_idx = _pick_subset(by_cost, args.loop)
    loop_idx = loop_idx[np.argsort(cost[loop_idx], kind="stable")]
    numpy_idx = loop_idx[_pick_subset(np.arange(len(loop_idx)), args.numpy)]
    loop_pairs = [pairs[i] for i in loop_idx]
    numpy_pairs = [pairs[i] for i in numpy_idx]

    def params_of(pair):
        c = pair[1]
        return Params(float(samples[c, 0]), float(samples[c, 1]), float(samples[c, 2]))

    def noise_of(pair):
        r = pair[0]
        return Noise(noises.omega[r], noises.dying[r])

    # (a) the batch at --lanes
    print("(a) simulate_batch", flush=True)
    main_batch = measure_batch(samples, noises, settings, args.lanes, args.repeats)
    b = main_batch.pop("_last")
    g_batch = main_batch.pop("_g")  # (R, C)
    res = b.result
    dr = np.asarray(res.dr_iterations)
    status = np.asarray(res.status)
    main_batch.update({
        "lane_utilisation": float(b.lane_utilisation),
        "loop_iterations": np.asarray(b.loop_iterations),
        "overflow_reruns": int(len(np.asarray(b.loop_iterations)) - 1),
        "dr_iterations_mean": float(dr.mean()), "dr_iterations_total": int(dr.sum()),
        "load_steps_mean": float(np.asarray(res.load_steps).mean()),
        "relaxations_mean": float(np.asarray(res.relaxations).mean()),
        "non_converged": int(np.sum(status != Status.CONVERGED)),
        "status_counts": _status_counts(status),
        "iterations_per_s": float(dr.sum()) / main_batch["median_s"],
        "max_neighbours": int(np.asarray(res.max_neighbours).max()),
    })

    # (b) loop over jaxpd.simulate
    print(f"(b) loop over jaxpd.simulate, {len(loop_pairs)} pairs", flush=True)
    loop = measure_loop(loop_pairs, params_of, noise_of, settings, args.repeats)
    loop["pairs"] = loop_pairs
    loop["dr_iterations_mean"] = float(np.mean(loop["dr_iterations"]))
    loop["iterations_per_s"] = float(np.sum(loop["dr_iterations"])) / loop["total_s"]
    loop["non_converged"] = int(np.sum(loop["status"] != Status.CONVERGED))

    # (c) the NumPy baseline
    print(f"(c) NumPy baseline, {len(numpy_pairs)} pairs", flush=True)
    npy = measure_numpy(numpy_pairs, params_of, noise_of, settings, args.numpy_repeats)
    npy["pairs"] = numpy_pairs
    npy["dr_iterations_mean"] = float(np.mean(npy["dr_iterations"]))
    npy["iterations_per_s"] = float(np.sum(npy["dr_iterations"])) / npy["total_s"]
    npy["non_converged"] = int(sum(s != "converged" for s in npy["status"]))

    # sweep over lanes (the measured batch's lanes reuse its numbers)
    sweep = []
    wanted = [int(x) for x in args.sweep_lanes.split(",") if x.strip()]
    effective = {}
    for lanes in wanted:
        effective.setdefault(min(lanes, J), []).append(lanes)
    if effective:
        print(f"lanes sweep: {sorted(effective)} (requested {wanted}; jaxpd clamps lanes to the {J} jobs)",
              flush=True)
    for width in sorted(effective):
        if width == main_batch["lanes"]:
            m = dict(main_batch, reused_main_measurement=True)
            util, loops = main_batch["lane_utilisation"], main_batch["loop_iterations"]
        else:
            m = measure_batch(samples, noises, settings, width, args.sweep_repeats, label=" (sweep)")
            last = m.pop("_last")
            m.pop("_g")
            util, loops = float(last.lane_utilisation), np.asarray(last.loop_iterations)
            m["reused_main_measurement"] = False
        sweep.append({
            "lanes": width, "requested": effective[width], "sims_per_s": m["sims_per_s"],
            "median_s": m["median_s"], "times_s": m["times_s"], "compile_s": m["compile_s"],
            "lane_utilisation": util, "loop_iterations": loops,
            # wall time per executed lane-iteration (lanes × loop iterations; reruns counted at full width)
            "us_per_lane_iteration": 1e6 * m["median_s"] / max(width * int(np.sum(loops)), 1),
            "compiles_during_timed": m.get("compiles_during_timed"),
            "reused_main_measurement": m["reused_main_measurement"],
        })
    best = max(sweep, key=lambda s: s["sims_per_s"]) if sweep else None

    # agreement of g on common pairs
    g_a_loop = np.array([g_batch[r, c] for r, c in loop_pairs])
    g_a_np = np.array([g_batch[r, c] for r, c in numpy_pairs])
    pos = {p: i for i, p in enumerate(loop_pairs)}
    g_b_np = np.array([loop["g"][pos[p]] for p in numpy_pairs])
    st_a_loop = np.array([status[r, c] for r, c in loop_pairs])
    st_a_np = np.array([Status.of(status[r, c]).name.lower() for r, c in numpy_pairs])
    dr_a_np = np.array([dr[r, c] for r, c in numpy_pairs])
    agreement = {
        "max_abs_dg_batch_vs_loop": _max_abs_diff(g_a_loop, loop["g"]),
        "max_abs_dg_batch_vs_numpy": _max_abs_diff(g_a_np, npy["g"]),
        "max_abs_dg_loop_vs_numpy": _max_abs_diff(g_b_np, npy["g"]),
        "n_pairs_loop": len(loop_pairs), "n_pairs_numpy": len(numpy_pairs),
        "status_mismatch_batch_vs_loop": int(np.sum(st_a_loop != loop["status"])),
        "status_mismatch_batch_vs_numpy": int(np.sum(st_a_np != np.array(npy["status"]))),
        "dr_iterations_numpy_over_jaxpd": float(np.sum(npy["dr_iterations"]) / max(np.sum(dr_a_np), 1)),
        "g_batch_on_loop_pairs": g_a_loop, "g_loop": loop["g"], "g_numpy": npy["g"],
    }

    sps = {"batch": main_batch["sims_per_s"], "loop": loop["sims_per_s"], "numpy": npy["sims_per_s"]}
    speedup_vs_numpy = sps["batch"] / sps["numpy"]
    speedup_vs_loop = sps["batch"] / sps["loop"]
    ips = {"batch": main_batch["iterations_per_s"], "loop": loop["iterations_per_s"],
           "numpy": npy["iterations_per_s"]}
    projected = PAPER_SIMS / sps["batch"]
    projected_best = PAPER_SIMS / best["sims_per_s"] if best else None
    projected_full_util = PAPER_SIMS / (sps["batch"] / max(main_batch["lane_utilisation"], 1e-12))
    elapsed = time.perf_counter() - t_start
    load_end = _loadavg()

    out = {
        "benchmark": "batch_throughput",
        "quick": bool(args.quick),
        "speedup_vs_numpy": speedup_vs_numpy,
        "speedup_vs_loop": speedup_vs_loop,
        "lane_utilisation": main_batch["lane_utilisation"],
        "paper_study_projected_s": projected,
        "paper_study_projected_h": projected / 3600.0,
        "paper_study_sims": PAPER_SIMS,
        "paper_study_projected_s_at_best_lanes": projected_best,
        "paper_study_projected_s_if_fully_utilised": projected_full_util,
        "sims_per_s": sps,
        "relaxation_iterations_per_s": ips,
        "speedup_per_iteration": {"vs_numpy": ips["batch"] / ips["numpy"], "vs_loop": ips["batch"] / ips["loop"]},
        "best_lanes": best["lanes"] if best else None,
        "best_lanes_sims_per_s": best["sims_per_s"] if best else None,
        "speedup_vs_numpy_at_best_lanes": best["sims_per_s"] / sps["numpy"] if best else None,
        "speedup_vs_loop_at_best_lanes": best["sims_per_s"] / sps["loop"] if best else None,
        "machine": machine(),
        "load_average_start_end": [load_start, load_end],
        "other_processes_may_run": True,
        "jax_version": jax.__version__,
        "jaxlib_version": importlib.metadata.version("jaxlib"),
        "jaxpd_version": jaxpd.__version__,
        "git": _git_state(),
        "dtype": settings.dtype,
        "scene": {"rings": args.rings, "n_cells": n_cells, "d": args.d},
        "settings": dataclasses.asdict(settings),
        "design": {"N": args.N, "C": C, "R": R, "seeds": seeds, "sample_seed": args.sample_seed},
        "batch_size": J,
        "lanes": main_batch["lanes"],
        "lanes_requested": args.lanes,
        "repeats": args.repeats,
        "numpy_repeats": args.numpy_repeats,
        "sweep_repeats": args.sweep_repeats,
        "compile_s": {"batch": main_batch["compile_s"], "loop": loop["compile_s"]},
        "batch": main_batch,
        "loop": loop,
        "numpy": npy,
        "lanes_sweep": sweep,
        "agreement": agreement,
        "wall_s_total": elapsed,
        "warmup_note": ("each batch shape is compiled by a warm-up call of the same shape with "
                        "α = 1, β = 0 (immediate convergence); compile_s is that call's wall time"),
    }
    path = write_json(args.out, out)
    print_table(out)
    print(f"wrote {path} ({elapsed:.0f} s in all)")
    return out


def print_table(o):
    b, lp, npy, ag = o["batch"], o["loop"], o["numpy"], o["agreement"]
    sc = o["scene"]
    print()
    print(f"scene rings={sc['rings']} ({sc['n_cells']} cells), {o['dtype']}, tol={o['settings']['tol']}, "
          f"g_inc={o['settings']['g_inc']}, d={sc['d']}; batch {o['batch_size']} sims "
          f"(C={o['design']['C']} x R={o['design']['R']}), lanes={o['lanes']}, repeats={o['repeats']}")
    print(f"machine: {o['machine']['cpu_model'] or o['machine']['processor']}, {o['machine']['cpu_count']} CPUs; "
          f"load average start/end {o['load_average_start_end']} (other processes may have been running)")
    head = f"{'method':<26}{'sims':>6}{'sims/s':>10}{'s/sim (med)':>13}{'iters/sim':>11}{'iters/s':>11}{'compile s':>11}"
    print(head)
    print("-" * len(head))
    rows = [
        ("(a) simulate_batch", b["n_sims"], b["sims_per_s"], b["median_s"] / b["n_sims"], b["dr_iterations_mean"],
         b["iterations_per_s"], b["compile_s"]),
        ("(b) loop jaxpd.simulate", lp["n_sims"], lp["sims_per_s"], lp["per_sim_s_median"], lp["dr_iterations_mean"],
         lp["iterations_per_s"], lp["compile_s"]),
        ("(c) NumPy baseline", npy["n_sims"], npy["sims_per_s"], npy["per_sim_s_median"], npy["dr_iterations_mean"],
         npy["iterations_per_s"], float("nan")),
    ]
    for name, n, s, per, it, ips, comp in rows:
        comp_txt = f"{comp:11.2f}" if np.isfinite(comp) else f"{'-':>11}"
        print(f"{name:<26}{n:>6}{s:>10.3f}{per:>13.3f}{it:>11.0f}{ips:>11.0f}{comp_txt}")
    print("(a) s/sim is batch wall time / sims (median over repeats); (b), (c): median per-simulation time")
    print(f"batch times {['%.2f' % t for t in b['times_s']]} s; lane utilisation {b['lane_utilisation']:.3f}; "
          f"loop iterations {list(np.asarray(b['loop_iterations']).tolist())}; non-converged {b['non_converged']} "
          f"{b['status_counts']}; compiles during timed calls {b['compiles_during_timed']}")
    print(f"speedup vs numpy {o['speedup_vs_numpy']:.2f}x, vs loop {o['speedup_vs_loop']:.2f}x "
          f"(per relaxation iteration: {o['speedup_per_iteration']['vs_numpy']:.2f}x, "
          f"{o['speedup_per_iteration']['vs_loop']:.2f}x)")
    print(f"paper study (105,000 sims) projected: {o['paper_study_projected_s']:.0f} s = "
          f"{o['paper_study_projected_h']:.2f} h at lanes={o['lanes']}"
          + (f"; {o['paper_study_projected_s_at_best_lanes']:.0f} s at the best lanes={o['best_lanes']}"
             if o["best_lanes"] is not None else "")
          + f"; {o['paper_study_projected_s_if_fully_utilised']:.0f} s if every lane were busy")
    if o["lanes_sweep"]:
        print(f"{'lanes':>8}{'sims/s':>10}{'median s':>10}{'utilisation':>13}{'loop iters':>12}"
              f"{'us/lane-it':>12}{'compile s':>11}")
        for s in o["lanes_sweep"]:
            mark = "  <- best" if s["lanes"] == o["best_lanes"] else ""
            reuse = " (=a)" if s["reused_main_measurement"] else ""
            print(f"{s['lanes']:>8}{s['sims_per_s']:>10.3f}{s['median_s']:>10.2f}{s['lane_utilisation']:>13.3f}"
                  f"{int(np.sum(s['loop_iterations'])):>12}{s['us_per_lane_iteration']:>12.1f}"
                  f"{s['compile_s']:>11.2f}{reuse}{mark}")
    print(f"max |dg|: batch vs loop {ag['max_abs_dg_batch_vs_loop']:.2e} ({ag['n_pairs_loop']} pairs), "
          f"batch vs numpy {ag['max_abs_dg_batch_vs_numpy']:.2e}, loop vs numpy {ag['max_abs_dg_loop_vs_numpy']:.2e} "
          f"({ag['n_pairs_numpy']} pairs); status mismatches {ag['status_mismatch_batch_vs_loop']}/"
          f"{ag['status_mismatch_batch_vs_numpy']}; numpy/jaxpd relaxation iterations "
          f"{ag['dr_iterations_numpy_over_jaxpd']:.3f}")


if __name__ == "__main__":
    main()
