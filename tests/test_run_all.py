"""benchmarks/run_all.py: one command for every result; listing it or importing it runs nothing."""

import ast
import importlib
import os
import subprocess
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"


@pytest.fixture
def run_all():
    return importlib.import_module("benchmarks.run_all")


def test_every_registered_script_exists_and_takes_out(run_all):
    for name, b in run_all.BENCHMARKS.items():
        source = (BENCH / b.script).read_text()
        assert "--out" in b.args, name
        assert '"--out"' in source or "add_out(" in source, f"{b.script} takes no --out"
        ast.parse(source)


def test_list_runs_nothing_and_names_every_command(tmp_path):
    out = subprocess.run(
        [sys.executable, "-m", "benchmarks.run_all", "--list"],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=tmp_path,
        env=_root_importable(),
    )
    assert out.returncode == 0, out.stderr
    for command in (
        "python -m benchmarks.core_numbers",
        "python -m benchmarks.batch_throughput --queue-jobs 48",
        "python -m benchmarks.fidelity",
        "python -m benchmarks.tables",
    ):
        assert command in out.stdout
    assert not list(tmp_path.iterdir())


def _root_importable():
    """The environment with the checkout's root first on ``PYTHONPATH``, so that ``python -m
    benchmarks.NAME`` runs from another folder (where a stray write would show)."""
    path = os.environ.get("PYTHONPATH")
    return dict(os.environ, PYTHONPATH=str(BENCH.parent) + (os.pathsep + path if path else ""))


def test_running_a_script_as_a_file_is_refused_with_the_module_command():
    out = subprocess.run(
        [sys.executable, str(BENCH / "run_all.py"), "--list"], capture_output=True, text=True, timeout=60
    )
    assert out.returncode == 1 and out.stdout == ""
    assert out.stderr.strip() == "run it from the repository root as: python -m benchmarks.run_all"


def test_importing_runs_nothing(run_all, monkeypatch):
    calls = []
    monkeypatch.setattr(subprocess, "run", lambda *a, **k: calls.append(a))
    importlib.reload(run_all)
    assert calls == [] and "jax" not in run_all.__dict__


def test_only_selects_and_a_failure_is_reported(run_all, monkeypatch, capsys):
    ran = []

    class Done:
        def __init__(self, rc):
            self.returncode = rc

    def fake(cmd, cwd=None, check=False):
        ran.append(" ".join(cmd[1:3]))
        return Done(1 if "relaxation" in cmd[2] else 0)

    monkeypatch.setattr(run_all.subprocess, "run", fake)
    assert run_all.main(["--only", "relaxation", "--only", "core_numbers"]) == 1
    assert ran == ["-m benchmarks.core_numbers", "-m benchmarks.relaxation", "-m benchmarks.tables"]
    assert "failed: relaxation" in capsys.readouterr().err
