"""The fictitious-density rules of the relaxation (Settings.density_rule)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxpd import Params, Settings, Status, draw_noise, simulate
from jaxpd.model.forces import bonds, force_density, pairwise_stiffness_bound, stiffness_bound
from jaxpd.model.neighbours import measure_horizon
from jaxpd.model.packing import hex_lattice
from jaxpd.model.params import Material, ParameterError

MAT = Material()


@pytest.mark.parametrize("seed", range(3))
def test_pairwise_bound_bounds_the_stiffness(seed):
    """¼ of the pairwise bound ≥ ¼ Σ_k |K_jk| per cell and component, K the exact Jacobian of
    −L, on jittered, unequal, compressed and stretched scenes; and it is no wild overestimate."""
    r = np.random.default_rng(seed)
    y = hex_lattice(2) * (0.9 + 0.1 * seed) + r.normal(scale=1.0, size=(19, 2))
    size = jnp.asarray(1 + r.uniform(-0.3, 0.3, size=19))
    alive = jnp.ones(19, bool)
    b = bonds(size, alive, measure_horizon(jnp.asarray(y), size, alive, 1.15, MAT.r0, 18), MAT)
    info = force_density(jnp.asarray(y), b, MAT)
    K = jax.jacfwd(lambda q: force_density(q.reshape(-1, 2), b, MAT).L.ravel())(jnp.asarray(y).ravel())
    rows = np.abs(np.asarray(K)).sum(1).reshape(19, 2).max(1)
    pair = np.asarray(pairwise_stiffness_bound(jnp.asarray(y), info, b, MAT))
    assert np.all(pair >= rows * (1 - 1e-12))
    assert np.median(pair / rows) < 3
    gersh = np.asarray(stiffness_bound(jnp.asarray(y), info, b, MAT))
    assert not np.allclose(pair, gersh)  # a different rule, not the same numbers


def test_density_rule_is_validated_and_changes_only_the_path():
    with pytest.raises(ParameterError, match="density_rule"):
        Settings(density_rule="newton").validate()
    noise = draw_noise(3, 19, 0.5)
    model = simulate(Params(1.08, 0.5, 0.5), noise, Settings(rings=2))
    pair = simulate(Params(1.08, 0.5, 0.5), noise, Settings(rings=2, density_rule="pairwise", density_margin=1.0))
    assert Status.of(pair.status) is Status.CONVERGED is Status.of(model.status)
    assert int(pair.dr_iterations) != int(model.dr_iterations)  # another path ...
    assert int(pair.load_steps) == int(model.load_steps)  # ... through the same load steps
    assert abs(float(pair.g) - float(model.g)) < 0.05
