"""Cells in 3-D: positions (N, 3) run the same model as (N, 2), with F 3 × 3 and
g = det(F)^(1/3) − 1; the face-centred-cubic and disordered balls; scene files and refusals."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxpd import ParameterError, Params, Settings, Status, draw_noise, noises_for_seeds, simulate, simulate_batch
from jaxpd.cli import main
from jaxpd.model.deformation import a2, deformation_gradient_pairs, population_growth
from jaxpd.model.forces import bonds, cell_volume, force_density, stiffness_bound
from jaxpd.model.neighbours import measure_horizon
from jaxpd.model.packing import hex_lattice
from jaxpd.model.packing3d import ball_density, ball_radius, disordered_ball, fcc_ball, n_cells_for_shells
from jaxpd.model.params import Material
from jaxpd.model.scene import Noise, check_scene, load_scene, save_scene, scene_cells
from jaxpd.solve.driver import prepare_scene

R0 = 5.0
POINT = Params(1.08, 0.6, 0.5)
measure = jax.jit(measure_horizon, static_argnums=(5,), static_argnames=("method",))


def _rotation(seed):
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


# --------------------------------------------------------------------------- scenes


def test_fcc_ball_interior_cells_have_twelve_touching_partners():
    y = fcc_ball(shells=2)
    assert y.shape == (55, 3) and n_cells_for_shells(1) == 13
    d = np.sqrt(np.sum((y[:, None] - y[None]) ** 2, axis=-1))
    np.fill_diagonal(d, np.inf)
    assert abs(np.min(d) - 2 * R0) < 1e-12
    interior = np.sqrt(np.sum(y * y, axis=1)) < 2 * R0 + 1e-9  # the centre and its first shell
    assert np.sum(interior) == 13
    assert np.all(np.sum(np.abs(d[interior] - 2 * R0) < 1e-9, axis=1) == 12)
    # the horizon of δ = 1.01 holds exactly the 12 touching partners; 8 slots overflow, reported
    nb = measure(jnp.asarray(y), jnp.ones(55), jnp.ones(55, bool), 1.01, R0, 16)
    assert int(nb.max_count) == 12 and not bool(nb.overflow)
    small = measure(jnp.asarray(y), jnp.ones(55), jnp.ones(55, bool), 1.01, R0, 8)
    assert bool(small.overflow) and int(small.max_count) == 12
    assert len(fcc_ball(n_cells=90)) == 90


def test_cell_list_matches_dense_in_3d():
    rng = np.random.default_rng(0)
    n = 210
    y = jnp.asarray(fcc_ball(n_cells=n) + rng.normal(scale=0.3, size=(n, 3)))
    size = jnp.asarray(1.0 + 0.2 * rng.uniform(size=n))
    alive = jnp.asarray(rng.uniform(size=n) > 0.2)
    a = measure(y, size, alive, 1.1, R0, 40, method="dense")
    b = measure(y, size, alive, 1.1, R0, 40, method="cells")
    for x, z in zip(a, b):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(z))


def test_disordered_ball_is_seeded_touching_at_most_and_dense():
    y = disordered_ball(3, 40)
    assert y.shape == (40, 3)
    np.testing.assert_array_equal(y, disordered_ball(3, 40))
    assert not np.array_equal(y, disordered_ball(4, 40))
    d = np.sqrt(np.sum((y[:, None] - y[None]) ** 2, axis=-1))
    np.fill_diagonal(d, np.inf)
    assert np.min(d) > 2 * R0 * (1 - 1e-6)
    assert np.max(np.sqrt(np.sum(y * y, axis=1))) < 1.5 * ball_radius(40, R0)
    assert 0.7 < ball_density(y) < 1.1 and abs(ball_density(fcc_ball(n_cells=40)) - 1.0) < 1e-12
    noise = draw_noise(3, 40, 0.5, "disordered3d")
    np.testing.assert_array_equal(noise.positions, y)


def test_scene_files_take_3d_positions_and_refuse_other_shapes(tmp_path):
    y = fcc_ball(shells=1)
    noise = draw_noise(0, 13, 0.3)
    save_scene(tmp_path / "ball.npz", y, noise)
    pos, back = load_scene(tmp_path / "ball.npz")
    np.testing.assert_array_equal(pos, y)
    for shape in ((13, 4), (13, 1)):
        with pytest.raises(ParameterError, match=r"\(N, 2\) or \(N, 3\).*got \(13, " + str(shape[1]) + r"\)"):
            check_scene(np.zeros(shape), noise)
        np.savez(tmp_path / "bad.npz", positions=np.zeros(shape), omega=noise.omega, dying=noise.dying)
        with pytest.raises(ParameterError, match=r"\(N, 2\) or \(N, 3\)"):
            load_scene(tmp_path / "bad.npz")


def test_cli_refuses_a_2d_option_with_a_3d_scene_before_any_work(tmp_path, capsys):
    save_scene(tmp_path / "ball.npz", fcc_ball(shells=1), draw_noise(0, 13, 0.3))
    out = tmp_path / "out"
    assert main(["simulate", "--scene", str(tmp_path / "ball.npz"), "--rings", "2", "--out", str(out)]) == 2
    assert "--rings" in capsys.readouterr().err
    assert main(["simulate", "--packing", "fcc", "--rings", "2", "--out", str(out)]) == 2
    assert "--rings" in capsys.readouterr().err
    assert main(["simulate", "--packing", "hex", "--shells", "2", "--out", str(out)]) == 2
    assert "--shells" in capsys.readouterr().err
    assert not out.exists()


# --------------------------------------------------------------------------- forces and F


def _random_bonds(seed, n=30):
    rng = np.random.default_rng(seed)
    y = jnp.asarray(fcc_ball(n_cells=n) + rng.normal(scale=0.8, size=(n, 3)))
    size = jnp.asarray(1.0 + 0.3 * rng.uniform(size=n))
    alive = jnp.asarray(rng.uniform(size=n) > 0.1)
    nb = measure(y, size, alive, 1.12, R0, n - 1)
    mat = Material()
    return y, size, alive, bonds(size, alive, nb, mat), mat


def test_forces_balance_pairwise_in_3d():
    y, size, alive, b, mat = _random_bonds(1)
    info = force_density(y, b, mat)
    force = cell_volume(size, mat.volume0)[:, None] * info.L
    scale = float(jnp.max(jnp.abs(force)))
    assert scale > 0
    assert float(jnp.max(jnp.abs(jnp.sum(force, axis=0)))) < 1e-12 * scale * len(y)
    assert float(jnp.max(jnp.abs(info.L[~alive]))) == 0.0
    # torque balance too: the bond forces are central
    torque = jnp.sum(jnp.cross(y, force), axis=0)
    assert float(jnp.max(jnp.abs(torque))) < 1e-10 * scale * float(jnp.max(jnp.abs(y)))
    assert np.all(np.isfinite(np.asarray(stiffness_bound(y, info, b, mat))))


def test_fcc_ball_without_growth_is_force_free():
    y = jnp.asarray(fcc_ball(shells=2))
    n = len(y)
    nb = measure(y, jnp.ones(n), jnp.ones(n, bool), 1.08, R0, 24)
    b = bonds(jnp.ones(n), jnp.ones(n, bool), nb, Material())
    L = force_density(y, b, Material()).L
    assert float(jnp.max(jnp.abs(L))) < 1e-14


def test_force_jacobian_matches_finite_differences_in_3d():
    y, size, alive, b, mat = _random_bonds(2, n=20)
    L = jax.jit(lambda z: force_density(z, b, mat).L)
    v = jnp.asarray(np.random.default_rng(3).normal(size=y.shape))
    ad = jax.jvp(L, (y,), (v,))[1]
    h = 1e-6
    fd = (L(y + h * v) - L(y - h * v)) / (2 * h)
    assert float(jnp.max(jnp.abs(ad - fd))) < 1e-6 * float(jnp.max(jnp.abs(ad)))


def test_population_growth_in_3d_is_the_cube_root_of_det_f():
    rng = np.random.default_rng(4)
    X0 = rng.normal(size=(12, 3))
    Fm = np.eye(3) + 0.1 * rng.normal(size=(3, 3))
    X1 = X0 @ Fm.T + 3.0
    mask = jnp.ones(12, bool)
    d = population_growth(jnp.asarray(X0), jnp.asarray(X1), mask)
    np.testing.assert_allclose(np.asarray(d.F), Fm, atol=1e-12)
    np.testing.assert_allclose(float(d.g), np.cbrt(np.linalg.det(Fm)) - 1, atol=1e-12)
    np.testing.assert_allclose(np.asarray(deformation_gradient_pairs(jnp.asarray(X0), jnp.asarray(X1))), Fm, atol=1e-12)
    # rotations, translations and permutations of the scene leave g as it is
    Q, perm = _rotation(5), rng.permutation(12)
    moved = population_growth(jnp.asarray(X0[perm] @ Q.T + 7.0), jnp.asarray(X1[perm] @ Q.T - 2.0), mask)
    assert abs(float(moved.g) - float(d.g)) < 1e-12
    np.testing.assert_allclose(a2(0.5, dim=3), np.cbrt(0.5) - 1)
    np.testing.assert_array_equal(a2(np.array([0.0, 0.5])), np.sqrt([1.0, 0.5]) - 1)


def test_coplanar_survivors_are_degenerate_in_3d():
    flat = np.concatenate([hex_lattice(2, R0), np.zeros((19, 1))], axis=1)
    d = population_growth(jnp.asarray(flat), jnp.asarray(flat * 0.9), jnp.ones(19, bool))
    assert int(d.status) in (Status.SINGULAR_REFERENCE, Status.DEGENERATE_REFERENCE) and np.isnan(float(d.g))
    thin = flat + np.concatenate([np.zeros((19, 2)), 1e-3 * np.random.default_rng(0).normal(size=(19, 1))], axis=1)
    d = population_growth(jnp.asarray(thin), jnp.asarray(thin * 0.9), jnp.ones(19, bool))
    assert int(d.status) in (Status.SINGULAR_REFERENCE, Status.DEGENERATE_REFERENCE)
    few = population_growth(jnp.asarray(thin[:3]), jnp.asarray(thin[:3]), jnp.ones(3, bool))
    assert int(few.status) == Status.TOO_FEW_SURVIVORS


# --------------------------------------------------------------------------- simulations


def test_a_flat_3d_scene_moves_as_the_2d_scene():
    noise = draw_noise(0, 19, 0.2)
    flat = hex_lattice(2, R0)
    two = simulate(POINT, noise, Settings(rings=2), flat)
    three = simulate(POINT, noise, Settings(rings=2), np.concatenate([flat, np.zeros((19, 1))], axis=1))
    assert Status.of(two.status).ok
    assert int(three.status) in (Status.SINGULAR_REFERENCE, Status.DEGENERATE_REFERENCE) and np.isnan(float(three.g))
    y2, y3 = np.asarray(two.positions), np.asarray(three.positions)
    assert np.max(np.abs(y3[:, 2])) == 0.0
    assert np.max(np.abs(y3[:, :2] - y2)) < 1e-3
    np.testing.assert_array_equal(np.asarray(three.alive), np.asarray(two.alive))
    in_plane = population_growth(jnp.asarray(three.reference_positions[:, :2]), jnp.asarray(y3[:, :2]), three.alive)
    assert abs(float(in_plane.g) - float(two.g)) < 1e-5


Y13 = fcc_ball(shells=1)
# the pairwise density rule is rotation-invariant (the Gershgorin bound is per component, so a
# rotation changes the relaxation path), so a rotated scene differs from the original by rounding
TIGHT = Settings(tol=1e-10, density_rule="pairwise")


@pytest.fixture(scope="module")
def ball_run():
    """13 cells, 4 of them dying: the survivors form a network without floppy modes."""
    noise = draw_noise(0, 13, 0.3)
    return noise, simulate(POINT, noise, Settings(tol=1e-10, density_rule="pairwise", derivatives=True), Y13)


def test_fcc_packing_is_the_fcc_ball():
    positions, _ = prepare_scene(
        Noise(*(np.asarray(v)[None] for v in draw_noise(0, 13, 0.3)[:2])), Settings(packing="fcc", shells=1)
    )
    np.testing.assert_array_equal(positions, Y13)
    assert scene_cells(Settings(packing="disordered3d", shells=2)) == 55


def test_g_is_invariant_under_rigid_motions_and_permutations(ball_run):
    noise, r = ball_run
    assert Status.of(r.status).ok and np.asarray(r.positions).shape == (13, 3)
    assert np.asarray(r.F).shape == (3, 3)
    np.testing.assert_allclose(float(r.g), np.cbrt(float(r.J)) - 1, atol=1e-14)
    perm = np.random.default_rng(6).permutation(13)
    noise_p = noise._replace(omega=noise.omega[perm], dying=noise.dying[perm], rank=None)
    plain = simulate(POINT, noise, TIGHT, Y13)
    assert abs(float(plain.g) - float(r.g)) < 1e-8
    for Q in (np.eye(3), _rotation(7), _rotation(8)):
        moved = simulate(POINT, noise_p, TIGHT, Y13[perm] @ Q.T + np.array([3.0, -1.0, 2.0]))
        assert Status.of(moved.status).ok and abs(float(moved.g) - float(plain.g)) < 1e-6


def test_derivatives_match_finite_differences_in_3d(ball_run):
    noise, r = ball_run
    assert int(r.floppy_modes) == 0
    point, h = np.array(POINT), 1e-4  # the relaxation's tolerance over 2h stays far below the bound
    for i in (0, 2):  # δ and β (∂g/∂α is 0 in the paper's model)
        e = np.zeros(3)
        e[i] = h
        up = float(simulate(Params(*(point + e)), noise, TIGHT, Y13).g)
        down = float(simulate(Params(*(point - e)), noise, TIGHT, Y13).g)
        assert abs(float(r.dg[i]) - (up - down) / (2 * h)) < 1e-4, i
    assert float(r.dg[2]) != 0.0


def test_both_layouts_run_3d_batches():
    noise = noises_for_seeds([0], 13, 0.3)
    samples = np.array([[1.08, 0.6, 0.5], [1.12, 0.5, 0.8]])
    queue = simulate_batch(samples, noise, TIGHT, Y13, layout="queue")
    assert np.asarray(queue.result.positions).shape == (1, 2, 13, 3)
    for c, row in enumerate(samples):
        lean = simulate(Params(*row), noise.select(0), TIGHT, Y13)
        assert int(queue.result.status[0, c]) == int(lean.status)
        assert abs(float(queue.result.g[0, c]) - float(lean.g)) < 1e-6


def test_sobol_and_animate_run_on_the_fcc_ball_and_the_studies_refuse_rings_for_it(tmp_path, capsys):
    out = tmp_path / "sobol"
    # d = 0.3: at the default 0.5 one sample's survivors rearrange on this 13-cell ball (non_affine, both
    # seeds), and with R = 1 Method 1 needs every sample converged
    args = ["--packing", "fcc", "--shells", "1", "--N", "2", "--R", "1", "--d", "0.3", "--out", str(out)]
    assert main(["sobol", *args]) == 0
    assert (out / "indices.json").exists()
    movie = tmp_path / "movie"
    assert main(["animate", "--packing", "fcc", "--shells", "1", "--frames", "3", "--out", str(movie)]) in (0, 3)
    assert (movie / "animation.gif").exists() and (movie / "animation_before_after.png").exists()
    # the sweep, calibration and emulated study run 3-D scenes (tests/test_three_d_studies.py); a
    # 2-D size option is still refused before any work
    for command in (["sweep"], ["calibrate", "--observed-g", "-0.1"], ["sobol", "--emulator"]):
        assert main([*command, "--packing", "fcc", "--rings", "1", "--out", str(tmp_path / "no")]) == 2
        assert "--rings sizes the 2-D packings" in capsys.readouterr().err
    assert not (tmp_path / "no").exists()
