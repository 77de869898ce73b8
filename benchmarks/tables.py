"""The documentation's tables of benchmark results, rendered from ``benchmarks/results/*.json``.

Each table stands once in the pages (``docs/*.md``, and ``README.md`` where a block is kept there)
between two markers::

    <!-- table:NAME -->
    (the table, rendered here from the JSON of NAME; never edited by hand)
    <!-- /table -->

    python -m benchmarks.tables            # rewrite every block of the pages from the JSON
    python -m benchmarks.tables --check    # exit 1 (and show the difference) where a page differs
    python -m benchmarks.tables --print NAME
    python -m benchmarks.tables [--check] PAGE...   # only these pages

``--check`` also fails where a table of :data:`TABLES` is in none of the pages or in more than one.
A benchmark script prints its table with :func:`render` after writing its JSON, so the table in
the docs and the one on the terminal are one rendering. Numbers missing from a JSON (``null``,
what NaN is written as) render as ``–``.
"""

from __future__ import annotations

if __name__ == "__main__" and not __package__:  # run as a file: its imports name the package
    raise SystemExit("run it from the repository root as: python -m benchmarks.tables")

import argparse
import difflib
import json
import re
import sys
from pathlib import Path

from benchmarks.common import RESULTS, ROOT, fmt, markdown_table, number

README = ROOT / "README.md"
DOCS = ROOT / "docs"
BLOCK = re.compile(r"(<!-- table:(?P<name>[a-z0-9_]+) -->\n)(?P<body>.*?)(<!-- /table -->)", re.S)

__all__ = ["TABLES", "render", "render_file", "rewrite", "differences", "pages", "placement", "misplaced", "main"]


def pages(root: Path = ROOT) -> list[Path]:
    """The pages that may hold table blocks: ``README.md`` and every ``docs/*.md``."""
    root = Path(root)
    return [root / "README.md", *sorted((root / "docs").glob("*.md"))]


def _minus(text: str) -> str:
    """A typographic minus for the tables (``-0.02`` → ``−0.02``)."""
    return text.replace("-", "−")


def _sci(x, digits: int = 1) -> str:
    """``2.9e-3`` (no padded exponent), ``–`` when missing."""
    x = number(x)
    if x != x:
        return "–"
    mantissa, exponent = f"{x:.{digits}e}".split("e")
    return f"{mantissa}e{int(exponent)}"


def speed_vs_error(d: dict) -> str:
    """Error of g against the reference per setting (dtype, tol). Errors of a setting where more
    than half of the simulations failed are not shown (they would describe the few that
    converged); the default setting (:class:`jaxpd.Settings`) is in bold."""
    from jaxpd import Settings

    default = Settings()
    rows = []
    for r in d["records"]:
        bold = r["dtype"] == default.dtype and r["tol"] == default.tol
        b = (lambda s: f"**{s}**") if bold else (lambda s: s)  # noqa: E731
        shown = r["n_failed"] <= r["n_sims"] / 2
        err = lambda k: _sci(r[k]) if shown else "–"  # noqa: E731
        rows.append(
            [
                b(r["dtype"]),
                b(_sci(r["tol"], 0)),
                f"{r['relaxation_iterations']:,}",
                err("median_abs_error"),
                err("max_abs_error"),
                b(err("seed_mean_max_error")),
                f"{r['n_failed']}/{r['n_sims']}",
            ]
        )
    return markdown_table(
        [
            "dtype",
            "tol",
            "relaxation iterations",
            "per-seed median",
            "per-seed worst",
            "worst seed-mean error",
            "failed",
        ],
        rows,
    )


def g_inc_sensitivity(d: dict) -> str:
    """Seed-mean g per point and ``g_inc``, its paired shift against the default ``g_inc`` (±
    standard error of the paired difference) and relaxation iterations per simulation."""
    rows = []
    for p in d["points"]:
        mine = [r for r in d["records"] if r["point"] == p]
        for i, r in enumerate(sorted(mine, key=lambda r: -r["g_inc"])):
            shift = (
                "0"
                if r["g_inc"] == d["default_g_inc"]
                else _minus(f"{r['paired_diff_vs_default']:+.4f} ± {r['paired_diff_se']:.4f}")
            )
            rows.append(
                [
                    "(" + ", ".join(str(float(v)) for v in p) + ")" if i == 0 else "",
                    _minus(f"{r['g_inc']:g}"),
                    _minus(fmt(r["mean_g"], ".4f")),
                    shift,
                    f"{r['relaxation_iterations_mean']:,.0f}",
                ]
            )
    return markdown_table(["point (δ, α, β)", "g_inc", "mean g", "shift", "relaxation iterations / sim"], rows)


def batch_throughput(d: dict) -> str:
    """Simulations per second and μs per relaxation iteration of each path, against NumPy."""
    npy, lp, b, q = d["numpy"], d["loop"], d["batch"], d["queue"]
    base = npy["sims_per_s"]

    def row(label, r, us, strong=False):
        s = (lambda v: f"**{v}**") if strong else (lambda v: v)  # noqa: E731
        return [label, r["n_sims"], s(f"{r['sims_per_s']:.2f}"), us, s(f"{r['sims_per_s'] / base:.1f}×")]

    if b["layout"] == "cores":
        width = f"{b['workers']} workers"
        us = f"{b['us_per_iteration']:.1f} ({b['us_per_iteration'] * b['workers']:.1f} per core)"
    else:
        width, us = f"{b['lanes']} lanes", f"{b['us_per_iteration']:.1f}"
    rows = [
        [
            "serial NumPy (`benchmarks/numpy_baseline.py`: flat directed-pair list, `np.bincount`, no padding, "
            "same algorithm and tol)",
            npy["n_sims"],
            f"{base:.2f}",
            f"{npy['us_per_iteration']:.1f}",
            "1",
        ],
        row("loop of jitted `simulate` (one core)", lp, f"{lp['us_per_iteration']:.1f}"),
        row(f"`simulate_batch`, automatic layout: `{b['layout']}`, {width}", b, us, strong=True),
    ]
    if q:
        former = " (the former default on a CPU)" if b["layout"] == "cores" else ""
        rows.append(
            row(f"`simulate_batch`, layout `queue`, {q['lanes']} lanes{former}", q, f"{q['us_per_iteration']:.1f}")
        )
    bare = d["bare_kernel_us_per_lane_iteration"]
    slots = sorted(bare, key=int)
    rows.append(
        [
            "bare kernel (`force_density` + `residual` + `adr_step` in one while loop), "
            + " / ".join(slots)
            + " slots",
            "–",
            "–",
            " / ".join(f"{bare[k]['1']:.1f}" for k in slots),
            "–",
        ]
    )
    return markdown_table(["path", "sims", "sims/s", "μs per relaxation iteration", "vs. NumPy"], rows)


def relaxation(d: dict) -> str:
    """Per setting (w, ε) of the differentiable relaxation: roughness over the α scan, the AD
    seed-mean derivative at the middle α against the slope of the seed mean, and the shift."""
    import statistics

    mid = len(d["slope_alphas"]) // 2
    rows = []
    for r in d["rows"]:
        paper = r["removal_window"] == 0 and r["horizon_edge"] == 0
        jump = max(j / max(n, 1e-12) for j, n in zip(r["max_jump"], r["net_change"]))
        ad = r["ad_mean_dg_dalpha"][mid]
        shift = (
            "0"
            if paper
            else "–"
            if r["shift_vs_paper"] is None
            else _minus(f"{r['shift_vs_paper']:.3f} ± {r['shift_se']:.3f}")
        )
        rows.append(
            [
                "0 (paper)" if paper else f"{r['removal_window']:g}",
                f"{r['horizon_edge']:g}",
                f"{statistics.median(r['tv_over_net']):.1f}",
                f"{jump:.2g}",
                "0" if ad == 0 else _sci(ad, 0),
                f"{r['slope_of_mean']:.2f} ± {r['slope_se']:.2f}",
                shift,
            ]
        )
    return markdown_table(
        [
            "w",
            "ε",
            "TV / net change (median seed)",
            "largest jump / net change (worst seed)",
            "AD seed-mean ∂g/∂α",
            "slope of the seed mean",
            "shift of the seed mean",
        ],
        rows,
    )


def calibration(d: dict) -> str:
    """The recovery check: surrogate fits first, then the relaxed ones (which report where they
    started: ``alpha_start``, or for older records the middle of the α range, where a fit starts)."""
    rs = d["relaxed_settings"]
    rows = []
    for r in sorted(d["rows"], key=lambda r: r["method"] != "surrogate"):
        if r["method"] == "surrogate":
            method, alpha = "surrogate", f"{number(r['alpha_hat']):.3f} ± {fmt(r['alpha_std'], '.3f')}"
        else:
            start = r.get("alpha_start", (d["grid"][0] + d["grid"][-1]) / 2)
            method = f"relaxed (w = {rs['removal_window']:g}, ε = {rs['horizon_edge']:g})"
            alpha = f"{number(r['alpha_hat']):.3f} (start {start:g})"
        rows.append(
            [
                f"{r['alpha_true']:g}",
                r["observation"],
                method,
                alpha,
                fmt(r["error"], ".3f"),
                r["steps"],
                "yes" if r["passed"] else "no",
            ]
        )
    return markdown_table(["α_true", "observation", "method", "α̂ ± std", "error", "steps", "within ±0.03"], rows)


def fidelity_a2(d: dict) -> str:
    """One row per packing, size and α: the margin above A2 (mean g − A2 ± se) at every d; bold
    where the mean is below A2 by more than 2 se."""
    rows_in = d["a2"]
    ds = sorted({r["d"] for r in rows_in})
    order = ("hex", "disordered", "fcc", "disordered3d")
    keys = sorted(
        {(r.get("packing", "hex"), r["n_cells"], r["alpha"]) for r in rows_in},
        key=lambda k: (order.index(k[0]) if k[0] in order else len(order), k[1], k[2]),
    )
    rows = []
    for p, n, a in keys:
        sel = {r["d"]: r for r in rows_in if (r.get("packing", "hex"), r["n_cells"], r["alpha"]) == (p, n, a)}
        cells = []
        for x in ds:
            r = sel.get(x)
            text = "" if r is None else _minus(f"{r['margin']:+.3f} ± {r['se']:.3f}")
            if r is not None and r["margin_se"] < -2:
                text = f"**{text}**"
            elif r is not None and r["margin_se"] < 0:
                z = _minus(f"{r['margin_se']:.2f}")
                text = f"{text} ({z} se)"
            cells.append(text)
        rows.append([p, n, f"{a:g}", *cells, max(r["n_seeds"] for r in sel.values())])
    return markdown_table(["packing", "cells", "α", *(f"d = {x:g}" for x in ds), "seeds"], rows)


def _index_label(key: str | None) -> str:
    """``method1.ST.alpha`` → ``M1 T_α``."""
    if not key:
        return "–"
    from jaxpd.studies.design import SYMBOLS

    m, k, n = key.split(".")
    return f"M{m[-1]} {k[0] if k == 'S1' else 'T'}_{SYMBOLS[n]}"


def adaptive_scaling(d: dict) -> str:
    """Part 1 of the adaptive benchmark: on each prefix of the full study, the worst half-width of
    each family (method × S or T) over δ, α, β, with the parameter it belongs to."""
    from jaxpd.studies.design import NAMES, SYMBOLS

    rows = []
    for p in sorted(d["scaling"]["points"], key=lambda p: (-p["R"], p["N"])):
        cells = []
        for m in ("method1", "method2"):
            for k in ("S1", "ST"):
                hw = p["half_widths"][m][k]
                worst = max(NAMES[:3], key=lambda n: hw[n])
                cells.append(f"{hw[worst]:.2f} ({SYMBOLS[worst]})")
        rows.append([p["N"], p["R"], f"{p['simulations']:,}", *cells])
    return markdown_table(["N", "R", "simulations", "M1 S", "M1 T", "M2 S", "M2 T"], rows)


def adaptive_sobol(d: dict) -> str:
    """The adaptive study's steps: design, its simulations (added by the step's doubling),
    cumulative compute seconds, the worst half-width over the target and the doubling chosen."""
    a = d["adaptive"]
    rows, before = [], 0
    for s in a["steps"]:
        rows.append(
            [
                s["N"],
                s["R"],
                f"{s['simulations']:,}",
                f"{s['simulations'] - before:,}",
                f"{s['compute_seconds']:,.0f}",
                fmt(s["worst_ratio"], ".2f"),
                _index_label(s["worst_index"]),
                s["next"] or ("target reached" if a["reason"] == "target" else "budget reached"),
            ]
        )
        before = s["simulations"]
    return markdown_table(
        [
            "N",
            "R",
            "simulations",
            "added",
            "compute s (cumulative)",
            f"worst half-width / {a['target_ci']:g}",
            "worst index",
            "next",
        ],
        rows,
    )


def adaptive_indices(d: dict) -> str:
    """The indices at the adaptive study's last step ± their 95% half-widths; bold where a
    targeted index is still wider than the target."""
    from jaxpd.studies.design import NAMES, SYMBOLS

    a = d["adaptive"]
    last, H = a["steps"][-1], a["target_ci"]
    rows = []
    for n in NAMES:
        cells = []
        for m in ("method1", "method2"):
            for k in ("S1", "ST"):
                hw = last["half_widths"][m][k][n]
                text = _minus(f"{last['indices'][m][k][n]:.3f} ± {hw:.3f}")
                cells.append(f"**{text}**" if f"{m}.{k}" in a["targets"] and hw > H else text)
        rows.append([SYMBOLS[n], *cells])
    return markdown_table(["parameter", "M1 S", "M1 T", "M2 S", "M2 T"], rows)


def adaptive_cost(d: dict) -> str:
    """What the adaptive study cost against the paper's 105,000 simulations (its hours: the
    simulations' wall-clock time, summed over the blocks), and what the rule predicts, from the last
    step's variance terms, for the target on the same indices and on every index (Method 2's
    totals included)."""
    a = d["adaptive"]
    paper = a["paper_simulations"]
    reached = "reached" if a["reason"] == "target" else "not reached (budget)"
    rows = [
        [
            "this study: " + ", ".join(a["targets"]) + f" to ±{a['target_ci']:g}, {reached}",
            a["N"],
            a["R"],
            f"{a['simulations']:,}",
            f"{a['simulations'] / paper:.2f}",
            f"{a['compute_seconds'] / 3600:.2f}",
        ]
    ]
    for name, label in (("required", "predicted, the same indices"), ("all", "predicted, every index")):
        end = a["plans"][name][-1]
        rows.append(
            [
                f"{label} to ±{d['scaling']['predict_ci'] if 'scaling' in d else a['target_ci']:g}",
                end["N"],
                end["R"],
                f"{end['simulations']:,}",
                f"{end['simulations'] / paper:.2f}",
                "",
            ]
        )
    rows.append(["the paper (R = 70, C = 1,500)", 250, 70, f"{paper:,}", "1.00", ""])
    return markdown_table(["design", "N", "R", "simulations", "× the paper's", "hours"], rows)


def emulator_validation(d: dict) -> str:
    """Emulated against simulated indices (± 95% half-width), Method 1 emulated at the study's R
    (with the seed remainder) and at R → ∞; a mark where the emulated index (at the study's R) is
    outside the simulated interval (or farther than 0.005 where it has zero width)."""
    from jaxpd.studies.design import NAMES, SYMBOLS

    sim, emu, inside = d["simulated"], d["emulated"], d["inside_simulated_interval"]
    R = emu["seed_remainder"]["R"]

    def pm(src, key, n):
        return _minus(f"{src[key][n]:.3f} ± {src[key + '_conf'][n]:.3f}")

    rows = []
    for n in NAMES:
        for key, letter in (("ST", "T"), ("S1", "S")):
            ok = inside[f"{key}_{n}"]
            rows.append(
                [
                    f"{letter}_{SYMBOLS[n]}",
                    pm(sim["method1"], key, n),
                    pm(emu["method1"], key, n) + ("" if ok[0] else " ✗"),
                    pm(emu["method1_smooth"], key, n),
                    pm(sim["method2"], key, n),
                    pm(emu["method2"], key, n) + ("" if ok[1] else " ✗"),
                ]
            )
    return markdown_table(
        [
            "index",
            f"simulated M1 ({d['study_simulations']:,})",
            f"emulated M1, R = {R} ({d['train_simulations']:,})",
            "emulated M1, R → ∞",
            "simulated M2",
            "emulated M2",
        ],
        rows,
    )


def emulated_coverage(d: dict) -> str:
    """Per index of both methods: the reference value of the precise study, then per train-N the
    emulated interval ``[lo, hi]`` (✗ where it misses the reference), and the coverage."""
    from jaxpd.studies.design import SYMBOLS

    runs = d["runs"]
    head = ["index", f"simulated ({d['reference']['simulations']:,})"] + [
        f"emulated, train-N {r['train_N']} ({r['simulations']:,})" for r in runs
    ]
    rows = []
    for i, first in enumerate(runs[0]["rows"]):
        label = f"M{first['method'][-1]} {'T' if first['index'] == 'ST' else 'S'}_{SYMBOLS[first['name']]}"
        cells = [_minus(f"{first['reference']:.3f} ± {first['reference_half_width']:.3f}")]
        for r in runs:
            row = r["rows"][i]
            lo, hi = row["interval"]
            cells.append(_minus(f"[{lo:.3f}, {hi:.3f}]") + ("" if row["covers"] else " ✗"))
        rows.append([label, *cells])
    rows.append(["covered", ""] + [f"{r['covered']} of {r['indices']}" for r in runs])
    return markdown_table(head, rows)


def readings(d: dict) -> str:
    """One row per reading of the paper: its design, Method 2's T_δ ± the t half-width over the
    seeds, its paired change against jaxpd's reading, what else moves (S_α, T_α, T_β of Method
    2; the mean g) and the failures."""
    rows = []
    for r in d["rows"]:
        m2 = r["method2"]
        rows.append(
            [
                r["what"],
                f"{r['N']} × {r['R']}",
                _minus(f"{r['T_delta']:.3f} ± {r['T_delta_half_width']:.3f}"),
                "" if r["reading"] == "jaxpd" else _minus(f"{r['change']:+.3f} ± {r['change_half_width']:.3f}"),
                _minus(f"{m2['S1']['alpha']:.2f}"),
                _minus(f"{r['T']['alpha']:.2f}"),
                _minus(f"{r['T']['beta']:.2f}"),
                _minus(f"{r['mean_g']:.3f}"),
                r["n_failed"],
            ]
        )
    return markdown_table(
        ["reading", "N × R", "M2 T_δ", "change of T_δ (paired)", "S_α", "T_α", "T_β", "mean g", "failed"], rows
    )


def degenerate_reference(d: dict) -> str:
    """Per packing, size and d: seeds, how many have fewer than 3 survivors, the smallest spread
    ratio and its 1% quantile, and the share of seeds below each threshold (bold: the one used)."""
    thresholds = list(d["rows"][0]["below"])
    rows = []
    for r in d["rows"]:
        if r["min"] is None:
            continue  # fewer than 3 survivors in every seed: too_few_survivors, not this status
        shares = [("–" if r["below"][t] is None else f"{r['below'][t]:.3f}") for t in thresholds]
        rows.append(
            [
                r["packing"],
                r["n_cells"],
                f"{r['d']:g}",
                r["seeds"],
                r["too_few"],
                _minus(f"{max(r['min'], 0.0):.3f}"),
                _minus(f"{max(r['q01'], 0.0):.3f}"),
                *shares,
            ]
        )
    head = ["packing", "cells", "d", "seeds", "< 3 survivors", "smallest ratio", "1% quantile"] + [
        (f"**below {t}**" if float(t) == d["threshold"] else f"below {t}") for t in thresholds
    ]
    return markdown_table(head, rows)


def fit_residual(d: dict) -> str:
    """Per packing, size and d: the runs whose relaxations converged (of all), the fit residual's
    median, 99% quantile and largest value, and how many pass each threshold (bold: the one used)."""
    thresholds = list(d["rows"][0]["above"])
    rows = [
        [
            r["packing"],
            r["dim"],
            r["n_cells"],
            f"{r['d']:g}",
            f"{r['relaxed']} of {r['runs']}",
            f"{r['median']:.3f}",
            f"{r['q99']:.3f}",
            f"{r['max']:.3f}",
            *(r["above"][t] for t in thresholds),
        ]
        for r in d["rows"]
    ]
    head = ["packing", "D", "cells", "d", "runs", "median", "99% quantile", "largest"] + [
        (f"**above {t}**" if float(t) == d["threshold"] else f"above {t}") for t in thresholds
    ]
    return markdown_table(head, rows)


def fidelity_fig5(d: dict) -> str:
    """Fig. 5 per packing: the scene, the simulations per point, whether g rises with α, g at α = 1,
    β = 0, and the δ (1.15 − 1.01) and β (1 − 0) effects: the difference of the extreme curves
    averaged over the α, ± its standard error (paired over the seeds), the α where it is beyond 2
    se, and the verdict."""
    rows = []
    for packing, r in d.get("fig5", {}).items():
        cells = []
        for kind in ("delta", "beta"):
            e, se = r[kind]["effect"]
            more, less = r[kind]["more_shrinkage_2se"], r[kind]["less_shrinkage_2se"]
            if more and less:
                verdict = (
                    f"resolved, its sign changes with α (mean over α {'beyond' if abs(e) > 2 * se else 'below'} 2 se)"
                )
            elif e < -2 * se or more:
                verdict = "more shrinkage" + (" at every α" if more == len(r["alphas"]) else "")
            elif e > 2 * se or less:
                verdict = "less shrinkage" + (" at every α" if less == len(r["alphas"]) else "")
            else:
                verdict = "below 2 se at every α"
            cells += [
                _minus(f"{e:+.4f} ± {se:.4f}"),
                f"{r[kind]['more_shrinkage_2se']} / {r[kind]['less_shrinkage_2se']} of {len(r['alphas'])}",
                verdict,
            ]
        g1, s1 = r["g_at_alpha1_beta0"]
        rows.append(
            [
                packing,
                r["n_cells"],
                r["n_seeds"],
                "yes" if r["rises_with_alpha"] else "no",
                _minus(f"{g1:+.4f} ± {s1:.4f}"),
                *cells,
            ]
        )
    return markdown_table(
        [
            "packing",
            "cells",
            "simulations per point",
            "g rises with α",
            "g at α = 1, β = 0",
            "δ effect",
            "α more / less (2 se)",
            "δ verdict",
            "β effect",
            "α more / less (2 se)",
            "β verdict",
        ],
        rows,
    )


def fidelity_fig6(d: dict) -> str:
    """Fig. 6 per packing and α: the scene, the simulations per point, whether g falls as d grows
    (paired steps; the steps up beyond 2 se), the largest |g| on the α = 1 curve against A1
    (g = 0), the points below A2 beyond 2 se and the smallest margin above A2 (± se, at its d)."""
    rows = []
    for packing, r in d.get("fig6", {}).items():
        for alpha, c in r["curves"].items():
            m, se, x = c["min_margin"]
            a1 = _minus(f"{c['max_abs_a1'][0]:.4f} ± {c['max_abs_a1'][1]:.4f}") if float(alpha) == 1.0 else ""
            falls = "yes" if c["falls_with_d"] else f"no: {c['rises_2se']} steps up beyond 2 se"
            rows.append(
                [
                    packing,
                    r["n_cells"],
                    r["n_seeds"],
                    f"{float(alpha):g}",
                    falls,
                    a1,
                    f"{c['below_a2_2se']} of {len(r['d_effective'])}",
                    _minus(f"{m:+.3f} ± {se:.3f} (d = {x:.2f})"),
                ]
            )
    return markdown_table(
        [
            "packing",
            "cells",
            "simulations per point",
            "α",
            "g falls as d grows",
            "largest abs(g), α = 1 (A1: 0)",
            "below A2 beyond 2 se",
            "point nearest A2: margin ± se",
        ],
        rows,
    )


def fidelity3d_sobol(d: dict) -> str:
    """Table B.1 in the plane and in space: per index, Method 2 and Method 1 ± the 95% half-width
    of the plane's study, of the simulated 3-D study, and the 3-D emulated intervals from each
    training prefix (✗ where the interval misses the simulated 3-D point)."""
    space, plane = d["sobol"]["space"], d["sobol"].get("plane")
    sim = space["simulated"]
    trains = sorted(space["emulated"], key=int)
    head = ["index"]
    for m in ("method2", "method1"):
        tag = "M2" if m == "method2" else "M1"
        if plane is not None:
            head.append(f"{tag}, plane ({plane['n_cells']} cells, N = {plane['N']}, R = {plane['R']})")
        head.append(f"{tag}, space ({space['n_cells']} cells, N = {space['N']}, R = {space['R']})")
        head += [f"{tag}, space emulated from N = {n}" for n in trains]
    rows = []
    for name in ("delta", "alpha", "beta", "dummy"):
        for k in ("S1", "ST"):
            cells = []
            for m in ("method2", "method1"):
                if plane is not None:
                    v = plane["indices"][m][name]
                    cells.append(_minus(f"{v[k]:.2f} ± {v[k + '_conf']:.2f}"))
                v = sim[m][name]
                cells.append(_minus(f"{v[k]:.2f} ± {v[k + '_conf']:.2f}"))
                for n in trains:
                    lo, hi = space["emulated"][n][m][name][k + "_interval"]
                    cells.append(_minus(f"[{lo:.2f}, {hi:.2f}]") + ("" if lo <= v[k] <= hi else " ✗"))
            rows.append([_index_label(f"{m}.{k}.{name}").split(" ", 1)[1], *cells])
    return markdown_table(head, rows)


def scaling3d(d: dict) -> str:
    """One row per scene (2-D lattice, then 3-D FCC ball): cells, seconds per simulation, sims/s,
    relaxation iterations, μs per iteration, the slots it ran with and the most partners a cell
    had; then the exponents p of cost ∝ N^p per dimension."""
    rows = [
        [
            f"{p['dim']}-D",
            p["n"],
            f"{p['wall_s_per_sim']:.3g}",
            f"{p['sims_per_s']:.3g}",
            f"{p['dr_iterations']:,.0f}",
            f"{p['us_per_iteration']:.1f}",
            ", ".join(map(str, p["capacities"])),
            p["max_neighbours"],
        ]
        for p in d["per_n"]
    ]
    for key, what in (
        ("wall_s_per_sim", "s per simulation"),
        ("us_per_iteration", "μs per iteration"),
        ("dr_iterations", "iterations"),
    ):
        e2, e3 = (d["fits"][f"{k}d"][key]["exponent"] for k in (2, 3))
        rows.append(
            [
                f"exponent p, {what}",
                "",
                "",
                "",
                "",
                "",
                "2-D " + ("–" if e2 is None else f"{e2:.2f}"),
                "3-D " + ("–" if e3 is None else f"{e3:.2f}"),
            ]
        )
    return markdown_table(
        ["scene", "cells", "s per simulation", "sims/s", "iterations", "μs per iteration", "slots", "most partners"],
        rows,
    )


def compiled_maps(d: dict) -> str:
    """Maps and RSS after every tenth scene size (and the last) of one process, bound off and on."""
    off, on = d["maps"]["bound off"], d["maps"]["bound on"]
    picks = sorted({*range(0, len(off), 10), len(off) - 1})
    rows = [
        [
            f"{i + 1} ({off[i]['cells']} cells)",
            off[i]["maps"],
            on[i]["maps"],
            fmt(off[i]["rss_mb"], ".0f"),
            fmt(on[i]["rss_mb"], ".0f"),
        ]
        for i in picks
    ]
    rows.append(["most", max(r["maps"] for r in off), max(r["maps"] for r in on), "", ""])
    return markdown_table(["sizes met", "maps, bound off", "maps, bound on", "RSS MB, off", "RSS MB, on"], rows)


def compiled_start(d: dict) -> str:
    """Walls of fresh processes (median of the rounds) and the compiles of one simulation."""
    med = d["command_line_median"]
    rows = [
        ["`jaxpd --help`", fmt(med["help"])],
        ["`jaxpd simulate`, cache off", fmt(med["cache off"])],
        ["`jaxpd simulate`, first (cold cache)", fmt(med["cold cache"])],
        ["`jaxpd simulate`, second (warm cache)", fmt(med["warm cache"])],
        ["programs one `jaxpd simulate` compiles", d["compiles"]["compiles"]],
        [
            "load average before the run (1 min; the walls are only comparable on an idle machine)",
            fmt((d["load_before"] or [None])[0]),
        ],
    ]
    return markdown_table(["fresh process (default scene, 91 cells)", f"s wall (median of {d['rounds']})"], rows)


def kernel_speed(d: dict) -> str:
    """ns per cell-iteration and simulations per second of each scene, this tree beside the baseline."""
    by_scene: dict = {}
    for r in d["rows"]:
        by_scene.setdefault((r["dim"], r["cells"]), {})[r["tree"]] = r
    rows = []
    for (dim, cells), got in by_scene.items():
        this, base = got.get("this", {}), got.get("baseline", {})
        ratio = d.get("speedup", {}).get(f"{dim} {cells}")
        rows.append(
            [
                dim,
                f"{cells:,}",
                fmt(base.get("ns_per_cell_iteration"), ".1f"),
                fmt(this.get("ns_per_cell_iteration"), ".1f"),
                fmt(base.get("sims_per_s"), ".3g"),
                fmt(this.get("sims_per_s"), ".3g"),
                fmt(ratio, ".2f") + ("×" if ratio else ""),
                f"{this.get('dr_iterations', 0):,}",
            ]
        )
    load = fmt((d.get("load_before") or [None])[0])
    note = "`--quick`: a smoke test, not a timing; " if d.get("quick") else ""
    rows.append([f"{note}load average before the run (1 min): {load}", "", "", "", "", "", "", ""])
    header = [
        "scene",
        "cells",
        "ns per cell-iteration, before",
        "after",
        "sims/s, before",
        "after",
        "speed-up",
        "iterations",
    ]
    return markdown_table(header, rows)


def mechanism_cost(d: dict) -> str:
    """Per case (neutral, each mechanism on): ms and iterations per simulation, each over the neutral case's."""
    rows = [
        [
            r["case"] if not r["fixed"] else ", ".join(f"`{k}` {v:g}" for k, v in r["fixed"].items()),
            fmt(1e3 * r["wall_per_simulation_s"], ".0f"),
            fmt(r["wall_over_neutral"], ".2f") + "×",
            f"{r['iterations_per_simulation']:,.0f}",
            fmt(r["iterations_over_neutral"], ".2f") + "×",
            fmt(r["mean_g"], ".4f"),
            f"{r['converged']}/{d['seeds']}",
        ]
        for r in d["rows"]
    ]
    header = ["case", "ms / simulation", "× neutral", "iterations / simulation", "× neutral", "mean g", "converged"]
    return markdown_table(header, rows)


def label_scene(d: dict) -> str:
    """Per label image: its shape, cells, and the median wall seconds of the API and of ``jaxpd scene``."""
    rows = [[r["image"], r["shape"], r["cells"], fmt(r["api_s"], ".2f"), fmt(r["command_s"], ".2f")] for r in d["rows"]]
    header = ["label image", "pixels (voxels)", "cells", "scene_from_labels, s", "jaxpd scene, s"]
    return markdown_table(header, rows)


TABLES = {
    "speed_vs_error": ("speed_vs_error.json", speed_vs_error),
    "g_inc_sensitivity": ("g_inc_sensitivity.json", g_inc_sensitivity),
    "batch_throughput": ("batch_throughput.json", batch_throughput),
    "relaxation": ("relaxation.json", relaxation),
    "calibration": ("calibration.json", calibration),
    "fidelity_a2": ("fidelity.json", fidelity_a2),
    "fidelity_fig5": ("fidelity.json", fidelity_fig5),
    "fidelity_fig6": ("fidelity.json", fidelity_fig6),
    "fidelity3d_a2": ("fidelity3d.json", fidelity_a2),
    "fidelity3d_sobol": ("fidelity3d.json", fidelity3d_sobol),
    "scaling3d": ("scaling3d.json", scaling3d),
    "adaptive_scaling": ("adaptive_sobol.json", adaptive_scaling),
    "adaptive_sobol": ("adaptive_sobol.json", adaptive_sobol),
    "adaptive_indices": ("adaptive_sobol.json", adaptive_indices),
    "adaptive_cost": ("adaptive_sobol.json", adaptive_cost),
    "emulator_validation": ("emulator.json", emulator_validation),
    "emulated_coverage": ("emulated_coverage.json", emulated_coverage),
    "readings": ("readings.json", readings),
    "degenerate_reference": ("degenerate_reference.json", degenerate_reference),
    "compiled_maps": ("compiled_code.json", compiled_maps),
    "compiled_start": ("compiled_code.json", compiled_start),
    "fit_residual": ("fit_residual.json", fit_residual),
    "kernel_speed": ("kernel_speed.json", kernel_speed),
    "label_scene": ("label_scene.json", label_scene),
    "mechanism_cost": ("mechanism_cost.json", mechanism_cost),
}
"""Table name → (its JSON under ``benchmarks/results``, the function rendering it)."""


def render(name: str, record: dict) -> str:
    """The markdown table ``name`` of one result (a JSON record as written)."""
    return _table(name)[1](record)


def _table(name: str):
    if name not in TABLES:
        raise ValueError(f"no table {name!r}; the tables are {', '.join(TABLES)}")
    return TABLES[name]


def render_file(name: str, results: Path = RESULTS, path: Path | None = None) -> str:
    """The table ``name`` of the JSON at ``path`` (default: its file under ``results``)."""
    path = Path(path) if path is not None else Path(results) / _table(name)[0]
    return render(name, json.loads(path.read_text()))


def rewrite(text: str, results: Path = RESULTS) -> str:
    """``text`` (a page) with every table block rendered afresh from the JSON."""
    return BLOCK.sub(lambda m: f"{m.group(1)}\n{render_file(m.group('name'), results)}\n\n{m.group(4)}", text)


def differences(text: str, results: Path = RESULTS) -> list[str]:
    """The names of the blocks of ``text`` that differ from their rendering."""
    return [
        m.group("name")
        for m in BLOCK.finditer(text)
        if m.group("body") != f"\n{render_file(m.group('name'), results)}\n\n"
    ]


def _shown(page) -> str:
    """A page's path as messages show it: relative to the repository where it lies there."""
    try:
        return str(Path(page).resolve().relative_to(ROOT))
    except ValueError:
        return str(page)


def placement(texts: dict) -> dict[str, list]:
    """Table name → the pages (keys of ``texts``, page → its text) whose blocks name it, once per block."""
    where: dict[str, list] = {}
    for page, text in texts.items():
        for m in BLOCK.finditer(text):
            where.setdefault(m.group("name"), []).append(page)
    return where


def misplaced(texts: dict) -> list[str]:
    """What is wrong with where the tables stand: each table of :data:`TABLES` must be in exactly
    one block of ``texts`` (page → its text). Empty when every table stands once."""
    where = placement(texts)
    problems = [f"table {name} is in no page" for name in TABLES if name not in where]
    problems += [
        f"table {name} is in {len(p)} blocks ({', '.join(map(_shown, p))})" for name, p in where.items() if len(p) > 1
    ]
    return problems


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "pages",
        nargs="*",
        type=Path,
        metavar="PAGE",
        help="the pages to rewrite or check (default: README.md and docs/*.md)",
    )
    ap.add_argument(
        "--check",
        action="store_true",
        help="change nothing; exit 1 where a page differs or a table stands in no page or twice",
    )
    ap.add_argument("--print", dest="show", metavar="NAME", choices=sorted(TABLES), help="print one table")
    ap.add_argument("--results", type=Path, default=RESULTS)
    args = ap.parse_args(argv)
    if args.show:
        try:
            print(render_file(args.show, args.results))
        except (ValueError, OSError) as exc:  # its result not there
            print(f"tables.py: error: {exc}", file=sys.stderr)
            return 2
        return 0
    paths = args.pages or pages()
    try:
        texts = {p: p.read_text() for p in paths}
        new = {p: rewrite(text, args.results) for p, text in texts.items()}
        changed = {p: differences(text, args.results) for p, text in texts.items()}
    except (ValueError, OSError) as exc:  # a block naming no table, a result or a page not there
        print(f"tables.py: error: {exc}", file=sys.stderr)
        return 2
    changed = {p: names for p, names in changed.items() if names}
    problems = misplaced(texts)
    for problem in problems:
        print(f"tables.py: {problem}", file=sys.stderr)
    if args.check:
        for p, names in changed.items():
            sys.stdout.writelines(
                difflib.unified_diff(
                    texts[p].splitlines(True), new[p].splitlines(True), _shown(p), "rendered from the JSON"
                )
            )
            print(
                f"{_shown(p)}: tables differ from benchmarks/results: {', '.join(names)}; "
                "run python -m benchmarks.tables",
                file=sys.stderr,
            )
        if changed or problems:
            return 1
        print(f"{len(paths)} pages: {sum(len(BLOCK.findall(t)) for t in texts.values())} tables agree with the JSON")
        return 0
    if changed:
        from jaxpd.io import atomic_path

        for p in changed:
            with atomic_path(p) as tmp:
                Path(tmp).write_text(new[p])
    print(f"rewrote {'; '.join(f'{_shown(p)}: ' + ', '.join(n) for p, n in changed.items()) or 'nothing'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
