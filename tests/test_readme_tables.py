"""The tables of benchmark results in the documentation (README.md and docs/*.md) are renderings
of benchmarks/results/*.json (benchmarks/tables.py), never numbers typed by hand, and each
stands exactly once across the pages."""

import importlib
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def tables():
    return importlib.import_module("benchmarks.tables")


@pytest.fixture
def texts(tables):
    """Every page that may hold a table block → its text."""
    return {p: p.read_text() for p in tables.pages()}


def _page_with(texts, row):
    """The one page whose text holds ``row``."""
    found = [p for p, text in texts.items() if row in text]
    assert len(found) == 1, (row, found)
    return found[0]


def _run(*args):
    command = [sys.executable, "-m", "benchmarks.tables", *map(str, args)]
    return subprocess.run(command, capture_output=True, text=True, timeout=120, cwd=ROOT)


def test_the_pages_are_the_readme_and_the_docs(tables):
    pages = tables.pages()
    assert ROOT / "README.md" in pages and ROOT / "docs" / "accuracy.md" in pages
    assert sorted(pages[1:]) == sorted((ROOT / "docs").glob("*.md"))


def test_every_table_is_in_the_pages_once(tables, texts):
    where = tables.placement(texts)
    assert sorted(where) == sorted(tables.TABLES)
    assert all(len(pages) == 1 for pages in where.values()), where
    assert tables.misplaced(texts) == []


def test_page_blocks_equal_their_rendering(tables, texts):
    for page, text in texts.items():
        assert tables.differences(text) == [], f"{page}: run python -m benchmarks.tables"
        assert tables.rewrite(text) == text


def test_a_tampered_number_is_detected(tables, texts):
    row = "| 0.6 | single g | surrogate | 0.623 ± 0.015 | 0.023 | 5 | yes |"
    text = texts[_page_with(texts, row)]
    tampered = text.replace(row, row.replace("0.623", "0.624"))
    assert tables.differences(tampered) == ["calibration"]
    assert tables.rewrite(tampered) == text


def test_a_dropped_row_is_detected(tables, texts):
    row = "| float32 | 1e-7 | 898,033 | – | – | – | 29/30 |\n"
    text = texts[_page_with(texts, row)]
    assert tables.differences(text.replace(row, "")) == ["speed_vs_error"]


def test_check_exits_1_on_a_differing_page(tables, texts, tmp_path):
    (tmp_path / "docs").mkdir()
    copies = {}
    for page in texts:
        copies[page] = tmp_path / page.relative_to(ROOT)
        shutil.copy(page, copies[page])
    good = list(copies.values())
    row = "| 0.2 | 0.1 | 1.4 | 4.4 |"
    bad = copies[_page_with(texts, row)]
    ok = _run("--check", *good)
    assert ok.returncode == 0, ok.stderr
    before = bad.read_text()
    bad.write_text(before.replace(row, "| 0.2 | 0.1 | 1.4 | 4.5 |"))
    differs = _run("--check", *good)
    assert differs.returncode == 1 and "relaxation" in differs.stderr and "4.5" in differs.stdout
    assert "4.5" in bad.read_text() and bad.read_text() != before  # --check writes nothing


def test_check_exits_1_where_a_table_stands_in_no_page_or_twice(tables, texts, tmp_path):
    page = _page_with(texts, "<!-- table:relaxation -->")
    rest = [p for p in texts if p != page]
    missing = _run("--check", *rest)
    assert missing.returncode == 1 and "table relaxation is in no page" in missing.stderr
    twice = tmp_path / "twice.md"
    twice.write_text(texts[page])
    doubled = _run("--check", *texts, twice)
    assert doubled.returncode == 1 and "is in 2 blocks" in doubled.stderr


def test_the_repository_pages_pass_check(tables):
    run = _run("--check")
    assert run.returncode == 0, run.stdout + run.stderr
    assert f"{len(tables.TABLES)} tables agree" in run.stdout


def test_rewrite_replaces_only_the_blocks(tables, tmp_path):
    text = "before\n\n<!-- table:relaxation -->\n\n| stale |\n\n<!-- /table -->\n\nafter\n"
    new = tables.rewrite(text)
    assert new.startswith("before\n\n<!-- table:relaxation -->\n\n| w | ε |") and new.endswith(
        "<!-- /table -->\n\nafter\n"
    )
    assert "| 0 (paper) | 0 | 4.9 | 2.8 | 0 | 0.44 ± 0.07 | 0 |" in new
    page = tmp_path / "page.md"
    page.write_text(text)
    assert _run(page).returncode == 0 and page.read_text() == new  # the command writes the same


def test_missing_numbers_render_as_a_dash(tables):
    record = json.loads((ROOT / "benchmarks" / "results" / "calibration.json").read_text())
    record["rows"] = [dict(record["rows"][0], alpha_std=None, error=None)]
    assert "| 0.4 | single g | surrogate | 0.434 ± – | – | 9 | no |" in tables.render("calibration", record)


def test_an_unknown_table_is_refused(tables):
    with pytest.raises(ValueError, match="no table 'nope'"):
        tables.rewrite("<!-- table:nope -->\n\n<!-- /table -->\n")
