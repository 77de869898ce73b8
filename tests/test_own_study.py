"""A Sobol study of the user's own design: the default design is Table 1's study bit for bit,
other inputs and outputs are analysed, an input that cannot matter gives a constant output (not
indices of rounding noise), one that alone drives the output gets a first-order index near 1,
and SALib's ProblemSpec can call the model."""

import json

import jax
import numpy as np
import pytest

from jaxpd import Settings
from jaxpd.cli import main
from jaxpd.studies.design import Design
from jaxpd.studies.outputs import CONSTANT_RTOL
from jaxpd.studies.runner import RunOptions
from jaxpd.studies.sobol_study import run_sobol_study, salib_model

QUIET = RunOptions(progress=False)

SMALL = Settings(rings=2)  # 19 cells
TINY = Settings(rings=1)  # 7 cells


def _same_record(a: dict, b: dict):
    timing = ("simulation_seconds", "lane_utilisation")
    assert {k: v for k, v in a.items() if k not in timing} == {k: v for k, v in b.items() if k not in timing}


def test_default_design_file_gives_the_same_study(tmp_path, capsys):
    """``jaxpd sobol --N 8 --R 2 --rings 2`` with and without ``--design`` of ``jaxpd design``:
    the same g.npz and indices.json (timing aside), bit for bit."""
    assert main(["design"]) == 0
    design = tmp_path / "default.toml"
    design.write_text(capsys.readouterr().out)
    base = ["sobol", "--N", "8", "--R", "2", "--rings", "2"]
    assert main(base + ["--out", str(tmp_path / "plain")]) == 0
    assert main(base + ["--design", str(design), "--out", str(tmp_path / "file")]) == 0
    with np.load(tmp_path / "plain" / "g.npz") as a, np.load(tmp_path / "file" / "g.npz") as b:
        assert a.files == b.files
        for key in a.files:
            np.testing.assert_array_equal(a[key], b[key])
    _same_record(*(json.loads((tmp_path / f / "indices.json").read_text()) for f in ("plain", "file")))
    for f in ("plain", "file"):
        assert (tmp_path / f / "convergence.png").exists()
    # the folders are each other's resume: one fingerprint
    manifests = [json.loads((tmp_path / f / "study" / "study.json").read_text()) for f in ("plain", "file")]
    assert manifests[0]["fingerprint"] == manifests[1]["fingerprint"]


def test_young_modulus_alone_gives_constant_outputs(tmp_path):
    """The ADR is invariant under a scaling of E (forces and fictitious density scale alike), so g
    and J do not vary beyond rounding: the study says so instead of giving indices."""
    design = Design(names=("E",), bounds=((0.5, 2.0),), outputs=("g", "J", "iterations"))
    study = run_sobol_study(4, 2, 0.5, TINY, tmp_path / "E", design=design, options=QUIET)
    for output in ("g", "J"):
        analysis = study.analyses[output]
        assert "constant" in analysis, (output, analysis)
    g = study.outputs["g"]
    assert np.isfinite(g).all()
    np.testing.assert_allclose(g, np.broadcast_to(g[:, :1], g.shape), rtol=0, atol=CONSTANT_RTOL)  # seed by seed
    assert np.ptp(g[:, 0]) > 1e-3  # the seeds differ: the rule looks at the design, not at the seeds


@pytest.mark.parametrize("name,bounds", [("nu", (0.2, 0.49)), ("d", (0.3, 0.7))])
def test_one_input_alone_has_first_order_index_near_one(tmp_path, name, bounds):
    """g depends on the one varied input (and the seed) alone, so its first-order index is 1:
    the combined estimator (Janon's is exact here, ``f(AB_i) = f(B)``) gives at least 0.9, and
    SALib's (the study's, noisy at N = 8) reaches 0.9 within its interval."""
    from jaxpd.studies.sobol import analyze_method1, analyze_method2

    design = Design(names=(name,), bounds=(bounds,), outputs=("g", "survivors"))
    study = run_sobol_study(8, 2, 0.5, SMALL, tmp_path / name, design=design, options=QUIET)
    assert study.ok, study.undefined
    g = study.outputs["g"]
    for analyse in (analyze_method1, analyze_method2):
        combined = analyse(g, first_order="combined", num_resamples=100, problem=design.problem())
        assert combined["S1"][name] >= 0.9 and abs(combined["S1"]["dummy"]) < 0.05, combined["S1"]
    for method in ("method1", "method2"):
        m = study.analyses["g"][method]
        assert m["S1"][name] + m["S1_conf"][name] >= 0.9 and m["ST"][name] + m["ST_conf"][name] >= 0.9, (method, m)
        assert m["ST"]["dummy"] == 0.0
    if name == "d":  # g's derivative in d is undefined (round(d N) steps); the emulator's is checked
        import jax.numpy as jnp

        from jaxpd.inference.emulated_sobol import fit_emulators
        from jaxpd.inference.gp import gp_mean

        gp = fit_emulators(g, study.samples, design=design).mean
        f = lambda x: gp_mean(gp, x[None])[0]  # noqa: E731
        for x0 in ([0.4, 0.5], [0.6, 0.2]):
            x, h = jnp.asarray(x0), 1e-5
            fd = (f(x.at[0].add(h)) - f(x.at[0].add(-h))) / (2 * h)
            np.testing.assert_allclose(float(jax.grad(f)(x)[0]), float(fd), rtol=1e-5, atol=1e-8)
    survivors = study.analyses["survivors"]
    if name == "nu":  # the surviving fraction is 1 - round(d N) / N: it does not move with nu
        assert survivors["constant"] == pytest.approx(1 - 10 / 19)
    else:
        assert survivors["method1"]["S1"]["d"] > 0.9
    record = json.loads((tmp_path / name / "indices.json").read_text())
    assert set(record["outputs"]) == {"g", "survivors"} and record["design"]["names"] == [name]
    with np.load(tmp_path / name / "g.npz") as f:
        assert list(f["names"]) == [name, "dummy"] and f["survivors"].shape == f["g"].shape


def test_no_recompile_per_sample(tmp_path):
    """A second study of the same design with other samples compiles nothing new: every input
    is traced."""
    design = Design(
        names=("nu", "s_max", "E", "d", "alpha"), bounds=((0.3, 0.49), (1.1, 1.3), (0.5, 2.0), (0.3, 0.6), (0.4, 1.0))
    )
    run_sobol_study(2, 1, 0.5, TINY, tmp_path / "a", design=design, options=QUIET)
    compiles = []

    def listen(event, duration, **kwargs):
        if "backend_compile" in event:
            compiles.append(event)

    jax.monitoring.register_event_duration_secs_listener(listen)
    try:
        run_sobol_study(2, 1, 0.5, TINY, tmp_path / "b", design=design, options=QUIET, sample_seed=7)
    finally:
        jax.monitoring.unregister_event_duration_listener(listen)
    assert compiles == []


def test_salib_problem_spec_calls_the_model():
    from SALib import ProblemSpec

    sp = ProblemSpec({"names": ["nu", "alpha", "dummy"], "bounds": [[0.3, 0.49], [0.4, 1.0], [0.0, 1.0]]})
    sp.sample_sobol(2, calc_second_order=False, seed=1)
    f = salib_model(sp, seeds=[0, 1], settings=TINY, fixed={"delta": 1.05}, options=QUIET)
    sp.evaluate(f)
    Y = np.asarray(sp.results)
    assert Y.shape == (len(sp.samples), 2)
    again = f(np.asarray(sp.samples))
    np.testing.assert_array_equal(Y, again)
    sp.analyze_sobol(calc_second_order=False)
    assert set(sp.analysis) == {"Y1", "Y2"}
