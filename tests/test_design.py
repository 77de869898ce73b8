"""The study design object and its file: Table 1 by default (the same samples as before), a file
read back to the same design, and every bad design refused before any work, naming the file
and the key, with no output folder made."""

import numpy as np
import pytest

from jaxpd.cli import main
from jaxpd.model.inputs import row
from jaxpd.studies.design import ALLOWED, MODEL_INPUTS, TABLE1, Design, DesignError, problem, sample
from jaxpd.studies.design_file import load_design, parse_design
from jaxpd.studies.outputs import OUTPUTS


def test_table1_samples_as_salib_gives_them():
    """The default design samples exactly as SALib's sampler on Table 1's problem dict (the
    studies' samples, and so their g, are unchanged)."""
    from SALib.sample import sobol as ss

    table1 = {
        "num_vars": 4,
        "names": ["delta", "alpha", "beta", "dummy"],
        "bounds": [[1.01, 1.15], [0.3, 1.0], [0.0, 1.0], [0.0, 1.0]],
    }
    assert problem() == table1
    np.testing.assert_array_equal(sample(8, seed=3), ss.sample(table1, 8, calc_second_order=False, seed=3))
    np.testing.assert_array_equal(TABLE1.sample(8, seed=3), sample(8, seed=3))


def test_file_round_trip_and_default_text():
    text = TABLE1.to_toml()
    assert parse_design(text) == TABLE1 and parse_design(text).is_table1
    own = Design(
        names=("alpha", "d", "nu"),
        bounds=((0.3, 1.0), (0.3, 0.7), (0.3, 0.49)),
        outputs=("g", "J"),
        fixed=(("delta", 1.08), ("beta", 0.5)),
    )
    back = parse_design(own.to_toml())
    assert back == own and not back.is_table1
    assert back.columns == ("alpha", "d", "nu", "dummy") and back.fixed_values() == {"beta": 0.5, "delta": 1.08}


def test_issue_example_file(tmp_path):
    f = tmp_path / "own.toml"
    f.write_text(
        'names = ["alpha", "d", "nu"]\nbounds = [[0.3, 1.0], [0.3, 0.7], [0.3, 0.49]]\n'
        'outputs = ["g", "J"]\n[fixed]\ndelta = 1.08\nbeta = 0.5\n'
    )
    design = load_design(f)
    X = design.sample(4)
    assert X.shape == (4 * 6, 4)
    lo, hi = np.array([b[0] for b in design.bounds]), np.array([b[1] for b in design.bounds])
    assert np.all((X[:, :3] >= lo) & (X[:, :3] <= hi))
    from jaxpd.solve.batch import design_values

    inputs = design_values(X, design.columns, design.fixed_values())
    np.testing.assert_array_equal(inputs["nu"], X[:, 2])
    assert np.all(inputs["delta"] == 1.08) and np.all(inputs["beta"] == 0.5)


def test_distributions_stay_in_their_support():
    design = Design(names=("nu", "E"), bounds=((0.2, 0.45, 0.3, 0.05), (0.0, 0.25)), dists=("truncnorm", "lognorm"))
    X = design.sample(16)
    assert np.all((X[:, 0] >= 0.2) & (X[:, 0] <= 0.45)) and np.all(X[:, 1] > 0)
    assert design.problem()["dists"] == ["truncnorm", "lognorm", "unif"]


BAD = [
    ('names = ["alpha", "speed"]\nbounds = [[0.3, 1], [0, 1]]', "names: unknown input 'speed'"),
    ('names = ["rings"]\nbounds = [[1, 3]]', "'rings' is a setting"),
    ('names = ["alpha"]\nbounds = [[0.3, 1]]\n[fixed]\nalpha = 0.5', "alpha is both varied (names) and fixed"),
    ('names = ["alpha"]\nbounds = [[1.0, 0.3]]', "the low bound 1 must be below the high bound 0.3"),
    ('names = ["alpha"]\nbounds = [[0.3, 1.6]]', "must lie in (0, 1.5]"),
    ('names = ["nu"]\nbounds = [[0.3, 0.6]]', "must lie in (-1, 0.5)"),
    ('names = ["alpha"]\nbounds = [[0.3, 1]]\ndists = ["gamma"]', "unknown distribution 'gamma'"),
    ('names = ["nu"]\nbounds = [[0.4, 0.02]]\ndists = ["norm"]', "norm has unbounded support"),
    ('names = ["nu"]\nbounds = [[0.2, 0.45, 0.3, -1]]\ndists = ["truncnorm"]', "standard deviation -1 must be > 0"),
    ('names = ["alpha"]\nbounds = [[0.3, 1, 0.5]]\ndists = ["triang"]\n', None),  # valid: a control
    ('names = ["alpha"]\nbounds = [[0.3, "one"]]', "needs numbers"),
    ('names = ["alpha"]\nbounds = [[0.3, 1]]\noutputs = ["volume"]', "unknown output 'volume'"),
    ('names = ["alpha"]\nbounds = [[0.3, 1]]\n[fixed]\nd = "half"', "d must be a finite number"),
    ('names = ["alpha"]\nbounds = [[0.3, 1]]\n[fixed]\nd = 1.5', "must lie in [0, 1]"),
    ('names = ["alpha"]\nbounds = [[0.3, 1]]\ncolour = 1', "colour: unknown key"),
    ('names = ["alpha"]', "bounds: missing"),
    ('names = ["alpha"\nbounds', "not valid TOML"),
]


@pytest.mark.parametrize("text,message", BAD)
def test_bad_designs_are_refused(text, message):
    if message is None:
        parse_design(text, "x.toml")
        return
    with pytest.raises(DesignError) as err:
        parse_design(text, "x.toml")
    assert str(err.value).startswith("design file x.toml: ") and message in str(err.value), str(err.value)


@pytest.mark.parametrize("text,message", [b for b in BAD if b[1] is not None][:6] + [(None, "cannot be read")])
def test_command_line_refuses_before_any_folder(tmp_path, capsys, text, message):
    f = tmp_path / "design.toml"
    if text is not None:
        f.write_text(text)
    out = tmp_path / "study"
    assert main(["sobol", "--design", str(f), "--N", "4", "--R", "2", "--rings", "1", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"jaxpd sobol: error: design file {f}") and message in err[0], err
    assert not out.exists()


def test_d_on_the_command_line_and_in_the_design_contradict(tmp_path, capsys):
    f = tmp_path / "design.toml"
    f.write_text('names = ["alpha"]\nbounds = [[0.3, 1]]\n[fixed]\nd = 0.3\n')
    out = tmp_path / "study"
    assert main(["sobol", "--design", str(f), "--d", "0.5", "--N", "4", "--R", "2", "--out", str(out)]) == 2
    assert "fixes d; leave --d out" in capsys.readouterr().err and not out.exists()


def test_design_command_prints_the_default(capsys, tmp_path):
    assert main(["design"]) == 0
    text = capsys.readouterr().out
    assert parse_design(text) == TABLE1
    for name in ("dying_stiffness", "adhesion", "alpha_spread", "necrotic_fraction", "death_length"):
        assert f"# {name} = " in text and f"allowed {row(name).interval()}" in text  # each with its range
    for output in OUTPUTS:
        assert f"#   {output}: {OUTPUTS[output]}" in text
    f = tmp_path / "d.toml"
    f.write_text('names = ["nu"]\nbounds = [[0.3, 0.49]]\n')
    assert main(["design", "--check", str(f)]) == 0
    assert parse_design(capsys.readouterr().out).names == ("nu",)


def test_allowed_ranges_cover_every_input():
    assert set(ALLOWED) == set(MODEL_INPUTS)


def test_sample_count_without_drawing():
    """``Design.n_samples`` is the row count of ``Design.sample`` and refuses what it refuses."""
    design = Design(names=("delta", "nu"), bounds=((1.01, 1.1), (0.3, 0.45)), dummy=False)
    assert design.n_samples(4) == len(design.sample(4)) == 16 and TABLE1.n_samples(2) == 12
    with pytest.raises(ValueError, match="power of two"):
        design.n_samples(3)


def test_a_support_is_covered_by_its_row():
    """``Input.covers``: both ends of a support inside the range, an open end touching an end
    the range leaves out only where the support's end is open (lognorm's (0, inf))."""
    from jaxpd.model.inputs import row

    assert row("E").covers(0.0, float("inf"), open_low=True)
    assert not row("E").covers(0.0, 2.0) and row("E").covers(0.5, 2.0)
    assert not row("nu").covers(0.3, 0.5) and not row("alpha").covers(0.5, 1.6)


def test_design_check_ends_with_a_verdict(capsys, tmp_path):
    f = tmp_path / "d.toml"
    f.write_text('names = ["nu"]\nbounds = [[0.3, 0.49]]\n[fixed]\nd = 0.3\n')
    assert main(["design", "--check", str(f)]) == 0
    text = capsys.readouterr().out
    last = text.strip().splitlines()[-1]
    assert last.startswith(f"# {f}: a valid design: varies nu and the dummy, fixes d = 0.3"), last
    assert parse_design(text).fixed_values() == {"d": 0.3}  # the verdict is a comment: still a design file


def test_the_template_offers_only_distributions_some_input_takes(capsys):
    assert main(["design"]) == 0
    dists = next(line for line in capsys.readouterr().out.splitlines() if line.startswith("# dists: "))
    offered = [part.split()[0] for part in dists[len("# dists: ") :].split("; ")]
    assert offered == ["unif", "triang", "truncnorm", "lognorm"], dists  # no input takes norm's whole line
    for dist, bounds in (("truncnorm", [1.01, 1.15, 1.08, 0.02]), ("lognorm", [0.0, 0.1])):
        name = "delta" if dist == "truncnorm" else "E"
        Design(names=(name,), bounds=(bounds,), dists=(dist,))  # each one offered is accepted by some input


@pytest.mark.parametrize(
    "text,line",
    [
        ('names = ["alpha"\nbounds = [[0.3, 1]]\n', "Unclosed array at line 1 (names"),
        ('names = ["alpha"]\nbounds = [[0.3, 1]\n\n[fixed]\nd = 0.3\n', "Unclosed array at line 2 (bounds"),
        ('names = ["alpha"]\nbounds = [[0.3, 1]]\ndists = [unif]\n', "(at line 3, column 10)"),
    ],
)
def test_a_toml_error_names_the_line_at_fault(text, line):
    with pytest.raises(DesignError, match="not valid TOML") as err:
        parse_design(text, "x.toml")
    assert line in str(err.value), str(err.value)


def test_a_designs_supports_are_checked_in_one_pass(monkeypatch):
    """Every varied input's support and every fixed value meet the input table in one vectorised
    call each, not one call per value; the refusal still names the first input that reaches out."""
    from jaxpd.model import inputs

    calls = []
    original = inputs.covered
    monkeypatch.setattr(inputs, "covered", lambda rows, *a: calls.append(len(rows)) or original(rows, *a))
    names, bounds = ("delta", "alpha", "beta", "d", "nu"), ((1.01, 1.15), (0.3, 1.0), (0, 1), (0.3, 0.7), (0.3, 0.49))
    Design(names=names, bounds=bounds, fixed=(("E", 2.0), ("s_max", 1.1)))
    assert calls == [5, 2]
    with pytest.raises(DesignError, match=r"nu \(the Poisson ratio .*\) must lie in \(-1, 0.5\)"):
        Design(names=names, bounds=bounds[:4] + ((0.3, 0.6),))
