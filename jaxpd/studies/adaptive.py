"""Adaptive Sobol study: how many simulations give indices whose 95% intervals are at most ``H``.

The design of :mod:`jaxpd.studies.sobol` (``C = 6 N`` Saltelli samples × ``R`` seeds) is grown from
``(N0, R0)`` by doubling either ``N`` or ``R`` until every targeted index (``S`` and ``T`` of
δ, α, β and the dummy γ, for Method 1 and Method 2) has an interval half-width ``<= H``, or the
next doubling would exceed the budget. Each step simulates only the new blocks: the simulations
live in one :func:`jaxpd.studies.runner.run_study` folder per block of base points ``[n0, n1)`` × block of
seeds ``[r0, r1)`` (``out/blocks/N{n0}-{n1}_R{r0}-{r1}``), the blocks of the doubling
``[0, N0), [N0, 2 N0), [2 N0, 4 N0) …``. That is sound because the Saltelli design for ``N`` is
the first ``6 N`` rows of the design for ``2 N`` with the same sample seed (:func:`sample`
checks it) and a seed's noise ω(r) does not depend on which other seeds run. A rerun, or a
continuation with a larger budget, walks the same path over the blocks on disk and computes
nothing it already has.

**First-order estimator.** Both methods take ``S1`` from :func:`jaxpd.studies.sobol.first_order_combined`:
per index, the minimum-variance mix of SALib's (Saltelli et al. 2010) and Janon et al.'s (2014)
estimator over the same simulations. On the 91-cell scene ``S_α ≈ 0.86``, where SALib's estimator
is least precise (its error does not vanish as ``S → 1``) and Janon's most: at ``N = 2048, R = 4``
Method 1's ``S_α`` half-width is ±0.012 against SALib's ±0.055, the ``N = 4096`` SALib would need
for ±0.05 made unnecessary. The small indices keep SALib's (weight ≈ 1). Totals stay SALib's
(Jansen). ``jaxpd sobol`` without a target keeps SALib's estimators, the paper's.

**Where the next doubling goes (N or R).** Both double the simulations, so the rule picks the
one predicted to shrink the worst ``half-width / H`` more. The prediction comes from variance
terms measured at the current design for every index ``j`` (``z`` the normal and ``t_{R-1}``
the Student quantile of the interval):

* ``u_j = N · mean_r (c_rj / z)²``: one seed's sampling variance × ``N``, from the bootstrap
  half-widths ``c_rj`` of each seed's own analysis (``sobol.analyze_method2``'s ``*_boot_seeds``);
* ``m_j = N · (h1_j / z)²``: Method 1's sampling variance × ``N`` (``h1_j`` its bootstrap
  half-width), the sampling variance of the seed mean ``ḡ_R``.

Every seed runs the same design, so one seed's sampling error splits into a part ``a/N``
common to all seeds (the design's own error) and a part ``b/N`` that differs between seeds:
``u = a + b`` and, averaged over ``R`` seeds, ``m = a + b/R``; hence ``b = (u − m) R / (R − 1)``
and ``a = m − b/R`` (both clamped at 0). **Method 1** analyses ``ḡ_R``:
**h1(N, R) = z √((a + b/R) / N)**: doubling ``N`` halves the variance, doubling ``R`` only its
``b`` part. **Method 2** averages ``R`` per-seed indices ``S_r``, whose spread is the seed's own
``s²`` (the interaction with ω) plus the seed-specific sampling part: ``var_r(S_r) = s² + b/N``,
so ``s² = max(var_r − b/N, 0)`` and **h2(N, R) = t_{R−1} √((s² + b/N) / R)**: doubling ``R``
halves all of it (and lowers ``t``), doubling ``N`` only the ``b/N`` part. (The common part
``a/N`` is in neither: Method 2's t-interval over seeds cannot see an error every seed shares;
Method 1's bootstrap carries it.) So the rule sends effort to ``N`` while Method 1 (or Method 2's
sampling part) limits, and to ``R`` once the seeds' own spread does: the measured terms decide,
not a fixed split. :func:`plan` walks the same rule on the measured terms to predict the cost
of a tighter target.
"""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ..checks import ParameterError, check_number, is_integer, is_power_of_two
from ..model.params import Settings
from .design import NAMES, SYMBOLS, sample
from .sobol import analyze_method1, analyze_method2

__all__ = ["TARGETS", "PAPER_SIMULATIONS", "BOOTSTRAP", "AdaptiveStudy", "check_settings", "check_target",
           "check_budget", "design_cost", "blocks", "analyse", "predict", "worst_index", "worst_ratio", "choose",
           "plan", "run"]

TARGETS = ("method1.S1", "method1.ST", "method2.S1", "method2.ST")
"""The index families a target may cover: method × ``S1`` (first order) or ``ST`` (total)."""
PAPER_SIMULATIONS = 105_000  # Table B.1: R = 70 seeds × C = 1500 samples
BOOTSTRAP = 200  # bootstrap resamples per analysis (SALib's and the combined first-order estimator's)
KEYS = ("S1", "ST")
D2 = len(NAMES) + 2  # Saltelli rows per base point


def check_target(target_ci, name: str = "target_ci") -> float:
    """The target half-width ``H``: a finite number in ``(0, 1]`` (indices lie in ``[0, 1]``)."""
    H = check_number(name, target_ci)
    if not (math.isfinite(H) and 0 < H <= 1):
        raise ParameterError(f"{name} must be a half-width in (0, 1], got {target_ci!r}")
    return H


def design_cost(N: int, R: int) -> int:
    """Simulations of the design ``(N, R)``: ``C R = 6 N R``."""
    return D2 * int(N) * int(R)


def check_budget(budget, N0: int, R0: int, name: str = "budget") -> int:
    """The most simulations the design may hold: an integer (an integral float such as ``1e5``
    is accepted) of at least one starting design, ``6 N0 R0``."""
    if isinstance(budget, str):
        try:
            budget = float(budget)
        except ValueError:
            pass
    if isinstance(budget, bool) or not isinstance(budget, (int, np.integer, float, np.floating)) or (
            isinstance(budget, (float, np.floating)) and not (math.isfinite(budget) and float(budget).is_integer())):
        raise ParameterError(f"{name} must be an integer number of simulations, got {budget!r}")
    smallest = design_cost(N0, R0)
    if int(budget) < smallest:
        raise ParameterError(f"{name} {int(budget)} is smaller than the starting design N = {N0} × R = {R0} "
                             f"({smallest} simulations); give at least {smallest}")
    return int(budget)


def _check_start(N0, R0, targets, names=("N0", "R0", "targets")) -> tuple[str, ...]:
    if not is_power_of_two(N0, 2):
        raise ParameterError(f"{names[0]} (the starting N) must be a power of two >= 2, got {N0!r}")
    if not is_integer(R0) or R0 < 2:
        raise ParameterError(f"{names[1]} (the starting R) must be an integer >= 2 (Method 2's interval needs two "
                             f"seeds), got {R0!r}")
    targets = tuple(targets)
    bad = [t for t in targets if t not in TARGETS]
    if bad or not targets:
        raise ParameterError(f"{names[2]} must be a non-empty subset of {', '.join(TARGETS)}, got {list(targets)}")
    return targets


def blocks(start: int, size: int) -> list[tuple[int, int]]:
    """The doubling blocks ``[0, start), [start, 2 start), …`` that make ``[0, size)``
    (``size = start · 2^k``)."""
    edges = [0, int(start)]
    while edges[-1] < size:
        edges.append(2 * edges[-1])
    if edges[-1] != size:
        raise ValueError(f"{size} is not {start} times a power of two")
    return list(zip(edges[:-1], edges[1:]))


def _design(N: int, sample_seed: int, previous: np.ndarray | None) -> np.ndarray:
    samples = sample(N, seed=sample_seed)
    if previous is not None and not np.array_equal(samples[: len(previous)], previous):
        raise RuntimeError(f"SALib's design for N = {N} does not start with the design for N = {N // 2}: "
                           "the blocks on disk cannot be reused (SALib's sampler changed)")
    return samples


class _Block(NamedTuple):
    g: np.ndarray
    status: np.ndarray
    computed: int  # simulations computed in this call
    seconds: float  # compute seconds of the block over all calls (block.json)


def _chunks_on_disk(folder: Path) -> set[int]:
    """Indices of the chunks of the study in ``folder`` that are on disk (``chunk_XXXXX.npz``)."""
    return {int(p.stem[6:]) for p in (folder / "chunks").glob("chunk_*.npz")}


def _simulate_block(samples, base, seeds, d, settings, folder: Path, opts: dict) -> _Block:
    """One block of base points ``base = (n0, n1)`` × seeds ``[r0, r1)`` through ``run_study``."""
    import json

    from ..io import write_json
    from .runner import chunk_size_for, run_study

    chunk = chunk_size_for(folder, opts["chunk_size"])
    rows = samples[D2 * base[0]: D2 * base[1]]
    n_jobs = len(rows) * (seeds[1] - seeds[0])
    before = _chunks_on_disk(folder)
    res = run_study(rows, np.arange(*seeds), d, settings, folder, chunk_size=chunk, layout=opts["layout"],
                    workers=opts["workers"], lanes=opts["lanes"], repair=opts["repair"], progress=opts["progress"],
                    executor=opts["executor"])
    computed = sum(min(chunk, n_jobs - k * chunk) for k in _chunks_on_disk(folder) - before)
    ledger = folder / "block.json"
    try:
        seconds = float(json.loads(ledger.read_text())["compute_seconds"])
    except Exception:
        seconds = 0.0
    if computed or not ledger.exists():
        seconds += res.seconds
        write_json(ledger, {"compute_seconds": seconds, "simulations": n_jobs, "base_points": list(base),
                            "seeds": list(seeds)})
    return _Block(np.asarray(res.data["g"]), np.asarray(res.data["status"]), computed, seconds)


def _quantiles(R: int, conf_level: float) -> tuple[float, float]:
    from scipy import stats

    return float(stats.norm.ppf(0.5 + conf_level / 2)), float(stats.t.ppf(0.5 + conf_level / 2, max(R - 1, 1)))


def analyse(g, conf_level: float = 0.95) -> dict:
    """Both methods on ``g`` ``(R, 6 N)`` (first-order indices by the combined estimator, module
    docstring) and the variance terms of the module docstring:
    ``{"indices", "half_widths": {method: {key: {name}}}, "terms": {key: {"u", "m", "s2", "a", "b":
    {name}}}, "N", "R"}``. Raises ``ValueError`` where an analysis is undefined."""
    g = np.asarray(g, dtype=float)
    m1 = analyze_method1(g, conf_level, num_resamples=BOOTSTRAP, first_order="combined")
    m2 = analyze_method2(g, conf_level, num_resamples=BOOTSTRAP, first_order="combined")
    N, R = g.shape[1] // D2, m2["n_seeds_used"]
    z = _quantiles(R, conf_level)[0]
    terms = {key: {k: {} for k in ("u", "m", "s2", "a", "b")} for key in KEYS}
    for key in KEYS:
        for n in NAMES:
            u = N * float(np.mean((np.asarray(m2[key + "_boot_seeds"][n]) / z) ** 2))
            m = N * (m1[key + "_conf"][n] / z) ** 2
            b = max(u - m, 0.0) * R / (R - 1) if R > 1 else 0.0
            s2 = max(m2[key + "_std"][n] ** 2 - b / N, 0.0)
            for k, v in (("u", u), ("m", m), ("s2", s2), ("a", max(m - b / R, 0.0)), ("b", b)):
                terms[key][k][n] = float(v)
    return {
        "N": N, "R": R,
        "indices": {"method1": {k: m1[k] for k in KEYS}, "method2": {k: m2[k] for k in KEYS}},
        "half_widths": {"method1": {k: m1[k + "_conf"] for k in KEYS}, "method2": {k: m2[k + "_conf"] for k in KEYS}},
        "terms": terms,
    }


def predict(terms: dict, N: int, R: int, conf_level: float = 0.95) -> dict:
    """Half-widths ``{method: {key: {name}}}`` the terms predict for the design ``(N, R)``."""
    z, t = _quantiles(R, conf_level)
    out = {"method1": {}, "method2": {}}
    for key in KEYS:
        T = terms[key]
        out["method1"][key] = {n: z * math.sqrt((T["a"][n] + T["b"][n] / R) / N) for n in NAMES}
        out["method2"][key] = {n: t * math.sqrt((T["s2"][n] + T["b"][n] / N) / R) for n in NAMES}
    return out


def worst_index(half_widths: dict, H: float, targets=TARGETS) -> tuple[float, str]:
    """The largest ``half-width / H`` over the targeted indices (``inf`` where one is undefined)
    and which index it is (``"method1.S1.alpha"``)."""
    ratios = {}
    for target in targets:
        method, key = target.split(".")
        for n in NAMES:
            r = half_widths[method][key][n] / H
            ratios[f"{target}.{n}"] = r if np.isfinite(r) else math.inf
    label = max(ratios, key=ratios.get)
    return ratios[label], label


def worst_ratio(half_widths: dict, H: float, targets=TARGETS) -> float:
    """:func:`worst_index`'s ratio alone."""
    return worst_index(half_widths, H, targets)[0]


def choose(terms: dict, N: int, R: int, H: float, targets=TARGETS, conf_level: float = 0.95) -> str:
    """``"N"`` or ``"R"``: the doubling predicted to leave the smaller worst ratio (``N`` on a tie)."""
    by_N = worst_ratio(predict(terms, 2 * N, R, conf_level), H, targets)
    by_R = worst_ratio(predict(terms, N, 2 * R, conf_level), H, targets)
    return "N" if by_N <= by_R else "R"


def plan(terms: dict, N: int, R: int, H: float, targets=TARGETS, budget: float = 1e9,
         conf_level: float = 0.95) -> list[dict]:
    """The designs the rule would visit from ``(N, R)`` if the terms held: ``[{"N", "R",
    "simulations", "worst_ratio"}]`` up to the first predicted to meet ``H`` (or the budget)."""
    path = []
    while True:
        ratio = worst_ratio(predict(terms, N, R, conf_level), H, targets)
        path.append({"N": N, "R": R, "simulations": design_cost(N, R), "worst_ratio": ratio})
        if ratio <= 1 or 2 * design_cost(N, R) > budget or not np.isfinite(ratio):
            return path
        if choose(terms, N, R, H, targets, conf_level) == "N":
            N *= 2
        else:
            R *= 2


class AdaptiveStudy(NamedTuple):
    """What :func:`run` computed: ``record`` (the content of ``adaptive.json``: settings, every
    step's design, cost, indices and half-widths, the reason it stopped, the variance terms and
    the predicted cost of the target), the last design's ``g``/``status`` ``(R, 6 N)``, ``files``."""

    record: dict
    g: np.ndarray
    status: np.ndarray
    files: tuple[Path, ...]

    @property
    def reached(self) -> bool:
        return self.record["reason"] == "target"


def check_settings(target_ci, budget, N0, R0, targets=TARGETS, cli: bool = False):
    """``(H, budget, targets)`` checked (:func:`check_target`, :func:`check_budget`, the start
    design and the targets), or :class:`jaxpd.ParameterError` naming the argument (as the
    command line spells it when ``cli``)."""
    names = ("--target-ci", "--budget", "--N", "--R", "--targets") if cli else (
        "target_ci", "budget", "N0", "R0", "targets")
    targets = _check_start(N0, R0, targets, names[2:])
    return check_target(target_ci, names[0]), check_budget(budget, N0, R0, names[1]), targets


def run(target_ci: float, budget: int, d: float = 0.5, settings: Settings = Settings(), out="out/adaptive_sobol", *,
        N0: int = 16, R0: int = 2, targets=TARGETS, sample_seed: int = 0, conf_level: float = 0.95,
        chunk_size: int | None = None, layout: str | None = None, workers: int | None = None,
        lanes: int | None = None, repair: bool = False, progress: bool = True, log=print,
        executor=None) -> AdaptiveStudy:
    """Grow the design from ``(N0, R0)`` (seeds ``0 … R − 1``, samples ``sample(N, sample_seed)``,
    death fraction ``d``) until every index of ``targets`` has a ``conf_level`` half-width
    ``<= target_ci`` (``reason = "target"``) or the next doubling would make the design larger
    than ``budget`` simulations (``reason = "budget"``). Simulations are cached in
    ``out/blocks`` (module docstring); ``out/adaptive.json`` (the trajectory) is rewritten
    atomically after every step and ``out/adaptive.png`` drawn from it. Every argument is
    checked before anything is simulated (:class:`jaxpd.ParameterError`); Ctrl-C raises
    :class:`jaxpd.studies.runner.StudyInterrupted` with every finished chunk on disk. ``log`` receives one
    line per step (``None``: silent). ``executor`` (a Dask client) computes the blocks' chunks
    (:func:`jaxpd.studies.runner.run_study`)."""
    from ..checks import check_fraction
    from ..figures.sobol import plot_trajectory
    from ..io import write_json
    from ..model.packing import n_cells_for_rings
    from ..model.status import failure_record

    H, budget, targets = check_settings(target_ci, budget, N0, R0, targets)
    check_fraction(d)
    settings = settings.validate()
    out = Path(out)
    opts = {"chunk_size": chunk_size, "layout": layout, "workers": workers, "lanes": lanes, "repair": repair,
            "progress": progress, "executor": executor}
    record = {"target_ci": H, "budget": budget, "targets": list(targets), "N0": N0, "R0": R0, "d": d,
              "sample_seed": sample_seed, "conf_level": conf_level, "n_cells": n_cells_for_rings(settings.rings),
              "settings": dataclasses.asdict(settings), "paper_simulations": PAPER_SIMULATIONS,
              "first_order": "combined",
              "reason": None, "steps": []}
    t_start, N, R, samples = time.perf_counter(), N0, R0, None
    while True:
        samples = _design(N, sample_seed, samples)
        g = np.full((R, len(samples)), np.nan)
        status = np.zeros((R, len(samples)), np.int64)
        computed, seconds = 0, 0.0
        for base in blocks(N0, N):
            for seeds in blocks(R0, R):
                folder = out / "blocks" / f"N{base[0]}-{base[1]}_R{seeds[0]}-{seeds[1]}"
                blk = _simulate_block(samples, base, seeds, d, settings, folder, opts)
                cols = slice(D2 * base[0], D2 * base[1])
                g[seeds[0]:seeds[1], cols], status[seeds[0]:seeds[1], cols] = blk.g, blk.status
                computed, seconds = computed + blk.computed, seconds + blk.seconds
        step = {"N": N, "R": R, "C": len(samples), "simulations": g.size, "new_simulations": computed,
                "compute_seconds": seconds, "wall_seconds": time.perf_counter() - t_start,
                **failure_record(status)}
        try:
            res = analyse(g, conf_level)
            (ratio, worst), undefined = worst_index(res["half_widths"], H, targets), None
        except ValueError as exc:
            res, ratio, worst, undefined = None, math.inf, None, str(exc)
        step |= {"indices": res and res["indices"], "half_widths": res and res["half_widths"],
                 "terms": res and res["terms"], "worst_ratio": ratio, "worst_index": worst, "undefined": undefined,
                 "next": None}
        if ratio <= 1:
            record["reason"] = "target"
        elif 2 * g.size > budget:
            record["reason"] = "budget"
        else:
            step["next"] = "N" if res is None else choose(res["terms"], N, R, H, targets, conf_level)
        record["steps"].append(step)
        record |= {"N": N, "R": R, "simulations": g.size, "compute_seconds": seconds,
                   "wall_seconds": step["wall_seconds"]}
        if res is not None:
            record["predicted"] = plan(res["terms"], N, R, H, targets, conf_level=conf_level)[-1]
        write_json(out / "adaptive.json", record)
        plot_trajectory(record, out / "adaptive.png", SYMBOLS)
        if log is not None:
            log(f"N = {N:5d}, R = {R:3d}: {g.size:7d} simulations ({computed} new), worst half-width / target "
                f"{ratio:.2f} ({worst})"
                + (f", next: double {step['next']}" if step["next"] else f"; stop ({record['reason']})"))
        if record["reason"]:
            return AdaptiveStudy(record, g, status, (out / "adaptive.json", out / "adaptive.png"))
        N, R = (2 * N, R) if step["next"] == "N" else (N, 2 * R)
