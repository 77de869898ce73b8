"""The whole fixed Sobol study, as ``jaxpd sobol`` runs it: the design sampled, every
simulation through the checkpointed runner, both methods' analyses, and the files
(``g.npz``, ``indices.json``, ``convergence.png``)."""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import numpy as np

from ..model.params import Settings
from .design import TABLE1, Design
from .index_warnings import MORE, study_warnings
from .runner import RunOptions, StudyResult, run_study
from .sobol import PAPER, analyze_method1, analyze_method2, convergence

__all__ = ["SobolStudy", "Simulated", "simulate", "run_sobol_study", "salib_model"]


_KEEP = ("S1", "S1_conf", "ST", "ST_conf")


class SobolStudy(NamedTuple):
    """What :func:`run_sobol_study` computed and wrote. ``record`` is the content of ``indices.json``;
    ``g``, ``status`` ``(R, C)``, ``samples`` ``(C, D)`` and ``seeds`` ``(R,)`` that of ``g.npz``;
    ``method1``/``method2`` the full analyses of the first output (g by default; ``None`` where
    undefined, the reason in ``undefined``); ``outputs`` every output's values ``(R, C)`` and
    ``analyses`` every output's ``{"method1", "method2"}`` (or ``{"constant": value}``);
    ``convergence_skipped`` why ``convergence.png`` was not drawn (``None`` when it was); ``files``
    the files written, in order; ``warnings`` those of every output's analysis
    (:mod:`jaxpd.studies.index_warnings`, the hint last), as ``indices.json`` holds them."""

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
    warnings: tuple = ()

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


class Simulated(NamedTuple):
    """The simulations of a study design as :func:`simulate` ran them: the ``samples`` ``(C, D)``,
    ``seeds`` ``(R,)``, the death fraction ``d`` they ran at, the ``study``
    (:class:`jaxpd.studies.runner.StudyResult`) and every output of the design, ``values``
    ``{output: (R, C)}``."""

    samples: np.ndarray
    seeds: np.ndarray
    d: float
    study: StudyResult
    values: dict


def simulate(
    design: Design, N: int, R: int, d: float, settings: Settings, out, sample_seed: int, options: RunOptions, scene=None
) -> Simulated:
    """``design.sample(N, sample_seed)`` × seeds ``0 … R − 1`` at death fraction ``d`` (unless the
    design fixes it) through :func:`jaxpd.studies.runner.run_study`, checkpointed in
    ``out/study`` (rerunning resumes; ``options.chunk_size`` ``None`` keeps a begun study's own,
    else :data:`jaxpd.studies.runner.CHUNK`), and ``out/g.npz`` written: g and status of every
    simulation, every other output of the design, the samples, seeds and column names. ``scene``
    (:class:`jaxpd.studies.study_scene.StudyScene`): every seed on a scene file's cells."""
    from ..io import write_npz
    from .study_scene import study_cells

    folder = Path(out) / "study"
    samples, seeds, d = design.sample(N, seed=sample_seed), np.arange(R), design.death_fraction(d)
    options = options.resuming(folder)
    study = run_study(samples, seeds, d, settings, folder, options=options, design=design, scene=scene)
    values = design.output_values(study.data, samples, d, study_cells(settings, scene))
    extra = {o: v for o, v in values.items() if o != "g"}
    g, status = np.asarray(study.data["g"]), np.asarray(study.data["status"])
    names = np.asarray(design.columns)
    write_npz(Path(out) / "g.npz", g=g, status=status, samples=samples, seeds=seeds, names=names, **extra)
    return Simulated(samples, seeds, d, study, values)


def _analyse_outputs(values: dict, problem: dict) -> tuple[dict, dict, list]:
    """Both methods on every output (``constant`` for one that does not vary): the records'
    entries, the full analyses ``(method1, method2)`` and why any index is undefined."""
    from .outputs import constant_record, is_constant

    undefined, analyses, full = [], {}, {}
    for o, y in values.items():
        if is_constant(y):
            analyses[o], full[o] = constant_record(y), (None, None)
        else:
            m1, m2, analyses[o] = _analyse(y, problem, "" if len(values) == 1 else f"{o}: ", undefined)
            full[o] = (m1, m2)
    return analyses, full, undefined


def _convergence_figure(y, N: int, R: int, problem: dict, path: Path) -> str | None:
    """Fig. 4 (Method 2 of ``y`` against ``C`` and ``R``) written to ``path``; why not, if it cannot be."""
    from ..figures.sobol import plot_convergence

    Ns = [n for n in (2**k for k in range(2, 20)) if n <= N]
    Rs = sorted(set(np.linspace(2, R, min(R - 1, 8)).astype(int))) if R > 1 else [1]
    try:
        conv = convergence(y, Ns, Rs, problem=problem)
    except ValueError as exc:  # too few converged seeds for a panel; a drawing error is a bug, not a skip
        return str(exc)
    plot_convergence(conv, path)  # written atomically
    return None


def run_sobol_study(
    N: int,
    R: int,
    d: float,
    settings: Settings = Settings(),
    out="out/sobol",
    *,
    sample_seed: int = 0,
    options: RunOptions = RunOptions(),
    design: Design = TABLE1,
    scene=None,
) -> SobolStudy:
    """The stochastic Sobol study of the paper: :func:`simulate` (``C = N (D + 2)`` samples of
    ``design``, Table 1's by default, × ``R`` seeds, run as ``options`` says, writing
    ``out/g.npz``), then Method 2 and Method 1 of every output of the design
    (:mod:`jaxpd.studies.outputs`; one that does not vary is reported as constant instead).

    Writes ``out/indices.json`` (both methods for every output under ``outputs``, the first
    output's also at the top, failures by status, sizes, the paper's numbers, timing, layout,
    the design, the ``warnings`` of :mod:`jaxpd.studies.index_warnings`) and
    ``out/convergence.png`` (Fig. 4, Method 2 of the first output against ``C`` and ``R``) when
    both methods are defined and the seeds allow it. Indices that cannot be computed (too many
    failed simulations) are not an exception: ``SobolStudy.undefined`` says why. ``scene``
    (:class:`jaxpd.studies.study_scene.StudyScene`): every seed on a scene file's cells."""
    from ..io import write_json
    from ..model.status import failure_record
    from .study_scene import study_cells

    out = Path(out)
    sim = simulate(design, N, R, d, settings, out, sample_seed, options, scene)
    g, status = np.asarray(sim.study.data["g"]), np.asarray(sim.study.data["status"])
    problem, first = design.problem(), design.outputs[0]
    analyses, full, undefined = _analyse_outputs(sim.values, problem)
    m1, m2 = full[first]
    top = analyses[first] if "constant" not in analyses[first] else {"method1": None, "method2": None}
    record = {**top, **failure_record(status), "N": N, "C": int(len(sim.samples)), "R": R}
    record |= {"d": "varied" if "d" in design.names else sim.d, "n_cells": study_cells(settings, scene)}
    record |= {
        "packing": settings.packing if scene is None else f"scene {scene.name}",
        "paper": PAPER,
        "simulation_seconds": sim.study.seconds,
    }
    warnings = study_warnings(analyses, sim.values, sim.samples, sim.seeds, design, sim.d, settings, MORE, scene)
    record |= {"lane_utilisation": sim.study.lane_utilisation, "layout": sim.study.layout, "outputs": analyses}
    record |= {"design": design.record(), "warnings": warnings}
    write_json(out / "indices.json", record)
    files = [out / "g.npz", out / "indices.json"]
    if m1 is not None and m2 is not None:
        skipped = _convergence_figure(sim.values[first], N, R, problem, out / "convergence.png")
        files += [out / "convergence.png"] if skipped is None else []
    elif "constant" in analyses[first]:
        skipped = f"{first} does not vary over the design"
    else:
        skipped = "the indices are undefined"
    fields = (record, g, status, sim.samples, sim.seeds, m1, m2, tuple(undefined), skipped, tuple(files))
    return SobolStudy(*fields, sim.values, analyses, tuple(warnings))


def salib_model(
    problem,
    seeds,
    settings: Settings | None = None,
    fixed: dict | None = None,
    output: str = "g",
    *,
    d: float = 0.5,
    out=None,
    options: RunOptions = RunOptions(),
):
    """The function ``SALib.ProblemSpec.evaluate`` takes, for a problem whose names are model
    inputs (:data:`jaxpd.studies.design.MODEL_INPUTS`, a last ``"dummy"`` allowed): ``f(X)``
    simulates every row of ``X`` with the noise of every seed of ``seeds`` (through
    :func:`jaxpd.studies.runner.run_study`, checkpointed under ``out`` if given, run as
    ``options`` says) and returns ``output`` (:data:`jaxpd.studies.outputs.OUTPUTS`) as ``(C, R)``, one
    column per seed, NaN where a simulation did not converge. ``fixed``: values of the inputs
    the problem does not vary; ``d`` the death fraction unless the problem varies or fixes it.
    The problem is checked at once, as a design file would be."""
    from ..model.scene import scene_cells
    from .design_file import design_from_problem
    from .sobol import salib_model as seed_columns

    design = design_from_problem(problem, fixed, (output,))
    settings = Settings() if settings is None else settings.validate()
    d = design.death_fraction(d)
    seeds = np.asarray(seeds, dtype=np.int64)

    def run(X):
        study = run_study(X, seeds, d, settings, out, options=options, design=design)
        return design.output_values(study.data, X, d, scene_cells(settings))[output]

    return seed_columns(run)
