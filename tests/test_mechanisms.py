"""The mechanisms beyond the paper (jaxpd.model.mechanisms): neutral values are today's
jobs and numbers, the new streams never move the old draws, and each mechanism does what its
row says, on the 19-cell scene (rings 2) and the 13-cell fcc ball."""

import json
import re

import numpy as np
import pytest

from jaxpd import ParameterError, Settings, draw_noise, noises_for_seeds, simulate_batch
from jaxpd.cli import main
from jaxpd.model.inputs import TABLE
from jaxpd.model.mechanisms import MECHANISMS
from jaxpd.model.packing import disordered_packing, hex_lattice
from jaxpd.model.scene import scene_cells
from jaxpd.solve.batch import design_jobs

S2 = Settings(rings=2)
NEUTRAL = {name: TABLE[name].default for name in MECHANISMS}


def _noises(settings=S2, seeds=(0, 1), d=0.5):
    return noises_for_seeds(list(seeds), scene_cells(settings), d, settings.packing, settings.material.r0)


def test_new_streams_come_after_the_old_draws():
    for seed, packing in ((3, "hex"), (4, "disordered")):
        noise = draw_noise(seed, 19, 0.4, packing)
        rng = np.random.default_rng(np.random.SeedSequence(seed))
        assert np.array_equal(noise.omega, rng.uniform(0.0, 1.0, size=19))
        order = rng.permutation(19)
        assert np.array_equal(noise.rank[order], np.arange(19))
        assert np.array_equal(noise.u, rng.uniform(0.0, 1.0, size=19))
        assert np.array_equal(noise.z, rng.standard_normal(19))
    assert np.array_equal(noise.positions, disordered_packing(4, 19))


def test_neutral_mechanisms_are_todays_jobs_and_numbers():
    noises = _noises()
    samples = np.array([[1.08, 0.5, 0.5], [1.1, 0.7, 0.2]])
    jobs = design_jobs(samples, noises, fixed=NEUTRAL, positions=hex_lattice(2, 5.0))
    today = design_jobs(samples, noises)
    assert all(getattr(jobs.noise, f) is None for f in ("shrink", "necrotic", "stiffness", "adhesion"))
    assert np.array_equal(jobs.noise.rank, today.noise.rank) and np.array_equal(jobs.noise.dying, today.noise.dying)
    a = simulate_batch(samples, noises, S2).result
    b = simulate_batch(samples, noises, S2, fixed=NEUTRAL).result
    assert np.array_equal(a.g, b.g) and np.array_equal(a.positions, b.positions)


def test_each_dying_cell_shrinks_to_its_own_alpha():
    noises = _noises(seeds=(2,))
    s, alpha = 0.6, 0.5
    r = simulate_batch(np.array([[1.08, alpha, 0.5]]), noises, S2, fixed={"alpha_spread": s}).result
    dying = noises.dying[0]
    assert int(r.status[0, 0]) == 0 and not np.any(np.asarray(r.alive)[0, 0][dying])
    expect = np.clip(alpha * (1.0 + s * (2.0 * noises.u[0] - 1.0)), 0.05, 1.0)
    np.testing.assert_allclose(np.asarray(r.size)[0, 0][dying], expect[dying], rtol=0, atol=1e-15)
    assert np.ptp(expect[dying]) > 0.2  # the sizes do differ


@pytest.mark.parametrize("alpha", [0.3, 0.8])
def test_necrosis_only_at_beta_0_is_alpha_1(alpha):
    noises = _noises(seeds=(1,))
    necrotic = simulate_batch(np.array([[1.08, alpha, 0.0]]), noises, S2, fixed={"necrotic_fraction": 1.0}).result
    unshrunk = simulate_batch(np.array([[1.08, 1.0, 0.0]]), noises, S2).result
    assert int(necrotic.status[0, 0]) == 0 and int(necrotic.load_steps[0, 0]) == 1
    assert np.array_equal(necrotic.g, unshrunk.g) and np.array_equal(necrotic.positions, unshrunk.positions)


def test_necrotic_cells_are_the_first_of_the_death_order():
    noises = _noises(seeds=(0, 1, 2), d=0.6)
    jobs = design_jobs(np.array([[1.08, 0.5, 0.5]] * 3), noises, fixed={"necrotic_fraction": [0.0, 0.5, 1.0]})
    necrotic = jobs.noise.necrotic.reshape(3, 3, -1)
    dying = jobs.noise.dying.reshape(3, 3, -1)
    assert not necrotic[:, 0].any() and np.array_equal(necrotic[:, 2], dying[:, 2])
    assert np.all(necrotic[:, 1] <= dying[:, 1]) and np.all(necrotic[:, 1] <= necrotic[:, 2])
    assert np.array_equal(necrotic[:, 1].sum(-1), np.round(0.5 * dying[:, 1].sum(-1)))


def _mean_gap(pos, cells):
    p = pos[cells]
    gaps = np.linalg.norm(p[:, None] - p[None], axis=-1)
    return gaps.sum() / (len(p) * (len(p) - 1))


def test_a_long_death_length_makes_one_compact_cluster():
    settings = Settings(rings=5)
    pos = hex_lattice(5, 5.0)
    noises = _noises(settings, seeds=range(8), d=0.2)
    samples = np.array([[1.08, 0.5, 0.5]])
    clustered = design_jobs(samples, noises, fixed={"death_length": 8.0}, positions=pos).noise.dying
    scattered = noises.dying
    assert np.array_equal(clustered.sum(-1), scattered.sum(-1))
    ratio = np.mean([_mean_gap(pos, c) for c in clustered]) / np.mean([_mean_gap(pos, c) for c in scattered])
    assert ratio < 0.7  # 0.60 here; the most compact set, the 18 cells nearest the centre, 0.44
    # nested across d: the dying set at 0.2 lies inside that at 0.4
    wider = design_jobs(samples, noises, fixed={"death_length": 8.0, "d": 0.4}, positions=pos).noise.dying
    assert np.all(clustered <= wider)


def test_mechanisms_in_three_dimensions():
    settings = Settings(packing="fcc", shells=1)
    noises = _noises(settings, seeds=(0,), d=0.4)
    fixed = {
        "alpha_spread": 0.4,
        "necrotic_fraction": 0.5,
        "death_length": 1.0,
        "dying_stiffness": 0.5,
        "adhesion": 0.5,
    }
    r = simulate_batch(np.array([[1.08, 0.5, 0.5]]), noises, settings, fixed=fixed).result
    assert int(r.status[0, 0]) == 0 and np.isfinite(r.g[0, 0])


def test_bad_values_are_refused_with_their_range():
    noises = _noises(seeds=(0,))
    for name, bad, rule in (("alpha_spread", 1.0, "[0, 1)"), ("necrotic_fraction", 1.5, "[0, 1]")):
        with pytest.raises(ParameterError, match=re.escape(f"{name} must lie in {rule}")):
            design_jobs(np.array([[1.08, 0.5, 0.5]]), noises, fixed={name: bad})
    with pytest.raises(ParameterError, match="death_length must be >= 0"):
        design_jobs(np.array([[1.08, 0.5, 0.5]]), noises, fixed={"death_length": -1.0})
    for name, bad, rule in (("dying_stiffness", 0.0, "(0, 100]"), ("dying_stiffness", 101.0, "(0, 100]")):
        with pytest.raises(ParameterError, match=re.escape(f"{name} must lie in {rule}")):
            design_jobs(np.array([[1.08, 0.5, 0.5]]), noises, fixed={name: bad})
    for bad in (-0.1, 1001.0):
        with pytest.raises(ParameterError, match=re.escape("adhesion must lie in [0, 1000]")):
            design_jobs(np.array([[1.08, 0.5, 0.5]]), noises, fixed={"adhesion": bad})


def test_simulate_has_a_flag_for_each_mechanism(tmp_path):
    assert main(["simulate", "--rings", "2", "--alpha-spread", "1", "--out", str(tmp_path / "x")]) == 2
    assert main(["simulate", "--rings", "2", "--dying-stiffness", "0", "--out", str(tmp_path / "x")]) == 2
    assert main(["simulate", "--rings", "2", "--adhesion", "-1", "--out", str(tmp_path / "x")]) == 2
    assert not (tmp_path / "x").exists()  # refused before any work
    from jaxpd.cli import _parser
    from jaxpd.cli.simulate import _mechanisms

    flags = _parser().parse_args(["simulate", "--rings", "2", "--dying-stiffness", "0.5", "--adhesion", "2"])
    noise = _mechanisms(flags, draw_noise(0, 19, 0.5), S2, None)
    assert np.array_equal(noise.stiffness, np.where(noise.dying, 0.5, 1.0)) and np.all(noise.adhesion == 2.0)
    argv = ["simulate", "--rings", "2", "--necrotic-fraction", "1", "--beta", "0", "--death-length", "2"]
    assert main([*argv, "--out", str(tmp_path / "a")]) == 0
    record = json.loads((tmp_path / "a" / "result.json").read_text())
    assert record["params"]["necrotic_fraction"] == 1.0 and record["load_steps"] == 1


def _direct_bonds(y, size, alive, delta=1.08, r0=5.0, s_max=1.15):
    """Mean over the alive cells of their alive partners within the horizon 2 (1 + g_j) δ r0 whose
    stretch is below s_max, counted from the positions."""
    gap = np.linalg.norm(y[:, None] - y[None], axis=-1)
    xi = (size[:, None] + size[None]) * r0
    bond = (gap < 2.0 * size[:, None] * delta * r0) & (gap - xi < s_max * xi) & alive[:, None] & alive[None]
    np.fill_diagonal(bond, False)
    return bond.sum() / alive.sum()


@pytest.mark.parametrize("settings", [S2, Settings(packing="fcc", shells=1)], ids=["2-D", "3-D"])
def test_connectivity_is_the_count_of_bonds_from_positions(settings):
    noises = _noises(settings, seeds=(0,), d=0.4)
    r = simulate_batch(np.array([[1.08, 0.5, 0.5], [1.08, 0.5, 0.0]]), noises, settings, d=[0.4, 0.0]).result
    y, y0, alive, size, size0 = (
        np.asarray(v)[0] for v in (r.positions, r.reference_positions, r.alive, r.size, r.initial_size)
    )
    for c in range(2):
        assert float(r.connectivity[0, c]) == pytest.approx(_direct_bonds(y[c], size[c], alive[c]), abs=1e-12)
        ref = _direct_bonds(y0[c], size0[c], np.ones_like(alive[c]))
        assert float(r.reference_connectivity[0, c]) == pytest.approx(ref, abs=1e-12)
    assert float(r.connectivity[0, 0]) < float(r.reference_connectivity[0, 0])  # death costs bonds


def test_connectivity_change_is_the_end_over_the_reference():
    from jaxpd.studies.outputs import output_values

    data = {"connectivity": np.array([[3.0, 4.0]]), "reference_connectivity": np.array([[6.0, 5.0]])}
    data["status"] = np.array([[0, 1]])
    change = output_values("connectivity_change", data)
    assert change[0, 0] == 0.5 and np.isnan(change[0, 1])
    assert np.array_equal(output_values("connectivity", data), [[3.0, np.nan]], equal_nan=True)


def test_a_neutral_study_runs_today_s_program_and_a_mechanism_compiles_once():
    from jaxpd.solve import cores

    noises = _noises(seeds=(3,))
    samples = np.array([[1.08, 0.55, 0.3], [1.08, 0.65, 0.3]])
    simulate_batch(samples, noises, S2)
    programs = cores._start._cache_size()
    simulate_batch(samples, noises, S2, fixed=NEUTRAL)
    assert cores._start._cache_size() == programs  # neutral: the very program of today's study
    simulate_batch(samples, noises, S2, fixed={"alpha_spread": 0.3, "necrotic_fraction": 0.5})
    assert cores._start._cache_size() == programs + 1
    simulate_batch(samples, noises, S2, fixed={"alpha_spread": [0.1, 0.5], "necrotic_fraction": [0.2, 0.9]})
    assert cores._start._cache_size() == programs + 1  # other values, no new compile


def test_the_removal_window_is_checked_on_the_smallest_alpha_of_a_dying_cell():
    noises = _noises(seeds=(0,))
    relaxed = Settings(rings=2, removal_window=0.3)
    with pytest.raises(ParameterError, match="smallest alpha of a dying cell"):
        simulate_batch(np.array([[1.08, 0.2, 0.5]]), noises, relaxed, fixed={"alpha_spread": 0.5})


def test_soft_dying_cells_and_a_substrate_on_the_mechanisms_program():
    """In one program with both mechanisms on: k = 1 with a = 0 is today's run bit for bit,
    k = 0.5 moves g, and a stiff substrate (a = 100) holds the survivors in place (g → 0)."""
    noises = _noises(seeds=(0,))
    samples = np.array([[1.08, 0.5, 0.5]] * 3)
    today = simulate_batch(samples[:1], noises, S2).result
    fixed = {"dying_stiffness": [1.0, 0.5, 1.0], "adhesion": [0.0, 0.0, 100.0]}
    r = simulate_batch(samples, noises, S2, fixed=fixed).result
    assert np.all(np.asarray(r.status) == 0)
    assert np.array_equal(r.g[:, 0], today.g[:, 0]) and np.array_equal(r.positions[:, 0], today.positions[:, 0])
    assert np.all(np.abs(np.asarray(r.g[:, 1] - today.g[:, 0])) > 1e-3)
    assert np.all(np.abs(np.asarray(r.g[:, 2])) < 0.1 * np.abs(np.asarray(today.g[:, 0])))


def _equilibrium_derivative(name: str):
    """One relaxed equilibrium of the 19-cell scene with its dying cells shrunk to 0.95 (death has
    begun; they still own bonds), relaxed by Newton to rounding, and its implicit derivative ``−K⁻¹ ∂L/∂p`` (jax) in
    ``p`` = ``dying_stiffness`` k or ``adhesion`` a at k = 0.5, a = 0.05, beside the central finite
    difference of the relaxed positions."""
    import jax
    import jax.numpy as jnp

    from jaxpd.model.forces import bonds, force_density
    from jaxpd.model.neighbours import measure_horizon
    from jaxpd.solve.mechanics import cell_material, with_substrate
    from jaxpd.solve.state import DEATH, JobConst

    material = Settings().material
    y0 = jnp.asarray(hex_lattice(2, material.r0))
    dying = jnp.asarray(draw_noise(0, 19, 0.3).dying)
    size, alive = jnp.where(dying, 0.95, 1.0), jnp.ones(19, bool)
    b = bonds(size, alive, measure_horizon(y0, size, alive, 1.08, material.r0, 18), material)
    zero = jnp.zeros(19)

    def forces(y, p):
        k, a = (p, 0.05) if name == "dying_stiffness" else (0.5, p)
        c = JobConst(zero, zero, dying, 1.08, 0.5, stiffness=jnp.where(dying, k, 1.0), adhesion=jnp.full(19, a))
        L = force_density(y, b, cell_material(material, c, DEATH)).L
        return with_substrate(L, y, y0, c, DEATH, alive, material).reshape(-1)

    def newton(_, y, p):
        return y - jnp.linalg.solve(jax.jacfwd(lambda v: forces(v.reshape(19, 2), p))(y), forces(y.reshape(19, 2), p))

    relaxed = jax.jit(lambda p: jax.lax.fori_loop(0, 30, lambda i, y: newton(i, y, p), y0.reshape(-1)))

    @jax.jit
    def derivative(p):
        y = relaxed(p)
        K = jax.jacfwd(lambda v: forces(v.reshape(19, 2), p))(y)
        return -jnp.linalg.solve(K, jax.jacfwd(lambda q: forces(y.reshape(19, 2), q))(p)), forces(y.reshape(19, 2), p)

    p0 = 0.5 if name == "dying_stiffness" else 0.05
    implicit, left = derivative(p0)
    assert float(jnp.max(jnp.abs(left))) < 1e-15  # relaxed to rounding
    h = 1e-5 * p0
    return np.asarray(implicit), np.asarray((relaxed(p0 + h) - relaxed(p0 - h)) / (2 * h))


@pytest.mark.parametrize("name", ["dying_stiffness", "adhesion"])
def test_the_equilibrium_s_derivative_in_stiffness_and_adhesion(name):
    implicit, central = _equilibrium_derivative(name)
    assert np.max(np.abs(implicit)) > 1e-3  # the equilibrium does move with it
    np.testing.assert_allclose(implicit, central, rtol=0, atol=1e-7 * np.max(np.abs(implicit)))


@pytest.mark.slow
def test_the_derivatives_of_g_see_soft_dying_cells_and_the_substrate():
    """``Result.dg`` with both mechanisms on (k = 0.5, a = 0.01) against central differences of
    g in β and ν (d = 0.2: no floppy modes, so the equilibria are isolated): the equilibrium
    tangent carries each cell's own moduli, the springs and the reference they pull to."""
    from jaxpd import MaterialParams, Params, simulate
    from jaxpd.model.mechanisms import with_mechanisms

    tight, point, h = Settings(rings=2, tol=1e-10), np.array([1.08, 0.6, 0.5]), 1e-6
    on = {"dying_stiffness": np.array([0.5]), "adhesion": np.array([0.01])}
    noise = with_mechanisms(draw_noise(0, 19, 0.2).select(np.newaxis), on, hex_lattice(2, 5.0)).select(0)
    r = simulate(Params(*point), noise, Settings(rings=2, tol=1e-10, derivatives=True))
    assert int(r.status) == 0 and int(r.floppy_modes) == 0
    g = lambda beta=point[2], nu=0.45: float(  # noqa: E731
        simulate(Params(point[0], point[1], beta), noise, tight, material=MaterialParams(nu=nu)).g
    )
    assert abs(float(r.dg[2]) - (g(beta=point[2] + h) - g(beta=point[2] - h)) / (2 * h)) < 1e-4
    assert abs(float(r.dg[3]) - (g(nu=0.45 + h) - g(nu=0.45 - h)) / (2 * h)) < 1e-4
    assert abs(float(r.dg[3])) > 1e-2  # the ν direction does move g here


@pytest.mark.slow
def test_a_sobol_study_fixing_every_mechanism_at_neutral_is_today_s(tmp_path, capsys):
    """``jaxpd sobol --N 8 --R 2 --rings 2`` with and without the design of ``jaxpd design``
    whose every mechanism line is fixed at its neutral value: the same g and statuses, bit for bit."""
    assert main(["design"]) == 0
    lines = capsys.readouterr().out.splitlines()
    fixed = [f"# {name} = " for name in MECHANISMS]
    design = "\n".join(line[2:] if any(line.startswith(f) for f in fixed) else line for line in lines)
    assert all(f"\n{name} = {TABLE[name].default}" in design for name in MECHANISMS)
    (tmp_path / "neutral.toml").write_text(design + "\n")
    argv = ["sobol", "--N", "8", "--R", "2", "--rings", "2"]
    assert main([*argv, "--out", str(tmp_path / "plain")]) == 0
    assert main([*argv, "--design", str(tmp_path / "neutral.toml"), "--out", str(tmp_path / "neutral")]) == 0
    plain, neutral = (np.load(tmp_path / name / "g.npz") for name in ("plain", "neutral"))
    for key in ("g", "status", "samples"):
        assert np.array_equal(plain[key], neutral[key], equal_nan=True), key
