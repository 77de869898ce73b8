"""Every model input can vary per job: the death fraction ``d`` through each seed's death order
(nested dying sets, today's set at every ``d``), and the material's ``E``, ``ν``, ``s_max`` as
traced per-job values (one compile for all of them)."""

import numpy as np
import pytest

from jaxpd import Noise, ParameterError, Params, draw_noise, noises_for_seeds, simulate_batch
from jaxpd.model.scene import dying_for
from jaxpd.solve.batch import flatten_design

from conftest import SMALL

N = 19
SAMPLES = np.array([[1.08, 0.5, 0.5], [1.1, 0.7, 0.2]])


def _old_dying(seed, n, d):
    """The dying set as draw_noise has always drawn it: the first round(d N) of one permutation."""
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    rng.uniform(0.0, 1.0, size=n)
    dying = np.zeros(n, bool)
    dying[rng.permutation(n)[: int(round(d * n))]] = True
    return dying


@pytest.mark.parametrize("seed", [0, 3, 11])
def test_dying_sets_are_today_s_and_nested(seed):
    fractions = np.linspace(0.0, 1.0, 41)
    rank = draw_noise(seed, N, 0.5).rank
    previous = np.zeros(N, bool)
    for d in fractions:
        old = _old_dying(seed, N, d)
        np.testing.assert_array_equal(draw_noise(seed, N, d).dying, old)
        np.testing.assert_array_equal(dying_for(rank, d), old)
        assert np.all(old[previous])  # nested: whoever dies at a smaller d dies here too
        previous = old
    per_job = dying_for(np.stack([rank] * len(fractions)), fractions)
    np.testing.assert_array_equal(per_job, np.stack([_old_dying(seed, N, d) for d in fractions]))


def test_flatten_design_per_sample_d():
    noises = noises_for_seeds([0, 1], N, 0.5)
    d = np.array([0.2, 0.8])
    _, flat = flatten_design(SAMPLES, noises, d=d)
    for r, seed in enumerate((0, 1)):
        for c in range(2):
            np.testing.assert_array_equal(flat.dying[r * 2 + c], _old_dying(seed, N, d[c]))
    _, same = flatten_design(SAMPLES, noises, d=0.5)
    _, today = flatten_design(SAMPLES, noises)
    np.testing.assert_array_equal(same.dying, today.dying)


def test_d_varied_in_a_batch_matches_separate_noises():
    noises = noises_for_seeds([2], N, 0.5)
    d = np.array([0.3, 0.6])
    varied = simulate_batch(SAMPLES, noises, SMALL, d=d).result
    for c in range(2):
        alone = simulate_batch(SAMPLES[c:c + 1], noises_for_seeds([2], N, d[c]), SMALL).result
        assert np.asarray(varied.g)[0, c] == np.asarray(alone.g)[0, 0]
        np.testing.assert_array_equal(np.asarray(varied.positions)[0, c], np.asarray(alone.positions)[0, 0])


def test_d_refusals():
    noises = noises_for_seeds([0], N, 0.5)
    by_hand = Noise(noises.omega, noises.dying)
    with pytest.raises(ParameterError, match="death order"):
        flatten_design(SAMPLES, by_hand, d=0.3)
    for bad in (1.2, -0.1, np.nan, [0.2, 0.3, 0.4]):
        with pytest.raises(ParameterError, match="d "):
            simulate_batch(SAMPLES, noises, SMALL, d=bad)
