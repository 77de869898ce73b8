"""Each cell's own radius (``Noise.radius``, ρ over r0): radii of 1 are the paper's run bit for bit, a
scene of two radius classes relaxes to bonds of length (ρj + ρk) r0, dying cells shrink to α ρ and
are removed, and a label image of discs of two sizes gives their radii (19-cell scenes: the shape the
other quick tests compile)."""

import jax
import numpy as np
import pytest
from conftest import SMALL

from jaxpd import Noise, ParameterError, Params, Status, draw_noise, load_scene, save_scene, simulate

R0 = SMALL.material.r0


def _leaves_equal(a, b) -> list[str]:
    """The fields of two results that differ in any bit (NaN equal to NaN)."""
    differ = []
    for name, x, y in zip(a._fields, a, b):
        pairs = zip(jax.tree_util.tree_leaves(x), jax.tree_util.tree_leaves(y))
        if not all(np.array_equal(np.asarray(u), np.asarray(v), equal_nan=True) for u, v in pairs):
            differ.append(name)
    return differ


def test_radii_of_one_are_the_run_without_radii(base_case):
    params, noise, plain = base_case
    ones = simulate(params, noise._replace(radius=np.ones(19)), SMALL)
    assert _leaves_equal(plain, ones) == []


def _two_triangles():
    """Four cells of radii r0, 1.5 r0, r0, 1.5 r0 (A, B, C, D) touching along the five edges of two
    triangles A-B-C and D-B-C, in units of r0; A and D are beyond each other's horizon."""
    rho = np.array([1.0, 1.5, 1.0, 1.5])
    b, c = np.array([0.0, 0.0]), np.array([2.5, 0.0])
    a = np.array([1.7, np.sqrt(2.5**2 - 1.7**2)])  # |AB| = 2.5, |AC| = 2
    d = np.array([1.8, -np.sqrt(3.0**2 - 1.8**2)])  # |DB| = 3, |DC| = 2.5
    return np.stack([a, b, c, d]), rho, [(0, 1), (0, 2), (1, 2), (1, 3), (2, 3)]


def test_two_radius_classes_relax_to_touching_bonds():
    """From a stretched, jittered start, no cell dying and β = 0, the reference Y0 has every bond at
    the force-free length (ρj + ρk) r0 of the cells' own radii. Fifteen lone cells far away (no
    partner: they feel no force) make it the 19-cell shape."""
    y, rho, edges = _two_triangles()
    lone = np.stack(np.meshgrid(np.arange(5), np.arange(3)), -1).reshape(-1, 2) * 10.0 + [20.0, 20.0]
    jitter = np.random.default_rng(0).normal(0.0, 0.02, y.shape)
    positions = np.concatenate([1.03 * y + jitter, lone]) * R0
    radius = np.concatenate([rho, np.ones(15)])
    noise = Noise(omega=np.full(19, 0.5), dying=np.zeros(19, bool), radius=radius)
    r = simulate(Params(beta=0.0), noise, SMALL, positions)
    assert Status.of(r.status) is Status.CONVERGED
    y_ref = np.asarray(r.reference_positions)
    for j, k in edges:
        assert np.linalg.norm(y_ref[j] - y_ref[k]) == pytest.approx((rho[j] + rho[k]) * R0, rel=1e-4), (j, k)
    assert np.linalg.norm(y_ref[0] - y_ref[3]) > 2 * 1.08 * 1.5 * R0  # A and D stay unbonded
    assert np.allclose(r.initial_size, radius) and np.allclose(r.size, radius)


def test_dying_cells_shrink_to_alpha_rho_and_are_removed():
    noise = draw_noise(3, 19, 0.5)
    rho = np.where(np.arange(19) % 2 == 0, 1.2, 0.9)
    params = Params(1.08, 0.5, 0.5)
    r = simulate(params, noise._replace(radius=rho), SMALL)
    assert Status.of(r.status) is Status.CONVERGED
    g0 = np.cbrt(noise.omega * params.beta + 1.0) - 1.0
    dying = noise.dying
    assert np.allclose(r.initial_size, rho * (1.0 + g0), rtol=1e-12)
    assert np.allclose(np.asarray(r.size)[dying], params.alpha * rho[dying], rtol=1e-12)
    assert not np.any(np.asarray(r.alive)[dying]) and np.all(np.asarray(r.alive)[~dying])
    assert np.allclose(np.asarray(r.size)[~dying], np.asarray(r.initial_size)[~dying])


def test_scene_files_carry_the_radii_and_the_checks_read_them(tmp_path):
    y = np.array([[0.0, 0.0], [9.0, 0.0]])  # 9 μm apart: fine for cells of r0 = 5 μm
    noise = Noise(omega=np.full(2, 0.5), dying=np.zeros(2, bool))
    np.savez(tmp_path / "old.npz", positions=y, omega=noise.omega, dying=noise.dying)
    assert load_scene(tmp_path / "old.npz")[1].radius is None
    save_scene(tmp_path / "own.npz", y, noise._replace(radius=np.array([1.0, 0.8])))
    assert load_scene(tmp_path / "own.npz")[1].radius.tolist() == [1.0, 0.8]
    with pytest.raises(ParameterError, match=r"cells 0 and 1 overlap: .* closer than 10 μm \(cells of radii"):
        save_scene(tmp_path / "big.npz", y, noise._replace(radius=np.array([2.0, 2.0])))
    with pytest.raises(ParameterError, match=r"radius \(each cell's radius over r0\) must be finite numbers > 0"):
        save_scene(tmp_path / "bad.npz", y, noise._replace(radius=np.array([1.0, 0.0])))
    with pytest.raises(ParameterError, match=r"radius \(each cell's radius over r0\) must have shape \(2,\)"):
        save_scene(tmp_path / "bad.npz", y, noise._replace(radius=np.ones(3)))


def test_discs_of_two_sizes_give_their_radii(tmp_path):
    """Touching discs of 8 and 12 px (4 and 6 μm) give ρ = radius / r0 within 5 %, the positions
    in μm as measured; ``jaxpd scene`` writes them, ``--one-radius`` the older scaled scene."""
    draw = pytest.importorskip("skimage.draw")
    from jaxpd.cli import main
    from jaxpd.model.labels import scene_from_labels

    a = np.zeros((60, 90), np.int32)
    for label, (centre, radius) in enumerate([((30, 25), 8), ((30, 45.5), 12), ((30, 66), 8)], start=1):
        rr, cc = draw.disk(centre, radius, shape=a.shape)
        a[rr, cc] = label
    scene = scene_from_labels(a, 0.5)
    assert np.allclose(scene.noise.radius, np.array([4.0, 6.0, 4.0]) / R0, rtol=0.05)
    assert np.allclose(scene.positions, [[12.5, 15.0], [22.75, 15.0], [33.0, 15.0]], atol=0.25)
    np.save(tmp_path / "labels.npy", a)
    for extra, radius in (([], scene.noise.radius), (["--one-radius"], None)):
        out = tmp_path / f"scene{len(extra)}.npz"
        assert (
            main(["scene", "--labels", str(tmp_path / "labels.npy"), "--pixel-size", "0.5", *extra, "--out", str(out)])
            == 0
        )
        loaded = load_scene(out)[1].radius
        assert (loaded is None) if radius is None else np.allclose(loaded, radius)
