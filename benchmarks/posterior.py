"""Coverage of the posterior of α, and what a g(d) curve identifies of (δ, α, β).

Synthetic observations from the paper's model on 37 cells (``--rings 3``) at ``d ∈ {0.3, 0.5,
0.7}``, made with seeds never used to build the model:

* **α alone** (δ = 1.08, β = 0.5): the model is ``--seeds`` seeds (0 …) on a 15-point α grid;
  ``--n-obs`` true α drawn uniformly in [0.3, 1], each simulated with 4 seeds of its own
  (observation ``j``: seeds ``10 000 + 4j … 10 000 + 4j + 3``, so no two observations share a
  seed and the coverage events are independent): one tissue (``observed_n = 1``, the first
  seed) as a single ``g`` at d = 0.5 and as the curve at the three ``d``, and the curve of the
  mean of the 4 tissues (``observed_n = 4``).
* **joint** (uniform prior on Table 1's box): the model is a ``--design``-point Sobol design ×
  ``--design-seeds`` seeds (0 …) with the one emulator (:mod:`jaxpd.inference.emulator`: GPs over
  ``(δ, α, β, d)``, Table 1's design) and the random walk; ``--joint-n-obs`` true
  (δ, α, β) drawn uniformly in the box, each with 4 seeds of its own (``20 000 + 4j …``): the
  curve of one tissue and of the mean of the 4. Per parameter: the coverage of its 90% interval
  and the posterior sd over the prior sd (near 1: not identified).

Passed when the 90% intervals of α cover the true α in 80–97% of the primary observations.
Every study is a :func:`jaxpd.studies.runner.run_study` cache under ``--cache`` (a rerun computes
nothing). Writes ``--out`` (JSON) and ``posterior_coverage.png`` beside it, prints a table.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import jax  # noqa: E402
import numpy as np

from benchmarks.common import ROOT, write_record

jax.config.update("jax_enable_x64", True)

from matplotlib.figure import Figure  # noqa: E402

from jaxpd import ParameterError, Settings, Status  # noqa: E402
from jaxpd.inference.design_posterior import JOINT_SAMPLER, posterior_from_emulator  # noqa: E402
from jaxpd.inference.emulator import emulator_from_simulations  # noqa: E402
from jaxpd.inference.observations import g_curve, joint_design  # noqa: E402
from jaxpd.inference.posterior import alpha_model, alpha_posterior  # noqa: E402
from jaxpd.io import save_figure  # noqa: E402
from jaxpd.studies.design import INPUTS as NAMES  # noqa: E402
from jaxpd.studies.runner import RunOptions  # noqa: E402
from jaxpd.studies.seeds import SeedMeans  # noqa: E402
from jaxpd.studies.sweeps import cached_study  # noqa: E402

DELTA, BETA = 1.08, 0.5
DS = (0.3, 0.5, 0.7)
OBS_SEED_1D, OBS_SEED_JOINT, K = 10_000, 20_000, 4  # observation j: seeds first + K j … first + K j + K − 1


def simulate(samples, seeds, settings, cache, tag, lanes, progress=True):
    """``g`` (R, C, D) of ``samples`` × ``seeds`` at every d of :data:`DS` (NaN: not converged)."""
    out = []
    for d in DS:
        s = cached_study(
            samples, seeds, d, settings, cache, f"{tag}-d{d:.2f}", RunOptions(lanes=lanes, progress=progress)
        )
        out.append(np.where(s.data["status"] == Status.CONVERGED, s.data["g"], np.nan))
    return np.stack(out, axis=-1)


def simulate_each(samples, first_seed, k, settings, cache, tag, lanes):
    """``g`` (k, C, D): sample ``c`` with its own ``k`` seeds ``first_seed + k c …``, so that no two
    observations share a seed (independent coverage events)."""
    out = []
    for c in range(len(samples)):
        out.append(
            simulate(
                samples[c : c + 1],
                first_seed + k * c + np.arange(k),
                settings,
                cache,
                f"{tag}-{c}",
                lanes,
                progress=False,
            )[:, 0]
        )
        print(f"\r{tag}: {c + 1}/{len(samples)} observations", end="", flush=True)
    print()
    return np.stack(out, axis=1)


def _cover(truth, ci):
    return bool(ci[0] <= truth <= ci[1])


def _rate(hits):
    hits = np.asarray(hits, bool)
    n = len(hits)
    p = hits.mean() if n else float("nan")
    return {
        "covered": int(hits.sum()),
        "n": n,
        "rate": float(p),
        "binomial_se": float(np.sqrt(p * (1 - p) / max(n, 1))),
    }


def _posterior_or_refusal(fn):
    try:
        return fn(), None
    except ParameterError as exc:
        return None, str(exc)


def alpha_study(args, settings, cache):
    grid = np.linspace(0.3, 1.0, 15)
    seeds = np.arange(args.seeds)
    samples = np.stack([np.full(15, DELTA), grid, np.full(15, BETA)], axis=1)
    model = alpha_model(SeedMeans.of(grid, DS, simulate(samples, seeds, settings, cache, "alpha-grid", args.lanes)))
    truth = np.random.default_rng(2026).uniform(0.3, 1.0, args.n_obs)
    obs = simulate_each(
        np.stack([np.full(args.n_obs, DELTA), truth, np.full(args.n_obs, BETA)], axis=1),
        OBS_SEED_1D,
        K,
        settings,
        cache,
        "alpha-obs",
        args.lanes,
    )  # (K, n_obs, 3)
    variants = {
        "single g at d=0.5, one tissue": [(j, obs[0, j, 1:2], [0.5], 1) for j in range(args.n_obs)],
        "curve g(d), one tissue": [(j, obs[0, j], list(DS), 1) for j in range(args.n_obs)],
        f"curve g(d), mean of {K} tissues": [
            (j, np.nanmean(obs[:, j], axis=0), list(DS), K) for j in range(args.n_obs)
        ],
    }
    rows, per_obs = {}, {}
    for name, items in variants.items():
        hits, widths, refused, rec = [], [], [], []
        for j, y, d, n in items:
            if not np.all(np.isfinite(y)):
                refused.append("observation did not converge")
                continue
            post, why = _posterior_or_refusal(lambda: alpha_posterior(model, y, d, observed_n=n))
            if post is None:
                refused.append(why)
                continue
            ci = post.ci90["alpha"]
            hits.append(_cover(truth[j], ci))
            widths.append(ci[1] - ci[0])
            rec.append({"alpha_true": truth[j], "observed": y, "alpha_median": post.median["alpha"], "alpha_ci90": ci})
        rows[name] = {
            **_rate(hits),
            "median_ci90_width": float(np.median(widths)) if widths else None,
            "refused": len(refused),
            "refusals": refused[:5],
        }
        per_obs[name] = rec
    fit = {
        "mean_holdout_rmse": model.mean.holdout_rmse,
        "spread_holdout_rmse": model.spread.holdout_rmse,
        "corr_across_d": model.corr,
        "seed_sd_range": [float(np.nanmin(model.means.per_seed.std(0))), float(np.nanmax(model.means.per_seed.std(0)))],
    }
    return {"rows": rows, "observations": per_obs, "model": fit, "alpha_true": truth}


def joint_study(args, settings, cache):
    samples = joint_design(args.design)
    seeds = np.arange(args.design_seeds)
    per_seed = simulate(samples, seeds, settings, cache, "joint-design", args.lanes)
    model = emulator_from_simulations(samples, DS, per_seed, seeds=seeds)
    rng = np.random.default_rng(2027)
    lo, hi = model.box[:3, 0], model.box[:3, 1]
    truth = lo + rng.uniform(size=(args.joint_n_obs, 3)) * (hi - lo)
    obs = simulate_each(truth, OBS_SEED_JOINT, K, settings, cache, "joint-obs", args.lanes)  # (K, n, 3)
    variants = {
        "curve g(d), one tissue": [(j, obs[0, j], 1) for j in range(args.joint_n_obs)],
        f"curve g(d), mean of {K} tissues": [(j, np.nanmean(obs[:, j], axis=0), K) for j in range(args.joint_n_obs)],
    }
    rows, per_obs = {}, {}
    for name, items in variants.items():
        hits = {n: [] for n in NAMES}
        ratios = {n: [] for n in NAMES}
        refused, rec, r_hat = [], [], []
        for j, y, n in items:
            if not np.all(np.isfinite(y)):
                refused.append("observation did not converge")
                continue
            post, why = _posterior_or_refusal(
                lambda: posterior_from_emulator(
                    model, g_curve(y, DS, observed_n=n), sampler=JOINT_SAMPLER._replace(key=jax.random.PRNGKey(j))
                )
            )
            if post is None:
                refused.append(why)
                continue
            for i, p in enumerate(NAMES):
                hits[p].append(_cover(truth[j, i], post.ci90[p]))
                ratios[p].append(post.sd[p] / post.prior_sd[p])
            r_hat.append(max(post.diagnostics["r_hat"].values()))
            rec.append(
                {
                    "true": dict(zip(NAMES, truth[j])),
                    "observed": y,
                    "median": post.median,
                    "ci90": post.ci90,
                    "sd_over_prior_sd": {p: post.sd[p] / post.prior_sd[p] for p in NAMES},
                    "acceptance": post.diagnostics["acceptance"],
                    "r_hat": post.diagnostics["r_hat"],
                }
            )
        rows[name] = {
            "coverage": {p: _rate(hits[p]) for p in NAMES},
            "sd_over_prior_sd_median": {p: float(np.median(ratios[p])) if ratios[p] else None for p in NAMES},
            "refused": len(refused),
            "refusals": refused[:5],
            "max_r_hat": float(max(r_hat, default=np.nan)),
        }
        per_obs[name] = rec
    return {"rows": rows, "observations": per_obs, "emulator": model.fit_error}


def plot(result, path):
    fig = Figure(figsize=(11, 4.2), constrained_layout=True)
    axes = fig.subplots(1, 2)
    ax = axes[0]
    recs = result["alpha"]["observations"]["curve g(d), one tissue"]
    t = np.array([r["alpha_true"] for r in recs])
    m = np.array([r["alpha_median"] for r in recs])
    ci = np.array([r["alpha_ci90"] for r in recs])
    inside = (ci[:, 0] <= t) & (t <= ci[:, 1])
    for ok, colour, label in ((True, "#4C9BE8", "covers"), (False, "#E8704C", "misses")):
        k = inside == ok
        ax.errorbar(
            t[k],
            m[k],
            yerr=[m[k] - ci[k, 0], ci[k, 1] - m[k]],
            fmt="o",
            ms=3,
            color=colour,
            lw=0.8,
            label=f"{label} ({k.sum()})",
        )
    ax.plot([0.3, 1], [0.3, 1], "k--", lw=0.8)
    ax.set_xlabel("true α")
    ax.set_ylabel("posterior median and 90% interval")
    ax.set_title("α alone: curve g(d) of one tissue", fontsize=9)
    ax.legend(fontsize=8)
    ax = axes[1]
    if "joint" in result:
        names = list(result["joint"]["rows"])
        x = np.arange(3)
        for i, name in enumerate(names):
            r = result["joint"]["rows"][name]["sd_over_prior_sd_median"]
            ax.bar(x + 0.38 * i, [r[p] for p in NAMES], 0.38, label=name)
        ax.axhline(1.0, color="k", lw=0.8, ls="--")
        ax.set_xticks(x + 0.19, ["δ", "α", "β"])
        ax.set_ylabel("posterior sd / prior sd (median over observations)")
        ax.set_title("joint (δ, α, β) from g(d), d = 0.3, 0.5, 0.7", fontsize=9)
        ax.legend(fontsize=8)
    save_figure(fig, path, dpi=100)
    return path


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rings", type=int, default=3)
    ap.add_argument("--seeds", type=int, default=32, help="model seeds of the α grid (default 32)")
    ap.add_argument("--n-obs", type=int, default=48, help="true α values (default 48)")
    ap.add_argument("--design", type=int, default=64, help="joint design points (default 64)")
    ap.add_argument("--design-seeds", type=int, default=12, help="seeds per joint design point (default 12)")
    ap.add_argument("--joint-n-obs", type=int, default=40, help="true (δ, α, β) values (default 40)")
    ap.add_argument("--no-joint", action="store_true", help="skip the joint study")
    ap.add_argument("--lanes", type=int, default=None)
    ap.add_argument("--cache", type=Path, default=ROOT / "out" / "benchmarks" / "posterior")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "posterior.json")
    args = ap.parse_args(argv)
    settings = Settings(rings=args.rings)
    t0 = time.perf_counter()
    result = {
        "settings": {
            "rings": args.rings,
            "tol": settings.tol,
            "g_inc": settings.g_inc,
            "ds": DS,
            "delta": DELTA,
            "beta": BETA,
            "joint_emulator": "gp over (delta, alpha, beta, d)",
            "design": args.design,
        },
        "seeds": {
            "alpha_model": [0, args.seeds - 1],
            "joint_model": [0, args.design_seeds - 1],
            "observation_j": f"{K} seeds of its own: {OBS_SEED_1D} + {K} j … (alpha), {OBS_SEED_JOINT} + {K} j … (joint)",
        },
        "alpha": alpha_study(args, settings, args.cache),
    }
    if not args.no_joint:
        result["joint"] = joint_study(args, settings, args.cache)
    primary = result["alpha"]["rows"]["curve g(d), one tissue"]
    single = result["alpha"]["rows"]["single g at d=0.5, one tissue"]
    result["passed"] = all(0.80 <= r["rate"] <= 0.97 for r in (primary, single))
    result["seconds"] = time.perf_counter() - t0
    write_record(args.out, result, argv)
    png = plot(result, args.out.parent / "posterior_coverage.png")
    print("| α alone | covered / n | rate ± se | median 90% width | refused |\n| --- | --- | --- | --- | --- |")
    for name, r in result["alpha"]["rows"].items():
        width = "–" if r["median_ci90_width"] is None else f"{r['median_ci90_width']:.3f}"
        print(
            f"| {name} | {r['covered']}/{r['n']} | {r['rate']:.3f} ± {r['binomial_se']:.3f} | {width} | {r['refused']} |"
        )
    if "joint" in result:
        print("\n| joint | δ: cover, sd/prior | α: cover, sd/prior | β: cover, sd/prior | refused | max R̂ |")
        print("| --- | --- | --- | --- | --- | --- |")
        for name, r in result["joint"]["rows"].items():
            cells = [
                f"{r['coverage'][p]['covered']}/{r['coverage'][p]['n']}, {r['sd_over_prior_sd_median'][p]:.2f}"
                for p in NAMES
            ]
            print(f"| {name} | " + " | ".join(cells) + f" | {r['refused']} | {r['max_r_hat']:.3f} |")
    print(
        f"\npassed: {result['passed']} (α 90% intervals cover in 80–97%); wrote {args.out} and {png}; "
        f"{result['seconds']:.0f} s"
    )
    return 0 if result["passed"] else 1


if __name__ == "__main__":
    sys.exit(main())
