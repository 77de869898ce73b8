"""Shared, compiled-once fixtures: every test that simulates uses one of a few Settings, so the
jit cache compiles each scene shape once per session."""

import numpy as np
import pytest

import jaxpd
from jaxpd import Params, Settings, draw_noise, simulate

SMALL = Settings(rings=2)  # 19 cells


@pytest.fixture(scope="session")
def small_settings():
    return SMALL


@pytest.fixture(scope="session")
def base_case():
    """One simulation at the paper's reference point on the 19-cell scene."""
    noise = draw_noise(3, 19, 0.5)
    params = Params(1.08, 0.5, 0.5)
    return params, noise, simulate(params, noise, SMALL)


def rng(seed=0):
    return np.random.default_rng(seed)


__all__ = ["SMALL", "rng", "jaxpd"]
