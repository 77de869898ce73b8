"""The ``"cores"`` layout (module docstring of :mod:`jaxpd.solve.driver`): every job on the lean
loop of :func:`jaxpd.solve.death.advance`, alone, one lane wide, and a pool of host threads,
one per CPU core, taking the jobs longest first. A job whose horizon outgrows its neighbour
slots stops before that load step and goes on with more (:func:`jaxpd.solve.layout.grown_capacity`).

A job travels as its pytrees (:class:`jaxpd.solve.state.Jobs` of one job: δ, α, β; ω and the
dying set; E, ν, s_max), so one compile serves every job of a scene."""

from __future__ import annotations

import concurrent.futures
import functools
import threading
import time

import jax
import jax.numpy as jnp
import numpy as np

from ..model.params import Settings
from ..model.status import Status
from .death import advance, job_consts, lane_init, results
from .layout import grown_capacity
from .state import DONE, BatchResult, Finished, Jobs, Lane, Result

__all__ = ["lean_lane", "one_result", "run_cores"]


def lean_lane(y0, job: Jobs, settings: Settings, capacity: int, resumable: bool) -> Lane:
    """One job (``job``: scalars, noise fields (N,)) from the packing ``y0`` to its end (or to a
    horizon that outgrows ``capacity``)."""
    dtype = jnp.dtype(settings.dtype)
    one = lambda tree: type(tree)(*(jnp.reshape(x, (1,)) for x in tree))  # noqa: E731  (a job axis of 1)
    noise = jax.tree_util.tree_map(lambda v: v[None], job.noise.of_job())
    const = job_consts(Jobs(one(job.params), noise, one(job.material)), dtype)
    const = jax.tree_util.tree_map(lambda a: a[0], const)
    return advance(lane_init(jnp.asarray(y0, dtype), const, 0, settings, capacity), settings, capacity, resumable)


def one_result(lane: Lane, settings: Settings) -> Result:
    """The :class:`Result` of one finished lane."""
    done, const = jax.tree_util.tree_map(lambda a: a[None], (Finished.of(lane), lane.const))
    return jax.tree_util.tree_map(lambda a: a[0], results(done, const, settings))


@functools.partial(jax.jit, static_argnames=("settings", "capacity", "resumable"))
def _start(y0, job: Jobs, settings: Settings, capacity: int, resumable: bool):
    lane = lean_lane(y0, job, settings, capacity, resumable)
    return lane, one_result(lane, settings)


@functools.partial(jax.jit, static_argnames=("settings", "capacity"))
def _resume(lane: Lane, settings: Settings, capacity: int):
    """Continue a lane stopped before a transition that needed more slots, with ``capacity``."""
    pad = capacity - lane.bonds.idx.shape[1]
    widen = lambda a: jnp.pad(a, ((0, 0), (0, pad)))  # noqa: E731  (rebuilt by the transition)
    lane = lane._replace(
        bonds=jax.tree_util.tree_map(widen, lane.bonds), status=jnp.asarray(Status.CONVERGED, jnp.int32)
    )
    lane = advance(lane, settings, capacity, True)
    return lane, one_result(lane, settings)


def _run_job(y0, job: Jobs, settings: Settings, capacity: int, resumable: bool):
    """One job from the packing ``y0`` in the calling thread: ``(Result, capacities used)``."""
    lane, result = _start(y0, job, settings=settings, capacity=capacity, resumable=resumable)
    used = [capacity]
    n = y0.shape[0]
    while resumable and int(lane.status) == Status.NEIGHBOUR_OVERFLOW and int(lane.phase) != DONE:
        capacity = grown_capacity(capacity, int(lane.max_count), n)
        used.append(capacity)
        lane, result = _resume(lane, settings=settings, capacity=capacity)
    return result, used


def _job(jobs: Jobs, j: int) -> Jobs:
    """Job ``j`` of ``jobs`` (float64 params and material, noise float64 and bool) as the lean loop
    takes it: numbers, and the noise's ω and dying set (N,)."""
    number = lambda tree: type(tree)(*(np.float64(v[j]) for v in tree))  # noqa: E731
    noise = jobs.noise.select(j).of_job()
    noise = noise.of_job(np.asarray(noise.omega, np.float64), np.asarray(noise.dying, bool))
    return Jobs(number(jobs.params), noise, number(jobs.material))


def run_cores(
    jobs: Jobs, positions, settings: Settings, capacity: int, resumable: bool, order, workers: int
) -> BatchResult:
    """Every job of ``jobs`` (float64 params and material (J,), noise (J, N)) on the lean loop,
    from ``positions`` (N, D), or each job from its own (J, N, D), ``workers`` host threads
    taking them in ``order``."""
    y0 = np.asarray(positions)
    n_jobs = len(jobs.params.delta)
    out: list = [None] * n_jobs
    busy: dict = {}  # per thread: [seconds, relaxation iterations]
    caps: set = set()

    def work(j):
        t0 = time.perf_counter()
        out[j], used = _run_job(y0 if y0.ndim == 2 else y0[j], _job(jobs, j), settings, capacity, resumable)
        mine = busy.setdefault(threading.get_ident(), [0.0, 0])
        mine[0] += time.perf_counter() - t0
        mine[1] += int(out[j].lane_iterations)
        caps.update(used)

    t_start = time.perf_counter()
    if workers == 1 or n_jobs == 1:
        for j in order:
            work(int(j))
    else:
        pool = concurrent.futures.ThreadPoolExecutor(max_workers=workers, thread_name_prefix="jaxpd")
        try:
            futures = [pool.submit(work, int(j)) for j in order]
            for f in futures:
                f.result()
        finally:  # on Ctrl-C or an error: no new job starts, running ones end on their own
            pool.shutdown(wait=False, cancel_futures=True)
    wall = time.perf_counter() - t_start
    # device_put, not jnp.asarray: a transfer, where jnp.asarray would compile a program per field
    result = jax.tree_util.tree_map(lambda *a: jax.device_put(np.stack([np.asarray(x) for x in a])), *out)
    used_workers = min(workers, n_jobs)
    seconds, iterations = (np.array([b[i] for b in busy.values()]) for i in (0, 1))
    return BatchResult(
        result=result,
        loop_iterations=iterations,
        lanes=1,
        lane_utilisation=1.0,
        layout="cores",
        workers=used_workers,
        core_utilisation=float(np.sum(seconds) / max(used_workers * wall, 1e-12)),
        capacities=tuple(sorted(caps)),
    )
