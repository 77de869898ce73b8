"""One simulation's death process (paper Section 2.1, Appendix A; docs in :mod:`jaxpd.solve.state`).

The lean loop (:func:`advance`) is two nested ``lax.while_loop``: the inner one is nothing but
adaptive dynamic relaxation (force density, residual, ADR step: :func:`relax`), the outer one
takes the load-step transition (:func:`lane_transition`: horizon measurement, shrink, removal,
growth increment, frames, tangents) once per converged relaxation. So every relaxation
iteration costs what the bare ADR kernel costs, and the rare transitions cost nothing on the
iterations that do not need them. The wide queue of :mod:`jaxpd.solve.wide_queue` steps many lanes with
the same :func:`lane_transition`.

The horizon is always measured in the relaxed configuration with the sizes *before* the next
increment, then frozen while relaxing (docs/model.md).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ..model import forces
from ..model.deformation import population_growth
from ..model.forces import Bonds, bonds, force_density, pairwise_stiffness_bound, residual, stiffness_bound
from ..model.neighbours import Neighbours, measure_horizon
from ..model.params import Material, MaterialParams, MaterialState, Settings, material_state
from ..model.status import Status
from ..model.weights import cell_alpha, own_size, relaxation_weights, removal_floor, swells
from .adr import ADRState, adr_init, crowd_rows, main_slots, relax_loop
from .derivatives import equilibrium_tangent, growth_derivative
from .mechanics import cell_material, substrate_density, with_substrate
from .state import (
    DEATH,
    DONE,
    FINAL,
    GROW,
    N_DIRECTIONS,
    JobConst,
    Jobs,
    Lane,
    Result,
    Tangent,
    no_frames,
    zero_tangent,
)
from .termination import first_failure, relaxation_outcome

__all__ = [
    "initial_growth",
    "job_consts",
    "job_material",
    "lane_init",
    "lane_transition",
    "take_transition",
    "relax",
    "advance",
    "results",
    "mean_bonds",
]


def initial_growth(omega, beta):
    """Eq. (8): ``g0 = (ω β + 1)^(1/3) − 1`` with ``ω ~ U(0, 1)``."""
    return jnp.cbrt(omega * beta + 1.0) - 1.0


def job_consts(jobs: Jobs, dtype) -> JobConst:
    """The constants of ``jobs`` (params and material fields (J,), the noise's omega and dying
    (J, N)): ``g0`` of Eq. (8) and its derivative in β, the dying cells, δ, α, the material
    inputs (``jobs.material=None``: ``Settings.material``'s) and the noise's mechanisms and cell
    radii where it has them."""
    delta, alpha, beta = (jnp.asarray(v, dtype) for v in jobs.params)
    omega = jnp.asarray(jobs.noise.omega, dtype)
    g0, dg0 = jax.jvp(lambda b: initial_growth(omega, b[:, None]), (beta,), (jnp.ones_like(beta),))
    material = jobs.material
    return JobConst(
        g0=g0,
        dg0_dbeta=dg0,
        dying=jnp.asarray(jobs.noise.dying, bool),
        delta=delta,
        alpha=alpha,
        material=None if material is None else MaterialParams(*(jnp.asarray(v, dtype) for v in material)),
        shrink=None if jobs.noise.shrink is None else jnp.asarray(jobs.noise.shrink, dtype),
        necrotic=None if jobs.noise.necrotic is None else jnp.asarray(jobs.noise.necrotic, bool),
        stiffness=None if jobs.noise.stiffness is None else jnp.asarray(jobs.noise.stiffness, dtype),
        adhesion=None if jobs.noise.adhesion is None else jnp.asarray(jobs.noise.adhesion, dtype),
        radius=None if jobs.noise.radius is None else jnp.asarray(jobs.noise.radius, dtype),
    )


def job_material(const: JobConst, settings: Settings) -> MaterialState | Material:
    """The force density's constants of a job (κ, μ of (A.12) and ``s_max`` of (A.7) from its
    traced inputs; ``r0`` and ``n`` from the static ``Settings.material``, which gives all of
    them to a job without inputs of its own)."""
    return material_state(const.material, settings.material)


def _begin_relaxation(
    y, size, size_measured, alive, nbrs: Neighbours, const: JobConst, settings: Settings, phase
) -> tuple[Bonds, ADRState]:
    """Freeze the bonds of the next relaxation (in ``phase``; with the weights of the differentiable
    relaxation, all 1 in the paper's model) and set its fictitious density
    ``λ = margin × ¼ ×`` a bound on the stiffness (``Settings.density_rule``; with the
    mechanisms, each cell's own moduli and its substrate spring)."""
    alpha = cell_alpha(const.alpha, const.shrink)
    w_own, w_dual = relaxation_weights(
        y, size, size_measured, nbrs, const.dying, alpha, const.delta, settings, const.radius, swells(const.alpha)
    )
    job = job_material(const, settings)
    mat = cell_material(job, const, phase)
    b = bonds(size, alive, nbrs, mat, w_own, w_dual)
    info = force_density(y, b, mat)
    bound = pairwise_stiffness_bound if settings.density_rule == "pairwise" else stiffness_bound
    bound = substrate_density(bound(y, info, b, mat), const, phase, alive, job)
    return b, adr_init(y, 0.25 * settings.density_margin * bound)


def lane_init(y0, const: JobConst, job, settings: Settings, capacity: int) -> Lane:
    """A lane at the start of job ``job``: the packing at ``g = 0`` (every cell at its own radius),
    its first relaxation begun."""
    n = y0.shape[0]
    dtype = y0.dtype
    size = own_size(jnp.ones(n, dtype), const.radius)
    alive = jnp.ones(n, bool)
    nbrs = measure_horizon(y0, size, alive, const.delta, settings.material.r0, capacity)
    i0 = jnp.zeros((), jnp.int32)
    b, adr = _begin_relaxation(y0, size, size, alive, nbrs, const, settings, GROW)
    return Lane(
        const=const,
        job=jnp.asarray(job, jnp.int32),
        y=y0,
        size=size,
        alive=alive,
        bonds=b,
        adr=adr,
        y_ref=y0,
        phase=jnp.where(nbrs.overflow, DONE, GROW).astype(jnp.int32),
        grow_k=i0,
        load_steps=i0,
        relaxations=i0 + 1,
        iterations=i0,
        lane_iterations=i0,
        residual=jnp.asarray(jnp.inf, dtype),
        status=first_failure(jnp.int32(Status.CONVERGED), Status.NEIGHBOUR_OVERFLOW, nbrs.overflow),
        max_count=nbrs.max_count.astype(jnp.int32),
        frames=no_frames(n, settings.frames, dtype, y0.shape[-1]),
        n_frames=i0,
        size_meas=size,
        tangent=zero_tangent(n, N_DIRECTIONS if settings.derivatives else 0, dtype, y0.shape[-1]),
        floppy_modes=jnp.asarray(-1, jnp.int32),
        pending=jnp.asarray(False),
        connectivity=jnp.asarray(jnp.nan, dtype),
        ref_connectivity=jnp.asarray(jnp.nan, dtype),
    )


def _size_increment(size, alpha, beta_dir, const: JobConst, settings: Settings, more_growth, start_death, alive, k):
    """The sizes ``1 + g`` after a load step's increment: the ``k``-th equal part of the growth
    of Eq. (8) (``beta_dir`` moves β, for the derivative), or the shrink of Eq. (6),
    ``1 + g ← max((1 + g)(1 + g_inc), αᵢ)`` for every alive dying cell that dies by apoptosis
    (:func:`_apoptotic`; ``αᵢ`` its own α), or nothing. With oncosis (α > 1) they swell instead,
    ``1 + g ← min((1 + g)(1 − g_inc), max(αᵢ, 1 + g))`` (a cell already as big keeps its size).
    With the cells' own radii ρ, ``ρ (1 + g)`` and ``ρ αᵢ`` (:func:`_floor`)."""
    g_inc = jnp.asarray(settings.g_inc, size.dtype)
    swelling = swells(alpha)
    floor = _floor(alpha, const, settings)
    grown = own_size(1.0 + (const.g0 + beta_dir * const.dg0_dbeta) * (k / settings.growth_steps), const.radius)
    # where() leaves the shrink's own ops, so α <= 1 gives the paper's sizes bit for bit
    step = jnp.where(
        swelling, jnp.minimum(size * (1.0 - g_inc), jnp.maximum(floor, size)), jnp.maximum(size * (1.0 + g_inc), floor)
    )
    shrunk = jnp.where(alive & _apoptotic(const), step, size)
    return jnp.where(more_growth, grown, jnp.where(start_death, shrunk, size))


def _floor(alpha, const: JobConst, settings: Settings):
    """The size at which each dying cell is removed: its own α (:func:`jaxpd.model.weights.cell_alpha`)
    less half the removal window (with oncosis, the size it swells to: plus half), times its radius
    ρ where the scene has radii."""
    return own_size(
        removal_floor(cell_alpha(alpha, const.shrink), settings.removal_window, swells(alpha)), const.radius
    )


def _apoptotic(const: JobConst):
    """The dying cells that shrink (apoptosis): every dying cell, or those not ``necrotic``."""
    return const.dying if const.necrotic is None else const.dying & ~const.necrotic


def _removable(size, floor, swelling, const: JobConst):
    """The dying cells a load step's end removes: those shrunk to their floor (Eq. 7), or with
    oncosis (``swelling``) swollen to it, and, with death types, the necrotic ones, unshrunk at
    the end of the first load step."""
    shrunk = jnp.where(swelling, size >= floor, size <= floor)
    return shrunk if const.necrotic is None else shrunk | const.necrotic


def mean_bonds(y, size, alive, nbrs: Neighbours, mat):
    """The mean intact bonds per alive cell of the configuration ``y`` with sizes ``size``: each
    cell's partners ``k ∈ H_j`` of the horizon ``nbrs`` measured there (Eq. 2), alive, whose
    stretch is below ``s_max`` (A.7); a bond ``j–k`` counts once for each cell whose horizon holds
    the other, as ``ForceInfo.n_bonds``."""
    b = bonds(size, alive, nbrs, mat)
    per_cell = jnp.where(alive, force_density(y, b, mat).n_bonds, 0)
    return (jnp.sum(per_cell) / jnp.maximum(jnp.sum(alive), 1)).astype(y.dtype)


def _record_frame(s: Lane, settings: Settings) -> Lane:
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
    frames = f._replace(
        y=jnp.where(take, f.y.at[slot].set(s.y), f.y),
        size=jnp.where(take, f.size.at[slot].set(s.size), f.size),
        alive=jnp.where(take, f.alive.at[slot].set(s.alive), f.alive),
        load_step=jnp.where(take, f.load_step.at[slot].set(s.load_steps), f.load_step),
    )
    return s._replace(frames=frames, n_frames=s.n_frames + (take & ~final))


def lane_transition(s: Lane, settings: Settings, capacity: int) -> tuple[Lane, jax.Array]:
    """What a lane does when its relaxation has converged: the next load step (or the end).

    Returns ``(lane, overflow)``: ``overflow`` says that the horizon just measured had more
    partners than ``capacity`` slots (the caller decides: stop the lane, or keep it pending for
    more slots); the returned lane's ``max_count`` includes that measurement."""
    s = _record_frame(s, settings)
    if settings.derivatives:
        ydot, floppy = equilibrium_tangent(s, settings)
    else:
        ydot, floppy = s.tangent.y, s.floppy_modes
    const = s.const
    growing = s.phase == GROW
    more_growth = growing & (s.grow_k < settings.growth_steps)
    y_ref = jnp.where(growing & ~more_growth, s.y, s.y_ref)
    swelling = swells(const.alpha)
    floor = _floor(const.alpha, const, settings)
    removed = (s.phase == DEATH) & const.dying & s.alive & _removable(s.size, floor, swelling, const)
    alive = s.alive & ~removed
    dying_left = jnp.any(alive & const.dying)
    leaving = ~more_growth & (s.phase != FINAL)
    start_death = leaving & dying_left
    to_final = leaving & ~dying_left
    phase = jnp.where(more_growth, GROW, jnp.where(start_death, DEATH, jnp.where(to_final, FINAL, DONE)))
    done = phase == DONE
    # (i) the horizon, in the relaxed configuration, with the sizes before the increment
    nbrs = measure_horizon(s.y, s.size, alive, const.delta, settings.material.r0, capacity)
    # the bonds of the reference (growth just ended) and of the end (the final relaxation done)
    bonds_now = mean_bonds(s.y, s.size, alive, nbrs, job_material(const, settings))
    # (ii) the increment: growth (Eq. 8 in equal parts) or shrink (Eq. 6), never below α
    k = (s.grow_k + 1).astype(s.size.dtype)
    increment = lambda sz, a, bd: _size_increment(sz, a, bd, const, settings, more_growth, start_death, alive, k)  # noqa: E731
    size = increment(s.size, const.alpha, jnp.zeros((), s.size.dtype))
    b, adr = _begin_relaxation(s.y, size, s.size, alive, nbrs, const, settings, phase)
    tangent = s.tangent
    if settings.derivatives:
        eye = jnp.eye(N_DIRECTIONS, dtype=size.dtype)
        sdot = jnp.stack(
            [
                jax.jvp(
                    increment,
                    (s.size, const.alpha, jnp.zeros((), size.dtype)),
                    (s.tangent.size[p], eye[p, 1], eye[p, 2]),
                )[1]
                for p in range(N_DIRECTIONS)
            ]
        )
        tangent = Tangent(
            size=sdot,
            size_meas=s.tangent.size,
            y_meas=ydot,
            y=ydot,
            y_ref=jnp.where(growing & ~more_growth, ydot, s.tangent.y_ref),
        )
    overflow = nbrs.overflow & ~done
    lane = s._replace(
        size=size,
        alive=alive,
        bonds=b,
        adr=adr,
        y_ref=y_ref,
        size_meas=s.size,
        tangent=tangent,
        floppy_modes=floppy,
        phase=phase.astype(jnp.int32),
        grow_k=s.grow_k + more_growth,
        load_steps=s.load_steps + start_death,
        relaxations=s.relaxations + ~done,
        lane_iterations=s.lane_iterations + 1,
        max_count=jnp.maximum(s.max_count, jnp.where(done, 0, nbrs.max_count)).astype(jnp.int32),
        pending=jnp.asarray(False),
        connectivity=jnp.where(s.phase == FINAL, bonds_now, s.connectivity),
        ref_connectivity=jnp.where(growing & ~more_growth, bonds_now, s.ref_connectivity),
    )
    return lane, overflow


def relax(s: Lane, settings: Settings) -> Lane:
    """Run the lane's relaxation to its end (ADR with the bonds frozen, until it converges and is
    ``pending`` its transition, or fails: :func:`jaxpd.solve.termination.relaxation_outcome`). The
    loop body is the bare kernel: force density (Eq. 4; on two tiers of slots where
    :func:`jaxpd.solve.adr.main_slots` says and the crowded cells fit), residual, one ADR step."""
    mat = job_material(s.const, settings)
    cells = cell_material(mat, s.const, s.phase)  # mat itself without dying_stiffness
    n, capacity = s.bonds.idx.shape

    def loop(force):
        def measure(y):
            L = with_substrate(force(y), y, s.y_ref, s.const, s.phase, s.alive, mat)
            return L, residual(L, s.size, s.alive, mat, s.const.radius)

        return lambda s: relax_loop(s.y, s.adr, s.alive, measure, settings)

    whole = loop(lambda y: force_density(y, s.bonds, cells).L)
    k1 = main_slots(capacity, s.y.shape[-1], n)
    if k1 < capacity and crowd_rows(n) < n:  # most cells on the main tier's slots
        tiers, fits = forces.split_tiers(s.bonds, k1, crowd_rows(n))
        y, adr, res = jax.lax.cond(fits, loop(lambda y: forces.tiered_force_density(y, tiers, cells)), whole, s)
    else:
        y, adr, res = whole(s)
    steps = adr.it - s.adr.it
    end = relaxation_outcome(res, adr.it, settings)
    return s._replace(
        y=y,
        adr=adr,
        iterations=s.iterations + steps,
        lane_iterations=s.lane_iterations + steps,
        residual=res,
        phase=jnp.where(end.converged, s.phase, DONE).astype(jnp.int32),
        status=first_failure(s.status, end.status, end.failed),
        pending=end.converged,
    )


def take_transition(s: Lane, settings: Settings, capacity: int, resumable: bool) -> Lane:
    """:func:`lane_transition`, with what a horizon that overflows ``capacity`` does: with
    ``resumable`` the lane stops before the transition (still ``pending``, phase unchanged,
    status ``NEIGHBOUR_OVERFLOW``, ``max_count`` the partners measured), so the host can
    continue it with more slots; otherwise the lane ends with ``NEIGHBOUR_OVERFLOW``."""
    new, overflow = lane_transition(s, settings, capacity)
    if resumable:
        stopped = s._replace(status=jnp.asarray(Status.NEIGHBOUR_OVERFLOW, jnp.int32), max_count=new.max_count)
        return jax.tree_util.tree_map(lambda a, b: jnp.where(overflow, a, b), stopped, new)
    return new._replace(
        phase=jnp.where(overflow, DONE, new.phase).astype(jnp.int32),
        status=first_failure(new.status, Status.NEIGHBOUR_OVERFLOW, overflow),
    )


def advance(s: Lane, settings: Settings, capacity: int, resumable: bool) -> Lane:
    """The lean loop: relax, take the transition (:func:`take_transition`), relax, … until the
    lane is ``DONE`` or stopped for more slots."""

    def body(s):
        return jax.lax.cond(
            s.pending, lambda s: take_transition(s, settings, capacity, resumable), lambda s: relax(s, settings), s
        )

    return jax.lax.while_loop(lambda s: (s.phase != DONE) & (s.status == Status.CONVERGED), body, s)


def results(done, consts: JobConst, settings: Settings) -> Result:
    """The :class:`Result` of finished jobs (``done``: per-job fields of :class:`Lane` with a
    leading job axis: y, y_ref, alive, size, counters, status, frames, tangent; ``consts`` their
    constants, leading job axis): Eqs. (11)–(12) over the survivors, with the status of the run
    or of the deformation."""
    dtype = done.y.dtype
    deform = jax.vmap(population_growth)(done.y_ref, done.y, done.alive)
    status = first_failure(done.status, deform.status)
    nan = jnp.asarray(jnp.nan, dtype)
    return Result(
        g=jnp.where(status == Status.CONVERGED, deform.g, nan),
        F=deform.F,
        J=deform.J,
        positions=done.y,
        reference_positions=done.y_ref,
        alive=done.alive,
        size=done.size,
        initial_size=own_size(1.0 + consts.g0, consts.radius),
        load_steps=done.load_steps,
        relaxations=done.relaxations,
        dr_iterations=done.iterations,
        residual=done.residual,
        status=status.astype(jnp.int32),
        max_neighbours=done.max_count,
        lane_iterations=done.lane_iterations,
        frames=done.frames,
        dg=growth_derivative(
            done.y_ref, done.y, done.alive, done.tangent.y_ref, done.tangent.y, status, settings, dtype
        ),
        floppy_modes=done.floppy_modes,
        fit_residual=deform.fit_residual,
        connectivity=done.connectivity,
        reference_connectivity=done.ref_connectivity,
    )
