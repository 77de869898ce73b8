"""The warnings of every Sobol analysis (jaxpd.studies.index_warnings): impossible indices,
first-order above total, outlying simulations and the command that reruns each."""

import shlex

import numpy as np

from jaxpd import MaterialParams, Params, Settings, draw_noise, simulate
from jaxpd.cli import main
from jaxpd.model.inputs import defaults
from jaxpd.studies import index_warnings as iw
from jaxpd.studies.design import TABLE1, Design

NAMES = ("delta", "alpha", "beta", "dummy")


def indices(S1, ST, S1_conf=0.05, ST_conf=0.05) -> dict:
    """One method's indices in the analyses' layout, the same half-width for every input."""
    return {
        "S1": dict(zip(NAMES, S1)),
        "ST": dict(zip(NAMES, ST)),
        "S1_conf": dict.fromkeys(NAMES, S1_conf),
        "ST_conf": dict.fromkeys(NAMES, ST_conf),
    }


def test_the_issue_indices_are_named_and_sound_ones_pass():
    # T_α = 115.87 ± 177, S_α = −5.02, S_β = 1.40 above T_β = 0.95: each impossible
    bad = indices((0.03, -5.02, 1.40, 0.0), (0.08, 115.87, 0.95, 0.0), ST_conf=0.1)
    ranges = iw.range_warnings(bad, "method2", "anisotropy")
    assert {w["index"] for w in ranges} == {"S1.alpha", "ST.alpha", "S1.beta"}
    assert any("T_α = 115.87" in w["message"] and "[-0.1, 1.1]" in w["message"] for w in ranges)
    order = iw.order_warnings(bad, "method2", "anisotropy")
    assert [w["index"] for w in order] == ["beta"] and "S_β = 1.40" in order[0]["message"]
    # inside [-0.1, 1.1], and S above T only within the intervals: no warning
    sound = indices((0.03, 0.67, 0.30, -0.05), (0.31, 0.90, 0.24, 0.0), S1_conf=0.05, ST_conf=0.02)
    assert iw.range_warnings(sound, "method2", "g") == iw.order_warnings(sound, "method2", "g") == []
    hint = iw.hint(ranges)
    assert iw.MORE in hint and "--N" in hint and "--R" in hint and iw.hint([]) is None
    assert iw.with_hint(ranges)[-1] == {"kind": "hint", "message": hint}


def test_outliers_by_the_robust_rule():
    rng = np.random.default_rng(0)
    y = rng.uniform(-0.35, 0.0, (4, 60))
    y[2, 17], y[0, 3], y[1, 5] = -0.7616, 0.9, np.nan  # two far values, one failed simulation
    cells, median, mad = iw.outliers(y)
    assert [tuple(c) for c in cells] == [(0, 3), (2, 17)]  # the farthest first; NaN ignored
    assert np.isclose(median, np.nanmedian(y)) and mad > 0
    assert len(iw.outliers(y, limit=50.0)[0]) == 0
    # the same data but the planted values: nothing beyond 5 robust standard deviations
    y[2, 17], y[0, 3] = -0.2, -0.1
    assert len(iw.outliers(y)[0]) == 0
    assert len(iw.outliers(np.zeros((2, 8)))[0]) == 0  # no spread: no outliers


def test_an_outlier_warning_names_sample_seed_and_rerun_command():
    y = np.full((2, 12), -0.2) + np.linspace(0, 0.01, 24).reshape(2, 12)
    y[1, 7] = -0.9
    samples = TABLE1.sample(2)
    point = lambda c: iw.point_values(TABLE1, samples[c], 0.5)  # noqa: E731
    found = iw.outlier_warnings(y, "g", np.array([5, 9]), point, Settings(rings=2))
    assert len(found) == 1 and (found[0]["sample"], found[0]["seed"]) == (7, 9)
    words = shlex.split(found[0]["command"])
    assert words[:2] == ["jaxpd", "simulate"] and words[words.index("--seed") + 1] == "9"
    for name, value in zip(NAMES[:3], samples[7]):
        assert float(words[words.index(iw.input_flag(name)) + 1]) == value  # round-trips exactly
    for flag in ("--d", "--E", "--nu", "--s-max", "--rings"):
        assert flag in words
    assert "rerun it: jaxpd simulate" in found[0]["message"]


def test_point_values_hold_every_input_of_the_design():
    design = Design(names=("alpha", "s_max"), bounds=((0.3, 1.0), (1.05, 1.2)), fixed={"nu": 0.3, "d": 0.4})
    values = iw.point_values(design, [0.6, 1.1, 0.25], d=0.5)
    given = {"delta": 1.08, "alpha": 0.6, "beta": 0.5, "d": 0.4, "E": 1.0, "nu": 0.3, "s_max": 1.1}
    assert values == defaults() | given  # every other input (the mechanisms) at its default
    assert set(values) == set(defaults())


def test_the_rerun_command_runs_the_material_it_names(tmp_path):
    """Every design input is a flag of jaxpd simulate: the command of a point with its own ν and
    s_max gives the g of that point."""
    values = defaults() | {"delta": 1.05, "alpha": 0.6, "beta": 0.3, "d": 0.5, "E": 2.0, "nu": 0.3, "s_max": 1.1}
    command = iw.rerun_command(values, 2, Settings(rings=1), str(tmp_path))
    assert main(shlex.split(command)[1:]) in (0, 3)
    import json

    record = json.loads((tmp_path / "result.json").read_text())
    material = MaterialParams(E=2.0, nu=0.3, s_max=1.1)
    direct = simulate(Params(1.05, 0.6, 0.3), draw_noise(2, 7, 0.5), Settings(rings=1), material=material)
    assert record["params"]["nu"] == 0.3 and record["params"]["s_max"] == 1.1
    assert record["g"] == (float(direct.g) if np.isfinite(direct.g) else None)
    assert record["dr_iterations"] == int(direct.dr_iterations)


def test_the_adaptive_study_reports_the_same_warnings():
    """An adaptive step's indices and half-widths (its own layout) go through the same rules."""
    from jaxpd.studies.adaptive import _warnings

    bad = indices((0.03, -5.02, 0.02, 0.0), (0.08, 0.9, 0.2, 0.0))
    per = {"indices": {m: {k: bad[k] for k in ("S1", "ST")} for m in ("method1", "method2")}}
    per["half_widths"] = {m: {k: bad[k + "_conf"] for k in ("S1", "ST")} for m in ("method1", "method2")}
    step = {"outputs": {"g": per, "E_only": {"constant": 1.0, "spread": 0.0}}}
    y = np.linspace(-0.3, 0.0, 24).reshape(2, 12)
    found = _warnings(step, {"g": y, "E_only": np.ones((2, 12))}, TABLE1.sample(2), TABLE1, 0.5, Settings(rings=2))
    assert [(w["kind"], w.get("method")) for w in found] == [
        ("index_range", "method1"),
        ("index_range", "method2"),
        ("hint", None),
    ]
    assert "--budget" in found[-1]["message"]  # what the adaptive study runs more of
