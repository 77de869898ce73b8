"""The death process (paper Section 2.1, Appendix A; DESIGN.md §1–2) as one ``lax.while_loop``.

Each iteration of the loop is one adaptive-dynamic-relaxation step of every lane (a lane is
one simulation: a parameter sample with the noise of one seed). A lane whose relaxation has
converged takes its own next load step in the same iteration, so lanes never wait for each
other between load steps. A lane walks through four phases:

``GROW``   initial growth of Eq. (8) in ``growth_steps`` equal increments, each relaxed; the
           relaxed state is the reference ``Y0`` of Eq. (11);
``DEATH``  load steps: (i) measure the horizon, (ii) shrink every alive dying cell,
           ``1 + g ← max((1 + g)(1 + g_inc), α)`` (Eq. 6), (iii) relax, (iv) remove every dying
           cell with ``1 + g ≤ α`` (Eq. 7 at exactly ``r = α r0``);
``FINAL``  after the last removal: measure the horizon once more and relax;
``DONE``.

The horizon is always measured in the relaxed configuration with the sizes *before* the next
increment, then frozen while relaxing (DESIGN.md §1).
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .deformation import population_growth
from .forces import Bonds, bonds, force_density, residual, stiffness_bound
from .neighbours import Neighbours, default_capacity, measure_horizon
from .params import ParameterError, Params, Settings, validate_params
from .relax import ADRState, adr_init, adr_step
from .relaxation import bond_weights, fade, removal_floor
from .scene import Noise, check_scene, hex_lattice, n_cells_for_rings
from .status import Status

__all__ = ["Result", "Frames", "BatchResult", "simulate", "run_jobs", "prepare_scene", "GROW", "DEATH", "FINAL", "DONE"]

GROW, DEATH, FINAL, DONE = 0, 1, 2, 3


class Result(NamedTuple):
    """Outcome of one simulation (or, batched, of many, with leading axes).

    ``g`` population growth (Eq. 12; NaN unless ``status == Status.CONVERGED``), ``F`` and
    ``J``; ``positions`` final and ``reference_positions`` (``Y0``, after initial growth);
    ``alive`` survivors; ``size`` final ``1 + g`` of each cell; ``initial_size`` ``1 + g0``;
    ``load_steps`` death load steps taken; ``relaxations`` relaxations solved (growth, death,
    final); ``dr_iterations`` relaxation iterations in all; ``residual`` the last residual
    reached; ``status`` a :class:`~jaxpd.status.Status` code; ``max_neighbours`` the most
    horizon partners any cell had (compare with the capacity); ``lane_iterations`` loop
    iterations in which this simulation did work (for utilisation); ``frames`` the recorded
    states (``Settings.frames``); ``dg`` ``(∂g/∂δ, ∂g/∂α, ∂g/∂β)`` and ``floppy_modes`` the zero
    modes of the final equilibrium beyond rigid motions (``Settings.derivatives``; else NaN and
    −1): where it is > 0 the equilibrium is not isolated and ``dg`` is the minimum-norm
    implicit derivative, not the derivative of the solver's path."""

    g: jax.Array
    F: jax.Array
    J: jax.Array
    positions: jax.Array
    reference_positions: jax.Array
    alive: jax.Array
    size: jax.Array
    initial_size: jax.Array
    load_steps: jax.Array
    relaxations: jax.Array
    dr_iterations: jax.Array
    residual: jax.Array
    status: jax.Array
    max_neighbours: jax.Array
    lane_iterations: jax.Array
    frames: Frames
    dg: jax.Array
    floppy_modes: jax.Array


class Frames(NamedTuple):
    """Recorded relaxed states (``Settings.frames``): ``y`` (F, N, 2), ``size`` (F, N),
    ``alive`` (F, N) and the death ``load_step`` of each frame (−1 for an unused slot; the
    reference state after growth is step 0, the last slot is the end of the run)."""

    y: jax.Array
    size: jax.Array
    alive: jax.Array
    load_step: jax.Array


def _no_frames(n, count, dtype) -> Frames:
    return Frames(y=jnp.zeros((count, n, 2), dtype), size=jnp.zeros((count, n), dtype),
                  alive=jnp.zeros((count, n), bool), load_step=jnp.full((count,), -1, jnp.int32))


class BatchResult(NamedTuple):
    """What a batch returns: ``result`` (leading job axes), ``loop_iterations`` of each while
    loop that ran (one per device, plus any rerun for overflow), ``lanes`` worker lanes per
    device, and ``lane_utilisation`` = useful lane-iterations / executed lane-iterations."""

    result: Result
    loop_iterations: np.ndarray
    lanes: int
    lane_utilisation: float


class _Const(NamedTuple):
    g0: jax.Array  # (N,) initial growth of Eq. (8)
    dg0_dbeta: jax.Array  # (N,) its derivative with respect to β
    dying: jax.Array  # (N,) bool
    delta: jax.Array
    alpha: jax.Array


class _Tangent(NamedTuple):
    """Forward derivatives along the ``P`` directions δ, α, β (``P = 0`` unless
    ``Settings.derivatives``): of the sizes of the running relaxation, of the sizes and positions
    at its horizon measurement, of the reference and of the last equilibrium."""

    size: jax.Array  # (P, N)
    size_meas: jax.Array  # (P, N)
    y_meas: jax.Array  # (P, N, 2)
    y_ref: jax.Array  # (P, N, 2)
    y: jax.Array  # (P, N, 2)


N_DIRECTIONS = 3  # δ, α, β


class _Lane(NamedTuple):
    """A worker lane: the state of the simulation it is running (job ``job``; ``job == J``
    when the lane has nothing left to do)."""

    const: _Const
    job: jax.Array
    y: jax.Array
    size: jax.Array
    alive: jax.Array
    bonds: Bonds
    adr: ADRState
    y_ref: jax.Array
    phase: jax.Array
    grow_k: jax.Array
    load_steps: jax.Array
    relaxations: jax.Array
    iterations: jax.Array
    lane_iterations: jax.Array
    residual: jax.Array
    status: jax.Array
    max_count: jax.Array
    frames: Frames
    n_frames: jax.Array
    size_meas: jax.Array
    tangent: _Tangent
    floppy_modes: jax.Array


def initial_growth(omega, beta):
    """Eq. (8): ``g0 = (ω β + 1)^(1/3) − 1`` with ``ω ~ U(0, 1)``."""
    return jnp.cbrt(omega * beta + 1.0) - 1.0


def _begin_relaxation(y, size, size_measured, alive, nbrs: Neighbours, const: _Const,
                      settings: Settings) -> tuple[Bonds, ADRState]:
    """Freeze the bonds of the next relaxation (with the weights of the differentiable
    relaxation, all 1 in the paper's model) and set its fictitious density."""
    phi = fade(size, const.dying, const.alpha, settings.removal_window)
    w_own, w_dual = bond_weights(y, size_measured, nbrs, phi, const.delta, settings.material.r0,
                                 settings.horizon_edge)
    b = bonds(size, alive, nbrs, settings.material, w_own, w_dual)
    info = force_density(y, b, settings.material)
    return b, adr_init(y, 0.25 * settings.density_margin * stiffness_bound(y, info, b, settings.material))


def _lane_init(y0, const: _Const, job, settings: Settings, capacity: int) -> _Lane:
    n = y0.shape[0]
    dtype = y0.dtype
    size = jnp.ones(n, dtype)
    alive = jnp.ones(n, bool)
    nbrs = measure_horizon(y0, size, alive, const.delta, settings.material.r0, capacity)
    i0 = jnp.zeros((), jnp.int32)
    b, adr = _begin_relaxation(y0, size, size, alive, nbrs, const, settings)
    return _Lane(
        const=const, job=jnp.asarray(job, jnp.int32),
        y=y0, size=size, alive=alive, bonds=b, adr=adr, y_ref=y0,
        phase=jnp.where(nbrs.overflow, DONE, GROW).astype(jnp.int32), grow_k=i0, load_steps=i0,
        relaxations=i0 + 1, iterations=i0, lane_iterations=i0, residual=jnp.asarray(jnp.inf, dtype),
        status=jnp.where(nbrs.overflow, Status.NEIGHBOUR_OVERFLOW, Status.CONVERGED).astype(jnp.int32),
        max_count=nbrs.max_count.astype(jnp.int32),
        frames=_no_frames(n, settings.frames, dtype), n_frames=i0, size_meas=size,
        tangent=_zero_tangent(n, N_DIRECTIONS if settings.derivatives else 0, dtype),
        floppy_modes=jnp.asarray(-1, jnp.int32),
    )


def _zero_tangent(n, p, dtype) -> _Tangent:
    return _Tangent(size=jnp.zeros((p, n), dtype), size_meas=jnp.zeros((p, n), dtype),
                    y_meas=jnp.zeros((p, n, 2), dtype), y_ref=jnp.zeros((p, n, 2), dtype),
                    y=jnp.zeros((p, n, 2), dtype))


def _equilibrium_tangent(s: _Lane, settings: Settings):
    """``ẏ* = −J⁻¹ L̇`` at the converged equilibrium ``y*`` of the running relaxation: ``J = ∂L/∂y``
    with the bonds frozen, ``L̇`` the change of the force density when the relaxation's inputs
    (sizes, the configuration and sizes its horizon was measured in, α, δ) move along each
    direction. Least squares, so rigid-body modes (which leave ``det F`` unchanged) get the
    minimum-norm answer."""
    mat, const, n = settings.material, s.const, s.y.shape[0]
    flags = Neighbours(idx=jnp.where(s.bonds.valid, s.bonds.idx, n), in_horizon=s.bonds.own > 0,
                       in_dual=s.bonds.dual > 0, overflow=jnp.asarray(False), max_count=jnp.asarray(0))

    def forces(y, size, size_meas, y_meas, alpha, delta):
        c = const._replace(alpha=alpha, delta=delta)
        phi = fade(size, c.dying, c.alpha, settings.removal_window)
        w_own, w_dual = bond_weights(y_meas, size_meas, flags, phi, c.delta, mat.r0, settings.horizon_edge)
        return force_density(y, bonds(size, s.alive, flags, mat, w_own, w_dual), mat).L

    args = (s.y, s.size, s.size_meas, s.adr.y_start, const.alpha, const.delta)
    t = s.tangent
    eye = jnp.eye(N_DIRECTIONS, dtype=s.y.dtype)

    def rhs(p):
        tangents = (jnp.zeros_like(s.y), t.size[p], t.size_meas[p], t.y_meas[p], eye[p, 1], eye[p, 0])
        return jax.jvp(forces, args, tangents)[1].reshape(-1)

    b = jnp.stack([rhs(p) for p in range(N_DIRECTIONS)], axis=1)  # (2N, P)
    jac = jax.jacfwd(lambda y: forces(y, *args[1:]).reshape(-1))(s.y).reshape(2 * n, 2 * n)
    u, sv, vt = jnp.linalg.svd(jac)
    nonzero = sv > 1e-9 * sv[0]
    ydot = vt.T @ (jnp.where(nonzero, 1.0 / jnp.where(nonzero, sv, 1.0), 0.0)[:, None] * (u.T @ -b))
    # zero modes beyond the 2 per removed cell and the 3 rigid-body modes of the population
    floppy = jnp.maximum(jnp.sum(~nonzero) - 2 * jnp.sum(~s.alive) - 3, 0).astype(jnp.int32)
    return ydot.T.reshape(N_DIRECTIONS, n, 2), floppy


def _size_update(size, alpha, beta_dir, const: _Const, settings: Settings, more_growth, start_death, alive, k):
    """The increment of a load step as a function of (size, α, β) for its derivative."""
    g_inc = jnp.asarray(settings.g_inc, size.dtype)
    floor = removal_floor(alpha, settings.removal_window)
    grown = 1.0 + (const.g0 + beta_dir * const.dg0_dbeta) * (k / settings.growth_steps)
    shrunk = jnp.where(alive & const.dying, jnp.maximum(size * (1.0 + g_inc), floor), size)
    return jnp.where(more_growth, grown, jnp.where(start_death, shrunk, size))


def _record(s: _Lane, settings: Settings) -> _Lane:
    """Store the just-relaxed state in the next frame slot (the end always in the last)."""
    if not settings.frames:
        return s
    last = settings.frames - 1
    growth_done = (s.phase == GROW) & (s.grow_k == settings.growth_steps)
    death = (s.phase == DEATH) & (s.load_steps % settings.frame_every == 0)
    final = s.phase == FINAL
    take = final | ((growth_done | death) & (s.n_frames < last))
    slot = jnp.where(final, last, jnp.minimum(s.n_frames, last))
    f = s.frames
    frames = Frames(
        y=jnp.where(take, f.y.at[slot].set(s.y), f.y),
        size=jnp.where(take, f.size.at[slot].set(s.size), f.size),
        alive=jnp.where(take, f.alive.at[slot].set(s.alive), f.alive),
        load_step=jnp.where(take, f.load_step.at[slot].set(s.load_steps), f.load_step),
    )
    return s._replace(frames=frames, n_frames=s.n_frames + (take & ~final))


def _lane_transition(s: _Lane, settings: Settings, capacity: int) -> _Lane:
    """What a lane does when its relaxation has converged: the next load step (or the end)."""
    s = _record(s, settings)
    if settings.derivatives:
        ydot, floppy = _equilibrium_tangent(s, settings)
    else:
        ydot, floppy = s.tangent.y, s.floppy_modes
    const = s.const
    g_inc = jnp.asarray(settings.g_inc, s.size.dtype)
    growing = s.phase == GROW
    more_growth = growing & (s.grow_k < settings.growth_steps)
    y_ref = jnp.where(growing & ~more_growth, s.y, s.y_ref)
    floor = removal_floor(const.alpha, settings.removal_window)
    removed = (s.phase == DEATH) & const.dying & s.alive & (s.size <= floor)
    alive = s.alive & ~removed
    dying_left = jnp.any(alive & const.dying)
    leaving = ~more_growth & (s.phase != FINAL)
    start_death = leaving & dying_left
    to_final = leaving & ~dying_left
    phase = jnp.where(more_growth, GROW, jnp.where(start_death, DEATH, jnp.where(to_final, FINAL, DONE)))
    done = phase == DONE
    # (i) the horizon, in the relaxed configuration, with the sizes before the increment
    nbrs = measure_horizon(s.y, s.size, alive, const.delta, settings.material.r0, capacity)
    # (ii) the increment: growth (Eq. 8 in equal parts) or shrink (Eq. 6), never below α
    k = (s.grow_k + 1).astype(s.size.dtype)
    grown = 1.0 + const.g0 * (k / settings.growth_steps)
    shrunk = jnp.where(alive & const.dying, jnp.maximum(s.size * (1.0 + g_inc), floor), s.size)
    size = jnp.where(more_growth, grown, jnp.where(start_death, shrunk, s.size))
    b, adr = _begin_relaxation(s.y, size, s.size, alive, nbrs, const, settings)
    tangent = s.tangent
    if settings.derivatives:
        eye = jnp.eye(N_DIRECTIONS, dtype=size.dtype)
        update = lambda sz, a, bd: _size_update(sz, a, bd, const, settings, more_growth, start_death, alive, k)  # noqa: E731
        sdot = jnp.stack([jax.jvp(update, (s.size, const.alpha, jnp.zeros((), size.dtype)),
                                  (s.tangent.size[p], eye[p, 1], eye[p, 2]))[1] for p in range(N_DIRECTIONS)])
        tangent = _Tangent(size=sdot, size_meas=s.tangent.size, y_meas=ydot, y=ydot,
                           y_ref=jnp.where(growing & ~more_growth, ydot, s.tangent.y_ref))
    overflow = nbrs.overflow & ~done
    status = jnp.where(overflow & (s.status == Status.CONVERGED), Status.NEIGHBOUR_OVERFLOW, s.status)
    return s._replace(
        size=size, alive=alive, bonds=b, adr=adr, y_ref=y_ref, size_meas=s.size, tangent=tangent,
        floppy_modes=floppy,
        phase=jnp.where(overflow, DONE, phase).astype(jnp.int32),
        grow_k=s.grow_k + more_growth,
        load_steps=s.load_steps + start_death,
        relaxations=s.relaxations + ~done,
        lane_iterations=s.lane_iterations + 1,
        status=status.astype(jnp.int32),
        max_count=jnp.maximum(s.max_count, jnp.where(done, 0, nbrs.max_count)).astype(jnp.int32),
    )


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


def _step_lanes(s: _Lane, settings: Settings, capacity: int, picks: int) -> _Lane:
    """One loop iteration for all lanes: force density, convergence test, an ADR step for the
    lanes still relaxing, and the next load step for (up to ``picks``) lanes that converged."""
    mat = settings.material
    L = jax.vmap(lambda y, b: force_density(y, b, mat).L)(s.y, s.bonds)
    res = jax.vmap(lambda L, size, alive: residual(L, size, alive, mat))(L, s.size, s.alive)
    active = s.phase != DONE
    finite = jnp.isfinite(res)
    converged = active & finite & (res < settings.tol)
    capped = active & finite & ~converged & (s.adr.it >= settings.max_iterations)
    broken = active & ~finite
    stepping = active & finite & ~converged & ~capped
    y_new, adr_new = jax.vmap(adr_step)(s.y, L, s.adr, s.alive)
    stop_status = jnp.where(broken, Status.NONFINITE, Status.MAX_ITERATIONS)
    s = s._replace(
        y=_select(stepping, y_new, s.y),
        adr=_select(stepping, adr_new, s.adr),
        iterations=s.iterations + stepping,
        lane_iterations=s.lane_iterations + stepping,
        residual=jnp.where(active, res, s.residual),
        phase=jnp.where(capped | broken, DONE, s.phase).astype(jnp.int32),
        status=jnp.where((capped | broken) & (s.status == Status.CONVERGED), stop_status, s.status).astype(
            jnp.int32
        ),
    )
    move = jax.vmap(lambda lane: _lane_transition(lane, settings, capacity))
    return jax.lax.cond(
        jnp.any(converged), lambda s: _on_lanes(converged, lambda sub, _: move(sub), s, picks), lambda s: s, s
    )


class _Out(NamedTuple):
    """Per-job results, written when a lane finishes its job."""

    y: jax.Array
    y_ref: jax.Array
    alive: jax.Array
    size: jax.Array
    load_steps: jax.Array
    relaxations: jax.Array
    iterations: jax.Array
    lane_iterations: jax.Array
    residual: jax.Array
    status: jax.Array
    max_count: jax.Array
    frames: Frames
    tangent: _Tangent
    floppy_modes: jax.Array


def _harvest(s: _Lane, out: _Out) -> _Out:
    """Write the finished lanes of ``s`` (all of it: a small gathered batch) into ``out``."""
    job = jnp.where(s.phase == DONE, s.job, out.y.shape[0])
    fields = _Out(*(getattr(s, name) for name in _Out._fields))
    return jax.tree_util.tree_map(lambda o, v: o.at[job].set(v, mode="drop"), out, fields)


def _run_queue(params: Params, omega, dying, positions, settings: Settings, capacity: int, width: int, picks: int):
    """Run ``J`` jobs (params fields (J,), omega/dying (J, N)) on ``width`` worker lanes of one
    while loop. A lane that finishes its job writes it out and takes the next job in the same
    iteration; jobs are taken in order. Returns ``(Result (J, ...), loop iterations)``."""
    dtype = jnp.dtype(settings.dtype)
    y0 = jnp.asarray(positions, dtype)
    n_jobs = omega.shape[0]
    delta, alpha, beta = (jnp.asarray(v, dtype) for v in params)
    omega_d = jnp.asarray(omega, dtype)
    g0, dg0 = jax.jvp(lambda b: initial_growth(omega_d, b[:, None]), (beta,), (jnp.ones_like(beta),))
    jobs = _Const(
        g0=g0, dg0_dbeta=dg0,
        dying=jnp.asarray(dying, bool), delta=delta, alpha=alpha,
    )
    start = lambda consts, job: jax.vmap(lambda c, j: _lane_init(y0, c, j, settings, capacity))(consts, job)  # noqa: E731
    lanes = start(jax.tree_util.tree_map(lambda a: a[:width], jobs), jnp.arange(width))
    n = y0.shape[0]
    zeros = lambda *shape, dt=jnp.int32: jnp.zeros((n_jobs, *shape), dt)  # noqa: E731
    out = _Out(y=zeros(n, 2, dt=dtype), y_ref=zeros(n, 2, dt=dtype), alive=zeros(n, dt=bool),
               size=zeros(n, dt=dtype), load_steps=zeros(), relaxations=zeros(), iterations=zeros(),
               lane_iterations=zeros(), residual=zeros(dt=dtype), status=zeros(), max_count=zeros(),
               frames=jax.tree_util.tree_map(lambda a: jnp.zeros((n_jobs,) + a.shape, a.dtype),
                                             _no_frames(n, settings.frames, dtype)),
               tangent=jax.tree_util.tree_map(lambda a: jnp.zeros((n_jobs,) + a.shape, a.dtype),
                                              _zero_tangent(n, N_DIRECTIONS if settings.derivatives else 0, dtype)),
               floppy_modes=zeros())

    def refill(carry):
        s, out, next_job = carry
        finished = (s.phase == DONE) & (s.job < n_jobs)
        rank = (jnp.cumsum(finished) - 1).astype(jnp.int32)
        count = jnp.minimum(jnp.sum(finished), picks)

        def renew(sub, lane_idx):
            r = rank.at[lane_idx].get(mode="clip")
            new_job = next_job + r
            has_job = new_job < n_jobs
            take = jnp.minimum(new_job, n_jobs - 1)
            fresh = start(jax.tree_util.tree_map(lambda a: a[take], jobs), take)
            fresh = fresh._replace(job=jnp.where(has_job, new_job, n_jobs).astype(jnp.int32),
                                   phase=jnp.where(has_job, fresh.phase, DONE).astype(jnp.int32))
            return _select(has_job, fresh, sub._replace(job=jnp.full_like(sub.job, n_jobs)))

        # harvest first (the gathered sub-batch of finished lanes), then renew those lanes
        idx = jnp.nonzero(finished, size=min(picks, width), fill_value=width)[0]
        sub = jax.tree_util.tree_map(lambda a: a.at[idx].get(mode="clip"), s)
        sub = sub._replace(phase=jnp.where(idx < width, sub.phase, GROW))  # padding slots write nothing
        out = _harvest(sub, out)
        s = _on_lanes(finished, renew, s, picks)
        return s, out, (next_job + count).astype(jnp.int32)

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
    deform = jax.vmap(population_growth)(out.y_ref, out.y, out.alive)
    status = jnp.where(out.status == Status.CONVERGED, deform.status, out.status)
    nan = jnp.asarray(jnp.nan, dtype)
    result = Result(
        g=jnp.where(status == Status.CONVERGED, deform.g, nan), F=deform.F, J=deform.J,
        positions=out.y, reference_positions=out.y_ref, alive=out.alive, size=out.size,
        initial_size=1.0 + jobs.g0, load_steps=out.load_steps, relaxations=out.relaxations,
        dr_iterations=out.iterations, residual=out.residual, status=status.astype(jnp.int32),
        max_neighbours=out.max_count, lane_iterations=out.lane_iterations, frames=out.frames,
        dg=_growth_derivative(out, status, settings, dtype), floppy_modes=out.floppy_modes,
    )
    return result, loops


def _growth_derivative(out, status, settings: Settings, dtype):
    """``(∂g/∂δ, ∂g/∂α, ∂g/∂β)`` per job from the carried equilibrium derivatives (NaN when
    not requested or ``g`` is undefined)."""
    n_jobs = out.y.shape[0]
    if not settings.derivatives:
        return jnp.full((n_jobs, N_DIRECTIONS), jnp.nan, dtype)

    def one(y_ref, y, alive, t_ref, t_y):
        g = lambda a, b: population_growth(a, b, alive).g  # noqa: E731
        return jnp.stack([jax.jvp(g, (y_ref, y), (t_ref[p], t_y[p]))[1] for p in range(N_DIRECTIONS)])

    dg = jax.vmap(one)(out.y_ref, out.y, out.alive, out.tangent.y_ref, out.tangent.y)
    return jnp.where((status == Status.CONVERGED)[:, None], dg, jnp.nan)


_run_queue_jit = jax.jit(_run_queue, static_argnames=("settings", "capacity", "width", "picks"))


@functools.lru_cache(maxsize=None)
def _sharded_queue(settings: Settings, capacity: int, width: int, picks: int, devices: tuple):
    """``_run_queue`` on every device at once, each over its own share of the jobs (no
    communication: each device runs its own while loop until its queue is empty)."""
    mesh = jax.sharding.Mesh(np.asarray(devices), ("jobs",))
    spec = jax.sharding.PartitionSpec("jobs")

    def local(params, omega, dying, positions):
        result, loops = _run_queue(params, omega, dying, positions, settings, capacity, width, picks)
        return result, loops[None]

    run = jax.shard_map(local, mesh=mesh, in_specs=(spec, spec, spec, jax.sharding.PartitionSpec()),
                        out_specs=(spec, spec), check_vma=False)
    return jax.jit(run)


def prepare_scene(noise: Noise, settings: Settings, positions=None):
    """Validate the scene at the boundary; return ``(positions, capacity)``.

    ``noise`` fields have shape (B, N); concrete ones are checked lane by lane."""
    settings.validate()
    if positions is None:
        positions = hex_lattice(settings.rings, settings.material.r0)
    positions = np.asarray(positions, dtype=np.float64)
    n = positions.shape[0] if positions.ndim == 2 else -1
    for name in Noise._fields:
        shape = np.shape(getattr(noise, name))
        if len(shape) != 2 or shape[1] != n:
            where = f"the lattice of rings={settings.rings}" if n > 0 else "the positions"
            raise ParameterError(f"noise {name} is for {shape[-1] if shape else 0} cells but {where} has {n}")
    if _is_concrete(noise):
        positions, _ = check_scene(positions, noise)
    capacity = settings.capacity or default_capacity(positions.shape[0])
    return positions, capacity


def _is_concrete(tree) -> bool:
    return not any(isinstance(x, jax.core.Tracer) for x in jax.tree_util.tree_leaves(tree))


def default_lanes(n_jobs: int) -> int:
    """Worker lanes of one loop: 16 on a CPU (measured best on 2 cores: more lanes cost more per
    lane-iteration, see benchmarks/batch_throughput.py), 1024 on an accelerator."""
    wide = jax.default_backend() != "cpu"
    return int(min(n_jobs, 1024 if wide else 16))


def run_jobs(params: Params, noise: Noise, settings: Settings = Settings(), positions=None, *,
             lanes: int | None = None, devices=None):
    """Run a flat list of ``J`` simulations in one jitted while loop on ``lanes`` worker lanes
    (per device).

    ``params`` fields have shape (J,), ``noise`` fields (J, N). Each lane advances its own load
    steps and, when its simulation ends, takes the next one, so no lane idles until the queue
    runs dry; jobs are started longest first (by their load steps, ``log α / log(1 + g_inc)``)
    to keep that tail short. ``devices`` (default: all local devices) splits the jobs evenly
    over several devices with ``jax.sharding``, each running its own queue.

    Returns a :class:`BatchResult` (``result`` with leading axis J). Under an outer
    transformation (jit, vmap) the statistics are traced arrays."""
    positions, capacity = prepare_scene(noise, settings, positions)
    params = Params(*(jnp.broadcast_to(jnp.asarray(v), np.shape(noise.omega)[:1]) for v in params))
    n_jobs = int(np.shape(noise.omega)[0])
    concrete = _is_concrete((params, noise))
    if concrete:
        validate_params(params)
        if settings.removal_window and np.any(np.asarray(params.alpha) - settings.removal_window / 2 <= 0):
            raise ParameterError(
                f"removal_window={settings.removal_window} must be below 2 alpha (dying cells shrink to alpha - w/2 > 0)"
            )
    if lanes is not None and (isinstance(lanes, bool) or not isinstance(lanes, (int, np.integer)) or lanes < 1):
        raise ParameterError(f"lanes must be an integer >= 1, got {lanes!r}")
    devices = tuple(jax.local_devices() if devices is None else devices) if concrete else (None,)
    n_dev = max(1, min(len(devices), n_jobs))
    per_device = -(-n_jobs // n_dev)
    width = min(int(lanes) if lanes else default_lanes(per_device), per_device)
    picks = max(1, width // 8)
    order = np.arange(n_jobs)
    if concrete and n_jobs > width:
        cost = np.log(np.asarray(params.alpha, float)) / np.log1p(settings.g_inc)
        order = np.argsort(-cost, kind="stable")
    if n_dev > 1:
        # deal the sorted jobs round-robin so every device gets long and short ones; pad with
        # copies of the cheapest job (their results are dropped)
        padded = np.concatenate([order, np.full(n_dev * per_device - n_jobs, order[-1])])
        order = padded.reshape(per_device, n_dev).T.reshape(-1)
    take = lambda a: jnp.asarray(a)[order]  # noqa: E731
    params_o = Params(*(take(v) for v in params))
    noise_o = Noise(take(noise.omega), take(noise.dying))
    if n_dev > 1:
        run = _sharded_queue(settings, capacity, width, picks, devices[:n_dev])
        result, loops = run(params_o, noise_o.omega, noise_o.dying, jnp.asarray(positions))
    else:
        result, loops = _run_queue_jit(params_o, noise_o.omega, noise_o.dying, positions, settings, capacity,
                                       width, picks)
        loops = loops[None]
    executed = width * jnp.sum(loops)
    if settings.capacity is None and concrete:
        result, loops, executed = _retry_overflow(result, loops, executed, params_o, noise_o, positions,
                                                  settings, capacity, width)
    if n_dev > 1 or n_jobs > width:
        first = np.zeros(n_jobs, dtype=np.int64)
        first[order[::-1]] = np.arange(len(order))[::-1]  # first slot of each job (padding repeats)
        result = jax.tree_util.tree_map(lambda a: a[first], result)
    useful = jnp.sum(result.lane_iterations)
    utilisation = useful / jnp.maximum(executed, 1)
    if concrete:
        loops, utilisation = np.asarray(loops), float(utilisation)
    return BatchResult(result=result, loop_iterations=loops, lanes=width, lane_utilisation=utilisation)


def _retry_overflow(result, loops, executed, params, noise, positions, settings, capacity, width):
    """With the default capacity, rerun the jobs that overflowed with more slots (outside jit),
    so a crowded scene costs a recompile instead of a failed simulation."""
    n = positions.shape[0]
    while capacity < n - 1:
        over = np.flatnonzero(np.asarray(result.status) == Status.NEIGHBOUR_OVERFLOW)
        if over.size == 0:
            break
        capacity = min(n - 1, max(int(np.max(np.asarray(result.max_neighbours)[over])) + 8, 2 * capacity))
        sub = Params(*(jnp.asarray(v)[over] for v in params))
        w = min(width, over.size)
        again, more = _run_queue_jit(sub, jnp.asarray(noise.omega)[over], jnp.asarray(noise.dying)[over],
                                     positions, settings, capacity, w, max(1, w // 8))
        result = jax.tree_util.tree_map(lambda a, b: a.at[over].set(b), result, again)
        loops = jnp.concatenate([loops, more[None]])
        executed = executed + w * more
    return result, loops, executed


def simulate(params: Params, noise: Noise, settings: Settings = Settings(), positions=None) -> Result:
    """One simulation of the paper's model: ``(params, noise, settings) -> Result``.

    ``params`` a :class:`~jaxpd.params.Params` (δ, α, β; floats or traced scalars), ``noise``
    the seed's :class:`~jaxpd.scene.Noise`, ``settings`` static :class:`~jaxpd.params.Settings`;
    ``positions`` (N, 2) in μm replaces the hexagonal lattice of ``settings.rings``.
    Compatible with ``jax.jit`` (settings static) and ``jax.vmap`` (over params and noise);
    concrete inputs are validated here, before anything is compiled."""
    params = Params(*(jnp.asarray(v)[None] for v in Params(*params)))
    noise = Noise(jnp.asarray(noise.omega)[None], jnp.asarray(noise.dying)[None])
    batch = run_jobs(params, noise, settings, positions)
    return jax.tree_util.tree_map(lambda a: a[0], batch.result)
