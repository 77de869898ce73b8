"""Neighbour lists (Eqs. 1–3): the cell list gives exactly the dense lists, both match a
brute-force NumPy reading, and every way of running out of slots is reported."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxpd.model.neighbours import (
    CELL_LIST_MIN_CELLS,
    Neighbours,
    default_run_capacity,
    grid_bins,
    horizon,
    max_run_length,
    measure_horizon,
    uses_cell_list,
)
from jaxpd.model.packing import hex_lattice, n_cells_for_rings
from jaxpd.model.params import Material

R0 = Material().r0
RINGS = 8  # 217 cells (the cell list's default from 200): 21 x 21 bins, interior, edge and corner


@functools.partial(jax.jit, static_argnames=("capacity", "method", "run_capacity"))
def measure(y, size, alive, delta, capacity, method, run_capacity=None):
    return measure_horizon(y, size, alive, delta, R0, capacity, method=method, run_capacity=run_capacity)


longest_run = jax.jit(lambda y, size, alive, delta: max_run_length(y, size, alive, delta, R0))


def scene(seed, rings=RINGS, jitter=1.5, spread=(0.6, 1.3), dead=0.2, dtype=np.float64):
    """A perturbed hexagonal lattice with unequal sizes and some removed cells."""
    r = np.random.default_rng(seed)
    n = n_cells_for_rings(rings)
    y = hex_lattice(rings, R0) + r.normal(scale=jitter, size=(n, 2))
    size = r.uniform(*spread, size=n)
    alive = r.uniform(size=n) >= dead
    return jnp.asarray(y, dtype), jnp.asarray(size, dtype), jnp.asarray(alive)


def assert_same(a: Neighbours, b: Neighbours):
    for name in Neighbours._fields:
        x, z = np.asarray(getattr(a, name)), np.asarray(getattr(b, name))
        assert x.dtype == z.dtype and x.shape == z.shape, name
        np.testing.assert_array_equal(x, z, err_msg=name)


def brute_force(y, size, alive, delta):
    """``H[j, k] = (k ∈ H_j)``, Eq. (2), with a loop over cells, in NumPy."""
    y, size, alive = np.asarray(y, float), np.asarray(size, float), np.asarray(alive)
    n = len(y)
    reach = 2 * size * delta * R0
    H = np.zeros((n, n), bool)
    for j in range(n):
        for k in range(n):
            if j != k and alive[j] and alive[k]:
                H[j, k] = np.linalg.norm(y[j] - y[k]) < reach[j]
    return H


@pytest.mark.parametrize("seed,delta", [(0, 1.01), (1, 1.08), (2, 1.15), (3, 1.3)])
def test_cell_list_equals_dense(seed, delta):
    y, size, alive = scene(seed)
    dense = measure(y, size, alive, delta, 20, "dense")
    cells = measure(y, size, alive, delta, 20, "cells")
    assert_same(cells, dense)
    assert not bool(dense.overflow) and int(dense.max_count) >= 6


def test_cell_list_equals_dense_when_the_lists_overflow():
    """Too few slots: both report it, with the same count, and keep the same first partners."""
    y, size, alive = scene(4, dead=0.0)
    dense = measure(y, size, alive, 1.15, 4, "dense")
    cells = measure(y, size, alive, 1.15, 4, "cells")
    assert bool(dense.overflow) and int(dense.max_count) > 4
    assert_same(cells, dense)


def test_cell_list_equals_dense_under_vmap():
    """Batched over scenes and horizons (as the load steps of a batch are taken), every lane
    is the dense measurement of that lane."""
    scenes = [scene(10 + i) for i in range(3)]
    y, size, alive = (jnp.stack(parts) for parts in zip(*scenes))
    delta = jnp.array([1.02, 1.08, 1.15])
    cells = jax.jit(jax.vmap(lambda y, s, a, d: measure_horizon(y, s, a, d, R0, 20, method="cells")))(
        y, size, alive, delta
    )
    for i in range(3):
        dense = measure(y[i], size[i], alive[i], float(delta[i]), 20, "dense")  # as compiled above
        assert_same(Neighbours(*(f[i] for f in cells)), dense)


@pytest.mark.parametrize("case", ["far_from_origin", "float32", "tight_packing", "all_dead", "one_alive"])
def test_cell_list_equals_dense_in_odd_scenes(case):
    y, size, alive = scene(20)
    if case == "far_from_origin":  # rounding of the binning far from the origin
        y = y + jnp.array([3.0e5, -1.0e5])
    elif case == "float32":
        y, size, alive = scene(21, dtype=np.float32)
    elif case == "tight_packing":  # shrunken cells packed at a third of the spacing
        y, size, alive = scene(22, jitter=0.3, spread=(0.3, 0.35), dead=0.0)
        y = y / 3.0
    elif case == "all_dead":
        alive = jnp.zeros_like(alive)
    else:
        alive = jnp.zeros_like(alive).at[5].set(True)
    dense = measure(y, size, alive, 1.1, 20, "dense")
    cells = measure(y, size, alive, 1.1, 20, "cells")
    assert_same(cells, dense)


def test_horizon_and_dual_against_brute_force():
    """The lists hold exactly ``H_j ∪ H'_j``, in ascending index, flagged ``k ∈ H_j`` and
    ``j ∈ H_k`` (Eqs. 2–3), for both methods."""
    y, size, alive = scene(30)
    delta = 1.12
    H = brute_force(y, size, alive, delta)
    n = H.shape[0]
    for method in ("dense", "cells"):
        nb = measure(y, size, alive, delta, 20, method)
        idx, in_h, in_d = (np.asarray(a) for a in (nb.idx, nb.in_horizon, nb.in_dual))
        for j in range(n):
            partners = np.flatnonzero(H[j] | H[:, j])
            row = idx[j][idx[j] < n]
            np.testing.assert_array_equal(row, partners)  # sorted by index, nothing missing
            assert np.all(idx[j][len(row) :] == n)  # sentinel in the empty slots
            np.testing.assert_array_equal(in_h[j][: len(row)], H[j, row])
            np.testing.assert_array_equal(in_d[j][: len(row)], H[row, j])
            assert not np.any(in_h[j][len(row) :] | in_d[j][len(row) :])
        assert int(nb.max_count) == int((H | H.T).sum(1).max())
        assert not np.any(idx[~np.asarray(alive)] < n)  # removed cells have no partners


def test_run_overflow_is_reported_never_silent():
    """A bin run with more cells than its slots is reported (overflow, and a count above the
    capacity that a rerun sizes from), even where every partner list would fit."""
    y, size, alive = scene(40, dead=0.0)
    longest = int(longest_run(y, size, alive, 1.08))
    assert 4 <= longest <= default_run_capacity(20)  # the default slots hold it (and are exact, above)
    assert not bool(measure(y, size, alive, 1.08, 20, "dense").overflow)
    short = measure(y, size, alive, 1.08, 20, "cells", run_capacity=longest - 1)
    assert bool(short.overflow) and int(short.max_count) >= max(longest, 21)


def test_crowded_or_sparse_scenes_are_exact_or_reported():
    """A cluster of coincident cells, and a far outlier that widens every bin: the cell list
    either equals the dense lists or says it ran out."""
    y, size, alive = scene(50, dead=0.0)
    crowded = y.at[:12].set(y[0])
    sparse = y.at[7].set(jnp.array([5.0e3, 5.0e3]))
    for positions in (crowded, sparse):
        dense = measure(positions, size, alive, 1.1, 20, "dense")
        cells = measure(positions, size, alive, 1.1, 20, "cells")
        if positions is crowded:  # 11 coincident partners and the lattice's: the lists fit, exactly
            assert not bool(cells.overflow)
        if not bool(cells.overflow):
            assert_same(cells, dense)
        else:
            assert int(cells.max_count) > 20
    # the outlier widens the bins so that the lattice falls in a handful of them: reported
    assert bool(cells.overflow) and not bool(dense.overflow)


def test_the_default_grid_holds_the_lattice_at_the_smallest_reach():
    """Static grid: with bins as narrow as the smallest horizon of an unshrunk packing
    (``δ = 1.01``), the hexagonal lattices of rings 3–15 fit in ``G`` bins, whose runs then hold
    few cells (so the default slots are far from full)."""
    for rings in (3, 8, 15):
        n = n_cells_for_rings(rings)
        y = hex_lattice(rings, R0)
        extent = np.ptp(y, axis=0).max()
        assert extent / float(horizon(1.0, 1.01, R0)) < grid_bins(n) - 1
    y, size, alive = scene(60, rings=15, jitter=0.5, spread=(1.0, 1.0), dead=0.0)
    assert int(longest_run(y, size, alive, 1.01)) <= default_run_capacity(20) // 2


def test_auto_switches_to_the_cell_list_for_large_scenes():
    assert not uses_cell_list(CELL_LIST_MIN_CELLS - 1, 20)
    assert uses_cell_list(CELL_LIST_MIN_CELLS, 20)
    assert not uses_cell_list(721, 720)  # every cell a candidate: the dense method
    for rings, method in ((RINGS, "cells"), (2, "dense")):  # 217 cells: the cell list; 19: dense
        y, size, alive = scene(70, rings=rings)

        def trace(m):
            return str(jax.make_jaxpr(lambda y, s, a: measure_horizon(y, s, a, 1.08, R0, 20, method=m))(y, size, alive))

        assert trace("auto") == trace(method) != trace({"cells": "dense", "dense": "cells"}[method])
    with pytest.raises(ValueError, match="method"):
        measure_horizon(y, size, alive, 1.08, R0, 20, method="octree")


@pytest.mark.slow
def test_simulation_with_the_cell_list_equals_the_dense_one(monkeypatch):
    """A whole simulation of 217 cells (the cell list by default) against the same one with the
    horizon measured densely (compiled apart under distinct static settings)."""
    import importlib

    from jaxpd import Params, Settings, Status, draw_noise, simulate

    sim = importlib.import_module("jaxpd.solve.death")
    noise = draw_noise(0, n_cells_for_rings(8), 0.5)
    params = Params(1.08, 0.5, 0.5)
    cells = simulate(params, noise, Settings(rings=8))
    original = sim.measure_horizon
    monkeypatch.setattr(sim, "measure_horizon", lambda *a, **k: original(*a, **k, method="dense"))
    dense = simulate(params, noise, Settings(rings=8, max_iterations=Settings().max_iterations + 1))
    assert Status.of(cells.status) is Status.CONVERGED is Status.of(dense.status)
    assert int(cells.load_steps) == int(dense.load_steps) and int(cells.max_neighbours) == int(dense.max_neighbours)
    assert abs(float(cells.g) - float(dense.g)) < 1e-9
