"""Implicit derivatives of the death process (``Settings.derivatives``; docs/calibration.md).

At every converged equilibrium the tangent ``ẏ* = −J⁻¹ L̇`` is carried forward along δ, α, β
and Poisson's ratio ν (:func:`equilibrium_tangent`); at the end :func:`growth_derivative` turns the
tangents of the reference and the last equilibrium into ``∂g/∂(δ, α, β, ν)`` of Eq. (12). ADR's damping and
density are algorithmic and held constant under differentiation.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ..model.deformation import population_growth
from ..model.forces import bonds, force_density
from ..model.neighbours import Neighbours
from ..model.params import MaterialParams, Settings, material_state
from ..model.status import Status
from ..model.weights import cell_alpha, relaxation_weights
from .mechanics import cell_material, with_substrate
from .state import N_DIRECTIONS, Lane

__all__ = ["equilibrium_tangent", "growth_derivative"]


def equilibrium_tangent(s: Lane, settings: Settings):
    """``ẏ* = −J⁻¹ L̇`` at the converged equilibrium ``y*`` of the running relaxation: ``J = ∂L/∂y``
    with the bonds frozen, ``L̇`` the change of the force density when the relaxation's inputs
    (sizes, the configuration and sizes its horizon was measured in, α, δ, and ν through κ and
    μ of (A.12), and the reference the substrate's springs pull to, with ``adhesion``) move along
    each direction. Least squares, so rigid-body modes (which leave ``det F`` unchanged) get the
    minimum-norm answer. Returns ``(ẏ* (P, N, D), floppy modes)``."""
    const, (n, dim) = s.const, s.y.shape
    inputs = MaterialParams(*(const.material or MaterialParams().filled(settings.material)))
    flags = Neighbours(
        idx=jnp.where(s.bonds.valid, s.bonds.idx, n),
        in_horizon=s.bonds.own > 0,
        in_dual=s.bonds.dual > 0,
        overflow=jnp.asarray(False),
        max_count=jnp.asarray(0),
    )

    def forces(y, size, size_meas, y_meas, alpha, delta, nu, *y_ref):
        c = const._replace(alpha=alpha, delta=delta)
        mat = material_state(inputs._replace(nu=nu), settings.material)
        a = cell_alpha(c.alpha, c.shrink)
        w_own, w_dual = relaxation_weights(y_meas, size, size_meas, flags, c.dying, a, c.delta, settings, c.radius)
        L = force_density(y, bonds(size, s.alive, flags, mat, w_own, w_dual), cell_material(mat, c, s.phase)).L
        return L if not y_ref else with_substrate(L, y, y_ref[0], c, s.phase, s.alive, mat)

    anchored = const.adhesion is not None  # the springs' reference: an input only with adhesion
    args = (s.y, s.size, s.size_meas, s.adr.y_start, const.alpha, const.delta, jnp.asarray(inputs.nu, s.y.dtype))
    args = (*args, s.y_ref) if anchored else args
    t = s.tangent
    eye = jnp.eye(N_DIRECTIONS, dtype=s.y.dtype)

    def rhs(p):
        tangents = (jnp.zeros_like(s.y), t.size[p], t.size_meas[p], t.y_meas[p], eye[p, 1], eye[p, 0], eye[p, 3])
        tangents = (*tangents, t.y_ref[p]) if anchored else tangents
        return jax.jvp(forces, args, tangents)[1].reshape(-1)

    b = jnp.stack([rhs(p) for p in range(N_DIRECTIONS)], axis=1)  # (D N, P)
    jac = jax.jacfwd(lambda y: forces(y, *args[1:]).reshape(-1))(s.y).reshape(dim * n, dim * n)
    u, sv, vt = jnp.linalg.svd(jac)
    nonzero = sv > 1e-9 * sv[0]
    ydot = vt.T @ (jnp.where(nonzero, 1.0 / jnp.where(nonzero, sv, 1.0), 0.0)[:, None] * (u.T @ -b))
    # zero modes beyond the D per removed cell and the D (D + 1) / 2 rigid-body modes of the
    # population (3 in 2-D, 6 in 3-D)
    floppy = jnp.maximum(jnp.sum(~nonzero) - dim * jnp.sum(~s.alive) - dim * (dim + 1) // 2, 0).astype(jnp.int32)
    return ydot.T.reshape(N_DIRECTIONS, n, dim), floppy


def growth_derivative(y_ref, y, alive, tangent_ref, tangent_y, status, settings: Settings, dtype):
    """``(∂g/∂δ, ∂g/∂α, ∂g/∂β, ∂g/∂ν)`` per job (leading axis) from the carried equilibrium
    derivatives of the reference and the last equilibrium: the jvp of Eq. (12). NaN when not
    requested or where ``g`` is undefined."""
    n_jobs = y.shape[0]
    if not settings.derivatives:
        return jnp.full((n_jobs, N_DIRECTIONS), jnp.nan, dtype)

    def one(y_ref, y, alive, t_ref, t_y):
        g = lambda a, b: population_growth(a, b, alive).g  # noqa: E731
        return jnp.stack([jax.jvp(g, (y_ref, y), (t_ref[p], t_y[p]))[1] for p in range(N_DIRECTIONS)])

    dg = jax.vmap(one)(y_ref, y, alive, tangent_ref, tangent_y)
    return jnp.where((status == Status.CONVERGED)[:, None], dg, jnp.nan)
