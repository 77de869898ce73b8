"""The command line as a newcomer uses it."""

import json
import subprocess
import sys

import numpy as np
import pytest

from jaxpd import draw_noise, save_scene
from jaxpd.cli import main
from jaxpd.model.packing import hex_lattice
from jaxpd.studies import sobol_study


def test_simulate_writes_result_and_picture(tmp_path, capsys):
    assert main(["simulate", "--rings", "2", "--seed", "3", "--out", str(tmp_path)]) == 0
    record = json.loads((tmp_path / "result.json").read_text())
    for key in ("g", "status", "params", "n_cells", "load_steps", "dr_iterations", "residual"):
        assert key in record
    assert record["status"] == "converged" and record["n_cells"] == 19
    assert set(record["params"]) >= {"delta", "alpha", "beta", "d"}
    assert (tmp_path / "population.png").stat().st_size > 10_000
    assert f"{record['g']:.6f}" in capsys.readouterr().out


def test_scene_file_reproduces_the_seeded_run(tmp_path):
    main(["simulate", "--rings", "2", "--seed", "3", "--out", str(tmp_path / "a")])
    save_scene(tmp_path / "scene.npz", hex_lattice(2), draw_noise(3, 19, 0.5))
    main(["simulate", "--scene", str(tmp_path / "scene.npz"), "--out", str(tmp_path / "b")])
    a, b = (json.loads((tmp_path / x / "result.json").read_text()) for x in "ab")
    assert a["g"] == b["g"] and a["dr_iterations"] == b["dr_iterations"]


def test_undefined_g_is_null_with_a_status(tmp_path):
    assert main(["simulate", "--rings", "2", "--d", "1", "--out", str(tmp_path)]) == 3
    record = json.loads((tmp_path / "result.json").read_text())
    assert record["g"] is None and record["status"] == "too_few_survivors"


def test_three_nearly_collinear_survivors_have_no_g(tmp_path):
    # 7 cells, 3 survivors nearly on a line: F is exactly determined but means nothing
    assert main(["simulate", "--rings", "1", "--seed", "2", "--d", "0.5", "--out", str(tmp_path)]) == 3
    record = json.loads((tmp_path / "result.json").read_text())
    assert record["g"] is None and record["status"] == "degenerate_reference"


def test_bad_input_exits_nonzero_without_traceback(tmp_path):
    bad = tmp_path / "bad.npz"
    np.savez(bad, positions=np.zeros((2, 2)))
    for args, word in (
        (["--delta", "1.0"], "delta"),
        (["--d", "2"], "d (fraction"),
        (["--scene", str(bad)], "omega"),
        (["--tol", "0"], "tol"),
    ):
        proc = subprocess.run(
            [sys.executable, "-m", "jaxpd.cli", "simulate", "--rings", "1", *args, "--out", str(tmp_path)],
            capture_output=True,
            text=True,
        )
        assert proc.returncode == 2, proc.stderr
        assert word in proc.stderr and "Traceback" not in proc.stderr


def test_sobol_writes_indices_g_and_convergence(tmp_path, capsys, monkeypatch):
    out = tmp_path / "sobol"
    assert main(["sobol", "--N", "4", "--R", "2", "--rings", "1", "--out", str(out)]) == 0
    record = json.loads((out / "indices.json").read_text())
    for method in ("method1", "method2"):
        for key in ("S1", "S1_conf", "ST", "ST_conf"):
            assert set(record[method][key]) == {"delta", "alpha", "beta", "dummy"}
    assert isinstance(record["n_failed"], int)
    with np.load(out / "g.npz") as f:
        assert f["g"].shape == (2, 24) and f["samples"].shape == (24, 4)
    assert (out / "convergence.png").exists()
    with np.load(out / "g.npz") as f:  # NaN exactly where the status says the simulation failed
        np.testing.assert_array_equal(np.isnan(f["g"]), f["status"] != 0)
        assert record["n_failed"] == int(np.sum(f["status"] != 0))
    # rerunning resumes from the checkpoints: no chunk is recomputed (none rewritten), same numbers
    chunks = sorted((out / "study" / "chunks").glob("chunk_*.npz"))
    assert len(chunks) == 1
    stamps = [(c.stat().st_ino, c.stat().st_mtime_ns) for c in chunks]
    capsys.readouterr()
    # the rerun, with a convergence figure that cannot be drawn and a warning: both said, neither hidden
    warning = {"kind": "outlier", "message": "g = -0.76 at sample 3, seed 1 ...; rerun it: jaxpd simulate"}
    monkeypatch.setattr(sobol_study, "study_warnings", lambda *a: [warning, {"kind": "hint", "message": "look"}])
    monkeypatch.setattr(sobol_study, "convergence", lambda *a, **k: (_ for _ in ()).throw(ValueError("too few")))
    assert main(["sobol", "--N", "4", "--R", "2", "--rings", "1", "--out", str(out)]) == 0
    assert [(c.stat().st_ino, c.stat().st_mtime_ns) for c in chunks] == stamps
    rerun = json.loads((out / "indices.json").read_text())
    assert rerun["method2"] == record["method2"] and rerun["warnings"][0] == warning
    printed = capsys.readouterr().out.splitlines()
    assert f"warning: {warning['message']}" in printed and "hint: look" in printed
    assert f"skipped {out / 'convergence.png'}: too few" in printed
    assert printed[-1] == f"wrote {out / 'g.npz'}, {out / 'indices.json'}"  # the figure is not claimed


def test_calibrate_writes_fit_and_refuses_unreachable_observations(tmp_path, capsys):
    out = tmp_path / "fit"
    args = ["calibrate", "--d", "0.6", "--seeds", "4", "--grid", "6", "--rings", "2", "--out", str(out)]
    assert main([*args[:1], "--observed-g", "-0.15", *args[1:]]) == 0
    record = json.loads((out / "fit.json").read_text())
    for key in ("alpha", "alpha_std", "steps", "loss", "method"):
        assert key in record
    assert 0.3 <= record["alpha"] <= 1.0 and record["steps"] <= 50
    assert (out / "fit.png").stat().st_size > 10_000
    assert record["converged"] is True
    assert main([*args[:1], "--observed-g", "0.4", *args[1:]]) == 2
    assert "outside the range the model reaches" in capsys.readouterr().err


def test_calibrate_with_a_poor_surrogate_says_so_and_exits_3(tmp_path, capsys):
    """7 cells and 4 seeds: the seed means are too rough for the surrogate (held-out RMSE of the
    order of the whole range), so no observation is calibrated, reachable-looking or not."""
    out = tmp_path / "fit"
    for g in ("-0.9", "-0.2"):
        assert (
            main(["calibrate", "--rings", "1", "--seeds", "4", "--grid", "6", f"--observed-g={g}", "--out", str(out)])
            == 3
        )
        err = capsys.readouterr().err
        assert "too poor to calibrate with" in err and "Traceback" not in err
    assert not (out / "fit.json").exists()


@pytest.mark.parametrize("command", [[], ["simulate"], ["sobol"], ["sweep"], ["animate"], ["calibrate"]])
def test_help_speaks_to_users(command, capsys):
    with pytest.raises(SystemExit) as exit_:
        main([*command, "--help"])
    assert exit_.value.code == 0
    text = capsys.readouterr().out
    assert text.startswith("usage: jaxpd")
    for markup in (":func:", ":mod:", ":class:", ":data:", "``", "jaxpd.studies", "jaxpd.solve", "benchmarks/"):
        assert markup not in text, markup


def test_simulate_has_a_flag_for_every_design_input_with_its_range_and_default(capsys):
    from jaxpd.model.inputs import model_inputs, row

    with pytest.raises(SystemExit):
        main(["simulate", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    for name in model_inputs():
        r = row(name)
        assert f"--{name.replace('_', '-')} " in text, name
        assert f"must {r.rule()} (default {r.default:g})" in text, name
    assert "seed of the noise ω(r) and of the dying cells (default 0)" in text


def test_every_command_has_one_lattice_size(capsys):
    defaults = []
    for command in ("simulate", "sobol", "sweep", "animate", "calibrate"):
        with pytest.raises(SystemExit):
            main([command, "--help"])
        text = " ".join(capsys.readouterr().out.split())
        defaults.append(text.split("hexagonal rings of the lattice (default ")[1].split(")")[0])
    assert set(defaults) == {"5: 91 cells"}, defaults


def test_the_paper_columns_are_for_g_under_table_1_only():
    from jaxpd.cli.sobol import _paper
    from jaxpd.studies.design import TABLE1, Design

    assert _paper(TABLE1, "g") and _paper(TABLE1.with_outputs(("g", "J")), "g")
    assert not _paper(TABLE1.with_outputs(("g", "anisotropy")), "anisotropy")
    assert not _paper(Design(names=("alpha", "nu"), bounds=((0.3, 1.0), (0.2, 0.45))), "g")
