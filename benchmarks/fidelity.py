"""Fidelity to the paper: curve A2 of Fig. 6 and the share of path noise in the seed variance.

1. **A2.** Lejeune et al. say that small α makes the population shrink more than the volume
   it lost: g below A2 = sqrt(1 − d) − 1 in Fig. 6 (δ = 1.08, β = 0.5). This measures the seed
   mean of g (± standard error over the converged seeds) at α = 0.3 and 0.5,
   d = 0.3, 0.5, 0.7, 0.9, on the hexagonal lattice at 91 cells (rings 5) and 331 cells
   (rings 10), and its margin above A2 in standard errors. The seeds are paired across d (the
   dying subsets are nested) and across α (Algorithm 1).
2. **Path noise.** For (sample, seed) pairs of the Saltelli design of Table 1 it reruns each
   simulation with perturbations that should not matter physically (the scene rotated by 1°,
   2°, 3°; density margin 1.6 instead of 1.5; the queue layout, which changes only the rounding
   order) and compares the spread of g over them with the spread over seeds at the same sample.

    .venv/bin/python benchmarks/fidelity.py [--out benchmarks/results/fidelity.json]

prints markdown tables, writes the JSON (machine, JAX version, settings, seeds, every per-seed
g and status) and the figure ``fidelity_a2.png`` beside it. Stages already in the JSON with the
same configuration are reused (``--recompute`` reruns them), so the figure and the tables can be
redrawn without simulating.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import machine  # noqa: E402

import jax  # noqa: E402

import jaxpd  # noqa: E402
import jaxpd.sobol  # noqa: E402
from jaxpd import Settings  # noqa: E402
from jaxpd.scene import hex_lattice, n_cells_for_rings  # noqa: E402
from jaxpd.sweeps import a2  # noqa: E402

DELTA, BETA = 1.08, 0.5
ALPHAS = (0.3, 0.5)
DS = (0.3, 0.5, 0.7, 0.9)


# --------------------------------------------------------------------------------------- A2
def a2_stage(rings: int, n_seeds: int, seed0: int = 0) -> dict:
    """g [R, len(ALPHAS)] per d at one size; seeds ``seed0 .. seed0 + n_seeds − 1``."""
    n = n_cells_for_rings(rings)
    seeds = list(range(seed0, seed0 + n_seeds))
    samples = np.array([[DELTA, a, BETA] for a in ALPHAS])
    settings = Settings(rings=rings)
    out = {"rings": rings, "n_cells": n, "seeds": seeds, "alphas": list(ALPHAS), "ds": list(DS),
           "delta": DELTA, "beta": BETA, "settings": _settings_dict(settings), "g": {}, "status": {},
           "seconds": {}, "layout": None}
    for d in DS:
        t = time.perf_counter()
        batch = jaxpd.simulate_batch(samples, jaxpd.noises_for_seeds(seeds, n, d), settings)
        g = np.asarray(batch.result.g, dtype=float)
        status = np.asarray(batch.result.status, dtype=int)
        out["g"][str(d)] = _nan_to_none(g)
        out["status"][str(d)] = status.tolist()
        out["seconds"][str(d)] = time.perf_counter() - t
        out["layout"] = batch.layout
        print(f"  rings {rings}, d = {d}: {g.size} simulations in {out['seconds'][str(d)]:.1f} s, "
              f"{int((status != 0).sum())} not converged", flush=True)
    return out


def a2_table(stage: dict) -> list[dict]:
    rows = []
    for d in stage["ds"]:
        g = _none_to_nan(stage["g"][str(d)])
        status = np.asarray(stage["status"][str(d)])
        for k, a in enumerate(stage["alphas"]):
            ok = (status[:, k] == 0) & np.isfinite(g[:, k])
            x = g[ok, k]
            n = int(ok.sum())
            mean = float(np.mean(x)) if n else float("nan")
            std = float(np.std(x, ddof=1)) if n > 1 else float("nan")
            se = std / np.sqrt(n) if n > 1 else float("nan")
            ref = float(a2(d))
            rows.append({"rings": stage["rings"], "n_cells": stage["n_cells"], "alpha": a, "d": d,
                         "mean": mean, "se": se, "std": std, "n_ok": n, "n_seeds": int(len(status)),
                         "a2": ref, "margin": mean - ref, "margin_se": (mean - ref) / se if se > 0 else float("nan")})
    return rows


def print_a2(rows: list[dict]) -> None:
    print("\n| cells | α | d | mean g ± se | converged / seeds | A2 | mean − A2 | margin (se) |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for r in rows:
        print(f"| {r['n_cells']} | {r['alpha']} | {r['d']} | {r['mean']:.4f} ± {r['se']:.4f} | "
              f"{r['n_ok']} / {r['n_seeds']} | {r['a2']:.4f} | {r['margin']:+.4f} | {r['margin_se']:+.1f} |")


def plot_a2(rows: list[dict], path: Path) -> None:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11, 4.6), layout="constrained")
    ax, bx = fig.subplots(1, 2)
    dd = np.linspace(0, 0.95, 200)
    ax.plot(dd, a2(dd), color="k", lw=1.2, label="A2: $\\sqrt{1-d}-1$")
    ax.axhline(0, color="0.6", lw=0.8, ls=":", label="A1: $g = 0$")
    bx.axhline(0, color="k", lw=1.2, label="A2")
    sizes = sorted({r["n_cells"] for r in rows})
    colours = {0.3: "tab:red", 0.5: "tab:blue"}
    markers = {sizes[0]: "o", sizes[-1]: "s"}
    for i, n in enumerate(sizes):
        for a in ALPHAS:
            sel = [r for r in rows if r["n_cells"] == n and r["alpha"] == a]
            if not sel:
                continue
            x = np.array([r["d"] for r in sel]) + (i - 0.5) * 0.012 + (0.006 if a == 0.5 else -0.006)
            m = np.array([r["mean"] for r in sel])
            se = np.array([r["se"] for r in sel])
            nseed = sel[0]["n_seeds"]
            style = dict(color=colours[a], marker=markers[n], ms=5, capsize=3, lw=1,
                         ls="-" if n == sizes[0] else "--", mfc="white" if n == sizes[-1] else colours[a])
            lab = f"α = {a}, {n} cells ({nseed} seeds)"
            ax.errorbar(x, m, yerr=2 * se, label=lab, **style)
            bx.errorbar(x, m - a2(np.array([r["d"] for r in sel])), yerr=2 * se, label=lab, **style)
    ax.set_xlabel("fraction of dying cells d")
    ax.set_ylabel("population growth g")
    ax.set_title(f"g against d (δ = {DELTA}, β = {BETA}), mean ± 2 se")
    ax.legend(fontsize=8, loc="lower left")
    ax.set_xlim(0.2, 1.0)
    bx.set_xlabel("fraction of dying cells d")
    bx.set_ylabel("g − A2")
    bx.set_title("margin above A2, mean ± 2 se (below 0: shrinks more than the lost volume)")
    bx.title.set_fontsize(9)
    bx.set_xlim(0.2, 1.0)
    bx.legend(fontsize=8, loc="best")
    fig.savefig(path, dpi=130)


# ---------------------------------------------------------------------------------- path noise
def rotation(deg: float) -> np.ndarray:
    t = np.deg2rad(deg)
    return np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]])


PERTURBATIONS = ("rotate_1deg", "rotate_2deg", "rotate_3deg", "density_margin_1.6", "queue_lanes_8")


def path_stage(sobol_N: int, pair_seeds: int, var_seeds: int, d: float, rings: int) -> dict:
    samples = np.asarray(jaxpd.sobol.sample(sobol_N), dtype=float)
    n = n_cells_for_rings(rings)
    base_settings = Settings(rings=rings)
    out = {"sobol_N": sobol_N, "samples": samples.tolist(), "d": d, "rings": rings, "n_cells": n,
           "pair_seeds": list(range(pair_seeds)), "var_seeds": list(range(var_seeds)),
           "settings": _settings_dict(base_settings), "runs": {}, "seconds": {}}

    def record(name, batch, t):
        out["runs"][name] = {"g": _nan_to_none(np.asarray(batch.result.g, dtype=float)),
                             "status": np.asarray(batch.result.status, dtype=int).tolist(),
                             "layout": batch.layout}
        out["seconds"][name] = time.perf_counter() - t
        st = np.asarray(batch.result.status)
        print(f"  {name}: {st.size} simulations in {out['seconds'][name]:.1f} s, "
              f"{int((st != 0).sum())} not converged", flush=True)

    # the base run holds the seed-variance seeds; its first pair_seeds rows are the pairs' base
    t = time.perf_counter()
    record("base", jaxpd.simulate_batch(samples, jaxpd.noises_for_seeds(out["var_seeds"], n, d), base_settings), t)
    noises = jaxpd.noises_for_seeds(out["pair_seeds"], n, d)
    lattice = hex_lattice(rings)
    for deg in (1, 2, 3):
        t = time.perf_counter()
        record(f"rotate_{deg}deg", jaxpd.simulate_batch(samples, noises, base_settings,
                                                        positions=lattice @ rotation(deg).T), t)
    t = time.perf_counter()
    record("density_margin_1.6", jaxpd.simulate_batch(samples, noises, Settings(rings=rings, density_margin=1.6)), t)
    t = time.perf_counter()
    record("queue_lanes_8", jaxpd.simulate_batch(samples, noises, base_settings, layout="queue", lanes=8), t)
    return out


def path_analysis(stage: dict, n_boot: int = 4000, rng_seed: int = 0) -> dict:
    P = len(stage["pair_seeds"])
    base_all = _none_to_nan(stage["runs"]["base"]["g"])
    base_ok = np.asarray(stage["runs"]["base"]["status"]) == 0
    base_all = np.where(base_ok, base_all, np.nan)
    runs = [base_all[:P]]
    for name in PERTURBATIONS:
        g = _none_to_nan(stage["runs"][name]["g"])
        runs.append(np.where(np.asarray(stage["runs"][name]["status"]) == 0, g, np.nan))
    stack = np.stack(runs)                          # [1 + K, P, C]
    complete = np.all(np.isfinite(stack), axis=0)    # [P, C] pairs with every run converged
    path_var = np.where(complete, np.var(np.where(complete, stack, 0.0), axis=0, ddof=1), np.nan)
    path_sd = np.sqrt(path_var)
    delta = stack[1:] - stack[0]                     # [K, P, C]
    max_move = np.where(complete, np.max(np.abs(np.where(complete, delta, 0.0)), axis=0), np.nan)
    # seed variance per sample over the var seeds (converged ones)
    C = base_all.shape[1]
    seed_var = np.array([np.nanvar(base_all[:, c], ddof=1) if np.isfinite(base_all[:, c]).sum() > 2 else np.nan
                         for c in range(C)])
    seed_n = np.isfinite(base_all).sum(axis=0)
    # per-sample mean path-noise variance (over its complete pairs)
    with np.errstate(invalid="ignore"):
        pv_sample = np.nanmean(path_var, axis=0)
    use = np.isfinite(pv_sample) & np.isfinite(seed_var)
    share = float(np.nanmean(pv_sample[use]) / np.nanmean(seed_var[use]))
    rng = np.random.default_rng(rng_seed)
    idx = np.flatnonzero(use)
    boots = []
    for _ in range(n_boot):
        b = rng.choice(idx, size=idx.size, replace=True)
        boots.append(np.mean(pv_sample[b]) / np.mean(seed_var[b]))
    boots = np.array(boots)
    samples = np.asarray(stage["samples"])
    moved = complete & (max_move > 0.01)
    worst = np.unravel_index(np.nanargmax(max_move), max_move.shape)
    per_pert_moved = {name: int(np.sum(complete & (np.abs(delta[k]) > 0.01))) for k, name in enumerate(PERTURBATIONS)}
    per_pert_median = {name: float(np.nanmedian(np.abs(np.where(complete, delta[k], np.nan))))
                       for k, name in enumerate(PERTURBATIONS)}
    pairs = []
    for p in range(P):
        for c in range(C):
            pairs.append({"sample": c, "seed": stage["pair_seeds"][p], "params": samples[c, :3].tolist(),
                          "g_base": _f(stack[0, p, c]),
                          "g_perturbed": {name: _f(stack[k + 1, p, c]) for k, name in enumerate(PERTURBATIONS)},
                          "path_sd": _f(path_sd[p, c]), "max_move": _f(max_move[p, c]),
                          "seed_sd": _f(np.sqrt(seed_var[c])), "seed_n": int(seed_n[c])})
    return {
        "pairs_total": int(P * C), "pairs_complete": int(complete.sum()),
        "samples_used": int(use.sum()),
        "mean_path_var": float(np.nanmean(pv_sample[use])), "mean_seed_var": float(np.nanmean(seed_var[use])),
        "median_path_sd": float(np.nanmedian(path_sd)), "median_seed_sd": float(np.nanmedian(np.sqrt(seed_var))),
        "share": share, "share_se_bootstrap": float(np.std(boots, ddof=1)),
        "share_ci95_bootstrap": [float(np.quantile(boots, 0.025)), float(np.quantile(boots, 0.975))],
        "bootstrap": f"{n_boot} resamples of the {int(use.sum())} samples (each with all its pairs)",
        "largest_move": float(max_move[worst]),
        "largest_move_pair": {"sample": int(worst[1]), "seed": stage["pair_seeds"][int(worst[0])],
                              "params": samples[worst[1], :3].tolist()},
        "pairs_moved_over_0.01": int(moved.sum()), "pairs_moved_by_perturbation": per_pert_moved,
        "median_abs_move_by_perturbation": per_pert_median,
        "path_sd_over_seed_sd_median": float(np.nanmedian(path_sd / np.sqrt(seed_var)[None, :])),
        "pairs": pairs,
    }


def print_path(res: dict, stage: dict) -> None:
    print(f"\nPath noise: {res['pairs_complete']} of {res['pairs_total']} (sample, seed) pairs converged in all "
          f"{1 + len(PERTURBATIONS)} runs; seed variance over {len(stage['var_seeds'])} seeds per sample, "
          f"{res['samples_used']} samples, {stage['n_cells']} cells, d = {stage['d']}")
    print("\n| quantity | value |\n| --- | --- |")
    print(f"| mean path-noise variance | {res['mean_path_var']:.3e} |")
    print(f"| mean seed variance | {res['mean_seed_var']:.3e} |")
    lo, hi = res["share_ci95_bootstrap"]
    print(f"| share (path / seed) | {res['share']:.2e} ± {res['share_se_bootstrap']:.2e} (95% bootstrap {lo:.2e}–{hi:.2e}) |")
    print(f"| median path sd / median seed sd | {res['median_path_sd']:.2e} / {res['median_seed_sd']:.3f} |")
    print(f"| median of path sd / seed sd per pair | {res['path_sd_over_seed_sd_median']:.2e} |")
    w = res["largest_move_pair"]
    print(f"| largest move of any pair | {res['largest_move']:.2e} (sample {w['sample']}, seed {w['seed']}, "
          f"(δ, α, β) = ({', '.join(f'{v:.3f}' for v in w['params'])})) |")
    print(f"| pairs moving > 0.01 under some perturbation | {res['pairs_moved_over_0.01']} / {res['pairs_complete']} |")
    print("\n| perturbation | median abs move | pairs moving > 0.01 |\n| --- | --- | --- |")
    for name in PERTURBATIONS:
        print(f"| {name} | {res['median_abs_move_by_perturbation'][name]:.1e} | {res['pairs_moved_by_perturbation'][name]} |")
    big = sorted([p for p in res["pairs"] if p["max_move"] is not None and p["max_move"] > 0.01],
                 key=lambda p: -p["max_move"])
    if big:
        print("\n| sample (δ, α, β) | seed | g base | largest move | path sd | seed sd |\n| --- | --- | --- | --- | --- | --- |")
        for p in big:
            print(f"| ({', '.join(f'{v:.3f}' for v in p['params'])}) | {p['seed']} | {p['g_base']:.4f} | "
                  f"{p['max_move']:.4f} | {p['path_sd']:.4f} | {p['seed_sd']:.4f} |")


# ------------------------------------------------------------------------------------- helpers
def _settings_dict(s: Settings) -> dict:
    import dataclasses

    return dataclasses.asdict(s)


def _nan_to_none(a: np.ndarray):
    return [[None if not np.isfinite(v) else float(v) for v in row] for row in np.atleast_2d(a)]


def _none_to_nan(a) -> np.ndarray:
    return np.array([[np.nan if v is None else v for v in row] for row in a], dtype=float)


def _f(v):
    return None if not np.isfinite(v) else float(v)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "results" / "fidelity.json")
    ap.add_argument("--seeds-small", type=int, default=64, help="seeds per A2 point at 91 cells")
    ap.add_argument("--seeds-large", type=int, default=16, help="seeds per A2 point at the large size")
    ap.add_argument("--rings-large", type=int, default=10)
    ap.add_argument("--sobol-N", type=int, default=4, help="Saltelli base points (6 N samples) for the path noise")
    ap.add_argument("--pair-seeds", type=int, default=4)
    ap.add_argument("--var-seeds", type=int, default=16, help="seeds per sample for the seed variance")
    ap.add_argument("--stages", default="a2_small,path,a2_large")
    ap.add_argument("--recompute", action="store_true")
    args = ap.parse_args(argv)

    args.out.parent.mkdir(parents=True, exist_ok=True)
    old = json.loads(args.out.read_text()) if args.out.exists() and not args.recompute else {}
    doc = {"benchmark": "fidelity", "machine": machine(), "jax": jax.__version__,
           "command": "python benchmarks/fidelity.py " + " ".join(argv if argv is not None else sys.argv[1:]),
           "stages": dict(old.get("stages", {}))}
    configs = {
        "a2_small": {"rings": 5, "n_seeds": args.seeds_small},
        "a2_large": {"rings": args.rings_large, "n_seeds": args.seeds_large},
        "path": {"sobol_N": args.sobol_N, "pair_seeds": args.pair_seeds, "var_seeds": args.var_seeds, "d": 0.5, "rings": 5},
    }

    def save():
        tmp = args.out.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(doc, indent=1))
        tmp.replace(args.out)

    t0 = time.perf_counter()
    for name in [s for s in args.stages.split(",") if s]:
        cfg = configs[name]
        prev = doc["stages"].get(name)
        if prev is not None and prev.get("config") == cfg:
            print(f"{name}: reused from {args.out}", flush=True)
            continue
        print(f"{name}: {cfg}", flush=True)
        t = time.perf_counter()
        data = a2_stage(**cfg) if name.startswith("a2") else path_stage(**cfg)
        doc["stages"][name] = {"config": cfg, "data": data, "seconds_total": time.perf_counter() - t}
        save()

    rows = []
    for name in ("a2_small", "a2_large"):
        if name in doc["stages"]:
            rows += a2_table(doc["stages"][name]["data"])
    doc["a2"] = rows
    if rows:
        print_a2(rows)
        print("\nmean below A2 by more than 2 se: " + (", ".join(
            f"{r['n_cells']} cells α={r['alpha']} d={r['d']}" for r in rows if r["margin_se"] < -2) or "nowhere"))
        png = args.out.with_name("fidelity_a2.png")
        plot_a2(rows, png)
        print(f"figure: {png}")
    if "path" in doc["stages"]:
        doc["path_noise"] = path_analysis(doc["stages"]["path"]["data"])
        print_path(doc["path_noise"], doc["stages"]["path"]["data"])
    doc["seconds_this_run"] = time.perf_counter() - t0
    doc["seconds_simulating"] = sum(s.get("seconds_total", 0.0) for s in doc["stages"].values())
    save()
    print(f"\nwrote {args.out} ({doc['seconds_this_run']:.0f} s this run, "
          f"{doc['seconds_simulating']:.0f} s of simulation in all stages)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
