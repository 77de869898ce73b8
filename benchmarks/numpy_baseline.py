"""A careful plain serial NumPy implementation of jaxpd's model: the baseline a user would write.

Same model and algorithm as :func:`jaxpd.simulate` (docs/model.md), one simulation at a time in
one process, float64, with a Python loop over relaxation iterations and load steps:

- force law: the state-based linear peridynamic solid with growth, dual-horizon form
  (Eq. 4, A.3–A.14);
- horizon (Eqs. 1–3) measured once per load step (dense N×N distances) in the relaxed
  configuration with the sizes *before* the increment, frozen while relaxing, measured once more
  before the final relaxation;
- adaptive dynamic relaxation (Kilic & Madenci 2010, ``Δt = 1``) with the Gershgorin bound of
  ``jaxpd.model.forces.stiffness_bound`` (computed once per relaxation) as fictitious density, adaptive
  damping below ``C_MAX``, and the residual criterion ``max_j ‖ΔV_j L_j‖ r0 / (κ ΔV0) < tol``
  checked before every step;
- load steps GROW (Eq. 8 in ``growth_steps`` equal parts) → DEATH (shrink
  ``1 + g ← max((1 + g)(1 + g_inc), α)``, relax, remove ``1 + g ≤ α``) → FINAL;
- population growth from the deformation gradient of Eq. (11) over the survivors (Eq. 12).

Data layout: no padding. The frozen bonds of a relaxation are a flat list of directed pairs
``(j, k)`` (sorted by ``j``; ``rev`` indexes the pair ``(k, j)``), and the loop works on flat
position, velocity and force arrays (``y.ravel()``), so that every per-iteration operation is a
1-D gather, an elementwise ufunc or an ``np.bincount`` over the pairs. Everything that is
constant while the bonds are frozen (force-free lengths, partner volumes, the weighted volumes
``m`` of A.8, products of constants) is computed once per relaxation; as long as no bond reaches
the critical stretch, an iteration computes only the bond vectors, lengths, elongations,
dilatations, force states, the pair forces and their sums per cell, the residual and the ADR
update. A bond at or above the critical stretch (or two coincident cells) sends that iteration
through the general force routine. The arithmetic is that of the general routine, term by term.

No JAX and no jaxpd is imported: the material constants, the settings, the lattice and the noise
draws are defined here; :func:`hex_lattice` and :func:`draw_noise` give bit-identical positions
and noise to ``jaxpd.model.scene``. :func:`simulate_numpy` also accepts jaxpd's ``Params``, ``Noise``
and ``Settings`` (it reads their fields by name).

Agreement with jaxpd is limited by the solver, not the model: the adaptive damping of ADR is
dominated by the few components whose velocity passes through zero (``K¹_ii ∝ 1/v_i``), so a
rounding difference of one ulp grows to ~1e-4 μm within a relaxation, and each code stops at
``tol`` at a slightly different point. Per seed, g then agrees to ~1e-8–1e-5 at the default
``tol = 1e-7`` (jaxpd differs from itself by as much under a rigid translation or a relabelling
of the cells), iteration counts to a few per cent; load steps, removals and statuses agree.

Run ``python -m benchmarks.numpy_baseline`` for three seeds at (δ, α, β) = (1.08, 0.5, 0.5).
"""

from __future__ import annotations

if __name__ == "__main__" and not __package__:  # run as a file: its imports name the package
    raise SystemExit("run it from the repository root as: python -m benchmarks.numpy_baseline")

import dataclasses
import math
import sys
import time
from typing import NamedTuple

import numpy as np

__all__ = ["simulate_numpy", "Material", "Params", "Settings", "Noise", "draw_noise", "hex_lattice", "C_MAX"]

C_MAX = 1.999  # the adaptive damping coefficient stays strictly below 2 (jaxpd.solve.adr.C_MAX)


# --------------------------------------------------------------------------- constants, parameters, scene


@dataclasses.dataclass(frozen=True)
class Material:
    """Table A.1: Young's modulus ``E`` (kPa), Poisson ratio ``nu``, cell radius ``r0`` (μm),
    critical stretch ``s_max``; ``n = 3`` is the dimension of the constitutive law."""

    E: float = 1.0
    nu: float = 0.45
    r0: float = 5.0
    s_max: float = 1.15
    n: int = 3

    @property
    def kappa(self) -> float:
        """Bulk modulus ``E / (3 (1 - 2ν))``."""
        return self.E / (3.0 * (1.0 - 2.0 * self.nu))

    @property
    def mu(self) -> float:
        """Shear modulus ``E / (2 (1 + ν))``."""
        return self.E / (2.0 * (1.0 + self.nu))

    @property
    def volume0(self) -> float:
        """Reference cell volume ``ΔV0 = 4/3 π r0³`` of (A.3)."""
        return 4.0 / 3.0 * math.pi * self.r0**3


class Params(NamedTuple):
    """Horizon factor ``delta`` (Eq. 1), shrinkage ``alpha`` (Eq. 7), initial size spread ``beta`` (Eq. 8)."""

    delta: float = 1.08
    alpha: float = 0.5
    beta: float = 0.5


@dataclasses.dataclass(frozen=True)
class Settings:
    """Shrink increment ``g_inc`` (Eq. 6), residual tolerance ``tol``, iteration cap of one
    relaxation, ``growth_steps`` increments of Eq. (8), ``rings`` of the default lattice, and the
    ``density_margin`` on the Gershgorin bound of the fictitious density."""

    g_inc: float = -0.02
    tol: float = 1e-7
    max_iterations: int = 100_000
    growth_steps: int = 5
    rings: int = 5
    density_margin: float = 1.5
    material: Material = Material()


class Noise(NamedTuple):
    """Aleatoric noise of one seed: ``omega`` (N,) the U(0, 1) draws of Eq. (8), ``dying`` (N,) bool."""

    omega: np.ndarray
    dying: np.ndarray


def hex_lattice(rings: int = 5, r0: float = 5.0) -> np.ndarray:
    """Hexagonal lattice of spacing ``2 r0`` (cells touching), ``rings`` rings around the origin,
    ordered by ring (as ``jaxpd.model.packing.hex_lattice``). Returns float64 positions (N, 2) in μm."""
    if isinstance(rings, bool) or not isinstance(rings, (int, np.integer)) or rings < 1:
        raise ValueError(f"rings must be an integer >= 1, got {rings!r}")
    a = 2.0 * r0
    pts = []
    for q in range(-rings, rings + 1):
        for r in range(max(-rings, -q - rings), min(rings, -q + rings) + 1):
            pts.append((a * (q + r / 2.0), a * (r * np.sqrt(3.0) / 2.0)))
    pts = np.asarray(pts, dtype=np.float64)
    order = np.lexsort((np.arctan2(pts[:, 1], pts[:, 0]), np.round(np.hypot(*pts.T), 6)))
    return pts[order]


def draw_noise(seed: int, n_cells: int, d: float) -> Noise:
    """ω(r) for seed ``seed`` (as ``jaxpd.model.scene.draw_noise``, NumPy's PCG64): per-cell U(0, 1)
    draws for Eq. (8) and a random dying subset of ``round(d N)`` cells."""
    d = float(d)
    if not (0.0 <= d <= 1.0):
        raise ValueError(f"d (fraction of dying cells) must lie in [0, 1], got {d}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    rng = np.random.default_rng(np.random.SeedSequence(int(seed)))
    omega = rng.uniform(0.0, 1.0, size=n_cells)
    dying = np.zeros(n_cells, dtype=bool)
    dying[rng.permutation(n_cells)[: int(round(d * n_cells))]] = True
    return Noise(omega=omega, dying=dying)


def _check_settings(settings) -> None:
    m = settings.material
    if not (-1.0 < settings.g_inc < 0.0):
        raise ValueError(f"g_inc must lie in (-1, 0), got {settings.g_inc}")
    if not settings.tol > 0:
        raise ValueError(f"tol must be > 0, got {settings.tol}")
    for name in ("max_iterations", "growth_steps", "rings"):
        value = getattr(settings, name)
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
    if not settings.density_margin >= 1.0:
        raise ValueError(f"density_margin must be >= 1, got {settings.density_margin}")
    if m.n != 3 or not (m.r0 > 0 and m.s_max > 0 and m.kappa > 0 and m.mu > 0):
        raise ValueError(f"invalid material {m}")


# --------------------------------------------------------------------------- model, Eqs. 1–8


def initial_growth(omega, beta):
    """Eq. (8): ``g0 = (ω β + 1)^(1/3) − 1`` with ``ω ~ U(0, 1)``."""
    return np.cbrt(omega * beta + 1.0) - 1.0


def cell_volume(size, volume0):
    """(A.3): ``ΔV_j = (1 + g_j)^3 ΔV0`` with ``size = 1 + g``."""
    return size**3 * volume0


def measure_horizon(y, size, alive, delta, r0):
    """Eqs. (1)–(2): ``H[j, k] = (k ∈ H_j) = ‖y_k − y_j‖ < δ*_j`` with ``δ*_j = 2 (1 + g_j) δ r0``,
    among alive cells. The dual horizon (Eq. 3) is the transpose, ``k ∈ H'_j ⇔ H[k, j]``."""
    diff = y[None, :, :] - y[:, None, :]
    dist2 = np.sum(diff * diff, axis=-1)
    reach = 2.0 * size * delta * r0
    pair_ok = alive[:, None] & alive[None, :] & ~np.eye(len(y), dtype=bool)
    return pair_ok & (dist2 < (reach * reach)[:, None])


# --------------------------------------------------------------------------- bonds and forces, Eq. 4, A.3–A.14


class Bonds(NamedTuple):
    """The bonds of one relaxation, frozen while it runs: every ordered pair ``(j, k)`` of cells
    with ``k ∈ H_j ∪ H'_j`` (Eqs. 2–3), sorted by ``j`` then ``k``. Per pair: ``j``, ``k``,
    ``rev`` (the index of the pair ``(k, j)``), ``own`` (``k ∈ H_j``: ``j`` owns the bond, float
    0/1), force-free length ``xi`` (A.4) and partner volume ``dv_k`` (A.3); ``n_cells``."""

    j: np.ndarray
    k: np.ndarray
    rev: np.ndarray
    own: np.ndarray
    xi: np.ndarray
    dv_k: np.ndarray
    n_cells: int


def make_bonds(size, H, material):
    """Bond list of a relaxation from the horizon flags ``H``; (A.4):
    ``‖ξ_jk‖ = (1 + g_j) r0 + (1 + g_k) r0``."""
    n = len(size)
    j, k = np.nonzero(H | H.T)
    where = np.full((n, n), -1)
    where[j, k] = np.arange(len(j))
    xi = (size[j] + size[k]) * material.r0
    return Bonds(
        j=j,
        k=k,
        rev=where[k, j],
        own=H[j, k].astype(np.float64),
        xi=xi,
        dv_k=cell_volume(size, material.volume0)[k],
        n_cells=n,
    )


def _row_sum(bonds, values):
    """``Σ_k values_jk`` per cell ``j`` over its bonds."""
    return np.bincount(bonds.j, weights=values, minlength=bonds.n_cells)


def _safe_inverse(m):
    return np.where(m > 0, 1.0 / np.where(m > 0, m, 1.0), 0.0)


def bond_geometry(y, bonds):
    """Unit vectors from ``j`` to ``k`` (zero where the cells coincide), distances ``r`` and
    (A.9) elongations ``e_jk = ‖y_k − y_j‖ − ‖ξ_jk‖``."""
    vec = y[bonds.k] - y[bonds.j]
    r = np.sqrt(np.sum(vec * vec, axis=-1))
    unit = vec / np.where(r > 0, r, 1.0)[:, None]
    return unit, r, r - bonds.xi


def influence(bonds, e, s_max):
    """(A.5)–(A.7): ``ω_jk = 1`` for ``k ∈ H_j`` with stretch ``s = e / ‖ξ‖ < s_max``, else 0 (float)."""
    return bonds.own * (e / bonds.xi < s_max)


def force_state(w, bonds, e, material):
    """(A.8) ``m_j = Σ_k ω ‖ξ‖² ΔV_k``, (A.10) ``θ_j = 3/m_j Σ_k ω ‖ξ‖ e ΔV_k`` and (A.11)–(A.12)
    ``t_kj = 3κ θ_j/m_j ω ‖ξ‖ + 15 μ/m_j ω e^d``, ``e^d = e − θ_j ‖ξ‖/3``, owned by ``j``.

    Returns ``(t, inv_m)``; a cell without bonds has ``m = 0`` and feels no force."""
    n, xi, dv_k = material.n, bonds.xi, bonds.dv_k
    inv_m = _safe_inverse(_row_sum(bonds, w * xi * xi * dv_k))
    theta = n * inv_m * _row_sum(bonds, w * xi * e * dv_k)
    theta_j, inv_m_j = theta[bonds.j], inv_m[bonds.j]
    e_dev = e - theta_j * xi / n
    t = w * inv_m_j * (n * material.kappa * theta_j * xi + n * (n + 2) * material.mu * e_dev)
    return t, inv_m


class Forces(NamedTuple):
    """Net force density ``L`` (N, 2) of Eq. (4) and what the stiffness bound needs."""

    L: np.ndarray
    t_own: np.ndarray
    w_own: np.ndarray
    r: np.ndarray
    inv_m: np.ndarray


def force_density(y, bonds, material):
    """Eq. (4) with (A.13)–(A.14): ``L_j = Σ_k (t_kj + t_jk) ΔV_k (y_k − y_j)/‖y_k − y_j‖`` with
    ``t_kj`` owned by ``j`` (``k ∈ H_j``) and ``t_jk`` owned by ``k`` (``j ∈ H_k``, i.e.
    ``k ∈ H'_j``), found at the reversed pair. Tension attracts, compression repels."""
    unit, r, e = bond_geometry(y, bonds)
    w_own = influence(bonds, e, material.s_max)
    t_own, inv_m = force_state(w_own, bonds, e, material)
    pull = (t_own + t_own[bonds.rev]) * bonds.dv_k
    L = np.stack([_row_sum(bonds, pull * unit[:, 0]), _row_sum(bonds, pull * unit[:, 1])], axis=-1)
    return Forces(L=L, t_own=t_own, w_own=w_own, r=r, inv_m=inv_m)


def stiffness_bound(y, forces, bonds, material):
    """Gershgorin bound ``max_i Σ_(k,l) |K_(j,i),(k,l)|`` on ``K = −∂L/∂y`` per cell, as in
    ``jaxpd.model.forces.stiffness_bound``: ``∂t_b/∂e_c = 15μ/m δ_bc + 3(3κ − 5μ)/m² ξ_b ξ_c ΔV_c`` per
    owner, ``Σ |∂e_c/∂y| = 2 |û_c|₁``, plus the turning of the bond ``2 |t| (1 − û_i² + |û_1 û_2|)/r``."""
    n, kappa, mu = material.n, material.kappa, material.mu
    w_own, inv_m, xi, dv_k, r = forces.w_own, forces.inv_m, bonds.xi, bonds.dv_k, forces.r
    unit = (y[bonds.k] - y[bonds.j]) / np.where(r > 0, r, 1.0)[:, None]
    u1, u2 = unit[:, 0], unit[:, 1]
    l1 = np.abs(u1) + np.abs(u2)
    own_w = w_own * dv_k
    dual_w = w_own[bonds.rev] * dv_k  # the bond the partner owns, seen from j
    c = n * (n + 2) * mu * inv_m
    coupled = abs(n * kappa - (n + 2) * mu) * n * inv_m * inv_m * _row_sum(bonds, own_w * xi * l1)
    elastic = 2.0 * (
        own_w * (c[bonds.j] * l1 + coupled[bonds.j] * xi) + dual_w * (c[bonds.k] * l1 + coupled[bonds.k] * xi)
    )
    t = np.abs(forces.t_own)
    turning = 2.0 * (own_w * t + dual_w * t[bonds.rev]) / np.where(r > 0, r, 1.0) * (r > 0)
    cross = np.abs(u1 * u2)
    row1 = _row_sum(bonds, np.abs(u1) * elastic + turning * (1.0 - u1 * u1 + cross))
    row2 = _row_sum(bonds, np.abs(u2) * elastic + turning * (1.0 - u2 * u2 + cross))
    return np.maximum(row1, row2)


# --------------------------------------------------------------------------- adaptive dynamic relaxation


def relax(y, size, alive, H, settings):
    """Adaptive dynamic relaxation to equilibrium with ``Δt = 1`` and the horizon ``H`` frozen:
    ``v½ = L⁰/(2λ)``, then ``vⁿ⁺½ = ((2 − c) vⁿ⁻½ + 2 Lⁿ/λ)/(2 + c)``, ``yⁿ⁺¹ = yⁿ + vⁿ⁺½``, with
    the damping of Kilic & Madenci ``c = 2 sqrt(uᵀ K¹ u / uᵀ u)``, ``u = y − y_start``,
    ``K¹_ii = −(L_iⁿ − L_iⁿ⁻¹)/(λ_ii v_iⁿ⁻½)`` (0 where ``λ_ii v_i = 0``; ``c = 0`` when the quotient
    is ≤ 0, at most ``C_MAX``); removed cells do not move. Stops when the residual is below
    ``tol`` (checked before every step), when ``max_iterations`` steps were taken, or when it is
    not finite.

    The loop works on flat interleaved arrays (``x = y.ravel()``, (2N,)) and the flat pair list.
    While every bond is below the critical stretch the influences, ``m`` and the products of
    constants are those of the start; an iteration with a broken bond, or with coincident cells,
    takes the general route (:func:`force_density`). Returns ``(y, steps, residual, status)``."""
    material = settings.material
    n_dim, kappa, mu, s_max = material.n, material.kappa, material.mu, material.s_max
    tol, max_iterations = settings.tol, settings.max_iterations
    bonds = make_bonds(size, H, material)
    j, rev, xi, dv_k, n = bonds.j, bonds.rev, bonds.xi, bonds.dv_k, bonds.n_cells
    p = len(j)
    forces = force_density(y, bonds, material)
    lam = 0.25 * settings.density_margin * stiffness_bound(y, forces, bonds, material)
    lam = np.where(lam > 0, lam, 1.0)

    # Constant while the bonds are frozen and none breaks (ω = own).
    jf = np.concatenate((2 * j, 2 * j + 1))  # pair components (all x, then all y) → flat cell slots
    kf = np.concatenate((2 * bonds.k, 2 * bonds.k + 1))
    own_xi = bonds.own * xi  # ω ‖ξ‖
    inv_m = _safe_inverse(_row_sum(bonds, bonds.own * (xi * xi * dv_k)))  # (A.8) at ω = own
    n_inv_m = n_dim * inv_m
    own_inv_m_j = bonds.own * inv_m[j]
    c_vol, c_dev = n_dim * kappa, n_dim * (n_dim + 2) * mu
    lam2 = np.repeat(lam, 2)
    dv2 = np.repeat(cell_volume(size, material.volume0), 2)
    dead2 = np.repeat((~alive).astype(np.float64), 2)  # removed cells (v = 0): K¹ = 0 / (λ v + 1) = 0
    res_scale = material.kappa * material.volume0
    r0 = material.r0
    rr, pp = np.empty(2 * p), np.empty(2 * p)
    two_n = 2 * n
    bincount, sqrt, add_reduce, max_reduce = np.bincount, math.sqrt, np.add.reduce, np.maximum.reduce

    x = y.ravel().copy()
    x_start = x
    L, fast = forces.L.ravel(), False
    L_prev = v = None
    steps = 0
    while True:
        # Residual max_j ‖ΔV_j L_j‖ r0 / (κ ΔV0); removed cells have L = 0.
        f = dv2 * L
        f = f * f
        res = sqrt(max_reduce(f[0::2] + f[1::2])) * r0 / res_scale
        if not math.isfinite(res):
            if fast:  # coincident cells (r = 0): take the general route
                L, fast = force_density(x.reshape(n, 2), bonds, material).L.ravel(), False
                continue
            return x.reshape(n, 2), steps, res, "nonfinite"
        if res < tol:
            return x.reshape(n, 2), steps, res, "converged"
        if steps >= max_iterations:
            return x.reshape(n, 2), steps, res, "max_iterations"

        # One ADR step; removed cells keep v = 0 (their L is 0).
        a = L / lam2
        if steps == 0:
            v = 0.5 * a
        else:
            u = x - x_start
            denom = lam2 * v + dead2
            if denom.all():
                k1 = (L_prev - L) / denom
            else:
                nz = denom != 0
                k1 = np.where(nz, (L_prev - L) / np.where(nz, denom, 1.0), 0.0)
            num, den = add_reduce(u * k1 * u), add_reduce(u * u)
            q = num / den if den > 0 else 0.0
            c = min(2.0 * sqrt(q) if q > 0 else 0.0, C_MAX)
            v = ((2.0 - c) * v + 2.0 * a) / (2.0 + c)
        x = x + v
        L_prev = L
        steps += 1

        # Force density at the new positions: Eq. (4) with (A.9)–(A.14).
        d = x[kf] - x[jf]  # y_k − y_j, all x components then all y components
        dx, dy = d[:p], d[p:]
        r = np.sqrt(dx * dx + dy * dy)
        e = r - xi
        fast = max_reduce(e / xi) < s_max
        if fast:  # no bond at or above the critical stretch: ω = own
            theta = n_inv_m * bincount(j, own_xi * e * dv_k, n)  # (A.10)
            theta_j = theta[j]
            e_dev = e - theta_j * xi / n_dim
            t = own_inv_m_j * (c_vol * theta_j * xi + c_dev * e_dev)  # (A.11)–(A.12)
            pull = (t + t[rev]) * dv_k
            rr[:p] = r
            rr[p:] = r
            pp[:p] = pull
            pp[p:] = pull
            L = bincount(jf, d / rr * pp, two_n)
        else:
            L = force_density(x.reshape(n, 2), bonds, material).L.ravel()


# --------------------------------------------------------------------------- deformation, Eqs. 11–12


def population_growth(X0, X1, alive):
    """Eq. (11) ``F = Λ Λ0ᵀ (Λ0 Λ0ᵀ)⁻¹`` over all survivor pairs, from centred sums
    (``Σ_{a≠b} (x_a − x_b)(X_a − X_b)ᵀ = 2p Σ_a (x_a − x̄)(X_a − X̄)ᵀ``), ``J = det F`` and
    Eq. (12) ``g = sqrt(J) − 1``. Returns ``(F, J, g, status)``; ``g`` is NaN unless converged."""
    w = alive.astype(np.float64)
    p = max(np.sum(w), 1.0)
    c0 = X0 - np.sum(w[:, None] * X0, axis=0) / p
    c1 = X1 - np.sum(w[:, None] * X1, axis=0) / p
    A = np.einsum("a,ai,aj->ij", w, c0, c0)
    B = np.einsum("a,ai,aj->ij", w, c1, c0)
    det_a = A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]
    A_inv = np.array([[A[1, 1], -A[0, 1]], [-A[1, 0], A[0, 0]]]) / (det_a if det_a != 0 else 1.0)
    F = B @ A_inv
    J = F[0, 0] * F[1, 1] - F[0, 1] * F[1, 0]
    if alive.sum() < 3:
        return np.full((2, 2), np.nan), np.nan, np.nan, "too_few_survivors"
    if det_a <= 1e3 * np.finfo(np.float64).eps * (A[0, 0] + A[1, 1]) ** 2:
        return F, J, np.nan, "singular_reference"
    if not J > 0:
        return F, J, np.nan, "nonpositive_jacobian"
    return F, J, math.sqrt(J) - 1.0, "converged"


# --------------------------------------------------------------------------- the load steps


class _Run:
    """The state of one simulation: positions ``y``, sizes ``size = 1 + g``, ``alive``, and the
    counters and status that :func:`simulate_numpy` reports."""

    def __init__(self, y, delta, settings):
        self.y, self.delta, self.settings = y, delta, settings
        self.size = np.ones(len(y))
        self.alive = np.ones(len(y), dtype=bool)
        self.status, self.residual = "converged", np.inf
        self.load_steps = self.relaxations = self.dr_iterations = 0

    @property
    def ok(self):
        return self.status == "converged"

    def load_step(self, new_size):
        """(i) Measure the horizon (Eqs. 1–3) in the current, relaxed configuration with the
        sizes *before* the increment, (ii) apply the increment ``new_size``, (iii) relax with the
        horizon frozen. Returns whether the relaxation converged."""
        H = measure_horizon(self.y, self.size, self.alive, self.delta, self.settings.material.r0)
        self.size = new_size
        self.relaxations += 1
        self.y, steps, self.residual, self.status = relax(self.y, self.size, self.alive, H, self.settings)
        self.dr_iterations += steps
        return self.ok


def simulate_numpy(params: Params, noise: Noise, settings: Settings = Settings(), positions=None) -> dict:
    """One simulation of the model, as :func:`jaxpd.simulate`, in serial NumPy (float64).

    ``params``, ``noise`` and ``settings`` may be this module's or jaxpd's (fields read by name).

    GROW: a relaxation at ``g = 0``, then Eq. (8) ``g0`` in ``growth_steps`` equal increments,
    each a load step; the relaxed state is the reference ``Y0`` of Eq. (11). DEATH: per load step
    every alive dying cell shrinks, ``1 + g ← max((1 + g)(1 + g_inc), α)`` (Eq. 6), the population
    relaxes, and every dying cell with ``1 + g ≤ α`` is removed (Eq. 7). FINAL: after the last
    removal the horizon is measured once more and the survivors relax. A relaxation that does not
    converge ends the simulation with its status; ``g`` is NaN unless ``status == 'converged'``."""
    _check_settings(settings)
    material = settings.material
    if hasattr(params, "delta"):
        delta, alpha, beta = float(params.delta), float(params.alpha), float(params.beta)
    else:
        delta, alpha, beta = (float(v) for v in params)
    if positions is None:
        positions = hex_lattice(settings.rings, material.r0)
    y0 = np.array(positions, dtype=np.float64)
    omega = np.asarray(noise.omega, dtype=np.float64)
    dying = np.asarray(noise.dying, dtype=bool)
    if y0.ndim != 2 or y0.shape[1] != 2 or omega.shape != (len(y0),) or dying.shape != (len(y0),):
        raise ValueError(f"positions {y0.shape} and noise {omega.shape}, {dying.shape} do not match")

    g0 = initial_growth(omega, beta)
    run = _Run(y0, delta, settings)
    run.load_step(run.size)  # GROW: the initial packing at g = 0
    for k in range(1, settings.growth_steps + 1):  # GROW: Eq. (8) in equal parts
        if not (run.ok and run.load_step(1.0 + g0 * (k / settings.growth_steps))):
            break
    y_ref = run.y if run.ok else y0
    while run.ok and np.any(run.alive & dying):  # DEATH
        shrinking = run.alive & dying
        run.load_steps += 1
        run.load_step(np.where(shrinking, np.maximum(run.size * (1.0 + settings.g_inc), alpha), run.size))
        run.alive = run.alive & ~(dying & (run.size <= alpha))
    if run.ok:  # FINAL
        run.load_step(run.size)

    F, J, g, deform_status = population_growth(y_ref, run.y, run.alive)
    status = deform_status if run.ok else run.status
    return dict(
        g=g if status == "converged" else np.nan,
        F=F,
        J=J,
        positions=run.y,
        reference_positions=y_ref,
        alive=run.alive,
        size=run.size,
        initial_size=1.0 + g0,
        load_steps=run.load_steps,
        relaxations=run.relaxations,
        dr_iterations=run.dr_iterations,
        residual=run.residual,
        status=status,
    )


def _main():
    settings = Settings()
    n = len(hex_lattice(settings.rings, settings.material.r0))
    params = Params(1.08, 0.5, 0.5)
    print(f"NumPy baseline, {n} cells, (delta, alpha, beta) = {tuple(params)}, d = 0.5, float64")
    for seed in range(3):
        t0 = time.perf_counter()
        out = simulate_numpy(params, draw_noise(seed, n, 0.5), settings)
        dt = time.perf_counter() - t0
        print(
            f"seed {seed}: g = {out['g']:.10f}  status {out['status']}  load steps {out['load_steps']}  "
            f"iterations {out['dr_iterations']}  {dt:.2f} s  "
            f"({1e6 * dt / max(out['dr_iterations'], 1):.0f} us per iteration)"
        )
    print("jax imported:", "jax" in sys.modules)


if __name__ == "__main__":
    _main()
