"""The rules that end a relaxation and pick a simulation's status, written once for both layouts
(jaxpd.solve.termination), on cases whose answer is known."""

import jax.numpy as jnp
import numpy as np
import pytest

from jaxpd import ParameterError, Settings, Status
from jaxpd.experimental.relaxation import relaxed_settings
from jaxpd.model.weights import is_relaxed, relaxation_weights
from jaxpd.solve.termination import first_failure, relaxation_outcome

SETTINGS = Settings(tol=1e-7, max_iterations=100)


@pytest.mark.parametrize(
    "res,it,expected",
    [
        (5e-8, 3, ("converged", None)),
        (5e-8, 100, ("converged", None)),  # converging on the last allowed step is converging
        (1e-7, 3, ("going_on", None)),  # the tolerance itself is not below the tolerance
        (1e-3, 99, ("going_on", None)),
        (1e-3, 100, ("failed", Status.MAX_ITERATIONS)),
        (np.nan, 3, ("failed", Status.NONFINITE)),
        (np.inf, 100, ("failed", Status.NONFINITE)),  # not finite beats the cap
    ],
)
def test_relaxation_outcome(res, it, expected):
    out = relaxation_outcome(jnp.asarray(res), jnp.asarray(it), SETTINGS)
    flags = {k: bool(getattr(out, k)) for k in ("converged", "failed", "going_on")}
    assert sum(flags.values()) == 1 and flags[expected[0]]
    if expected[1] is not None:
        assert int(out.status) == expected[1]


def test_relaxation_outcome_per_lane_in_float32():
    res = jnp.asarray([5e-8, 1e-3, jnp.nan], jnp.float32)
    out = relaxation_outcome(res, jnp.asarray([1, 100, 1]), Settings(tol=1e-7, max_iterations=100, dtype="float32"))
    np.testing.assert_array_equal(out.converged, [True, False, False])
    np.testing.assert_array_equal(out.failed, [False, True, True])
    np.testing.assert_array_equal(np.asarray(out.status)[1:], [Status.MAX_ITERATIONS, Status.NONFINITE])


def test_the_first_failure_wins():
    status = jnp.asarray([Status.CONVERGED, Status.MAX_ITERATIONS, Status.CONVERGED])
    new = first_failure(status, Status.NEIGHBOUR_OVERFLOW, jnp.asarray([True, True, False]))
    np.testing.assert_array_equal(new, [Status.NEIGHBOUR_OVERFLOW, Status.MAX_ITERATIONS, Status.CONVERGED])
    assert new.dtype == jnp.int32
    # a per-lane new status, everywhere (the deformation's status after a converged run)
    np.testing.assert_array_equal(
        first_failure(status, jnp.asarray([Status.SINGULAR_REFERENCE] * 3)),
        [Status.SINGULAR_REFERENCE, Status.MAX_ITERATIONS, Status.SINGULAR_REFERENCE],
    )


def test_the_papers_model_computes_no_bond_weight():
    assert not is_relaxed(Settings())
    assert relaxation_weights(None, None, None, None, None, None, None, Settings()) == (1.0, 1.0)
    relaxed = relaxed_settings(Settings(rings=1), removal_window=0.1, horizon_edge=0.0)
    assert is_relaxed(relaxed) and relaxed.rings == 1 and relaxed.removal_window == 0.1
    with pytest.raises(ParameterError, match="removal_window"):
        relaxed_settings(removal_window=2.5)
