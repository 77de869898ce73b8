"""Speed against error of the relaxation settings, and the model's sensitivity to ``g_inc``.

Part 1 (``speed_vs_error.json``, ``speed_vs_error.png``): on a fixed set of parameter points
spanning Table 1 (δ ∈ [1.01, 1.15], α ∈ [0.3, 1], β ∈ [0, 1]) times a fixed set of seeds
(noise of seeds ``0 … R-1``, death fraction ``--d``), one batched call
(:func:`jaxpd.simulate_batch`) per setting ``(tol, dtype)`` at one ``g_inc``; its wall time
(compile excluded: every batch shape is first run once, with the cheapest parameters of the
box, α = 1, β = 0, on *exactly the same* shape and settings) and the error ``|g − g_ref|``
against a reference at the same ``g_inc`` (float64, ``--ref-tol``, default 1e-8). The
reference's own convergence is shown by tightening it further (``--check-tol``, default 1e-9,
same points and seeds): ``reference.max_abs_change`` is ``max |g_ref(1e-8) − g_ref(1e-9)|``.

Per seed, ``g`` is path dependent and the diluted network multistable (docs/model.md, "Tolerance": a
discrete bond event moves one seed by ~1e-3 while its neighbours in tol agree to 1e-5), so
the per-seed error is reported by its median and its worst, next to the error of the seed
mean at each point (``seed_mean_max_error``: the worst point). A run that did not converge
(``Status.MAX_ITERATIONS`` and the like — float32 cannot reach the tightest tolerances) has
no ``g``: it is counted in ``n_failed`` and left out of every error and mean (seed means are
then taken over the seeds that converged in both the setting and the reference, paired).

Part 2 (``g_inc_sensitivity.json``): the shrink increment ``g_inc`` is part of the model, not
a solver parameter; with paired seeds (the same noise at every ``g_inc``) the seed-mean ``g``
at a few points for each ``g_inc``, its paired difference against the default (−0.02) with the
standard error of that difference (``std(d_r) / sqrt(n)``), and what each costs (seconds of the
batched call, relaxation iterations, load steps).

Timing caveat: the seconds are wall time on whatever machine runs this (recorded, with the
load average before and after); on a shared machine compare them within one run, and use
``relaxation_iterations`` (machine independent) and ``cpu_seconds`` as the cost beside them.

Both JSON files and the figure go to the folder ``--out`` (default ``benchmarks/results``); each
part prints its table in docs/accuracy.md (:mod:`tables`). Run ``python -m benchmarks.speed_vs_error`` or
``--quick`` (a smoke run: rings = 2, tol 1e-6 only, ~2 minutes on 2 shared cores, of which ~1.5
minutes compile). The defaults (part 1: rings = 3,
37 cells, 5 points × 6 seeds, 4 lanes, 8 settings + reference + check; part 2: the same scene,
2 points × 15 seeds, 4 values of ``g_inc``) took 6.7 minutes on 2 cores shared at load 5–6 and
are sized to stay under ~12 minutes at twice that load; every setting compiles once (~10–35 s,
``tol``, ``dtype`` and ``g_inc`` are static). ``--rings 5`` (91 cells) is the production scene
but costs ~5× more per simulation (about 30 minutes for part 1 on such a machine). Resolving
differences of 0.01 in the seed mean in part 2 (standard error 0.005) takes more seeds than
that budget: the table reports how many (``n_se.005``), pass ``--sens-seeds`` accordingly.
"""

from __future__ import annotations

if __name__ == "__main__" and not __package__:  # run as a file: its imports name the package
    raise SystemExit("run it from the repository root as: python -m benchmarks.speed_vs_error")

import argparse
import dataclasses
import time
from pathlib import Path

import jax
import numpy as np

import jaxpd
from benchmarks import tables
from benchmarks.common import RESULTS, code, load_average, write_record
from jaxpd import Settings, Status
from jaxpd.io import save_figure
from jaxpd.model.packing import n_cells_for_rings
from jaxpd.model.status import status_counts
from jaxpd.studies.seeds import masked_moments, seed_stats, standard_error

# Table 1's box: the centre, the hard corner (strong shrinkage, long horizon, wide sizes), and
# points towards the other faces and corners.
DEFAULT_POINTS = [(1.08, 0.5, 0.5), (1.15, 0.3, 1.0), (1.01, 0.4, 0.25), (1.04, 0.75, 1.0), (1.12, 0.9, 0.0)]
DEFAULT_SENS_POINTS = [(1.08, 0.5, 0.5), (1.15, 0.3, 1.0)]
DEFAULT_G_INC = -0.02


# --------------------------------------------------------------------------- helpers


def _cheap(samples):
    """The same shape with the cheapest parameters of the box (α = 1, β = 0: the packed lattice
    is at equilibrium, every relaxation converges at once), to compile a batch shape."""
    s = np.array(samples, dtype=float, copy=True)
    s[:, 1] = 1.0
    s[:, 2] = 0.0
    return s


def _call(samples, noises, settings, lanes):
    t0, c0 = time.perf_counter(), time.process_time()
    b = jaxpd.simulate_batch(samples, noises, settings, lanes=lanes)
    jax.block_until_ready(b.result)
    g = np.asarray(b.result.g, dtype=np.float64)
    return time.perf_counter() - t0, time.process_time() - c0, b, g


def run_setting(samples, noises, settings: Settings, lanes, label: str) -> dict:
    """Compile (warm-up on the same shape), then one timed batched call."""
    t_warm, _, _, _ = _call(_cheap(samples), noises, settings, lanes)
    seconds, cpu, b, g = _call(samples, noises, settings, lanes)
    r = b.result
    status = np.asarray(r.status)
    out = {
        "g": g,  # (R seeds, C points)
        "status": status,
        "seconds": seconds,
        "cpu_seconds": cpu,
        "compile_s": t_warm,
        "relaxation_iterations": int(np.sum(np.asarray(r.dr_iterations))),
        "relaxation_iterations_per_point": np.sum(np.asarray(r.dr_iterations), axis=0),
        "lane_iterations_per_point": np.sum(np.asarray(r.lane_iterations), axis=0),
        "load_steps_mean_per_point": np.mean(np.asarray(r.load_steps), axis=0),
        "loop_iterations": np.asarray(b.loop_iterations),
        "lanes": int(b.lanes),
        "lane_utilisation": float(b.lane_utilisation),
        "n_sims": int(g.size),
        "n_failed": int(np.sum(status != Status.CONVERGED)),
        "status_counts": status_counts(status, include_converged=True),
    }
    print(
        f"  {label:<34} {seconds:8.2f} s  (compile {t_warm:6.1f} s, cpu {cpu:7.1f} s, "
        f"{out['relaxation_iterations']:>9} it, util {out['lane_utilisation']:.2f}, "
        f"failed {out['n_failed']}/{out['n_sims']})",
        flush=True,
    )
    return out


def compare(g, ref) -> dict:
    """Per-seed and seed-mean errors of ``g`` against ``ref`` (both (R, C)), over the
    (seed, point) pairs where both are defined (paired seed means per point)."""
    g, ref = np.asarray(g, float), np.asarray(ref, float)
    ok = np.isfinite(g) & np.isfinite(ref)
    err = np.abs(g - ref)
    e = err[ok]
    per_point, n_paired = [], []
    for c in range(g.shape[1]):
        m = ok[:, c]
        n_paired.append(int(m.sum()))
        per_point.append(float(abs(np.mean(g[m, c]) - np.mean(ref[m, c]))) if m.any() else float("nan"))
    per_point = np.asarray(per_point)
    worst = None
    if e.size:
        r, c = np.unravel_index(np.argmax(np.where(ok, err, -1.0)), err.shape)
        worst = {"seed_index": int(r), "point_index": int(c), "g": float(g[r, c]), "g_ref": float(ref[r, c])}
    fin = np.isfinite(per_point)
    return {
        "max_abs_error": float(e.max()) if e.size else float("nan"),
        "mean_abs_error": float(e.mean()) if e.size else float("nan"),
        "median_abs_error": float(np.median(e)) if e.size else float("nan"),
        "seed_mean_max_error": float(per_point[fin].max()) if fin.any() else float("nan"),
        "seed_mean_error_per_point": per_point,
        "n_paired_per_point": n_paired,
        "n_compared": int(e.size),
        "n_errors_above_1e-3": int(np.sum(e > 1e-3)),
        "n_errors_above_1e-4": int(np.sum(e > 1e-4)),
        "worst": worst,
    }


def _floats(text):
    return [float(x) for x in text.split(",") if x.strip()]


def _points(text):
    if not text:
        return None
    pts = [tuple(float(v) for v in p.split(",")) for p in text.split(";") if p.strip()]
    for p in pts:
        if len(p) != 3:
            raise SystemExit(f"a point is delta,alpha,beta; got {p}")
    return pts


def _fmt(x, spec=".2e"):
    return "    n/a" if x is None or not np.isfinite(x) else format(x, spec)


# --------------------------------------------------------------------------- part 1


def part1(args) -> dict:
    points = np.asarray(args.points, float)
    seeds = list(range(args.seeds))
    n_cells = n_cells_for_rings(args.rings)
    noises = jaxpd.noises_for_seeds(seeds, n_cells, args.d)
    base = Settings(rings=args.rings, g_inc=args.g_inc)
    print(
        f"part 1: {len(points)} points x {len(seeds)} seeds = {len(points) * len(seeds)} sims per setting, "
        f"rings={args.rings} ({n_cells} cells), d={args.d}, g_inc={args.g_inc}, lanes={args.lanes or 'jaxpd default'}",
        flush=True,
    )

    runs = {}
    ref = run_setting(
        points,
        noises,
        dataclasses.replace(base, tol=args.ref_tol),
        args.lanes,
        f"reference float64 tol={args.ref_tol:g}",
    )
    check = run_setting(
        points,
        noises,
        dataclasses.replace(base, tol=args.check_tol),
        args.lanes,
        f"check     float64 tol={args.check_tol:g}",
    )
    for dtype in args.dtypes:
        for tol in args.tols:
            s = dataclasses.replace(base, tol=tol, dtype=dtype)
            runs[(tol, dtype)] = run_setting(points, noises, s, args.lanes, f"{dtype} tol={tol:g}")

    ref_change = compare(check["g"], ref["g"])
    records = []
    for (tol, dtype), run in runs.items():
        cmp = compare(run["g"], ref["g"])
        records.append(
            {
                "g_inc": args.g_inc,
                "tol": tol,
                "dtype": dtype,
                "solver": "adr",
                "seconds": run["seconds"],
                "max_abs_error": cmp["max_abs_error"],
                "mean_abs_error": cmp["mean_abs_error"],
                "median_abs_error": cmp["median_abs_error"],
                "seed_mean_max_error": cmp["seed_mean_max_error"],
                "n_failed": run["n_failed"],
                "n_sims": run["n_sims"],
                "status_counts": run["status_counts"],
                "cpu_seconds": run["cpu_seconds"],
                "compile_s": run["compile_s"],
                "relaxation_iterations": run["relaxation_iterations"],
                "lanes": run["lanes"],
                "lane_utilisation": run["lane_utilisation"],
                "loop_iterations": run["loop_iterations"],
                "seed_mean_error_per_point": cmp["seed_mean_error_per_point"],
                "n_paired_per_point": cmp["n_paired_per_point"],
                "n_compared": cmp["n_compared"],
                "n_errors_above_1e-3": cmp["n_errors_above_1e-3"],
                "n_errors_above_1e-4": cmp["n_errors_above_1e-4"],
                "worst": cmp["worst"],
                "g": run["g"],
                "status": run["status"],
            }
        )

    ref_stats = [seed_stats(ref["g"][:, c], ref["status"][:, c]) for c in range(len(points))]  # per point
    seed_means_ref = [float(st[0]) for st in ref_stats]
    reference = {
        "tol": args.ref_tol,
        "dtype": "float64",
        "check_tol": args.check_tol,
        "seconds": ref["seconds"],
        "cpu_seconds": ref["cpu_seconds"],
        "relaxation_iterations": ref["relaxation_iterations"],
        "check_seconds": check["seconds"],
        "check_relaxation_iterations": check["relaxation_iterations"],
        "n_failed": ref["n_failed"],
        "status_counts": ref["status_counts"],
        "check_n_failed": check["n_failed"],
        "check_status_counts": check["status_counts"],
        "max_abs_change": ref_change["max_abs_error"],
        "median_abs_change": ref_change["median_abs_error"],
        "seed_mean_max_change": ref_change["seed_mean_max_error"],
        "seed_mean_change_per_point": ref_change["seed_mean_error_per_point"],
        "n_changes_above_1e-4": ref_change["n_errors_above_1e-4"],
        "worst_change": ref_change["worst"],
        "seed_mean_g_per_point": seed_means_ref,
        "seed_std_g_per_point": [float(st[1]) for st in ref_stats],
        "g": ref["g"],
        "status": ref["status"],
        "check_g": check["g"],
        "check_status": check["status"],
    }

    # ---- table
    print()
    print(
        f"reference float64 tol={args.ref_tol:g}: {ref['seconds']:.1f} s, failed {ref['n_failed']}/{ref['n_sims']}; "
        f"against tol={args.check_tol:g} ({check['seconds']:.1f} s, failed {check['n_failed']}): "
        f"per seed max {_fmt(ref_change['max_abs_error'])}, median {_fmt(ref_change['median_abs_error'])}, "
        f"seed mean max {_fmt(ref_change['seed_mean_max_error'])}"
    )
    head = (
        f"{'dtype':<8} {'tol':>7} {'seconds':>8} {'cpu_s':>7} {'iters':>9} {'median':>9} {'mean':>9} "
        f"{'worst':>9} {'seedmean':>9} {'>1e-3':>5} {'failed':>7}"
    )
    print(head)
    print("-" * len(head))
    for rec in records:
        print(
            f"{rec['dtype']:<8} {rec['tol']:>7.0e} {rec['seconds']:>8.1f} {rec['cpu_seconds']:>7.1f} "
            f"{rec['relaxation_iterations']:>9} {_fmt(rec['median_abs_error']):>9} {_fmt(rec['mean_abs_error']):>9} "
            f"{_fmt(rec['max_abs_error']):>9} {_fmt(rec['seed_mean_max_error']):>9} "
            f"{rec['n_errors_above_1e-3']:>5} {rec['n_failed']:>3}/{rec['n_sims']:<3}"
        )
    print("per-point seed-mean error (columns: points)")
    print("  points: " + "  ".join(f"P{c}=({p[0]:g},{p[1]:g},{p[2]:g})" for c, p in enumerate(points)))
    for rec in records:
        print(
            f"  {rec['dtype']:<8} {rec['tol']:>7.0e} "
            + " ".join(f"{_fmt(x):>9}" for x in rec["seed_mean_error_per_point"])
        )
    print("  ref mean g      " + " ".join(f"{x:>9.4f}" for x in seed_means_ref))
    print(flush=True)

    return {
        "points": points,
        "point_columns": ["delta", "alpha", "beta"],
        "seeds": seeds,
        "rings": args.rings,
        "n_cells": n_cells,
        "d": args.d,
        "g_inc": args.g_inc,
        "tols": args.tols,
        "dtypes": args.dtypes,
        "batch_size": len(points) * len(seeds),
        "lanes_requested": args.lanes,
        "reference": reference,
        "records": records,
    }


def pareto_plot(p1: dict, path: Path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    floor = 1e-12  # an error of exactly 0 is drawn at this floor
    fig, axes = plt.subplots(1, 2, figsize=(12, 5), sharey=True)
    colors = {"float64": "tab:blue", "float32": "tab:orange"}
    metrics = [
        ("seed_mean_max_error", "worst seed-mean error over points"),
        ("median_abs_error", "per-seed error: median (dot) and worst (x)"),
    ]
    ref = p1["reference"]
    for ax, (key, title) in zip(axes, metrics):
        pts = []
        for rec in p1["records"]:
            x = rec[key]
            if x is None or not np.isfinite(x):
                continue
            x = max(x, floor)
            t = rec["seconds"]
            filled = rec["n_failed"] == 0
            ax.scatter(
                [x],
                [t],
                s=60,
                color=colors.get(rec["dtype"], "k"),
                facecolors=colors.get(rec["dtype"], "k") if filled else "none",
                zorder=3,
            )
            label = f"f{rec['dtype'][-2:]} {rec['tol']:.0e}" + ("" if filled else f" ({rec['n_failed']} failed)")
            ax.annotate(label, (x, t), textcoords="offset points", xytext=(5, 4), fontsize=8)
            if key == "median_abs_error" and np.isfinite(rec["max_abs_error"]):
                ax.scatter([max(rec["max_abs_error"], floor)], [t], marker="x", color=colors.get(rec["dtype"], "k"))
                ax.plot([x, max(rec["max_abs_error"], floor)], [t, t], color=colors.get(rec["dtype"], "k"), lw=0.5)
            if filled:
                pts.append((x, t))
        pts.sort()
        front, best = [], np.inf
        for x, t in pts:  # Pareto front among runs without failures: less error and less time
            if t < best:
                front.append((x, t))
                best = t
        if front:
            fx, ft = zip(*front)
            ax.step(fx, ft, where="post", color="grey", lw=1, ls="--", label="Pareto front (no failures)")
        rc = ref[{"seed_mean_max_error": "seed_mean_max_change", "median_abs_error": "median_abs_change"}[key]]
        if rc is not None and np.isfinite(rc):
            ax.axvline(
                max(rc, floor),
                color="k",
                lw=0.8,
                ls=":",
                label=f"reference change tol {ref['tol']:g}→{ref['check_tol']:g}",
            )
        ax.axvline(1e-3, color="tab:red", lw=0.8, ls="-.", label="target 1e-3")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("|g − g_ref|")
        ax.set_title(title, fontsize=10)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7, loc="best", framealpha=0.6)
    axes[0].set_ylabel("wall seconds of the batch (compile excluded)")
    fig.suptitle(
        f"speed vs error: {len(p1['points'])} points × {len(p1['seeds'])} seeds, rings={p1['rings']}, "
        f"g_inc={p1['g_inc']}; open markers: runs with failures (left out of errors)",
        fontsize=10,
    )
    fig.tight_layout()
    save_figure(fig, path, dpi=120)
    plt.close(fig)


# --------------------------------------------------------------------------- part 2


def paired_stats(g, status, g0, status0) -> dict:
    """The seed statistics of one point at one ``g_inc``: the mean of ``g`` (R,) over the seeds
    that converged, its spread and standard error (:func:`jaxpd.studies.seeds.seed_stats`), and
    the mean, spread and standard error of its difference from ``g0`` (the default ``g_inc``)
    over the seeds where both converged (paired: the same noise)."""
    mean, std, n_ok, _ = seed_stats(g, status)
    both = (np.asarray(status) == Status.CONVERGED) & (np.asarray(status0) == Status.CONVERGED)
    both &= np.isfinite(g) & np.isfinite(g0)
    d_mean, d_var, n = (v[()] for v in masked_moments(np.asarray(g) - g0, both))
    d_std = float(np.sqrt(d_var)) if n > 1 else float("nan")
    d = (np.asarray(g) - g0)[both]
    return {
        "mean_g": float(mean),
        "std_g": float(std),
        "se_mean_g": float(standard_error(std, n_ok)),
        "paired_diff_vs_default": float(d_mean) if n else float("nan"),
        "paired_diff_se": float(standard_error(d_std, n)),
        "paired_diff_std": d_std,
        "paired_diff_max_abs": float(np.max(np.abs(d))) if n else float("nan"),
        "seeds_needed_for_se_0.005": int(np.ceil((d_std / 0.005) ** 2)) if n > 1 and d_std > 0 else None,
        "n_paired": int(n),
    }


def part2(args) -> dict:
    points = np.asarray(args.sens_points, float)
    seeds = list(range(args.sens_seeds))
    n_cells = n_cells_for_rings(args.sens_rings)
    noises = jaxpd.noises_for_seeds(seeds, n_cells, args.d)
    g_incs = sorted(set(args.g_incs) | {DEFAULT_G_INC}, reverse=True)
    print(
        f"part 2: g_inc in {g_incs}; {len(points)} points x {len(seeds)} paired seeds, rings={args.sens_rings} "
        f"({n_cells} cells), tol={args.sens_tol:g}, float64",
        flush=True,
    )
    runs = {}
    for gi in g_incs:
        s = Settings(rings=args.sens_rings, g_inc=gi, tol=args.sens_tol)
        runs[gi] = run_setting(points, noises, s, args.lanes, f"g_inc={gi:g}")
    default = runs[DEFAULT_G_INC]
    records = []
    for gi in g_incs:
        run = runs[gi]
        share = run["lane_iterations_per_point"] / max(1, np.sum(run["lane_iterations_per_point"]))
        for c, p in enumerate(points):
            col = (run["g"][:, c], run["status"][:, c], default["g"][:, c], default["status"][:, c])
            records.append(
                {
                    "g_inc": gi,
                    "point": p,
                    **paired_stats(*col),
                    "n_failed": int(np.sum(run["status"][:, c] != Status.CONVERGED)),
                    "seconds": float(run["seconds"] * share[c]),
                    "seconds_batch": run["seconds"],
                    "relaxation_iterations_mean": float(run["relaxation_iterations_per_point"][c] / len(seeds)),
                    "load_steps_mean": float(run["load_steps_mean_per_point"][c]),
                }
            )
    print()
    head = (
        f"{'point':<18} {'g_inc':>7} {'mean_g':>8} {'diff':>9} {'se':>8} {'|d|/se':>6} {'max|d|':>7} "
        f"{'n_se.005':>8} {'iters':>8} {'steps':>6} {'seconds':>8} {'failed':>6}"
    )
    print(head)
    print("-" * len(head))
    for rec in sorted(records, key=lambda r: (tuple(r["point"]), -r["g_inc"])):
        p = rec["point"]
        z = (
            abs(rec["paired_diff_vs_default"]) / rec["paired_diff_se"]
            if rec["paired_diff_se"] and np.isfinite(rec["paired_diff_se"]) and rec["paired_diff_se"] > 0
            else float("nan")
        )
        print(
            f"({p[0]:g},{p[1]:g},{p[2]:g})".ljust(18)
            + f" {rec['g_inc']:>7g} {rec['mean_g']:>8.4f} {rec['paired_diff_vs_default']:>+9.4f} "
            f"{_fmt(rec['paired_diff_se'], '.4f'):>8} {_fmt(z, '.1f'):>6} {_fmt(rec['paired_diff_max_abs'], '.3f'):>7} "
            f"{rec['seeds_needed_for_se_0.005'] if rec['seeds_needed_for_se_0.005'] is not None else '-':>8} "
            f"{rec['relaxation_iterations_mean']:>8.0f} {rec['load_steps_mean']:>6.1f} {rec['seconds']:>8.1f} "
            f"{rec['n_failed']:>6}"
        )
    print(
        "(diff: paired mean g(g_inc) - g(-0.02) over the same seeds, se its standard error; n_se.005: "
        "seeds needed for se = 0.005 at this spread)"
    )
    print(
        "(seconds: the batch's wall time shared out by each point's lane iterations; "
        "batch seconds per g_inc: " + ", ".join(f"{gi:g}: {runs[gi]['seconds']:.1f}" for gi in g_incs) + ")"
    )
    print(flush=True)
    return {
        "points": points,
        "seeds": seeds,
        "rings": args.sens_rings,
        "n_cells": n_cells,
        "d": args.d,
        "tol": args.sens_tol,
        "dtype": "float64",
        "default_g_inc": DEFAULT_G_INC,
        "g_incs": g_incs,
        "batch_size": len(points) * len(seeds),
        "lanes_requested": args.lanes,
        "runs": {f"{gi:g}": {k: v for k, v in runs[gi].items()} for gi in g_incs},
        "records": records,
    }


# --------------------------------------------------------------------------- main


def parse(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument(
        "--quick",
        action="store_true",
        help="smoke run: rings=2, 2 points x 3 seeds, tol 1e-6 only; part 2 one point x 6 seeds, g_inc -0.02/-0.05",
    )
    p.add_argument("--part", choices=("1", "2", "both"), default="both")
    p.add_argument("--rings", type=int, default=None, help="part 1 scene (default 3; quick 2)")
    p.add_argument("--seeds", type=int, default=None, help="part 1 seeds 0..R-1 (default 6; quick 3)")
    p.add_argument("--d", type=float, default=0.5)
    p.add_argument(
        "--points",
        type=_points,
        default=None,
        help="part 1 points 'delta,alpha,beta;delta,alpha,beta;...' (default: 5 spanning Table 1)",
    )
    p.add_argument("--tols", type=_floats, default=None, help="default 1e-4,1e-5,1e-6,1e-7")
    p.add_argument(
        "--dtypes", type=lambda s: [x for x in s.split(",") if x], default=None, help="default float64,float32"
    )
    p.add_argument("--g-inc", type=float, default=DEFAULT_G_INC, help="part 1 g_inc (reference at the same)")
    p.add_argument("--ref-tol", type=float, default=1e-8)
    p.add_argument("--check-tol", type=float, default=1e-9)
    p.add_argument(
        "--lanes",
        type=int,
        default=4,
        help="worker lanes per batch (default 4: on 2 shared cores, rings=3, 30 jobs, tol 1e-6, "
        "4 lanes took 17 s, 8 lanes 22 s; 0: jaxpd's default)",
    )
    p.add_argument(
        "--g-incs",
        type=_floats,
        default=None,
        help="part 2, as --g-incs=-0.005,-0.01 (default -0.005,-0.01,-0.02,-0.05; -0.02 always added)",
    )
    p.add_argument("--sens-rings", type=int, default=None, help="part 2 scene (default: part 1's)")
    p.add_argument("--sens-seeds", type=int, default=None, help="part 2 paired seeds (default 15; quick 6)")
    p.add_argument(
        "--sens-points",
        type=_points,
        default=None,
        help="part 2 points (default (1.08,0.5,0.5);(1.15,0.3,1.0); quick the first)",
    )
    p.add_argument("--sens-tol", type=float, default=1e-6)
    p.add_argument(
        "--out",
        type=Path,
        default=RESULTS,
        help="folder of speed_vs_error.json and .png and g_inc_sensitivity.json (default results/)",
    )
    a = p.parse_args(argv)
    q = a.quick
    a.rings = a.rings or (2 if q else 3)
    a.seeds = a.seeds or (3 if q else 6)
    a.points = a.points or (DEFAULT_POINTS[:2] if q else DEFAULT_POINTS)
    a.tols = a.tols or ([1e-6] if q else [1e-4, 1e-5, 1e-6, 1e-7])
    a.dtypes = a.dtypes or ["float64", "float32"]
    a.g_incs = a.g_incs or ([-0.02, -0.05] if q else [-0.005, -0.01, -0.02, -0.05])
    a.sens_rings = a.sens_rings or a.rings
    a.sens_seeds = a.sens_seeds or (6 if q else 15)
    a.lanes = a.lanes or None
    a.sens_points = a.sens_points or (DEFAULT_SENS_POINTS[:1] if q else DEFAULT_SENS_POINTS)
    for d in a.dtypes:
        if d not in ("float64", "float32"):
            raise SystemExit(f"dtype must be float64 or float32, got {d}")
    return a


def main(argv=None):
    args = parse(argv)
    t_start = time.perf_counter()
    code()  # the code that runs is the code now: read before the minutes of simulation, not at the writing
    meta = {"quick": args.quick, "load_average_start": load_average(), "other_processes_may_run": True}

    def write(name, started, part):
        path = args.out / f"{name}.json"
        write_record(
            path,
            {
                "benchmark": name,
                **meta,
                "load_average_end": load_average(),
                "elapsed_s": time.perf_counter() - started,
                **part,
            },
            argv,
        )
        print(tables.render_file(name, path=path), flush=True)

    if args.part in ("1", "both"):
        p1 = part1(args)
        pareto_plot(p1, args.out / "speed_vs_error.png")
        write("speed_vs_error", t_start, p1)
    if args.part in ("2", "both"):
        t2 = time.perf_counter()
        write("g_inc_sensitivity", t2, part2(args))
    print(f"total {time.perf_counter() - t_start:.0f} s")


if __name__ == "__main__":
    main()
