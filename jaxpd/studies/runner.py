"""Long studies in chunks on disk: resumable, refusing foreign or corrupt checkpoints, and
spread over processes (multi-controller JAX) with no new machinery.

The ``R × C`` simulations of a design (seed-major: job ``r C + c`` is sample ``c`` with the noise
of seed ``r``) are cut into chunks of ``chunk_size`` jobs. Each finished chunk is written
atomically to ``out/chunks/chunk_XXXXX.npz`` with the study's fingerprint and a checksum of its
arrays. Rerunning the same study skips finished chunks (so it resumes, and gives results
bit-identical to an uninterrupted run: each chunk is the same computation either way).
Process ``i`` of ``n`` (``jax.process_index()`` / ``jax.process_count()`` after
``jax.distributed.initialize``) computes chunks ``k ≡ i (mod n)`` into the same folder. With an
``executor`` (a Dask cluster, :mod:`jaxpd.studies.executors`) the chunks are computed by its
workers and written here, by this process alone.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ..checks import ParameterError, is_integer
from ..io import ChunkClaim, write_json, write_npz
from ..model.params import Settings
from ..model.scene import Noise, scene_cells
from ..model.status import MISSING
from ..solve.batch import design_jobs, noises_for_seeds, params_from_samples
from ..solve.driver import choose_layout, prepare_scene, run_jobs
from ..version import __version__
from .design import TABLE1, Design
from .executors import FIELDS
from .fingerprint import checksum, fingerprint
from .progress import Progress

__all__ = [
    "StudyError",
    "DamagedCheckpoint",
    "StudyInterrupted",
    "StudyResult",
    "run_study",
    "stored_chunk_size",
    "chunk_size_for",
    "CHUNK",
    "LARGE_CHUNK",
    "FIELDS",
]

CHUNK = 128
"""Default simulations per checkpoint of the Sobol studies (fixed, adaptive, emulated) and
``jaxpd sobol``: about a minute of 91-cell simulations on two cores, so Ctrl-C or a crash loses
at most that (the partial chunk is dropped)."""

LARGE_CHUNK = 1024
"""Default chunk of :func:`run_study` itself and of the sweeps: many short simulations, few files."""


class StudyError(RuntimeError):
    """A checkpoint that does not belong to this study, or that is damaged."""


class DamagedCheckpoint(StudyError):
    """A checkpoint of this study that cannot be trusted (unreadable, wrong chunk, bad checksum):
    ``run_study(..., repair=True)`` recomputes it."""


class StudyInterrupted(KeyboardInterrupt):
    """Ctrl-C during :func:`run_study`: every chunk finished before it is on disk (the chunk being
    computed is dropped); ``str()`` says how many and how to resume."""


class StudyResult(NamedTuple):
    """``data``: a dict of the arrays of :data:`FIELDS`, each with leading axes ``[R, C]``
    (``status == -1`` and NaN ``g`` for jobs not computed); ``complete`` when every chunk is on
    disk; ``n_chunks`` the study's chunks, ``computed_chunks`` those computed (not loaded) in
    this call; ``seconds`` of computing in this call; ``lane_utilisation`` useful over executed
    lane-iterations of the chunks computed in this call; ``layout`` how the chunks run (``"cores"``, or
    ``"queue"`` with its
    lanes and devices: part of the fingerprint, since the queue's numbers depend on its width
    by rounding, while the cores layout gives the same numbers for any number of workers);
    ``executor`` what computed the chunks (:func:`jaxpd.studies.executors.describe`, with the
    ``hosts`` and ``chunk_seconds`` of the chunks computed in this call), ``None`` locally."""

    data: dict
    complete: bool
    n_chunks: int
    computed_chunks: int
    seconds: float
    lane_utilisation: float
    layout: str = "cores"
    executor: dict | None = None


def study_key(
    samples, seeds, d: float, settings: Settings, positions, layout: str = "cores", design: Design = TABLE1
) -> str:
    """The fingerprint of a study (:func:`jaxpd.studies.fingerprint.fingerprint`): its samples,
    seeds, packing, ``d``, settings and layout, with the physics code and jaxpd's version, and
    the design's names and fixed values where it is not Table 1's (so Table 1's studies keep
    their fingerprints)."""
    parts = () if design.is_table1 else (design.key(),)
    return fingerprint(
        np.asarray(samples, np.float64),
        np.asarray(seeds, np.int64),
        np.asarray(positions, np.float64),
        float(d) if np.ndim(d) == 0 else np.asarray(d, np.float64),
        settings,
        layout,
        *parts,
    )


_REPAIR = "rerun with --repair (run_study(..., repair=True)) to recompute it, or delete it"


def stored_chunk_size(out) -> int | None:
    """The chunk size of the study in folder ``out`` (its ``study.json``), or ``None`` when there
    is none (or it cannot be read): a resume must use the chunk size the study began with."""
    try:
        value = json.loads((Path(out) / "study.json").read_text()).get("chunk_size")
    except Exception:
        return None
    return value if isinstance(value, int) and not isinstance(value, bool) and value >= 1 else None


def chunk_size_for(out, chunk_size: int | None = None) -> int:
    """The chunk size of the study in folder ``out``: the one asked for, else the one it was begun
    with (:func:`stored_chunk_size`), else :data:`CHUNK`."""
    return chunk_size or stored_chunk_size(out) or CHUNK


def _read_chunk(path: Path, study_fp: str, k: int, size: int) -> dict:
    try:
        with np.load(path, allow_pickle=False) as f:
            arrays = {key: f[key] for key in f.files}
    except Exception as exc:
        raise DamagedCheckpoint(
            f"checkpoint {path} is damaged (not a readable .npz: {type(exc).__name__}); {_REPAIR}"
        ) from None
    meta = arrays.pop("_meta", None)
    try:
        meta = json.loads(str(meta))
    except Exception:
        raise DamagedCheckpoint(f"checkpoint {path} is damaged (no readable metadata); {_REPAIR}") from None
    if meta.get("fingerprint") != study_fp:
        raise StudyError(
            f"checkpoint {path} belongs to a study with different arguments; use a new output folder "
            "or delete the old one (checkpoints are never mixed)"
        )
    if meta.get("chunk") != k or any(np.shape(arrays.get(key, ()))[:1] != (size,) for key in FIELDS):
        raise DamagedCheckpoint(f"checkpoint {path} does not hold chunk {k} of this study; {_REPAIR}")
    if meta.get("checksum") != checksum(arrays):
        raise DamagedCheckpoint(f"checkpoint {path} is damaged (checksum mismatch); {_REPAIR}")
    return arrays


def run_study(
    samples,
    seeds,
    d: float,
    settings: Settings = Settings(),
    out=None,
    *,
    positions=None,
    chunk_size: int = LARGE_CHUNK,
    lanes: int | None = None,
    devices=None,
    layout: str | None = None,
    workers: int | None = None,
    progress: bool = True,
    repair: bool = False,
    process_index: int | None = None,
    process_count: int | None = None,
    claim_timeout: float = 3600.0,
    executor=None,
    window: int | None = None,
    design: Design = TABLE1,
) -> StudyResult:
    """Simulate every sample of ``samples`` (C, 3 or 4) with the noise of every seed in ``seeds``
    (death fraction ``d``; a list of them (D,) runs every one, leading axes ``[D, R, C]``), in chunks written
    under ``out`` (a folder; ``None`` keeps nothing on
    disk). Returns the numbers of :data:`FIELDS` with leading axes ``[R, C]``. ``layout``,
    ``workers``, ``lanes``, ``devices``: as for :func:`jaxpd.solve.driver.run_jobs`.

    A damaged checkpoint (or ``study.json``) raises :class:`DamagedCheckpoint` unless ``repair``,
    which recomputes (rewrites) it; a checkpoint of another study is always refused. Ctrl-C
    raises :class:`StudyInterrupted` at once, keeping every chunk already written.

    Several processes may run the same study into one folder: each claims a chunk before it
    computes it (:class:`jaxpd.io.ChunkClaim`), skips chunks another live process holds, and at the end waits
    for those to appear (taking over any whose claim expired: its process is gone, or the claim is
    older than ``claim_timeout`` seconds), so together they compute every chunk once and each
    returns the whole study.

    ``executor`` (a Dask ``distributed.Client`` or any ``concurrent.futures.Executor``) computes
    the chunks instead, one task per chunk, at most ``window`` in flight
    (:func:`jaxpd.studies.executors.run_chunks`); this process alone writes the chunks and
    ``study.json`` (with the executor, its workers and hosts). The cores layout's numbers are the
    local run's, bit for bit, so a study may be resumed locally or on an executor; ``devices`` are
    then the workers' own (each runs the queue layout on its first device). ``design``
    (:class:`jaxpd.studies.design.Design`, default Table 1's) names the columns of ``samples``
    (the other inputs take their fixed or default values, ``d`` the death fraction); one other
    than Table 1's enters the fingerprint."""
    samples = np.asarray(samples, dtype=float)
    if design.is_table1:
        params_from_samples(samples)  # validates the shape
        names, fixed = None, None
    else:
        names, fixed = design.columns, design.fixed_values()
    seeds = np.asarray(seeds, dtype=np.int64)
    if seeds.ndim != 1 or seeds.size < 1:
        raise ParameterError(f"seeds must be a non-empty list of integers, got shape {seeds.shape}")
    if not is_integer(chunk_size) or chunk_size < 1:
        raise ParameterError(f"chunk_size must be an integer >= 1, got {chunk_size!r}")
    n_cells = scene_cells(settings) if positions is None else len(positions)
    if np.ndim(d) == 0:
        noises = noises_for_seeds(seeds, n_cells, d, settings.packing, settings.material.r0)
    else:  # every death fraction with every seed: the noise rows d-major
        each = [noises_for_seeds(seeds, n_cells, float(x), settings.packing, settings.material.r0) for x in d]
        noises = Noise(*(None if v[0] is None else np.concatenate(v) for v in zip(*each)))
    positions, _ = prepare_scene(noises, settings, positions)
    if noises.positions is not None:  # every seed its own packing: the jobs carry theirs
        positions = None
    jobs = design_jobs(samples, noises, names, fixed)  # every value checked here, before any work
    n_samples, n_jobs = samples.shape[0], samples.shape[0] * len(noises.omega)
    if process_index is None or process_count is None:
        import jax

        process_index, process_count = jax.process_index(), jax.process_count()
    layout = choose_layout(layout, lanes)
    if executor is not None:
        from .executors import ExecutorError, prepare

        if window is not None and (not is_integer(window) or window < 1):
            raise ParameterError(f"window must be an integer >= 1 (chunks in flight), got {window!r}")
        if process_count > 1:
            raise ParameterError(
                f"an executor spreads the chunks over its workers itself: run one driver process, not {process_count}"
            )
        if devices is not None:
            raise ParameterError(
                "devices are the workers' own with an executor (each runs the queue layout on its "
                "first device): start one worker per device and leave devices out"
            )
        try:
            described = prepare(executor)
        except ExecutorError as exc:
            raise StudyError(str(exc)) from None
    if layout == "queue":
        import jax

        n_dev = 1 if executor is not None else len(jax.local_devices() if devices is None else devices)
        layout_key = f"queue(lanes={lanes or 'default'}, devices={n_dev})"
    else:
        layout_key = layout
    study_fp = study_key(
        samples, seeds, d, settings, noises.positions if positions is None else positions, layout_key, design
    )
    n_chunks = -(-n_jobs // chunk_size)
    out = None if out is None else Path(out)
    if out is not None:
        manifest = out / "study.json"
        record = {
            "fingerprint": study_fp,
            "n_jobs": n_jobs,
            "chunk_size": chunk_size,
            "n_chunks": n_chunks,
            "n_samples": n_samples,
            "n_seeds": len(seeds),
            "d": d,
            "jaxpd": __version__,
            "layout": layout_key,
            "design": design.record(),
        }
        old = None
        if manifest.exists():
            try:
                old = json.loads(manifest.read_text())
                if not isinstance(old, dict):
                    raise ValueError
            except Exception:
                if not repair:
                    raise DamagedCheckpoint(
                        f"{manifest} is damaged (not readable JSON); delete that file only, or rerun with --repair "
                        "(repair=True) to rewrite it: the chunks carry their own fingerprints and are checked one "
                        "by one"
                    ) from None
                old = None
        if old is not None:
            if old.get("fingerprint") != study_fp or old.get("chunk_size") != chunk_size:
                raise StudyError(
                    f"{out} holds a study with different arguments (samples, seeds, d, settings, layout "
                    f"{old.get('layout', 'unknown')!s} against {layout_key} now, or chunk size); use a new output "
                    "folder or delete the old one (checkpoints are never mixed)"
                )
        elif process_index == 0:
            write_json(manifest, record)
    data = {key: None for key in FIELDS}
    bar = Progress(n_jobs, n_chunks, progress)
    computed, seconds, executed, useful, done_sims, done_chunks = 0, 0.0, 0.0, 0.0, 0, 0
    pieces = {}
    if out is not None:
        (out / "chunks").mkdir(parents=True, exist_ok=True)

    def load(k, path, size):
        """The chunk on disk, or None (absent; damaged and ``repair``)."""
        if path is None or not path.exists():
            return None
        try:
            return _read_chunk(path, study_fp, k, size)
        except DamagedCheckpoint:
            if not repair:
                raise
            return None

    def compute(k, lo, hi, path):
        nonlocal computed, seconds, executed, useful
        t0 = time.perf_counter()
        bar.computing(hi - lo)
        try:
            chunk = jobs.select(slice(lo, hi))
            batch = run_jobs(
                chunk.params,
                chunk.noise,
                settings,
                positions,
                material=chunk.material,
                lanes=lanes,
                devices=devices,
                layout=layout,
                workers=workers,
            )
        except KeyboardInterrupt:
            bar.close()
            where = "" if out is None else f" in {out}"
            raise StudyInterrupted(
                f"interrupted: {done_chunks} of {n_chunks} chunks ({done_sims} of {n_jobs} simulations) are "
                f"done{where}; run the same command again to resume (finished chunks are not recomputed)"
            ) from None
        arrays = {key: np.asarray(getattr(batch.result, key)) for key in FIELDS}
        seconds += time.perf_counter() - t0
        chunk_useful = float(np.sum(arrays["lane_iterations"]))
        useful += chunk_useful
        executed += chunk_useful / max(batch.lane_utilisation, 1e-12)
        if path is not None:
            meta = {"fingerprint": study_fp, "chunk": k, "checksum": checksum(arrays)}
            write_npz(path, _meta=np.asarray(json.dumps(meta)), **arrays)
        computed += 1
        return arrays

    def attempt(k) -> bool:
        """Load or (if this process may) compute chunk k; False if another process holds it."""
        nonlocal done_chunks, done_sims
        lo, hi = k * chunk_size, min(n_jobs, (k + 1) * chunk_size)
        path = None if out is None else out / "chunks" / f"chunk_{k:05d}.npz"
        arrays = load(k, path, hi - lo)
        fresh = arrays is None
        if fresh:
            claim = None if path is None else ChunkClaim(path.with_suffix(".claim"), claim_timeout)
            if claim is not None and not claim.take():
                return False
            try:
                arrays = load(k, path, hi - lo)  # written meanwhile by the process that held it
                if arrays is None:
                    arrays = compute(k, lo, hi, path)
                else:
                    fresh = False
            finally:
                if claim is not None:
                    claim.release()
        pieces[k] = arrays
        done_chunks += 1
        done_sims += hi - lo
        if fresh:
            bar.computed(hi - lo, done_chunks)
        else:
            bar.skip(hi - lo)
        return True

    if executor is not None:
        from .executors import ChunkLost, run_remote

        try:
            described = run_remote(
                executor,
                described,
                window,
                chunk_size,
                n_jobs,
                load,
                out,
                study_fp,
                bar,
                pieces,
                (jobs, settings, positions, layout, lanes, workers),
            )
        except KeyboardInterrupt:
            bar.close()
            done = sum(len(a["g"]) for a in pieces.values())
            where = "" if out is None else f" in {out}"
            raise StudyInterrupted(
                f"interrupted: {len(pieces)} of {n_chunks} chunks ({done} of {n_jobs} simulations) are done{where}; "
                "run the same command again to resume (finished chunks are not recomputed)"
            ) from None
        except ChunkLost as exc:
            bar.close()
            raise StudyError(str(exc)) from None
        computed, seconds = described["chunks_computed"], described["wall_seconds"]
        executed, useful = described.pop("executed"), described.pop("useful")
        if out is not None and computed:
            write_json(out / "study.json", {**(old or record), "executor": described})
    mine = [] if executor is not None else [k for k in range(n_chunks) if k % process_count == process_index]
    for k in range(n_chunks if executor is None else 0):
        if k not in mine:
            lo, hi = k * chunk_size, min(n_jobs, (k + 1) * chunk_size)
            path = None if out is None else out / "chunks" / f"chunk_{k:05d}.npz"
            stored = load(k, path, hi - lo)
            bar.skip(hi - lo)
            if stored is not None:
                pieces[k] = stored
                done_chunks += 1
                done_sims += hi - lo
    waiting = [k for k in mine if not attempt(k)]
    while waiting:  # chunks other processes hold: wait for them, or take them over when their claim expires
        try:
            time.sleep(0.2)
        except KeyboardInterrupt:
            bar.close()
            raise StudyInterrupted(
                f"interrupted while waiting for {len(waiting)} chunks other processes compute in {out}; "
                "run the same command again to resume"
            ) from None
        waiting = [k for k in waiting if not attempt(k)]
    bar.close()
    complete = len(pieces) == n_chunks
    for key in FIELDS:
        template = next(iter(pieces.values()))[key] if pieces else np.zeros((1,))
        full = np.full((n_jobs,) + template.shape[1:], MISSING if key == "status" else 0, template.dtype)
        if key in ("g", "J", "F", "residual"):
            full = full.astype(float)
            full[...] = np.nan
        for k, arrays in pieces.items():
            full[k * chunk_size : k * chunk_size + len(arrays[key])] = arrays[key]
        data[key] = full.reshape(np.shape(d) + (len(seeds), n_samples) + template.shape[1:])
    return StudyResult(
        data=data,
        complete=complete,
        n_chunks=n_chunks,
        computed_chunks=computed,
        seconds=seconds,
        lane_utilisation=useful / executed if executed else float("nan"),
        layout=layout_key,
        executor=described if executor is not None else None,
    )
