"""The whole fixed Sobol study, as ``jaxpd sobol`` runs it: the design sampled, every
simulation through the checkpointed runner, both methods' analyses, and the files
(``g.npz``, ``indices.json``, ``convergence.png``)."""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import numpy as np

from ..model.params import Settings
from .design import SYMBOLS, TABLE1, Design
from .sobol import PAPER, analyze_method1, analyze_method2, convergence

__all__ = ["SobolStudy", "run", "salib_model"]


_KEEP = ("S1", "S1_conf", "ST", "ST_conf")


class SobolStudy(NamedTuple):
    """What :func:`run` computed and wrote. ``record`` is the content of ``indices.json``;
    ``g``, ``status`` ``(R, C)``, ``samples`` ``(C, D)`` and ``seeds`` ``(R,)`` that of ``g.npz``;
    ``method1``/``method2`` the full analyses of the first output (g by default; ``None`` where
    undefined, the reason in ``undefined``); ``outputs`` every output's values ``(R, C)`` and
    ``analyses`` every output's ``{"method1", "method2"}`` (or ``{"constant": value}``);
    ``convergence_skipped`` why ``convergence.png`` was not drawn (``None`` when it was); ``files``
    the files written, in order."""

    record: dict
    g: np.ndarray
    status: np.ndarray
    samples: np.ndarray
    seeds: np.ndarray
    method1: dict | None
    method2: dict | None
    undefined: tuple[str, ...]
    convergence_skipped: str | None
    files: tuple[Path, ...]
    outputs: dict = {}
    analyses: dict = {}

    @property
    def ok(self) -> bool:
        """Both methods' indices are defined for every output that varies."""
        return not self.undefined


def _analyse(y, problem, label: str, undefined: list) -> tuple[dict | None, dict | None, dict]:
    """Both methods on one output ``y`` ``(R, C)``: the full analyses and the record's entry."""
    try:
        m2 = analyze_method2(y, problem=problem)
        method2 = {k: m2[k] for k in _KEEP} | {
            k: m2[k] for k in ("S1_std", "ST_std", "n_seeds_used", "n_blocks_dropped")
        }
    except ValueError as exc:
        m2, method2 = None, {"undefined": str(exc)}
        undefined.append(f"{label}Method 2: {exc}")
    try:
        m1 = analyze_method1(y, problem=problem)
        method1 = {k: m1[k] for k in _KEEP}
    except ValueError as exc:
        m1, method1 = None, {"undefined": str(exc)}
        undefined.append(f"{label}Method 1: {exc}")
    return m1, m2, {"method1": method1, "method2": method2}


def run(
    N: int,
    R: int,
    d: float,
    settings: Settings = Settings(),
    out="out/sobol",
    *,
    sample_seed: int = 0,
    chunk_size: int | None = None,
    layout: str | None = None,
    workers: int | None = None,
    lanes: int | None = None,
    repair: bool = False,
    progress: bool = True,
    design: Design = TABLE1,
    executor=None,
) -> SobolStudy:
    """The stochastic Sobol study of the paper: ``design.sample(N, sample_seed)`` (``C = N (D + 2)``
    samples; Table 1 by default: :func:`jaxpd.studies.design.sample`) × seeds ``0 … R − 1`` at death fraction ``d``
    (unless the design varies or fixes it), simulated by
    :func:`jaxpd.studies.runner.run_study` with checkpoints in ``out/study`` (rerunning resumes;
    ``chunk_size`` ``None`` keeps a begun study's own, else :data:`jaxpd.studies.runner.CHUNK`; ``layout``,
    ``workers``, ``lanes``, ``repair``, ``progress``, ``executor`` (a Dask client: the chunks on a
    cluster) as there), then Method 2 and Method 1 of every
    output of the design (:mod:`jaxpd.studies.outputs`; one that does not vary is reported as
    constant instead).

    Writes ``out/g.npz`` (g and status of every simulation, every other output, samples, seeds,
    names) and ``out/indices.json`` (both methods for every output under ``outputs``, the first
    output's also at the top as before, failures by status, sizes, the paper's numbers, timing,
    layout, the design) always, and ``out/convergence.png`` (Fig. 4, Method 2 of the first output
    against ``C`` and ``R``) when both methods are defined and the seeds allow it. Indices that
    cannot be computed (too many failed simulations) are not an exception:
    ``SobolStudy.undefined`` says why."""
    from ..figures.sobol import plot_convergence
    from ..io import write_json, write_npz
    from ..model.scene import scene_cells
    from ..model.status import failure_record
    from .outputs import constant_record, is_constant
    from .runner import chunk_size_for, run_study

    out = Path(out)
    samples = design.sample(N, seed=sample_seed)
    seeds = np.arange(R)
    d = design.fixed_values().get("d", d)
    chunk_size = chunk_size_for(out / "study", chunk_size)
    study = run_study(
        samples,
        seeds,
        d,
        settings,
        out / "study",
        chunk_size=chunk_size,
        lanes=lanes,
        layout=layout,
        workers=workers,
        repair=repair,
        progress=progress,
        design=design,
        executor=executor,
    )
    g = np.asarray(study.data["g"])
    status = np.asarray(study.data["status"])
    n_cells = scene_cells(settings)
    values = design.output_values(study.data, samples, d, n_cells)
    extra = {o: v for o, v in values.items() if o != "g"}
    write_npz(
        out / "g.npz", g=g, status=status, samples=samples, seeds=seeds, names=np.asarray(design.columns), **extra
    )
    problem = None if design.is_table1 else design.problem()
    undefined, analyses, full = [], {}, {}
    for o, y in values.items():
        label = "" if len(values) == 1 else f"{o}: "
        if is_constant(y):
            analyses[o] = constant_record(y)
            full[o] = (None, None)
            continue
        m1, m2, analyses[o] = _analyse(y, problem, label, undefined)
        full[o] = (m1, m2)
    first = design.outputs[0]
    m1, m2 = full[first]
    top = analyses[first] if "constant" not in analyses[first] else {"method1": None, "method2": None}
    record = {
        **top,
        **failure_record(status),
        "N": N,
        "C": int(len(samples)),
        "R": R,
        "d": "varied" if "d" in design.names else d,
        "n_cells": n_cells,
        "packing": settings.packing,
        "paper": PAPER,
        "simulation_seconds": study.seconds,
        "lane_utilisation": study.lane_utilisation,
        "layout": study.layout,
        "outputs": analyses,
        "design": design.record(),
    }
    write_json(out / "indices.json", record)
    files, skipped = [out / "g.npz", out / "indices.json"], None
    if m1 is not None and m2 is not None:
        Ns = [n for n in (2**k for k in range(2, 20)) if n <= N]
        Rs = sorted(set(np.linspace(2, R, min(R - 1, 8)).astype(int))) if R > 1 else [1]
        try:
            plot_convergence(
                convergence(values[first], Ns, Rs, problem=problem), out / "convergence.png", SYMBOLS
            )  # written atomically
            files.append(out / "convergence.png")
        except ValueError as exc:  # too few converged seeds for a panel
            skipped = str(exc)
    elif "constant" in analyses[first]:
        skipped = f"{first} does not vary over the design"
    else:
        skipped = "the indices are undefined"
    return SobolStudy(
        record, g, status, samples, seeds, m1, m2, tuple(undefined), skipped, tuple(files), values, analyses
    )


def salib_model(
    problem,
    seeds,
    settings: Settings | None = None,
    fixed: dict | None = None,
    output: str = "g",
    *,
    d: float = 0.5,
    **runner,
):
    """The function ``SALib.ProblemSpec.evaluate`` takes, for a problem whose names are model
    inputs (:data:`jaxpd.studies.design.MODEL_INPUTS`, a last ``"dummy"`` allowed): ``f(X)``
    simulates every row of ``X`` with the noise of every seed of ``seeds`` (through
    :func:`jaxpd.studies.runner.run_study`; ``runner`` keywords such as ``out``, ``layout`` go
    there) and returns ``output`` (:data:`jaxpd.studies.outputs.OUTPUTS`) as ``(C, R)``, one
    column per seed, NaN where a simulation did not converge. ``fixed``: values of the inputs
    the problem does not vary; ``d`` the death fraction unless the problem varies or fixes it.
    The problem is checked at once, as a design file would be."""
    from ..model.scene import scene_cells
    from .design_file import design_from_problem
    from .runner import run_study
    from .sobol import salib_model as seed_columns

    design = design_from_problem(problem, fixed, (output,))
    settings = Settings() if settings is None else settings.validate()
    d = design.fixed_values().get("d", d)
    seeds = np.asarray(seeds, dtype=np.int64)

    def run(X):
        study = run_study(X, seeds, d, settings, design=design, **runner)
        return design.output_values(study.data, X, d, scene_cells(settings))[output]

    return seed_columns(run)
