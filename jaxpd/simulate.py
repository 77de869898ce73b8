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

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .deformation import population_growth
from .forces import force_density, residual, stiffness_bound
from .neighbours import Neighbours, default_capacity, measure_horizon
from .params import ParameterError, Params, Settings, validate_params
from .relax import ADRState, adr_init, adr_step
from .scene import Noise, check_scene, hex_lattice, n_cells_for_rings
from .status import Status

__all__ = ["Result", "simulate", "run_lanes", "prepare_scene", "GROW", "DEATH", "FINAL", "DONE"]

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
    iterations in which this simulation did work (for utilisation)."""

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


class _Const(NamedTuple):
    g0: jax.Array  # (N,) initial growth of Eq. (8)
    dying: jax.Array  # (N,) bool
    delta: jax.Array
    alpha: jax.Array


class _Lane(NamedTuple):
    y: jax.Array
    size: jax.Array
    alive: jax.Array
    nbrs: Neighbours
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


def initial_growth(omega, beta):
    """Eq. (8): ``g0 = (ω β + 1)^(1/3) − 1`` with ``ω ~ U(0, 1)``."""
    return jnp.cbrt(omega * beta + 1.0) - 1.0


def _begin_relaxation(y, size, alive, nbrs, settings: Settings) -> ADRState:
    info = force_density(y, size, alive, nbrs, settings.material)
    return adr_init(y, stiffness_bound(info, nbrs, settings.material))


def _lane_init(y0, const: _Const, settings: Settings, capacity: int) -> _Lane:
    n = y0.shape[0]
    dtype = y0.dtype
    size = jnp.ones(n, dtype)
    alive = jnp.ones(n, bool)
    nbrs = measure_horizon(y0, size, alive, const.delta, settings.material.r0, capacity)
    i0 = jnp.zeros((), jnp.int32)
    return _Lane(
        y=y0, size=size, alive=alive, nbrs=nbrs,
        adr=_begin_relaxation(y0, size, alive, nbrs, settings), y_ref=y0,
        phase=i0 + GROW, grow_k=i0, load_steps=i0, relaxations=i0 + 1, iterations=i0,
        lane_iterations=i0, residual=jnp.asarray(jnp.inf, dtype),
        status=jnp.where(nbrs.overflow, Status.NEIGHBOUR_OVERFLOW, Status.CONVERGED).astype(jnp.int32),
        max_count=nbrs.max_count.astype(jnp.int32),
    )


def _lane_transition(s: _Lane, const: _Const, settings: Settings, capacity: int) -> _Lane:
    """What a lane does when its relaxation has converged: the next load step (or the end)."""
    g_inc = jnp.asarray(settings.g_inc, s.size.dtype)
    growing = s.phase == GROW
    more_growth = growing & (s.grow_k < settings.growth_steps)
    y_ref = jnp.where(growing & ~more_growth, s.y, s.y_ref)
    removed = (s.phase == DEATH) & const.dying & s.alive & (s.size <= const.alpha)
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
    shrunk = jnp.where(alive & const.dying, jnp.maximum(s.size * (1.0 + g_inc), const.alpha), s.size)
    size = jnp.where(more_growth, grown, jnp.where(start_death, shrunk, s.size))
    adr = _begin_relaxation(s.y, size, alive, nbrs, settings)
    overflow = nbrs.overflow & ~done
    status = jnp.where(overflow & (s.status == Status.CONVERGED), Status.NEIGHBOUR_OVERFLOW, s.status)
    return s._replace(
        size=size, alive=alive, nbrs=nbrs, adr=adr, y_ref=y_ref,
        phase=jnp.where(overflow, DONE, phase).astype(jnp.int32),
        grow_k=s.grow_k + more_growth,
        load_steps=s.load_steps + start_death,
        relaxations=s.relaxations + ~done,
        status=status.astype(jnp.int32),
        max_count=jnp.maximum(s.max_count, jnp.where(done, 0, nbrs.max_count)).astype(jnp.int32),
    )


def _select(mask, new, old):
    """Per-lane choice between two batched pytrees (``mask`` has the lane axis only)."""

    def pick(a, b):
        m = mask.reshape(mask.shape + (1,) * (a.ndim - mask.ndim))
        return jnp.where(m, a, b)

    return jax.tree_util.tree_map(pick, new, old)


def _step_lanes(s: _Lane, const: _Const, settings: Settings, capacity: int) -> _Lane:
    """One loop iteration for all lanes: force density, convergence test, an ADR step for the
    lanes still relaxing, and the next load step for the lanes that converged."""
    mat = settings.material
    L = jax.vmap(lambda y, size, alive, nb: force_density(y, size, alive, nb, mat).L)(
        s.y, s.size, s.alive, s.nbrs
    )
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
        lane_iterations=s.lane_iterations + active,
        residual=jnp.where(active, res, s.residual),
        phase=jnp.where(capped | broken, DONE, s.phase).astype(jnp.int32),
        status=jnp.where((capped | broken) & (s.status == Status.CONVERGED), stop_status, s.status).astype(
            jnp.int32
        ),
    )

    def transition(s):
        moved = jax.vmap(lambda lane, c: _lane_transition(lane, c, settings, capacity))(s, const)
        return _select(converged, moved, s)

    return jax.lax.cond(jnp.any(converged), transition, lambda s: s, s)


def _run_lanes(params: Params, omega, dying, positions, settings: Settings, capacity: int):
    dtype = jnp.dtype(settings.dtype)
    y0 = jnp.asarray(positions, dtype)
    delta, alpha, beta = (jnp.asarray(v, dtype) for v in params)
    const = _Const(
        g0=initial_growth(jnp.asarray(omega, dtype), beta[:, None]),
        dying=jnp.asarray(dying, bool), delta=delta, alpha=alpha,
    )
    lanes = jax.vmap(lambda c: _lane_init(y0, c, settings, capacity))(const)

    def cond(carry):
        s, _ = carry
        return jnp.any(s.phase != DONE)

    def body(carry):
        s, n = carry
        return _step_lanes(s, const, settings, capacity), n + 1

    s, loops = jax.lax.while_loop(cond, body, (lanes, jnp.zeros((), jnp.int32)))
    deform = jax.vmap(population_growth)(s.y_ref, s.y, s.alive)
    status = jnp.where(s.status == Status.CONVERGED, deform.status, s.status)
    nan = jnp.asarray(jnp.nan, dtype)
    result = Result(
        g=jnp.where(status == Status.CONVERGED, deform.g, nan), F=deform.F, J=deform.J,
        positions=s.y, reference_positions=s.y_ref, alive=s.alive, size=s.size,
        initial_size=1.0 + const.g0, load_steps=s.load_steps, relaxations=s.relaxations,
        dr_iterations=s.iterations, residual=s.residual, status=status.astype(jnp.int32),
        max_neighbours=s.max_count, lane_iterations=s.lane_iterations,
    )
    return result, loops


_run_lanes_jit = jax.jit(_run_lanes, static_argnames=("settings", "capacity"))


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


def run_lanes(params: Params, noise: Noise, settings: Settings = Settings(), positions=None):
    """Run a flat batch of simulations in one while loop: ``params`` fields of shape (B,),
    ``noise`` fields of shape (B, N). Returns ``(Result with leading axis B, loop_iterations)``;
    lane utilisation is ``Result.lane_iterations.sum() / (B * loop_iterations)``."""
    positions, capacity = prepare_scene(noise, settings, positions)
    params = Params(*params)
    concrete = _is_concrete((params, noise))
    if concrete:
        validate_params(params)
    result, loops = _run_lanes_jit(params, noise.omega, noise.dying, positions, settings, capacity)
    if settings.capacity is None and concrete:
        result, loops = _retry_overflow(result, loops, params, noise, positions, settings, capacity)
    return result, loops


def _retry_overflow(result, loops, params, noise, positions, settings, capacity):
    """With the default capacity, rerun the lanes that overflowed with more slots (outside jit),
    so a crowded scene costs a recompile instead of a failed simulation."""
    n = positions.shape[0]
    while capacity < n - 1:
        over = np.flatnonzero(np.asarray(result.status) == Status.NEIGHBOUR_OVERFLOW)
        if over.size == 0:
            break
        capacity = min(n - 1, int(np.max(np.asarray(result.max_neighbours)[over])) + 8, 2 * capacity)
        sub = Params(*(jnp.asarray(v)[over] for v in params))
        again, more = _run_lanes_jit(
            sub, jnp.asarray(noise.omega)[over], jnp.asarray(noise.dying)[over], positions, settings, capacity
        )
        result = jax.tree_util.tree_map(lambda a, b: a.at[over].set(b), result, again)
        loops = loops + more
    return result, loops


def simulate(params: Params, noise: Noise, settings: Settings = Settings(), positions=None) -> Result:
    """One simulation of the paper's model: ``(params, noise, settings) -> Result``.

    ``params`` a :class:`~jaxpd.params.Params` (δ, α, β; floats or traced scalars), ``noise``
    the seed's :class:`~jaxpd.scene.Noise`, ``settings`` static :class:`~jaxpd.params.Settings`;
    ``positions`` (N, 2) in μm replaces the hexagonal lattice of ``settings.rings``.
    Compatible with ``jax.jit`` (settings static) and ``jax.vmap`` (over params and noise);
    concrete inputs are validated here, before anything is compiled."""
    params = Params(*(jnp.asarray(v)[None] for v in Params(*params)))
    noise = Noise(jnp.asarray(noise.omega)[None], jnp.asarray(noise.dying)[None])
    result, _ = run_lanes(params, noise, settings, positions)
    return jax.tree_util.tree_map(lambda a: a[0], result)
