"""State-based linear peridynamic solid with growth, dual-horizon form (paper Eq. 4, A.3–A.14).

All functions are pure and act on one population over padded neighbour lists
(:mod:`jaxpd.model.neighbours`). Sizes are stored as ``size = 1 + g`` (radius over ``r0``, Eq. 5).
Bonds are *owned*: bond ``(j, k)`` with ``k ∈ H_j`` carries the scalar force state ``t_kj``
of (A.12) computed from ``j``'s dilation and weighted volume; it pulls ``j`` towards ``k`` with
density ``t_kj ΔV_k`` and ``k`` towards ``j`` with ``t_kj ΔV_j`` (tension attracts), which is
Eq. (4) with (A.14). The reaction on ``k`` is found by a gather from ``k``'s own list
(its ``in_dual`` slot for ``j``), never by a scatter.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from .neighbours import Neighbours, gather
from .params import Material, MaterialState

jax.tree_util.register_dataclass(MaterialState)  # its leaves are traced; r0 and n are static (its fields say)

__all__ = [
    "cell_volume",
    "Bonds",
    "bonds",
    "influence",
    "weighted_volume",
    "dilation",
    "force_state",
    "ForceInfo",
    "force_density",
    "split_tiers",
    "tiered_force_density",
    "stiffness_bound",
    "pairwise_stiffness_bound",
    "residual",
    "cell_moduli",
    "substrate_stiffness",
    "substrate_force",
]


def cell_volume(size, volume0):
    """(A.3): ``ΔV_j = (1 + g_j)^n ΔV0`` with ``n = 3``."""
    return size**3 * volume0


class Bonds(NamedTuple):
    """The bonds of one relaxation, frozen with the horizon (docs/model.md, "Horizon timing"): per slot (N, K) the
    partner ``idx`` (clipped; ``valid`` marks real partners), the force-free length ``xi``
    (A.4), and the partner volume ``ΔV_k`` (A.3) where ``k ∈ H_j`` (``own``) and where
    ``k ∈ H'_j`` (``dual``), zero elsewhere. Sizes do not change within a relaxation."""

    idx: jnp.ndarray
    valid: jnp.ndarray
    xi: jnp.ndarray
    own: jnp.ndarray
    dual: jnp.ndarray


def bonds(size, alive, nbrs: Neighbours, material: Material, own_weight=1.0, dual_weight=1.0) -> Bonds:
    """Freeze the bonds of a relaxation from a measured horizon and the cells' sizes.

    (A.4): ``‖ξ_jk‖ = (1 + g_j) r0 + (1 + g_k) r0``; (A.3): ``ΔV_k = (1 + g_k)^3 ΔV0``.
    ``own_weight``/``dual_weight`` (per slot) scale the bonds for the differentiable
    relaxation of the model (:func:`jaxpd.model.weights.relaxation_weights`); 1 in the paper's model."""
    n = size.shape[0]
    valid = (nbrs.idx < n) & gather(alive, nbrs.idx, False) & alive[:, None]
    size_k = gather(size, nbrs.idx, 1.0)
    dv_k = jnp.where(valid, cell_volume(size_k, material.volume0), 0.0)
    return Bonds(
        idx=jnp.minimum(nbrs.idx, n - 1),
        valid=valid,
        xi=(size[:, None] + size_k) * material.r0,
        own=jnp.where(nbrs.in_horizon, dv_k * own_weight, 0.0),
        dual=jnp.where(nbrs.in_dual, dv_k * dual_weight, 0.0),
    )


def influence(e, xi, s_max):
    """(A.5)–(A.7): stretch ``s = e / ‖ξ‖``; influence ``ω = γ = 1`` if ``s < s_max``, else 0."""
    return e < s_max * xi


def weighted_volume(w, xi):
    """(A.8): ``m_j = Σ_{k∈H_j} ω_jk ‖ξ_jk‖² ΔV_k`` with ``w = ω ΔV_k``."""
    return jnp.sum(w * xi * xi, axis=-1)


def _safe_inverse(m):
    ok = m > 0
    return jnp.where(ok, 1.0 / jnp.where(ok, m, 1.0), 0.0)


def dilation(w, xi, e, m, n=3):
    """(A.10): ``θ_j = n / m_j Σ_{k∈H_j} ω_jk ‖ξ_jk‖ e_jk ΔV_k`` (``w = ω ΔV_k``); zero for a
    cell with no bonds."""
    return n * _safe_inverse(m) * jnp.sum(w * xi * e, axis=-1)


def force_state(theta, m, kappa, mu, n=3):
    """(A.11)–(A.12) as two coefficients of the owner: ``t = ω (A ‖ξ‖ + C e)``.

    ``t = n κ θ / m ω ‖ξ‖ + n (n + 2) μ / m ω e^d`` with ``e^d = e − θ ‖ξ‖ / n`` gives
    ``A = (n κ − (n + 2) μ) θ / m`` and ``C = n (n + 2) μ / m``; both zero without bonds."""
    inv_m = _safe_inverse(m)
    return (n * kappa - (n + 2) * mu) * theta * inv_m, n * (n + 2) * mu * inv_m


class ForceInfo(NamedTuple):
    """Net force density ``L`` (N, D) of Eq. (4); per cell the dilation ``theta`` (A.10),
    weighted volume ``m`` (A.8) and bonds ``n_bonds`` (``|H_j|`` with ``ω = 1``); per slot the
    owned force state ``t_own`` (A.12), the partner-owned one ``t_dual`` (A.13) and the current
    distance ``r``."""

    L: jnp.ndarray
    theta: jnp.ndarray
    m: jnp.ndarray
    n_bonds: jnp.ndarray
    t_own: jnp.ndarray
    t_dual: jnp.ndarray
    r: jnp.ndarray


def _norm2(ds):
    """``Σ_i d_i²`` over the components, added in order (``d1*d1 + d2*d2`` in 2-D)."""
    r2 = ds[0] * ds[0]
    for d in ds[1:]:
        r2 = r2 + d * d
    return r2


class _Geometry(NamedTuple):
    """Per slot of a set of bonds: the components ``ds`` of ``y_k − y_j``, the distance ``r``
    and its inverse (0 where there is no direction), the elongation ``e`` (A.9) and the owned and
    dual partner volumes of the intact bonds (A.5–A.7)."""

    ds: tuple
    r: jnp.ndarray
    inv_r: jnp.ndarray
    e: jnp.ndarray
    w_own: jnp.ndarray
    w_dual: jnp.ndarray


def _geometry(y, y_own, b: Bonds, material: Material) -> _Geometry:
    """The bonds ``b`` of the owners at ``y_own`` (one row each) to their partners in ``y``."""
    y_k = y[b.idx]  # (rows, K, D)
    ds = tuple(y_k[..., i] - y_own[:, None, i] for i in range(y.shape[-1]))
    r2 = _norm2(ds)
    nonzero = b.valid & (r2 > 0)
    r = jnp.where(nonzero, jnp.sqrt(jnp.where(nonzero, r2, 1.0)), 0.0)
    inv_r = jnp.where(nonzero, 1.0 / jnp.where(nonzero, r, 1.0), 0.0)
    e = r - b.xi  # (A.9)
    intact = influence(e, b.xi, material.s_max)
    return _Geometry(ds, r, inv_r, e, jnp.where(intact, b.own, 0.0), jnp.where(intact, b.dual, 0.0))


def _owner_state(geo: _Geometry, b: Bonds, n):
    """The owners' weighted volume ``m`` (A.8) and dilation ``θ`` (A.10), one per row."""
    m = weighted_volume(geo.w_own, b.xi)
    return m, dilation(geo.w_own, b.xi, geo.e, m, n)


def _bond_forces(geo: _Geometry, b: Bonds, a_own, c_own, a, c):
    """Eq. (4) over the rows of ``b``: the owned state ``t_own`` from the owners' coefficients
    (``a_own``, ``c_own``, one per row), the dual one ``t_dual`` from the partners' (gathered from
    ``a``, ``c`` of every cell), and the net force density ``L`` of each row."""
    t_own = jnp.where(geo.w_own > 0, a_own[:, None] * b.xi + c_own[:, None] * geo.e, 0.0)
    ac_k = jnp.stack([a, c], axis=-1)[b.idx]  # the partner's (A, C): its state for the bond it owns
    t_dual = jnp.where(geo.w_dual > 0, ac_k[..., 0] * b.xi + ac_k[..., 1] * geo.e, 0.0)
    coef = (geo.w_own * t_own + geo.w_dual * t_dual) * geo.inv_r
    return t_own, t_dual, jnp.stack([jnp.sum(coef * d, axis=-1) for d in geo.ds], axis=-1)


def force_density(y, b: Bonds, material: Material) -> ForceInfo:
    """Eq. (4): ``L_j = Σ_{k∈H'_j} f_jk ΔV_k − Σ_{k∈H_j} f_kj ΔV_k`` with (A.9)–(A.14).

    A bond ``k ∈ H_j`` pulls ``j`` towards ``k`` with ``t_kj ΔV_k`` (owner ``j``'s state), a bond
    ``j ∈ H_k`` with ``t_jk ΔV_k`` (owner ``k``'s state, gathered). Tension attracts. Safe at
    zero distance (no direction, no NaN in values or gradients) and for cells with no bonds.
    Coordinates are handled one component at a time, which XLA vectorises far better; the
    partners' positions and their two force-state coefficients are gathered once each (two
    gathers per slot, the cost that dominates on a CPU). Positions (N, D), D = 2 or 3 (static):
    the law is the same in both (the constitutive dimension ``n = 3``). The relaxation's loop
    computes the same ``L`` from the same helpers over two tiers of slots
    (:func:`tiered_force_density`)."""
    n = material.n
    geo = _geometry(y, y, b, material)
    m, theta = _owner_state(geo, b, n)
    a, c = force_state(theta, m, material.kappa, material.mu, n)
    t_own, t_dual, L = _bond_forces(geo, b, a, c, a, c)
    return ForceInfo(
        L=L,
        theta=theta,
        m=m,
        n_bonds=jnp.sum(geo.w_own > 0, axis=-1).astype(jnp.int32),
        t_own=t_own,
        t_dual=t_dual,
        r=geo.r,
    )


class Tiers(NamedTuple):
    """The bonds of a relaxation in two tiers (:func:`split_tiers`): ``main`` the first slots of
    every cell (N, K1), ``rows`` (M,) the cells with a partner beyond them (sentinel N), and
    ``crowd`` the whole rows (M, K) of those cells."""

    main: Bonds
    rows: jnp.ndarray
    crowd: Bonds


def split_tiers(b: Bonds, main_slots: int, crowd_rows: int) -> tuple[Tiers, jax.Array]:
    """``b`` (N, K) as :class:`Tiers` of ``main_slots`` slots for every cell and ``crowd_rows``
    whole rows for the crowded cells, and whether every crowded cell found a row."""
    n = b.idx.shape[0]
    beyond = jnp.any(b.valid[:, main_slots:], axis=1)
    rows = jnp.nonzero(beyond, size=crowd_rows, fill_value=n)[0].astype(jnp.int32)
    safe = jnp.minimum(rows, n - 1)
    main = Bonds(*(a[:, :main_slots] for a in b))
    crowd = Bonds(*(a[safe] for a in b))
    return Tiers(main, rows, crowd), jnp.sum(beyond) <= crowd_rows


def tiered_force_density(y, t: Tiers, material: Material):
    """``force_density(y, b, material).L`` for the bonds ``b`` split into ``t``: every cell's
    main slots, and the crowded cells' whole rows, whose sums replace theirs. Empty slots add
    nothing, so a cell whose partners fit in the main slots has the sums of its whole row."""
    n = material.n
    safe = jnp.minimum(t.rows, y.shape[0] - 1)
    main = _geometry(y, y, t.main, material)
    crowd = _geometry(y, y[safe], t.crowd, material)
    set_rows = lambda every, crowded: every.at[t.rows].set(crowded, mode="drop")  # noqa: E731
    m, theta = (set_rows(*v) for v in zip(_owner_state(main, t.main, n), _owner_state(crowd, t.crowd, n)))
    a, c = force_state(theta, m, material.kappa, material.mu, n)
    L = _bond_forces(main, t.main, a, c, a, c)[2]
    return set_rows(L, _bond_forces(crowd, t.crowd, a[safe], c[safe], a, c)[2])


def _intact_bonds(info: ForceInfo, b: Bonds, material: Material):
    """What both stiffness bounds need: the distance (1 where it is 0), the owned and dual
    partner volumes of the intact bonds (A.5–A.7) and ``1/m`` (0 without bonds)."""
    intact = influence(info.r - b.xi, b.xi, material.s_max) & b.valid
    return (
        jnp.where(info.r > 0, info.r, 1.0),
        jnp.where(intact, b.own, 0.0),
        jnp.where(intact, b.dual, 0.0),
        _safe_inverse(info.m),
    )


def stiffness_bound(y, info: ForceInfo, b: Bonds, material: Material):
    """Gershgorin bound ``max_i Σ_(k,l) |K_(j,i),(k,l)|`` on the stiffness ``K = −∂L/∂y`` of the
    force density, per cell; adaptive dynamic relaxation uses ``λ_jj = ¼`` of it.

    A bond ``b`` at ``j`` with owner ``o`` adds ``w_b t_b û_b`` to ``L_j`` (``w_b`` the partner
    volume). Its state (A.12) depends on every elongation of ``o``'s horizon,
    ``∂t_b/∂e_c = C_o δ_bc + B_o ξ_b ξ_c ΔV_c`` with ``C = n(n+2)μ/m`` and
    ``B = (nκ − (n+2)μ) n/m²``, and ``Σ_(k,l) |∂e_c/∂y_(k,l)| = 2 |û_c|₁``; the turning of the
    bond adds ``|t_b| · 2 (1 − û_i² + Σ_{l≠i} |û_i û_l|) / r`` (2-D: ``|û_1 û_2|``). Evaluated
    at the start of a relaxation; positions (N, D), D = 2 or 3."""
    n, kappa, mu = material.n, material.kappa, material.mu
    r_safe, w_own, w_dual, inv_m = _intact_bonds(info, b, material)
    us = [jnp.where(info.r > 0, (y[b.idx, i] - y[:, None, i]) / r_safe, 0.0) for i in range(y.shape[-1])]
    l1 = jnp.abs(us[0])
    for u in us[1:]:
        l1 = l1 + jnp.abs(u)
    c = n * (n + 2) * mu * inv_m
    s_own = jnp.sum(w_own * b.xi * l1, axis=-1)  # Σ_c ξ_c ΔV_c |û_c|₁ over the owner's bonds
    coupled = jnp.abs(n * kappa - (n + 2) * mu) * n * inv_m * inv_m * s_own
    elastic = 2.0 * (
        w_own * (c[:, None] * l1 + coupled[:, None] * b.xi) + w_dual * (c[b.idx] * l1 + coupled[b.idx] * b.xi)
    )
    turning = 2.0 * (w_own * jnp.abs(info.t_own) + w_dual * jnp.abs(info.t_dual)) / r_safe
    if len(us) == 2:
        u1, u2 = us
        cross = jnp.abs(u1 * u2)
        row1 = jnp.sum(jnp.abs(u1) * elastic + turning * (1.0 - u1 * u1 + cross), axis=-1)
        row2 = jnp.sum(jnp.abs(u2) * elastic + turning * (1.0 - u2 * u2 + cross), axis=-1)
        return jnp.maximum(row1, row2)
    # D = 3: row i of |I − û ûᵀ| sums to 1 − û_i² + |û_i| Σ_{l≠i} |û_l|
    rows = [
        jnp.sum(jnp.abs(u) * elastic + turning * (1.0 - u * u + jnp.abs(u) * (l1 - jnp.abs(u))), axis=-1) for u in us
    ]
    return jnp.maximum(jnp.maximum(rows[0], rows[1]), rows[2])


def pairwise_stiffness_bound(y, info: ForceInfo, b: Bonds, material: Material):
    """A per-bond bound on the stiffness of the force density, per cell (``λ_jj = ¼`` of it):
    with ``A_j = n(n+2)μ/m_j``, ``B_j = n|nκ − (n+2)μ|/m_j²`` and ``S_j = Σ_l ω ξ_jl ΔV_l``, every
    intact bond of owner ``j`` and partner ``k`` adds ``k_jk = 2ω(A_j + B_j ‖ξ_jk‖ S_j) + 2|t_kj|/r``
    times the other end's volume to both ends. It bounds the same matrix as
    :func:`stiffness_bound` without its per-component geometry (so it may be smaller or larger
    cell by cell); ``Settings.density_rule = "pairwise"`` selects it."""
    n, kappa, mu = material.n, material.kappa, material.mu
    r_safe, w_own, w_dual, inv_m = _intact_bonds(info, b, material)
    a = n * (n + 2) * mu * inv_m
    bb = n * jnp.abs(n * kappa - (n + 2) * mu) * inv_m * inv_m
    s_sum = jnp.sum(w_own * b.xi, axis=-1)
    coef = jnp.stack([a, bb, s_sum], axis=-1)[b.idx]  # the partner's (A, B, S)
    own = 2.0 * (a[:, None] + bb[:, None] * b.xi * s_sum[:, None]) + 2.0 * jnp.abs(info.t_own) / r_safe
    dual = 2.0 * (coef[..., 0] + coef[..., 1] * b.xi * coef[..., 2]) + 2.0 * jnp.abs(info.t_dual) / r_safe
    return jnp.sum(w_own * own + w_dual * dual, axis=-1)


def residual(L, size, alive, material: Material, radius=None):
    """Convergence measure of a relaxation: ``max_j ‖ΔV_j L_j‖ r0 / (κ ΔV0)`` over alive cells
    (force on a cell, made dimensionless with the bulk modulus and the reference cell). With the
    cells' own radii ``radius`` (ρ, over ``r0``) each cell's force is made dimensionless with its
    own reference cell, ``/ ρ_j²`` (a force scales with an area), so the tolerance means the same
    for a tissue of any cell size; ``None``: no arithmetic, the paper's measure."""
    force = cell_volume(size, material.volume0)[:, None] * L
    norm = jnp.sqrt(jnp.sum(force * force, axis=-1))
    if radius is not None:
        norm = norm / (radius * radius)
    scale = material.r0 / (material.kappa * material.volume0)
    return jnp.max(jnp.where(alive, norm, 0.0)) * scale


def cell_moduli(material, factor) -> MaterialState:
    """The constants of (A.12) with each cell's own moduli: κ and μ of ``material`` times
    ``factor`` (N,), the cell's factor on E (both are proportional to E, at the job's ν);
    ``s_max``, ``r0`` and ``n`` the job's. :func:`force_density` and both stiffness bounds are
    elementwise in κ and μ (a partner's are gathered with its coefficients), so they take it."""
    return MaterialState(
        kappa=material.kappa * factor, mu=material.mu * factor, s_max=material.s_max, r0=material.r0, n=material.n
    )


def substrate_stiffness(adhesion, material):
    """Each cell's spring to the substrate, ``a_j κ / r0²`` (``adhesion`` a (N,), in units of
    κ/r0² of the job's ``material``): the diagonal it adds to the stiffness, which the
    fictitious density's bound must include."""
    return adhesion * (material.kappa / (material.r0 * material.r0))


def substrate_force(y, anchor, adhesion, material):
    """The force density of the springs that tie each cell to its ``anchor`` (N, D), the
    reference positions X: ``−a_j (κ / r0²) (y_j − X_j)`` (:func:`substrate_stiffness`)."""
    return -substrate_stiffness(adhesion, material)[:, None] * (y - anchor)
