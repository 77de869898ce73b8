"""Adaptive Sobol study: how many simulations give indices whose 95% intervals are at most ``H``.

The Saltelli design of a study design (:class:`jaxpd.studies.design.Design`, Table 1's by
default: ``C = 6 N`` samples of δ, α, β and the dummy γ; ``C = (D + 2) N`` for ``D`` sampled
columns) × ``R`` seeds is grown from ``(N0, R0)`` by doubling either ``N`` or ``R`` until every
targeted index (``S`` and ``T`` of every column, for Method 1 and Method 2, of every output that
varies) has an interval half-width ``<= H``, or the next doubling would exceed the budget. Each
step simulates only the new blocks: the simulations
live in one :func:`jaxpd.studies.runner.run_study` folder per block of base points ``[n0, n1)`` × block of
seeds ``[r0, r1)`` (``out/blocks/N{n0}-{n1}_R{r0}-{r1}``), the blocks of the doubling
``[0, N0), [N0, 2 N0), [2 N0, 4 N0) …``. That is sound because the Saltelli design for ``N`` is
the first ``(D + 2) N`` rows of the design for ``2 N`` with the same sample seed (checked at
every step) and a seed's noise ω(r) does not depend on which other seeds run. A rerun, or a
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
from .adaptive_rule import TARGETS, analyse_outputs, choose, design_cost, plan
from .design import TABLE1, Design
from .runner import RunOptions, run_study

__all__ = ["PAPER_SIMULATIONS", "AdaptiveStudy", "check_settings", "blocks", "run_adaptive_study"]

PAPER_SIMULATIONS = 105_000  # Table B.1: R = 70 seeds × C = 1500 samples


def _check_target(target_ci, name: str = "target_ci") -> float:
    """The target half-width ``H``: a finite number in ``(0, 1]`` (indices lie in ``[0, 1]``)."""
    H = check_number(name, target_ci)
    if not (math.isfinite(H) and 0 < H <= 1):
        raise ParameterError(f"{name} must be a half-width in (0, 1], got {target_ci!r}")
    return H


def _check_budget(budget, N0: int, R0: int, name: str = "budget", D: int = TABLE1.D) -> int:
    """The most simulations the design may hold: an integer (an integral float such as ``1e5``
    is accepted) of at least one starting design, ``(D + 2) N0 R0`` (``6 N0 R0`` for Table 1)."""
    if isinstance(budget, str):
        try:
            budget = float(budget)
        except ValueError:
            pass
    if (
        isinstance(budget, bool)
        or not isinstance(budget, (int, np.integer, float, np.floating))
        or (isinstance(budget, (float, np.floating)) and not (math.isfinite(budget) and float(budget).is_integer()))
    ):
        raise ParameterError(f"{name} must be an integer number of simulations, got {budget!r}")
    smallest = design_cost(N0, R0, D)
    if int(budget) < smallest:
        raise ParameterError(
            f"{name} {int(budget)} is smaller than the starting design N = {N0} × R = {R0} "
            f"({smallest} simulations); give at least {smallest}"
        )
    return int(budget)


def _check_start(N0, R0, targets, names=("N0", "R0", "targets")) -> tuple[str, ...]:
    if not is_power_of_two(N0, 2):
        raise ParameterError(f"{names[0]} (the starting N) must be a power of two >= 2, got {N0!r}")
    if not is_integer(R0) or R0 < 2:
        raise ParameterError(
            f"{names[1]} (the starting R) must be an integer >= 2 (Method 2's interval needs two seeds), got {R0!r}"
        )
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


def _samples(design: Design, N: int, sample_seed: int, previous: np.ndarray | None) -> np.ndarray:
    samples = design.sample(N, seed=sample_seed)
    if previous is not None and not np.array_equal(samples[: len(previous)], previous):
        raise RuntimeError(
            f"SALib's design for N = {N} does not start with the design for N = {N // 2}: "
            "the blocks on disk cannot be reused (SALib's sampler changed)"
        )
    return samples


class _Block(NamedTuple):
    """Simulations of a block (or of a step's whole design, every block)."""

    g: np.ndarray
    values: dict  # every output of the design, (seeds, rows)
    status: np.ndarray
    computed: int  # simulations computed in this call
    seconds: float  # compute seconds over all calls (block.json)


def _chunks_on_disk(folder: Path) -> set[int]:
    """Indices of the chunks of the study in ``folder`` that are on disk (``chunk_XXXXX.npz``)."""
    return {int(p.stem[6:]) for p in (folder / "chunks").glob("chunk_*.npz")}


def _simulate_block(samples, base, seeds, d, settings, folder: Path, options: RunOptions, design: Design) -> _Block:
    """One block of base points ``base = (n0, n1)`` × seeds ``[r0, r1)`` through ``run_study``."""
    import json

    from ..io import write_json
    from ..model.scene import scene_cells

    options = options.resuming(folder)
    chunk = options.chunk_size
    rows = samples[(design.D + 2) * base[0] : (design.D + 2) * base[1]]
    n_jobs = len(rows) * (seeds[1] - seeds[0])
    before = _chunks_on_disk(folder)
    res = run_study(rows, np.arange(*seeds), d, settings, folder, options=options, design=design)
    computed = sum(min(chunk, n_jobs - k * chunk) for k in _chunks_on_disk(folder) - before)
    ledger = folder / "block.json"
    try:
        seconds = float(json.loads(ledger.read_text())["compute_seconds"])
    except Exception:
        seconds = 0.0
    if computed or not ledger.exists():
        seconds += res.seconds
        write_json(
            ledger, {"compute_seconds": seconds, "simulations": n_jobs, "base_points": list(base), "seeds": list(seeds)}
        )
    values = design.output_values(res.data, rows, d, scene_cells(settings))
    return _Block(np.asarray(res.data["g"]), values, np.asarray(res.data["status"]), computed, seconds)


class AdaptiveStudy(NamedTuple):
    """What :func:`run_adaptive_study` computed: ``record`` (the content of ``adaptive.json``: settings, the
    design, every step's design, cost, indices and half-widths, the reason it stopped, the
    variance terms and the predicted cost of the target), the last design's ``g``/``status``
    ``(R, C)``, ``files``, and ``outputs``: every output of the design ``(R, C)`` there."""

    record: dict
    g: np.ndarray
    status: np.ndarray
    files: tuple[Path, ...]
    outputs: dict = {}

    @property
    def reached(self) -> bool:
        return self.record["reason"] == "target"


def check_settings(target_ci, budget, N0, R0, targets=TARGETS, cli: bool = False, design: Design = TABLE1):
    """``(H, budget, targets)`` checked (:func:`_check_target`, :func:`_check_budget` for the
    design's ``D + 2`` rows per base point, the start design and the targets), or
    :class:`jaxpd.ParameterError` naming the argument (as the command line spells it when ``cli``)."""
    names = (
        ("--target-ci", "--budget", "--N", "--R", "--targets")
        if cli
        else ("target_ci", "budget", "N0", "R0", "targets")
    )
    targets = _check_start(N0, R0, targets, names[2:])
    return _check_target(target_ci, names[0]), _check_budget(budget, N0, R0, names[1], design.D), targets


def _step_outputs(values: dict, H: float, targets, conf_level: float, design: Design) -> dict:
    """One step's analysis: the first output's indices, half-widths and terms and the worst ratio
    over the targeted outputs at the top, every output's entry under ``outputs``."""
    problem = design.problem()
    entries, ratio, worst, undefined = analyse_outputs(values, H, targets, conf_level, problem)
    first = entries[design.outputs[0]]
    top = {k: first.get(k) for k in ("indices", "half_widths", "terms")}
    return {**top, "worst_ratio": ratio, "worst_index": worst, "undefined": undefined, "outputs": entries}


def _targeted_terms(step: dict) -> dict:
    """``{output: terms}`` of the outputs the step targets (those that vary)."""
    return {o: e["terms"] for o, e in step["outputs"].items() if "constant" not in e}


def _drawn(record: dict) -> dict:
    """The record as :func:`jaxpd.figures.sobol.plot_trajectory` draws it: each step's half-widths
    those of the first output that varies (the figure shows one output)."""
    entries = record["steps"][-1]["outputs"]
    output = next((o for o, e in entries.items() if "constant" not in e), next(iter(entries)))
    steps = [{**s, "half_widths": s["outputs"][output].get("half_widths")} for s in record["steps"]]
    return {**record, "steps": steps}


def _simulate(samples, N0: int, R0: int, N: int, R: int, d, settings, out: Path, options, design) -> _Block:
    """The design of ``samples`` × ``R`` seeds, block by block (:func:`blocks`), from ``out/blocks``."""
    rows = design.D + 2
    g = np.full((R, len(samples)), np.nan)
    values = {o: np.full((R, len(samples)), np.nan) for o in design.outputs}
    status = np.zeros((R, len(samples)), np.int64)
    computed, seconds = 0, 0.0
    for base in blocks(N0, N):
        for seeds in blocks(R0, R):
            folder = out / "blocks" / f"N{base[0]}-{base[1]}_R{seeds[0]}-{seeds[1]}"
            blk = _simulate_block(samples, base, seeds, d, settings, folder, options, design)
            cols, at = slice(rows * base[0], rows * base[1]), slice(*seeds)
            for o, v in blk.values.items():
                values[o][at, cols] = v
            g[at, cols], status[at, cols] = blk.g, blk.status
            computed, seconds = computed + blk.computed, seconds + blk.seconds
    return _Block(g, values, status, computed, seconds)


def _warnings(step: dict, values: dict, samples, design: Design, d: float, settings: Settings) -> list:
    """The warnings of a step's analyses (:func:`jaxpd.studies.index_warnings.study_warnings`): each
    method's indices with their half-widths, and the outputs of the step's simulations."""
    from .index_warnings import study_warnings

    entries = {}
    for o, e in step["outputs"].items():
        if "constant" in e:
            entries[o] = e
            continue
        indices, half = e.get("indices") or {}, e.get("half_widths") or {}
        conf = {m: {k + "_conf": v for k, v in half.get(m, {}).items()} for m in indices}
        entries[o] = {m: {**indices[m], **conf[m]} for m in indices}
    seeds = np.arange(len(next(iter(values.values()))))
    more = "a larger --budget, so that the design can grow"
    return study_warnings(entries, values, samples, seeds, design, d, settings, more)


def _log_line(step: dict, record: dict) -> str:
    """The line a step logs: its size, what was new, the worst ratio, and what comes next."""
    defined = step["undefined"] is None
    worst = step["worst_index"] or ("every output is constant" if defined else "undefined")
    return (
        f"N = {step['N']:5d}, R = {step['R']:3d}: {step['simulations']:7d} simulations "
        f"({step['new_simulations']} new), worst half-width / target {step['worst_ratio']:.2f} ({worst})"
        + (f", next: double {step['next']}" if step["next"] else f"; stop ({record['reason']})")
    )


def run_adaptive_study(
    target_ci: float,
    budget: int,
    d: float = 0.5,
    settings: Settings = Settings(),
    out="out/adaptive_sobol",
    *,
    start: tuple[int, int] = (16, 2),
    targets=TARGETS,
    sample_seed: int = 0,
    conf_level: float = 0.95,
    options: RunOptions = RunOptions(),
    log=print,
    design: Design = TABLE1,
) -> AdaptiveStudy:
    """Grow the design from ``start = (N0, R0)`` (seeds ``0 … R − 1``, samples ``design.sample(N,
    sample_seed)``, Table 1's by default; death fraction ``d`` unless the design varies or fixes
    it) until every index of ``targets`` of every output of the design that varies has a
    ``conf_level`` half-width ``<= target_ci`` (``reason = "target"``) or the next doubling
    would make the design larger than ``budget`` simulations (``reason = "budget"``). An output
    that does not vary over the design is reported as constant and not targeted. Simulations are
    cached in ``out/blocks`` (module docstring), run as ``options`` says
    (:class:`jaxpd.studies.runner.RunOptions`); ``out/adaptive.json`` (the trajectory: each
    step's first output at the step's top, every output's under ``outputs``; the design under
    ``design``, the last step's ``warnings`` of :mod:`jaxpd.studies.index_warnings`) is
    rewritten atomically after every step and ``out/adaptive.png`` drawn from it.
    Every argument is checked before anything is simulated (:class:`jaxpd.ParameterError`);
    Ctrl-C raises :class:`jaxpd.studies.runner.StudyInterrupted` with every finished chunk on
    disk. ``log`` receives one line per step (``None``: silent)."""
    from ..checks import check_fraction
    from ..figures.sobol import plot_trajectory
    from ..io import write_json
    from ..model.scene import scene_cells
    from ..model.status import failure_record

    (N0, R0), out = start, Path(out)
    H, budget, targets = check_settings(target_ci, budget, N0, R0, targets, design=design)
    d = design.death_fraction(d)
    check_fraction(d)
    settings = settings.validate()
    record = {"target_ci": H, "budget": budget, "targets": list(targets), "N0": N0, "R0": R0}
    record |= {"d": "varied" if "d" in design.names else d, "sample_seed": sample_seed, "conf_level": conf_level}
    record |= {"n_cells": scene_cells(settings), "settings": dataclasses.asdict(settings)}
    record |= {"paper_simulations": PAPER_SIMULATIONS, "first_order": "combined", "reason": None, "steps": []}
    record["design"] = design.record()
    t_start, N, R, samples = time.perf_counter(), N0, R0, None
    while True:
        samples = _samples(design, N, sample_seed, samples)
        sim = _simulate(samples, N0, R0, N, R, d, settings, out, options, design)
        step = {"N": N, "R": R, "C": len(samples), "simulations": sim.g.size, "new_simulations": sim.computed}
        step |= {"compute_seconds": sim.seconds, "wall_seconds": time.perf_counter() - t_start}
        step |= failure_record(sim.status) | _step_outputs(sim.values, H, targets, conf_level, design) | {"next": None}
        ratio, defined = step["worst_ratio"], step["undefined"] is None
        if ratio <= 1:
            record["reason"] = "target"
        elif 2 * sim.g.size > budget:
            record["reason"] = "budget"
        else:
            step["next"] = choose(_targeted_terms(step), N, R, H, targets, conf_level) if defined else "N"
        record["steps"].append(step)
        record["warnings"] = _warnings(step, sim.values, samples, design, d, settings)  # of the last step
        record |= {"N": N, "R": R, "simulations": sim.g.size, "compute_seconds": sim.seconds}
        record["wall_seconds"] = step["wall_seconds"]
        if defined and _targeted_terms(step):
            record["predicted"] = plan(_targeted_terms(step), N, R, H, targets, conf_level=conf_level, D=design.D)[-1]
        write_json(out / "adaptive.json", record)
        plot_trajectory(_drawn(record), out / "adaptive.png")
        if log is not None:
            log(_log_line(step, record))
        if record["reason"]:
            return AdaptiveStudy(record, sim.g, sim.status, (out / "adaptive.json", out / "adaptive.png"), sim.values)
        N, R = (2 * N, R) if step["next"] == "N" else (N, 2 * R)
