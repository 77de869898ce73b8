"""The host driver: one simulation (:func:`simulate`) or a flat list of them (:func:`run_jobs`),
validated at the boundary and run where the hardware is.

Two layouts run the same physics (:mod:`jaxpd.solve.death`); :mod:`jaxpd.solve.layout` checks
a run's arguments and picks its layout and neighbour slots, :mod:`jaxpd.solve.cores` runs the
first, :mod:`jaxpd.solve.wide_queue` the loop of the second. Jobs travel as their pytrees
(:class:`jaxpd.solve.state.Jobs`: params, noise, material), never as tuples of numbers.

``"cores"`` (the default on a CPU): every job runs the lean loop of :func:`jaxpd.solve.death.advance`
    alone, one lane wide, and a pool of host threads, one per CPU core, takes the jobs longest
    first. XLA:CPU runs a compiled call on the calling thread and releases the GIL meanwhile,
    so the threads run on every core in one process, with no device flags and no compile per
    process; a job's numbers do not depend on the pool (each job is the same computation
    whichever thread runs it). On a CPU ``vmap`` makes each lane-iteration dearer, not
    cheaper, so width is not used there.
``"queue"`` (the default on an accelerator): one wide while loop of :mod:`jaxpd.solve.wide_queue` per
    device, whose lanes take new jobs as they finish.

Neighbour slots are sized to the scene: a job starts with the most partners any cell has in
the packing (at the largest horizon and initial size of the jobs) plus a margin, rounded up to
a multiple of 4 (:func:`start_capacity`); in the ``"cores"`` layout a job whose horizon
outgrows its slots stops before that load step and continues with more
(:func:`grown_capacity`), so no work is lost and nothing is truncated; in the ``"queue"``
layout it is rerun with more slots. A fixed ``Settings.capacity`` is never changed: overflow
then ends the job with ``Status.NEIGHBOUR_OVERFLOW``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ..model.params import MaterialParams, Params, Settings, shrink_steps
from ..model.scene import Noise
from ..model.status import Status
from .compiled import bound_compiled
from .cores import lean_lane, one_result, run_cores
from .layout import (
    LAYOUTS,
    check_run,
    choose_layout,
    default_lanes,
    default_layout,
    default_workers,
    grown_capacity,
    is_concrete,
    most_within,
    prepare_scene,
    start_capacity,
)
from .state import DEATH, DONE, FINAL, GROW, BatchResult, Frames, Jobs, Result
from .wide_queue import run_queue_jit, sharded_queue

__all__ = [
    "Result",
    "Frames",
    "BatchResult",
    "simulate",
    "run_jobs",
    "prepare_scene",
    "start_capacity",
    "most_within",
    "grown_capacity",
    "default_layout",
    "choose_layout",
    "default_workers",
    "LAYOUTS",
    "GROW",
    "DEATH",
    "FINAL",
    "DONE",
]


def run_jobs(
    params: Params,
    noise: Noise,
    settings: Settings = Settings(),
    positions=None,
    *,
    material: MaterialParams | None = None,
    lanes: int | None = None,
    devices=None,
    layout: str | None = None,
    workers: int | None = None,
) -> BatchResult:
    """Run a flat list of ``J`` simulations (``params`` fields of shape (J,), ``noise`` (J, N)).

    ``material``: the jobs' ``E``, ``nu``, ``s_max`` (a :class:`~jaxpd.model.params.MaterialParams`
    of numbers or arrays (J,)); ``None`` fields (and ``material=None``) take the value of
    ``settings.material``. They are traced job constants: jobs of any material share one compile.

    ``layout``: ``"cores"`` (lean loop per job on ``workers`` host threads, default one per
    core) or ``"queue"`` (one wide while loop of ``lanes`` worker lanes per device over
    ``devices``, default all local devices, split with ``jax.sharding``); default
    :func:`default_layout`, or ``"queue"`` when ``lanes`` is given. Jobs are started longest first (by their load steps,
    ``log α / log(1 + g_inc)``) to keep the tail short. Under an outer transformation (jit,
    vmap) the queue runs, with the fixed capacity of :func:`prepare_scene`, and the statistics
    are traced arrays.

    Returns a :class:`BatchResult` (``result`` with leading axis J, in the order given).

    Before a concrete run, the process's compiled programs are dropped when its memory maps are
    past the bound of :mod:`jaxpd.solve.compiled`, so a process that meets many scene shapes
    does not run out of them."""
    positions, capacity = prepare_scene(noise, settings, positions)
    n_jobs = int(np.shape(noise.omega)[0])
    given = Jobs(Params(*params), noise.of_job(), MaterialParams(*(material or ())).filled(settings.material))
    concrete = is_concrete((given, noise))
    if concrete:
        bound_compiled()
    # concrete jobs are checked and run from host arrays: jnp here would compile a program per shape
    jobs = _per_job(given, n_jobs, np if concrete else jnp)
    layout = check_run(jobs, settings, layout, lanes, workers, concrete)
    order = np.arange(n_jobs)
    if concrete and n_jobs > 1:
        order = np.argsort(-shrink_steps(jobs.params.alpha, settings.g_inc), kind="stable")
    if concrete and layout == "cores":
        as_float = lambda tree: type(tree)(*(np.asarray(v, np.float64) for v in tree))  # noqa: E731
        jobs = Jobs(
            as_float(jobs.params),
            noise.of_job(np.asarray(noise.omega, np.float64), np.asarray(noise.dying, bool)),
            as_float(jobs.material),
        )
        start = start_capacity(positions, jobs.params, settings, noise.radius)
        workers = int(workers or default_workers())
        return run_cores(jobs, positions, settings, start, settings.capacity is None, order, workers)
    jobs = _per_job(given, n_jobs, jnp)  # the queue takes JAX arrays, as it always has
    return _run_queue_layout(jobs, positions, settings, capacity, concrete, order, lanes, devices)


def _per_job(jobs: Jobs, n_jobs: int, xp) -> Jobs:
    """``jobs`` with every parameter and material field broadcast to ``(n_jobs,)`` by ``xp``
    (``np`` for concrete jobs, ``jnp`` for the queue and traced ones); the noise as given."""
    per_job = lambda tree: type(tree)(*(xp.broadcast_to(xp.asarray(v), (n_jobs,)) for v in tree))  # noqa: E731
    return Jobs(per_job(jobs.params), jobs.noise, per_job(jobs.material))


def _run_queue_layout(jobs: Jobs, positions, settings, capacity, concrete, order, lanes, devices) -> BatchResult:
    """Every job on the wide queue: one while loop of ``lanes`` lanes per device of ``devices``,
    the jobs dealt out in ``order``; overflowing jobs rerun with more slots."""
    n_jobs = int(np.shape(jobs.noise.omega)[0])
    if concrete and settings.capacity is None:
        params = Params(*(np.asarray(v, float) for v in jobs.params))
        capacity = start_capacity(positions, params, settings, jobs.noise.radius)
    devices = tuple(jax.local_devices() if devices is None else devices) if concrete else (None,)
    n_dev = max(1, min(len(devices), n_jobs))
    per_device = -(-n_jobs // n_dev)
    width = min(int(lanes) if lanes else default_lanes(per_device), per_device)
    picks = max(1, width // 8)
    if n_jobs <= width:
        order = np.arange(n_jobs)
    if n_dev > 1:
        # deal the sorted jobs round-robin so every device gets long and short ones; pad with
        # copies of the cheapest job (their results are dropped)
        padded = np.concatenate([order, np.full(n_dev * per_device - n_jobs, order[-1])])
        order = padded.reshape(per_device, n_dev).T.reshape(-1)
    jobs = _take(jobs, order)
    if positions.ndim == 3:
        positions = jnp.asarray(positions)[order]
    if n_dev > 1:
        run = sharded_queue(settings, capacity, width, picks, devices[:n_dev], positions.ndim == 3)
        result, loops = run(jobs, jnp.asarray(positions))
    else:
        result, loops = run_queue_jit(jobs, positions, settings, capacity, width, picks)
        loops = loops[None]
    executed = width * jnp.sum(loops)
    caps = (capacity,)
    if settings.capacity is None and concrete:
        result, loops, executed, caps = _retry_overflow(
            result, loops, executed, jobs, positions, settings, capacity, width
        )
    if n_dev > 1 or n_jobs > width:
        first = np.zeros(n_jobs, dtype=np.int64)
        first[order[::-1]] = np.arange(len(order))[::-1]  # first slot of each job (padding repeats)
        result = jax.tree_util.tree_map(lambda a: a[first], result)
    useful = jnp.sum(result.lane_iterations)
    utilisation = useful / jnp.maximum(executed, 1)
    if concrete:
        loops, utilisation = np.asarray(loops), float(utilisation)
    return BatchResult(
        result=result,
        loop_iterations=loops,
        lanes=width,
        lane_utilisation=utilisation,
        layout="queue",
        workers=1,
        capacities=caps,
    )


def _take(jobs: Jobs, index) -> Jobs:
    """The jobs ``index``, every array of ``jobs`` indexed (as JAX arrays)."""
    return jax.tree_util.tree_map(lambda v: jnp.asarray(v)[index], jobs)


def _retry_overflow(result, loops, executed, jobs: Jobs, positions, settings, capacity, width):
    """Rerun the jobs of the queue that overflowed with more slots (outside jit), so a crowded
    scene costs a recompile instead of a failed simulation."""
    n = positions.shape[-2]
    caps = [capacity]
    while capacity < n - 1:
        over = np.flatnonzero(np.asarray(result.status) == Status.NEIGHBOUR_OVERFLOW)
        if over.size == 0:
            break
        capacity = grown_capacity(capacity, int(np.max(np.asarray(result.max_neighbours)[over])), n)
        caps.append(capacity)
        w = min(width, over.size)
        packing = positions if positions.ndim == 2 else jnp.asarray(positions)[over]
        again, more = run_queue_jit(_take(jobs, over), packing, settings, capacity, w, max(1, w // 8))
        result = jax.tree_util.tree_map(lambda a, b: a.at[over].set(b), result, again)
        loops = jnp.concatenate([loops, more[None]])
        executed = executed + w * more
    return result, loops, executed, tuple(caps)


def simulate(
    params: Params,
    noise: Noise,
    settings: Settings = Settings(),
    positions=None,
    material: MaterialParams | None = None,
) -> Result:
    """One simulation of the paper's model: ``(params, noise, settings) -> Result``.

    ``params`` a :class:`~jaxpd.model.params.Params` (δ, α, β; floats or traced scalars), ``noise``
    the seed's :class:`~jaxpd.model.scene.Noise`, ``settings`` static :class:`~jaxpd.model.params.Settings`;
    ``positions`` (N, 2) or (N, 3) in μm replaces the lattice of ``settings`` (the hexagonal
    lattice of ``rings``, or for ``packing="fcc"`` the face-centred-cubic ball of ``shells``);
    ``material`` the job's ``E``, ``nu``, ``s_max`` (:class:`~jaxpd.model.params.MaterialParams`,
    floats or traced scalars; ``None`` fields from ``settings.material``).
    Compatible with ``jax.jit`` (settings static) and ``jax.vmap`` (over params and noise);
    concrete inputs are validated here, before anything is compiled, and run on the lean loop
    in the calling thread."""
    params = Params(*params)
    material = MaterialParams(*(material or ())).filled(settings.material)
    concrete = is_concrete((params, noise, material))
    xp = np if concrete else jnp  # host arrays for a concrete run: jnp would compile a program per field
    one = lambda tree: type(tree)(*(xp.asarray(v)[None] for v in tree))  # noqa: E731  (a job axis of 1)
    own = None if noise.positions is None else xp.asarray(noise.positions)[None]
    batch_noise = jax.tree_util.tree_map(lambda v: xp.asarray(v)[None], noise.of_job())._replace(positions=own)
    if concrete:
        batch = run_jobs(
            one(params), batch_noise, settings, positions, material=one(material), layout="cores", workers=1
        )
        return jax.tree_util.tree_map(lambda a: jax.device_put(np.asarray(a)[0]), batch.result)
    positions, capacity = prepare_scene(batch_noise, settings, positions)
    job = jax.tree_util.tree_map(jnp.asarray, Jobs(params, noise.of_job(), material))
    lane = lean_lane(positions if own is None else positions[0], job, settings, capacity, False)
    return one_result(lane, settings)
