"""The adaptive Sobol study of the user's own design: its rows per base point and names, every
output analysed and targeted (the worst over them decides), blocks that resume, a constant
output reported and not targeted, the command line with --design, and the default design file
giving Table 1's study."""

import json

import numpy as np
import pytest
from test_adaptive_sobol import _counting  # the study's run_jobs calls, counted

from jaxpd import ParameterError, Settings
from jaxpd.cli import main
from jaxpd.studies import adaptive as ad
from jaxpd.studies import adaptive_rule as rule
from jaxpd.studies import runner as study_module
from jaxpd.studies.design import TABLE1, Design
from jaxpd.studies.design_file import parse_design
from jaxpd.studies.runner import RunOptions

TINY = Settings(rings=1)  # 7 cells
QUIET = RunOptions(progress=False)
OWN = Design(names=("alpha", "d"), bounds=((0.3, 1.0), (0.2, 0.5)), outputs=("g", "anisotropy"))
TIMING = ("compute_seconds", "wall_seconds")


def _untimed(record: dict) -> str:
    """The record as JSON text (NaN equal to NaN), timing and the simulations computed by this
    call left out."""
    steps = [{k: v for k, v in s.items() if k not in TIMING + ("new_simulations",)} for s in record["steps"]]
    return json.dumps({k: v for k, v in record.items() if k not in TIMING} | {"steps": steps}, sort_keys=True)


def test_costs_and_checks_count_the_designs_columns():
    assert OWN.D == 3 and rule.design_cost(4, 2, OWN.D) == 40 and rule.design_cost(4, 2) == 48
    with pytest.raises(ParameterError, match=r"budget 39 is smaller than the starting design N = 4 × R = 2 \(40 "):
        ad.check_settings(0.1, 39, 4, 2, design=OWN)
    assert ad.check_settings(0.1, 40, 4, 2, design=OWN)[1] == 40


def test_rule_takes_the_worst_output():
    """Two outputs' terms: the prediction, the choice and the plan follow the worse one."""

    def terms(a, b, s2):
        return {
            k: {
                "a": {"alpha": a, "dummy": 0.0},
                "b": {"alpha": b, "dummy": 0.0},
                "s2": {"alpha": s2, "dummy": 0.0},
                "u": {},
                "m": {},
            }
            for k in ("S1", "ST")
        }

    design_bound, seed_bound = terms(4.0, 0.0, 0.0), terms(0.0, 0.0, 0.5)
    assert set(rule.predict(design_bound, 8, 2)["method1"]["S1"]) == {"alpha", "dummy"}
    assert rule.choose(design_bound, 8, 2, 0.1) == "N" and rule.choose(seed_bound, 8, 2, 0.1) == "R"
    both = {"g": design_bound, "J": seed_bound}
    path = rule.plan(both, 8, 2, 0.1, D=2)
    assert path[-1]["worst_ratio"] <= 1 and path[-1]["N"] > 8 and path[-1]["R"] > 2
    assert path[0]["simulations"] == 4 * 8 * 2
    for p in path:
        assert p["worst_ratio"] == max(
            rule.plan(t, p["N"], p["R"], 0.1, budget=0, D=2)[0]["worst_ratio"] for t in both.values()
        )


def test_own_design_runs_to_a_loose_target_and_resumes(tmp_path, monkeypatch):
    counted = _counting(monkeypatch)
    kwargs = dict(
        settings=TINY, out=tmp_path, start=(4, 2), targets=("method1.S1",), options=QUIET, log=None, design=OWN
    )
    study = ad.run_adaptive_study(0.5, 400, **kwargs)
    rec = study.record
    assert rec["reason"] == "target" and study.reached, [s["worst_ratio"] for s in rec["steps"]]
    assert rec["design"] == OWN.record() and rec["d"] == "varied"
    assert sum(counted) == rec["simulations"] == 5 * rec["N"] * rec["R"]  # D + 2 = 5 rows per base point
    for step in rec["steps"]:
        assert set(step["outputs"]) == {"g", "anisotropy"}
        assert step["indices"] == step["outputs"]["g"]["indices"]  # the first output at the top
        assert set(step["half_widths"]["method1"]["S1"]) == set(OWN.columns)
        worst = max(step["outputs"].values(), key=lambda e: e["worst_ratio"])
        assert step["worst_ratio"] == worst["worst_ratio"] and step["worst_index"] == worst["worst_index"]
        assert step["worst_index"].split(".")[0] in ("g", "anisotropy")
    assert set(study.outputs) == {"g", "anisotropy"} and study.outputs["g"].shape == study.g.shape
    np.testing.assert_array_equal(study.outputs["g"], study.g)
    assert json.loads((tmp_path / "adaptive.json").read_text())["reason"] == "target"
    assert (tmp_path / "adaptive.png").stat().st_size
    blocks = sorted(p.name for p in (tmp_path / "blocks").iterdir())
    assert json.loads((tmp_path / "blocks" / blocks[0] / "study.json").read_text())["design"] == OWN.record()

    saved = json.loads((tmp_path / "adaptive.json").read_text())
    counted.clear()
    again = ad.run_adaptive_study(0.5, 400, **kwargs)
    assert counted == [] and all(s["new_simulations"] == 0 for s in again.record["steps"])
    assert _untimed(json.loads((tmp_path / "adaptive.json").read_text())) == _untimed(saved)
    for o in OWN.outputs:
        np.testing.assert_array_equal(again.outputs[o], study.outputs[o])

    other = Design(names=("alpha", "d"), bounds=((0.3, 1.0), (0.2, 0.45)), outputs=OWN.outputs)
    with pytest.raises(study_module.StudyError, match="holds a study with different arguments"):
        ad.run_adaptive_study(0.5, 400, **(kwargs | {"design": other}))  # blocks of another design are never mixed in
    assert counted == []


def test_a_constant_output_is_reported_and_not_targeted(tmp_path):
    """With d fixed the surviving fraction is the same in every simulation: reported as constant,
    and the target (and the rule) covers g alone."""
    design = Design(
        names=("alpha", "beta"), bounds=((0.3, 1.0), (0.0, 1.0)), outputs=("survivors", "g"), fixed=(("d", 3 / 7),)
    )
    study = ad.run_adaptive_study(
        1.0, 40, settings=TINY, out=tmp_path, start=(2, 2), options=QUIET, log=None, design=design
    )
    step = study.record["steps"][-1]
    survivors = step["outputs"]["survivors"]
    assert survivors["constant"] == pytest.approx(4 / 7) and survivors["spread"] == 0.0
    assert step["indices"] is None and step["half_widths"] is None  # the first output has no indices
    assert step["worst_index"].startswith("g.") and step["worst_ratio"] == step["outputs"]["g"]["worst_ratio"]
    assert study.record["d"] == 3 / 7
    assert study.record["predicted"]["simulations"] >= study.record["simulations"]


def test_cli_runs_a_design_and_prints_every_output(tmp_path, capsys):
    f = tmp_path / "design.toml"
    f.write_text('names = ["alpha", "beta"]\nbounds = [[0.3, 1.0], [0.0, 1.0]]\noutputs = ["g", "survivors"]\n')
    out = tmp_path / "study"
    argv = [
        "sobol",
        "--design",
        str(f),
        "--rings",
        "1",
        "--N",
        "2",
        "--R",
        "2",
        "--target-ci",
        "0.9",
        "--budget",
        "40",
        "--out",
        str(out),
    ]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "adaptive Sobol study over alpha, beta (g, survivors)" in text
    assert "output g:" in text and "S_α" in text and "T_β" in text and "paper M1" not in text
    assert "output survivors:" in text and "does not vary over the design" in text
    saved = json.loads((out / "adaptive.json").read_text())
    assert saved["design"]["names"] == ["alpha", "beta"] and saved["steps"][0]["C"] == 2 * 5
    assert main(argv[:-4] + ["--budget", "19", "--out", str(tmp_path / "x")]) == 2
    assert "--budget 19 is smaller than the starting design N = 2 × R = 2 (20 simulations)" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_default_design_file_is_table1s_study(tmp_path, monkeypatch):
    """The default design read back from its file runs Table 1's study: its blocks are those on
    disk (nothing computed) and the record is the same, timing aside."""
    kwargs = dict(settings=TINY, out=tmp_path, start=(2, 2), options=QUIET, log=None)
    plain = ad.run_adaptive_study(1e-3, 24, **kwargs)
    saved = json.loads((tmp_path / "adaptive.json").read_text())
    counted = _counting(monkeypatch)
    ad.run_adaptive_study(1e-3, 24, **kwargs, design=parse_design(TABLE1.to_toml()))
    assert counted == [] and _untimed(json.loads((tmp_path / "adaptive.json").read_text())) == _untimed(saved)
    assert plain.record["design"] == TABLE1.record() and list(plain.record["steps"][0]["outputs"]) == ["g"]
