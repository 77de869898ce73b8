"""The wide job queue: many lanes of one ``lax.while_loop``, for accelerators.

Each iteration of the loop is one adaptive-dynamic-relaxation step of every lane (a lane is
one simulation: a parameter sample with the noise of one seed). A lane whose relaxation has
converged takes its own next load step (:func:`jaxpd.solve.death.lane_transition`) in the same
iteration, so lanes never wait for each other between load steps, and a lane that finishes its
job writes it out and takes the next one. On a GPU the width pays; on XLA:CPU ``vmap`` makes
each lane-iteration dearer than the lean loop of :mod:`jaxpd.solve.death` (docs/speed.md), which is
why :func:`jaxpd.solve.driver.run_jobs` uses this layout only off the CPU unless asked.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from ..model.forces import force_density, residual
from ..model.params import Settings
from .adr import adr_step
from .death import job_consts, job_material, lane_init, results, take_transition
from .mechanics import cell_material, with_substrate
from .state import DONE, GROW, N_DIRECTIONS, Finished, JobConst, Jobs, Lane, no_frames, zero_tangent
from .termination import first_failure, relaxation_outcome

__all__ = ["run_queue_jit", "sharded_queue"]


def _select(mask, new, old):
    """Per-lane choice between two batched pytrees (``mask`` has the lane axis only)."""

    def pick(a, b):
        m = mask.reshape(mask.shape + (1,) * (a.ndim - mask.ndim))
        return jnp.where(m, a, b)

    return jax.tree_util.tree_map(pick, new, old)


def _on_lanes(mask, fn, state, picks: int):
    """Apply ``fn`` (batched over a leading lane axis) to at most ``picks`` lanes where ``mask``
    holds, gathered into a small batch and scattered back: rare per-lane events (a new load step,
    a new job) cost ``picks`` lanes, not all of them. Lanes left over wait for the next
    iteration. ``fn(sub_state, lane_index)`` must return the new sub-state."""
    width = mask.shape[0]
    if picks >= width:
        return _select(mask, fn(state, jnp.arange(width)), state)
    idx = jnp.nonzero(mask, size=picks, fill_value=width)[0]
    sub = jax.tree_util.tree_map(lambda a: a.at[idx].get(mode="clip"), state)
    new = fn(sub, idx)
    return jax.tree_util.tree_map(lambda a, b: a.at[idx].set(b, mode="drop"), state, new)


def _step_lanes(s: Lane, settings: Settings, capacity: int, picks: int) -> Lane:
    """One loop iteration for all lanes: force density, convergence test, an ADR step for the
    lanes still relaxing, and the next load step for (up to ``picks``) lanes that converged."""
    mat = jax.vmap(lambda c: job_material(c, settings))(s.const)
    cells = jax.vmap(cell_material)(mat, s.const, s.phase)  # mat itself without dying_stiffness
    L = jax.vmap(lambda y, b, m: force_density(y, b, m).L)(s.y, s.bonds, cells)
    L = jax.vmap(with_substrate)(L, s.y, s.y_ref, s.const, s.phase, s.alive, mat)  # L itself without adhesion
    res = jax.vmap(residual)(L, s.size, s.alive, mat, s.const.radius)
    active = s.phase != DONE
    end = relaxation_outcome(res, s.adr.it, settings)
    converged = active & end.converged
    failed = active & end.failed
    stepping = active & end.going_on
    y_new, adr_new = jax.vmap(adr_step)(s.y, L, s.adr, s.alive)
    s = s._replace(
        y=_select(stepping, y_new, s.y),
        adr=_select(stepping, adr_new, s.adr),
        iterations=s.iterations + stepping,
        lane_iterations=s.lane_iterations + stepping,
        residual=jnp.where(active, res, s.residual),
        phase=jnp.where(failed, DONE, s.phase).astype(jnp.int32),
        status=first_failure(s.status, end.status, failed),
    )
    move = jax.vmap(
        lambda lane: take_transition(lane, settings, capacity, resumable=False)
    )  # the host reruns overflows
    return jax.lax.cond(
        jnp.any(converged), lambda s: _on_lanes(converged, lambda sub, _: move(sub), s, picks), lambda s: s, s
    )


def _harvest(s: Lane, out: Finished) -> Finished:
    """Write the finished lanes of ``s`` (all of it: a small gathered batch) into ``out``."""
    job = jnp.where(s.phase == DONE, s.job, out.y.shape[0])
    return jax.tree_util.tree_map(lambda o, v: o.at[job].set(v, mode="drop"), out, Finished.of(s))


def _lane_starter(y0, settings: Settings, capacity: int):
    """``start(consts, job)``: lanes (batched) at the packing of each job, ``y0`` (N, D) shared by
    every job or (J, N, D) one per job, ready to relax their first load step."""
    packing = (lambda j: y0) if y0.ndim == 2 else (lambda j: y0[j])  # noqa: E731
    return lambda consts, job: jax.vmap(  # noqa: E731
        lambda c, j: lane_init(packing(j), c, j, settings, capacity)
    )(consts, job)


def _no_results(n_jobs: int, n: int, dim: int, settings: Settings, dtype) -> Finished:
    """The queue's output before any job has finished: zeros for ``n_jobs`` jobs of ``n`` cells."""
    batched = lambda tree: jax.tree_util.tree_map(lambda a: jnp.zeros((n_jobs,) + a.shape, a.dtype), tree)  # noqa: E731
    zeros = lambda *shape, dt=jnp.int32: jnp.zeros((n_jobs, *shape), dt)  # noqa: E731
    return Finished(
        y=zeros(n, dim, dt=dtype),
        y_ref=zeros(n, dim, dt=dtype),
        alive=zeros(n, dt=bool),
        size=zeros(n, dt=dtype),
        load_steps=zeros(),
        relaxations=zeros(),
        iterations=zeros(),
        lane_iterations=zeros(),
        residual=zeros(dt=dtype),
        status=zeros(),
        max_count=zeros(),
        frames=batched(no_frames(n, settings.frames, dtype, dim)),
        tangent=batched(zero_tangent(n, N_DIRECTIONS if settings.derivatives else 0, dtype, dim)),
        floppy_modes=zeros(),
        connectivity=zeros(dt=dtype),
        ref_connectivity=zeros(dt=dtype),
    )


def _refill(carry, start, consts: JobConst, n_jobs: int, width: int, picks: int):
    """Write out the lanes of ``carry = (lanes, out, next job)`` that finished (at most
    ``picks``) and give each the next job of ``consts`` (started by ``start``), in order; a lane
    left without a job is marked done with job index ``n_jobs``."""
    s, out, next_job = carry
    finished = (s.phase == DONE) & (s.job < n_jobs)
    rank = (jnp.cumsum(finished) - 1).astype(jnp.int32)
    count = jnp.minimum(jnp.sum(finished), picks)

    def renew(sub, lane_idx):
        r = rank.at[lane_idx].get(mode="clip")
        new_job = next_job + r
        has_job = new_job < n_jobs
        take = jnp.minimum(new_job, n_jobs - 1)
        fresh = start(jax.tree_util.tree_map(lambda a: a[take], consts), take)
        fresh = fresh._replace(
            job=jnp.where(has_job, new_job, n_jobs).astype(jnp.int32),
            phase=jnp.where(has_job, fresh.phase, DONE).astype(jnp.int32),
        )
        return _select(has_job, fresh, sub._replace(job=jnp.full_like(sub.job, n_jobs)))

    # harvest first (the gathered sub-batch of finished lanes), then renew those lanes
    idx = jnp.nonzero(finished, size=min(picks, width), fill_value=width)[0]
    sub = jax.tree_util.tree_map(lambda a: a.at[idx].get(mode="clip"), s)
    sub = sub._replace(phase=jnp.where(idx < width, sub.phase, GROW))  # padding slots write nothing
    out = _harvest(sub, out)
    s = _on_lanes(finished, renew, s, picks)
    return s, out, (next_job + count).astype(jnp.int32)


def _run_queue(jobs: Jobs, positions, settings: Settings, capacity: int, width: int, picks: int):
    """Run ``J`` jobs (``jobs``: params and material fields (J,), the noise's omega and dying
    (J, N)) on ``width`` worker lanes of one while loop, from the packing ``positions`` (N, D),
    or each job from its own (J, N, D). A lane that finishes its job writes it out and takes the
    next job in the same iteration; jobs are taken in order. Returns ``(Result (J, ...), loop
    iterations)``."""
    dtype = jnp.dtype(settings.dtype)
    y0 = jnp.asarray(positions, dtype)
    n_jobs = jobs.noise.omega.shape[0]
    consts = job_consts(jobs, dtype)
    start = _lane_starter(y0, settings, capacity)
    lanes = start(jax.tree_util.tree_map(lambda a: a[:width], consts), jnp.arange(width))
    out = _no_results(n_jobs, *y0.shape[-2:], settings, dtype)
    refill = functools.partial(_refill, start=start, consts=consts, n_jobs=n_jobs, width=width, picks=picks)

    def cond(carry):
        s, _, _, _ = carry
        return jnp.any(s.job < n_jobs)

    def body(carry):
        s, out, next_job, loops = carry
        s = _step_lanes(s, settings, capacity, picks)
        finished = (s.phase == DONE) & (s.job < n_jobs)
        s, out, next_job = jax.lax.cond(jnp.any(finished), refill, lambda c: c, (s, out, next_job))
        return s, out, next_job, loops + 1

    carry = (lanes, out, jnp.asarray(width, jnp.int32), jnp.zeros((), jnp.int32))
    _, out, _, loops = jax.lax.while_loop(cond, body, carry)
    return results(out, consts, settings), loops


run_queue_jit = jax.jit(_run_queue, static_argnames=("settings", "capacity", "width", "picks"))


@functools.lru_cache(maxsize=None)
def sharded_queue(
    settings: Settings, capacity: int, width: int, picks: int, devices: tuple, per_job_positions: bool = False
):
    """``_run_queue`` on every device at once, each over its own share of the jobs (no
    communication: each device runs its own while loop until its queue is empty). The packing
    is replicated, or with ``per_job_positions`` shared out with the jobs."""
    mesh = jax.sharding.Mesh(np.asarray(devices), ("jobs",))
    spec = jax.sharding.PartitionSpec("jobs")

    def local(jobs, positions):
        result, loops = _run_queue(jobs, positions, settings, capacity, width, picks)
        return result, loops[None]

    packing = spec if per_job_positions else jax.sharding.PartitionSpec()
    run = jax.shard_map(local, mesh=mesh, in_specs=(spec, packing), out_specs=(spec, spec), check_vma=False)
    return jax.jit(run)
