"""Padded neighbour lists of the dual-horizon (paper Eqs. 1–3).

A list holds, for every cell ``j``, up to ``capacity`` cells ``k`` that are in its horizon
``H_j`` or its dual horizon ``H'_j``; empty slots hold the sentinel index ``N``. The two
memberships are stored as flags, measured once (docs/model.md, "Horizon timing": per load step, before the shrink)
and frozen while the equilibrium is relaxed. A cell with more partners than slots sets the
``overflow`` flag, which the simulation reports; nothing is ever silently dropped.

Two methods measure the same lists (same partners in the same order, ascending index; same
flags, ``overflow`` and ``max_count``, bit for bit):

- ``dense``: all N² distances, O(N²) time and memory. Cheapest for small scenes.
- ``cells``: a cell list (uniform grid), O(N log N) time and O(N) memory, all shapes static
  (jit and vmap as the dense method). Alive cells are binned on a grid of ``G × G`` square bins,
  ``G`` fixed by ``N`` (:func:`grid_bins`), with the origin at the alive cells' lower corner and
  a side ``h`` of at least the largest reach ``max_j δ*_j`` of an alive cell (and at least
  ``extent / (G − 1)``, so every alive cell falls inside). Every partner of ``j`` (in
  ``H_j ∪ H'_j``: distance below ``max(δ*_j, δ*_k) ≤ h``) then lies in the 3 × 3 bins around
  ``j``'s. The cells are sorted by bin (row-major, then by index), so each of the three bin rows
  of that block is one contiguous run of the sorted order, read into ``run_capacity`` static
  slots; every candidate is verified by its distance with the dense method's arithmetic, and
  the first ``capacity`` partners in index order are kept. A run longer than its slots could
  hide partners: it is reported through ``overflow`` (never a silent drop), so the only
  difference from the dense method is that it may report an overflow the dense one would not
  (:func:`default_run_capacity` makes that rare; a rerun with more slots removes it).

Both take positions (N, 2) or (N, 3) (the dimension is the array's static shape): in 3-D the
grid has ``G³`` cubic bins and the ``3 × 3 × 3`` block around a cell is read as nine runs of
three bins.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp

__all__ = [
    "Neighbours",
    "horizon",
    "measure_horizon",
    "default_capacity",
    "default_run_capacity",
    "grid_bins",
    "uses_cell_list",
    "max_run_length",
    "CELL_LIST_MIN_CELLS",
    "gather",
]

# Scenes from this many cells on are measured with the cell list (``method="auto"``). Measured
# on 2 CPU cores (benchmarks/scaling.py, results/scaling.json "neighbours"): one lane, the dense
# method is faster up to ~130 cells (x0.4 at 37, x0.7 at 127), the cell list from ~170
# (x1.8 at 217, x4.6-6.4 at 331-721); 16 lanes at once, they break even near 110 cells and the
# cell list is x1.8 at 217 and x6.5 at 721, with a seventh of the scratch memory (39 against
# 266 MiB). Either way it is a few per cent of a simulation (the relaxation dominates).
CELL_LIST_MIN_CELLS = 200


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


def default_run_capacity(capacity: int) -> int:
    """Slots per run of three grid bins in the cell list (candidates per cell: three runs).

    A run of three bins of side ``h ≈ max δ*`` covers about the area of the largest horizon
    (``3 h²`` against ``π δ*²``), so it holds about as many cells as the longest partner list.
    Measured over Table 1's corners (217 cells, 2 seeds each, d up to 0.95, 2293 measurements):
    the longest run never exceeded the most partners of a cell by more than 8 (nor by more
    than 12% beyond 50 partners); ``capacity + capacity // 4 + 8`` leaves room on both. A
    longer run is reported as overflow, and the automatic capacity of
    :func:`jaxpd.solve.driver.run_jobs` then reruns the lane with more slots here too."""
    return int(capacity) + int(capacity) // 4 + 8


def grid_bins(n_cells: int, dim: int = 2) -> int:
    """Grid bins per axis of the cell list, from the number of cells alone (static).

    A hexagonal packing of ``N ≈ 3 R²`` cells (spacing ``2 r0``) spans ``4 R r0`` while the
    smallest largest-reach is ``2 δ r0 ≥ 2 r0``: ``2 R ≈ 1.15 √N`` bins of side ``max δ*``
    cover it. With ``G = ⌈1.25 √N⌉ + 2`` they do with room to spare; a sparser scene gets wider
    bins (``h = extent / (G − 1)``) rather than more of them.

    In 3-D (``dim=3``) a ball of ``N`` touching cells (the face-centred-cubic density, one cell
    per ``4√2 r0³``) has a radius ``R ≈ 1.62 N^(1/3) r0``: ``G = ⌈2 N^(1/3)⌉ + 2`` bins of side
    ``≥ 2 r0`` cover its ``2 R``."""
    if dim == 2:
        return int(math.ceil(1.25 * math.sqrt(max(n_cells, 1)))) + 2
    return int(math.ceil(2.0 * max(n_cells, 1) ** (1.0 / 3.0))) + 2


def _runs_per_cell(dim: int) -> int:
    """Runs of three consecutive bins the cell list reads per cell: the ``3^(D−1)`` rows of the
    ``3^D`` block of bins around it (3 in 2-D, 9 in 3-D)."""
    return 3 ** (int(dim) - 1)


def uses_cell_list(n_cells: int, capacity: int, run_capacity: int | None = None, dim: int = 2) -> bool:
    """Whether ``method="auto"`` measures with the cell list: from ``CELL_LIST_MIN_CELLS`` cells
    on, unless the candidates per cell (three runs) would reach ``N`` anyway (then the dense
    method is both exact without any occupancy limit and no more expensive)."""
    w = default_run_capacity(capacity) if run_capacity is None else int(run_capacity)
    return n_cells >= CELL_LIST_MIN_CELLS and capacity < n_cells - 1 and _runs_per_cell(dim) * w < n_cells


def measure_horizon(
    y, size, alive, delta, r0, capacity: int, *, method: str = "auto", run_capacity: int | None = None
) -> Neighbours:
    """Measure ``H_j = {k : ‖y_j − y_k‖ < δ*_j}`` (Eq. 2) and its dual (Eq. 3) among alive cells
    in the configuration ``y`` with sizes ``size``, into padded lists of ``capacity`` slots.

    ``method``: ``"dense"`` (N² distances), ``"cells"`` (cell list, O(N log N) time, O(N)
    memory) or ``"auto"`` (the cell list from ``CELL_LIST_MIN_CELLS`` cells on, see
    :func:`uses_cell_list`). Both give identical lists. ``run_capacity`` (cell list only): slots
    per run of three grid bins, default :func:`default_run_capacity`; a longer run sets
    ``overflow`` and makes ``max_count`` at least that run's length."""
    n = y.shape[0]
    w = default_run_capacity(capacity) if run_capacity is None else int(run_capacity)
    if method == "auto":
        method = "cells" if uses_cell_list(n, capacity, w, y.shape[-1]) else "dense"
    if method == "dense":
        return _measure_dense(y, size, alive, delta, r0, capacity)
    if method == "cells":
        return _measure_cells(y, size, alive, delta, r0, capacity, w)
    raise ValueError(f"method must be 'auto', 'dense' or 'cells', got {method!r}")


def _measure_dense(y, size, alive, delta, r0, capacity: int) -> Neighbours:
    """Dense O(N²) distances: cheap for the scenes of the paper, done once per load step."""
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


def _bin_geometry(y, reach, alive, bins: int):
    """Origin (D,) and bin side ``h`` of the grid: ``h`` at least the largest alive reach
    (with a margin of a few ulps of the reach and of the scene's extent, so rounding in the
    binning can never separate two partners by two bins) and at least ``extent / (G − 1)``, so
    every alive cell falls inside the ``G^D`` bins."""
    eps = jnp.finfo(y.dtype).eps
    any_alive = jnp.any(alive)
    big = jnp.asarray(jnp.finfo(y.dtype).max, y.dtype)
    lo = jnp.min(jnp.where(alive[:, None], y, big), axis=0)
    hi = jnp.max(jnp.where(alive[:, None], y, -big), axis=0)
    lo = jnp.where(any_alive, lo, 0.0)
    extent = jnp.where(any_alive, jnp.max(hi - lo), 0.0)
    reach_max = jnp.max(jnp.where(alive, reach, 0.0))
    h = jnp.maximum(reach_max * (1.0 + 16.0 * eps) + 16.0 * eps * extent, extent / (bins - 1))
    h = jnp.where(jnp.isfinite(h) & (h > 0), h, 1.0)
    return lo, h


def _bins(y, size, alive, delta, r0):
    """Bin of every cell (N, D) in ``1..G`` (removed cells too, never used) and its sort key
    (row-major over the padded ``(G + 2)^D`` grid; removed cells get the key past the
    last bin, so they sort last and fall in no run)."""
    n, dim = y.shape
    g = grid_bins(n, dim)
    stride = g + 2  # one empty bin of padding on every side: the 3 × 3 block never leaves the grid
    reach = horizon(size, delta, r0)
    lo, h = _bin_geometry(y, reach, alive, g)
    t = (y - lo) / h
    t = jnp.where(jnp.isfinite(t), t, 0.0)
    b = jnp.clip(jnp.floor(t), 0, g - 1).astype(jnp.int32) + 1  # clipping only merges bins
    key = b[:, dim - 1]
    for i in range(dim - 2, -1, -1):
        key = key * stride + b[:, i]
    key = jnp.where(alive, key, stride**dim)
    return b, key, stride


def _runs(y, size, alive, delta, r0):
    """The cell list: cells sorted by bin (then index), and for every cell the runs of that
    order (``start``, ``end``: (N, 3^(D−1))) holding the bins ``(bx − 1 .. bx + 1, by + dy)``,
    ``dy = −1, 0, 1`` (in 3-D also ``bz + dz``; consecutive keys); a run's ``length`` is 0 for
    a removed cell."""
    b, key, stride = _bins(y, size, alive, delta, r0)
    dim = y.shape[-1]
    n_keys = stride**dim
    order = jnp.argsort(key, stable=True).astype(jnp.int32)
    # where each bin's cells begin in that order: an exclusive prefix sum of the bin counts
    counts = jnp.zeros(n_keys + 1, jnp.int32).at[key].add(1)
    begin = jnp.cumsum(counts) - counts
    step = jnp.arange(-1, 2, dtype=jnp.int32)[None, :]
    if dim == 2:
        first = (b[:, 1:2] + step) * stride + b[:, 0:1] - 1
    else:  # rows (dz, dy) in order: (N, 9)
        rows = ((b[:, 2:3] + step)[:, :, None] * stride + (b[:, 1:2] + step)[:, None, :]).reshape(-1, 9)
        first = rows * stride + b[:, 0:1] - 1
    start = begin[first]
    end = begin[first + 3]
    length = jnp.where(alive[:, None], end - start, 0)
    return order, start, end, length


def max_run_length(y, size, alive, delta, r0):
    """The longest run of three grid bins the cell list reads for any alive cell (compare with
    ``run_capacity``: a longer run is reported as overflow)."""
    return jnp.max(_runs(y, size, alive, delta, r0)[3])


def _measure_cells(y, size, alive, delta, r0, capacity: int, run_capacity: int) -> Neighbours:
    """Cell list (module docstring): the same lists as :func:`_measure_dense` in O(N log N)."""
    n = y.shape[0]
    w = int(run_capacity)
    n_runs = _runs_per_cell(y.shape[-1])
    reach = horizon(size, delta, r0)
    reach2 = reach * reach
    order, start, end, length = _runs(y, size, alive, delta, r0)
    pos = start[:, :, None] + jnp.arange(w, dtype=jnp.int32)  # (N, 3^(D-1), W)
    in_run = (pos < end[:, :, None]).reshape(n, n_runs * w)
    cand = order[jnp.minimum(pos, n - 1)].reshape(n, n_runs * w)
    rows = jnp.arange(n, dtype=jnp.int32)[:, None]
    ok = in_run & (cand != rows) & alive[:, None]
    # the dense method's arithmetic, so the same bits and flags (written as ``dx*dx + dy*dy``,
    # XLA on CPU fuses it into a multiply-add that rounds differently from the reduction)
    diff = y[cand] - y[:, None, :]
    dist2 = jnp.sum(diff * diff, axis=-1)
    in_h = ok & (dist2 < reach2[:, None])  # k ∈ H_j
    in_d = ok & (dist2 < reach2[cand])  # j ∈ H_k
    partner = in_h | in_d
    count = jnp.sum(partner, axis=1)
    # the first ``capacity`` partners in index order (each is one candidate: bins are disjoint),
    # their two flags packed into the sort key
    packed = jnp.where(partner, cand * 4 + in_h.astype(jnp.int32) * 2 + in_d.astype(jnp.int32), 4 * n)
    k = min(capacity, n_runs * w)
    packed = jnp.sort(packed, axis=1)[:, :k]
    if k < capacity:
        packed = jnp.concatenate([packed, jnp.full((n, capacity - k), 4 * n, packed.dtype)], axis=1)
    idx = packed // 4  # (4 N + 3 fits int32 up to half a billion cells)
    slot = idx < n
    longest = jnp.max(length)
    run_over = longest > w
    max_count = jnp.max(count)
    return Neighbours(
        idx=idx.astype(jnp.int32),
        in_horizon=slot & (packed % 4 >= 2),
        in_dual=slot & (packed % 2 == 1),
        overflow=jnp.any(count > capacity) | run_over,
        # a run too long for its slots may hide partners: report at least its length (and more
        # than the capacity), so that a rerun with more slots sizes both lists from it
        max_count=jnp.where(run_over, jnp.maximum(max_count, jnp.maximum(longest, capacity + 1)), max_count),
    )


def default_capacity(n_cells: int) -> int:
    """Slots per cell when the user gives none.

    Horizons reach at most ``2 (1 + g) δ r0 ≤ 2.9 r0`` (Table 1), i.e. the six touching
    neighbours of a packed layer; shrunken dying cells can crowd in more. 20 slots cover every
    scene of Table 1's box we measured (docs/speed.md); overflow is reported if not."""
    return int(min(max(n_cells - 1, 1), 20))


def gather(values, idx, fill=0):
    """``values[idx]`` with the sentinel (``idx == N``) mapped to ``fill`` (a gather, no scatter)."""
    return values.at[idx].get(mode="fill", fill_value=fill)
