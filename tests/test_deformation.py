"""Eqs. (9)–(12): the O(p) deformation gradient and its degenerate cases."""

from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest

from jaxpd.model.deformation import (
    DEGENERATE_RATIO,
    NON_AFFINE_RESIDUAL,
    deformation_gradient,
    deformation_gradient_pairs,
    population_growth,
    spread_ratio,
)
from jaxpd.model.status import Status

VECTORS = Path(__file__).resolve().parent / "data" / "vectors" / "force_law.npz"


def test_matches_independent_vectors():
    d = np.load(VECTORS)
    X0, X1 = d["deformation/X0"], d["deformation/X1"]
    out = population_growth(jnp.asarray(X0), jnp.asarray(X1), jnp.ones(len(X0), bool))
    np.testing.assert_allclose(out.F, d["deformation/F"], rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(out.g, d["deformation/g"], rtol=1e-12)
    assert Status.of(out.status) is Status.CONVERGED


@pytest.mark.parametrize("seed", range(4))
def test_centred_sums_equal_the_pair_sum(seed):
    r = np.random.default_rng(seed)
    X0 = r.normal(size=(40, 2)) * 20
    X1 = X0 @ r.normal(size=(2, 2)).T + r.normal(size=(40, 2))
    mask = r.uniform(size=40) < 0.6
    F, _ = deformation_gradient(jnp.asarray(X0), jnp.asarray(X1), jnp.asarray(mask))
    np.testing.assert_allclose(F, deformation_gradient_pairs(X0[mask], X1[mask]), rtol=1e-11, atol=1e-12)


def test_affine_map_is_recovered_exactly():
    r = np.random.default_rng(7)
    X0 = r.normal(size=(12, 2))
    A = np.array([[0.8, 0.1], [-0.05, 0.7]])
    out = population_growth(jnp.asarray(X0), jnp.asarray(X0 @ A.T + 3.0), jnp.ones(12, bool))
    np.testing.assert_allclose(out.F, A, atol=1e-13)
    np.testing.assert_allclose(out.g, np.sqrt(np.linalg.det(A)) - 1, atol=1e-13)


def test_degenerate_cases_give_nan_with_a_status():
    X0 = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [0.0, 1.0]])
    two = population_growth(jnp.asarray(X0), jnp.asarray(X0), jnp.array([True, True, False, False]))
    assert np.isnan(two.g) and Status.of(two.status) is Status.TOO_FEW_SURVIVORS
    line = population_growth(jnp.asarray(X0), jnp.asarray(X0), jnp.array([True, True, True, False]))
    assert np.isnan(line.g) and Status.of(line.status) is Status.SINGULAR_REFERENCE
    flipped = population_growth(jnp.asarray(X0), jnp.asarray(X0 * np.array([-1.0, 1.0])), jnp.ones(4, bool))
    assert np.isnan(flipped.g) and Status.of(flipped.status) is Status.NONPOSITIVE_JACOBIAN


@pytest.mark.parametrize("width, degenerate", [(0.05, True), (0.09, True), (0.11, False), (0.5, False)])
def test_a_nearly_collinear_reference_is_degenerate(width, degenerate):
    # a 1 x width rectangle: second moments 1/4 and width^2/4, so the spread ratio is width^2
    X0 = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, width], [1.0, width]]) * 10.0
    _, A = deformation_gradient(jnp.asarray(X0), jnp.asarray(X0), jnp.ones(4, bool))
    np.testing.assert_allclose(spread_ratio(A), width**2, rtol=1e-12)
    out = population_growth(jnp.asarray(X0), jnp.asarray(0.9 * X0), jnp.ones(4, bool))
    expected = Status.DEGENERATE_REFERENCE if degenerate else Status.CONVERGED
    assert Status.of(out.status) is expected and np.isnan(out.g) == degenerate
    assert (width**2 < DEGENERATE_RATIO) == degenerate


def test_an_isotropic_spread_has_ratio_one():
    X0 = np.array([[np.cos(t), np.sin(t)] for t in np.linspace(0, 2 * np.pi, 6, endpoint=False)])
    _, A = deformation_gradient(jnp.asarray(X0), jnp.asarray(X0), jnp.ones(6, bool))
    np.testing.assert_allclose(spread_ratio(A), 1.0, rtol=1e-12)


def test_fit_residual_is_zero_for_an_affine_map_and_scale_free():
    r = np.random.default_rng(3)
    X0 = r.normal(size=(20, 2)) * 10
    mask = jnp.asarray(r.uniform(size=20) < 0.7)
    A = np.array([[0.8, 0.2], [-0.1, 0.6]])
    affine = population_growth(jnp.asarray(X0), jnp.asarray(X0 @ A.T + 5.0), mask)
    assert float(affine.fit_residual) < 1e-12 and Status.of(affine.status) is Status.CONVERGED
    X1 = X0 @ A.T + r.normal(size=(20, 2))
    one = population_growth(jnp.asarray(X0), jnp.asarray(X1), mask)
    scaled = population_growth(jnp.asarray(3 * X0), jnp.asarray(7 * X1 + 1.0), mask)
    assert 0 < float(one.fit_residual) < 0.5
    assert float(scaled.fit_residual) == pytest.approx(float(one.fit_residual), rel=1e-10)


def test_a_rearrangement_is_not_a_shrinkage():
    # a 4 x 4 block whose cells trade places: F fits little of it, so g is not reported
    X0 = np.stack(np.meshgrid(np.arange(4.0), np.arange(4.0)), axis=-1).reshape(-1, 2)
    X1 = 0.7 * X0[np.random.default_rng(0).permutation(16)]
    out = population_growth(jnp.asarray(X0), jnp.asarray(X1), jnp.ones(16, bool))
    assert float(out.fit_residual) > NON_AFFINE_RESIDUAL
    assert Status.of(out.status) is Status.NON_AFFINE and np.isnan(out.g)
    assert "rearranged" in Status.NON_AFFINE.message and f"{NON_AFFINE_RESIDUAL:g}" in Status.NON_AFFINE.message


def test_the_survivors_that_moved_into_a_strip_are_not_converged():
    # issue 33: 8 survivors of 19 cells end in a two-column strip; the old rule reported g = -0.7616
    from jaxpd import Params, Settings, draw_noise, simulate
    from jaxpd.model.params import MaterialParams

    noise = draw_noise(seed=1, n_cells=19, d=0.58514548)
    material = MaterialParams(nu=0.33622969, s_max=1.10403223)
    res = simulate(Params(1.08, 0.44783474, 0.5), noise, Settings(rings=2), material=material)
    assert Status.of(res.status) is Status.NON_AFFINE and np.isnan(res.g)
    assert float(res.fit_residual) > NON_AFFINE_RESIDUAL
    assert np.sqrt(float(res.J)) - 1 == pytest.approx(-0.7616, abs=1e-3)  # F is still reported


def test_fit_residual_is_a_study_output_nan_where_not_converged():
    from jaxpd.studies.outputs import OUTPUTS, output_values

    data = {"fit_residual": np.array([[0.1, 0.7, 0.2]]), "status": np.array([[0, Status.NON_AFFINE, 1]])}
    assert "fit_residual" in OUTPUTS
    np.testing.assert_array_equal(output_values("fit_residual", data), [[0.1, np.nan, np.nan]])
