"""How much the differentiable relaxation smooths g in α, and what its AD derivative is worth.

For each setting ``(removal_window w, horizon_edge ε)`` (``(0, 0)`` is the paper's model), at
δ = 1.08, β = 0.5, d = 0.5:

- **roughness** per seed over an α scan (``--scan-seeds`` seeds, α from ``--scan-lo`` in steps
  of 0.001 over 0.05): total variation over net change (1 for a monotone curve) and the largest
  jump between neighbouring α, against 10% of the net change (the criterion);
- **derivative**: the seed mean of the AD derivative ``∂g/∂α`` (``Settings(derivatives=True)``)
  against the slope of the seed mean (least squares over ``--slope-alphas``, with its standard
  error from the per-seed slopes), over ``--slope-seeds`` seeds;
- **shift**: the seed-mean g against the paper's model with the same seeds (paired difference
  and its standard error), at the middle of ``--slope-alphas``.

Writes ``benchmarks/results/relaxation.json`` (or ``--out``) and prints its table in docs/calibration.md.
Defaults: rings 2 (19 cells), 4 scan seeds, 32 slope seeds, 4 settings; ~10 minutes on one core
here. ``--quick``: 2 settings, fewer points.
"""

from __future__ import annotations

if __name__ == "__main__" and not __package__:  # run as a file: its imports name the package
    raise SystemExit("run it from the repository root as: python -m benchmarks.relaxation")

import argparse
import dataclasses
import time

import numpy as np

from benchmarks import tables
from benchmarks.common import add_out, write_record
from jaxpd import Settings
from jaxpd.inference.surrogate import seed_means
from jaxpd.studies.seeds import masked_moments, standard_error

DELTA, BETA, D = 1.08, 0.5, 0.5


def _mean_se(values) -> tuple[float, float, int]:
    """The mean over seeds of ``values`` (one per seed, every one counted), its standard error
    (:func:`jaxpd.studies.seeds.masked_moments`, :func:`jaxpd.studies.seeds.standard_error`;
    NaN below two seeds) and the count."""
    values = np.asarray(values, dtype=float)
    mean, var, n = masked_moments(values, np.ones(values.shape, bool))
    return float(mean) if n else float("nan"), float(standard_error(np.sqrt(var), n)), int(n)


def roughness(curve) -> tuple[float, float, float]:
    """``(TV / |net|, largest neighbour jump, |net|)`` of one seed's g over the scan."""
    curve = np.asarray(curve)
    net = abs(curve[-1] - curve[0])
    steps = np.abs(np.diff(curve))
    return float(steps.sum() / max(net, 1e-12)), float(steps.max()), float(net)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rings", type=int, default=2)
    ap.add_argument("--settings", default="0:0,0.1:0,0.1:0.1,0.2:0.1", help="w:ε pairs")
    ap.add_argument("--scan-lo", type=float, default=0.575)
    ap.add_argument("--scan-points", type=int, default=51, help="α values, 0.001 apart")
    ap.add_argument("--scan-seeds", type=int, default=4)
    ap.add_argument("--slope-alphas", default="0.55,0.6,0.65")
    ap.add_argument("--slope-seeds", type=int, default=32)
    ap.add_argument("--quick", action="store_true")
    add_out(ap, "relaxation.json")
    args = ap.parse_args(argv)
    if args.quick:
        args.settings, args.scan_points, args.scan_seeds, args.slope_seeds = "0:0,0.2:0.1", 11, 2, 8
    pairs = [tuple(float(v) for v in p.split(":")) for p in args.settings.split(",")]
    scan = args.scan_lo + 0.001 * np.arange(args.scan_points)
    slope_alphas = np.array([float(a) for a in args.slope_alphas.split(",")])
    scan_seeds, slope_seeds = np.arange(args.scan_seeds), np.arange(100, 100 + args.slope_seeds)
    rows, paper_mid = [], None
    for w, eps in pairs:
        t = time.perf_counter()
        base = Settings(rings=args.rings, removal_window=w, horizon_edge=eps)
        sc = seed_means(scan, [D], scan_seeds, DELTA, BETA, base)
        rough = [roughness(sc.per_seed[r, :, 0]) for r in range(len(scan_seeds))]
        dv = seed_means(
            slope_alphas,
            [D],
            slope_seeds,
            DELTA,
            BETA,
            Settings(rings=args.rings, removal_window=w, horizon_edge=eps, derivatives=True),
        )
        per_seed = dv.per_seed[:, :, 0]
        ok = np.all(np.isfinite(per_seed), axis=1)
        slopes = np.array([np.polyfit(slope_alphas, per_seed[r], 1)[0] for r in np.flatnonzero(ok)])
        mid = len(slope_alphas) // 2
        if w == 0 and eps == 0:
            paper_mid = per_seed[:, mid]
        shift = per_seed[:, mid] - paper_mid if paper_mid is not None else np.full(len(slope_seeds), np.nan)
        fine = np.isfinite(shift)
        slope, slope_se, _ = _mean_se(slopes)
        shift_mean, shift_se, n_shift = _mean_se(shift[fine])
        row = {
            "removal_window": w,
            "horizon_edge": eps,
            "tv_over_net": [r[0] for r in rough],
            "max_jump": [r[1] for r in rough],
            "net_change": [r[2] for r in rough],
            "jump_criterion_met": bool(all(r[1] <= 0.1 * r[2] for r in rough)),
            "ad_mean_dg_dalpha": dv.dg_dalpha[:, 0].tolist(),
            "slope_of_mean": slope,
            "slope_se": slope_se,
            "mean_g": dv.g[:, 0].tolist(),
            "shift_vs_paper": shift_mean if n_shift else None,
            "shift_se": shift_se if n_shift > 1 else None,
            "n_failed": int(sc.n_failed + dv.n_failed),
            "seconds": time.perf_counter() - t,
        }
        ad = row["ad_mean_dg_dalpha"][mid]
        row["derivative_criterion_met"] = bool(
            abs(ad - row["slope_of_mean"]) <= max(0.2 * abs(row["slope_of_mean"]), 2 * row["slope_se"])
        )
        rows.append(row)
        print(
            f"w = {w:g}, ε = {eps:g}: TV/net median {np.median(row['tv_over_net']):.1f}, max jump "
            f"{max(row['max_jump']):.4f} (net {np.median(row['net_change']):.4f}); AD mean dg/dα {ad:.3g} vs slope "
            f"{row['slope_of_mean']:.3f} ± {row['slope_se']:.3f}; shift {row['shift_vs_paper']} "
            f"({row['seconds']:.0f} s)",
            flush=True,
        )
    record = {
        "benchmark": "relaxation",
        "settings": dataclasses.asdict(Settings(rings=args.rings)),
        "rings": args.rings,
        "delta": DELTA,
        "beta": BETA,
        "d": D,
        "scan_alpha": scan.tolist(),
        "scan_seeds": scan_seeds.tolist(),
        "slope_alphas": slope_alphas.tolist(),
        "slope_seeds": slope_seeds.tolist(),
        "rows": rows,
    }
    write_record(args.out, record, argv)
    print(tables.render_file("relaxation", path=args.out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
