"""Padded neighbour lists of the dual-horizon (paper Eqs. 1–3).

A list holds, for every cell ``j``, up to ``capacity`` cells ``k`` that are in its horizon
``H_j`` or its dual horizon ``H'_j``; empty slots hold the sentinel index ``N``. The two
memberships are stored as flags, measured once (DESIGN.md §1: per load step, before the shrink)
and frozen while the equilibrium is relaxed. A cell with more partners than slots sets the
``overflow`` flag, which the simulation reports; nothing is ever silently dropped.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

__all__ = ["Neighbours", "horizon", "measure_horizon", "default_capacity", "gather"]


class Neighbours(NamedTuple):
    """``idx`` (N, K) partner indices (sentinel ``N`` when empty); ``in_horizon`` (N, K):
    ``k ∈ H_j`` (Eq. 2); ``in_dual`` (N, K): ``k ∈ H'_j``, i.e. ``j ∈ H_k`` (Eq. 3);
    ``overflow``: some cell had more than K partners; ``max_count``: the most partners seen."""

    idx: jax.Array
    in_horizon: jax.Array
    in_dual: jax.Array
    overflow: jax.Array
    max_count: jax.Array


def horizon(size, delta, r0):
    """Eq. (1): ``δ*_j = 2 (1 + g_j) δ r0`` with ``size = 1 + g``."""
    return 2.0 * size * delta * r0


def measure_horizon(y, size, alive, delta, r0, capacity: int) -> Neighbours:
    """Measure ``H_j = {k : ‖y_j − y_k‖ < δ*_j}`` (Eq. 2) and its dual (Eq. 3) among alive cells
    in the configuration ``y`` with sizes ``size``, into padded lists of ``capacity`` slots.

    Dense O(N²) distances: cheap for the scenes of the paper, done once per load step."""
    n = y.shape[0]
    diff = y[None, :, :] - y[:, None, :]
    dist2 = jnp.sum(diff * diff, axis=-1)
    reach = horizon(size, delta, r0)
    pair_ok = alive[:, None] & alive[None, :] & ~jnp.eye(n, dtype=bool)
    in_h = pair_ok & (dist2 < (reach * reach)[:, None])  # k ∈ H_j
    partner = in_h | in_h.T  # k ∈ H_j ∪ H'_j
    count = jnp.sum(partner, axis=1)
    idx = jax.vmap(lambda row: jnp.nonzero(row, size=capacity, fill_value=n)[0])(partner)
    slot = idx < n
    safe = jnp.where(slot, idx, 0)
    rows = jnp.arange(n)[:, None]
    return Neighbours(
        idx=idx.astype(jnp.int32),
        in_horizon=slot & in_h[rows, safe],
        in_dual=slot & in_h[safe, rows],
        overflow=jnp.any(count > capacity),
        max_count=jnp.max(count),
    )


def default_capacity(n_cells: int) -> int:
    """Slots per cell when the user gives none.

    Horizons reach at most ``2 (1 + g) δ r0 ≤ 2.9 r0`` (Table 1), i.e. the six touching
    neighbours of a packed layer; shrunken dying cells can crowd in more. 20 slots cover every
    scene of Table 1's box we measured (see README); overflow is reported if not."""
    return int(min(max(n_cells - 1, 1), 20))


def gather(values, idx, fill=0):
    """``values[idx]`` with the sentinel (``idx == N``) mapped to ``fill`` (a gather, no scatter)."""
    return values.at[idx].get(mode="fill", fill_value=fill)

