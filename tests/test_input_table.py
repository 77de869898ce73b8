"""The one table of model inputs (jaxpd.model.inputs): every list of names, default, range and
symbol is derived from it, every check reads it, and a new row is seen by the design, the job
builder, the checks and the docs' table of inputs with no other edit."""

import math
import re
from pathlib import Path

import numpy as np
import pytest

from jaxpd import Material, MaterialParams, ParameterError, Params, noises_for_seeds
from jaxpd.model import inputs
from jaxpd.model.inputs import DUMMY, TABLE, _row
from jaxpd.model.params import validate_material, validate_params
from jaxpd.solve import batch
from jaxpd.studies import design
from jaxpd.studies.design import Design, DesignError
from jaxpd.studies.design_file import parse_design

MODEL = [n for n in TABLE if n != DUMMY]


# --------------------------------------------------------------------------- derived from the table


def test_the_names_lists_are_the_table():
    assert (
        batch.INPUT_NAMES
        == inputs.INPUT_NAMES
        == tuple(TABLE)
        == (
            "delta",
            "alpha",
            "beta",
            "d",
            "E",
            "nu",
            "s_max",
            "alpha_spread",
            "necrotic_fraction",
            "death_length",
            "dying_stiffness",
            "adhesion",
            DUMMY,
        )
    )
    assert design.MODEL_INPUTS == inputs.MODEL_INPUTS == tuple(MODEL)
    assert design.INPUTS == inputs.TABLE1_INPUTS == ("delta", "alpha", "beta")
    assert design.NAMES == batch.TABLE1_NAMES == (*design.INPUTS, DUMMY)
    assert design.D == 4


def test_ranges_defaults_and_symbols_are_the_table():
    assert design.ALLOWED == {n: (r.low, r.high, r.low_in, r.high_in, r.text) for n, r in TABLE.items() if n != DUMMY}
    assert design.DEFAULT_VALUES == {n: TABLE[n].default for n in MODEL}
    assert design.SYMBOLS == {n: r.symbol for n, r in TABLE.items()}
    assert design.PARAM_RANGES == {"delta": (1.01, 1.15), "alpha": (0.3, 1.0), "beta": (0.0, 1.0)}
    assert design.TABLE1.bounds == tuple(design.PARAM_RANGES[n] for n in design.INPUTS)
    assert design.TABLE1.problem()["bounds"][-1] == [TABLE[DUMMY].low, TABLE[DUMMY].high] == [0.0, 1.0]
    # every Table 1 range lies inside the range the model allows
    for n, (low, high) in design.PARAM_RANGES.items():
        assert TABLE[n].inside(low) and TABLE[n].inside(high), n


def test_the_job_pytrees_carry_the_rows_that_enter_them():
    entering = lambda where: tuple(r.name for r in inputs.rows_entering(where))  # noqa: E731
    assert entering("Params") == Params._fields
    assert entering("MaterialParams") == MaterialParams._fields
    assert entering("Noise.dying") == ("d",)
    assert [entering(f"Noise.{f}") for f in ("shrink", "necrotic", "rank", "stiffness", "adhesion")] == [
        ("alpha_spread",),
        ("necrotic_fraction",),
        ("death_length",),
        ("dying_stiffness",),
        ("adhesion",),
    ]
    assert {r.enters for r in TABLE.values()} <= set(inputs.ENTERS)
    assert Params() == tuple(TABLE[n].default for n in Params._fields)
    material = Material()
    assert [getattr(material, n) for n in MaterialParams._fields] == [TABLE[n].default for n in MaterialParams._fields]


def test_the_table_s_intervals():
    assert [TABLE[n].interval() for n in MODEL] == [
        "(1, inf)",
        "(0, 1]",
        "[0, inf)",
        "[0, 1]",
        "(0, inf)",
        "(-1, 0.5)",
        "(0, inf)",
        "[0, 1)",
        "[0, 1]",
        "[0, inf)",
        "(0, 100]",
        "[0, 1000]",
    ]
    assert [TABLE[n].rule() for n in ("delta", "alpha", "beta")] == ["be > 1", "lie in (0, 1]", "be >= 0"]


# --------------------------------------------------------------------------- refused outside the range


def _outside(r) -> list:
    """Values just outside a row's range (and its excluded ends)."""
    out = [] if r.low_in else [r.low]
    out += [np.nextafter(r.low, -np.inf)] if math.isfinite(r.low) else []
    out += ([] if r.high_in else [r.high]) if math.isfinite(r.high) else []
    out += [np.nextafter(r.high, np.inf)] if math.isfinite(r.high) else []
    return out


@pytest.mark.parametrize("name", MODEL)
def test_a_value_outside_its_range_is_refused_naming_input_and_range(name):
    r = TABLE[name]
    inputs.check_input(name, r.default)  # the default is allowed
    for bad in _outside(r):
        with pytest.raises(ParameterError, match="^" + re.escape(f"{name} must {r.rule()} ({r.text}")):
            inputs.check_input(name, bad)
        with pytest.raises(ParameterError, match=name):
            inputs.check_input(name, np.array([r.default, bad]))  # any entry of an array
        with pytest.raises(DesignError, match=f"fixed: {name} .* must lie in " + re.escape(r.interval())):
            Design(names=("alpha",) if name != "alpha" else ("beta",), bounds=((0.3, 0.9),), fixed={name: bad}.items())
    with pytest.raises(ParameterError, match=f"{name} must be a finite number"):
        inputs.check_input(name, np.nan)


@pytest.mark.parametrize(
    "params, message",
    [
        (Params(1.0, 0.5, 0.5), "delta must be > 1 (the horizon factor δ of Eq. 1; Table 1 uses 1.01–1.15), got 1.0"),
        (Params(1.08, 1.2, 0.5), "alpha must lie in (0, 1] (the shrinkage α of Eq. 7; Table 1 uses 0.3–1), got 1.2"),
        (Params(1.08, 0.5, -0.1), "beta must be >= 0 (the initial size spread β of Eq. 8; Table 1 uses 0–1), got -0.1"),
    ],
)
def test_params_refusals_name_the_row(params, message):
    with pytest.raises(ParameterError) as exc:
        validate_params(params)
    assert str(exc.value) == message


def test_material_refusals_name_the_row():
    with pytest.raises(ParameterError) as exc:
        validate_material(MaterialParams(E=np.array([1.0, 0.0])))
    assert str(exc.value) == "E must be > 0 (Young's modulus E of Table A.1, in kPa), got values in [0.0, 1.0]"
    with pytest.raises(ParameterError, match=r"nu must lie in \(-1, 0.5\)"):
        Material(nu=0.5).validate()
    validate_material(MaterialParams(nu=0.3))  # None fields are left alone


def test_a_changed_range_moves_every_check(monkeypatch):
    """The checks read the table when they run: narrowing alpha's row narrows all of them."""
    import dataclasses

    validate_params(Params(1.08, 0.95, 0.5))
    monkeypatch.setitem(TABLE, "alpha", dataclasses.replace(TABLE["alpha"], high=0.9))
    with pytest.raises(ParameterError, match=r"alpha must lie in \(0, 0.9\]"):
        validate_params(Params(1.08, 0.95, 0.5))
    with pytest.raises(DesignError, match=r"alpha .* must lie in \(0, 0.9\]"):
        Design(names=("alpha",), bounds=((0.3, 1.0),))
    with pytest.raises(ParameterError, match="alpha must lie"):
        batch.design_values(np.array([[0.95]]), ("alpha",), {})


# --------------------------------------------------------------------------- a toy input: one row


@pytest.fixture
def toy(monkeypatch):
    """A toy model input, one row added to the table and nothing else: allowed in (1, 3], default
    2, entering nothing (its physics not written yet)."""
    monkeypatch.setitem(TABLE, "toy", _row("toy", 2.0, "(1, 3]", "τ", "", "a toy input", None))
    return TABLE["toy"]


def test_without_the_row_the_toy_is_unknown():
    with pytest.raises(DesignError, match="unknown input 'toy'"):
        Design(names=("alpha", "toy"), bounds=((0.3, 1.0), (1.5, 2.5)))
    with pytest.raises(ParameterError, match="unknown input 'toy'"):
        batch.design_values(np.ones((2, 1)), ("toy",), {})


def test_the_design_takes_the_toy(toy):
    ours = Design(names=("alpha", "toy"), bounds=((0.3, 1.0), (1.5, 3.0)), fixed={"d": 0.4}.items())
    assert ours.columns == ("alpha", "toy", DUMMY)
    assert parse_design(ours.to_toml()) == ours
    assert "toy" in ours.to_toml().splitlines()[0]  # the inputs the file lists
    assert "# toy = 2.0" not in ours.to_toml()  # varied, so not among the defaults
    assert "# toy = 2.0" in design.TABLE1.to_toml()
    samples = ours.sample(4)
    assert np.all((samples[:, 1] >= 1.5) & (samples[:, 1] <= 3.0))
    assert Design(names=("alpha",), bounds=((0.3, 1.0),), fixed={"toy": 3.0}.items()).fixed_values() == {"toy": 3.0}
    for bad, key in (
        (dict(names=("toy",), bounds=((0.5, 2.0),)), r"bounds: toy \(a toy input\) must lie in \(1, 3\]"),
        (dict(names=("toy",), bounds=((1.5, 3.5),)), r"bounds: toy \(a toy input\) must lie in \(1, 3\]"),
        (dict(names=("alpha",), bounds=((0.3, 1.0),), fixed={"toy": 1.0}.items()), r"fixed: toy .* \(1, 3\]"),
    ):
        with pytest.raises(DesignError, match=key):
            Design(**bad)


def test_the_jobs_take_the_toy(toy):
    samples = np.array([[0.5, 1.5], [0.7, 3.0]])
    values = batch.design_values(samples, ("alpha", "toy"), {})
    np.testing.assert_array_equal(values["toy"], [1.5, 3.0])
    noises = noises_for_seeds([0, 1], 7, 0.5)
    with_toy = batch.design_jobs(samples, noises, names=("alpha", "toy"))
    without = batch.design_jobs(samples[:, :1], noises, names=("alpha",))
    for a, b in zip(with_toy.params + with_toy.material, without.params + without.material):
        np.testing.assert_array_equal(a, b)  # a row that enters nothing changes no job
    fixed = batch.design_jobs(samples[:, :1], noises, names=("alpha",), fixed={"toy": 2.5})
    np.testing.assert_array_equal(fixed.params.alpha, without.params.alpha)
    for bad, where in ((np.array([[0.5, 1.0]]), {}), (np.array([[0.5]]), {"toy": 3.5})):
        names = ("alpha", "toy") if bad.shape[1] == 2 else ("alpha",)
        with pytest.raises(ParameterError, match=r"toy must lie in \(1, 3\] \(a toy input\)"):
            batch.design_jobs(bad, noises, names=names, fixed=where)


def test_the_checks_take_the_toy(toy):
    inputs.check_input("toy", np.array([1.5, 3.0]))
    with pytest.raises(ParameterError, match=r"^toy must lie in \(1, 3\] \(a toy input\), got 1.0$"):
        inputs.check_input("toy", 1.0)
    assert "toy" in inputs.model_inputs() and "toy" in inputs.allowed() and inputs.defaults()["toy"] == 2.0


# --------------------------------------------------------------------------- the docs' table


DOCS_PAGE = Path(__file__).resolve().parents[1] / "docs" / "own_study.md"


def _docs_table() -> str:
    """The table of inputs of the docs page, between its two markers."""
    text = DOCS_PAGE.read_text()
    begin = text.index("\n", text.index("<!-- the table of inputs:")) + 1
    return text[begin : text.index("<!-- end of the table of inputs -->")].strip() + "\n"


def test_the_docs_table_is_the_rendered_table():
    assert _docs_table() == inputs.markdown_table(), (
        f"the table of inputs in {DOCS_PAGE.name} differs from the input table; paste the output of "
        'python -c "from jaxpd.model.inputs import markdown_table; print(markdown_table())" between its markers'
    )


def test_the_rendered_table_has_one_line_per_input():
    lines = inputs.markdown_table().splitlines()
    assert lines[0] == "| input | what | default | allowed | enters |"
    assert [line.split(" | ")[0] for line in lines[2:]] == [f"| `{n}`" for n in MODEL]
    assert "| `nu` | the Poisson ratio ν of Table A.1 | 0.45 | (−1, 0.5) | `MaterialParams.nu` |" in lines
    assert "| `E` | Young's modulus E of Table A.1 | 1 kPa | (0, ∞) | `MaterialParams.E` |" in lines
    assert "| `d` | the fraction of dying cells | 0.5 | [0, 1] | `Noise.dying` |" in lines


def test_the_docs_table_takes_the_toy(toy):
    assert inputs.markdown_table().splitlines()[-1] == "| `toy` | a toy input | 2 | (1, 3] | nothing |"
