"""Every model input can vary per job: the death fraction ``d`` through each seed's death order
(nested dying sets, today's set at every ``d``), and the material's ``E``, ``ν``, ``s_max`` as
traced per-job values (one compile for all of them)."""

import numpy as np
import pytest
from conftest import SMALL

from jaxpd import Noise, ParameterError, Params, draw_noise, noises_for_seeds, simulate_batch
from jaxpd.model.scene import dying_for
from jaxpd.solve.batch import flatten_design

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
        alone = simulate_batch(SAMPLES[c : c + 1], noises_for_seeds([2], N, d[c]), SMALL).result
        assert np.asarray(varied.g)[0, c] == np.asarray(alone.g)[0, 0]
        np.testing.assert_array_equal(np.asarray(varied.positions)[0, c], np.asarray(alone.positions)[0, 0])


def test_d_refusals():
    noises = noises_for_seeds([0], N, 0.5)
    by_hand = Noise(noises.omega, noises.dying)
    with pytest.raises(ParameterError, match="death order"):
        flatten_design(SAMPLES, by_hand, d=0.3)
    with pytest.raises(ParameterError, match="Noise.rank must be integers"):
        flatten_design(SAMPLES, noises._replace(rank=noises.rank[:, :5]), d=0.3)
    for bad in (1.2, -0.1, np.nan, [0.2, 0.3, 0.4]):
        with pytest.raises(ParameterError, match="d "):
            simulate_batch(SAMPLES, noises, SMALL, d=bad)


# --------------------------------------------------------------------------- E, ν, s_max per job

MATERIAL_NAMES = ("delta", "alpha", "beta", "E", "nu", "s_max")


def _material_design(rows):
    """Samples of (δ, α, β) = (1.08, 0.5, 0.5) with the given (E, ν, s_max) rows."""
    rows = np.asarray(rows, float)
    return np.column_stack([np.tile([1.08, 0.5, 0.5], (len(rows), 1)), rows])


def test_default_material_columns_change_nothing():
    noises = noises_for_seeds([3], N, 0.5)
    today = simulate_batch(SAMPLES, noises, SMALL).result
    named = simulate_batch(
        np.column_stack([SAMPLES, np.ones(2), np.full(2, 0.45), np.full(2, 1.15)]), noises, SMALL, names=MATERIAL_NAMES
    ).result
    fixed = simulate_batch(SAMPLES, noises, SMALL, fixed={"E": 1.0, "nu": 0.45, "d": 0.5}).result
    for other in (named, fixed):
        np.testing.assert_array_equal(np.asarray(other.g), np.asarray(today.g))
        np.testing.assert_array_equal(np.asarray(other.positions), np.asarray(today.positions))


E_TOLERANCE = 2e-4
"""|Δg| allowed when only E changes: the force density, the fictitious density and the residual's
scale are all proportional to E, so the relaxation takes the same steps up to rounding (exactly
the same for a power of 2). The model's path dependence amplifies rounding to ~1e-5 in g, as
rotating the scene does (tests/test_regression.py allows the same: 2e-4 per simulation, a
median below 1e-5)."""


def test_E_alone_leaves_g_unchanged():
    E = np.array([1.0, 2.0, 0.37, 7.3, 150.0])
    design = _material_design(np.column_stack([E, np.full(5, 0.45), np.full(5, 1.15)]))
    r = simulate_batch(design, noises_for_seeds([0, 1], N, 0.5), SMALL, names=MATERIAL_NAMES).result
    g = np.asarray(r.g)
    assert np.all(np.isfinite(g))
    np.testing.assert_array_equal(g[:, 1], g[:, 0])  # E = 2: every product scaled exactly
    assert np.max(np.abs(g - g[:, :1])) < E_TOLERANCE
    assert np.median(np.abs(g - g[:, :1])) < 1e-5


def test_nu_and_s_max_change_g():
    rows = [[1.0, 0.45, 1.15], [1.0, 0.3, 1.15], [1.0, 0.0, 1.15], [1.0, 0.45, 0.05]]
    r = simulate_batch(_material_design(rows), noises_for_seeds([0], N, 0.5), SMALL, names=MATERIAL_NAMES).result
    g = np.asarray(r.g)[0]
    assert np.all(np.isfinite(g))
    assert abs(g[1] - g[0]) > 1e-3 and abs(g[2] - g[0]) > 1e-3  # ν
    assert abs(g[3] - g[0]) > 1e-3  # s_max: bonds stretched past 5 % break


def test_one_compile_across_material_and_d():
    from jaxpd.solve.cores import _start

    noises = noises_for_seeds([4], N, 0.5)
    names = MATERIAL_NAMES + ("d",)
    first = _material_design([[1.0, 0.45, 1.15]])
    simulate_batch(np.column_stack([first, [0.5]]), noises, SMALL, names=names)
    compiled = _start._cache_size()
    rows = [[2.5, 0.3, 1.1, 0.2], [0.7, 0.1, 1.3, 0.8], [1.0, -0.5, 0.9, 0.5]]
    design = np.column_stack([_material_design(np.asarray(rows)[:, :3]), np.asarray(rows)[:, 3]])
    r = simulate_batch(design, noises, SMALL, names=names).result
    assert np.all(np.isfinite(np.asarray(r.g)))
    assert _start._cache_size() == compiled


def test_one_queue_compile_across_material():
    from jaxpd.solve.wide_queue import run_queue_jit

    noises = noises_for_seeds([4], N, 0.5)
    simulate_batch(
        _material_design([[1.0, 0.45, 1.15]] * 2), noises, SMALL, names=MATERIAL_NAMES, layout="queue", lanes=2
    )
    compiled = run_queue_jit._cache_size()
    r = simulate_batch(
        _material_design([[3.0, 0.2, 1.2], [0.5, 0.4, 1.0]]),
        noises,
        SMALL,
        names=MATERIAL_NAMES,
        layout="queue",
        lanes=2,
    ).result
    assert np.all(np.isfinite(np.asarray(r.g)))
    assert run_queue_jit._cache_size() == compiled
    cores = simulate_batch(
        _material_design([[3.0, 0.2, 1.2], [0.5, 0.4, 1.0]]), noises, SMALL, names=MATERIAL_NAMES
    ).result
    np.testing.assert_allclose(np.asarray(r.g), np.asarray(cores.g), rtol=0, atol=1e-6)


@pytest.mark.parametrize(
    "names, fixed, match",
    [
        (MATERIAL_NAMES, {}, None),
        (("delta", "alpha", "beta", "gamma"), {}, "unknown input 'gamma'"),
        (("delta", "alpha", "beta", "rings"), {}, "stays fixed per study"),
        (("delta", "alpha", "beta"), {"alpha": 0.5}, "twice"),
        (("delta", "alpha", "beta", "d"), {}, r"d must lie in \[0, 1\] \(the fraction of dying cells"),
    ],
)
def test_refusals_before_any_work(monkeypatch, names, fixed, match):
    import jaxpd.solve.batch as batch

    def no_work(*args, **kwargs):
        raise AssertionError("a refused design must not run")

    monkeypatch.setattr(batch, "run_jobs", no_work)
    noises = noises_for_seeds([0], N, 0.5)
    if match is None:  # each material value out of its range, one at a time
        for bad, what in (
            ([0.0, 0.45, 1.15], "E must be > 0"),
            ([1.0, 0.5, 1.15], "nu must lie"),
            ([1.0, -1.0, 1.15], "nu must lie"),
            ([1.0, 0.45, 0.0], "s_max must be > 0"),
            ([np.inf, 0.45, 1.15], "E must be a finite"),
        ):
            with pytest.raises(ParameterError, match=what):
                simulate_batch(_material_design([bad]), noises, SMALL, names=names)
        return
    samples = np.column_stack([SAMPLES, np.full(2, 1.5)]) if len(names) == 4 else SAMPLES
    with pytest.raises(ParameterError, match=match):
        simulate_batch(samples, noises, SMALL, names=names, fixed=fixed)


def test_dg_along_nu_matches_finite_differences():
    """The implicit derivative of g in ν (Result.dg[3]) against central differences, on the rigid
    survivor network of tests/test_gradients.py (d = 0.2: every equilibrium isolated), at two ν."""
    from jaxpd import MaterialParams, Settings, simulate

    tight, with_dg = Settings(rings=2, tol=1e-10), Settings(rings=2, tol=1e-10, derivatives=True)
    point, noise, h = Params(1.08, 0.6, 0.5), draw_noise(0, N, 0.2), 1e-5
    for nu in (0.45, 0.3):
        r = simulate(point, noise, with_dg, material=MaterialParams(nu=nu))
        assert int(r.floppy_modes) == 0 and np.asarray(r.dg).shape == (4,)
        up, down = (float(simulate(point, noise, tight, material=MaterialParams(nu=nu + s)).g) for s in (h, -h))
        assert abs(float(r.dg[3]) - (up - down) / (2 * h)) < 1e-5, nu
