"""The death process: invariants, analytic cases, hard cases and statuses (19-cell scenes)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import SMALL

from jaxpd import Noise, Params, Settings, Status, draw_noise, hex_lattice, simulate
from jaxpd.model.deformation import population_growth

N = 19


def check_status_consistent(r, settings=SMALL):
    """No NaN without a status, and a converged run really reached its tolerance."""
    status = Status.of(r.status)
    assert np.isfinite(float(r.g)) == status.ok, status
    if status.ok:
        assert float(r.residual) < settings.tol
    return status


def test_reference_point(base_case):
    _, noise, r = base_case
    assert check_status_consistent(r) is Status.CONVERGED
    assert -0.6 < float(r.g) < 0.0
    assert int(r.alive.sum()) == N - int(noise.dying.sum())


def test_no_shrink_no_spread_gives_zero():
    """β = 0, α = 1: dying cells are removed without shrinking, nothing moves, g = 0."""
    r = simulate(Params(1.08, 1.0, 0.0), draw_noise(1, N, 0.5), SMALL)
    assert check_status_consistent(r) is Status.CONVERGED
    assert abs(float(r.g)) < 1e-9


def test_uniform_growth_is_the_population_growth():
    beta = 0.5
    r = simulate(Params(1.08, 0.5, beta), Noise(np.ones(N), np.zeros(N, bool)), SMALL)
    assert check_status_consistent(r) is Status.CONVERGED
    grown = population_growth(jnp.asarray(hex_lattice(2)), r.reference_positions, jnp.ones(N, bool))
    np.testing.assert_allclose(grown.g, np.cbrt(1 + beta) - 1, atol=1e-6)
    assert abs(float(r.g)) < 1e-6  # and nothing happens after the growth


def test_removal_at_exactly_alpha(base_case):
    (delta, alpha, beta), noise, r = base_case
    dying = np.asarray(noise.dying)
    size = np.asarray(r.size)
    assert np.all(size[dying] == alpha)  # removed at r = α r0 exactly, not one increment below
    np.testing.assert_array_equal(size[~dying], np.asarray(r.initial_size)[~dying])
    assert not np.any(np.asarray(r.alive)[dying])
    # one load step per shrink increment of the largest dying cell, the last one clamped at α
    g0_max = np.max(np.asarray(r.initial_size)[dying])
    assert int(r.load_steps) == int(np.ceil(np.log(alpha / g0_max) / np.log(1 + SMALL.g_inc) - 1e-12))


@pytest.mark.parametrize(
    "transform,tolerance",
    [
        ("translate", 1e-4),  # rounding floor of the path-dependent solver (~2e-5)
        ("relabel", 1e-4),
        ("rotate90", 1e-4),  # exact distances, so no bond flips: only summation order changes
        ("rotate", 2e-3),  # rounding flips rare bonds at the horizon edge (docs/model.md: ~1e-3)
    ],
)
def test_frame_and_label_invariance(base_case, transform, tolerance):
    params, noise, r = base_case
    y = hex_lattice(2)
    omega, dying = np.asarray(noise.omega), np.asarray(noise.dying)
    if transform == "translate":
        y = y + np.array([13.0, -7.5])
    elif transform == "rotate90":
        y = np.stack([-y[:, 1], y[:, 0]], axis=1)
    elif transform == "rotate":
        c, s = np.cos(0.7), np.sin(0.7)
        y = y @ np.array([[c, -s], [s, c]]).T
    else:
        perm = np.random.default_rng(0).permutation(N)
        y, omega, dying = y[perm], omega[perm], dying[perm]
    r2 = simulate(params, Noise(omega, dying), SMALL, positions=y)
    assert check_status_consistent(r2) is Status.CONVERGED
    assert abs(float(r2.g) - float(r.g)) < tolerance


def test_float32_agrees_with_float64(base_case):
    params, noise, r = base_case
    s32 = Settings(rings=2, dtype="float32", tol=1e-5)
    r32 = simulate(params, noise, s32)
    assert check_status_consistent(r32, s32) is Status.CONVERGED
    assert r32.g.dtype == jnp.float32
    assert abs(float(r32.g) - float(r.g)) < 5e-3


def test_neighbour_overflow_is_reported():
    r = simulate(Params(1.08, 0.5, 0.5), draw_noise(0, N, 0.5), Settings(rings=2, capacity=3))
    assert Status.of(r.status) is Status.NEIGHBOUR_OVERFLOW
    assert np.isnan(float(r.g)) and int(r.max_neighbours) > 3


def test_default_capacity_grows_instead_of_failing():
    """Crowded scene (α = 0.3, d = 0.95): the automatic capacity reruns overflowing lanes."""
    r = simulate(Params(1.15, 0.3, 1.0), draw_noise(0, N, 0.95), SMALL)
    # 18 of 19 cells die: the run must end with the one survivor, not with overflow or the cap
    assert check_status_consistent(r) is Status.TOO_FEW_SURVIVORS and int(r.alive.sum()) == 1


@pytest.mark.parametrize(
    "params,d", [((1.15, 0.3, 1.0), 0.5), ((1.08, 0.5, 0.5), 0.9), ((1.15, 0.3, 1.0), 0.9), ((1.08, 0.5, 0.5), 1.0)]
)
def test_hard_cases_never_nan_without_status(params, d):
    """Each hard case ends the way its survivors decide: every dying cell is removed, so it
    converges when at least 3 survive and reports too few survivors otherwise (never the
    iteration cap or overflow)."""
    survivors = N - int(round(d * N))
    expected = Status.CONVERGED if survivors >= 3 else Status.TOO_FEW_SURVIVORS
    for seed in range(2):
        r = simulate(Params(*params), draw_noise(seed, N, d), SMALL)
        assert check_status_consistent(r) is expected, (seed, Status.of(r.status))
        assert int(r.alive.sum()) == survivors


def test_equal_dying_cells_keep_their_bonds_at_small_horizon():
    """δ = 1.01, β = 0: a horizon measured after the shrink would cut every bond between two
    equal dying cells (|g_inc| > δ − 1); measured before it, the run converges."""
    r = simulate(Params(1.01, 0.5, 0.0), draw_noise(2, N, 0.5), SMALL)
    assert check_status_consistent(r) is Status.CONVERGED
    assert float(r.g) < 0.0
    # the rule itself: the first death load step keeps the bond between two touching dying cells
    from jaxpd.solve.death import lane_init, lane_transition
    from jaxpd.solve.state import DEATH, JobConst

    y = jnp.asarray(hex_lattice(1))
    dying = jnp.zeros(7, bool).at[jnp.array([0, 1])].set(True)
    const = JobConst(
        g0=jnp.zeros(7), dg0_dbeta=jnp.zeros(7), dying=dying, delta=jnp.asarray(1.01), alpha=jnp.asarray(0.5)
    )
    lane = lane_init(y, const, 0, Settings(rings=1), 6)
    for _ in range(Settings().growth_steps + 1):  # the growth steps (nothing grows at β = 0)
        lane, overflow = lane_transition(lane, Settings(rings=1), 6)
        assert not bool(overflow)
    assert int(lane.phase) == DEATH and float(lane.size[0]) == 1 + Settings().g_inc
    slot = np.flatnonzero(np.asarray(lane.bonds.idx[0]) == 1)
    assert slot.size == 1 and float(lane.bonds.own[0, slot[0]]) > 0 and float(lane.bonds.dual[0, slot[0]]) > 0


def test_iteration_cap_is_reported():
    s = Settings(rings=2, max_iterations=5)
    r = simulate(Params(1.08, 0.5, 0.5), draw_noise(0, N, 0.5), s)
    assert Status.of(r.status) is Status.MAX_ITERATIONS and np.isnan(float(r.g))


def test_tolerance_below_float32_resolution_is_reported():
    s = Settings(rings=2, dtype="float32", tol=1e-12, max_iterations=3000)
    r = simulate(Params(1.08, 0.5, 0.5), draw_noise(0, N, 0.5), s)
    assert Status.of(r.status) is Status.MAX_ITERATIONS and np.isnan(float(r.g))


def test_two_cells_at_the_same_point():
    """Two cells at one point are a mistake in the scene, refused before any work (they used to
    be pushed apart and the run reported as converged, with a g of another scene); the force
    density itself stays finite on them (tests/test_forces.py)."""
    from jaxpd import ParameterError

    y = hex_lattice(2)
    y[1] = y[0]
    with pytest.raises(ParameterError, match="cells 0 and 1 coincide"):
        simulate(Params(1.08, 0.5, 0.5), draw_noise(0, N, 0.5), SMALL, positions=y)


# Different batch shapes compile to differently fused kernels, whose rounding the model's path
# dependence amplifies to ~1e-5 in g (docs/model.md: rotating a scene moves g by ~2e-5); the same
# call is bit-for-bit repeatable.
ROUNDING_FLOOR = 1e-4


def test_vmap_and_jit_match_single_runs(base_case):
    _, noise, r = base_case
    alphas = jnp.array([0.5, 0.7])
    batched = jax.jit(jax.vmap(lambda a: simulate(Params(1.08, a, 0.5), noise, SMALL)))(alphas)
    assert abs(float(batched.g[0]) - float(r.g)) < ROUNDING_FLOOR
    single = simulate(Params(1.08, 0.7, 0.5), noise, SMALL)
    assert abs(float(batched.g[1]) - float(single.g)) < ROUNDING_FLOOR


def test_job_queue_matches_single_runs_and_repeats_exactly():
    """More jobs than lanes: lanes take new jobs as they finish, longest first."""
    from jaxpd import run_jobs

    alphas = np.array([0.9, 0.4, 0.7, 0.5, 1.0, 0.6])
    noises = [draw_noise(s, N, 0.5) for s in range(len(alphas))]
    params = Params(np.full(6, 1.1), alphas, np.full(6, 0.4))
    noise = Noise(np.stack([z.omega for z in noises]), np.stack([z.dying for z in noises]))
    batch = run_jobs(params, noise, SMALL, lanes=2)
    r, again = batch.result, run_jobs(params, noise, SMALL, lanes=2).result
    np.testing.assert_array_equal(np.asarray(r.g), np.asarray(again.g))
    assert np.all(np.asarray(r.status) == Status.CONVERGED)
    for i in (1, 4):
        single = simulate(Params(1.1, alphas[i], 0.4), noises[i], SMALL)
        assert abs(float(r.g[i]) - float(single.g)) < ROUNDING_FLOOR
        assert int(r.load_steps[i]) == int(single.load_steps)
    assert batch.lanes == 2 and 0.5 < batch.lane_utilisation <= 1.0


def test_frames_record_the_run_without_changing_it(base_case):
    params, noise, r = base_case
    s = Settings(rings=2, frames=5, frame_every=10)
    rec = simulate(params, noise, s)
    assert float(rec.g) == float(r.g)  # recording does not change the computation
    steps = np.asarray(rec.frames.load_step)
    assert steps[0] == 0 and steps[-1] == int(rec.load_steps) and np.all(np.diff(steps) > 0)
    np.testing.assert_array_equal(rec.frames.y[0], rec.reference_positions)
    np.testing.assert_array_equal(rec.frames.y[-1], rec.positions)
    np.testing.assert_array_equal(rec.frames.alive[-1], rec.alive)
