"""The bootstrap standard error of an observed pair's ``g`` (:func:`jaxpd.model.pairs.observe_pair`)
against the exact one of a pair whose cells move by a known affine map plus independent noise.

With ``x1 = A x0 + t + ε``, ``ε ~ N(0, σ² I)`` per cell, Eq. (11)'s least-squares ``F`` has
``Cov(F_ij, F_kl) = σ² δ_ik (S⁻¹)_jl`` (``S = Σ (x0 − x̄0)(x0 − x̄0)ᵀ``), and ``g = J^(1/D) − 1`` has
gradient ``G = J^(1/D) F⁻ᵀ / D``, so to first order ``se(g) = σ sqrt(tr(G S⁻¹ Gᵀ))`` (the delta
method). A Monte Carlo over fresh noise draws confirms that value; the bootstrap over cells must
then give it within 10 % (2,000 resamples: their own error is about 1.6 %; the rest is the
bootstrap's sampling of 400 cells, measured at 2–6 % over seeds).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxpd.model import pairs
from jaxpd.model.deformation import population_growth

SIGMA = 1.0  # μm, the noise on every after-position
N_CELLS = 400


def _pair(dim: int, seed: int):
    """Cells uniform in a ball of radius 100 μm, moved by a shrinking affine map and a shift."""
    rng = np.random.default_rng(seed)
    x0 = rng.uniform(-100.0, 100.0, size=(4 * N_CELLS, dim))
    x0 = x0[np.linalg.norm(x0, axis=1) < 100.0][:N_CELLS]
    A = 0.85 * np.eye(dim) + 0.05 * rng.standard_normal((dim, dim))
    moved = x0 @ A.T + rng.normal(0.0, 5.0, dim)
    return x0, moved, rng


def _delta_se(x0, F) -> float:
    """The first-order standard error of ``g`` from noise of size :data:`SIGMA` on the after-positions."""
    dim = x0.shape[1]
    centred = x0 - x0.mean(axis=0)
    G = np.linalg.det(F) ** (1.0 / dim) / dim * np.linalg.inv(F).T
    return SIGMA * float(np.sqrt(np.trace(G @ np.linalg.inv(centred.T @ centred) @ G.T)))


@pytest.mark.parametrize("dim", [2, 3])
def test_bootstrap_se_of_a_pair_matches_the_noise_it_was_made_with(dim, monkeypatch):
    x0, moved, rng = _pair(dim, seed=dim)
    x1 = moved + SIGMA * rng.standard_normal(moved.shape)
    monkeypatch.setattr(pairs, "BOOTSTRAP", 2000)
    labels = np.arange(N_CELLS)
    seen = pairs.observe_pair(x0, x1, labels, labels, seed=1)
    exact = _delta_se(x0, seen.F)
    draws = jnp.asarray(SIGMA * rng.standard_normal((1000, *moved.shape)))
    ones = jnp.ones(N_CELLS, bool)
    fresh = jax.vmap(lambda e: population_growth(jnp.asarray(x0), jnp.asarray(moved) + e, ones).g)(draws)
    assert float(np.std(np.asarray(fresh), ddof=1)) == pytest.approx(exact, rel=0.05)  # the delta method holds
    assert seen.se == pytest.approx(exact, rel=0.10)
    assert seen.status == "converged" and len(seen.died) == 0
