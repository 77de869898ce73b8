"""The host driver: one simulation (:func:`simulate`) or a flat list of them (:func:`run_jobs`),
validated at the boundary and run where the hardware is.

Two layouts run the same physics (:mod:`jaxpd.solve.death`):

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

import concurrent.futures
import functools
import os
import threading
import time

import jax
import jax.numpy as jnp
import numpy as np

from ..checks import ParameterError, is_integer
from ..model.neighbours import default_capacity, horizon
from ..model.packing import OWN_PACKINGS
from ..model.params import MaterialParams, Params, Settings, shrink_steps, validate_material, validate_params
from ..model.scene import Noise, check_scene, shared_positions
from ..model.status import Status
from .death import advance, job_consts, lane_init, results
from .state import DEATH, DONE, FINAL, GROW, BatchResult, Finished, Frames, Lane, Result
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

LAYOUTS = ("cores", "queue")
CAPACITY_MARGIN = 2  # slots beyond the partners measured, before rounding up to a multiple of 4


def _round_up4(k: int) -> int:
    return int(-(-int(k) // 4) * 4)


def start_capacity(positions, params: Params, settings: Settings) -> int:
    """Slots a job starts with: the most horizon partners (Eqs. 1–3) of any cell of the packing
    (of any packing, for per-job positions (J, N, D)) with every cell at the largest initial
    size ``(1 + max β)^(1/3)`` and the largest δ of the jobs, plus :data:`CAPACITY_MARGIN`,
    rounded up to a multiple of 4 (at most ``N − 1``). A fixed ``Settings.capacity`` wins."""
    y = np.asarray(positions, float)
    n = y.shape[-2]
    if settings.capacity is not None:
        return int(settings.capacity)
    delta = float(np.max(np.asarray(params.delta, float)))
    size = float(np.cbrt(1.0 + np.max(np.asarray(params.beta, float))))
    reach = float(horizon(size, delta, settings.material.r0))
    dim = y.shape[-1]
    packings = np.unique(y.reshape(-1, n * dim), axis=0).reshape(-1, n, dim) if y.ndim == 3 else y[None]
    most = max(most_within(p, reach) for p in packings)
    return int(max(1, min(n - 1, _round_up4(most + CAPACITY_MARGIN))))


def most_within(y, reach: float) -> int:
    """The most other points any point of ``y`` has closer than ``reach``: dense for small
    scenes, a k-d tree (scipy, which SALib brings) from 2,048 points on, O(N log N)."""
    if len(y) <= 2048:
        d = y[:, None, :] - y[None, :, :]
        return int(np.max(np.sum(np.sum(d * d, axis=-1) < reach * reach, axis=1))) - 1
    from scipy.spatial import cKDTree

    counts = cKDTree(y).query_ball_point(y, np.nextafter(reach, 0.0), return_length=True)
    return int(np.max(counts)) - 1


def grown_capacity(capacity: int, partners: int, n_cells: int) -> int:
    """Slots for a job whose horizon needed ``partners``: that plus :data:`CAPACITY_MARGIN`,
    rounded up to a multiple of 4, more than ``capacity``, at most ``N − 1``."""
    return int(min(n_cells - 1, max(capacity + 1, _round_up4(partners + CAPACITY_MARGIN))))


def prepare_scene(noise: Noise, settings: Settings, positions=None):
    """Validate the scene at the boundary; return ``(positions, capacity)`` where ``positions``
    is (N, D), or (B, N, D) when the noise carries every job's own packing (D = 2 or 3), and ``capacity``
    is ``Settings.capacity`` or, when that is ``None``, the fixed capacity of traced calls
    (:func:`jaxpd.model.neighbours.default_capacity`).

    ``noise`` fields have shape (B, N) (positions (B, N, D)); concrete ones are checked lane by
    lane."""
    settings.validate()
    if noise.positions is not None:
        if positions is not None:
            raise ParameterError(
                "positions are given twice, as positions and as the noise's own packing "
                "(Noise.positions); give one of them"
            )
        positions = noise.positions
    elif positions is None:
        if settings.packing in OWN_PACKINGS:
            raise ParameterError(
                f"packing={settings.packing!r} gives every seed its own positions, drawn with its "
                "noise: use draw_noise(..., packing=...) or noises_for_seeds(..., packing=...)"
            )
        positions = shared_positions(settings)
    concrete = _is_concrete((noise, positions))
    positions = np.asarray(positions, dtype=np.float64) if concrete else jnp.asarray(positions)
    n = positions.shape[-2] if positions.ndim in (2, 3) else -1
    for name in ("omega", "dying"):
        shape = np.shape(getattr(noise, name))
        if len(shape) != 2 or shape[1] != n:
            lattice = f"shells={settings.shells}" if settings.packing == "fcc" else f"rings={settings.rings}"
            where = f"the lattice of {lattice}" if n > 0 else "the positions"
            raise ParameterError(f"noise {name} is for {shape[-1] if shape else 0} cells but {where} has {n}")
    if concrete:
        positions, _ = check_scene(positions, noise)
    capacity = settings.capacity or default_capacity(n)
    return positions, capacity


def _is_concrete(tree) -> bool:
    return not any(isinstance(x, jax.core.Tracer) for x in jax.tree_util.tree_leaves(tree))


def default_layout() -> str:
    """``"cores"`` on a CPU, ``"queue"`` on an accelerator (module docstring)."""
    return "cores" if jax.default_backend() == "cpu" else "queue"


def choose_layout(layout: str | None, lanes) -> str:
    """The layout asked for, else ``"queue"`` when ``lanes`` is given, else :func:`default_layout`."""
    return layout or ("queue" if lanes is not None else default_layout())


def default_workers() -> int:
    """Host threads of the ``"cores"`` layout: the CPU cores this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not on Linux
        return max(1, os.cpu_count() or 1)


def default_lanes(n_jobs: int) -> int:
    """Worker lanes of one queue loop: 16 on a CPU, 1024 on an accelerator."""
    wide = jax.default_backend() != "cpu"
    return int(min(n_jobs, 1024 if wide else 16))


# --------------------------------------------------------------------------- the "cores" layout


def _lean_lane(
    y0, delta, alpha, beta, omega, dying, E, nu, s_max, settings: Settings, capacity: int, resumable: bool
) -> Lane:
    """One job from the packing to its end (or to a horizon that outgrows ``capacity``)."""
    dtype = jnp.dtype(settings.dtype)
    one = lambda *v: tuple(jnp.reshape(x, (1,)) for x in v)  # noqa: E731
    const = job_consts(
        Params(*one(delta, alpha, beta)), omega[None], dying[None], dtype, MaterialParams(*one(E, nu, s_max))
    )
    const = jax.tree_util.tree_map(lambda a: a[0], const)
    return advance(lane_init(jnp.asarray(y0, dtype), const, 0, settings, capacity), settings, capacity, resumable)


def _one_result(lane: Lane, settings: Settings) -> Result:
    done = jax.tree_util.tree_map(lambda a: a[None], Finished.of(lane))
    return jax.tree_util.tree_map(lambda a: a[0], results(done, lane.const.g0[None], settings))


@functools.partial(jax.jit, static_argnames=("settings", "capacity", "resumable"))
def _start(y0, delta, alpha, beta, omega, dying, E, nu, s_max, settings: Settings, capacity: int, resumable: bool):
    lane = _lean_lane(y0, delta, alpha, beta, omega, dying, E, nu, s_max, settings, capacity, resumable)
    return lane, _one_result(lane, settings)


@functools.partial(jax.jit, static_argnames=("settings", "capacity"))
def _resume(lane: Lane, settings: Settings, capacity: int):
    """Continue a lane stopped before a transition that needed more slots, with ``capacity``."""
    pad = capacity - lane.bonds.idx.shape[1]
    widen = lambda a: jnp.pad(a, ((0, 0), (0, pad)))  # noqa: E731  (rebuilt by the transition)
    lane = lane._replace(
        bonds=jax.tree_util.tree_map(widen, lane.bonds), status=jnp.asarray(Status.CONVERGED, jnp.int32)
    )
    lane = advance(lane, settings, capacity, True)
    return lane, _one_result(lane, settings)


def _run_job(job: tuple, settings: Settings, capacity: int, resumable: bool):
    """One job ``(y0, δ, α, β, ω, dying, E, ν, s_max)`` in the calling thread: ``(Result, capacities used)``."""
    y0 = job[0]
    lane, result = _start(*job, settings=settings, capacity=capacity, resumable=resumable)
    used = [capacity]
    n = y0.shape[0]
    while resumable and int(lane.status) == Status.NEIGHBOUR_OVERFLOW and int(lane.phase) != DONE:
        capacity = grown_capacity(capacity, int(lane.max_count), n)
        used.append(capacity)
        lane, result = _resume(lane, settings=settings, capacity=capacity)
    return result, used


def _run_cores(
    params: Params,
    noise: Noise,
    positions,
    settings: Settings,
    capacity: int,
    resumable: bool,
    order,
    workers: int,
    material: MaterialParams,
):
    """Every job on the lean loop, ``workers`` host threads taking them in ``order``."""
    y0 = np.asarray(positions)
    jobs = [
        (
            y0 if y0.ndim == 2 else y0[j],
            *(np.float64(v[j]) for v in params),
            np.asarray(noise.omega[j], np.float64),
            np.asarray(noise.dying[j], bool),
            *(np.float64(v[j]) for v in material),
        )
        for j in range(len(params.delta))
    ]
    out: list = [None] * len(jobs)
    busy: dict = {}  # per thread: [seconds, relaxation iterations]
    caps: set = set()

    def work(j):
        t0 = time.perf_counter()
        out[j], used = _run_job(jobs[j], settings, capacity, resumable)
        mine = busy.setdefault(threading.get_ident(), [0.0, 0])
        mine[0] += time.perf_counter() - t0
        mine[1] += int(out[j].lane_iterations)
        caps.update(used)

    t_start = time.perf_counter()
    if workers == 1 or len(jobs) == 1:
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
    result = jax.tree_util.tree_map(lambda *a: jnp.asarray(np.stack([np.asarray(x) for x in a])), *out)
    used_workers = min(workers, len(jobs))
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


# --------------------------------------------------------------------------- the host entry points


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

    Returns a :class:`BatchResult` (``result`` with leading axis J, in the order given)."""
    positions, capacity = prepare_scene(noise, settings, positions)
    params = Params(*(jnp.broadcast_to(jnp.asarray(v), np.shape(noise.omega)[:1]) for v in params))
    material = MaterialParams(
        *(
            jnp.broadcast_to(jnp.asarray(v), np.shape(noise.omega)[:1])
            for v in MaterialParams(*(material or ())).filled(settings.material)
        )
    )
    n_jobs = int(np.shape(noise.omega)[0])
    concrete = _is_concrete((params, noise, material))
    if layout is not None and layout not in LAYOUTS:
        raise ParameterError(f"layout must be one of {', '.join(LAYOUTS)}, got {layout!r}")
    for name, value in (("lanes", lanes), ("workers", workers)):
        if value is not None and (not is_integer(value) or value < 1):
            raise ParameterError(f"{name} must be an integer >= 1, got {value!r}")
    if concrete:
        validate_params(params)
        validate_material(material)
        if settings.removal_window and np.any(np.asarray(params.alpha) - settings.removal_window / 2 <= 0):
            raise ParameterError(
                f"removal_window={settings.removal_window} must be below 2 alpha "
                "(dying cells shrink to alpha - w/2 > 0)"
            )
    layout = choose_layout(layout, lanes)
    if layout == "cores" and lanes is not None:
        raise ParameterError(
            "lanes sets the width of the queue layout; the cores layout runs one lane per job "
            "(use workers to set its threads)"
        )
    order = np.arange(n_jobs)
    if concrete and n_jobs > 1:
        cost = shrink_steps(params.alpha, settings.g_inc)
        order = np.argsort(-cost, kind="stable")
    if concrete and layout == "cores":
        params_np = Params(*(np.asarray(v, np.float64) for v in params))
        noise_np = Noise(np.asarray(noise.omega, np.float64), np.asarray(noise.dying, bool))
        start = start_capacity(positions, params_np, settings)
        return _run_cores(
            params_np,
            noise_np,
            positions,
            settings,
            start,
            settings.capacity is None,
            order,
            int(workers or default_workers()),
            MaterialParams(*(np.asarray(v, np.float64) for v in material)),
        )
    return _run_queue_layout(params, noise, positions, settings, capacity, concrete, order, lanes, devices, material)


def _run_queue_layout(params, noise, positions, settings, capacity, concrete, order, lanes, devices, material):
    n_jobs = int(np.shape(noise.omega)[0])
    if concrete and settings.capacity is None:
        capacity = start_capacity(positions, Params(*(np.asarray(v, float) for v in params)), settings)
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
    take = lambda a: jnp.asarray(a)[order]  # noqa: E731
    params_o = Params(*(take(v) for v in params))
    material_o = MaterialParams(*(take(v) for v in material))
    noise_o = Noise(take(noise.omega), take(noise.dying))
    if positions.ndim == 3:
        positions = take(positions)
    if n_dev > 1:
        run = sharded_queue(settings, capacity, width, picks, devices[:n_dev], positions.ndim == 3)
        result, loops = run(params_o, noise_o.omega, noise_o.dying, jnp.asarray(positions), material_o)
    else:
        result, loops = run_queue_jit(
            params_o, noise_o.omega, noise_o.dying, positions, settings, capacity, width, picks, material_o
        )
        loops = loops[None]
    executed = width * jnp.sum(loops)
    caps = (capacity,)
    if settings.capacity is None and concrete:
        result, loops, executed, caps = _retry_overflow(
            result, loops, executed, params_o, noise_o, positions, settings, capacity, width, material_o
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


def _retry_overflow(result, loops, executed, params, noise, positions, settings, capacity, width, material):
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
        sub = Params(*(jnp.asarray(v)[over] for v in params))
        w = min(width, over.size)
        again, more = run_queue_jit(
            sub,
            jnp.asarray(noise.omega)[over],
            jnp.asarray(noise.dying)[over],
            positions if positions.ndim == 2 else jnp.asarray(positions)[over],
            settings,
            capacity,
            w,
            max(1, w // 8),
            MaterialParams(*(jnp.asarray(v)[over] for v in material)),
        )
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
    own = None if noise.positions is None else jnp.asarray(noise.positions)[None]
    batch_noise = Noise(jnp.asarray(noise.omega)[None], jnp.asarray(noise.dying)[None], own)
    if _is_concrete((params, noise, material)):
        batch = run_jobs(
            Params(*(jnp.asarray(v)[None] for v in params)),
            batch_noise,
            settings,
            positions,
            material=MaterialParams(*(jnp.asarray(v)[None] for v in material)),
            layout="cores",
            workers=1,
        )
        return jax.tree_util.tree_map(lambda a: a[0], batch.result)
    positions, capacity = prepare_scene(batch_noise, settings, positions)
    lane = _lean_lane(
        positions if own is None else positions[0],
        *(jnp.asarray(v) for v in params),
        jnp.asarray(noise.omega),
        jnp.asarray(noise.dying),
        *(jnp.asarray(v) for v in material),
        settings,
        capacity,
        False,
    )
    return _one_result(lane, settings)
