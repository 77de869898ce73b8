"""Eqs. (9)–(12): the O(p) deformation gradient and its degenerate cases."""

from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest

from jaxpd.model.deformation import (
    DEGENERATE_RATIO,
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
