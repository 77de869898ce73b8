"""Oncosis (α > 1, docs/model.md "Oncosis"): the dying cells swell by the load step's increment
until ``1 + g = α``, then are removed; α is capped at 1.5, and α ≤ 1 is the paper's rule."""

import numpy as np
import pytest

from jaxpd import ParameterError, Params, Settings, draw_noise, noises_for_seeds, simulate, simulate_batch
from jaxpd.cli import main
from jaxpd.inference.calibrate import AlphaFit
from jaxpd.model.params import shrink_steps
from jaxpd.studies.design import Design

S2 = Settings(rings=2)


def test_the_dying_cells_swell_to_alpha_before_removal():
    noise = draw_noise(seed=0, n_cells=19, d=0.5)
    alpha = 1.2
    r = simulate(Params(1.08, alpha, 0.5), noise, Settings(rings=2, frames=6))
    assert int(r.status) == 0 and np.isfinite(float(r.g))
    dying = np.asarray(noise.dying)
    start = np.asarray(r.initial_size)[dying]
    assert np.all(start < alpha)  # β = 0.5: every dying cell starts below α, so each must swell
    sizes, alive, steps = np.asarray(r.frames.size)[:, dying], np.asarray(r.frames.alive)[:, dying], r.frames.load_step
    for frame, k in enumerate(np.asarray(steps)[:-1]):  # after growth (k = 0), then death load steps 1, 2, ...
        swollen = np.minimum(start * (1.0 - S2.g_inc) ** k, alpha)
        kept = alive[frame]  # a cell removed earlier keeps the size it was removed at
        np.testing.assert_allclose(sizes[frame][kept], swollen[kept], rtol=1e-12)
    assert np.all(sizes[-2] > start) and alive[-2].any()  # swollen, and some not yet removed
    assert not np.asarray(r.alive)[dying].any() and np.asarray(r.alive)[~dying].all()
    np.testing.assert_allclose(np.asarray(r.size)[dying], alpha)
    assert int(r.load_steps) == int(np.ceil(np.max(shrink_steps(alpha, S2.g_inc, start))))


def test_a_spread_keeps_every_swelling_cell_in_1_to_1_5_and_a_big_cell_is_removed_unswollen():
    noises = noises_for_seeds([2], 19, 0.5)
    alpha, s = 1.3, 0.5  # one job of seed 2, as tests/test_mechanisms.py's spread: the same program
    r = simulate_batch(np.array([[1.08, alpha, 1.0]]), noises, S2, fixed={"alpha_spread": s}).result
    dying = noises.dying[0]
    assert int(r.status[0, 0]) == 0 and not np.asarray(r.alive)[0, 0][dying].any()
    own = np.clip(alpha * (1.0 + s * (2.0 * noises.u[0] - 1.0)), 1.0, 1.5)
    start = np.asarray(r.initial_size)[0, 0]
    # a cell swells to its own α, or, already bigger, keeps its size: never shrinks
    np.testing.assert_allclose(np.asarray(r.size)[0, 0][dying], np.maximum(own, start)[dying], rtol=1e-12)
    assert np.any(own[dying] < start[dying]) and np.any(own[dying] > start[dying])


def test_alpha_above_1_5_is_refused_and_up_to_it_allowed(tmp_path, capsys):
    assert main(["simulate", "--rings", "1", "--alpha", "1.6", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "alpha must lie in (0, 1.5]" in err and not (tmp_path / "x").exists()
    with pytest.raises(ParameterError, match=r"^alpha must lie in \(0, 1\.5\]"):
        simulate(Params(1.08, 1.6, 0.5), draw_noise(0, 7, 0.5), Settings(rings=1))
    with pytest.raises(ParameterError, match="alpha_bounds must satisfy 0 < lo < hi <= 1.5"):
        AlphaFit(alpha_bounds=(0.3, 1.6))
    assert AlphaFit(alpha_bounds=(0.3, 1.5)).alpha_bounds == (0.3, 1.5)
    assert Design(names=("alpha",), bounds=((0.3, 1.5),)).bounds == ((0.3, 1.5),)
    assert AlphaFit().alpha_bounds == (0.3, 1.0)  # the default stays Table 1's


def test_the_derivatives_run_through_the_swelling():
    """At α = 1.2, d = 0.2 (a survivor network without floppy modes): ∂g/∂δ and ∂g/∂β against
    central finite differences, and g flat in α, as in the paper's model (the jvp of the swelling)."""
    point, noise = np.array([1.08, 1.2, 0.5]), draw_noise(0, 19, 0.2)
    tight = Settings(rings=2, tol=1e-10)  # tests/test_gradients.py's settings: its compiled programs serve here too
    r = simulate(Params(*point), noise, Settings(rings=2, tol=1e-10, derivatives=True))
    assert int(r.status) == 0 and int(r.floppy_modes) == 0 and float(r.dg[1]) == 0.0
    h = 1e-6
    for i in (0, 2):
        e = np.zeros(3)
        e[i] = h
        up, down = (float(simulate(Params(*(point + s * e)), noise, tight).g) for s in (1, -1))
        assert abs(float(r.dg[i]) - (up - down) / (2 * h)) < 1e-4, i
    assert float(r.dg[2]) != 0.0
