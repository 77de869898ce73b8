"""Long studies in chunks on disk: resumable, refusing foreign or corrupt checkpoints, and
spread over processes (multi-controller JAX) with no new machinery.

The ``R × C`` simulations of a design (seed-major: job ``r C + c`` is sample ``c`` with the noise
of seed ``r``) are cut into chunks of ``chunk_size`` jobs, kept by a
:class:`jaxpd.studies.chunks.ChunkStore` under ``out/chunks/chunk_XXXXX.npz`` with the study's
fingerprint and a checksum of their arrays. Rerunning the same study skips finished chunks (so
it resumes, and gives results bit-identical to an uninterrupted run: each chunk is the same
computation, :func:`jaxpd.studies.chunks.compute_chunk`, either way). Process ``i`` of ``n``
(``jax.process_index()`` / ``jax.process_count()`` after ``jax.distributed.initialize``)
computes chunks ``k ≡ i (mod n)`` into the same folder. With an ``executor`` (a Dask cluster,
:mod:`jaxpd.studies.executors`) the chunks are computed by its workers and written here, by
this process alone. The run knobs travel together as one :class:`RunOptions`.
"""

from __future__ import annotations

import collections
import dataclasses
import time
from typing import NamedTuple

import numpy as np

from ..checks import ParameterError, is_integer
from ..model.params import Settings
from ..model.scene import Noise, scene_cells
from ..solve.batch import design_jobs, noises_for_seeds
from ..solve.driver import LAYOUTS, choose_layout, prepare_scene
from ..version import __version__
from .chunks import (
    CHUNK,
    FIELDS,
    LARGE_CHUNK,
    ChunkStore,
    DamagedCheckpoint,
    StudyError,
    chunk_size_for,
    compute_chunk,
    stored_chunk_size,
)
from .design import TABLE1, Design
from .fingerprint import fingerprint
from .progress import Progress
from .study_scene import check_study_scene, scene_seed_noise

__all__ = [
    "StudyError",
    "DamagedCheckpoint",
    "StudyInterrupted",
    "StudyResult",
    "RunOptions",
    "run_study",
    "stored_chunk_size",
    "chunk_size_for",
    "CHUNK",
    "LARGE_CHUNK",
    "FIELDS",
]


class StudyInterrupted(KeyboardInterrupt):
    """Ctrl-C during :func:`run_study`: every chunk finished before it is on disk (the chunk being
    computed is dropped); ``str()`` says how many and how to resume."""


class StudyResult(NamedTuple):
    """``data``: a dict of the arrays of :data:`FIELDS`, each with leading axes ``[R, C]``
    (``status == -1`` and NaN ``g`` for jobs not computed); ``complete`` when every chunk is on
    disk; ``n_chunks`` the study's chunks, ``computed_chunks`` those computed (not loaded) in
    this call; ``seconds`` of computing in this call; ``lane_utilisation`` useful over executed
    lane-iterations of the chunks computed in this call; ``layout`` how the chunks run (``"cores"``,
    or ``"queue"`` with its lanes and devices: part of the fingerprint, since the queue's numbers
    depend on its width by rounding, while the cores layout gives the same numbers for any number
    of workers); ``executor`` what computed the chunks (:func:`jaxpd.studies.executors.describe`,
    with the ``hosts`` and ``chunk_seconds`` of the chunks computed in this call), ``None`` locally."""

    data: dict
    complete: bool
    n_chunks: int
    computed_chunks: int
    seconds: float
    lane_utilisation: float
    layout: str = "cores"
    executor: dict | None = None


def _optional_count(name: str, value) -> None:
    if value is not None and (not is_integer(value) or value < 1):
        raise ParameterError(f"{name} must be an integer >= 1 or None (the default), got {value!r}")


@dataclasses.dataclass(frozen=True)
class RunOptions:
    """How a study's simulations run, the same knobs for every study: ``chunk_size`` simulations
    per checkpoint (``None``: a begun study's own, else the study's default, :data:`CHUNK` for the
    Sobol studies, :data:`LARGE_CHUNK` for :func:`run_study`), ``lanes``, ``layout`` and ``workers``
    as for :func:`jaxpd.solve.driver.run_jobs`, ``repair`` (recompute damaged checkpoints),
    ``progress`` (the bar on stderr) and ``executor`` (a Dask ``distributed.Client`` or a
    ``concurrent.futures.Executor`` that computes the chunks; ``None``: this process), at most
    ``window`` chunks in flight on it (default twice its worker threads); ``claim_timeout``
    seconds after which a chunk claimed by another process that stopped is taken over. Checked
    on construction (:class:`jaxpd.ParameterError` naming the field)."""

    chunk_size: int | None = None
    lanes: int | None = None
    layout: str | None = None
    workers: int | None = None
    repair: bool = False
    progress: bool = True
    executor: object = None
    window: int | None = None
    claim_timeout: float = 3600.0

    def __post_init__(self):
        for name in ("chunk_size", "lanes", "workers", "window"):
            _optional_count(name, getattr(self, name))
        if self.layout is not None and self.layout not in LAYOUTS:
            allowed = ", ".join(LAYOUTS)
            raise ParameterError(f"layout must be one of {allowed} or None (the default), got {self.layout!r}")
        if self.layout == "cores" and self.lanes is not None:
            raise ParameterError("lanes sets the width of the queue layout: give layout 'queue' or None, or no lanes")
        if not (isinstance(self.claim_timeout, (int, float)) and self.claim_timeout > 0):
            raise ParameterError(f"claim_timeout must be a number of seconds > 0, got {self.claim_timeout!r}")
        for name in ("repair", "progress"):
            if not isinstance(getattr(self, name), bool):
                raise ParameterError(f"{name} must be True or False, got {getattr(self, name)!r}")
        if self.executor is not None and not callable(getattr(self.executor, "submit", None)):
            raise ParameterError(
                "executor must be None, a Dask distributed.Client or a concurrent.futures.Executor, "
                f"got {type(self.executor).__name__}"
            )

    def resuming(self, folder, default: int = CHUNK) -> RunOptions:
        """These options with ``chunk_size`` fixed: the one asked for, else the one the study in
        ``folder`` was begun with, else ``default`` (:func:`chunk_size_for`)."""
        return self if self.chunk_size else dataclasses.replace(self, chunk_size=chunk_size_for(folder, None, default))


def _study_key(samples, seeds, d, settings: Settings, packing, layout: str, design: Design, scene=None) -> str:
    """The fingerprint of a study (:func:`jaxpd.studies.fingerprint.fingerprint`): its samples,
    seeds, packing, ``d``, settings, layout and design (names, bounds, fixed values), with the
    physics code and jaxpd's version, and a scene file's key where one is given (none: the key
    of every study without one, unchanged)."""
    scene_part = () if scene is None else (scene.key(),)
    return fingerprint(
        np.asarray(samples, np.float64),
        np.asarray(seeds, np.int64),
        np.asarray(packing, np.float64),
        float(d) if np.ndim(d) == 0 else np.asarray(d, np.float64),
        settings,
        layout,
        design.key(),
        *scene_part,
    )


def _seeds(seeds) -> np.ndarray:
    seeds = np.asarray(seeds, dtype=np.int64)
    if seeds.ndim != 1 or seeds.size < 1:
        raise ParameterError(f"seeds must be a non-empty list of integers, got shape {seeds.shape}")
    return seeds


def _columns(design: Design, samples: np.ndarray) -> tuple:
    """The inputs of the columns of ``samples``: the design's columns, or its names alone where the
    samples leave out the dummy (which enters no simulation)."""
    if design.dummy and np.ndim(samples) == 2 and samples.shape[1] == len(design.names):
        return design.names
    return design.columns


def _study_jobs(samples, seeds, d, settings: Settings, positions, design: Design, scene=None):
    """The study's jobs (every value checked), the positions its jobs share (``None`` where each
    seed has its own packing) and the packing(s) that enter its fingerprint; ``scene`` (a
    :class:`jaxpd.studies.study_scene.StudyScene`) gives the positions and every seed's noise
    over its cells (:func:`jaxpd.studies.study_scene.scene_seed_noise`)."""
    check_study_scene(scene, settings, positions, d, design)
    positions = positions if scene is None else scene.positions
    n_cells = scene_cells(settings) if positions is None else len(positions)

    def drawn(d_one):  # every seed's noise at one death fraction
        noises = noises_for_seeds(seeds, n_cells, d_one, settings.packing, settings.material.r0)
        return noises if scene is None else scene_seed_noise(scene.noise, noises, scene.keep_dying)

    if np.ndim(d) == 0:
        noises = drawn(d)
    else:  # every death fraction with every seed: the noise rows d-major
        each = [drawn(float(x)) for x in d]
        noises = Noise(*(None if v[0] is None else np.concatenate(v) for v in zip(*each)))
    positions, _ = prepare_scene(noises, settings, positions)
    if noises.positions is not None:  # every seed its own packing: the jobs carry theirs
        positions = None
    jobs = design_jobs(
        samples, noises, _columns(design, samples), design.fixed_values(), positions, settings.material.r0
    )
    return jobs, positions, noises.positions if positions is None else positions


def _layout_key(layout: str, lanes, devices, executor) -> str:
    """The layout as the fingerprint takes it: the queue's numbers depend on its width."""
    if layout != "queue":
        return layout
    import jax

    n_dev = 1 if executor is not None else len(jax.local_devices() if devices is None else devices)
    return f"queue(lanes={lanes or 'default'}, devices={n_dev})"


def _this_process(process) -> tuple[int, int]:
    if process is not None:
        return process
    import jax

    return jax.process_index(), jax.process_count()


class _Tally:
    """What the chunks computed in this call cost: their count, seconds, lane-iterations (useful
    and executed) and, on an executor, their hosts and each chunk's seconds."""

    def __init__(self):
        self.computed, self.seconds, self.useful, self.executed = 0, 0.0, 0.0, 0.0
        self.hosts, self.chunk_seconds = collections.Counter(), []

    def add(self, output: dict) -> None:
        useful = float(np.sum(output["arrays"]["lane_iterations"]))
        self.computed += 1
        self.seconds += output["seconds"]
        self.useful += useful
        self.executed += useful / max(output["lane_utilisation"], 1e-12)
        self.hosts[output["host"]] += 1
        self.chunk_seconds.append(output["seconds"])

    @property
    def lane_utilisation(self) -> float:
        return self.useful / self.executed if self.executed else float("nan")


def _interrupted(store: ChunkStore, pieces: dict) -> StudyInterrupted:
    """The one message of a study stopped by Ctrl-C: what is done, where, and how to resume."""
    sims = sum(store.size(k) for k in pieces)
    where = "" if store.folder is None else f" in {store.folder}"
    return StudyInterrupted(
        f"interrupted: {len(pieces)} of {store.n_chunks} chunks ({sims} of {store.n_jobs} simulations) are "
        f"done{where}; run the same command again to resume (finished chunks are not recomputed)"
    )


def _run_here(store: ChunkStore, compute, commit, bar: Progress, pieces: dict, process: tuple[int, int]) -> None:
    """This process's part of the study: its chunks (``k ≡ index mod count``) loaded or claimed
    and computed, the others loaded where on disk; then the chunks other processes hold, waited
    for (or taken over when their claim expires)."""
    index, count = process

    def attempt(k) -> bool:  # False while another process holds chunk k
        arrays = store.read(k)
        if arrays is None:
            claim = store.claim(k)
            if claim is not None and not claim.take():
                return False
            try:
                arrays = store.read(k)  # written meanwhile by the process that held it
                if arrays is None:
                    bar.computing(store.size(k))
                    commit(k, compute(k))
                    return True
            finally:
                if claim is not None:
                    claim.release()
        pieces[k] = arrays
        bar.skip(store.size(k))
        return True

    for k in range(store.n_chunks):
        if k % count != index:
            bar.skip(store.size(k))
            if (arrays := store.read(k)) is not None:
                pieces[k] = arrays
    waiting = [k for k in range(index, store.n_chunks, count) if not attempt(k)]
    while waiting:
        time.sleep(0.2)
        waiting = [k for k in waiting if not attempt(k)]


def run_study(
    samples,
    seeds,
    d: float,
    settings: Settings = Settings(),
    out=None,
    *,
    options: RunOptions = RunOptions(),
    design: Design = TABLE1,
    positions=None,
    scene=None,
    devices=None,
    process: tuple[int, int] | None = None,
) -> StudyResult:
    """Simulate every sample of ``samples`` (C, D: the columns of ``design``, Table 1's by default,
    its dummy optional) with the noise of every seed of ``seeds`` at death fraction ``d`` (a list
    of them (D,) runs every one, leading axes ``[D, R, C]``), the inputs the design does not vary
    at its fixed or default values, in chunks under ``out`` (``None``: nothing on disk), run as
    ``options`` says (:class:`RunOptions`; chunk size default :data:`LARGE_CHUNK`). Returns the
    numbers of :data:`FIELDS` with leading axes ``[R, C]``.

    A damaged checkpoint raises :class:`DamagedCheckpoint` unless ``options.repair``; one of
    another study is always refused; Ctrl-C raises :class:`StudyInterrupted`, keeping every chunk
    written. ``process`` ``(index, count)`` (default JAX's): processes running the same study
    into one folder claim each chunk before computing it (:class:`jaxpd.io.ChunkClaim`; a claim
    expires with its process or after ``options.claim_timeout`` s) and each returns the whole study.
    ``options.executor`` computes the chunks instead, at most ``options.window`` in flight
    (:func:`jaxpd.studies.executors.run_remote`), on ``devices`` its own; this process writes.
    ``scene`` (a :class:`jaxpd.studies.study_scene.StudyScene`, instead of ``positions``): every
    seed on a scene file's cells, its key part of the fingerprint."""
    samples, seeds = np.asarray(samples, dtype=float), _seeds(seeds)
    options = options.resuming(out, LARGE_CHUNK)
    executor = options.executor
    jobs, positions, packing = _study_jobs(samples, seeds, d, settings, positions, design, scene)
    process = _this_process(process)
    described = None if executor is None else _prepare_executor(executor, options.window, process, devices)
    layout = choose_layout(options.layout, options.lanes)
    layout_key = _layout_key(layout, options.lanes, devices, executor)
    key = _study_key(samples, seeds, d, settings, packing, layout_key, design, scene)
    store = ChunkStore(out, key, len(jobs.noise.omega), options.chunk_size, options.repair, options.claim_timeout)
    record = {"fingerprint": key, "n_jobs": store.n_jobs, "chunk_size": store.chunk_size, "n_chunks": store.n_chunks}
    record |= {"n_samples": len(samples), "n_seeds": len(seeds), "d": d, "jaxpd": __version__}
    store.begin(record | {"layout": layout_key, "design": design.record()}, write=process[0] == 0)
    bar, pieces, tally = Progress(store.n_jobs, store.n_chunks, options.progress), {}, _Tally()
    run = (settings, positions, layout, options.lanes, options.workers)  # a chunk's arguments beside its jobs

    def commit(k, output):  # a computed chunk: on disk, in the study, counted
        store.write(k, output["arrays"])
        pieces[k] = output["arrays"]
        tally.add(output)
        bar.computed(store.size(k), len(pieces))

    try:
        if executor is None:
            compute = lambda k: compute_chunk(jobs.select(slice(*store.bounds(k))), *run, devices)  # noqa: E731
            _run_here(store, compute, commit, bar, pieces, process)
        else:
            described = _run_remote(
                executor, described, options.window, store, (jobs, *run), commit, bar, pieces, tally
            )
    except KeyboardInterrupt:
        raise _interrupted(store, pieces) from None
    finally:
        bar.close()
    lead = np.shape(d) + (len(seeds), len(samples))
    return StudyResult(
        store.assemble(pieces, lead),
        len(pieces) == store.n_chunks,
        store.n_chunks,
        tally.computed,
        tally.seconds,
        tally.lane_utilisation,
        layout_key,
        described,
    )


def _prepare_executor(executor, window, process: tuple[int, int], devices) -> dict:
    """Refuse what an executor cannot do, set its workers up and say what it is."""
    from .executors import ExecutorError, prepare

    if process[1] > 1:
        raise ParameterError(
            f"an executor spreads the chunks over its workers itself: run one driver process, not {process[1]}"
        )
    if devices is not None:
        raise ParameterError(
            "devices are the workers' own with an executor (each runs the queue layout on its "
            "first device): start one worker per device and leave devices out"
        )
    try:
        return prepare(executor)
    except ExecutorError as exc:
        raise StudyError(str(exc)) from None


def _run_remote(executor, described, window, store, run, commit, bar, pieces, tally: _Tally) -> dict:
    """The executor's part: the chunks not on disk computed there; ``described`` with what did it."""
    from .executors import ChunkLost, run_remote

    try:
        wall = run_remote(executor, window, store, run, commit, bar, pieces)
    except ChunkLost as exc:
        raise StudyError(str(exc)) from None
    tally.seconds = wall
    described = described | {
        "hosts": sorted(tally.hosts),
        "chunks_by_host": dict(tally.hosts),
        "chunks_computed": tally.computed,
        "chunk_seconds": tally.chunk_seconds,
        "wall_seconds": wall,
    }
    if tally.computed:
        store.note(executor=described)
    return described
