"""Recovery check of the calibration: α fitted to observations made with the model itself.

Observations are made with the **paper's** model (``removal_window = horizon_edge = 0``) at
``α_true ∈ {0.4, 0.6, 0.8}`` from 64 held-out seeds (``1000 …``): a single ``g`` at ``d = 0.5``
and a curve ``g(d)`` at ``d ∈ {0.3, 0.5, 0.7}`` (δ = 1.08, β = 0.5). Each is fitted by
:func:`jaxpd.inference.calibrate.calibrate` with ``R = 64`` other seeds (``0 … 63``) and at most 50
optimiser steps, with ``method="surrogate"`` (a Chebyshev surrogate of the seed mean on a
15-point α grid) and, at ``--relaxed-alphas`` (default 0.6), ``method="relaxed"`` (AD through the
differentiable relaxation, averaged over the seeds at every step; each evaluation is 64 × D
simulations with derivatives, ~5 minutes for the curve here). Passed when ``|α̂ − α_true| ≤ 0.03`` within ≤ 50 steps.

The simulations of the surrogate route are :func:`jaxpd.studies.sweeps.cached_study` studies (one
per death fraction) under ``--cache`` (default ``out/benchmarks/calibration``), in folders keyed by
their arguments and the physics code (:func:`jaxpd.studies.fingerprint.fingerprint`): a rerun
resumes them and recomputes nothing, a physics edit starts new ones.
Writes ``benchmarks/results/calibration.json`` (or ``--out``) and prints its table in docs/calibration.md.
``--rings 3`` (37 cells, the default: ~4,600 simulations, ~11 minutes on one core here) is a
reduced scene; ``--rings 5`` is the paper's default scene (~5× the cost); ``--quick`` is a
smoke run (rings 2, 16 seeds, one α).
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np

from benchmarks import tables
from benchmarks.common import ROOT, add_out, write_record
from jaxpd import Settings
from jaxpd.inference.calibrate import AlphaFit, calibrate
from jaxpd.studies.runner import RunOptions
from jaxpd.studies.seeds import SeedMeans, finite_mean
from jaxpd.studies.sweeps import cached_study

DELTA, BETA = 1.08, 0.5
CURVE_D = (0.3, 0.5, 0.7)
SINGLE_D = 0.5


def study_means(cache: Path, tag: str, alpha, d, seeds, settings, lanes) -> tuple[SeedMeans, float]:
    """The seed means of the paper's model on ``alpha`` × ``d`` (as :func:`jaxpd.inference.surrogate.seed_means`
    gives them), each death fraction one :func:`jaxpd.studies.sweeps.cached_study` under ``cache``
    (its tag ``tag`` with the lanes, which the queue layout's numbers depend on); and the seconds
    spent simulating in this call (0 when every chunk was on disk)."""
    samples = np.stack([np.full_like(alpha, DELTA), alpha, np.full_like(alpha, BETA)], axis=1)
    runs = [
        cached_study(
            samples,
            seeds,
            float(x),
            settings,
            cache,
            f"{tag}-lanes{lanes or 'auto'}-d{x:g}",
            RunOptions(lanes=lanes, progress=True),
        )
        for x in d
    ]
    g = np.stack([r.data["g"] for r in runs], axis=-1)  # (R, A, D)
    mean, se, count = finite_mean(g)
    if np.any(count == 0):
        raise SystemExit(
            f"{cache} ({tag}): some (alpha, d) has no converged simulation; change the grid or the settings"
        )
    return (
        SeedMeans(
            alpha=alpha, d=np.asarray(d, float), g=mean, se=se, per_seed=g, n_failed=int((~np.isfinite(g)).sum())
        ),
        sum(r.seconds for r in runs),
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rings", type=int, default=3)
    ap.add_argument("--seeds", type=int, default=64, help="seeds R in the fit (and held out for the observations)")
    ap.add_argument("--grid", type=int, default=15, help="α values of the surrogate")
    ap.add_argument("--alphas", default="0.4,0.6,0.8", help="α_true values")
    ap.add_argument("--relaxed-window", type=float, default=0.2, help="removal_window of method relaxed")
    ap.add_argument("--relaxed-edge", type=float, default=0.1, help="horizon_edge of method relaxed")
    ap.add_argument(
        "--relaxed-alphas",
        default="0.6",
        help="α_true values also fitted by method relaxed ('' for none): it stops at its first "
        "evaluation, whose derivative does not depend on the observation",
    )
    ap.add_argument("--lanes", type=int, default=None)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument(
        "--cache",
        type=Path,
        default=ROOT / "out" / "benchmarks" / "calibration",
        help="folder of the cached studies (default out/benchmarks/calibration)",
    )
    add_out(ap, "calibration.json")
    args = ap.parse_args(argv)
    if args.quick:
        args.rings, args.seeds, args.grid, args.alphas = 2, 16, 8, "0.6"
    settings = Settings(rings=args.rings)
    alphas_true = np.array([float(a) for a in args.alphas.split(",")])
    fit_seeds = np.arange(args.seeds)
    obs_seeds = np.arange(1000, 1000 + args.seeds)
    ds = np.array(CURVE_D)
    grid = np.linspace(0.3, 1.0, args.grid)
    fit_means, t_fit = study_means(args.cache, "fit", grid, ds, fit_seeds, settings, args.lanes)
    obs_means, t_obs = study_means(args.cache, "observed", alphas_true, ds, obs_seeds, settings, args.lanes)
    print(
        f"{args.rings} rings; fit: {grid.size} α × {ds.size} d × {args.seeds} seeds ({t_fit:.0f} s), "
        f"observations: {alphas_true.size} α × {ds.size} d × {args.seeds} held-out seeds ({t_obs:.0f} s); "
        f"failed {fit_means.n_failed} + {obs_means.n_failed}"
    )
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
                        fit = calibrate(
                            observed,
                            d,
                            delta=DELTA,
                            beta=BETA,
                            seeds=fit_seeds,
                            settings=settings,
                            means=fit_means.select(d=d),
                            fit=AlphaFit(steps=50),
                        )
                    else:
                        fit = calibrate(
                            observed,
                            d,
                            delta=DELTA,
                            beta=BETA,
                            seeds=fit_seeds,
                            settings=relaxed,
                            fit=AlphaFit(method="relaxed", steps=50),
                            options=RunOptions(lanes=args.lanes, progress=False),
                        )
                    row = {
                        "alpha_hat": fit.alpha,
                        "alpha_std": fit.alpha_std,
                        "steps": fit.steps,
                        "converged": fit.converged,
                        "message": fit.message,
                        "alpha_start": fit.history["alpha"][0],
                    }
                except Exception as exc:  # an unreachable observation is a result too
                    row = {
                        "alpha_hat": float("nan"),
                        "alpha_std": float("nan"),
                        "steps": 0,
                        "converged": False,
                        "message": f"{type(exc).__name__}: {exc}",
                    }
                row.update(
                    alpha_true=float(a_true),
                    observation=kind,
                    method=method,
                    observed=np.asarray(observed).tolist(),
                    d=d.tolist(),
                    seconds=time.perf_counter() - t,
                )
                row["error"] = abs(row["alpha_hat"] - a_true)
                row["passed"] = bool(row["error"] <= 0.03 and row["steps"] <= 50)
                rows.append(row)
                print(
                    f"α_true {a_true:.2f} {kind:10s} {method:9s}: α̂ = {row['alpha_hat']:.4f} ± "
                    f"{row['alpha_std']:.4f}, error {row['error']:.4f}, {row['steps']} steps, "
                    f"{'passed' if row['passed'] else 'FAILED'}  {row['message']}",
                    flush=True,
                )
    record = {
        "benchmark": "calibration",
        "dtype": settings.dtype,
        "rings": args.rings,
        "delta": DELTA,
        "beta": BETA,
        "seeds_fit": args.seeds,
        "seeds_observed": args.seeds,
        "grid": grid.tolist(),
        "curve_d": ds.tolist(),
        "single_d": SINGLE_D,
        "settings": dataclasses.asdict(settings),
        "relaxed_settings": {"removal_window": args.relaxed_window, "horizon_edge": args.relaxed_edge},
        "simulation_seconds": {"fit": t_fit, "observations": t_obs},
        "observed_seed_means": obs_means.g.tolist(),
        "observed_se": obs_means.se.tolist(),
        "rows": rows,
        "all_passed": all(r["passed"] for r in rows),
    }
    write_record(args.out, record, argv)
    print(tables.render_file("calibration", path=args.out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
