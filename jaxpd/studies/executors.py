"""A study's chunks computed by an executor: a Dask ``distributed.Client`` (a cluster of
``dask worker`` processes, a ``LocalCluster``, dask-jobqueue's ``SLURMCluster``) or any
``concurrent.futures.Executor``.

One task is one chunk: :func:`jaxpd.studies.chunks.compute_chunk` (the same function a local
run calls) on picklable arguments (the chunk's jobs, the packing, the settings and the layout),
wrapped by :func:`_chunk_task`, which sets the worker's defaults first (float64 checked, the
worker's threads, its first device). The driver (:func:`jaxpd.studies.runner.run_study`) is the
only process that writes: its :class:`jaxpd.studies.chunks.ChunkStore` checks, checksums and
writes each chunk as it comes back, so the workers need no shared filesystem and a chunk's
numbers do not depend on where it ran (the cores layout gives the same numbers for any number
of threads; the queue layout runs on the worker's first device, as one device locally).

:func:`_run_chunks` keeps a bounded window of chunks in flight. A worker that is lost or killed
is the scheduler's to handle (Dask recomputes its tasks elsewhere); a chunk Dask gives up on
(``KilledWorker``: its workers died while computing it) is resubmitted up to
:data:`KILLED_RETRIES` times, then :class:`ChunkLost` names it. Fewer chunks than the
executor's worker threads leave some idle: :class:`IdleWorkers` says so, with a chunk size that
gives each one work.
"""

from __future__ import annotations

import collections
import queue
import socket
import time
import uuid
import warnings

import numpy as np

from ..solve.driver import default_workers
from .chunks import compute_chunk

__all__ = [
    "KILLED_RETRIES",
    "ChunkLost",
    "ExecutorError",
    "IdleWorkers",
    "describe",
    "idle_workers",
    "prepare",
    "run_remote",
]

KILLED_RETRIES = 3
"""Resubmissions of a chunk that Dask reports as ``KilledWorker`` (each time after its own
``distributed.scheduler.allowed-failures`` worker deaths) before the study stops."""


class ChunkLost(RuntimeError):
    """A chunk that could not be computed by the executor (``chunk``: its index)."""

    def __init__(self, chunk: int, message: str):
        super().__init__(message)
        self.chunk = chunk


class ExecutorError(RuntimeError):
    """An executor that cannot take work (a Dask client not connected to its scheduler)."""


class IdleWorkers(UserWarning):
    """A study with fewer chunks to compute than the executor has worker threads: some idle."""


def idle_workers(todo: int, slots: int, n_jobs: int, chunk_size: int, begun: bool) -> str | None:
    """What to say when ``todo`` chunks (of ``chunk_size`` of the study's ``n_jobs`` simulations;
    ``begun``: some are on disk already) go to ``slots`` worker threads; ``None`` when each gets
    one. The suggested chunk size, ``n_jobs // slots``, cuts the study into at least ``slots``."""
    if todo == 0 or todo >= slots:
        return None
    idle = f"{todo} chunk{'s' * (todo > 1)} to compute for {slots} worker threads: {slots - todo} will idle"
    if n_jobs < slots:
        return f"{idle}, at any chunk size (the study has {n_jobs} simulations)"
    if begun:
        return f"{idle} (a begun study keeps its chunk size, {chunk_size}; a new one could take a smaller one)"
    size = n_jobs // slots
    return f"{idle}; a chunk size of {size} (--chunk-size {size}, RunOptions(chunk_size={size})) gives every one work"


def _chunk_task(jobs, settings, positions, layout: str, lanes=None, workers=None, extra=()) -> dict:
    """One chunk on the executor's worker: :func:`jaxpd.studies.chunks.compute_chunk` with the
    worker's own defaults, its threads (:func:`_threads_per_task`) for the cores layout and its
    first device for the queue layout (one worker per device). Importing this module (jaxpd)
    turns float64 on in the worker; checked here, since the model needs it."""
    import jax

    if not jax.config.jax_enable_x64:
        raise ExecutorError(
            f"float64 (jax_enable_x64) is off in the worker process on {socket.gethostname()}; "
            "the model needs it (import jaxpd turns it on)"
        )
    if workers is None and layout == "cores":
        workers = _threads_per_task()
    devices = jax.local_devices()[:1] if layout == "queue" else None
    return compute_chunk(jobs, settings, positions, layout, lanes, workers, devices, extra)


def _threads_per_task() -> int:
    """Host threads of one chunk: this process's cores (or the worker's resource ``cores``, as
    ``dask worker --resources cores=C`` declares it), shared among the tasks a Dask worker runs at
    once (its ``--nthreads``); all of them outside a Dask worker."""
    import sys

    cores = default_workers()
    if "distributed" in sys.modules:
        try:
            from distributed import get_worker

            state = get_worker().state
            cores = int(state.total_resources.get("cores", cores))
            return max(1, cores // max(1, int(state.nthreads)))
        except (ValueError, AttributeError):  # not in a Dask worker
            pass
    return cores


def _is_dask(executor) -> bool:
    """Whether ``executor`` is a Dask ``distributed.Client``."""
    return type(executor).__module__.split(".")[0] == "distributed" and hasattr(executor, "scheduler_info")


def prepare(executor) -> dict:
    """Check that ``executor`` can take work and set its workers up (Dask: float64 on every
    worker, checked); return what it is (:func:`describe`). Raises :class:`ExecutorError`."""
    if _is_dask(executor):
        if getattr(executor, "status", "running") != "running":
            raise ExecutorError(
                f"the Dask client is not connected to a scheduler (status {executor.status!r}); "
                "connect it (Client(address)) before the study"
            )
        try:
            from .dask_worker import Float64

            executor.register_plugin(Float64(), name=Float64.name)
        except (OSError, TimeoutError) as exc:
            raise ExecutorError(f"the Dask scheduler {_address(executor)} cannot be reached ({exc})") from None
    elif not callable(getattr(executor, "submit", None)):
        raise ExecutorError(
            f"executor must be a Dask distributed.Client or a concurrent.futures.Executor, "
            f"got {type(executor).__name__}"
        )
    return describe(executor)


def _address(executor) -> str:
    try:
        return str(executor.scheduler.address)
    except Exception:
        return "(unknown address)"


def describe(executor) -> dict:
    """The executor's kind, and for Dask its scheduler and its workers with their hosts and threads."""
    if executor is None:
        return {"kind": "local"}
    if not _is_dask(executor):
        return {"kind": type(executor).__name__, "max_workers": getattr(executor, "_max_workers", None)}
    try:
        info = executor.scheduler_info(n_workers=-1)
    except TypeError:  # older distributed
        info = executor.scheduler_info()
    workers = {
        addr: {"host": w.get("host"), "nthreads": w.get("nthreads"), "name": str(w.get("name"))}
        for addr, w in info.get("workers", {}).items()
    }
    return {
        "kind": "dask",
        "scheduler": _address(executor),
        "workers": workers,
        "hosts": sorted({w["host"] for w in workers.values() if w["host"]}),
    }


def _slots(executor) -> int:
    if _is_dask(executor):
        try:
            return max(1, sum(executor.nthreads().values()))
        except Exception:
            return 1
    return max(1, int(getattr(executor, "_max_workers", 1) or 1))


def _submit(executor, k: int, args: tuple):
    if _is_dask(executor):  # a fresh key each time, so a resubmission is a new task
        return executor.submit(_chunk_task, *args, key=f"jaxpd-chunk-{k:05d}-{uuid.uuid4().hex[:12]}", pure=False)
    return executor.submit(_chunk_task, *args)


def _killed(exc) -> bool:
    return any(c.__name__ == "KilledWorker" for c in type(exc).__mro__)


def _run_chunks(executor, chunks, args_of, commit, *, window=None, retries=KILLED_RETRIES, on_wait=None) -> None:
    """Compute ``chunks`` (indices) on ``executor``, at most ``window`` in flight (default twice
    the executor's threads, at least 2), and call ``commit(k, output)`` in this thread as each
    comes back (output of :func:`jaxpd.studies.chunks.compute_chunk` on ``args_of(k)``);
    ``on_wait(n)`` (if given) with the ``n`` out before each wait for one to come back. An error of a
    chunk's computation is raised here; Ctrl-C (``KeyboardInterrupt``) and any error cancel the
    chunks in flight."""
    todo = collections.deque(chunks)
    done = queue.SimpleQueue()
    pending: dict = {}  # id(future) -> (future, chunk)
    killed = collections.Counter()
    checked, slots = 0.0, 1

    def submit(k):
        f = _submit(executor, k, args_of(k))
        pending[id(f)] = (f, k)
        f.add_done_callback(done.put)

    try:
        while todo or pending:
            if window is None and time.monotonic() - checked > 2.0:
                checked, slots = time.monotonic(), _slots(executor)
            limit = window or max(2, 2 * slots)
            while todo and len(pending) < limit:
                submit(todo.popleft())
            if on_wait is not None:
                on_wait(len(pending))
            try:
                f = done.get(timeout=0.2)
            except queue.Empty:
                continue
            if id(f) not in pending:
                continue
            _, k = pending.pop(id(f))
            exc = _exception(f, k)
            if exc is None:
                commit(k, f.result())
            elif _killed(exc):
                killed[k] += 1
                if killed[k] > retries:
                    raise ChunkLost(
                        k,
                        f"chunk {k} was lost {killed[k]} times: the workers computing it died each time "
                        f"(Dask: {exc}); look at the workers' logs (memory, wall time) and rerun to resume "
                        "(finished chunks are kept)",
                    )
                todo.appendleft(k)
            else:
                raise exc
    finally:
        futures = [f for f, _ in pending.values()]
        if futures:
            if _is_dask(executor):
                try:
                    executor.cancel(futures)
                except Exception:
                    pass
            else:
                for f in futures:
                    f.cancel()


def _exception(f, k):
    """The future's error, or ``None``; a lost connection or a broken pool as :class:`ChunkLost`."""
    import concurrent.futures

    try:
        exc = f.exception()
    except concurrent.futures.CancelledError:
        return ChunkLost(
            k,
            f"chunk {k} was cancelled by the executor (its scheduler or pool shut down); finished "
            "chunks are kept: rerun to resume",
        )
    if exc is not None and type(exc).__name__ in ("BrokenProcessPool", "BrokenExecutor", "BrokenThreadPool"):
        return ChunkLost(
            k,
            f"the process pool broke while computing chunk {k} (a worker process died: {exc}); "
            "finished chunks are kept: rerun to resume",
        )
    return exc


def run_remote(executor, window, store, run: tuple, commit, bar, pieces: dict) -> float:
    """The executor's part of :func:`jaxpd.studies.runner.run_study`: every chunk of ``store`` (a
    :class:`jaxpd.studies.chunks.ChunkStore`) on disk loaded into ``pieces``, the others computed
    by ``executor`` (``run``: the study's jobs, settings, positions, layout, lanes, workers and
    the optional fields its chunks hold)
    and handed to ``commit(k, output)`` here as they come back, each once. Returns the wall
    seconds of the computing (0 when everything was on disk)."""
    jobs, settings, positions, layout, lanes, workers, extra = run
    todo = []
    for k in range(store.n_chunks):
        stored = store.read(k)
        if stored is None:
            todo.append(k)
        else:
            pieces[k] = stored
            bar.skip(store.size(k))
    slots = _slots(executor)
    if workers is None and layout == "cores" and not _is_dask(executor):  # pools on this machine share its cores
        workers = max(1, default_workers() // slots)
    idle = idle_workers(len(todo), slots, store.n_jobs, store.chunk_size, len(todo) < store.n_chunks)
    if idle is not None:
        warnings.warn(idle, IdleWorkers, stacklevel=2)

    def args_of(k):
        return (jobs.select(slice(*store.bounds(k))), settings, positions, layout, lanes, workers, extra)

    def checked(k, output):
        arrays = {key: np.asarray(output["arrays"][key]) for key in store.fields}
        if any(len(a) != store.size(k) for a in arrays.values()):
            raise ChunkLost(k, f"chunk {k} came back with the wrong number of simulations")
        commit(k, {**output, "arrays": arrays})

    t0 = time.perf_counter()
    if todo:  # the bar's clock starts with the first chunk sent, so its rate counts the workers' time
        bar.computing()
    _run_chunks(executor, todo, args_of, checked, window=window, on_wait=lambda out: bar.waiting(out, len(pieces)))
    return time.perf_counter() - t0 if todo else 0.0
