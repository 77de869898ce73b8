"""Derivatives of g (implicit differentiation of each equilibrium, carried through the load
steps) against central finite differences with common random numbers."""

import numpy as np
import pytest

from jaxpd import Params, Settings, Status, draw_noise, simulate

TIGHT = Settings(rings=2, tol=1e-10)
WITH_DG = Settings(rings=2, tol=1e-10, derivatives=True)
POINT = np.array([1.08, 0.6, 0.5])


@pytest.fixture(scope="module")
def rigid_case():
    """d = 0.2: the survivors form a network without floppy modes, so each equilibrium is
    isolated and its derivative is defined."""
    noise = draw_noise(0, 19, 0.2)
    return noise, simulate(Params(*POINT), noise, WITH_DG)


def test_derivatives_match_finite_differences(rigid_case):
    noise, r = rigid_case
    assert Status.of(r.status).ok and int(r.floppy_modes) == 0
    h = 1e-6
    for i in range(3):
        e = np.zeros(3)
        e[i] = h
        up = float(simulate(Params(*(POINT + e)), noise, TIGHT).g)
        down = float(simulate(Params(*(POINT - e)), noise, TIGHT).g)
        assert abs(float(r.dg[i]) - (up - down) / (2 * h)) < 1e-4, i


def test_paper_model_is_flat_in_alpha(rigid_case):
    """The survivors' final equilibrium does not depend on α: the pathwise derivative is 0."""
    _, r = rigid_case
    assert float(r.dg[1]) == 0.0 and float(r.dg[2]) != 0.0


def test_derivatives_do_not_change_the_value(rigid_case):
    noise, r = rigid_case
    assert abs(float(simulate(Params(*POINT), noise, TIGHT).g) - float(r.g)) < 1e-8


def test_floppy_survivor_networks_are_reported():
    r = simulate(Params(*POINT), draw_noise(0, 19, 0.5), WITH_DG)
    assert int(r.floppy_modes) > 0
    plain = simulate(Params(*POINT), draw_noise(0, 19, 0.5), Settings(rings=2))
    assert np.all(np.isnan(np.asarray(plain.dg))) and int(plain.floppy_modes) == -1
