"""benchmarks/run_all.py: one command for every result; listing it or importing it runs nothing."""

import ast
import importlib
import subprocess
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"


@pytest.fixture
def run_all(monkeypatch):
    monkeypatch.syspath_prepend(str(BENCH))
    return importlib.import_module("run_all")


def test_every_registered_script_exists_and_takes_out(run_all):
    for name, b in run_all.BENCHMARKS.items():
        source = (BENCH / b.script).read_text()
        assert "--out" in b.args, name
        assert '"--out"' in source or "add_out(" in source, f"{b.script} takes no --out"
        ast.parse(source)


def test_list_runs_nothing_and_names_every_command(tmp_path):
    out = subprocess.run(
        [sys.executable, str(BENCH / "run_all.py"), "--list"], capture_output=True, text=True, timeout=60, cwd=tmp_path
    )
    assert out.returncode == 0, out.stderr
    for script in ("core_numbers.py", "batch_throughput.py --queue-jobs 48", "fidelity.py", "tables.py"):
        assert script in out.stdout
    assert not list(tmp_path.iterdir())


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
        ran.append(cmd[1])
        return Done(1 if "relaxation" in cmd[1] else 0)

    monkeypatch.setattr(run_all.subprocess, "run", fake)
    assert run_all.main(["--only", "relaxation", "--only", "core_numbers"]) == 1
    assert ran == ["benchmarks/core_numbers.py", "benchmarks/relaxation.py", "benchmarks/tables.py"]
    assert "failed: relaxation" in capsys.readouterr().err
