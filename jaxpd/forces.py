"""State-based linear peridynamic solid with growth, dual-horizon form (paper Eq. 4, A.3–A.14).

All functions are pure and act on one population over padded neighbour lists
(:mod:`jaxpd.neighbours`). Sizes are stored as ``size = 1 + g`` (radius over ``r0``, Eq. 5).
Bonds are *owned*: bond ``(j, k)`` with ``k ∈ H_j`` carries the scalar force state ``t_kj``
of (A.12) computed from ``j``'s dilation and weighted volume; it pulls ``j`` towards ``k`` with
density ``t_kj ΔV_k`` and ``k`` towards ``j`` with ``t_kj ΔV_j`` (tension attracts), which is
Eq. (4) with (A.14). The reaction on ``k`` is found by a gather from ``k``'s own list
(its ``in_dual`` slot for ``j``), never by a scatter.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from .neighbours import Neighbours, gather
from .params import Material

__all__ = [
    "cell_volume",
    "BondGeometry",
    "bond_geometry",
    "influence",
    "weighted_volume",
    "dilation",
    "force_state",
    "ForceInfo",
    "force_density",
    "stiffness_bound",
    "residual",
]


def cell_volume(size, volume0):
    """(A.3): ``ΔV_j = (1 + g_j)^n ΔV0`` with ``n = 3``."""
    return size**3 * volume0


class BondGeometry(NamedTuple):
    """Per slot (N, K): unit vector ``unit`` from ``j`` to ``k`` (zero if coincident), current
    distance ``r``, force-free length ``xi`` (A.4), elongation ``e`` (A.9), partner volume
    ``dv_k``, and ``valid`` (a real, alive partner)."""

    unit: jnp.ndarray
    r: jnp.ndarray
    xi: jnp.ndarray
    e: jnp.ndarray
    dv_k: jnp.ndarray
    valid: jnp.ndarray


def bond_geometry(y, size, alive, nbrs: Neighbours, material: Material) -> BondGeometry:
    """(A.4) ``‖ξ_jk‖ = (1 + g_j) r0 + (1 + g_k) r0`` and (A.9) ``e_jk = ‖y_k − y_j‖ − ‖ξ_jk‖``.

    Safe at zero distance: the direction is zero there, and no NaN reaches values or gradients."""
    idx = nbrs.idx
    valid = (idx < y.shape[0]) & gather(alive, idx, False) & alive[:, None]
    vec = gather(y, idx) - y[:, None, :]
    r2 = jnp.sum(vec * vec, axis=-1)
    nonzero = valid & (r2 > 0)
    r = jnp.where(nonzero, jnp.sqrt(jnp.where(nonzero, r2, 1.0)), 0.0)
    unit = jnp.where(nonzero[..., None], vec / jnp.where(nonzero, r, 1.0)[..., None], 0.0)
    size_k = gather(size, idx, 1.0)
    xi = (size[:, None] + size_k) * material.r0
    dv_k = jnp.where(valid, cell_volume(size_k, material.volume0), 0.0)
    return BondGeometry(unit=unit, r=r, xi=xi, e=r - xi, dv_k=dv_k, valid=valid)


def influence(geom: BondGeometry, member, s_max):
    """(A.5)–(A.7): stretch ``s = e / ‖ξ‖``; the influence ``ω = γ = 1`` if ``s < s_max``, else 0,
    restricted to the slots where ``member`` holds (a horizon or dual-horizon flag)."""
    s = geom.e / geom.xi
    return jnp.where(member & geom.valid & (s < s_max), 1.0, 0.0)


def weighted_volume(w, xi, dv_k):
    """(A.8): ``m_j = Σ_{k∈H_j} ω_jk ‖ξ_jk‖² ΔV_k``."""
    return jnp.sum(w * xi * xi * dv_k, axis=-1)


def _safe_inverse(m):
    ok = m > 0
    return jnp.where(ok, 1.0 / jnp.where(ok, m, 1.0), 0.0)


def dilation(w, xi, e, dv_k, m, n=3):
    """(A.10): ``θ_j = n / m_j Σ_{k∈H_j} ω_jk ‖ξ_jk‖ e_jk ΔV_k``; zero for a cell with no bonds."""
    return n * _safe_inverse(m) * jnp.sum(w * xi * e * dv_k, axis=-1)


def force_state(theta, m, w, xi, e, kappa, mu, n=3):
    """(A.11)–(A.12): ``t = n κ θ / m ω ‖ξ‖ + n (n + 2) μ / m ω e^d`` with the deviatoric
    elongation ``e^d = e − θ ‖ξ‖ / n``. ``theta`` and ``m`` are the owner's (broadcast over
    slots); zero where the owner has no bonds."""
    inv_m = _safe_inverse(m)
    e_dev = e - theta * xi / n
    return w * inv_m * (n * kappa * theta * xi + n * (n + 2) * mu * e_dev)


class ForceInfo(NamedTuple):
    """Net force density ``L`` (N, 2) of Eq. (4) and, per cell, dilation ``theta`` (A.10),
    weighted volume ``m`` (A.8), bonds ``n_bonds`` (|H_j| with ω = 1); per slot the owned force
    state ``t_own`` (A.12) and the partner-owned one ``t_dual`` (A.13)."""

    L: jnp.ndarray
    theta: jnp.ndarray
    m: jnp.ndarray
    n_bonds: jnp.ndarray
    t_own: jnp.ndarray
    t_dual: jnp.ndarray
    geom: BondGeometry


def force_density(y, size, alive, nbrs: Neighbours, material: Material) -> ForceInfo:
    """Eq. (4): ``L_j = Σ_{k∈H'_j} f_jk ΔV_k − Σ_{k∈H_j} f_kj ΔV_k`` with (A.12)–(A.14).

    Removed cells (``alive`` false) neither feel nor exert force."""
    n = material.n
    geom = bond_geometry(y, size, alive, nbrs, material)
    w_own = influence(geom, nbrs.in_horizon, material.s_max)
    w_dual = influence(geom, nbrs.in_dual, material.s_max)
    m = weighted_volume(w_own, geom.xi, geom.dv_k)
    theta = dilation(w_own, geom.xi, geom.e, geom.dv_k, m, n)
    kappa, mu = material.kappa, material.mu
    t_own = force_state(theta[:, None], m[:, None], w_own, geom.xi, geom.e, kappa, mu, n)
    theta_k = gather(theta, nbrs.idx)
    m_k = gather(m, nbrs.idx)
    t_dual = force_state(theta_k, m_k, w_dual, geom.xi, geom.e, kappa, mu, n)
    L = jnp.sum(((t_own + t_dual) * geom.dv_k)[..., None] * geom.unit, axis=1)
    return ForceInfo(
        L=L, theta=theta, m=m, n_bonds=jnp.sum(w_own, axis=-1).astype(jnp.int32),
        t_own=t_own, t_dual=t_dual, geom=geom,
    )


def stiffness_bound(info: ForceInfo, nbrs: Neighbours, material: Material):
    """Gershgorin bound on the stiffness ``K = −∂L/∂y`` of the force density, per cell.

    For a bond owned by ``o`` the state (A.12) depends on every elongation of ``o``'s horizon:
    ``∂t_b/∂e_c = n(n+2)μ/m δ_bc + n(nκ − (n+2)μ)/m² ξ_b ξ_c ΔV_c``; each elongation depends on
    two positions through a unit vector (row sums ≤ 2√2), and the turning of the bond adds the
    geometric stiffness ``|t| / r``. Summed over all bonds at ``j`` (owned and dual) this bounds
    ``Σ_k |K_jk|`` row by row; adaptive dynamic relaxation uses ``λ_jj ≥ ¼ Σ_k |K_jk|``."""
    n, kappa, mu = material.n, material.kappa, material.mu
    geom = info.geom
    w_own = influence(geom, nbrs.in_horizon, material.s_max)
    w_dual = influence(geom, nbrs.in_dual, material.s_max)
    inv_m = _safe_inverse(info.m)
    # Σ_c ξ_c ΔV_c over the owner's bonds
    s_own = jnp.sum(w_own * geom.xi * geom.dv_k, axis=-1)
    a = n * (n + 2) * mu * inv_m
    b = jnp.abs(n * kappa - (n + 2) * mu) * n * inv_m * inv_m
    own = w_own * (a[:, None] + b[:, None] * geom.xi * s_own[:, None])
    a_k, b_k, s_k = (gather(v, nbrs.idx) for v in (a, b, s_own))
    dual = w_dual * (a_k + b_k * geom.xi * s_k)
    r_safe = jnp.where(geom.r > 0, geom.r, 1.0)
    geometric = (jnp.abs(info.t_own) + jnp.abs(info.t_dual)) / r_safe * (geom.r > 0)
    row = jnp.sum(geom.dv_k * (own + dual + geometric), axis=-1)
    return 0.25 * 2.0 * jnp.sqrt(2.0) * row


def residual(L, size, alive, material: Material):
    """Convergence measure of a relaxation: ``max_j ‖ΔV_j L_j‖ r0 / (κ ΔV0)`` over alive cells
    (force on a cell, made dimensionless with the bulk modulus and the reference cell)."""
    force = cell_volume(size, material.volume0)[:, None] * L
    norm = jnp.sqrt(jnp.sum(force * force, axis=-1))
    scale = material.r0 / (material.kappa * material.volume0)
    return jnp.max(jnp.where(alive, norm, 0.0)) * scale
