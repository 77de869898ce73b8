"""The posterior over a design's own names (four of them here, more than the random walk serves)
given observations of two outputs: it covers the point the observations come from, reports the
sampler's diagnostics, resumes its study without simulating (from the command line, given the
design's file) and refuses bad arguments before any simulation. The 7-cell scene, 24 training
points × 2 seeds and short chains: one simulation compilation and one NUTS compilation for the
whole file."""

import json

import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats

from jaxpd import ParameterError, Settings
from jaxpd.cli import main
from jaxpd.inference.design_posterior import check_observations, design_posterior, posterior_from_emulator
from jaxpd.inference.emulator import Training, fit_emulator
from jaxpd.inference.prior import log_prior, prior_arrays
from jaxpd.inference.sampling import Sampler
from jaxpd.studies.design import Design

TINY = Settings(rings=1)  # 7 cells
DESIGN = Design(
    names=("delta", "alpha", "beta", "d"),
    bounds=((1.01, 1.15), (0.3, 1.0), (0.0, 1.0), (0.3, 0.7)),
    outputs=("g", "anisotropy"),
    dummy=False,
)
TRUTH = np.array([1.08, 0.6, 0.4, 0.5])
SAMPLER = dict(sampler=Sampler(n_chains=4, n_warmup=150, n_samples=150, key=0))  # the command line's key
N_TISSUES = 16


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("design_posterior")
    return out, fit_emulator(DESIGN, ("g", "anisotropy"), 2, TINY, out, training=Training(train_N=4))


def _observed(emulator, x):
    """The emulator's own prediction of both outputs at ``x``, as observations of 16 tissues."""
    m = np.asarray(emulator.predict(x)[0])[0]
    return check_observations([("g", float(m[0]), 0.002), ("anisotropy", float(m[1]), 0.01)], N_TISSUES)


@pytest.fixture(scope="module")
def posterior(study):
    return posterior_from_emulator(study[1], _observed(study[1], TRUTH), **SAMPLER)


def test_posterior_over_four_names_covers_the_point_the_observations_come_from(posterior):
    post = posterior
    assert post.names == DESIGN.names
    for i, n in enumerate(post.names):
        lo, hi = post.ci90[n]
        assert lo <= TRUTH[i] <= hi, (n, post.ci90[n])
        assert DESIGN.bounds[i][0] < lo < post.median[n] < hi < DESIGN.bounds[i][1]
        assert 0 < post.sd[n] and post.prior_sd[n] == pytest.approx(
            np.diff(DESIGN.bounds[i])[0] / np.sqrt(12), rel=1e-3
        )
        assert np.isfinite(post.diagnostics["r_hat"][n]) and post.diagnostics["ess"][n] > 0
    assert post.samples.shape == (4 * 150, 4) and post.draws.samples.shape == (4, 150, 4)
    assert isinstance(post.diagnostics["divergences"], int) and 0 < post.diagnostics["acceptance"] <= 1
    assert post.diagnostics["sampler"].startswith("NUTS")  # the extra is installed: NUTS, not the random walk
    sampler_problems = post.draws.problems(post.names)  # the sampler's sentences (short chains may have some)
    assert post.problems[: len(sampler_problems)] == sampler_problems
    assert [r["output"] for r in post.reach] == ["g", "anisotropy"] and post.observations.n == N_TISSUES
    assert all(r["reachable"] and r["simulated_range"][0] < r["simulated_range"][1] for r in post.reach)
    assert np.asarray(post.likelihood["corr_across_observations"]).shape == (2, 2)
    rec = json.loads(json.dumps(post.record()))
    assert {
        "alpha_median",
        "alpha_ci90",
        "alpha_mean",
        "d_r_hat",
        "d_ess",
        "delta_sd_over_prior_sd",
        "problems",
    } <= set(rec)


def test_an_unreachable_observation_is_refused(study):
    _, emulator = study
    with pytest.raises(ParameterError, match="observed anisotropy = 50 is outside what the model reaches"):
        posterior_from_emulator(emulator, [("anisotropy", 50.0, 0.01)], **SAMPLER)
    with pytest.raises(ParameterError, match="J not emulated"):
        posterior_from_emulator(emulator, [("J", 0.9, 0.01)], **SAMPLER)


def test_the_prior_is_the_designs_distributions():
    design = Design(
        names=("alpha", "beta", "E", "s_max"),
        dists=("triang", "truncnorm", "lognorm", "unif"),
        bounds=((0.3, 1.0, 0.25), (0.0, 1.0, 0.4, 0.2), (0.0, 0.3), (1.1, 1.2)),
    )
    prior = prior_arrays(design)
    dists = [
        stats.triang(0.25, 0.3, 0.7),
        stats.truncnorm(-2, 3, 0.4, 0.2),
        stats.lognorm(0.3),
        stats.uniform(1.1, 0.1),
    ]
    rng = np.random.default_rng(0)
    x, y = (np.array([dist.rvs(random_state=rng) for dist in dists]) for _ in range(2))
    got = float(log_prior(jnp.asarray(x), prior) - log_prior(jnp.asarray(y), prior))
    want = sum(dist.logpdf(a) - dist.logpdf(b) for dist, a, b in zip(dists, x, y))
    assert got == pytest.approx(want, rel=1e-9, abs=1e-9)


@pytest.mark.parametrize(
    "observations, message",
    [
        ([], "observations must be a non-empty list"),
        ("g", "observations must be a non-empty list"),
        ([("G", 0.1)], "unknown output 'G'"),
        ([("g", 0.1), ("g", 0.2)], "g is observed twice"),
        ([("g", float("nan"))], "the value of g must be a finite number"),
        ([("g", -0.1, 0.0)], "the standard error of g must be a positive"),
        ([("g",)], "each entry must be"),
    ],
)
def test_bad_observations_are_refused(observations, message):
    with pytest.raises(ParameterError, match=message):
        check_observations(observations)


def test_observations_are_keyed_by_output_and_d():
    """A curve ``g(d)`` and several outputs are one list: each ``(output, d)`` once, the tissues counted."""
    obs = check_observations([(("g", 0.3), -0.1), (("g", 0.6), -0.2, 0.01), ("anisotropy", 1.2)], 4)
    assert obs.keys() == [("g", 0.3), ("g", 0.6), ("anisotropy", None)] and obs.n == 4
    assert obs.variances.tolist() == [0.0, 0.01**2, 0.0]
    with pytest.raises(ParameterError, match="g is observed twice at d = 0.3"):
        check_observations([(("g", 0.3), -0.1), (("g", 0.3), -0.2)])
    with pytest.raises(ParameterError, match="observed-n"):
        check_observations([("g", -0.1)], 0)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(design="table1"), "design must be a jaxpd.studies.design.Design"),
        (dict(observations=[("g", 0.1, -1.0)]), "standard error of g"),
        (dict(seeds=1), "seeds must be an integer >= 2"),
        (dict(seeds=[3, 3]), "seeds must be a count >= 2 or a list"),
        (dict(settings={"rings": 1}), "settings must be a jaxpd.Settings"),
        (dict(training=Training(train_N=3)), "train_N must be a positive power of two"),
        (dict(training=Training(train_N=1)), "an emulator needs at least 8"),
        (dict(d=0.3), "the design varies d; leave d out"),
        (dict(sampler=Sampler(n_chains=1)), "n_chains must be an integer >= 2"),
        (dict(sampler=Sampler(n_warmup=5)), "n_warmup must be an integer >= 20"),
        (dict(sampler=Sampler(n_samples=2)), "n_samples must be an integer >= 10"),
        (dict(sampler=Sampler(key="seed")), "key must be one JAX random key"),
        (dict(sampler=Sampler(method="gibbs")), "method \\(the sampler\\) must be one of"),
        (dict(training=Training(kernel="cubic")), "kernel must be one of"),
        (dict(out=3), "out must be a folder"),
    ],
)
def test_bad_arguments_are_refused_before_any_simulation(tmp_path, kwargs, message):
    args = (
        dict(
            design=DESIGN,
            observations=[("g", -0.1, 0.01)],
            seeds=2,
            settings=TINY,
            out=tmp_path / "x",
            training=Training(train_N=4),
        )
        | kwargs
    )
    with pytest.raises(ParameterError, match=message):
        design_posterior(args.pop("design"), args.pop("observations"), args.pop("seeds"), **args)
    assert not (tmp_path / "x").exists()


def test_the_command_line_resumes_the_study_and_gives_the_same_posterior(
    study, posterior, tmp_path, capsys, monkeypatch
):
    out, emulator = study
    import jaxpd.solve.driver as driver  # a chunk looks run_jobs up there when it runs

    def no_simulation(*args, **kwargs):
        raise AssertionError("the study should resume from its checkpoints")

    monkeypatch.setattr(driver, "run_jobs", no_simulation)
    file = tmp_path / "design.toml"
    file.write_text(DESIGN.to_toml())
    obs = _observed(emulator, TRUTH)
    (g, a), (gse, ase) = obs.values.tolist(), np.sqrt(obs.variances).tolist()
    code = main(
        [
            "calibrate",
            "--study-design",
            str(file),
            "--observe",
            f"g={g!r}:{gse}",
            f"anisotropy={a!r}:{ase}",
            "--seeds",
            "2",
            "--train-N",
            "4",
            "--rings",
            "1",
            "--observed-n",
            "16",
            "--chains",
            "4",
            "--warmup",
            "150",
            "--draws",
            "150",
            "--out",
            str(out),
        ]
    )
    captured = capsys.readouterr()
    printed = captured.out
    assert code == 0 and "alpha = " in printed and "R-hat" in printed and (out / "posterior.png").exists()
    assert "NUTS warm-up" in captured.err and "NUTS sampling" in captured.err  # the command line shows NUTS's progress
    rec = json.loads((out / "posterior.json").read_text())
    assert rec["names"] == list(DESIGN.names) and [o["output"] for o in rec["observations"]] == ["g", "anisotropy"]
    for n in DESIGN.names:  # design_posterior from the file: the same simulations, emulators and draws
        assert rec[f"{n}_median"] == pytest.approx(posterior.median[n], rel=1e-9)
        assert rec[f"{n}_ci90"] == pytest.approx(posterior.ci90[n], rel=1e-9)
    assert rec["likelihood"]["seeds"] == [0, 1] and rec["likelihood"]["fixed"] == {}


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--observe", "g"], "--observe 'g': give OUTPUT=VALUE"),
        (["--observe", "g=-0.1:x"], "give OUTPUT=VALUE or OUTPUT=VALUE:SE"),
        (["--observe", "G=-0.1"], "--observe: unknown output 'G'"),
        (["--observe", "g=-0.1", "--chains", "1"], "--chains must be an integer >= 2"),
        (["--observe", "g=-0.1", "--train-N", "3"], "--train-N must be a positive power of two"),
        (["--observe", "g=-0.1", "--posterior"], "leave out --posterior"),
        (["--observe", "g=-0.1", "--d", "0.3"], "fix d in the design file"),
        ([], "--study-design needs --observe"),
        (["--study-design", "missing.toml", "--observe", "g=-0.1"], "missing.toml: cannot be read"),
    ],
)
def test_the_command_line_refuses_before_any_work(tmp_path, capsys, extra, message):
    file = tmp_path / "design.toml"
    file.write_text(DESIGN.to_toml())
    args = ["calibrate", "--study-design", str(file), *extra, "--rings", "1", "--out", str(tmp_path / "o")]
    assert main(args) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_observe_needs_a_study_design(tmp_path, capsys):
    assert main(["calibrate", "--observe", "g=-0.1", "--out", str(tmp_path / "o")]) == 2
    assert "--observe needs --study-design" in capsys.readouterr().err and not (tmp_path / "o").exists()


def test_design_file_as_design_of_calibrate(tmp_path, capsys, monkeypatch):
    """``calibrate --design FILE`` is ``--study-design FILE``: the same refusals, before any work,
    and the two together are refused; a number there is refused, naming ``--design-points`` (the
    joint model's point count)."""
    file = tmp_path / "design.toml"
    file.write_text(DESIGN.to_toml())
    out = tmp_path / "o"
    assert main(["calibrate", "--design", str(file), "--rings", "1", "--out", str(out)]) == 2
    assert "--study-design needs --observe" in capsys.readouterr().err and not out.exists()
    assert (
        main(
            ["calibrate", "--design", str(file), "--study-design", str(file), "--observe", "g=-0.1", "--out", str(out)]
        )
        == 2
    )
    assert "name the same thing" in capsys.readouterr().err and not out.exists()
    assert main(["calibrate", "--design", "64", "--observed-g", "-0.2", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "--design-points 64" in err and not out.exists()
    seen = {}
    import jaxpd.cli.calibrate as dp

    def stop(args):
        seen["design"] = args.study_design
        return 0

    monkeypatch.setattr(dp, "cmd_design_posterior", stop)
    assert main(["calibrate", "--design", str(file), "--observe", "g=-0.1", "--out", str(out)]) == 0
    assert seen["design"] == file


def _fake_posterior(ratios, observations):
    """What :func:`identification` reads of a posterior: names, sd over prior sd, observations."""
    from types import SimpleNamespace

    names = tuple(ratios)
    return SimpleNamespace(names=names, sd=dict(ratios), prior_sd={n: 1.0 for n in names}, observations=observations)


def test_a_name_the_observation_cannot_inform_is_said_so_with_the_reason():
    """The rule: posterior sd / prior sd above 0.9 is "not identified"; the reason is the tissues'
    scatter where the seed spread (over sqrt n) is above 3 times the observation's se."""
    from jaxpd.inference.identification import identification

    obs = check_observations([("g", -0.2, 0.02), ("anisotropy", 1.1, 0.5)])
    record, sentences = identification(_fake_posterior({"alpha": 0.97, "beta": 0.4}, obs), [0.28, 0.1])
    assert len(sentences) == 1 and sentences[0].startswith(
        "the model's seed spread 0.28 is 14x the observation's se 0.02 (g)"
    )
    assert "alpha is not identified" in sentences[0] and "observe more tissues" in sentences[0]
    assert record["names"]["alpha"] == {"sd_over_prior_sd": 0.97, "identified": False}
    assert record["names"]["beta"]["identified"] and record["seed_spread_over_se"] == pytest.approx([14.0, 0.2])
    sixteen = check_observations([("g", -0.2, 0.02)], 16)  # the mean of 16 tissues scatters 4x less
    _, sentences = identification(_fake_posterior({"alpha": 0.95}, sixteen), [0.28])
    assert sentences[0].startswith("the model's seed spread 0.07 is 4x")
    _, sentences = identification(_fake_posterior({"alpha": 0.95}, check_observations([("g", -0.2)])), [0.28])
    assert "vary little with alpha" in sentences[0] and "seed spread" not in sentences[0]
    _, sentences = identification(_fake_posterior({"alpha": 0.9}, obs), [0.28, 0.1])
    assert sentences == []


def test_the_marginals_figure_draws_prior_beside_posterior_and_marks_a_name_not_identified(tmp_path, monkeypatch):
    from types import SimpleNamespace

    import jaxpd.figures.marginals as marginals
    from jaxpd.inference.prior import prior_summary

    design = Design(names=("alpha", "s_max"), bounds=((0.3, 1.0), (1.1, 1.2)), dummy=False)
    priors = prior_summary(design, design.box())
    rng = np.random.default_rng(0)
    samples = np.column_stack([rng.normal(0.6, 0.03, 400), rng.uniform(1.1, 1.2, 400)])
    post = SimpleNamespace(
        names=design.names,
        samples=samples,
        median={"alpha": 0.6, "s_max": 1.15},
        ci90={"alpha": [0.55, 0.65], "s_max": [1.105, 1.195]},
        sd={"alpha": 0.03, "s_max": 0.029},
        prior_sd={n: p["sd"] for n, p in zip(design.names, priors)},
        likelihood={
            "prior": dict(zip(design.names, priors)),
            "identification": {"names": {"alpha": {"identified": True}, "s_max": {"identified": False}}},
        },
    )
    seen = {}
    monkeypatch.setattr(marginals, "save_figure", lambda fig, path, **kw: seen.update(fig=fig, path=path))
    marginals.plot_marginals(post, tmp_path / "posterior.png")
    axes = seen["fig"].axes
    titles = [ax.get_title() for ax in axes]
    assert titles[0].startswith("α 0.6") and "not identified" not in titles[0]
    assert titles[1].startswith("s_max") and titles[1].endswith("not identified")
    for ax, prior in zip(axes, priors):  # the prior's density drawn beside the posterior's histogram
        (line,) = ax.get_lines()[:1]
        assert (
            np.allclose(line.get_ydata(), prior["density"]["p"]) and len(ax.patches) == 40 + 1
        )  # 40 bins, the interval's span
    assert priors[0]["sd"] == pytest.approx(0.7 / np.sqrt(12)) and priors[0]["density"]["p"][0] == pytest.approx(
        1 / 0.7
    )
    real = tmp_path / "real.png"
    monkeypatch.undo()
    assert marginals.plot_marginals(post, real) == real and real.stat().st_size > 0


def test_observe_takes_a_death_fraction_per_observation(tmp_path, capsys):
    """``--observe g@0.3=…`` is ``(("g", 0.3), …)``; a design that fixes d takes no other."""
    from jaxpd.cli.calibrate import _parse_observe

    assert _parse_observe(["g@0.3=-0.1:0.01", "g=-0.2", "anisotropy@0.7=1.2"]) == [
        (("g", 0.3), -0.1, 0.01),
        ("g", -0.2),
        (("anisotropy", 0.7), 1.2),
    ]
    with pytest.raises(ParameterError, match="OUTPUT@D=VALUE"):
        _parse_observe(["g@x=-0.1"])
    fixed = Design(names=("alpha", "beta"), bounds=((0.3, 1.0), (0.0, 1.0)), fixed={"d": 0.5}, dummy=False)
    with pytest.raises(ParameterError, match="the design fixes d = 0.5; leave d out"):
        design_posterior(fixed, [(("g", 0.3), -0.1), (("g", 0.5), -0.2)], 2, TINY, training=Training(train_N=4))
    with pytest.raises(ParameterError, match="the design varies d; leave d out"):
        design_posterior(DESIGN, [(("g", 0.3), -0.1)], 2, TINY, training=Training(train_N=4))


@pytest.mark.slow  # two GP fits over (α, β, d) and a NUTS compilation: about a minute
def test_a_curve_and_another_output_on_one_emulator():
    """One output at several d (a curve g(d)) beside another output at one of them, on the one
    emulator (d one more input of its GPs): the columns and correlations follow (output, d)."""
    from jaxpd.inference.emulator import emulator_from_simulations

    design = Design(names=("alpha", "beta"), bounds=((0.3, 1.0), (0.0, 1.0)), outputs=("g", "anisotropy"), dummy=False)
    rng = np.random.default_rng(1)
    x = design.sample(8)  # 32 points
    d = np.array([0.3, 0.7])
    g = 0.5 * (x[:, :1] - 1) - 0.3 * d
    aniso = 1.0 + 0.2 * x[:, 1:2] * d / d
    per_seed = np.stack([g, aniso], axis=-1) + 0.01 * rng.standard_normal((8, 32, 2, 2))
    em = emulator_from_simulations(x, d, per_seed, design=design, outputs=("g", "anisotropy"))
    assert em.box.shape == (3, 2) and em.corr.shape == (4, 4) and em.column("anisotropy", 0.3) == 1
    truth = np.array([0.6, 0.5])
    obs = [(("g", 0.3), 0.5 * (0.6 - 1) - 0.09, 0.005), (("g", 0.7), 0.5 * (0.6 - 1) - 0.21, 0.005)]
    obs.append((("anisotropy", 0.3), 1.1, 0.005))
    post = posterior_from_emulator(em, check_observations(obs, 8), **SAMPLER)
    assert [(r["output"], r["d"]) for r in post.reach] == [("g", 0.3), ("g", 0.7), ("anisotropy", 0.3)]
    assert np.asarray(post.likelihood["corr_across_observations"]).shape == (3, 3)
    for i, n in enumerate(post.names):
        assert post.ci90[n][0] <= truth[i] <= post.ci90[n][1], (n, post.ci90[n])
    with pytest.raises(ParameterError, match="the simulations are at d = 0.3, 0.7"):
        posterior_from_emulator(em, [(("g", 0.5), -0.3)], **SAMPLER)
