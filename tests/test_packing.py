"""The disordered packing (jaxpd.model.packing): deterministic per seed, at the lattice's density, no
overlap beyond contact, its neighbour counts reported, and carried through every layout as part
of a seed's noise."""

import dataclasses

import numpy as np
import pytest

import jaxpd
from jaxpd import ParameterError, Params, Settings
from jaxpd.model.packing import (
    VACANCY,
    disc_radius,
    disordered_packing,
    hex_lattice,
    largest_void,
    n_cells_for_rings,
    packing_stats,
)
from jaxpd.model.scene import draw_noise
from jaxpd.studies.runner import RunOptions, run_study

R0 = 5.0


def test_same_seed_same_packing_other_seed_other_packing():
    a, b = disordered_packing(3, 37), disordered_packing(3, 37)
    assert np.array_equal(a, b)
    assert not np.allclose(a, disordered_packing(4, 37))
    a[0] = 1e9  # a copy: the kept packing is not changed through it
    assert np.array_equal(disordered_packing(3, 37), b)


@pytest.mark.parametrize("n", [19, 37, 91])
def test_no_overlap_beyond_contact_and_compact(n):
    y = disordered_packing(0, n, R0)
    stats = packing_stats(y, R0, reach=2.05 * R0)
    assert stats["n_cells"] == n
    assert stats["min_distance_over_2r0"] > 1 - 1e-6  # touching at most
    assert sum(stats["contacts_histogram"].values()) == n
    # one compact cluster: every cell touches at least two others, the density is near the lattice's
    assert stats["contacts_min"] >= 2
    assert 0.85 < stats["density_vs_lattice"] <= 1.0
    assert np.allclose(np.mean(y, axis=0), 0.0, atol=1e-9)


def test_density_against_the_lattice():
    # the drawing disc holds one centre per 2 sqrt(3) r0^2, the area of a hexagonal cell of spacing 2 r0
    n = 91
    assert np.pi * disc_radius(n, R0) ** 2 / n == pytest.approx(2 * np.sqrt(3) * R0**2)
    lattice = hex_lattice(5, R0)
    stats = packing_stats(lattice, R0)
    assert stats["density_vs_lattice"] == pytest.approx(1.0)
    assert packing_stats(lattice * 1.1, R0)["density_vs_lattice"] == pytest.approx(1 / 1.21)
    assert stats["contacts_max"] == 6 and stats["min_distance_over_2r0"] == pytest.approx(1.0)


def test_stats_count_partners_within_the_reach():
    stats = packing_stats(hex_lattice(1, R0), R0, reach=2 * R0 * 1.01)
    assert stats["partners_max"] == 6 and stats["partners_min"] == 3


def test_packing_is_independent_of_d_and_omega_of_packing():
    a = draw_noise(5, 37, 0.3, packing="disordered")
    b = draw_noise(5, 37, 0.7, packing="disordered")
    h = draw_noise(5, 37, 0.3)
    assert np.array_equal(a.positions, b.positions)
    assert np.array_equal(a.omega, h.omega) and np.array_equal(a.dying, h.dying)  # same ω draws as hex
    assert h.positions is None
    assert np.all(a.dying <= b.dying)  # nested dying subsets


def test_refusals():
    with pytest.raises(ParameterError, match="packing must be one of hex, disordered"):
        draw_noise(0, 7, 0.5, packing="square")
    with pytest.raises(ParameterError, match="packing must be one of hex, disordered, fcc, disordered3d"):
        Settings(packing="square").validate()
    with pytest.raises(ParameterError, match="seed must be an integer >= 0"):
        disordered_packing(-1, 7)
    noise = draw_noise(0, 7, 0.5, packing="disordered")
    with pytest.raises(ParameterError, match="given twice"):
        jaxpd.simulate(Params(), noise, Settings(rings=1), positions=hex_lattice(1))
    with pytest.raises(ParameterError, match="gives every seed its own positions"):
        jaxpd.simulate(Params(), draw_noise(0, 7, 0.5), Settings(rings=1, packing="disordered"))


def test_a_disordered_seed_runs_on_its_own_packing_in_every_layout():
    settings = Settings(rings=2, packing="disordered")
    n = n_cells_for_rings(2)
    noises = jaxpd.noises_for_seeds([0, 1], n, 0.5, "disordered")
    samples = np.array([[1.08, 0.6, 0.5], [1.05, 0.8, 0.2]])
    cores = jaxpd.simulate_batch(samples, noises, settings, layout="cores")
    queue = jaxpd.simulate_batch(samples, noises, settings, lanes=2)
    assert np.all(np.asarray(cores.result.status) == 0)
    # the queue's vmapped rounding order moves g by ~1e-6 (benchmarks/fidelity.py); another
    # seed's packing would move it by ~1e-2
    np.testing.assert_allclose(np.asarray(queue.result.g), np.asarray(cores.result.g), rtol=0, atol=1e-4)
    # each seed starts from its own packing: the reference positions are that packing
    for r in range(2):
        ref = np.asarray(cores.result.reference_positions)[r, 0]
        one = jaxpd.simulate(Params(1.08, 0.6, 0.5), noises.select(r), settings)
        assert float(one.g) == float(np.asarray(cores.result.g)[r, 0])
        assert np.asarray(one.reference_positions).shape == ref.shape
    # and the same ω on the lattice gives another g
    hex_g = jaxpd.simulate_batch(samples, noises._replace(positions=None), dataclasses.replace(settings, packing="hex"))
    assert not np.allclose(np.asarray(hex_g.result.g), np.asarray(cores.result.g))


def test_a_study_of_disordered_seeds_is_resumable(tmp_path):
    settings = Settings(rings=1, packing="disordered")
    samples = np.array([[1.08, 0.7, 0.5], [1.1, 0.9, 0.3]])
    first = run_study(samples, [0, 1], 0.5, settings, tmp_path / "s", options=RunOptions(chunk_size=2, progress=False))
    again = run_study(samples, [0, 1], 0.5, settings, tmp_path / "s", options=RunOptions(chunk_size=2, progress=False))
    assert again.computed_chunks == 0
    np.testing.assert_array_equal(first.data["g"], again.data["g"])
    hexed = run_study(
        samples, [0, 1], 0.5, dataclasses.replace(settings, packing="hex"), options=RunOptions(progress=False)
    )
    assert not np.allclose(hexed.data["g"], first.data["g"])


def _vacancy_free(y, dim):
    gap, _ = largest_void(y, R0)
    return not gap > VACANCY[dim]


def test_a_missing_cell_is_a_vacancy():
    lattice = hex_lattice(4, R0)
    assert largest_void(lattice, R0)[0] == pytest.approx(2 / np.sqrt(3))  # the lattice's own gap
    gap, where = largest_void(lattice[1:], R0)  # the centre cell removed
    assert gap == pytest.approx(2.0) and np.allclose(where, 0.0, atol=1e-9)


# the rule: no point deeper than 2 r0 inside the centres' hull is farther than VACANCY (1.5 r0 in the
# plane; the lattice's own gap is 1.155) from every centre. Before the fill, seed 0 of 91 cells had a
# missing cell (a gap of 2.0) and seed 5 of 37 cells a gap of 1.61.
@pytest.mark.parametrize("n", [19, 37, 91])
def test_disordered_packings_have_no_vacancy(n):
    assert all(_vacancy_free(disordered_packing(seed, n, R0), 2) for seed in range(6))


@pytest.mark.slow
def test_large_and_3d_disordered_packings_have_no_vacancy():
    from jaxpd.model.packing3d import disordered_ball

    assert all(_vacancy_free(disordered_packing(seed, 331, R0), 2) for seed in range(4))
    assert all(_vacancy_free(disordered_ball(seed, 55, R0), 3) for seed in range(4))
