"""Every refusal of the command line is one line naming the argument or the file, exit 2, before
any work (nothing written); 3 where the work ran but the result is undefined."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from jaxpd.checks import ParameterError
from jaxpd.cli import main
from jaxpd.model.packing import hex_lattice

OMEGA, DYING = np.full(7, 0.5), np.arange(7) < 3


def _scene(path, positions=None, omega=OMEGA, dying=DYING):
    np.savez(path, positions=hex_lattice(1) if positions is None else positions, omega=omega, dying=dying)
    return str(path)


def _refused(capsys, argv, *words, code=2):
    capsys.readouterr()  # what earlier runs printed
    assert main(argv) == code
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith(f"jaxpd {argv[0]}: error: "), err
    for word in words:
        assert word in lines[0], (word, lines[0])
    assert "Traceback" not in err
    return lines[0]


@pytest.fixture
def files(tmp_path):
    (tmp_path / "a_file").write_text("x")
    (tmp_path / "empty.csv").write_text("d,g\n")
    (tmp_path / "blank.csv").write_text("")
    (tmp_path / "text.csv").write_text("d,g\n0.5,abc\n")
    return tmp_path


CASES = [
    # simulate
    (["simulate", "--rings", "1000000"], ("--rings 1000000", "GiB")),
    (["simulate", "--rings", "1", "--out", "{t}/a_file"], ("--out", "is a file")),
    (["simulate", "--rings", "1", "--out", "{t}/a_file/below"], ("--out", "cannot be written")),
    (["simulate", "--rings", "1", "--seed", "-1"], ("seed",)),
    (["simulate", "--rings", "1", "--max-iterations", "0"], ("max_iterations",)),
    # sobol
    (["sobol", "--N", "3", "--rings", "1"], ("N must be a positive power of two",)),
    (["sobol", "--N", "2", "--R", "0", "--rings", "1"], ("--R",)),
    (["sobol", "--N", "2", "--R", "2", "--rings", "1", "--sample-seed", "-1"], ("--sample-seed",)),
    (["sobol", "--N", "2", "--R", "2", "--rings", "1", "--chunk-size", "0"], ("--chunk-size",)),
    (["sobol", "--N", "2", "--R", "2", "--rings", "1", "--workers", "0"], ("--workers",)),
    (["sobol", "--N", "2", "--R", "2", "--rings", "1", "--d", "1.5"], ("d (fraction",)),
    (["sobol", "--N", "2", "--R", "2", "--rings", "1", "--out", "{t}/a_file"], ("--out", "is a file")),
    # sweep
    (["sweep", "--rings", "1", "--ds", "0.5,1.5"], ("--ds", "1.5")),
    (["sweep", "--rings", "1", "--alphas", "0.3,x"], ("--alphas",)),
    (["sweep", "--rings", "1", "--deltas", "0.9"], ("--deltas", "delta", "(1, inf)", "0.9")),
    (["sweep", "--rings", "1", "--seeds", "0"], ("--seeds",)),
    (["sweep", "--rings", "1", "--holdout", "1"], ("--holdout",)),
    (["sweep", "--rings", "1", "--figures", "{t}/a_file"], ("--figures", "is a file")),
    (["sweep", "--rings", "1", "--cache", "{t}/a_file"], ("--cache", "is a file")),
    # animate
    (["animate", "--rings", "1", "--still", "99"], ("--still", "99")),
    (["animate", "--rings", "1", "--frames", "1"], ("--frames",)),
    (["animate", "--rings", "1", "--fps", "0"], ("--fps",)),
    (["animate", "--rings", "1", "--alpha", "0"], ("alpha",)),
    (["animate", "--rings", "1", "--figures", "{t}/a_file"], ("--figures", "is a file")),
    # calibrate
    (["calibrate", "--rings", "1", "--observed-g", "-0.2", "--grid", "-1"], ("--grid", "-1")),
    (["calibrate", "--rings", "1", "--observed-g", "-0.2", "--grid", "5"], ("--grid", ">= 6")),
    (["calibrate", "--rings", "1", "--observed-g", "-0.2", "--steps", "0"], ("--steps",)),
    (["calibrate", "--rings", "1", "--observed-g", "-0.2", "--seeds", "1"], ("--seeds",)),
    (["calibrate", "--rings", "1", "--observed-g", "-1.5"], ("observed g",)),
    (["calibrate", "--rings", "1", "--observed-g", "-0.2", "-0.1", "--d", "0.3", "0.5", "0.7"], ("pair up",)),
    (["calibrate", "--rings", "1"], ("--observed-g",)),
    (["calibrate", "--rings", "1", "--csv", "{t}/empty.csv"], ("--csv", "no observations")),
    (["calibrate", "--rings", "1", "--csv", "{t}/blank.csv"], ("--csv", "header line")),
    (["calibrate", "--rings", "1", "--csv", "{t}/text.csv"], ("--csv", "number")),
    (["calibrate", "--rings", "1", "--csv", "{t}/missing.csv"], ("--csv", "not a readable file")),
    (["calibrate", "--rings", "1", "--observed-g", "-0.2", "--out", "{t}/a_file"], ("--out", "is a file")),
]


@pytest.mark.parametrize("argv,words", CASES, ids=[" ".join(c[0][:1] + c[0][3:]) for c in CASES])
def test_bad_input_is_refused_before_any_work(files, capsys, argv, words):
    out = files / "out"
    argv = [a.replace("{t}", str(files)) for a in argv]
    if "--out" not in argv:
        argv += ["--out", str(out)]
    _refused(capsys, argv, *words)
    assert not out.exists()  # nothing computed, nothing written


def test_scene_files_are_checked(tmp_path, capsys):
    p = hex_lattice(1)
    cases = {
        "strings": (dict(positions=p.astype(str)), "positions must hold real numbers"),
        "complex": (dict(positions=p + 1j), "positions must hold real numbers"),
        "omega2d": (dict(omega=np.stack([OMEGA, OMEGA])), "omega must have shape (7,)"),
        "dying_short": (dict(dying=DYING[:5]), "dying must have shape (7,)"),
        "omega_range": (dict(omega=OMEGA + 1), "omega"),
        "nan": (dict(positions=np.where(p == p.max(), np.nan, p)), "finite"),
        "nan_named": (dict(positions=np.where(p == p.max(), np.nan, p)), "got NaN at (cell, coordinate)"),
        "omega_nan": (dict(omega=np.where(np.arange(7) == 4, np.nan, OMEGA)), "got NaN at cell 4"),
        "coincident": (dict(positions=np.vstack([p[:6], p[2:3]])), "cells 2 and 6 coincide"),
        "overlapping": (dict(positions=np.vstack([p[:6], p[2:3] + [3.0, 0.0]])), "cells 2 and 6 overlap"),
        "crowded": (
            dict(  # 300,000 cells 10 μm apart (none overlap), with more slots per cell than memory holds
                positions=(10.0 * np.mgrid[0:600, 0:500].reshape(2, -1).T).astype(np.float32),
                omega=np.zeros(300_000, np.float16),
                dying=np.zeros(300_000, bool),
            ),
            "GiB",
        ),
    }
    for name, (arrays, word) in cases.items():
        path = _scene(tmp_path / f"{name}.npz", **arrays)
        slots = ["--capacity", "100000"] if name == "crowded" else []
        line = _refused(capsys, ["simulate", "--scene", path, *slots, "--out", str(tmp_path / "out")], path, word)
        assert "lacks" not in line
    pickled = tmp_path / "pickled.npz"
    np.savez(pickled, positions=np.array([object()] * 7, dtype=object), omega=OMEGA, dying=DYING)
    _refused(capsys, ["simulate", "--scene", str(pickled), "--out", str(tmp_path / "out")], "pickled")
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    _refused(
        capsys,
        ["simulate", "--scene", str(tmp_path / "junk.npz"), "--out", str(tmp_path / "out")],
        "not a readable .npz",
    )
    assert not (tmp_path / "out").exists()


SOBOL = ["sobol", "--N", "4", "--R", "2", "--rings", "1", "--chunk-size", "8"]


def test_damaged_checkpoints_are_refused_then_repaired(tmp_path, capsys):
    out = tmp_path / "s"
    assert main([*SOBOL, "--out", str(out)]) == 0
    with np.load(out / "g.npz") as f:
        first = {k: f[k] for k in ("g", "status")}
    chunk = out / "study" / "chunks" / "chunk_00003.npz"
    untouched = out / "study" / "chunks" / "chunk_00001.npz"
    stamp = untouched.stat().st_mtime_ns
    os.truncate(chunk, 1000)
    _refused(capsys, [*SOBOL, "--out", str(out)], str(chunk), "damaged", "--repair")
    assert main([*SOBOL, "--out", str(out), "--repair"]) == 0
    with np.load(out / "g.npz") as f:
        for k, v in first.items():
            np.testing.assert_array_equal(f[k], v)
    assert untouched.stat().st_mtime_ns == stamp  # only the damaged chunk was recomputed
    # a garbled manifest: remove that file only (or --repair), never the whole folder
    (out / "study" / "study.json").write_text("{not json")
    line = _refused(capsys, [*SOBOL, "--out", str(out)], "study.json", "delete that file only")
    assert "delete the folder" not in line
    assert main([*SOBOL, "--out", str(out), "--repair"]) == 0
    json.loads((out / "study" / "study.json").read_text())
    assert untouched.stat().st_mtime_ns == stamp
    # another layout, another chunk size or other arguments never mix into this folder
    _refused(capsys, [*SOBOL, "--out", str(out), "--layout", "queue"], "layout", "cores", "queue(")
    _refused(capsys, [*SOBOL[:-1], "16", "--out", str(out)], "--chunk-size 16", "chunk size 8")
    _refused(capsys, [*SOBOL[:4], "3", *SOBOL[5:], "--out", str(out)], "different arguments")
    # a checkpoint of another study copied in is refused even with --repair
    other = tmp_path / "other"
    assert main([*SOBOL[:4], "3", *SOBOL[5:], "--out", str(other)]) == 0
    (other / "study" / "chunks" / "chunk_00000.npz").replace(out / "study" / "chunks" / "chunk_00000.npz")
    _refused(capsys, [*SOBOL, "--out", str(out), "--repair"], "chunk_00000", "belongs to a study with different")


def test_all_failed_study_writes_statuses_and_exits_3(tmp_path, capsys):
    out = tmp_path / "s"
    assert main(["sobol", "--N", "2", "--R", "2", "--rings", "1", "--max-iterations", "3", "--out", str(out)]) == 3
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err and "Sobol indices are undefined" in captured.err
    assert "24 of 24 simulations did not converge (max_iterations 24)" in captured.out
    with np.load(out / "g.npz") as f:
        assert f["g"].shape == (2, 12) and np.all(np.isnan(f["g"]))
        assert np.all(f["status"] == 1)  # Status.MAX_ITERATIONS
    record = json.loads((out / "indices.json").read_text())
    assert "undefined" in record["method1"] and "undefined" in record["method2"]
    assert record["n_failed"] == 24 and record["failed_by_status"]["max_iterations"] == 24


def test_a_refusal_from_a_fresh_process_has_no_traceback(tmp_path):
    bad = tmp_path / "bad.npz"
    np.savez(bad, positions=hex_lattice(1) + 0j, omega=OMEGA, dying=DYING)
    proc = subprocess.run(
        [sys.executable, "-m", "jaxpd.cli", "simulate", "--scene", str(bad), "--out", str(tmp_path / "out")],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert proc.stderr.strip().splitlines() == [
        f"jaxpd simulate: error: scene file {bad}: positions must hold real numbers, got values of type complex128"
    ]


def test_the_readme_states_what_a_scene_file_may_hold():
    from pathlib import Path

    from jaxpd.model.scene import OVERLAP

    row = next(line for line in (Path(__file__).parents[1] / "README.md").read_text().splitlines() if "--scene" in line)
    assert "`omega` N, each in [0, 1]" in row, row
    assert f"closer than r0 = {2 * (1 - OVERLAP) * 5:g} μm" in row, row  # the spacing check_scene refuses


def test_the_adaptive_goal_is_checked_once(monkeypatch):
    """``check_settings`` makes the checked goal; ``run_adaptive_study`` takes it without checking
    it again (and checks the numbers it is given otherwise)."""
    from jaxpd.studies import adaptive

    calls = []
    original = adaptive._check_start
    monkeypatch.setattr(adaptive, "_check_start", lambda *a: calls.append(a) or original(*a))
    goal = adaptive.check_settings(0.1, 96, 4, 2)
    assert goal == adaptive.AdaptiveGoal(0.1, 96, adaptive.TARGETS, (4, 2)) and len(calls) == 1
    for given, checks in ((goal, 1), (0.1, 2)):  # d = 2 is refused right after the goal
        with pytest.raises(ParameterError, match=r"d \(fraction"):
            adaptive.run_adaptive_study(given, 96, 2.0, start=(4, 2))
        assert len(calls) == checks


def test_the_run_knobs_are_checked_once_by_run_options(tmp_path, capsys, monkeypatch):
    """``jaxpd sobol`` leaves ``--workers`` and ``--chunk-size`` to RunOptions, which checks them as
    it is made (the command line checks them itself only to word a refusal with the flags)."""
    from jaxpd import checks
    from jaxpd.cli import checks as cli_checks
    from jaxpd.studies import runner

    seen = []
    for module in (checks, cli_checks):
        original = module.check_integer
        monkeypatch.setattr(module, "check_integer", lambda n, v, m, o=original: seen.append((n, v)) or o(n, v, m))
    original_count = runner._optional_count
    monkeypatch.setattr(runner, "_optional_count", lambda n, v: seen.append((n, v)) or original_count(n, v))
    (tmp_path / "a_file").write_text("")
    argv = ["sobol", "--N", "2", "--R", "2", "--rings", "1", "--workers", "3", "--chunk-size", "5"]
    _refused(capsys, [*argv, "--out", str(tmp_path / "a_file")], "--out", "is a file")  # after the options
    knobs = sorted(
        (n, v) for n, v in seen if (n.lstrip("-"), v) in (("workers", 3), ("chunk-size", 5), ("chunk_size", 5))
    )
    assert knobs == [("chunk_size", 5), ("workers", 3)], knobs  # once each, by RunOptions
