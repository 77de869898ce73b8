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

The analysis of each step and the rule that picks the next doubling are in
:mod:`jaxpd.studies.adaptive_rule`.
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
from .adaptive_rule import (BOOTSTRAP, D2, TARGETS, analyse, choose, design_cost, plan, predict, worst_index,
                            worst_ratio)
from .design import SYMBOLS, sample

__all__ = ["TARGETS", "PAPER_SIMULATIONS", "BOOTSTRAP", "AdaptiveStudy", "check_settings", "check_target",
           "check_budget", "design_cost", "blocks", "analyse", "predict", "worst_index", "worst_ratio", "choose",
           "plan", "run"]

PAPER_SIMULATIONS = 105_000  # Table B.1: R = 70 seeds × C = 1500 samples


def check_target(target_ci, name: str = "target_ci") -> float:
    """The target half-width ``H``: a finite number in ``(0, 1]`` (indices lie in ``[0, 1]``)."""
    H = check_number(name, target_ci)
    if not (math.isfinite(H) and 0 < H <= 1):
        raise ParameterError(f"{name} must be a half-width in (0, 1], got {target_ci!r}")
    return H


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
                    workers=opts["workers"], lanes=opts["lanes"], repair=opts["repair"], progress=opts["progress"])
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
        lanes: int | None = None, repair: bool = False, progress: bool = True, log=print) -> AdaptiveStudy:
    """Grow the design from ``(N0, R0)`` (seeds ``0 … R − 1``, samples ``sample(N, sample_seed)``,
    death fraction ``d``) until every index of ``targets`` has a ``conf_level`` half-width
    ``<= target_ci`` (``reason = "target"``) or the next doubling would make the design larger
    than ``budget`` simulations (``reason = "budget"``). Simulations are cached in
    ``out/blocks`` (module docstring); ``out/adaptive.json`` (the trajectory) is rewritten
    atomically after every step and ``out/adaptive.png`` drawn from it. Every argument is
    checked before anything is simulated (:class:`jaxpd.ParameterError`); Ctrl-C raises
    :class:`jaxpd.studies.runner.StudyInterrupted` with every finished chunk on disk. ``log`` receives one
    line per step (``None``: silent)."""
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
            "progress": progress}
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
