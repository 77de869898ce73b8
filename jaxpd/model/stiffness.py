"""The population's stiffness: its relaxed bulk modulus, and the affine (Born) one beside it.

A configuration (positions ``y``, sizes, alive cells, the job's δ and material) is held at its
outer boundary (:func:`outer_boundary`) on a uniform isotropic stretch ``u_b = ε (y_b − c)``
about the alive cells' centroid ``c``, and every other alive cell relaxes. The bonds are those
of the configuration's own horizon (:func:`jaxpd.model.neighbours.measure_horizon` at δ),
frozen; the cells not held are first brought to those bonds' equilibrium (cut Newton steps,
:data:`MAX_NEWTON_STEPS`, :data:`SETTLED_RESIDUAL`), and there the stiffness is the Hessian of
the elastic energy, ``K̃ = −∂(ΔV L)/∂y`` (:func:`stiffness_matrix`): the force on a cell is its
volume times the force density of Eq. (4), and that force is the gradient of ``Σ_j ΔV_j W_j``
(each owner's LPS energy over its frozen horizon), so ``K̃`` is symmetric. To second order in ε
the relaxed cells move by ``u_f = −K̃_ff⁻¹ K̃_fb u_b`` and the energy is ``½ uᵀ K̃ u``; the bulk
modulus is its second derivative per unit of the population's volume ``V`` (``Σ ΔV_j`` over the
alive cells that hold an intact bond, each configuration its own: a survivor left without bonds
is no part of the material), over ``D²`` (the trace of the stretch is ``D ε``):

    M = uᵀ K̃ u / (D² ε² V).

The Born modulus moves every alive cell on the stretch (no relaxation). ``stiffness`` is the
relaxed modulus after death (final positions, survivors, final sizes) over before (the reference
after initial growth, every cell alive, the initial sizes); ``stiffness_born`` the same of the
Born moduli. Both are NaN where the Newton steps do not settle; the relaxed one also where the
relaxed cells have an unstable mode (``K̃_ff`` has no Cholesky factor) or fewer than ``D`` cells
are held. The relaxed cells' zero modes (a cell or cluster without bonds to the held ones) carry
no energy (:func:`_masked_solve`).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .forces import bonds, cell_volume, force_density
from .neighbours import default_capacity, measure_horizon
from .params import Material, MaterialParams, material_state
from .status import Status

__all__ = [
    "BOUNDARY_HALF_ANGLE",
    "MAX_NEWTON_STEPS",
    "SETTLED_RESIDUAL",
    "Moduli",
    "cone_directions",
    "outer_boundary",
    "stiffness_matrix",
    "population_moduli",
    "job_moduli",
    "boundary_virial",
    "stiffness_ratios",
]

BOUNDARY_HALF_ANGLE = 60.0
"""A cell is on the population's outer boundary when a cone of this half-angle (degrees) around
one of :func:`cone_directions` holds no other alive cell at any distance: it sees the outside
over a third of its surroundings (2-D). Every vertex of the convex hull has an empty half-space,
so is boundary; an interior cell of a packed layer has its neighbours every 60°, so no empty cone
wider than 30°; a cell beside a hole left by death sees the cells across the hole. (A straight
edge of the hexagonal lattice: its cells' edge partners sit at 90° to the outward normal.)"""

MAX_NEWTON_STEPS = 30
"""The most Newton steps that bring the cells not held to the equilibrium of the frozen bonds
before the moduli are taken: the simulation stops at its tolerance, and the configuration's own
horizon may hold a bond its last relaxation did not (a cell that entered a horizon during it);
two or three steps settle most configurations, a cut step more."""

SETTLED_RESIDUAL = 1e-8
"""The largest force on a cell not held, in ``κ ΔV0 / r0``, at which the Newton steps count as
settled (the simulation's tolerance is far above it; two Newton steps reach rounding)."""

_SHIFT = 1e-10  # × K̃_ff's largest diagonal entry: far above rounding, far below any bond's stiffness


class Moduli(NamedTuple):
    """A configuration's relaxed and Born bulk moduli (kPa: the force law's units), its held cells
    ``boundary`` (N,) and the ``volume`` ``V`` they are taken per (μm³)."""

    relaxed: jax.Array
    born: jax.Array
    boundary: jax.Array
    volume: jax.Array


def cone_directions(dim: int) -> np.ndarray:
    """The unit directions (M, D) the boundary rule looks along: 72 angles 5° apart in 2-D, 400
    near-uniform points of the sphere (a Fibonacci lattice, at most ~6° apart) in 3-D."""
    if dim == 2:
        a = np.arange(72) * (2.0 * math.pi / 72)
        return np.stack([np.cos(a), np.sin(a)], axis=1)
    m = 400
    z = 1.0 - (2.0 * np.arange(m) + 1.0) / m
    phi = np.arange(m) * math.pi * (3.0 - math.sqrt(5.0))
    rho = np.sqrt(1.0 - z * z)
    return np.stack([rho * np.cos(phi), rho * np.sin(phi), z], axis=1)


def outer_boundary(y, alive, half_angle: float = BOUNDARY_HALF_ANGLE):
    """The alive cells (N,) with an empty cone (:data:`BOUNDARY_HALF_ANGLE`): for some direction
    ``n`` of :func:`cone_directions`, no other alive cell ``k`` has ``(y_k − y_j)·n > cos φ
    ‖y_k − y_j‖``. One direction at a time, so memory stays O(N²)."""
    n, dim = y.shape
    diff = y[None, :, :] - y[:, None, :]  # (j, k): y_k − y_j
    dist = jnp.sqrt(jnp.sum(diff * diff, axis=-1))
    other = alive[None, :] & alive[:, None] & ~jnp.eye(n, dtype=bool)
    cos_phi = math.cos(math.radians(half_angle))

    def empty(direction):
        inside = other & (diff @ direction > cos_phi * dist)
        return ~jnp.any(inside, axis=1)

    free = jax.lax.map(empty, jnp.asarray(cone_directions(dim), y.dtype))  # (M, N)
    return alive & jnp.any(free, axis=0)


def _cell_forces(y, size, alive, delta, material, capacity: int):
    """The forces on the cells, ``flat ↦ ΔV L`` (N D,) of Eq. (4) over the bonds of the horizon
    measured in ``y`` at ``delta`` (frozen), and the most partners of a cell (above ``capacity``:
    the slots overflowed and bonds are missing)."""
    nbrs = measure_horizon(y, size, alive, delta, material.r0, capacity)
    b = bonds(size, alive, nbrs, material)
    dv = jnp.where(alive, cell_volume(size, material.volume0), 0.0)

    def force(flat):
        return (dv[:, None] * force_density(flat.reshape(y.shape), b, material).L).reshape(-1)

    return force, nbrs.max_count


def stiffness_matrix(y, size, alive, delta, material, capacity: int):
    """``K̃ = −∂(ΔV L)/∂y`` (N D × N D, row-major over cells then components) of the force density
    of Eq. (4) over the bonds of the horizon measured in ``y`` at ``delta`` (frozen), by forward
    differentiation; and the most partners of a cell (above ``capacity``: ``K̃`` misses bonds)."""
    force, max_count = _cell_forces(y, size, alive, delta, material, capacity)
    return -jax.jacfwd(force)(y.reshape(-1)), max_count


def _stretch(y, alive):
    """The uniform isotropic stretch (ε = 1) about the alive cells' centroid: ``u_j = y_j − c``
    on alive cells, 0 elsewhere (N, D)."""
    w = alive.astype(y.dtype)
    c = jnp.sum(w[:, None] * y, axis=0) / jnp.maximum(jnp.sum(w), 1.0)
    return w[:, None] * (y - c)


def _masked_solve(K, rhs, free):
    """``K_ff⁻¹ rhs`` on the ``free`` degrees of freedom (0 elsewhere) by a Cholesky factor of
    ``K_ff`` shifted by :data:`_SHIFT` times its largest diagonal entry, and whether ``K_ff`` is
    stable: the factor exists (no eigenvalue below minus the shift). The shift keeps the zero
    modes of a cell or cluster without bonds to the held cells finite; they carry no energy."""
    f = free.astype(K.dtype)
    shift = _SHIFT * jnp.max(jnp.abs(jnp.diagonal(K)) * f)
    a = K * f[:, None] * f[None, :] + jnp.diag(1.0 - f + shift * f)
    chol = jnp.linalg.cholesky(a)
    stable = jnp.all(jnp.isfinite(chol))
    x = jax.scipy.linalg.cho_solve((jnp.where(stable, chol, jnp.eye(len(f), dtype=K.dtype)), True), f * rhs)
    return f * x, stable


def _relaxed_motion(K, u, held, free):
    """``u`` with its free degrees of freedom relaxed, ``u_f = −K_ff⁺ K_fb u_b``, and whether
    ``K_ff`` is stable (:func:`_masked_solve`)."""
    u_b = jnp.where(held, u, 0.0)
    u_f, stable = _masked_solve(K, -(K @ u_b), free)
    return u_b + u_f, stable


def _free_residual(force, free, material):
    """The largest force on a cell not held, in ``κ ΔV0 / r0`` (as the relaxation's residual)."""
    return jnp.max(jnp.abs(jnp.where(free, force, 0.0))) * material.r0 / (material.kappa * material.volume0)


def _newton(force, x, free, material, tol: float = SETTLED_RESIDUAL, max_steps: int = MAX_NEWTON_STEPS):
    """``x`` (N D,) with its ``free`` degrees of freedom moved towards the equilibrium of ``force``,
    the others held: Newton steps ``force_f(x + Δ) ≈ force_f(x) − K̃_ff Δ = 0``, each cut to move
    no cell by more than ``r0 / 4`` (a step of the linearisation far from its point overshoots),
    until the free forces are below ``tol`` (:func:`_free_residual`) or after ``max_steps``."""
    limit = 0.25 * material.r0

    def unsettled(state):
        i, x = state
        return (i < max_steps) & (_free_residual(force(x), free, material) >= tol)

    def step(state):
        i, x = state
        dx = _masked_solve(-jax.jacfwd(force)(x), force(x), free)[0]
        big = jnp.max(jnp.abs(dx))
        return i + 1, x + dx * jnp.minimum(1.0, limit / jnp.where(big > 0, big, 1.0))

    return jax.lax.while_loop(unsettled, step, (0, x))[1]


def _held(y, size, alive, delta, material, capacity: int):
    """What both the moduli and the virial start from: the cells' forces (:func:`_cell_forces`),
    the outer boundary, the free degrees of freedom (the other alive cells'), the configuration
    with them at the frozen bonds' equilibrium (:func:`_newton`: the simulation stops at its
    tolerance, and a soft mode turns a residual force into a finite displacement), the stretch
    about its centroid (N D,), whether that equilibrium is settled (its free forces below
    :data:`SETTLED_RESIDUAL`) and the most partners of a cell."""
    dim = y.shape[-1]
    force, max_count = _cell_forces(y, size, alive, delta, material, capacity)
    boundary = outer_boundary(y, alive)
    free = jnp.repeat(alive & ~boundary, dim)
    x = _newton(force, y.reshape(-1), free, material)
    u = _stretch(x.reshape(y.shape), alive).reshape(-1)
    settled = _free_residual(force(x), free, material) < SETTLED_RESIDUAL
    return force, boundary, free, x, u, settled, max_count


def population_moduli(y, size, alive, delta, material, capacity: int):
    """The relaxed and Born bulk moduli of one configuration (module docstring: ``M = uᵀ K̃ u /
    (D² V)`` at ε = 1, exact for the quadratic energy) with its held cells, at the equilibrium of
    its frozen bonds (the cells not held brought there by Newton steps, :func:`_held`); NaN
    where the relaxed cells are unstable or fewer than ``D`` cells are held, and both NaN where the
    Newton steps do not settle (below :data:`SETTLED_RESIDUAL` within :data:`MAX_NEWTON_STEPS`). Returns
    ``(Moduli, max_count)``, the latter the most partners of a cell (:func:`stiffness_matrix`)."""
    dim = y.shape[-1]
    force, boundary, free, x, u, settled, max_count = _held(y, size, alive, delta, material, capacity)
    K = -jax.jacfwd(force)(x)
    u_relaxed, stable = _relaxed_motion(K, u, jnp.repeat(boundary, dim), free)
    bonded = alive & jnp.any(K != 0, axis=1).reshape(y.shape).any(axis=1)  # a cell with no intact bond: a zero row
    volume = jnp.sum(jnp.where(bonded, cell_volume(size, material.volume0), 0.0))
    scale = 1.0 / (dim * dim * volume)
    ok = stable & (jnp.sum(boundary) >= dim) & settled
    relaxed = jnp.where(ok, u_relaxed @ (K @ u_relaxed) * scale, jnp.nan)
    born = jnp.where(settled, u @ (K @ u) * scale, jnp.nan)
    return Moduli(relaxed=relaxed, born=born, boundary=boundary, volume=volume), max_count


def boundary_virial(y, size, alive, delta, material, capacity: int, eps):
    """The work rate of the holding forces at a finite stretch ``eps``: from the configuration of
    :func:`population_moduli` (its free cells at equilibrium), the held cells placed at
    ``x_b + ε (x_b − c)``, the others relaxed by :data:`MAX_NEWTON_STEPS` Newton steps of the
    frozen bonds' force (to rounding; not the quadratic model), and ``Σ_b f_b · (x_b − c)`` with
    ``f_b = −ΔV_b L_b`` the force that holds cell ``b``. Its derivative in ε at 0 is the relaxed
    energy's second derivative ``uᵀ K̃ u`` (what :func:`population_moduli` takes), which a finite
    difference checks."""
    force, boundary, free, x, u, _, _ = _held(y, size, alive, delta, material, capacity)
    u_b = jnp.where(jnp.repeat(boundary, y.shape[-1]), u, 0.0)
    x = _newton(force, x + eps * u_b, free, material, tol=0.0)
    return -force(x) @ u_b


def _job_moduli(y, size, alive, delta, inputs: MaterialParams, material: Material, capacity: int):
    """:func:`population_moduli` with the job's force-law constants made from its inputs."""
    return population_moduli(y, size, alive, delta, material_state(inputs, material), capacity)


job_moduli = jax.jit(_job_moduli, static_argnames=("material", "capacity"))
""":func:`population_moduli` compiled, of a job's material ``inputs`` (``E``, ``nu``, ``s_max``,
traced) beside the static ``material`` (``r0``, ``n``): one program per scene shape and slots."""


def stiffness_ratios(result, delta, inputs: MaterialParams, material: Material) -> dict:
    """``stiffness`` and ``stiffness_born`` (J,) of J finished simulations: after death over before
    (module docstring), from ``result``'s ``positions``, ``reference_positions``, ``alive``,
    ``size``, ``initial_size`` and ``status`` where it has one (leading job axis; NaN where a job
    did not converge), each job's ``delta`` (J,) and material ``inputs`` (``None`` fields:
    ``material``'s). A post-processing pass: the
    simulation's compiled program is untouched. The horizon's slots are the default's
    (:func:`jaxpd.model.neighbours.default_capacity`), grown where they overflow."""
    # host copies once: indexing the device arrays job by job would dispatch a slice per field and job
    y, y_ref, size0, size, alive = (
        np.asarray(v)
        for v in (result.positions, result.reference_positions, result.initial_size, result.size, result.alive)
    )
    n_jobs, n = y.shape[:2]
    per_job = lambda v: np.broadcast_to(np.asarray(v, float), (n_jobs,))  # noqa: E731
    deltas = per_job(delta)
    fields = [per_job(v) for v in MaterialParams(*inputs).filled(material)]
    start = default_capacity(n)
    out = {"stiffness": np.full(n_jobs, np.nan), "stiffness_born": np.full(n_jobs, np.nan)}
    done = np.broadcast_to(np.asarray(getattr(result, "status", Status.CONVERGED)) == Status.CONVERGED, (n_jobs,))
    for j in np.flatnonzero(done):  # a simulation without a g has no stiffness either
        job = MaterialParams(*(jnp.asarray(f[j]) for f in fields))
        states = ((y_ref[j], size0[j], np.ones(n, bool)), (y[j], size[j], alive[j]))
        moduli = [_moduli_grown(*s, deltas[j], job, material, start) for s in states]
        out["stiffness"][j] = float(moduli[1].relaxed / moduli[0].relaxed)
        out["stiffness_born"][j] = float(moduli[1].born / moduli[0].born)
    return out


def _moduli_grown(y, size, alive, delta, inputs, material: Material, capacity: int) -> Moduli:
    """:func:`population_moduli` of one configuration, rerun with the slots its horizon needs
    (rounded up to a multiple of 8, so few sizes compile) where they overflow."""
    args = (jnp.asarray(y), jnp.asarray(size), jnp.asarray(alive, bool), delta, inputs)
    moduli, max_count = job_moduli(*args, material, capacity)
    if int(max_count) > capacity:
        moduli, _ = job_moduli(*args, material, min(np.shape(y)[0] - 1, -(-int(max_count) // 8) * 8))
    return moduli
