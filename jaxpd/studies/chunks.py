"""A study's chunks: the one home of their bounds, their files, their reading and checksummed
writing, their claims, and of the computation of one chunk.

The ``n_jobs`` simulations of a study are cut into chunks of ``chunk_size`` jobs; chunk ``k`` is
jobs ``[k · chunk_size, min(n_jobs, (k + 1) · chunk_size))``. A :class:`ChunkStore` keeps them
under ``folder/chunks/chunk_XXXXX.npz``, each written atomically with the study's fingerprint
and a checksum of its arrays, beside the study's manifest ``folder/study.json``; a store of no
folder keeps nothing on disk. :func:`compute_chunk` simulates one chunk, the same call in this
process (:func:`jaxpd.studies.runner.run_study`) and on an executor's worker
(:mod:`jaxpd.studies.executors`), so a chunk's numbers do not depend on where it ran.
"""

from __future__ import annotations

import json
import os
import socket
import time
from pathlib import Path

import numpy as np

from ..io import ChunkClaim, write_json, write_npz
from ..model.status import MISSING
from .fingerprint import checksum

__all__ = [
    "CHUNK",
    "LARGE_CHUNK",
    "FIELDS",
    "OPTIONAL_FIELDS",
    "StudyError",
    "DamagedCheckpoint",
    "ChunkStore",
    "compute_chunk",
    "stored_chunk_size",
    "chunk_size_for",
]

CHUNK = 128
"""Default simulations per checkpoint of the Sobol studies (fixed, adaptive, emulated) and
``jaxpd sobol``: about a minute of 91-cell simulations on two cores, so Ctrl-C or a crash loses
at most that (the partial chunk is dropped)."""

LARGE_CHUNK = 1024
"""Default chunk of :func:`jaxpd.studies.runner.run_study` itself and of the sweeps: many short
simulations, few files."""


# Per-simulation numbers kept on disk (positions are not: a study keeps what it analyses): what
# the simulation gave, then what it cost.
FIELDS = ("g", "J", "F", "fit_residual", "connectivity", "reference_connectivity", "status") + (
    "load_steps",
    "relaxations",
    "dr_iterations",
    "residual",
    "max_neighbours",
    "lane_iterations",
)
_FLOATS = (
    "g",
    "J",
    "F",
    "fit_residual",
    "connectivity",
    "reference_connectivity",
    "residual",
)  # NaN where a job was not computed

OPTIONAL_FIELDS = {"stiffness": ("stiffness", "stiffness_born"), "stiffness_born": ("stiffness", "stiffness_born")}
"""Output → the numbers a chunk holds beside :data:`FIELDS` only when its study asks for that
output: a post-processing pass over each finished simulation
(:func:`jaxpd.model.stiffness.stiffness_ratios`), which a study that does not ask never pays. They
are not part of the fingerprint (the simulations are the same): a chunk on disk without a field
its study now asks for is computed again, with every field."""


def _optional_fields(outputs) -> tuple:
    """The optional fields (:data:`OPTIONAL_FIELDS`) that the outputs ``outputs`` read, each once."""
    return tuple(dict.fromkeys(f for o in outputs for f in OPTIONAL_FIELDS.get(o, ())))


_REPAIR = "rerun with --repair (RunOptions(repair=True)) to recompute it, or delete it"


class StudyError(RuntimeError):
    """A checkpoint that does not belong to this study, or that is damaged."""


class DamagedCheckpoint(StudyError):
    """A checkpoint of this study that cannot be trusted (unreadable, wrong chunk, bad checksum):
    ``RunOptions(repair=True)`` recomputes it."""


class ChunkStore:
    """The chunks of one study (``fingerprint``, ``n_jobs`` jobs in chunks of ``chunk_size``) in
    ``folder`` (``None``: nothing on disk). A damaged chunk is refused unless ``repair``, which
    treats it as absent (to be recomputed); a claim expires after ``claim_timeout`` seconds.
    ``fields``: what every chunk holds, :data:`FIELDS` and the optional fields asked for (:meth:`ask`)."""

    def __init__(self, folder, fingerprint: str, n_jobs: int, chunk_size: int, repair=False, claim_timeout=3600.0):
        self.folder = None if folder is None else Path(folder)
        self.fields = FIELDS
        self.fingerprint, self.n_jobs, self.chunk_size = fingerprint, int(n_jobs), int(chunk_size)
        self.repair, self.claim_timeout = bool(repair), float(claim_timeout)
        self.manifest: dict | None = None

    def ask(self, outputs) -> None:
        """Every chunk holds the optional fields (:data:`OPTIONAL_FIELDS`) that ``outputs`` read;
        one on disk without them is absent (to be recomputed)."""
        self.fields = FIELDS + _optional_fields(outputs)

    @property
    def extra(self) -> tuple:
        """The optional fields asked for (:meth:`ask`), computed with each chunk."""
        return self.fields[len(FIELDS) :]

    @property
    def n_chunks(self) -> int:
        return -(-self.n_jobs // self.chunk_size)

    def bounds(self, k: int) -> tuple[int, int]:
        """The jobs ``[lo, hi)`` of chunk ``k``."""
        return k * self.chunk_size, min(self.n_jobs, (k + 1) * self.chunk_size)

    def size(self, k: int) -> int:
        lo, hi = self.bounds(k)
        return hi - lo

    def path(self, k: int) -> Path | None:
        return None if self.folder is None else self.folder / "chunks" / f"chunk_{k:05d}.npz"

    def begin(self, record: dict, write: bool) -> None:
        """Check the study's manifest ``study.json`` against ``record`` (what this study is),
        refusing a folder of another study (:class:`StudyError`) or a damaged manifest (unless
        ``repair``); write ``record`` there when there is none and ``write`` (one process does)."""
        if self.folder is None:
            return
        manifest = self.folder / "study.json"
        old = None
        if manifest.exists():
            try:
                old = json.loads(manifest.read_text())
                if not isinstance(old, dict):
                    raise ValueError
            except Exception:
                if not self.repair:
                    raise DamagedCheckpoint(
                        f"{manifest} is damaged (not readable JSON); delete that file only, or rerun with --repair "
                        "(RunOptions(repair=True)) to rewrite it: the chunks carry their own fingerprints and are "
                        "checked one by one"
                    ) from None
        if old is not None and (old.get("fingerprint") != self.fingerprint or old.get("chunk_size") != self.chunk_size):
            raise StudyError(
                f"{self.folder} holds a study with different arguments (samples, seeds, d, settings, layout "
                f"{old.get('layout', 'unknown')!s} against {record.get('layout')} now, or chunk size); use a new "
                "output folder or delete the old one (checkpoints are never mixed)"
            )
        if old is None and write:
            write_json(manifest, record)
        self.manifest = old or record
        (self.folder / "chunks").mkdir(parents=True, exist_ok=True)

    def note(self, **entries) -> None:
        """Add ``entries`` to the manifest on disk (what computed the chunks)."""
        if self.folder is not None:
            self.manifest = {**(self.manifest or {}), **entries}
            write_json(self.folder / "study.json", self.manifest)

    def read(self, k: int) -> dict | None:
        """Chunk ``k``'s arrays from disk; ``None`` when it is absent (or damaged and ``repair``, or
        without an optional field this study asks for). A chunk of another study is always
        refused (:class:`StudyError`)."""
        path = self.path(k)
        if path is None or not path.exists():
            return None
        try:
            arrays = self._checked(path, k)
        except DamagedCheckpoint:
            if not self.repair:
                raise
            return None
        return arrays if all(key in arrays for key in self.fields) else None

    def _checked(self, path: Path, k: int) -> dict:
        try:
            with np.load(path, allow_pickle=False) as f:
                arrays = {key: f[key] for key in f.files}
        except Exception as exc:
            raise DamagedCheckpoint(
                f"checkpoint {path} is damaged (not a readable .npz: {type(exc).__name__}); {_REPAIR}"
            ) from None
        try:
            meta = json.loads(str(arrays.pop("_meta", None)))
        except Exception:
            raise DamagedCheckpoint(f"checkpoint {path} is damaged (no readable metadata); {_REPAIR}") from None
        if meta.get("fingerprint") != self.fingerprint:
            raise StudyError(
                f"checkpoint {path} belongs to a study with different arguments; use a new output folder "
                "or delete the old one (checkpoints are never mixed)"
            )
        held = FIELDS + tuple(key for key in self.fields if key in arrays)
        if meta.get("chunk") != k or any(np.shape(arrays.get(key, ()))[:1] != (self.size(k),) for key in held):
            raise DamagedCheckpoint(f"checkpoint {path} does not hold chunk {k} of this study; {_REPAIR}")
        if meta.get("checksum") != checksum(arrays):
            raise DamagedCheckpoint(f"checkpoint {path} is damaged (checksum mismatch); {_REPAIR}")
        return arrays

    def write(self, k: int, arrays: dict) -> None:
        """Chunk ``k``'s arrays to disk, atomically, with the fingerprint and their checksum."""
        path = self.path(k)
        if path is not None:
            meta = {"fingerprint": self.fingerprint, "chunk": k, "checksum": checksum(arrays)}
            write_npz(path, _meta=np.asarray(json.dumps(meta)), **arrays)

    def claim(self, k: int) -> ChunkClaim | None:
        """A claim on chunk ``k`` (:class:`jaxpd.io.ChunkClaim`), not yet taken; ``None`` with no folder."""
        path = self.path(k)
        return None if path is None else ChunkClaim(path.with_suffix(".claim"), self.claim_timeout)

    def assemble(self, pieces: dict, lead: tuple) -> dict:
        """Every field of the chunks ``pieces`` (``{k: arrays}``) as one array of leading axes
        ``lead`` (their product ``n_jobs``): status :data:`jaxpd.model.status.MISSING` and NaN
        numbers for jobs of chunks not in ``pieces``."""
        data = {}
        for key in self.fields:
            template = next(iter(pieces.values()))[key] if pieces else np.zeros((1,))
            full = np.full((self.n_jobs,) + template.shape[1:], MISSING if key == "status" else 0, template.dtype)
            if key in _FLOATS or key not in FIELDS:  # the optional fields are numbers too
                full = full.astype(float)
                full[...] = np.nan
            for k, arrays in pieces.items():
                full[k * self.chunk_size : k * self.chunk_size + len(arrays[key])] = arrays[key]
            data[key] = full.reshape(lead + template.shape[1:])
        return data


def stored_chunk_size(out) -> int | None:
    """The chunk size of the study in folder ``out`` (its ``study.json``), or ``None`` when there
    is none (or it cannot be read): a resume must use the chunk size the study began with."""
    if out is None:
        return None
    try:
        value = json.loads((Path(out) / "study.json").read_text()).get("chunk_size")
    except Exception:
        return None
    return value if isinstance(value, int) and not isinstance(value, bool) and value >= 1 else None


def chunk_size_for(out, chunk_size: int | None = None, default: int = CHUNK) -> int:
    """The chunk size of the study in folder ``out``: the one asked for, else the one it was begun
    with (:func:`stored_chunk_size`), else ``default``."""
    return chunk_size or stored_chunk_size(out) or default


def compute_chunk(jobs, settings, positions, layout: str, lanes=None, workers=None, devices=None, extra=()) -> dict:
    """The simulations of one chunk: :func:`jaxpd.solve.driver.run_jobs` on ``jobs`` (a
    :class:`jaxpd.solve.batch.Jobs` of J jobs), as ``{"arrays": {field: (J, …)},
    "lane_utilisation", "seconds", "host", "pid"}``, wherever it runs; the optional fields
    ``extra`` (:data:`OPTIONAL_FIELDS`) computed from the finished simulations."""
    from ..solve.driver import run_jobs  # JAX on first use: the command line's parser reads CHUNK without it

    t0 = time.perf_counter()
    knobs = {"lanes": lanes, "devices": devices, "layout": layout, "workers": workers}
    batch = run_jobs(jobs.params, jobs.noise, settings, positions, material=jobs.material, **knobs)
    arrays = {key: np.asarray(getattr(batch.result, key)) for key in FIELDS}
    if extra:
        from ..model.stiffness import stiffness_ratios

        ratios = stiffness_ratios(batch.result, jobs.params.delta, jobs.material, settings.material)
        arrays |= {key: ratios[key] for key in extra}
    return {
        "arrays": arrays,
        "lane_utilisation": float(batch.lane_utilisation),
        "seconds": time.perf_counter() - t0,
        "host": socket.gethostname(),
        "pid": os.getpid(),
    }
