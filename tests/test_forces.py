"""The force law (Eq. 4, A.3–A.14) against an independent NumPy evaluation, the independent
vectors in tests/data/vectors, and its invariants."""

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxpd.model.forces import bonds, cell_volume, force_density, stiffness_bound
from jaxpd.model.neighbours import measure_horizon
from jaxpd.model.params import Material

MAT = Material()
VECTORS = Path(__file__).resolve().parent / "data" / "vectors" / "force_law.npz"


def numpy_force_density(y, g, delta, mat=MAT):
    """Independent, loop-by-loop reading of Eq. (4) with (A.3)–(A.14) (dual horizon)."""
    n = len(y)
    dv = (1 + g) ** 3 * 4 / 3 * np.pi * mat.r0**3
    reach = 2 * (1 + g) * delta * mat.r0
    H = [[k for k in range(n) if k != j and np.linalg.norm(y[k] - y[j]) < reach[j]] for j in range(n)]
    xi = lambda j, k: (1 + g[j]) * mat.r0 + (1 + g[k]) * mat.r0  # noqa: E731
    e = lambda j, k: np.linalg.norm(y[k] - y[j]) - xi(j, k)  # noqa: E731
    om = lambda j, k: 1.0 if e(j, k) / xi(j, k) < mat.s_max else 0.0  # noqa: E731
    m = np.array([sum(om(j, k) * xi(j, k) ** 2 * dv[k] for k in H[j]) for j in range(n)])
    theta = np.array(
        [3 / m[j] * sum(om(j, k) * xi(j, k) * e(j, k) * dv[k] for k in H[j]) if m[j] > 0 else 0.0 for j in range(n)]
    )

    def t(owner, other):  # (A.12): magnitude from the owner's state, for other ∈ H_owner
        ed = e(owner, other) - theta[owner] * xi(owner, other) / 3
        return (
            3 * mat.kappa * theta[owner] / m[owner] * om(owner, other) * xi(owner, other)
            + 15 * mat.mu / m[owner] * om(owner, other) * ed
        )

    L = np.zeros((n, 2))
    for j in range(n):
        for k in range(n):
            if k == j:
                continue
            u = (y[k] - y[j]) / np.linalg.norm(y[k] - y[j])
            if j in H[k]:  # k ∈ H'_j: action f_jk ΔV_k
                L[j] += t(k, j) * u * dv[k]
            if k in H[j]:  # reaction −f_kj ΔV_k
                L[j] += t(j, k) * u * dv[k]
    return L, theta, m


def random_scene(seed, rings=2, jitter=1.5, gspread=0.3):
    from jaxpd.model.packing import hex_lattice

    r = np.random.default_rng(seed)
    y = hex_lattice(rings) + r.normal(scale=jitter, size=(1 + 3 * rings * (rings + 1), 2))
    g = r.uniform(-gspread, gspread, size=len(y))
    return y, g


def jax_forces(y, g, delta, capacity=None):
    n = len(y)
    size = jnp.asarray(1 + g)
    alive = jnp.ones(n, bool)
    nb = measure_horizon(jnp.asarray(y), size, alive, delta, MAT.r0, capacity or n - 1)
    b = bonds(size, alive, nb, MAT)
    return force_density(jnp.asarray(y), b, MAT), b


@pytest.mark.parametrize("case", range(4))
def test_matches_independent_vectors(case):
    d = np.load(VECTORS)
    y, g, delta = d[f"case{case}/positions"], d[f"case{case}/g"], float(d[f"case{case}/delta"])
    info, _ = jax_forces(y, g, delta)
    scale = np.max(np.abs(d[f"case{case}/force_density"]))
    np.testing.assert_allclose(info.L, d[f"case{case}/force_density"], rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(info.theta, d[f"case{case}/dilation"], rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(info.m, d[f"case{case}/weighted_volume"], rtol=1e-12)
    np.testing.assert_array_equal(info.n_bonds, d[f"case{case}/n_bonds"])


@pytest.mark.parametrize("seed,delta", [(0, 1.01), (1, 1.08), (2, 1.15)])
def test_matches_numpy_reading(seed, delta):
    y, g = random_scene(seed)
    info, _ = jax_forces(y, g, delta)
    L, theta, m = numpy_force_density(y, g, delta)
    np.testing.assert_allclose(info.L, L, rtol=1e-10, atol=1e-12 * np.abs(L).max())
    np.testing.assert_allclose(info.theta, theta, rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(info.m, m, rtol=1e-12)


@pytest.mark.parametrize("seed", range(5))
def test_momentum_balance_with_unequal_volumes(seed):
    y, g = random_scene(10 + seed, gspread=0.4)
    info, _ = jax_forces(y, g, 1.15)
    dv = np.asarray(cell_volume(1 + g, MAT.volume0))
    weighted = (dv[:, None] * np.asarray(info.L)).sum(0)
    scale = np.abs(dv[:, None] * np.asarray(info.L)).max()
    assert np.all(np.abs(weighted) < 1e-12 * scale * len(y))
    # the plain sum is not balanced when volumes differ: the test above is not trivial
    assert np.abs(np.asarray(info.L).sum(0)).max() > 1e-6 * np.abs(info.L).max()


def test_coincident_cells_and_isolated_cells_are_safe():
    y = np.array([[0.0, 0.0], [0.0, 0.0], [9.0, 0.0], [100.0, 100.0]])
    g = np.array([0.0, 0.1, -0.1, 0.0])

    def total(yflat):
        info, _ = jax_forces(yflat.reshape(-1, 2), g, 1.08)
        return jnp.sum(info.L**2)

    info, _ = jax_forces(jnp.asarray(y), g, 1.08)
    assert np.all(np.isfinite(info.L)) and np.all(np.isfinite(info.theta))
    np.testing.assert_array_equal(info.L[3], 0.0)  # no bonds: no force, no NaN
    grad = jax.grad(total)(jnp.asarray(y).ravel())
    assert np.all(np.isfinite(grad))


@pytest.mark.parametrize("seed", range(3))
def test_fictitious_density_bounds_the_stiffness(seed):
    """λ_jj ≥ ¼ Σ_k |K_jk| (Kilic & Madenci) with K the exact Jacobian of −L."""
    y, g = random_scene(20 + seed, jitter=1.0)
    n = len(y)
    size = jnp.asarray(1 + g)
    alive = jnp.ones(n, bool)
    nb = measure_horizon(jnp.asarray(y), size, alive, 1.15, MAT.r0, n - 1)
    b = bonds(size, alive, nb, MAT)
    lam = 0.25 * stiffness_bound(jnp.asarray(y), force_density(jnp.asarray(y), b, MAT), b, MAT)
    K = jax.jacfwd(lambda q: force_density(q.reshape(-1, 2), b, MAT).L.ravel())(jnp.asarray(y).ravel())
    rows = 0.25 * np.abs(np.asarray(K)).sum(1).reshape(n, 2).max(1)
    assert np.all(np.asarray(lam) >= rows * (1 - 1e-12))
    # and it is a bound, not a wild overestimate (which would slow the relaxation)
    assert np.median(np.asarray(lam) / rows) < 3


@pytest.mark.parametrize("angle", [0.3, 2.1])
def test_force_law_is_frame_invariant(angle):
    """L(R y + c) = R L(y): rotating and translating a scene rotates its forces."""
    y, g = random_scene(30, jitter=1.0)
    R = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    info, _ = jax_forces(y, g, 1.1)
    moved, _ = jax_forces(y @ R.T + np.array([40.0, -3.0]), g, 1.1)
    np.testing.assert_allclose(moved.L, np.asarray(info.L) @ R.T, atol=1e-12 * np.abs(info.L).max())


@pytest.mark.parametrize("main_slots, rows", [(4, 19), (6, 1)])
def test_tiers_give_the_force_density_of_the_whole_slots(main_slots, rows):
    """The relaxation's two tiers (every cell's first slots, the crowded cells' whole rows) give
    ``force_density``'s L up to rounding (the same sums, in kernels of other shapes), whichever
    cells are crowded; ``fits`` says when the crowded cells outnumber the rows (the relaxation
    then runs on the whole slots)."""
    from jaxpd.model.forces import cell_moduli, split_tiers, tiered_force_density

    y, g = random_scene(3, rings=2, jitter=1.0, gspread=0.3)
    info, b = jax_forces(y, g, 1.3, capacity=12)
    crowded = int(np.sum(np.any(np.asarray(b.valid)[:, main_slots:], axis=1)))
    assert 0 < crowded < len(y)  # the scene has cells on both tiers
    tiers, fits = split_tiers(b, main_slots, rows)
    assert bool(fits) == (crowded <= rows)
    if crowded <= rows:  # the paper's material, and each cell with its own moduli (the mechanisms)
        own = cell_moduli(MAT, jnp.asarray(np.random.default_rng(0).uniform(0.5, 2.0, len(y))))
        for mat in (MAT, own):
            whole = jax.jit(lambda y: force_density(y, b, mat).L)(jnp.asarray(y))
            L = jax.jit(lambda y: tiered_force_density(y, tiers, mat))(jnp.asarray(y))
            np.testing.assert_allclose(np.asarray(L), np.asarray(whole), rtol=1e-13, atol=1e-16)
