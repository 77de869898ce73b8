"""Emulated Sobol indices and DGSM against a simulated study, and the choice of emulator.

The simulated study (``jaxpd sobol --N 128 --R 4 --out out/sobol_n128_r4``: 768 Saltelli samples × seeds 0–3 =
3,072 simulations of 91 cells, sample seed 0) is read from ``--study DIR`` (read only). Because
``sobol.sample(16)`` is the first 96 rows of ``sobol.sample(128)``, its first 96 columns are the
training design of ``--train-N 16`` (384 simulations, 1/8 of the study) without a new
simulation; the other 672 samples × 4 seeds are held out.

1. **Emulator choice.** Held-out RMSE per seed ``g_r(δ, α, β)`` and of the seed mean for the GP
   (Matérn 5/2 and RBF kernels; coverage of the 95% predictive interval), scipy's smoothing
   ``RBFInterpolator`` (thin-plate spline, smoothing by 5-fold cross-validation) and a Chebyshev
   least-squares polynomial (total degree by 5-fold cross-validation).
2. **Emulated vs simulated indices**: :func:`jaxpd.inference.emulated_sobol.emulated_indices` on
   ``N_eval = 4096`` (24,576 points), Method 1 and Method 2, beside the study's indices. Method 1
   is emulated at the study's R (the seed-mean GP's noise variance as the seeds' remainder) and
   at R → ∞ (the smooth part alone), beside the study's indices averaged over R' ≤ R seeds and
   their fit ``a + b / R'``.
3. **Method 2 and the jumps**: per seed, Jansen's total-index numerator
   ``E[(g_r(A) − g_r(AB_i))²] / 2`` of the simulated study split into the Saltelli pairs whose
   difference is a jump (``> --jump``) and the rest; the per-seed GP's nugget share of ``Var g_r``.
4. **DGSM** bounds ``(b_i − a_i)² ν_i / (π² V)`` beside the total indices.

    python -m benchmarks.emulator [--study out/sobol_n128_r4] [--out benchmarks/results/emulator.json]

prints markdown tables, writes the JSON and ``emulator.png`` beside it.
"""

from __future__ import annotations

if __name__ == "__main__" and not __package__:  # run as a file: its imports name the package
    raise SystemExit("run it from the repository root as: python -m benchmarks.emulator")

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks.common import write_record
from jaxpd.inference import emulated_sobol as es
from jaxpd.inference.gp import fit_gp, gp_predict
from jaxpd.studies import sobol


def _unit(X):
    b = np.asarray(sobol.problem()["bounds"])
    return (X - b[:, 0]) / (b[:, 1] - b[:, 0])


def _folds(n, k=5, seed=0):
    return np.array_split(np.random.default_rng(seed).permutation(n), k)


def _cv_pick(X, y, fit, options):
    """The option with the smallest 5-fold cross-validated RMSE on the training set."""
    scores = []
    for opt in options:
        err = []
        for test in _folds(len(X)):
            train = np.setdiff1d(np.arange(len(X)), test)
            err.append((fit(X[train], y[train], opt)(X[test]) - y[test]) ** 2)
        scores.append(np.sqrt(np.mean(np.concatenate(err))))
    return options[int(np.argmin(scores))]


def _rbf(X, y, smoothing):
    from scipy.interpolate import RBFInterpolator

    f = RBFInterpolator(_unit(X), y, kernel="thin_plate_spline", smoothing=smoothing)
    return lambda Z: f(_unit(Z))


def _cheb_basis(X, degree):
    from itertools import product

    from numpy.polynomial import chebyshev

    T = 2 * _unit(X) - 1
    V = [chebyshev.chebvander(T[:, j], degree) for j in range(T.shape[1])]
    cols = [
        np.prod([V[j][:, p[j]] for j in range(T.shape[1])], axis=0)
        for p in product(range(degree + 1), repeat=T.shape[1])
        if sum(p) <= degree
    ]
    return np.stack(cols, axis=1)


def _cheb(X, y, degree):
    coef = np.linalg.lstsq(_cheb_basis(X, degree), y, rcond=None)[0]
    return lambda Z: _cheb_basis(Z, degree) @ coef


def candidates(Xtr, ytr, Xte, yte) -> dict:
    """Held-out RMSE (and, for the GPs, 95% coverage of a new observation) of each candidate."""
    out = {}
    for kernel in ("matern52", "rbf"):
        gp = fit_gp(Xtr, ytr, np.asarray(sobol.problem()["bounds"]), kernel=kernel)
        mean, var = (np.asarray(a) for a in gp_predict(gp, Xte, observed=True))
        out[f"GP {kernel}"] = {
            "rmse": float(np.sqrt(np.mean((mean - yte) ** 2))),
            "coverage95": float(np.mean(np.abs(yte - mean) <= 1.96 * np.sqrt(var))),
            "noise_share": gp.noise_variance / float(np.var(ytr)),
        }
    s = _cv_pick(Xtr, ytr, _rbf, [0.0, 1e-4, 1e-3, 1e-2, 1e-1, 1.0])
    out["RBF thin-plate"] = {"rmse": float(np.sqrt(np.mean((_rbf(Xtr, ytr, s)(Xte) - yte) ** 2))), "smoothing": s}
    p = _cv_pick(Xtr, ytr, _cheb, [1, 2, 3, 4, 5])
    out["Chebyshev LSQ"] = {"rmse": float(np.sqrt(np.mean((_cheb(Xtr, ytr, p)(Xte) - yte) ** 2))), "degree": p}
    return out


def jump_split(g, jump: float) -> dict:
    """Method 2's total-index numerators per parameter (Jansen, mean over seeds, normalised by
    each seed's variance as SALib does), split into Saltelli pairs whose |difference| exceeds
    ``jump`` and the rest."""
    D = sobol.D
    out = {n: {"ST": [], "ST_from_jumps": [], "pairs_with_jumps": []} for n in sobol.NAMES}
    for row in g:
        blocks = row.reshape(-1, D + 2)
        blocks = blocks[np.isfinite(blocks).all(axis=1)]
        A, B = blocks[:, 0], blocks[:, -1]
        V = np.var(np.r_[A, B])
        for j, n in enumerate(sobol.NAMES):
            diff = A - blocks[:, 1 + j]
            big = np.abs(diff) > jump
            out[n]["ST"].append(0.5 * np.mean(diff**2) / V)
            out[n]["ST_from_jumps"].append(0.5 * np.mean(np.where(big, diff, 0.0) ** 2) / V)
            out[n]["pairs_with_jumps"].append(float(np.mean(big)))
    return {n: {k: float(np.mean(v)) for k, v in d.items()} for n, d in out.items()}


def method1_by_seeds(g) -> dict:
    """Simulated Method 1 totals against the number ``R'`` of seeds averaged (mean over every
    subset of ``R'`` seeds; ``R' = 1`` is Method 2) and the least-squares fit ``T(R') = a + b / R'``:
    ``a`` estimates the total index of the infinite-seed mean, ``b`` the share of one seed's
    variance that its jumps add (the seed-mean's jumps shrink like ``1 / R'``)."""
    from itertools import combinations

    R = len(g)
    Rs = list(range(1, R + 1))
    T = {n: [] for n in sobol.NAMES}
    for r in Rs:
        subs = [list(c) for c in combinations(range(R), r)]
        res = [sobol.analyze_method2(g[c]) if r == 1 else sobol.analyze_method1(g[c], num_resamples=2) for c in subs]
        for n in sobol.NAMES:
            T[n].append(float(np.mean([x["ST"][n] for x in res])))
    A = np.stack([np.ones(R), 1.0 / np.array(Rs)], axis=1)
    fit = {n: dict(zip(("a", "b"), np.linalg.lstsq(A, np.array(T[n]), rcond=None)[0].tolist())) for n in sobol.NAMES}
    return {"R": Rs, "ST": T, "fit": fit}


def _fmt(v, c=None):
    return f"{v:.3f}" if c is None else f"{v:.3f} ± {c:.3f}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument(
        "--study",
        type=Path,
        default=Path("out/sobol_n128_r4"),
        help="folder of a finished `jaxpd sobol` study (g.npz, indices.json), read only",
    )
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "results" / "emulator.json")
    ap.add_argument("--train-N", type=int, default=16, help="training design sobol.sample(train_N), a prefix")
    ap.add_argument("--N-eval", type=int, default=4096)
    ap.add_argument("--draws", type=int, default=16, help="GP posterior draws for the emulator's interval")
    ap.add_argument("--jump", type=float, default=0.05, help="|Δg| counted as a jump between equilibria")
    args = ap.parse_args(argv)
    t0 = time.time()
    data = np.load(args.study / "g.npz")
    study_record = json.loads((args.study / "indices.json").read_text())
    g, samples = np.asarray(data["g"], float), np.asarray(data["samples"], float)
    N = len(samples) // (sobol.D + 2)
    if not np.array_equal(samples, sobol.sample(N)):
        raise SystemExit(f"{args.study}: samples are not sobol.sample({N}, seed 0)")
    C_tr = len(sobol.sample(args.train_N))
    if not np.array_equal(samples[:C_tr], sobol.sample(args.train_N)):
        raise SystemExit("the training design is not a prefix of the study's design")
    g_tr, X_tr, g_te, X_te = g[:, :C_tr], samples[:C_tr], g[:, C_tr:], samples[C_tr:]
    simulated = {"method1": sobol.analyze_method1(g), "method2": sobol.analyze_method2(g)}

    # 1. emulator choice: per seed and seed mean, held-out
    per_seed = []
    for r in range(len(g)):
        tr, te = np.isfinite(g_tr[r]), np.isfinite(g_te[r])
        per_seed.append(candidates(X_tr[tr], g_tr[r][tr], X_te[te], g_te[r][te]))
    mean_tr, mean_te = es.seed_mean(g_tr), es.seed_mean(g_te)
    seed_mean = candidates(X_tr, mean_tr, X_te, mean_te)
    names = list(seed_mean)
    choice = {
        "per_seed": {
            c: {
                k: float(np.mean([p[c][k] for p in per_seed]))
                for k in per_seed[0][c]
                if isinstance(per_seed[0][c][k], float)
            }
            for c in names
        },
        "seed_mean": seed_mean,
        "per_seed_each": per_seed,
        "sd_g_per_seed": float(np.mean([np.nanstd(r) for r in g_te])),
        "sd_seed_mean": float(np.std(mean_te)),
    }
    print(f"## Held-out RMSE ({C_tr} training samples × {len(g)} seeds, {g_te.shape[1]} held-out samples)\n")
    print("| emulator | per seed RMSE | per seed 95% coverage | seed mean RMSE | seed mean 95% coverage |")
    print("| --- | --- | --- | --- | --- |")
    for c in names:
        ps, sm = choice["per_seed"][c], seed_mean[c]
        cov = (f"{ps['coverage95']:.2f}", f"{sm['coverage95']:.2f}") if "coverage95" in sm else ("", "")
        print(f"| {c} | {ps['rmse']:.4f} | {cov[0]} | {sm['rmse']:.4f} | {cov[1]} |")
    print(f"\n(sd of g: per seed {choice['sd_g_per_seed']:.4f}, seed mean {choice['sd_seed_mean']:.4f})\n")

    # 2. emulated indices (GP Matérn 5/2)
    em = es.fit_emulators(g_tr, X_tr)
    rec = es.emulated_indices(g_tr, X_tr, np.arange(len(g)), args.N_eval, n_draws=args.draws, emulators=em)
    inside = {}
    print(
        f"## Emulated ({len(g)} × {C_tr} = {g_tr.size} simulations, N_eval = {args.N_eval}) vs simulated "
        f"({g.size} simulations)\n"
    )
    print("| index | simulated M1 | emulated M1 | simulated M2 | emulated M2 |")
    print("| --- | --- | --- | --- | --- |")
    for n in sobol.NAMES:
        for key, letter in (("ST", "T"), ("S1", "S")):
            sim = [simulated[m][key][n] for m in ("method1", "method2")]
            simc = [simulated[m][key + "_conf"][n] for m in ("method1", "method2")]
            emu = [rec[m][key][n] for m in ("method1", "method2")]
            emuc = [rec[m][key + "_conf"][n] for m in ("method1", "method2")]
            inside[f"{key}_{n}"] = [bool(abs(e - s) <= max(c, 0.005)) for e, s, c in zip(emu, sim, simc)]
            print(
                f"| {letter}_{sobol.SYMBOLS[n]} | {_fmt(sim[0], simc[0])} | {_fmt(emu[0], emuc[0])} | "
                f"{_fmt(sim[1], simc[1])} | {_fmt(emu[1], emuc[1])} |"
            )
    n_in = {m: sum(v[i] for v in inside.values()) for i, m in enumerate(("method1", "method2"))}
    print(
        f"\nemulated inside the simulated 95% interval (or within 0.005 where it has zero width: the dummy): "
        f"Method 1 {n_in['method1']}/8, Method 2 {n_in['method2']}/8\n"
    )
    by_R = method1_by_seeds(g)
    print("## Simulated Method 1 against the seeds averaged R' (R' = 1: Method 2), fit a + b/R'\n")
    R = len(g)
    print(
        "| parameter | "
        + " | ".join(f"T (R' = {r})" for r in by_R["R"])
        + f" | a (R' → ∞) | b | T emulated M1, R → ∞ | T emulated M1, R = {R} |"
    )
    print("| --- " * (len(by_R["R"]) + 5) + "|")
    for n in sobol.NAMES:
        f = by_R["fit"][n]
        print(
            f"| {sobol.SYMBOLS[n]} | "
            + " | ".join(f"{t:.3f}" for t in by_R["ST"][n])
            + f" | {f['a']:.3f} | {f['b']:.3f} | {rec['method1_smooth']['ST'][n]:.3f} | {rec['method1']['ST'][n]:.3f} |"
        )
    rem = rec["seed_remainder"]
    implied = {n: by_R["fit"][n]["b"] / (R * (1 - by_R["fit"][n]["a"])) for n in ("delta", "beta")}
    print(
        f"\nseed remainder at R = {R}: the seed-mean GP's noise variance is {rem['share']:.3f} of the emulated "
        f"variance; the fits a + b/R' imply b / (R (1 − a)) = "
        + ", ".join(f"{v:.3f} ({sobol.SYMBOLS[n]})" for n, v in implied.items())
        + "\n"
    )

    # 3. Method 2 and the jumps
    split = jump_split(g, args.jump)
    nugget = [h["noise_variance"] / float(np.nanvar(g_tr[r])) for r, h in enumerate(rec["hyperparameters"]["per_seed"])]
    print(f"## Method 2 totals and the jumps of g_r (|Δg| > {args.jump})\n")
    print(
        "| parameter | T (M2, simulated) | from jump pairs | pairs with a jump | T (M1, simulated) | T (M2, smooth emulator) |"
    )
    print("| --- | --- | --- | --- | --- | --- |")
    for n in sobol.NAMES:
        s = split[n]
        print(
            f"| {sobol.SYMBOLS[n]} | {s['ST']:.3f} | {s['ST_from_jumps']:.3f} | {s['pairs_with_jumps']:.3f} | "
            f"{simulated['method1']['ST'][n]:.3f} | {rec['method2']['ST'][n]:.3f} |"
        )
    print(
        f"\nper-seed GP nugget σ_n² / Var g_r: {', '.join(f'{x:.3f}' for x in nugget)} (mean {np.mean(nugget):.3f})\n"
    )

    # 4. DGSM
    print("## DGSM (seed-mean emulator) and the bound on the total index\n")
    print(
        "| parameter | ν_i | bound (b−a)²ν/(π²V) | T emulated M1 (smooth) | T simulated M1 | bound, per-seed emulators | T simulated M2 |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- |")
    d1, d2 = rec["dgsm"]["method1"], rec["dgsm"]["method2"]
    for n in sobol.NAMES:
        print(
            f"| {sobol.SYMBOLS[n]} | {d1['nu'][n]:.3g} | {d1['bound_ST'][n]:.3f} | {rec['method1_smooth']['ST'][n]:.3f} | "
            f"{simulated['method1']['ST'][n]:.3f} | {d2['bound_ST'][n]:.3f} | {simulated['method2']['ST'][n]:.3f} |"
        )

    keep = ("S1", "S1_conf", "ST", "ST_conf")
    result = {
        "study": str(args.study),
        "study_simulations": int(g.size),
        "study_settings": {k: study_record.get(k) for k in ("N", "C", "R", "d", "n_cells", "n_failed")},
        "train_simulations": int(g_tr.size),
        "train_N": args.train_N,
        "jump": args.jump,
        "simulated": {m: {k: simulated[m][k] for k in keep} for m in simulated},
        "emulated": rec,
        "inside_simulated_interval": inside,
        "n_inside": n_in,
        "emulator_choice": choice,
        "method2_jumps": split,
        "method1_by_seeds": by_R | {"implied_remainder_share": implied},
        "nugget_share_per_seed": nugget,
        "seconds": time.time() - t0,
    }
    write_record(args.out, result, argv)
    _plot(args.out.with_suffix(".png"), simulated, rec, em, X_te, g_te, by_R)
    print(f"wrote {args.out.with_suffix('.png')} ({time.time() - t0:.0f} s)")
    return 0


def _plot(path, simulated, rec, em, X_te, g_te, by_R):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(16, 4), constrained_layout=True)
    ax = fig.subplots(1, 4)
    x = np.arange(sobol.D)
    for k, (m, title) in enumerate((("method1", "Method 1 (seed mean)"), ("method2", "Method 2 (per seed)"))):
        for off, src, lab in ((-0.15, simulated[m], "simulated"), (0.15, rec[m], "emulated")):
            ax[k].errorbar(
                x + off,
                [src["ST"][n] for n in sobol.NAMES],
                [src["ST_conf"][n] for n in sobol.NAMES],
                fmt="s",
                capsize=3,
                label=f"T {lab}",
            )
            ax[k].errorbar(
                x + off,
                [src["S1"][n] for n in sobol.NAMES],
                [src["S1_conf"][n] for n in sobol.NAMES],
                fmt="o",
                mfc="none",
                capsize=3,
                label=f"S {lab}",
            )
        ax[k].set_xticks(x, [sobol.SYMBOLS[n] for n in sobol.NAMES])
        ax[k].set_title(title)
        ax[k].set_ylim(-0.15, 1.15)
        ax[k].grid(alpha=0.3)
    ax[0].legend(fontsize=7)
    gp = em.per_seed[0]
    mean, var = (np.asarray(a) for a in gp_predict(gp, X_te, observed=True))
    ax[2].errorbar(g_te[0], mean, 1.96 * np.sqrt(var), fmt=".", ms=3, alpha=0.4, label="seed 0, held out")
    m1 = em.mean
    ax[2].plot(es.seed_mean(g_te), np.asarray(gp_predict(m1, X_te)[0]), ".", ms=3, label="seed mean, held out")
    lim = [np.nanmin(g_te), np.nanmax(g_te)]
    ax[2].plot(lim, lim, "k-", lw=0.8)
    ax[2].set_xlabel("simulated g")
    ax[2].set_ylabel("GP (Matérn 5/2) prediction")
    ax[2].legend(fontsize=7)
    Rs = np.array(by_R["R"], float)
    r = np.linspace(1, 64, 200)
    for n, colour in (("delta", "tab:blue"), ("beta", "tab:green"), ("alpha", "tab:red")):
        f = by_R["fit"][n]
        ax[3].plot(1 / Rs, by_R["ST"][n], "o", color=colour, label=f"T_{sobol.SYMBOLS[n]} simulated M1 (R')")
        ax[3].plot(1 / r, f["a"] + f["b"] / r, "-", color=colour, lw=0.8)
        ax[3].plot([0], [rec["method1_smooth"]["ST"][n]], "*", ms=10, color=colour)
        ax[3].plot([1 / rec["seed_remainder"]["R"]], [rec["method1"]["ST"][n]], "D", mfc="none", ms=8, color=colour)
    ax[3].set_xlabel("1 / R'   (emulated M1: ★ R → ∞, ◇ the study's R)")
    ax[3].set_ylabel("total index")
    ax[3].set_yscale("symlog", linthresh=0.05)
    ax[3].legend(fontsize=7)
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    sys.exit(main())
