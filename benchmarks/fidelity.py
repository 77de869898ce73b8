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

    .venv/bin/python -m benchmarks.fidelity [--out benchmarks/results/fidelity.json]

prints markdown tables, writes the JSON (machine, JAX version, settings, seeds, every per-seed
g and status) and the figure ``fidelity_a2.png`` beside it. Stages already in the JSON with the
same configuration, computed by the same physics code (their ``code_fingerprint``,
:func:`jaxpd.studies.fingerprint.fingerprint`), are reused (``--recompute`` reruns them), so the
figure and the tables can be redrawn without simulating.
"""

from __future__ import annotations

if __name__ == "__main__" and not __package__:  # run as a file: its imports name the package
    raise SystemExit("run it from the repository root as: python -m benchmarks.fidelity")

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np

import jaxpd
import jaxpd.studies.sobol
from benchmarks import tables
from benchmarks.common import write_record
from jaxpd import Settings
from jaxpd.model.deformation import a2
from jaxpd.model.packing import hex_lattice, n_cells_for_rings
from jaxpd.studies.fingerprint import fingerprint
from jaxpd.studies.runner import RunOptions
from jaxpd.studies.seeds import finite_mean, masked_moments, seed_mean, seed_stats, standard_error
from jaxpd.studies.sweeps import a2_margin, cached_study

DELTA, BETA = 1.08, 0.5
ALPHAS = (0.3, 0.5)
DS = (0.3, 0.5, 0.7, 0.9)


# --------------------------------------------------------------------------------------- A2
def a2_stage(rings: int, n_seeds: int, packing: str = "hex", seed0: int = 0, cache: Path | None = None) -> dict:
    """g [R, len(ALPHAS)] per d at one size and packing; seeds ``seed0 .. seed0 + n_seeds − 1``,
    resumable through :func:`jaxpd.studies.sweeps.cached_study` studies under ``cache`` (a folder per
    study, keyed by its arguments and the physics code)."""
    n = n_cells_for_rings(rings)
    seeds = list(range(seed0, seed0 + n_seeds))
    samples = np.array([[DELTA, a, BETA] for a in ALPHAS])
    settings = Settings(rings=rings, packing=packing)
    out = {
        "rings": rings,
        "n_cells": n,
        "packing": packing,
        "seeds": seeds,
        "alphas": list(ALPHAS),
        "ds": list(DS),
        "delta": DELTA,
        "beta": BETA,
        "settings": _settings_dict(settings),
        "g": {},
        "status": {},
        "seconds": {},
        "layout": None,
    }
    for d in DS:
        t = time.perf_counter()
        run = RunOptions(chunk_size=32, progress=False)
        study = cached_study(samples, seeds, d, settings, cache, f"a2_{packing}_r{rings}_d{d}", run)
        g = np.asarray(study.data["g"], dtype=float)
        status = np.asarray(study.data["status"], dtype=int)
        out["g"][str(d)] = nan_to_none(g)
        out["status"][str(d)] = status.tolist()
        out["seconds"][str(d)] = time.perf_counter() - t
        out["layout"] = study.layout
        print(
            f"  {packing} rings {rings}, d = {d}: {g.size} simulations in {out['seconds'][str(d)]:.1f} s, "
            f"{int((status != 0).sum())} not converged",
            flush=True,
        )
    return out


def extend_a2(prev: dict, rings: int, n_seeds: int, packing: str, cache: Path | None) -> dict:
    """An A2 stage of ``n_seeds`` seeds from ``prev`` (the same points with seeds ``0 … k − 1``):
    only the seeds ``k …`` are simulated (seeds are independent), then the rows are joined."""
    k = len(prev["seeds"])
    if k >= n_seeds:
        return prev
    more = a2_stage(rings, n_seeds - k, packing, seed0=k, cache=cache)
    out = dict(prev, seeds=prev["seeds"] + more["seeds"], layout=more["layout"])
    for key in ("g", "status"):
        out[key] = {d: prev[key][d] + more[key][d] for d in prev[key]}
    out["seconds"] = {d: prev["seconds"][d] + more["seconds"][d] for d in prev["seconds"]}
    return out


def fig6_stage(folder: Path, packing: str) -> dict:
    """The Fig. 6 curves of a finished ``jaxpd sweep --figure 6 --packing PACKING`` (its sweep.json),
    with every seed's g and status (the dying subsets of a seed are nested across d and shared
    across α, so the points of a curve are paired)."""
    doc = json.loads((Path(folder) / "sweep.json").read_text())
    f6 = doc["fig6"]
    keep = ("alpha", "x", "mean", "std", "n_ok", "n_failed", "g_per_seed", "status_per_seed")
    return {
        "packing": packing,
        "folder": str(folder),
        "n_cells": f6["n_cells"],
        "dim": f6.get("dim", 2),
        "ds": f6["ds"],
        "d_effective": f6["d_effective"],
        "alphas": f6["alphas"],
        "delta": f6["delta"],
        "beta": f6["beta"],
        "seeds": f6["seeds"],
        "curves": [{k: c[k] for k in keep} for c in f6["curves"]],
        "n_failed": f6["n_failed"],
        "surrogate": f6.get("surrogate"),
    }


def a2_from_fig6(stage: dict, rings: int | None = None) -> dict:
    """The A2 points (α of :data:`ALPHAS` × d of :data:`DS` where the sweep has them) of a
    :func:`fig6_stage`, laid out as an :func:`a2_stage` (``g``/``status`` per d, (R, len(alphas)))."""
    ds = [d for d in DS if any(abs(d - x) < 1e-9 for x in stage["ds"])]
    curves = [c for a in ALPHAS for c in stage["curves"] if abs(c["alpha"] - a) < 1e-9]
    cols = [next(i for i, x in enumerate(stage["ds"]) if abs(d - x) < 1e-9) for d in ds]
    out = {
        "rings": rings,
        "n_cells": stage["n_cells"],
        "dim": stage["dim"],
        "packing": stage["packing"],
        "seeds": stage["seeds"],
        "alphas": [c["alpha"] for c in curves],
        "ds": ds,
        "g": {},
        "status": {},
    }
    for d, j in zip(ds, cols):
        out["g"][str(d)] = [[c["g_per_seed"][r][j] for c in curves] for r in range(len(stage["seeds"]))]
        out["status"][str(d)] = [[c["status_per_seed"][r][j] for c in curves] for r in range(len(stage["seeds"]))]
    return out


def fig6_trends(stage: dict) -> dict:
    """Fig. 6's statements, measured on every curve: g falls as d grows (each step down or within
    2 se, paired seed by seed), α = 1 (removal without shrinkage) against A1 (g = 0), and every
    point's margin above A2 at the effective fraction in standard errors
    (:func:`jaxpd.studies.sweeps.a2_margin`)."""
    dim = stage["dim"]
    x = np.asarray(stage["d_effective"], float)
    out = {
        "n_cells": stage["n_cells"],
        "n_seeds": len(stage["seeds"]),
        "dim": dim,
        "alphas": stage["alphas"],
        "d_effective": x.tolist(),
        "curves": {},
    }
    for c in stage["curves"]:
        g = _none_to_nan(c["g_per_seed"])  # (R, n_d)
        g = np.where(np.asarray(c["status_per_seed"]) == 0, g, np.nan)
        step, step_se = _paired_mean(np.diff(g, axis=1))  # the same seed at neighbouring d
        mean, se = _paired_mean(g)
        _, margin, z = a2_margin(x, mean, se, dim)
        seen = np.isfinite(step) & np.isfinite(step_se)
        z = np.where(np.isfinite(z), z, np.inf)  # the point nearest A2 is the smallest z that is defined
        near, far = int(np.argmin(z)), int(np.nanargmax(np.where(np.isfinite(mean), np.abs(mean), -np.inf)))
        out["curves"][str(c["alpha"])] = {
            "mean": mean.tolist(),
            "se": se.tolist(),
            "margin_a2": margin.tolist(),  # NaN: null in the JSON
            "n_ok": np.sum(np.isfinite(g), axis=0).tolist(),
            "falls_with_d": bool(np.all(step[seen] < 2 * step_se[seen])),
            "rises_2se": int(np.sum(step[seen] > 2 * step_se[seen])),
            "below_a2_2se": int(np.sum(margin[np.isfinite(z)] < -2 * se[np.isfinite(z)])),
            "min_margin": [float(margin[near]), float(se[near]), float(x[near])],
            "max_abs_a1": [float(abs(mean[far])), float(se[far])],
        }
    return out


def _paired_mean(values):
    """:func:`jaxpd.studies.seeds.finite_mean` over the leading (seed) axis, NaN where fewer than
    one (mean) or two (standard error) entries are finite."""
    mean, se, n = finite_mean(values)
    return np.where(n > 0, mean, np.nan), np.where(n > 1, se, np.nan)


def _seed_variance(g, at_least: int = 2):
    """The variance (ddof 1) over the leading (seed) axis of the finite entries of ``g``
    (:func:`jaxpd.studies.seeds.masked_moments`), NaN where fewer than ``at_least`` are finite."""
    _, var, n = masked_moments(g, np.isfinite(g))
    return np.where(n >= at_least, var, np.nan)


def a2_table(stage: dict) -> list[dict]:
    """One row per (d, α) of an A2 stage: the seed mean of the converged seeds ± its standard error
    and its margin above A2 at the effective fraction ``round(d N) / N`` of dying cells (the
    fraction the simulations use, :func:`jaxpd.model.scene.dying_for`) in ``dim`` dimensions
    (:func:`jaxpd.studies.seeds.seed_stats`, :func:`jaxpd.studies.sweeps.a2_margin`)."""
    rows = []
    n_cells, dim = stage["n_cells"], stage.get("dim", 2)
    for d in stage["ds"]:
        g = _none_to_nan(stage["g"][str(d)])
        status = np.asarray(stage["status"][str(d)])
        for k, a in enumerate(stage["alphas"]):
            mean, std, n, _ = (float(v) for v in seed_stats(g[:, k], status[:, k]))
            n = int(n)
            se = float(standard_error(std, n))
            ref, margin, z = (float(v) for v in a2_margin(round(d * n_cells) / n_cells, mean, se, dim))
            rows.append(
                {
                    "packing": stage.get("packing", "hex"),
                    "rings": stage["rings"],
                    "n_cells": n_cells,
                    "dim": dim,
                    "alpha": a,
                    "d": d,
                    "mean": mean,
                    "se": se,
                    "std": std,
                    "n_ok": n,
                    "n_seeds": int(len(status)),
                    "a2": ref,
                    "margin": margin,
                    "margin_se": z,
                }
            )
    return rows


def print_a2(rows: list[dict]) -> None:
    print("\n| packing | cells | α | d | mean g ± se | converged / seeds | A2 | mean − A2 | margin (se) |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for r in rows:
        print(
            f"| {r['packing']} | {r['n_cells']} | {r['alpha']} | {r['d']} | {r['mean']:.4f} ± {r['se']:.4f} | "
            f"{r['n_ok']} / {r['n_seeds']} | {r['a2']:.4f} | {r['margin']:+.4f} | {r['margin_se']:+.1f} |"
        )


def plot_a2(rows: list[dict], path: Path) -> None:
    """g and its margin above A2 against d, one column per packing, one line per size and α."""
    from matplotlib.figure import Figure

    packings = list(dict.fromkeys(r["packing"] for r in rows))
    fig = Figure(figsize=(5.6 * len(packings), 8), layout="constrained")
    axes = np.asarray(fig.subplots(2, len(packings), squeeze=False))
    dd = np.linspace(0, 0.95, 200)
    colours = {0.3: "tab:red", 0.5: "tab:blue"}
    sizes = sorted({r["n_cells"] for r in rows})
    markers = dict(zip(sizes, "osD^"))
    for col, packing in enumerate(packings):
        ax, bx = axes[0, col], axes[1, col]
        dim = next(r.get("dim", 2) for r in rows if r["packing"] == packing)
        root = "\\sqrt{1-d}" if dim == 2 else "\\sqrt[3]{1-d}"
        ax.plot(dd, a2(dd, dim=dim), color="k", lw=1.2, label=f"A2: ${root}-1$")
        ax.axhline(0, color="0.6", lw=0.8, ls=":", label="A1: $g = 0$")
        bx.axhline(0, color="k", lw=1.2, label="A2")
        for i, n in enumerate(sizes):
            for a in ALPHAS:
                sel = [r for r in rows if r["packing"] == packing and r["n_cells"] == n and r["alpha"] == a]
                if not sel:
                    continue
                d = np.array([r["d"] for r in sel])
                x = d + (i - 0.5) * 0.012 + (0.006 if a == 0.5 else -0.006)
                m, se = np.array([r["mean"] for r in sel]), np.array([r["se"] for r in sel])
                style = dict(
                    color=colours[a],
                    marker=markers[n],
                    ms=5,
                    capsize=3,
                    lw=1,
                    ls="-" if i == 0 else "--",
                    mfc=colours[a] if i == 0 else "white",
                )
                lab = f"α = {a}, {n} cells ({sel[0]['n_seeds']} seeds)"
                ax.errorbar(x, m, yerr=2 * se, label=lab, **style)
                bx.errorbar(x, [r["margin"] for r in sel], yerr=2 * se, label=lab, **style)
        ax.set(
            xlabel="fraction of dying cells d",
            ylabel="population growth g",
            xlim=(0.2, 1.0),
            title=f"{packing} packing: g against d (δ = {DELTA}, β = {BETA}), mean ± 2 se",
        )
        bx.set(
            xlabel="fraction of dying cells d",
            ylabel="g − A2",
            xlim=(0.2, 1.0),
            title="margin above A2, mean ± 2 se (below 0: shrinks more than the lost volume)",
        )
        for axis in (ax, bx):
            axis.title.set_fontsize(9)
            axis.legend(fontsize=7, loc="lower left" if axis is ax else "best")
    fig.savefig(path, dpi=120)


# ---------------------------------------------------------------------------------- path noise
def rotation(deg: float) -> np.ndarray:
    t = np.deg2rad(deg)
    return np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]])


PERTURBATIONS = ("rotate_1deg", "rotate_2deg", "rotate_3deg", "density_margin_1.6", "queue_lanes_8")


def path_stage(sobol_N: int, pair_seeds: int, var_seeds: int, d: float, rings: int, packing: str = "hex") -> dict:
    samples = np.asarray(jaxpd.studies.sobol.sample(sobol_N), dtype=float)
    n = n_cells_for_rings(rings)
    base_settings = Settings(rings=rings, packing=packing)
    out = {
        "sobol_N": sobol_N,
        "samples": samples.tolist(),
        "d": d,
        "rings": rings,
        "n_cells": n,
        "packing": packing,
        "pair_seeds": list(range(pair_seeds)),
        "var_seeds": list(range(var_seeds)),
        "settings": _settings_dict(base_settings),
        "runs": {},
        "seconds": {},
    }

    def record(name, batch, t):
        out["runs"][name] = {
            "g": nan_to_none(np.asarray(batch.result.g, dtype=float)),
            "status": np.asarray(batch.result.status, dtype=int).tolist(),
            "layout": batch.layout,
        }
        out["seconds"][name] = time.perf_counter() - t
        st = np.asarray(batch.result.status)
        print(
            f"  {name}: {st.size} simulations in {out['seconds'][name]:.1f} s, {int((st != 0).sum())} not converged",
            flush=True,
        )

    # the base run holds the seed-variance seeds; its first pair_seeds rows are the pairs' base
    t = time.perf_counter()
    record(
        "base", jaxpd.simulate_batch(samples, jaxpd.noises_for_seeds(out["var_seeds"], n, d, packing), base_settings), t
    )
    noises = jaxpd.noises_for_seeds(out["pair_seeds"], n, d, packing)
    for deg in (1, 2, 3):
        t = time.perf_counter()
        if noises.positions is None:  # the lattice, rotated
            run = jaxpd.simulate_batch(samples, noises, base_settings, positions=hex_lattice(rings) @ rotation(deg).T)
        else:  # every seed's own packing, rotated
            run = jaxpd.simulate_batch(
                samples, noises._replace(positions=noises.positions @ rotation(deg).T), base_settings
            )
        record(f"rotate_{deg}deg", run, t)
    t = time.perf_counter()
    record(
        "density_margin_1.6",
        jaxpd.simulate_batch(samples, noises, dataclasses.replace(base_settings, density_margin=1.6)),
        t,
    )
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
    stack = np.stack(runs)  # [1 + K, P, C]
    complete = np.all(np.isfinite(stack), axis=0)  # [P, C] pairs with every run converged
    path_var = np.where(complete, np.var(np.where(complete, stack, 0.0), axis=0, ddof=1), np.nan)
    path_sd = np.sqrt(path_var)
    delta = stack[1:] - stack[0]  # [K, P, C]
    max_move = np.where(complete, np.max(np.abs(np.where(complete, delta, 0.0)), axis=0), np.nan)
    # seed variance per sample over the var seeds (converged ones)
    C = base_all.shape[1]
    seed_var = _seed_variance(base_all, at_least=3)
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
    per_pert_median = {
        name: float(np.nanmedian(np.abs(np.where(complete, delta[k], np.nan)))) for k, name in enumerate(PERTURBATIONS)
    }
    pairs = []
    for p in range(P):
        for c in range(C):
            pairs.append(
                {
                    "sample": c,
                    "seed": stage["pair_seeds"][p],
                    "params": samples[c, :3].tolist(),
                    "g_base": _f(stack[0, p, c]),
                    "g_perturbed": {name: _f(stack[k + 1, p, c]) for k, name in enumerate(PERTURBATIONS)},
                    "path_sd": _f(path_sd[p, c]),
                    "max_move": _f(max_move[p, c]),
                    "seed_sd": _f(np.sqrt(seed_var[c])),
                    "seed_n": int(seed_n[c]),
                }
            )
    return {
        "pairs_total": int(P * C),
        "pairs_complete": int(complete.sum()),
        "samples_used": int(use.sum()),
        "mean_path_var": float(np.nanmean(pv_sample[use])),
        "mean_seed_var": float(np.nanmean(seed_var[use])),
        "median_path_sd": float(np.nanmedian(path_sd)),
        "median_seed_sd": float(np.nanmedian(np.sqrt(seed_var))),
        "share": share,
        "share_se_bootstrap": float(np.std(boots, ddof=1)),
        "share_ci95_bootstrap": [float(np.quantile(boots, 0.025)), float(np.quantile(boots, 0.975))],
        "bootstrap": f"{n_boot} resamples of the {int(use.sum())} samples (each with all its pairs)",
        "largest_move": float(max_move[worst]),
        "largest_move_pair": {
            "sample": int(worst[1]),
            "seed": stage["pair_seeds"][int(worst[0])],
            "params": samples[worst[1], :3].tolist(),
        },
        "pairs_moved_over_0.01": int(moved.sum()),
        "pairs_moved_by_perturbation": per_pert_moved,
        "median_abs_move_by_perturbation": per_pert_median,
        "path_sd_over_seed_sd_median": float(np.nanmedian(path_sd / np.sqrt(seed_var)[None, :])),
        "pairs": pairs,
    }


def print_path(res: dict, stage: dict) -> None:
    print(
        f"\nPath noise: {res['pairs_complete']} of {res['pairs_total']} (sample, seed) pairs converged in all "
        f"{1 + len(PERTURBATIONS)} runs; seed variance over {len(stage['var_seeds'])} seeds per sample, "
        f"{res['samples_used']} samples, {stage['n_cells']} cells, d = {stage['d']}"
    )
    print("\n| quantity | value |\n| --- | --- |")
    print(f"| mean path-noise variance | {res['mean_path_var']:.3e} |")
    print(f"| mean seed variance | {res['mean_seed_var']:.3e} |")
    lo, hi = res["share_ci95_bootstrap"]
    print(
        f"| share (path / seed) | {res['share']:.2e} ± {res['share_se_bootstrap']:.2e} (95% bootstrap {lo:.2e}–{hi:.2e}) |"
    )
    print(f"| median path sd / median seed sd | {res['median_path_sd']:.2e} / {res['median_seed_sd']:.3f} |")
    print(f"| median of path sd / seed sd per pair | {res['path_sd_over_seed_sd_median']:.2e} |")
    w = res["largest_move_pair"]
    print(
        f"| largest move of any pair | {res['largest_move']:.2e} (sample {w['sample']}, seed {w['seed']}, "
        f"(δ, α, β) = ({', '.join(f'{v:.3f}' for v in w['params'])})) |"
    )
    print(f"| pairs moving > 0.01 under some perturbation | {res['pairs_moved_over_0.01']} / {res['pairs_complete']} |")
    print("\n| perturbation | median abs move | pairs moving > 0.01 |\n| --- | --- | --- |")
    for name in PERTURBATIONS:
        print(
            f"| {name} | {res['median_abs_move_by_perturbation'][name]:.1e} | {res['pairs_moved_by_perturbation'][name]} |"
        )
    big = sorted(
        [p for p in res["pairs"] if p["max_move"] is not None and p["max_move"] > 0.01], key=lambda p: -p["max_move"]
    )
    if big:
        print(
            "\n| sample (δ, α, β) | seed | g base | largest move | path sd | seed sd |\n| --- | --- | --- | --- | --- | --- |"
        )
        for p in big:
            print(
                f"| ({', '.join(f'{v:.3f}' for v in p['params'])}) | {p['seed']} | {p['g_base']:.4f} | "
                f"{p['max_move']:.4f} | {p['path_sd']:.4f} | {p['seed_sd']:.4f} |"
            )


# ------------------------------------------------------------------------------------- helpers
def _settings_dict(s: Settings) -> dict:
    import dataclasses

    return dataclasses.asdict(s)


def nan_to_none(a: np.ndarray):
    """Rows of ``a`` as JSON lists, ``None`` where a value is not finite."""
    return [[None if not np.isfinite(v) else float(v) for v in row] for row in np.atleast_2d(a)]


def _none_to_nan(a) -> np.ndarray:
    return np.array([[np.nan if v is None else v for v in row] for row in a], dtype=float)


def _f(v):
    return None if not np.isfinite(v) else float(v)


# ------------------------------------------------------------------------------------- packings
def plot_packings(path: Path, rings=(5, 10), seeds=(0, 1)) -> dict:
    """The hexagonal lattice and disordered packings (seeds ``seeds``) at each size, every cell
    drawn at radius r0 and coloured by its horizon partners at δ = 1.08, β = 0.5 (the largest
    initial size). Returns the packings' statistics (:func:`jaxpd.model.packing.packing_stats`)."""
    from matplotlib.collections import PatchCollection
    from matplotlib.figure import Figure
    from matplotlib.patches import Circle

    from jaxpd.model.neighbours import horizon
    from jaxpd.model.packing import disordered_packing, packing_stats

    r0 = Settings().material.r0
    reach = float(horizon(np.cbrt(1.0 + BETA), DELTA, r0))
    scenes = [(f"hex, {n_cells_for_rings(r)} cells", hex_lattice(r, r0)) for r in rings]
    scenes += [
        (f"disordered seed {s}, {n_cells_for_rings(r)} cells", disordered_packing(s, n_cells_for_rings(r), r0))
        for r in rings
        for s in seeds
    ]
    fig = Figure(figsize=(3.2 * len(scenes) / 2, 6.6), layout="constrained")
    axes = np.asarray(fig.subplots(2, len(scenes) // 2)).T.ravel()
    stats = {}
    for ax, (title, y) in zip(axes, scenes):
        st = packing_stats(y, r0, reach)
        stats[title] = st
        d = np.sqrt(np.sum((y[:, None] - y[None]) ** 2, axis=-1))
        partners = np.sum(d < reach, axis=1) - 1
        coll = PatchCollection([Circle(p, r0) for p in y], cmap="viridis", edgecolor="k", linewidth=0.3)
        coll.set_array(partners)
        coll.set_clim(0, 8)
        ax.add_collection(coll)
        ax.set_xlim(y[:, 0].min() - 2 * r0, y[:, 0].max() + 2 * r0)
        ax.set_ylim(y[:, 1].min() - 2 * r0, y[:, 1].max() + 2 * r0)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_title(
            f"{title}\npartners {st['partners_mean']:.2f} (min {st['partners_min']}), "
            f"min gap {st['min_distance_over_2r0']:.3f}·2r0",
            fontsize=8,
        )
    fig.colorbar(coll, ax=list(axes), shrink=0.6, label="horizon partners (δ = 1.08, β = 0.5)")
    fig.savefig(path, dpi=110)
    return stats


# ------------------------------------------------------------------------------ Sobol, hex vs disordered
def sobol_stage(folder: Path, packing: str) -> dict:
    """The indices of a finished ``jaxpd sobol --packing PACKING --out FOLDER`` study (its
    ``g.npz``), both methods, with the per-seed g kept so the tables can be redrawn."""
    with np.load(Path(folder) / "g.npz") as f:
        g, status, samples, seeds = (np.asarray(f[k]) for k in ("g", "status", "samples", "seeds"))
    info = json.loads((Path(folder) / "indices.json").read_text())
    return {
        "packing": packing,
        "folder": str(folder),
        "N": info["N"],
        "R": info["R"],
        "d": info["d"],
        "n_cells": info["n_cells"],
        "layout": info.get("layout"),
        "simulation_seconds": info["simulation_seconds"],
        "samples": samples.tolist(),
        "seeds": seeds.tolist(),
        "g": nan_to_none(np.where(status == 0, g, np.nan)),
        "status": status.tolist(),
    }


def sobol_indices(stage: dict) -> dict:
    """Method 1 and Method 2 first-order and total indices with their 95% half-widths."""
    g = _none_to_nan(stage["g"])
    out = {}
    for method, fn in (
        ("method1", jaxpd.studies.sobol.analyze_method1),
        ("method2", jaxpd.studies.sobol.analyze_method2),
    ):
        r = fn(g)
        out[method] = {
            name: {k: float(r[k][name]) for k in ("S1", "S1_conf", "ST", "ST_conf")}
            for name in jaxpd.studies.sobol.NAMES
        }
    out["mean_seed_variance"] = float(np.nanmean(_seed_variance(g)))  # at a sample, over seeds
    out["variance_of_seed_means"] = float(np.nanvar(seed_mean(g), ddof=1))
    out["variance_per_seed"] = float(np.nanmean(np.nanvar(g, axis=1, ddof=1)))
    return out


def print_sobol(res: dict) -> None:
    print("\n| index | " + " | ".join(f"{p} Method 2 | {p} Method 1" for p in res) + " |")
    print("| --- |" + " --- | --- |" * len(res))
    for name in jaxpd.studies.sobol.NAMES:
        for kind in ("S1", "ST"):
            cells = []
            for p in res:
                for m in ("method2", "method1"):
                    v = res[p][m][name]
                    cells.append(f"{v[kind]:.2f} ± {v[kind + '_conf']:.2f}")
            print(f"| {kind[:1]}{'_T' if kind == 'ST' else ''} {name} | " + " | ".join(cells) + " |")
    print(
        "\n| packing | mean variance over seeds (at a sample) | variance of the seed means | variance over samples "
        "(per seed) |\n| --- | --- | --- | --- |"
    )
    for p, r in res.items():
        print(
            f"| {p} | {r['mean_seed_variance']:.2e} | {r['variance_of_seed_means']:.2e} | {r['variance_per_seed']:.2e} |"
        )


# ------------------------------------------------------------------------------------- Fig. 5 trends
def _made(folder: Path, holds: str, command: list) -> Path:
    """``folder``, after running ``jaxpd COMMAND --out FOLDER`` into it when it lacks ``holds``
    (the commands resume from their own checkpoints)."""
    if not (folder / holds).exists():
        from jaxpd.cli import main as jaxpd_main

        print(f"  jaxpd {' '.join(command)} --out {folder}", flush=True)
        if jaxpd_main([*command, "--out", str(folder)]) != 0:
            raise SystemExit(f"jaxpd {' '.join(command)} --out {folder} failed")
    return folder


def fig5_stage(folder: Path, packing: str) -> dict:
    """The Fig. 5 curves of a finished ``jaxpd sweep --figure 5 --packing PACKING`` (its sweep.json),
    with every seed's g (the seeds are common to every point, so the effects are paired)."""
    doc = json.loads((Path(folder) / "sweep.json").read_text())
    f5 = doc["fig5"]
    keep = ("delta", "beta", "x", "mean", "std", "n_ok", "g_per_seed")
    return {
        "packing": packing,
        "folder": str(folder),
        "n_cells": f5["n_cells"],
        "d": f5["d"],
        "seeds": f5["seeds"],
        "alphas": f5["alphas"],
        "delta_curves": [{k: c[k] for k in keep if k in c} for c in f5["delta_curves"]],
        "beta_curves": [{k: c[k] for k in keep if k in c} for c in f5["beta_curves"]],
    }


def fig5_trends(stage: dict) -> dict:
    """The paper's three Fig. 5 statements, measured: g rises with α (to 0 at α = 1, β = 0);
    larger δ shrinks more; larger β shrinks more. For the last two, the difference of the
    extreme curves at every α with its standard error, and at how many α it has the paper's sign
    by more than 2 standard errors. Where the stage holds every seed's g, the differences are
    paired seed by seed (the same seeds at every point), and ``effect`` is the difference averaged
    over the α, per seed, then its mean ± standard error over the seeds."""

    def curve(kind, value):
        c = next(c for c in stage[f"{kind}_curves"] if c[kind] == value)
        m, s, n = (np.asarray(c[k], float) for k in ("mean", "std", "n_ok"))
        return m, standard_error(s, n)

    def per_seed(kind, value):
        c = next(c for c in stage[f"{kind}_curves"] if c[kind] == value)
        return None if "g_per_seed" not in c else np.asarray(c["g_per_seed"], float)  # (R, len(alphas))

    out = {"n_cells": stage["n_cells"], "n_seeds": len(stage["seeds"]), "alphas": stage["alphas"]}
    rising = [
        bool(np.all(np.diff(curve(k, c[k])[0]) > -2 * np.hypot(curve(k, c[k])[1][1:], curve(k, c[k])[1][:-1])))
        for k in ("delta", "beta")
        for c in stage[f"{k}_curves"]
    ]
    m0, s0 = curve("beta", 0.0)
    out["rises_with_alpha"] = all(rising)
    out["g_at_alpha1_beta0"] = [float(m0[-1]), float(s0[-1])]
    for kind in ("delta", "beta"):
        values = sorted(c[kind] for c in stage[f"{kind}_curves"])
        (lo_m, lo_s), (hi_m, hi_s) = curve(kind, values[0]), curve(kind, values[-1])
        diff, se = hi_m - lo_m, np.hypot(hi_s, lo_s)
        lo_g, hi_g = per_seed(kind, values[0]), per_seed(kind, values[-1])
        paired = lo_g is not None
        if paired:
            d = hi_g - lo_g  # (R, len(alphas)); NaN where either run failed
            diff, se = _paired_mean(d)
            avg = _paired_mean(d.T)[0]  # per seed, the difference averaged over the α
            effect = [float(v) for v in _paired_mean(avg[np.isfinite(avg)])]
        else:
            effect = [float(np.mean(diff)), float(np.sqrt(np.sum(se**2)) / len(se))]
        out[kind] = {
            "low": values[0],
            "high": values[-1],
            "difference": diff.tolist(),
            "se": se.tolist(),
            "more_shrinkage_2se": int(np.sum(diff < -2 * se)),
            "less_shrinkage_2se": int(np.sum(diff > 2 * se)),
            "mean_difference": float(np.mean(diff)),
            "effect": effect,
            "paired": paired,
        }
    return out


def print_fig5(res: dict) -> None:
    print(
        "\n| packing | cells, seeds | g rises with α | g at α = 1, β = 0 | δ 1.15 − 1.01: mean, α with more / less "
        "shrinkage (2 se) | β 1 − 0: mean, α with more / less shrinkage (2 se) |\n| --- | --- | --- | --- | --- | --- |"
    )
    for p, r in res.items():
        cells = [
            f"{r[k]['mean_difference']:+.3f}, {r[k]['more_shrinkage_2se']} / {r[k]['less_shrinkage_2se']} of "
            f"{len(r['alphas'])}"
            for k in ("delta", "beta")
        ]
        print(
            f"| {p} | {r['n_cells']}, {r['n_seeds']} | {'yes' if r['rises_with_alpha'] else 'no'} | "
            f"{r['g_at_alpha1_beta0'][0]:+.4f} ± {r['g_at_alpha1_beta0'][1]:.4f} | {cells[0]} | {cells[1]} |"
        )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "results" / "fidelity.json")
    ap.add_argument("--seeds", type=int, default=64, help="seeds per A2 point")
    ap.add_argument("--rings-small", type=int, default=5)
    ap.add_argument("--rings-large", type=int, default=10)
    ap.add_argument("--sobol-N", type=int, default=4, help="Saltelli base points (6 N samples) for the path noise")
    ap.add_argument("--pair-seeds", type=int, default=4)
    ap.add_argument("--var-seeds", type=int, default=16, help="seeds per sample for the seed variance")
    ap.add_argument(
        "--sobol-hex",
        type=Path,
        default=Path("out/sobol_n128_r4"),
        help="folder of `jaxpd sobol --N 128 --R 4 --packing hex` (run into it if it holds none)",
    )
    ap.add_argument(
        "--sobol-disordered",
        type=Path,
        default=Path("out/sobol_n128_r4_disordered"),
        help="folder of `jaxpd sobol --N 128 --R 4 --packing disordered` (run into it if it holds none)",
    )
    ap.add_argument("--fig5-seeds", type=int, default=200, help="seeds per Fig. 5 point (the paper's 200)")
    ap.add_argument("--fig5-rings", type=int, default=5, help="rings of the Fig. 5 scene (5: 91 cells)")
    ap.add_argument(
        "--sweep5-hex",
        type=Path,
        default=Path("out/sweep5_hex_r5_200"),
        help="folder of `jaxpd sweep --figure 5 --rings R --seeds S --packing hex` (run into it if empty)",
    )
    ap.add_argument(
        "--sweep5-disordered",
        type=Path,
        default=Path("out/sweep5_dis_r5_200"),
        help="folder of `jaxpd sweep --figure 5 --rings R --seeds S --packing disordered` (likewise)",
    )
    ap.add_argument("--fig6-seeds", type=int, default=200, help="seeds per Fig. 6 point (the paper's 200)")
    ap.add_argument(
        "--sweep6-hex",
        type=Path,
        default=Path("out/sweep6_hex_r5_200"),
        help="folder of `jaxpd sweep --figure 6 --rings R --seeds S --packing hex` (run into it if empty); "
        "its 91-cell points give the small A2 rows",
    )
    ap.add_argument(
        "--sweep6-disordered",
        type=Path,
        default=Path("out/sweep6_dis_r5_200"),
        help="folder of `jaxpd sweep --figure 6 --rings R --seeds S --packing disordered` (likewise)",
    )
    ap.add_argument("--cache", type=Path, default=Path("out/fidelity"), help="checkpoints of the A2 studies")
    ap.add_argument(
        "--stages",
        default="fig6_hex,fig6_disordered,a2_hex_large,a2_disordered_large,"
        "path_hex,path_disordered,sobol_hex,sobol_disordered,fig5_hex,fig5_disordered",
        help="stages to run or reuse (a2_hex_small, a2_disordered_small: the 91-cell A2 points at "
        "--seeds, which the fig6 stages replace)",
    )
    ap.add_argument("--recompute", action="store_true")
    args = ap.parse_args(argv)

    args.out.parent.mkdir(parents=True, exist_ok=True)
    old = json.loads(args.out.read_text()) if args.out.exists() and not args.recompute else {}
    stages = dict(old.get("stages", {}))
    for before, after in (("a2_small", "a2_hex_small"), ("a2_large", "a2_hex_large"), ("path", "path_hex")):
        if before in stages:  # names of the hexagonal-only version of this file
            stages.setdefault(after, stages.pop(before))
            stages[after]["config"].setdefault("packing", "hex")
    doc = {"benchmark": "fidelity", "stages": stages}
    code = fingerprint()  # the physics code and jaxpd's version: a stage computed by other code is not reused
    configs = {}
    for packing in ("hex", "disordered"):
        for size, rings in (("small", args.rings_small), ("large", args.rings_large)):
            configs[f"a2_{packing}_{size}"] = {"rings": rings, "n_seeds": args.seeds, "packing": packing}
        configs[f"path_{packing}"] = {
            "sobol_N": args.sobol_N,
            "pair_seeds": args.pair_seeds,
            "var_seeds": args.var_seeds,
            "d": 0.5,
            "rings": 5,
            "packing": packing,
        }
        folder = getattr(args, f"sobol_{packing}")
        configs[f"sobol_{packing}"] = {"packing": packing, "folder": None if folder is None else str(folder)}
        folder = getattr(args, f"sweep5_{packing}")
        configs[f"fig5_{packing}"] = {
            "packing": packing,
            "folder": None if folder is None else str(folder),
            "rings": args.fig5_rings,
            "seeds": args.fig5_seeds,
        }
        folder = getattr(args, f"sweep6_{packing}")
        configs[f"fig6_{packing}"] = {
            "packing": packing,
            "folder": str(folder),
            "rings": args.rings_small,
            "seeds": args.fig6_seeds,
        }

    def save():
        write_record(args.out, doc, argv)

    t0 = time.perf_counter()
    for name in [s for s in args.stages.split(",") if s]:
        cfg = configs[name]
        prev = doc["stages"].get(name)
        if prev is not None and prev.get("code_fingerprint") != code:
            prev = None
        if prev is not None and prev.get("config") == cfg:
            print(f"{name}: reused from {args.out}", flush=True)
            continue
        print(f"{name}: {cfg}", flush=True)
        t = time.perf_counter()
        if name.startswith("a2"):
            same = prev is not None and all(prev["config"].get(k) == cfg[k] for k in ("rings", "packing"))
            if same and len(prev["data"]["seeds"]) < cfg["n_seeds"]:
                data = extend_a2(prev["data"], cfg["rings"], cfg["n_seeds"], cfg["packing"], args.cache)
            else:
                data = a2_stage(cfg["rings"], cfg["n_seeds"], cfg["packing"], cache=args.cache)
        elif name.startswith("path"):
            data = path_stage(**cfg)
        elif name.startswith("fig5") or name.startswith("fig6"):
            fig = name[3]
            folder = _made(
                Path(cfg["folder"]),
                "sweep.json",
                [
                    "sweep",
                    "--figure",
                    fig,
                    "--rings",
                    str(cfg["rings"]),
                    "--seeds",
                    str(cfg["seeds"]),
                    "--packing",
                    cfg["packing"],
                ],
            )
            data = (fig5_stage if fig == "5" else fig6_stage)(folder, cfg["packing"])
        else:
            data = sobol_stage(
                _made(Path(cfg["folder"]), "g.npz", ["sobol", "--N", "128", "--R", "4", "--packing", cfg["packing"]]),
                cfg["packing"],
            )
        spent = time.perf_counter() - t + (prev.get("seconds_total", 0.0) if prev and name.startswith("a2") else 0.0)
        doc["stages"][name] = {"config": cfg, "code_fingerprint": code, "data": data, "seconds_total": spent}
        save()

    rows = []
    for packing in ("hex", "disordered"):
        small = doc["stages"].get(f"fig6_{packing}")
        if small is not None:  # the 91-cell points at the paper's count, from the Fig. 6 sweep
            rows += a2_table(a2_from_fig6(small["data"], small["config"]["rings"]))
        elif f"a2_{packing}_small" in doc["stages"]:
            rows += a2_table(doc["stages"][f"a2_{packing}_small"]["data"])
        if f"a2_{packing}_large" in doc["stages"]:
            rows += a2_table(doc["stages"][f"a2_{packing}_large"]["data"])
    doc["a2"] = rows
    if rows:
        print_a2(rows)
        print("\n" + tables.render("fidelity_a2", {"a2": rows}))
        print(
            "\nmean below A2 by more than 2 se: "
            + (
                ", ".join(
                    f"{r['packing']} {r['n_cells']} cells α={r['alpha']} d={r['d']}"
                    for r in rows
                    if r["margin_se"] < -2
                )
                or "nowhere"
            )
        )
        png = args.out.with_name("fidelity_a2.png")
        plot_a2(rows, png)
        print(f"figure: {png}")
    doc["packings"] = plot_packings(args.out.with_name("packings.png"))
    print("\n| packing | partners mean (min–max) | contacts mean | smallest gap / 2 r0 |\n| --- | --- | --- | --- |")
    for title, st in doc["packings"].items():
        print(
            f"| {title} | {st['partners_mean']:.2f} ({st['partners_min']}–{st['partners_max']}) | "
            f"{st['contacts_mean']:.2f} | {st['min_distance_over_2r0']:.4f} |"
        )
    doc["path_noise"] = {}
    for packing in ("hex", "disordered"):
        if f"path_{packing}" in doc["stages"]:
            doc["path_noise"][packing] = path_analysis(doc["stages"][f"path_{packing}"]["data"])
            print(f"\n### {packing}")
            print_path(doc["path_noise"][packing], doc["stages"][f"path_{packing}"]["data"])
    doc["sobol"] = {
        p: sobol_indices(doc["stages"][f"sobol_{p}"]["data"])
        for p in ("hex", "disordered")
        if f"sobol_{p}" in doc["stages"]
    }
    if doc["sobol"]:
        print_sobol(doc["sobol"])
    doc["fig5"] = {
        p: fig5_trends(doc["stages"][f"fig5_{p}"]["data"])
        for p in ("hex", "disordered")
        if f"fig5_{p}" in doc["stages"]
    }
    if doc["fig5"]:
        print_fig5(doc["fig5"])
    doc["fig6"] = {
        p: fig6_trends(doc["stages"][f"fig6_{p}"]["data"])
        for p in ("hex", "disordered")
        if f"fig6_{p}" in doc["stages"]
    }
    if doc["fig6"]:
        print("\n" + tables.render("fidelity_fig6", doc))
    doc["seconds_this_run"] = time.perf_counter() - t0
    doc["seconds_simulating"] = sum(s.get("seconds_total", 0.0) for s in doc["stages"].values())
    save()
    print(
        f"\nwrote {args.out} ({doc['seconds_this_run']:.0f} s this run, "
        f"{doc['seconds_simulating']:.0f} s of simulation in all stages)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
