"""Bad input is refused at the boundary with a message naming the parameter and its range."""

import re

import numpy as np
import pytest

from jaxpd import ParameterError, Params, Settings, draw_noise, hex_lattice, load_scene, simulate
from jaxpd.model.params import validate_params
from jaxpd.model.scene import Noise


@pytest.mark.parametrize(
    "params,name",
    [
        (Params(1.0, 0.5, 0.5), "delta"),
        (Params(0.9, 0.5, 0.5), "delta"),
        (Params(1.08, 0.0, 0.5), "alpha"),
        (Params(1.08, 1.6, 0.5), "alpha"),
        (Params(1.08, 0.5, -0.1), "beta"),
        (Params(float("nan"), 0.5, 0.5), "delta"),
        (Params(1.08, float("inf"), 0.5), "alpha"),
    ],
)
def test_bad_params(params, name):
    with pytest.raises(ParameterError, match=name):
        simulate(params, draw_noise(0, 7, 0.5), Settings(rings=1))


@pytest.mark.parametrize(
    "kwargs,name",
    [
        (dict(g_inc=0.0), "g_inc"),
        (dict(g_inc=0.01), "g_inc"),
        (dict(tol=0.0), "tol"),
        (dict(tol=-1e-6), "tol"),
        (dict(tol=float("nan")), "tol"),
        (dict(rings=0), "rings"),
        (dict(max_iterations=0), "max_iterations"),
        (dict(dtype="float16"), "dtype"),
        (dict(capacity=0), "capacity"),
    ],
)
def test_bad_settings(kwargs, name):
    with pytest.raises(ParameterError, match=name):
        simulate(Params(), draw_noise(0, 7, 0.5), Settings(**{"rings": 1, **kwargs}))


@pytest.mark.parametrize("d", [-0.1, 1.5, float("nan")])
def test_bad_death_fraction(d):
    with pytest.raises(ParameterError, match=r"d \(fraction"):
        draw_noise(0, 7, d)


def test_rings_and_noise_must_match():
    with pytest.raises(ParameterError, match="rings"):
        hex_lattice(0)
    with pytest.raises(ParameterError, match="noise omega is for 19 cells"):
        simulate(Params(), draw_noise(0, 19, 0.5), Settings(rings=1))


def test_malformed_scene_files(tmp_path):
    bad = tmp_path / "missing.npz"
    np.savez(bad, positions=np.zeros((3, 2)), omega=np.zeros(3))
    with pytest.raises(ParameterError, match="dying"):
        load_scene(bad)
    shape = tmp_path / "shape.npz"
    np.savez(shape, positions=np.zeros((3, 4)), omega=np.zeros(3), dying=np.zeros(3, bool))
    with pytest.raises(ParameterError, match=r"positions must be an array of shape \(N, 2\) or \(N, 3\)"):
        load_scene(shape)
    rng = tmp_path / "omega.npz"
    np.savez(rng, positions=np.zeros((3, 2)), omega=np.full(3, 2.0), dying=np.zeros(3, bool))
    with pytest.raises(ParameterError, match="omega"):
        load_scene(rng)
    junk = tmp_path / "junk.npz"
    junk.write_text("not a zip")
    with pytest.raises(ParameterError, match="not a readable"):
        load_scene(junk)
    nonfinite = Noise(np.zeros(2), np.zeros(2, bool))
    with pytest.raises(ParameterError, match="finite"):
        simulate(Params(), nonfinite, Settings(rings=1), positions=np.array([[0.0, 0.0], [np.nan, 1.0]]))


def test_shrink_steps():
    from jaxpd.model.params import shrink_steps

    # (1 − 0.02)^n = α: n load steps from size 1, fewer from a smaller start
    np.testing.assert_allclose(shrink_steps(0.98**7, -0.02), 7.0)
    np.testing.assert_allclose(shrink_steps([0.98**3, 1.0], -0.02, 0.98), [2.0, -1.0])


def test_settings_are_checked_once():
    """A ``Settings`` that passed its checks is not checked again downstream (the driver's check
    of the command line's settings is free), while a changed copy is checked anew and equality,
    hashing and the record ignore that it was checked."""
    import dataclasses

    from jaxpd.model import params as params_module

    settings = Settings(rings=1).validate()
    calls = []
    original = params_module.check_integers
    params_module.check_integers = lambda *a: calls.append(a) or original(*a)
    try:
        assert settings.validate() is settings and calls == []
        with pytest.raises(ParameterError, match="rings"):
            dataclasses.replace(settings, rings=0).validate()
    finally:
        params_module.check_integer = original
    assert settings == Settings(rings=1) and hash(settings) == hash(Settings(rings=1))
    assert repr(settings) == repr(Settings(rings=1)) and "_checked" not in dataclasses.asdict(settings)


@pytest.mark.parametrize(
    "name,value,message",
    [
        ("E", float("nan"), "E must be a finite number"),
        ("E", "soft", "E must be a finite number"),
        ("nu", 0.5, "nu must lie in (-1, 0.5)"),
        ("s_max", [1.0, 0.0], "s_max must be > 0"),
    ],
)
def test_an_input_is_refused_on_its_row(name, value, message):
    """:func:`jaxpd.model.inputs.check_input`: no finite number is refused as that first, then a
    value outside the row's range with the row's rule."""
    from jaxpd.model.inputs import check_input

    with pytest.raises(ParameterError, match=re.escape(message)):
        check_input(name, value)


def test_coincident_and_overlapping_cells_are_refused_by_simulate():
    p = hex_lattice(1)
    noise = Noise(np.full(8, 0.5), np.zeros(8, bool))
    for extra, words in ((p[3], "cells 3 and 7 coincide"), (p[3] + [0.0, 2.0], "cells 3 and 7 overlap")):
        with pytest.raises(ParameterError, match=words):
            simulate(Params(), noise, Settings(rings=1), positions=np.vstack([p, extra]))


@pytest.mark.parametrize(
    "call,words",
    [
        (lambda: validate_params(Params(float("nan"), 0.5, 0.5)), "delta must be a finite number, got NaN"),
        (lambda: draw_noise(0, 7, float("nan")), r"d \(fraction of dying cells\) must lie in \[0, 1\], got NaN"),
        (lambda: Settings(tol=float("nan")).validate(), "tol must be a finite number, got NaN"),
        (lambda: validate_params(Params(np.array([1.1, np.nan]), 0.5, 0.5)), "got NaN at index 1"),
    ],
)
def test_a_nan_is_named_as_nan(call, words):
    with pytest.raises(ParameterError, match=words):
        call()
