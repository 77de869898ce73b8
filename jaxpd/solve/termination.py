"""When a relaxation ends, and which failure a simulation reports: the rules written once.

Both layouts use these two functions, the lean loop (:func:`jaxpd.solve.death.relax`) and the
wide queue (:mod:`jaxpd.solve.wide_queue`), so they cannot disagree on when a relaxation has
converged, when it has failed, or which status a failed simulation carries.

- A relaxation **converges** when its residual is finite and below ``Settings.tol``; it
  **fails** when the residual is not finite (``NONFINITE``) or when ``Settings.max_iterations``
  steps did not bring it below the tolerance (``MAX_ITERATIONS``); otherwise it goes on.
- A simulation keeps the **first failure** it meets (:func:`first_failure`): a later event
  (an overflowing horizon, a singular reference configuration) never hides an earlier one.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from ..model.status import Status

__all__ = ["Outcome", "relaxation_outcome", "first_failure"]


class Outcome(NamedTuple):
    """Where a relaxation stands: ``converged`` (residual finite and below the tolerance),
    ``failed`` (not finite, or the iteration cap reached without converging), ``going_on``
    (neither: take another step) and ``status``, the failure's code where ``failed``."""

    converged: jax.Array
    failed: jax.Array
    going_on: jax.Array
    status: jax.Array


def relaxation_outcome(residual, iterations, settings) -> Outcome:
    """The outcome of a relaxation whose residual (:func:`jaxpd.model.forces.residual`) is
    ``residual`` after ``iterations`` ADR steps, under ``settings.tol`` and
    ``settings.max_iterations``."""
    tol = jnp.asarray(settings.tol, residual.dtype)
    finite = jnp.isfinite(residual)
    converged = finite & (residual < tol)
    capped = finite & ~converged & (iterations >= settings.max_iterations)
    failed = capped | ~finite
    status = jnp.where(finite, Status.MAX_ITERATIONS, Status.NONFINITE).astype(jnp.int32)
    return Outcome(converged=converged, failed=failed, going_on=~converged & ~failed, status=status)


def first_failure(status, new_status, where=True):
    """``status`` with ``new_status`` recorded where ``where`` holds, unless a failure is recorded
    already: the first failure wins (``CONVERGED`` is no failure, so a ``new_status`` of
    ``CONVERGED`` changes nothing)."""
    return jnp.where(where & (status == Status.CONVERGED), new_status, status).astype(jnp.int32)
