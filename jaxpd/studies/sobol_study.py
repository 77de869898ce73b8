"""The whole fixed Sobol study, as ``jaxpd sobol`` runs it: the design sampled, every
simulation through the checkpointed runner, both methods' analyses, and the files
(``g.npz``, ``indices.json``, ``convergence.png``)."""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import numpy as np

from ..model.params import Settings
from .design import NAMES, SYMBOLS, sample
from .sobol import PAPER, analyze_method1, analyze_method2, convergence

__all__ = ["SobolStudy", "run"]


_KEEP = ("S1", "S1_conf", "ST", "ST_conf")


class SobolStudy(NamedTuple):
    """What :func:`run` computed and wrote. ``record`` is the content of ``indices.json``;
    ``g``, ``status`` ``(R, C)``, ``samples`` ``(C, 4)`` and ``seeds`` ``(R,)`` that of ``g.npz``;
    ``method1``/``method2`` the full analyses (``None`` where undefined, the reason in
    ``undefined``); ``convergence_skipped`` why ``convergence.png`` was not drawn (``None`` when
    it was); ``files`` the files written, in order."""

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

    @property
    def ok(self) -> bool:
        """Both methods' indices are defined."""
        return not self.undefined


def run(N: int, R: int, d: float, settings: Settings = Settings(), out="out/sobol", *, sample_seed: int = 0,
        chunk_size: int | None = None, layout: str | None = None, workers: int | None = None,
        lanes: int | None = None, repair: bool = False, progress: bool = True, executor=None) -> SobolStudy:
    """The stochastic Sobol study of the paper: :func:`sample` ``(N, sample_seed)`` (``C = 6 N``
    samples) × seeds ``0 … R − 1`` at death fraction ``d``, simulated by
    :func:`jaxpd.studies.runner.run_study` with checkpoints in ``out/study`` (rerunning resumes;
    ``chunk_size`` ``None`` keeps a begun study's own, else :data:`jaxpd.studies.runner.CHUNK`; ``layout``,
    ``workers``, ``lanes``, ``repair``, ``progress``, ``executor`` (a Dask client: the chunks on a
    cluster) as there), then Method 2 and Method 1.

    Writes ``out/g.npz`` (g and status of every simulation, samples, seeds, names) and
    ``out/indices.json`` (both methods, failures by status, sizes, the paper's numbers, timing,
    layout) always, and ``out/convergence.png`` (Fig. 4, Method 2 against ``C`` and ``R``) when
    both methods are defined and the seeds allow it. Indices that cannot be computed (too many
    failed simulations) are not an exception: ``SobolStudy.undefined`` says why."""
    from ..figures.sobol import plot_convergence
    from ..io import write_json, write_npz
    from ..model.packing import n_cells_for_rings
    from ..model.status import failure_record
    from .runner import chunk_size_for, run_study

    out = Path(out)
    samples = sample(N, seed=sample_seed)
    seeds = np.arange(R)
    chunk_size = chunk_size_for(out / "study", chunk_size)
    study = run_study(samples, seeds, d, settings, out / "study", chunk_size=chunk_size, lanes=lanes,
                      layout=layout, workers=workers, repair=repair, progress=progress, executor=executor)
    g = np.asarray(study.data["g"])
    status = np.asarray(study.data["status"])
    write_npz(out / "g.npz", g=g, status=status, samples=samples, seeds=seeds, names=np.asarray(NAMES))
    undefined = []
    try:
        m2 = analyze_method2(g)
        method2 = {k: m2[k] for k in _KEEP} | {k: m2[k] for k in ("S1_std", "ST_std", "n_seeds_used",
                                                                   "n_blocks_dropped")}
    except ValueError as exc:
        m2, method2 = None, {"undefined": str(exc)}
        undefined.append(f"Method 2: {exc}")
    try:
        m1 = analyze_method1(g)
        method1 = {k: m1[k] for k in _KEEP}
    except ValueError as exc:
        m1, method1 = None, {"undefined": str(exc)}
        undefined.append(f"Method 1: {exc}")
    record = {
        "method1": method1,
        "method2": method2,
        **failure_record(status),
        "N": N, "C": int(len(samples)), "R": R, "d": d,
        "n_cells": n_cells_for_rings(settings.rings),
        "packing": settings.packing,
        "paper": PAPER,
        "simulation_seconds": study.seconds,
        "lane_utilisation": study.lane_utilisation,
        "layout": study.layout,
    }
    write_json(out / "indices.json", record)
    files, skipped = [out / "g.npz", out / "indices.json"], None
    if not undefined:
        Ns = [n for n in (2 ** k for k in range(2, 20)) if n <= N]
        Rs = sorted(set(np.linspace(2, R, min(R - 1, 8)).astype(int))) if R > 1 else [1]
        try:
            plot_convergence(convergence(g, Ns, Rs), out / "convergence.png", SYMBOLS)  # written atomically
            files.append(out / "convergence.png")
        except ValueError as exc:  # too few converged seeds for a panel
            skipped = str(exc)
    return SobolStudy(record, g, status, samples, seeds, m1, m2, tuple(undefined), skipped, tuple(files))
