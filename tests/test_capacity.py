"""Neighbour slots sized to the scene (jaxpd.solve.driver.start_capacity, grown_capacity)."""

import numpy as np

from jaxpd import Params, Settings, hex_lattice
from jaxpd.solve.driver import grown_capacity, most_within, start_capacity


def test_start_capacity_is_the_packings_partners_plus_a_margin():
    y = hex_lattice(5)
    # the six touching neighbours at any δ, β of Table 1 (reach ≤ 2 · 1.15 · 2^(1/3) r0 < 2√3 r0)
    assert start_capacity(y, Params(np.array([1.15]), np.array([0.3]), np.array([1.0])), Settings()) == 8
    assert start_capacity(y, Params(1.08, 0.5, 0.5), Settings(capacity=13)) == 13  # a fixed capacity wins
    # a horizon past the second shell (2√3 r0) takes in 12 partners: 12 + 2 rounded up to 16
    assert start_capacity(y, Params(np.array([1.8]), np.array([0.5]), np.array([0.0])), Settings()) == 16


def test_the_tree_count_equals_the_dense_one():
    y = hex_lattice(30) + np.random.default_rng(1).normal(scale=1.0, size=(2791, 2))
    for reach in (10.5, 14.0, 17.9):
        d = y[:, None, :] - y[None, :, :]
        dense = int(np.max(np.sum(np.sum(d * d, -1) < reach * reach, 1))) - 1
        assert most_within(y, reach) == dense


def test_grown_capacity_rounds_up_and_always_grows():
    assert grown_capacity(8, 9, 91) == 12
    assert grown_capacity(12, 13, 91) == 16
    assert grown_capacity(12, 11, 91) == 16  # never the same slots again
    assert grown_capacity(16, 30, 19) == 18  # at most N − 1
