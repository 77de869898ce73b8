"""Recovery check of the calibration (issue: gradients and calibration).

Observations are made with the **paper's** model (``removal_window = horizon_edge = 0``) at
``α_true ∈ {0.4, 0.6, 0.8}`` from 64 held-out seeds (``1000 …``): a single ``g`` at ``d = 0.5``
and a curve ``g(d)`` at ``d ∈ {0.3, 0.5, 0.7}`` (δ = 1.08, β = 0.5). Each is fitted by
:func:`jaxpd.calibrate.calibrate` with ``R = 64`` other seeds (``0 … 63``) and at most 50
optimiser steps, with ``method="surrogate"`` (a Chebyshev surrogate of the seed mean on a
15-point α grid) and, at ``--relaxed-alphas`` (default 0.6), ``method="relaxed"`` (AD through the
differentiable relaxation, averaged over the seeds at every step; each evaluation is 64 × D
simulations with derivatives, ~5 minutes for the curve here). Passed when ``|α̂ − α_true| ≤ 0.03`` within ≤ 50 steps.

The simulations of the surrogate route are saved to ``out/benchmarks/`` after they finish and
reused by a rerun with the same arguments. Writes ``benchmarks/results/calibration.json``
and prints a table. ``--rings 3`` (37 cells, the default: ~4,600 simulations, ~11 minutes on
one core here) is a reduced scene; ``--rings 5`` is the paper's default scene (~5× the cost);
``--quick`` is a smoke run (rings 2, 16 seeds, one α).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

from benchmarks.common import machine  # noqa: E402
from jaxpd import Settings  # noqa: E402
from jaxpd.calibrate import calibrate  # noqa: E402
from jaxpd.io import write_json  # noqa: E402
from jaxpd.surrogate import SeedMeans, seed_means  # noqa: E402

DELTA, BETA = 1.08, 0.5
CURVE_D = (0.3, 0.5, 0.7)
SINGLE_D = 0.5


def cached_means(path: Path, alpha, d, seeds, settings, lanes) -> tuple[SeedMeans, float]:
    """``seed_means`` of the paper's model, saved to (and reused from) ``path``."""
    if path.exists():
        z = np.load(path)
        if np.array_equal(z["alpha"], alpha) and np.array_equal(z["d"], d) and np.array_equal(z["seeds"], seeds):
            return SeedMeans(z["alpha"], z["d"], z["g"], z["se"], z["per_seed"], int(z["n_failed"])), 0.0
    t = time.perf_counter()
    m = seed_means(alpha, d, seeds, DELTA, BETA, settings, lanes=lanes)
    seconds = time.perf_counter() - t
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.npz")
    np.savez(tmp, alpha=m.alpha, d=m.d, g=m.g, se=m.se, per_seed=m.per_seed, n_failed=m.n_failed, seeds=seeds)
    tmp.replace(path)
    return m, seconds


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rings", type=int, default=3)
    ap.add_argument("--seeds", type=int, default=64, help="seeds R in the fit (and held out for the observations)")
    ap.add_argument("--grid", type=int, default=15, help="α values of the surrogate")
    ap.add_argument("--alphas", default="0.4,0.6,0.8", help="α_true values")
    ap.add_argument("--relaxed-window", type=float, default=0.2, help="removal_window of method relaxed")
    ap.add_argument("--relaxed-edge", type=float, default=0.1, help="horizon_edge of method relaxed")
    ap.add_argument("--relaxed-alphas", default="0.6",
                    help="α_true values also fitted by method relaxed ('' for none): it stops at its first "
                         "evaluation, whose derivative does not depend on the observation")
    ap.add_argument("--lanes", type=int, default=None)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "calibration.json")
    args = ap.parse_args(argv)
    if args.quick:
        args.rings, args.seeds, args.grid, args.alphas = 2, 16, 8, "0.6"
    settings = Settings(rings=args.rings)
    alphas_true = np.array([float(a) for a in args.alphas.split(",")])
    fit_seeds = np.arange(args.seeds)
    obs_seeds = np.arange(1000, 1000 + args.seeds)
    ds = np.array(CURVE_D)
    cache = ROOT / "out" / "benchmarks"
    tag = f"r{args.rings}_s{args.seeds}"
    grid = np.linspace(0.3, 1.0, args.grid)
    fit_means, t_fit = cached_means(cache / f"calibration_fit_{tag}_g{args.grid}.npz", grid, ds, fit_seeds, settings,
                                    args.lanes)
    obs_means, t_obs = cached_means(cache / f"calibration_obs_{tag}_{args.alphas}.npz", alphas_true, ds, obs_seeds,
                                    settings, args.lanes)
    print(f"{args.rings} rings; fit: {grid.size} α × {ds.size} d × {args.seeds} seeds ({t_fit:.0f} s), "
          f"observations: {alphas_true.size} α × {ds.size} d × {args.seeds} held-out seeds ({t_obs:.0f} s); "
          f"failed {fit_means.n_failed} + {obs_means.n_failed}")
    relaxed = dataclasses.replace(settings, removal_window=args.relaxed_window, horizon_edge=args.relaxed_edge)
    rows = []
    for i, a_true in enumerate(alphas_true):
        cases = {"single g": (obs_means.g[i, [1]], np.array([SINGLE_D])), "g(d) curve": (obs_means.g[i], ds)}
        for kind, (observed, d) in cases.items():
            relaxed_too = any(abs(a_true - float(a)) < 1e-9 for a in args.relaxed_alphas.split(",") if a)
            for method in ("surrogate",) + (("relaxed",) if relaxed_too else ()):
                t = time.perf_counter()
                try:
                    if method == "surrogate":
                        fit = calibrate(observed, d, delta=DELTA, beta=BETA, seeds=fit_seeds, settings=settings,
                                        means=fit_means.select(d=d), steps=50)
                    else:
                        fit = calibrate(observed, d, delta=DELTA, beta=BETA, method="relaxed", seeds=fit_seeds,
                                        settings=relaxed, steps=50, lanes=args.lanes)
                    row = {"alpha_hat": fit.alpha, "alpha_std": fit.alpha_std, "steps": fit.steps,
                           "converged": fit.converged, "message": fit.message}
                except Exception as exc:  # an unreachable observation is a result too
                    row = {"alpha_hat": float("nan"), "alpha_std": float("nan"), "steps": 0, "converged": False,
                           "message": f"{type(exc).__name__}: {exc}"}
                row.update(alpha_true=float(a_true), observation=kind, method=method,
                           observed=np.asarray(observed).tolist(), d=d.tolist(), seconds=time.perf_counter() - t)
                row["error"] = abs(row["alpha_hat"] - a_true)
                row["passed"] = bool(row["error"] <= 0.03 and row["steps"] <= 50)
                rows.append(row)
                print(f"α_true {a_true:.2f} {kind:10s} {method:9s}: α̂ = {row['alpha_hat']:.4f} ± "
                      f"{row['alpha_std']:.4f}, error {row['error']:.4f}, {row['steps']} steps, "
                      f"{'passed' if row['passed'] else 'FAILED'}  {row['message']}", flush=True)
    record = {
        "machine": machine(), "jax": jax.__version__, "dtype": settings.dtype, "rings": args.rings,
        "delta": DELTA, "beta": BETA, "seeds_fit": args.seeds, "seeds_observed": args.seeds,
        "grid": grid.tolist(), "curve_d": ds.tolist(), "single_d": SINGLE_D,
        "relaxed_settings": {"removal_window": args.relaxed_window, "horizon_edge": args.relaxed_edge},
        "simulation_seconds": {"fit": t_fit, "observations": t_obs},
        "observed_seed_means": obs_means.g.tolist(), "observed_se": obs_means.se.tolist(),
        "rows": rows, "all_passed": all(r["passed"] for r in rows),
    }
    write_json(args.out, record)
    print("\n| α_true | observation | method | α̂ ± std | error | steps | passed |\n| --- | --- | --- | --- | --- | --- | --- |")
    for r in rows:
        print(f"| {r['alpha_true']:.2f} | {r['observation']} | {r['method']} | {r['alpha_hat']:.3f} ± "
              f"{r['alpha_std']:.3f} | {r['error']:.3f} | {r['steps']} | {'yes' if r['passed'] else 'no'} |")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
