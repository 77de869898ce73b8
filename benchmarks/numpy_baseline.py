"""A plain serial NumPy implementation of jaxpd's model: the baseline a user would otherwise write.

Same model and algorithm as :func:`jaxpd.simulate` (DESIGN.md §1–2), one simulation at a time in
one process, float64, vectorised over cells (dense N×N horizon measurement once per load step,
a flat list of the frozen bonds for the force law) with a Python loop over relaxation iterations
and load steps:

- force law: the state-based linear peridynamic solid with growth, dual-horizon form
  (Eq. 4, A.3–A.14);
- horizon (Eqs. 1–3) measured once per load step in the relaxed configuration with the sizes
  *before* the increment, frozen while relaxing, measured once more before the final relaxation;
- adaptive dynamic relaxation (Kilic & Madenci 2010, ``Δt = 1``) with the Gershgorin bound of
  ``jaxpd.forces.stiffness_bound`` as fictitious density, adaptive damping below ``C_MAX``, and
  the residual criterion ``max_j ‖ΔV_j L_j‖ r0 / (κ ΔV0) < tol``;
- load steps GROW (Eq. 8 in ``growth_steps`` equal parts) → DEATH (shrink
  ``1 + g ← max((1 + g)(1 + g_inc), α)``, relax, remove ``1 + g ≤ α``) → FINAL;
- population growth from the deformation gradient of Eq. (11) over the survivors (Eq. 12).

No JAX is imported: ``jaxpd.params`` and ``jaxpd.scene`` are pure NumPy, and are loaded without
running ``jaxpd/__init__.py`` (which imports JAX) unless jaxpd is already imported.

Agreement with jaxpd is limited by the solver, not the model: the adaptive damping of ADR is
dominated by the few components whose velocity passes through zero (``K¹_ii ∝ 1/v_i``), so a
rounding difference of one ulp grows to ~1e-4 μm within a relaxation, and each code stops at
``tol`` at a slightly different point. Per seed, g then agrees to ~1e-8–1e-5 at ``tol = 1e-6``
(jaxpd differs from itself by as much under a rigid translation or a relabelling of the cells)
and much closer at smaller ``tol``; load steps, removals and statuses agree.

Run ``python benchmarks/numpy_baseline.py`` for three seeds at (δ, α, β) = (1.08, 0.5, 0.5).
"""

from __future__ import annotations

import importlib
import importlib.util
import math
import sys
import time
import types
from typing import NamedTuple

import numpy as np


def _pure_jaxpd_modules():
    """``(jaxpd.params, jaxpd.scene)``, without importing JAX if jaxpd is not imported yet."""
    if "jaxpd" in sys.modules:
        return importlib.import_module("jaxpd.params"), importlib.import_module("jaxpd.scene")
    spec = importlib.util.find_spec("jaxpd")  # locates the package without executing it
    package = types.ModuleType("_jaxpd_pure")
    package.__path__ = list(spec.submodule_search_locations)
    sys.modules.setdefault("_jaxpd_pure", package)
    return importlib.import_module("_jaxpd_pure.params"), importlib.import_module("_jaxpd_pure.scene")


_params, _scene = _pure_jaxpd_modules()
Material, Params, Settings = _params.Material, _params.Params, _params.Settings
Noise, draw_noise, hex_lattice = _scene.Noise, _scene.draw_noise, _scene.hex_lattice

__all__ = ["simulate_numpy", "Material", "Params", "Settings", "Noise", "draw_noise", "C_MAX"]

C_MAX = 1.999  # the adaptive damping coefficient stays strictly below 2 (jaxpd.relax.C_MAX)
N_DIM = 3  # cells are 3-D objects in the constitutive law (A.3)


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


# --------------------------------------------------------------------------- forces, Eq. 4, A.3–A.14


class Bonds(NamedTuple):
    """The bonds of one relaxation, frozen while it runs: every ordered pair ``(j, k)`` of alive
    cells with ``k ∈ H_j ∪ H'_j`` (Eqs. 2–3), sorted by ``j`` then ``k``. Per pair: ``j``, ``k``,
    ``rev`` (the index of the pair ``(k, j)``), ``own`` (``k ∈ H_j``: ``j`` owns the bond),
    force-free length ``xi`` (A.4) and partner volume ``dv_k`` (A.3); ``n_cells``."""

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
    return Bonds(j=j, k=k, rev=where[k, j], own=H[j, k], xi=xi,
                 dv_k=cell_volume(size, material.volume0)[k], n_cells=n)


def _row_sum(bonds, values):
    """``Σ_k values_jk`` per cell ``j`` over its bonds."""
    return np.bincount(bonds.j, weights=values, minlength=bonds.n_cells)


def bond_geometry(y, bonds):
    """Unit vectors from ``j`` to ``k`` (zero where the cells coincide), distances ``r`` and
    (A.9) elongations ``e_jk = ‖y_k − y_j‖ − ‖ξ_jk‖``."""
    vec = y[bonds.k] - y[bonds.j]
    r = np.sqrt(np.sum(vec * vec, axis=-1))
    unit = vec / np.where(r > 0, r, 1.0)[:, None]
    return unit, r, r - bonds.xi


def influence(bonds, e, s_max):
    """(A.5)–(A.7): ``ω_jk = 1`` for ``k ∈ H_j`` with stretch ``s = e / ‖ξ‖ < s_max``, else 0."""
    return (bonds.own & (e / bonds.xi < s_max)).astype(np.float64)


def _safe_inverse(m):
    return np.where(m > 0, 1.0 / np.where(m > 0, m, 1.0), 0.0)


def force_state(w, bonds, e, material):
    """(A.8) ``m_j = Σ_k ω ‖ξ‖² ΔV_k``, (A.10) ``θ_j = 3/m_j Σ_k ω ‖ξ‖ e ΔV_k`` and (A.11)–(A.12)
    ``t_kj = 3κ θ_j/m_j ω ‖ξ‖ + 15 μ/m_j ω e^d``, ``e^d = e − θ_j ‖ξ‖/3``, owned by ``j``.

    Returns ``(t, inv_m)``; a cell without bonds has ``m = 0`` and feels no force."""
    n, xi, dv_k = N_DIM, bonds.xi, bonds.dv_k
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
    ``jaxpd.forces.stiffness_bound``: ``∂t_b/∂e_c = 15μ/m δ_bc + 3(3κ − 5μ)/m² ξ_b ξ_c ΔV_c`` per
    owner, ``Σ |∂e_c/∂y| = 2 |û_c|₁``, plus the turning of the bond ``2 |t| (1 − û_i² + |û_1 û_2|)/r``."""
    n, kappa, mu = N_DIM, material.kappa, material.mu
    w_own, inv_m, xi, dv_k, r = forces.w_own, forces.inv_m, bonds.xi, bonds.dv_k, forces.r
    unit = (y[bonds.k] - y[bonds.j]) / np.where(r > 0, r, 1.0)[:, None]
    u1, u2 = unit[:, 0], unit[:, 1]
    l1 = np.abs(u1) + np.abs(u2)
    own_w = w_own * dv_k
    dual_w = w_own[bonds.rev] * dv_k  # the bond the partner owns, seen from j
    c = n * (n + 2) * mu * inv_m
    coupled = abs(n * kappa - (n + 2) * mu) * n * inv_m * inv_m * _row_sum(bonds, own_w * xi * l1)
    elastic = 2.0 * (own_w * (c[bonds.j] * l1 + coupled[bonds.j] * xi)
                     + dual_w * (c[bonds.k] * l1 + coupled[bonds.k] * xi))
    t = np.abs(forces.t_own)
    turning = 2.0 * (own_w * t + dual_w * t[bonds.rev]) / np.where(r > 0, r, 1.0) * (r > 0)
    cross = np.abs(u1 * u2)
    row1 = _row_sum(bonds, np.abs(u1) * elastic + turning * (1.0 - u1 * u1 + cross))
    row2 = _row_sum(bonds, np.abs(u2) * elastic + turning * (1.0 - u2 * u2 + cross))
    return np.maximum(row1, row2)


def residual(L, size, alive, material):
    """Convergence measure: ``max_j ‖ΔV_j L_j‖ r0 / (κ ΔV0)`` over alive cells."""
    force = cell_volume(size, material.volume0)[:, None] * L
    norm = np.sqrt(np.sum(force * force, axis=-1))
    return np.max(np.where(alive, norm, 0.0)) * material.r0 / (material.kappa * material.volume0)


# --------------------------------------------------------------------------- adaptive dynamic relaxation


def damping(u, L, L_prev, v, lam, alive):
    """Kilic & Madenci: ``c = 2 sqrt(uᵀ K¹ u / uᵀ u)``, ``K¹_ii = −(L_iⁿ − L_iⁿ⁻¹)/(λ_ii v_iⁿ⁻½)``;
    0 when the quotient is ≤ 0, at most ``C_MAX``."""
    denom = lam[:, None] * v
    ok = alive[:, None] & (denom != 0)
    k1 = np.where(ok, -(L - L_prev) / np.where(ok, denom, 1.0), 0.0)
    num, den = np.sum(u * k1 * u), np.sum(u * u)
    q = num / den if den > 0 else 0.0
    return min(2.0 * math.sqrt(q) if q > 0 else 0.0, C_MAX)


def relax(y, size, alive, H, settings):
    """Adaptive dynamic relaxation to equilibrium with ``Δt = 1`` and the horizon ``H`` frozen:
    ``v½ = L⁰/(2λ)``, then ``vⁿ⁺½ = ((2 − c) vⁿ⁻½ + 2 Lⁿ/λ)/(2 + c)``, ``yⁿ⁺¹ = yⁿ + vⁿ⁺½``;
    removed cells do not move. Stops when the residual is below ``tol`` (checked before every
    step), when ``max_iterations`` steps were taken, or when it is not finite.

    Returns ``(y, steps, residual, status)``."""
    material = settings.material
    bonds = make_bonds(size, H, material)
    forces = force_density(y, bonds, material)
    lam = 0.25 * settings.density_margin * stiffness_bound(y, forces, bonds, material)
    lam = np.where(lam > 0, lam, 1.0)
    y_start, v, L_prev = y, np.zeros_like(y), np.zeros_like(y)
    steps = 0
    while True:
        L = forces.L
        res = residual(L, size, alive, material)
        if not np.isfinite(res):
            return y, steps, res, "nonfinite"
        if res < settings.tol:
            return y, steps, res, "converged"
        if steps >= settings.max_iterations:
            return y, steps, res, "max_iterations"
        a = L / lam[:, None]
        if steps == 0:
            v = 0.5 * a
        else:
            c = damping(y - y_start, L, L_prev, v, lam, alive)
            v = ((2.0 - c) * v + 2.0 * a) / (2.0 + c)
        v = np.where(alive[:, None], v, 0.0)
        y, L_prev, steps = y + v, L, steps + 1
        forces = force_density(y, bonds, material)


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

    GROW: a relaxation at ``g = 0``, then Eq. (8) ``g0`` in ``growth_steps`` equal increments,
    each a load step; the relaxed state is the reference ``Y0`` of Eq. (11). DEATH: per load step
    every alive dying cell shrinks, ``1 + g ← max((1 + g)(1 + g_inc), α)`` (Eq. 6), the population
    relaxes, and every dying cell with ``1 + g ≤ α`` is removed (Eq. 7). FINAL: after the last
    removal the horizon is measured once more and the survivors relax. A relaxation that does not
    converge ends the simulation with its status; ``g`` is NaN unless ``status == 'converged'``."""
    settings.validate()
    material = settings.material
    delta, alpha, beta = (float(v) for v in Params(*params))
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
        g=g if status == "converged" else np.nan, F=F, J=J, positions=run.y, reference_positions=y_ref,
        alive=run.alive, size=run.size, initial_size=1.0 + g0, load_steps=run.load_steps,
        relaxations=run.relaxations, dr_iterations=run.dr_iterations, residual=run.residual, status=status,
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
