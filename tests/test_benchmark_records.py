"""Every benchmark record carries one provenance block (benchmarks/common.py): the benchmarks write
their JSON only through ``common.write_record``, and the code they name is the physics code hash of
the one cache-key scheme (jaxpd.studies.fingerprint). No simulation."""

import ast
import importlib
import json
import math
from pathlib import Path

import numpy as np
import pytest

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"
SCRIPTS = sorted(p for p in BENCH.glob("*.py") if p.name != "common.py")


@pytest.fixture
def common():
    return importlib.import_module("benchmarks.common")


def _tree(path: Path) -> ast.Module:
    return ast.parse(path.read_text(), filename=str(path))


def _called(tree: ast.Module) -> set[str]:
    """The names of what ``tree`` calls: ``f(…)`` as ``f``, ``a.b.f(…)`` as ``a.b.f``."""
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Call):
            parts, f = [], node.func
            while isinstance(f, ast.Attribute):
                parts.append(f.attr)
                f = f.value
            if isinstance(f, ast.Name):
                out.add(".".join([f.id, *reversed(parts)]))
    return out


def test_write_record_writes_the_provenance_and_the_record(common, tmp_path):
    import jax

    import jaxpd
    from jaxpd.studies.fingerprint import code_hash

    record = {"benchmark": "probe", "rows": [{"g": -0.25}], "missing": math.nan, "array": np.arange(3)}
    path = common.write_record(tmp_path / "sub" / "probe.json", record, ["--out", "probe.json"])
    got = json.loads(path.read_text())
    assert list(got) == [*common.PROVENANCE, *record]
    assert got["benchmark"] == "probe" and got["rows"] == [{"g": -0.25}]
    assert got["missing"] is None and got["array"] == [0, 1, 2]
    assert got["jax_version"] == jax.__version__ and got["jaxpd_version"] == jaxpd.__version__
    assert got["jax_enable_x64"] == bool(jax.config.jax_enable_x64)
    assert {"cpu_model", "cpu_count", "cpus_usable", "python", "jax_devices"} <= set(got["machine"])
    assert got["command"].startswith("python ") and got["command"].endswith("--out probe.json")
    assert got["load_average"] is None or len(got["load_average"]) == 3
    assert set(got["code"]) == {"physics_sha256", "commit", "uncommitted_paths"}
    assert got["code"]["physics_sha256"] == code_hash()
    assert got["code"]["commit"] == "" or len(got["code"]["commit"]) == 40


def test_a_record_key_wins_over_the_provenance(common, tmp_path):
    got = json.loads(common.write_record(tmp_path / "r.json", {"command": "mine"}, []).read_text())
    assert got["command"] == "mine" and set(common.PROVENANCE) <= set(got)


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.name)
def test_no_script_writes_json_or_provenance_of_its_own(script):
    """JSON goes through write_record only; no script builds provenance fields or hashes code."""
    tree = _tree(script)
    writers = {"json.dump", "json.dumps", "write_json", "jaxpd.io.write_json", "io.write_json"}
    assert not _called(tree) & writers, f"{script.name} writes JSON itself: use common.write_record"
    imported = {a.name for n in ast.walk(tree) if isinstance(n, (ast.Import, ast.ImportFrom)) for a in n.names} | {
        n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)
    }
    assert "hashlib" not in imported, f"{script.name} hashes by itself: key caches with jaxpd.studies.fingerprint"
    assert "code_hash" not in imported, (
        f"{script.name} takes the code hash itself: caches are keyed by "
        "fingerprint(), the code that ran is recorded by common.provenance"
    )
    own = {"machine", "command", "jax", "jaxpd", "jax_version", "jaxpd_version", "code"}
    keys = {
        k.value
        for n in ast.walk(tree)
        if isinstance(n, ast.Dict)
        for k in n.keys
        if isinstance(k, ast.Constant) and isinstance(k.value, str)
    }
    assert not keys & own, f"{script.name} records {sorted(keys & own)} itself: common.provenance does"


def test_every_registered_benchmark_writes_through_write_record():
    run_all = importlib.import_module("benchmarks.run_all")
    for name, b in run_all.BENCHMARKS.items():
        assert "write_record" in _called(_tree(BENCH / b.script)), f"{b.script} does not call write_record"


def test_the_recorded_code_is_the_cache_key_code_hash(common):
    from jaxpd.studies import fingerprint

    assert common.code()["physics_sha256"] == fingerprint.code_hash()
    assert common.provenance([])["code"] == common.code()


def test_paired_seed_statistics_leave_out_the_seeds_that_did_not_converge():
    """speed_vs_error's per-point numbers are the library's seed statistics (seed_stats,
    masked_moments, standard_error), paired over the seeds where both runs converged."""
    sve = importlib.import_module("benchmarks.speed_vs_error")
    g0 = np.array([-0.30, -0.32, -0.31, np.nan, -0.29])
    g = np.array([-0.29, -0.30, -0.31, -0.28, np.nan])  # not converged: g is NaN, as the solver reports it
    status, status0 = np.array([0, 0, 0, 0, 1]), np.array([0, 0, 0, 1, 0])
    st = sve.paired_stats(g, status, g0, status0)
    ok = g[:4]
    assert st["mean_g"] == pytest.approx(ok.mean()) and st["std_g"] == pytest.approx(ok.std(ddof=1))
    assert st["se_mean_g"] == pytest.approx(ok.std(ddof=1) / 2)
    d = (g - g0)[:3]  # 0.01, 0.02, 0.00
    assert st["n_paired"] == 3 and st["paired_diff_vs_default"] == pytest.approx(d.mean())
    assert st["paired_diff_std"] == pytest.approx(d.std(ddof=1))
    assert st["paired_diff_se"] == pytest.approx(d.std(ddof=1) / np.sqrt(3))
    assert st["paired_diff_max_abs"] == pytest.approx(0.02)
    assert st["seeds_needed_for_se_0.005"] == int(np.ceil((d.std(ddof=1) / 0.005) ** 2))
