"""The population's stiffness (jaxpd.model.stiffness): the energy's Hessian is symmetric, the
affine modulus of a touching lattice is the model's bulk modulus, the outer boundary is the
packing's outer shell, AD of the relaxed energy matches a finite difference of the holding
forces' virial, the ratio is 1 without death, and a study keeps it only when asked."""

import concurrent.futures
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxpd import Params, Settings, draw_noise, noises_for_seeds, simulate, simulate_batch
from jaxpd.cli import main
from jaxpd.model.neighbours import default_capacity
from jaxpd.model.packing import hex_lattice
from jaxpd.model.packing3d import fcc_ball
from jaxpd.model.params import Material, MaterialParams
from jaxpd.model.stiffness import boundary_virial, job_moduli, outer_boundary, stiffness_matrix, stiffness_ratios
from jaxpd.studies.design import TABLE1
from jaxpd.studies.outputs import output_values
from jaxpd.studies.runner import RunOptions, run_study

M = Material()
INPUTS = MaterialParams(M.E, M.nu, M.s_max)
S2 = Settings(rings=2)
BALL = Settings(packing="fcc", shells=1)  # 13 cells
K_OF = jax.jit(stiffness_matrix, static_argnames=("material", "capacity"))
VIRIAL = jax.jit(boundary_virial, static_argnames=("material", "capacity"))


def _moduli(y, size, alive):
    """The moduli with the slots :func:`stiffness_ratios` starts from (so they compile once)."""
    return job_moduli(jnp.asarray(y), jnp.asarray(size), jnp.asarray(alive), 1.08, INPUTS, M, _slots(y))[0]


def _slots(y):
    return default_capacity(len(y))


def _touching(positions, size=None):
    n = len(positions)
    return jnp.asarray(positions), jnp.ones(n) if size is None else jnp.asarray(size), jnp.ones(n, bool)


@pytest.fixture(scope="module")
def scenes():
    """Two configurations with sizes that differ: the end of a death process on the 19-cell scene
    at d = 0.5, and the 55-cell fcc ball with sizes 0.97–1.03, a third of its cells removed."""
    r = simulate(Params(1.08, 0.5, 0.5), draw_noise(0, 19, 0.5), S2)
    hexes = tuple(jnp.asarray(np.asarray(v)) for v in (r.positions, r.size, r.alive))
    rng = np.random.default_rng(1)
    ball = fcc_ball(2, r0=M.r0)
    alive = rng.uniform(size=len(ball)) > 0.33
    sizes = rng.uniform(0.97, 1.03, len(ball))
    return {"2-D": hexes, "3-D": (jnp.asarray(ball), jnp.asarray(sizes), jnp.asarray(alive))}


@pytest.mark.parametrize("dim", ["2-D", "3-D"])
def test_the_stiffness_is_the_hessian_of_an_energy(scenes, dim):
    y, size, alive = scenes[dim]
    assert float(jnp.ptp(jnp.where(alive, size, 1.0))) > 0.05  # sizes differ: the dual horizon is not the horizon
    K, max_count = K_OF(y, size, alive, 1.08, M, _slots(y))
    assert int(max_count) <= _slots(y)
    assert float(jnp.max(jnp.abs(K - K.T))) < 1e-12 * float(jnp.max(jnp.abs(K)))  # ΔV L: the gradient of Σ ΔV_j W_j
    dv = jnp.repeat(jnp.where(alive, size**3 * M.volume0, 1.0), y.shape[-1])
    density = K / dv[:, None]  # −∂L/∂y, of the force density itself
    assert float(jnp.max(jnp.abs(density - density.T))) > 1e-3 * float(jnp.max(jnp.abs(density)))  # L alone is not


def test_a_touching_lattice_has_the_model_bulk_modulus():
    # bonds at their force-free length: every bonded cell dilates by θ = 3ε under the stretch and
    # its deviatoric elongation is 0, so its energy is ΔV κ θ²/2: 9κ/4 per unit area over (2ε)² in
    # the plane (n = 3 in both), κ in space
    for positions, expect in ((hex_lattice(2, M.r0), 9 * M.kappa / 4), (fcc_ball(2, r0=M.r0), M.kappa)):
        moduli = _moduli(*_touching(positions))
        assert float(moduli.born) == pytest.approx(expect, rel=1e-12)
        assert float(moduli.relaxed) < float(moduli.born) * (1 - 1e-3)  # the outer cells' bonds differ: it relaxes
    moduli = _moduli(*_touching(fcc_ball(1, r0=M.r0)))  # one centre, held symmetrically: it does not move
    assert float(moduli.relaxed) == pytest.approx(float(moduli.born), rel=1e-10)


def test_the_outer_boundary_is_the_outer_shell():
    y, _, alive = _touching(hex_lattice(5, M.r0))
    radius = np.linalg.norm(np.asarray(y), axis=1) / M.r0
    outer = radius > 8.3  # ring 5 lies at 8.66–10 r0, ring 4 within 8 r0
    assert np.array_equal(np.asarray(outer_boundary(y, alive)), outer) and outer.sum() == 30
    hole = alive.at[int(np.argmin(radius))].set(False)  # a hole inside is not the outside
    assert np.array_equal(np.asarray(outer_boundary(y, hole)), outer)
    ball, _, all_alive = _touching(fcc_ball(2, r0=M.r0))
    shell = np.linalg.norm(np.asarray(ball), axis=1) / M.r0 > 2.5  # the 13 cells within 2 r0 are inside
    assert np.array_equal(np.asarray(outer_boundary(ball, all_alive)), shell) and shell.sum() == 42


@pytest.mark.parametrize("dim", ["2-D", "3-D"])
def test_ad_of_the_relaxed_energy_matches_the_virial(scenes, dim):
    y, size, alive = scenes[dim]
    moduli = _moduli(y, size, alive)
    per_volume = y.shape[-1] ** 2 * float(moduli.volume)
    ad = float(moduli.relaxed) * per_volume  # uᵀ K̃ u
    eps = 1e-5
    virial = [VIRIAL(y, size, alive, 1.08, M, _slots(y), e) for e in (eps, -eps)]
    fd = (virial[0] - virial[1]) / (2 * eps)
    assert float(fd) == pytest.approx(ad, rel=1e-6)
    assert abs(float(moduli.born) * per_volume - ad) > 1e-5 * ad  # the affine value is not what the virial sees


@pytest.mark.parametrize("settings", [S2, BALL], ids=["2-D", "3-D"])
def test_the_stiffness_is_one_without_death(settings):
    n = 19 if settings.packing == "hex" else 13
    r = simulate_batch(np.array([[1.08, 0.5, 0.5]]), noises_for_seeds([0], n, 0.0, settings.packing), settings).result
    flat = jax.tree.map(lambda v: np.asarray(v)[0], r)
    ratios = stiffness_ratios(flat, np.array([1.08]), MaterialParams(), settings.material)
    assert ratios["stiffness"][0] == pytest.approx(1.0, abs=1e-9)
    assert ratios["stiffness_born"][0] == pytest.approx(1.0, abs=1e-9)


@pytest.mark.slow
def test_death_softens_the_population_but_not_its_affine_modulus():
    # the independent computation: Born 1.000–1.001 on five 91-cell scenes at d 0.4–0.6
    settings = Settings(rings=5)
    for d in (0.4, 0.6):
        r = simulate_batch(np.array([[1.08, 0.5, 0.5]]), noises_for_seeds(range(5), 91, d), settings).result
        flat = jax.tree.map(lambda v: np.asarray(v)[:, 0], r)
        ratios = stiffness_ratios(flat, np.full(5, 1.08), MaterialParams(), settings.material)
        ok = np.asarray(flat.status) == 0
        assert ok.sum() >= 4
        born, relaxed = ratios["stiffness_born"][ok], ratios["stiffness"][ok]
        assert np.all(np.abs(born - 1.0) < 0.005)
        assert np.all(relaxed < born - 0.1)


def test_a_study_keeps_the_stiffness_only_when_asked(tmp_path):
    samples, seeds, quiet = np.array([[1.08, 0.5, 0.5]]), [0], RunOptions(progress=False)
    plain = run_study(samples, seeds, 0.0, S2, tmp_path, options=quiet)
    assert "stiffness" not in plain.data and plain.computed_chunks == 1
    with pytest.raises(ValueError, match="stiffness"):
        output_values("stiffness", plain.data)
    asked_design = TABLE1.with_outputs(["g", "stiffness"])
    asked = run_study(samples, seeds, 0.0, S2, tmp_path, options=quiet, design=asked_design)
    assert asked.computed_chunks == 1  # the chunk on disk had no stiffness: computed again, with it
    assert np.array_equal(asked.data["g"], plain.data["g"])
    assert float(output_values("stiffness", asked.data)[0, 0]) == pytest.approx(1.0, abs=1e-9)
    again = run_study(samples, seeds, 0.0, S2, tmp_path, options=quiet)
    assert again.computed_chunks == 0 and "stiffness" not in again.data  # a study that does not ask reads it
    with concurrent.futures.ThreadPoolExecutor(1) as pool:  # an executor's chunks carry it back too
        remote = run_study(
            samples, seeds, 0.0, S2, None, options=RunOptions(progress=False, executor=pool), design=asked_design
        )
    assert np.array_equal(remote.data["stiffness"], asked.data["stiffness"])


def test_simulate_writes_the_stiffness_when_asked(tmp_path):
    argv = ["simulate", "--rings", "2", "--d", "0.5"]
    assert main([*argv, "--out", str(tmp_path / "a")]) == 0
    assert "stiffness" not in json.loads((tmp_path / "a" / "result.json").read_text())
    assert main([*argv, "--stiffness", "--out", str(tmp_path / "b")]) == 0
    record = json.loads((tmp_path / "b" / "result.json").read_text())
    assert record["stiffness"] > 0 and abs(record["stiffness_born"] - 1.0) < 0.01
