"""The README's tables of benchmark results are renderings of benchmarks/results/*.json
(benchmarks/tables.py), never numbers typed by hand."""

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
SCRIPT = ROOT / "benchmarks" / "tables.py"


@pytest.fixture
def tables(monkeypatch):
    monkeypatch.syspath_prepend(str(SCRIPT.parent))
    return importlib.import_module("tables")


def test_every_table_is_in_the_readme_once(tables):
    names = [m.group("name") for m in tables.BLOCK.finditer(README.read_text())]
    assert sorted(names) == sorted(tables.TABLES)


def test_readme_blocks_equal_their_rendering(tables):
    text = README.read_text()
    assert tables.differences(text) == [], "run python benchmarks/tables.py"
    assert tables.rewrite(text) == text


def test_a_tampered_number_is_detected(tables):
    text = README.read_text()
    row = "| 0.6 | single g | surrogate | 0.623 ± 0.015 | 0.023 | 5 | yes |"
    assert row in text
    tampered = text.replace(row, row.replace("0.623", "0.624"))
    assert tables.differences(tampered) == ["calibration"]
    assert tables.rewrite(tampered) == text


def test_a_dropped_row_is_detected(tables):
    text = README.read_text()
    row = "| float32 | 1e-7 | 898,033 | – | – | – | 29/30 |\n"
    assert row in text
    assert tables.differences(text.replace(row, "")) == ["speed_vs_error"]


def test_check_exits_1_on_a_differing_readme(tables, tmp_path):
    good = tmp_path / "README.md"
    good.write_text(README.read_text())
    bad = tmp_path / "BAD.md"
    bad.write_text(README.read_text().replace("| 0.2 | 0.1 | 1.4 | 4.4 |", "| 0.2 | 0.1 | 1.4 | 4.5 |"))
    run = lambda p: subprocess.run([sys.executable, str(SCRIPT), "--check", "--readme", str(p)],  # noqa: E731
                                   capture_output=True, text=True, timeout=120)
    ok, differs = run(good), run(bad)
    assert ok.returncode == 0, ok.stderr
    assert differs.returncode == 1 and "relaxation" in differs.stderr and "4.5" in differs.stdout
    assert bad.read_text() != good.read_text()  # --check writes nothing


def test_rewrite_replaces_only_the_blocks(tables, tmp_path):
    text = "before\n\n<!-- table:relaxation -->\n\n| stale |\n\n<!-- /table -->\n\nafter\n"
    new = tables.rewrite(text)
    assert new.startswith("before\n\n<!-- table:relaxation -->\n\n| w | ε |") and new.endswith("<!-- /table -->\n\nafter\n")
    assert "| 0 (paper) | 0 | 4.9 | 2.8 | 0 | 0.44 ± 0.07 | 0 |" in new


def test_missing_numbers_render_as_a_dash(tables):
    record = json.loads((ROOT / "benchmarks" / "results" / "calibration.json").read_text())
    record["rows"] = [dict(record["rows"][0], alpha_std=None, error=None)]
    assert "| 0.4 | single g | surrogate | 0.434 ± – | – | 9 | no |" in tables.render("calibration", record)


def test_an_unknown_table_is_refused(tables):
    with pytest.raises(ValueError, match="no table 'nope'"):
        tables.rewrite("<!-- table:nope -->\n\n<!-- /table -->\n")
