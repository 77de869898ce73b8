"""A sweep of any input (``jaxpd.studies.design_sweep``, ``jaxpd sweep --x``) on the 19-cell
scene with 2 seeds and 3 points: the surviving fraction along d, the same g as the Fig. 5
sweep, a rerun that computes nothing, and the refusals (before any folder is made).

Every study here has chunks of 6 jobs, so the module compiles the simulation once."""

import json

import numpy as np
import pytest

from jaxpd import ParameterError, Settings
from jaxpd.cli import main
from jaxpd.studies import sweeps
from jaxpd.studies.design_sweep import check_sweep, sweep

SETTINGS = Settings(rings=2)  # 19 cells
N = 19
SEEDS = 2
CHUNK = 6  # = 3 points × 2 seeds: every chunk of every study has the same shape
ALPHAS = (0.3, 0.65, 1.0)
DELTAS = (1.01, 1.08)


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("design_sweep_cache")


@pytest.fixture(scope="module")
def death(cache):
    return sweep(
        "d", (0.2, 0.5, 0.8), output=("survivors", "g"), seeds=SEEDS, settings=SETTINGS, cache=cache, chunk_size=CHUNK
    )


@pytest.fixture(scope="module")
def alpha(cache):
    return sweep("alpha", ALPHAS, "delta", DELTAS, seeds=SEEDS, settings=SETTINGS, cache=cache, chunk_size=CHUNK)


def test_survivors_along_d_is_one_minus_the_dying_fraction(death):
    line = death.lines["survivors"][None]
    expected = 1.0 - np.round(np.array([0.2, 0.5, 0.8]) * N) / N
    ok = line.n_ok == SEEDS
    assert ok.any()
    np.testing.assert_array_equal(line.mean[ok], expected[ok])
    np.testing.assert_array_equal(death.x_effective, np.round(np.array([0.2, 0.5, 0.8]) * N) / N)
    assert death.design.names == ("d",) and not death.design.dummy


def test_alpha_with_delta_curves_equals_the_fig5_sweep(alpha, cache):
    fig5 = sweeps.sweep_alpha(ALPHAS, DELTAS, (0.5,), SEEDS, SETTINGS, cache, chunk_size=CHUNK)
    for delta in DELTAS:
        mine, paper = alpha.lines["g"][delta], fig5.delta_curves[delta]
        np.testing.assert_array_equal(mine.per_seed, paper.g)  # bit for bit: same samples, same noise
        np.testing.assert_array_equal(mine.status, paper.status)
        np.testing.assert_array_equal(mine.mean, paper.mean)
        ok = mine.n_ok > 1
        np.testing.assert_array_equal(mine.se[ok], paper.std[ok] / np.sqrt(mine.n_ok[ok]))
    assert alpha.design.names == ("alpha", "delta") and alpha.design.bounds == ((0.3, 1.0), (1.01, 1.08))


def test_rerun_computes_nothing(death, alpha, cache):
    again = sweep("alpha", ALPHAS, "delta", DELTAS, seeds=SEEDS, settings=SETTINGS, cache=cache, chunk_size=CHUNK)
    assert again.computed_chunks == 0 and again.n_chunks == alpha.n_chunks > 0
    np.testing.assert_array_equal(again.lines["g"][1.08].per_seed, alpha.lines["g"][1.08].per_seed)
    other = sweep(
        "alpha",
        ALPHAS,
        "delta",
        DELTAS,
        seeds=SEEDS,
        settings=SETTINGS,
        cache=cache,
        chunk_size=CHUNK,
        fixed={"beta": 0.0},
    )  # another design: its own folder, never the old one's chunks
    assert other.computed_chunks == other.n_chunks


@pytest.mark.parametrize(
    "kwargs, words",
    [
        (dict(x="foo", x_values=(1, 2)), ("x: unknown input 'foo'", "delta, alpha")),
        (dict(x="alpha", x_values=(0.3, 1.2)), ("x_values: alpha", "(0, 1]", "1.2")),
        (dict(x="alpha", x_values=(0.3,)), ("x_values: alpha needs at least 2",)),
        (dict(x="alpha", x_values=(0.3, 0.3)), ("once",)),
        (dict(x="d", x_values=(0.2, 0.5), curves="d", curve_values=(0.1,)), ("curves: d is already on the x-axis",)),
        (dict(x="d", x_values=(0.2, 0.5), curves="nu", curve_values=(0.5,)), ("curve_values: nu", "(-1, 0.5)")),
        (dict(x="d", x_values=(0.2, 0.5), curves="beta"), ("curves: give the values of beta",)),
        (dict(x="d", x_values=(0.2, 0.5), output="h"), ("output: unknown output 'h'", "survivors")),
        (dict(x="d", x_values=(0.2, 0.5), fixed={"d": 0.3}), ("fixed: d is swept",)),
    ],
)
def test_bad_sweeps_are_refused_before_any_work(kwargs, words, tmp_path):
    with pytest.raises(ParameterError) as exc:
        check_sweep(**kwargs)
    for w in words:
        assert w in str(exc.value)
    with pytest.raises(ParameterError):
        sweep(**kwargs, seeds=SEEDS, settings=SETTINGS, cache=tmp_path / "cache")
    assert not (tmp_path / "cache").exists()


def test_command_line_writes_json_and_picture(tmp_path, alpha, cache, capsys):
    design = tmp_path / "fixed.toml"
    design.write_text('names = ["alpha"]\nbounds = [[0.3, 1.0]]\noutputs = ["g", "J"]\n[fixed]\nbeta = 0.5\n')
    out = tmp_path / "out"
    args = [
        "sweep",
        "--x",
        "alpha",
        "--values",
        "0.3,0.65,1",
        "--curves",
        "delta",
        "--curve-values",
        "1.01,1.08",
        "--design",
        str(design),
        "--rings",
        "2",
        "--seeds",
        str(SEEDS),
        "--chunk-size",
        str(CHUNK),
        "--cache",
        str(cache),
        "--out",
        str(out),
    ]
    assert main(args) == 0
    record = json.loads((out / "sweep.json").read_text())["sweep"]
    assert (out / "sweep.png").stat().st_size > 0
    assert record["x"] == "alpha" and record["curves"] == "delta" and record["outputs"] == ["g", "J"]
    g = [line["per_seed"] for line in record["lines"]["g"]]
    assert "g against alpha (delta = 1.08)" in capsys.readouterr().out
    # the design file fixes β at its default: the same numbers as the API's sweep
    np.testing.assert_array_equal(np.asarray(g[1], float), alpha.lines["g"][1.08].per_seed)


@pytest.mark.parametrize(
    "extra, words",
    [
        (["--x", "alpha", "--values", "0.3,0.5", "--figure", "5"], "--x and --figure are two kinds of sweep"),
        (["--x", "alpha", "--values", "0.3,0.5", "--ds", "0.1,0.2"], "--x and --ds"),
        (["--curves", "delta", "--curve-values", "1.01"], "--curves, --curve-values: only for a sweep of any input"),
        (["--x", "alpha"], "--x alpha needs --values"),
        (["--x", "alpha", "--values", "0.3,1.5"], "--values: alpha"),
        (["--x", "nu", "--values", "0.3,0.4", "--output", "h"], "--output: unknown output 'h'"),
        (["--x", "alpha", "--values", "0.3,0.5", "--design", "missing.toml"], "missing.toml"),
    ],
)
def test_command_line_refusals_make_no_folder(extra, words, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["sweep", *extra, "--rings", "2", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert words in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_design_file_varying_another_input_is_refused(tmp_path, capsys):
    design = tmp_path / "d.toml"
    design.write_text('names = ["nu"]\nbounds = [[0.3, 0.45]]\n')
    out = tmp_path / "out"
    assert main(["sweep", "--x", "alpha", "--values", "0.3,0.5", "--design", str(design), "--out", str(out)]) == 2
    assert "varies nu" in capsys.readouterr().err and not out.exists()
