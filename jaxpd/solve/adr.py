"""Adaptive dynamic relaxation (Kilic & Madenci 2010) to static equilibrium, ``Δt = 1``.

``adr_init`` starts a relaxation from positions and a fictitious density ``λ`` (a Gershgorin
bound on the stiffness, :func:`jaxpd.model.forces.stiffness_bound`, set once per relaxation);
``adr_step`` takes one damped explicit step from the current force density. Convergence is
judged on :func:`jaxpd.model.forces.residual` (:func:`relax_loop`, the lean loop's steps of one
relaxation; the wide queue judges it per lane), so a relaxation is a state of a
``lax.while_loop``. :func:`main_slots` and :func:`crowd_rows` size the two tiers of slots the
lean loop's force density runs on (:func:`jaxpd.model.forces.split_tiers`).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from .termination import relaxation_outcome

__all__ = ["ADRState", "adr_init", "adr_step", "damping", "C_MAX", "relax_loop", "main_slots", "crowd_rows"]

# Below this many cells (per dimension) a scene's relaxation keeps one tier: the second tier
# compiles the relaxation twice (20–30% more compile), and a small plane's job spends most of its
# iterations on 8 slots anyway (1.03× at 91 cells, where a simulation is mostly compile time),
# while a 3-D ball of 177 cells relaxes 1.23× faster on the tiers over runs far longer than its
# compile (docs/speed.md, "Cell-iterations per core").
TIERS_MIN_CELLS = {2: 256, 3: 128}

# The adaptive damping coefficient is kept strictly below 2 (critical damping of the
# lowest mode with Δt = 1).
C_MAX = 1.999


class ADRState(NamedTuple):
    """``v`` (N, D) the half-step velocity ``vⁿ⁻½``; ``L_prev`` the previous force density;
    ``y_start`` the positions at the start of the relaxation (``u = y − y_start``); ``lam`` (N,)
    the fictitious density; ``it`` the iterations taken in this relaxation."""

    v: jnp.ndarray
    L_prev: jnp.ndarray
    y_start: jnp.ndarray
    lam: jnp.ndarray
    it: jnp.ndarray


def adr_init(y, lam) -> ADRState:
    """Start a relaxation at ``y``; the fictitious density ``λ`` is algorithmic and held
    constant under differentiation."""
    lam = jax.lax.stop_gradient(lam)
    zeros = jnp.zeros_like(y)
    safe_lam = jnp.where(lam > 0, lam, 1.0)
    return ADRState(v=zeros, L_prev=zeros, y_start=y, lam=safe_lam, it=jnp.zeros((), jnp.int32))


def damping(y, L, state: ADRState, alive):
    """``c = 2 sqrt(uᵀ K¹ u / uᵀ u)`` with the local diagonal stiffness
    ``K¹_ii = −(L_iⁿ − L_iⁿ⁻¹) / (λ_ii v_iⁿ⁻½)``; 0 when the quotient is ≤ 0, below 2."""
    u = y - state.y_start
    denom = state.lam[:, None] * state.v
    ok = alive[:, None] & (denom != 0)
    k1 = jnp.where(ok, -(L - state.L_prev) / jnp.where(ok, denom, 1.0), 0.0)
    num = jnp.sum(u * k1 * u)
    den = jnp.sum(u * u)
    q = jnp.where(den > 0, num / jnp.where(den > 0, den, 1.0), 0.0)
    c = jnp.where(q > 0, 2.0 * jnp.sqrt(jnp.where(q > 0, q, 0.0)), 0.0)
    return jnp.minimum(c, C_MAX)


def adr_step(y, L, state: ADRState, alive):
    """One step: first ``v½ = L⁰ / (2λ)``, then ``vⁿ⁺½ = ((2 − c) vⁿ⁻½ + 2 Lⁿ/λ) / (2 + c)``;
    ``yⁿ⁺¹ = yⁿ + vⁿ⁺½``. Removed cells do not move."""
    a = L / state.lam[:, None]
    c = damping(y, L, state, alive)
    v = jnp.where(state.it == 0, 0.5 * a, ((2.0 - c) * state.v + 2.0 * a) / (2.0 + c))
    v = jnp.where(alive[:, None], v, 0.0)
    return y + v, state._replace(v=v, L_prev=L, it=state.it + 1)


def relax_loop(y, state: ADRState, alive, measure, settings):
    """ADR steps from ``y`` and ``state`` until the relaxation converges or fails
    (:func:`jaxpd.solve.termination.relaxation_outcome`), ``measure(y)`` giving the force
    density and the residual: ``(y, state, residual)``."""

    def cond(c):
        _, adr, _, res = c
        return relaxation_outcome(res, adr.it, settings).going_on

    def body(c):
        y, adr, L, _ = c
        y, adr = adr_step(y, L, adr, alive)
        return (y, adr, *measure(y))

    y, state, _, res = jax.lax.while_loop(cond, body, (y, state, *measure(y)))
    return y, state, res


def main_slots(capacity: int, dim: int, n_cells: int) -> int:
    """Slots of the main tier of a relaxation's bonds (:func:`jaxpd.model.forces.split_tiers`):
    8 in the plane, 16 in space (where most cells have all their partners), at most ``capacity``;
    all ``capacity`` (one tier) below :data:`TIERS_MIN_CELLS` cells."""
    return int(capacity) if n_cells < TIERS_MIN_CELLS[int(dim)] else min(int(capacity), 8 * (int(dim) - 1))


def crowd_rows(n_cells: int) -> int:
    """Whole rows of the crowded tier: a sixteenth of the cells and 4, rounded up to a multiple
    of 4 (most cells are not crowded; a relaxation with more crowded cells runs on whole rows)."""
    return int(min(n_cells, -(-(n_cells // 16 + 4) // 4) * 4))
