"""The analysis of benchmarks/fidelity.py on synthetic numbers (no simulation)."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

_PATH = Path(__file__).resolve().parents[1] / "benchmarks" / "fidelity.py"


@pytest.fixture(scope="module")
def fidelity():
    spec = importlib.util.spec_from_file_location("fidelity_benchmark", _PATH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_a2_table_margin(fidelity):
    g = np.array([[-0.30, -0.20], [-0.32, -0.22], [np.nan, -0.21]])
    stage = {"rings": 5, "n_cells": 91, "alphas": [0.3, 0.5], "ds": [0.5],
             "g": {"0.5": fidelity._nan_to_none(g)}, "status": {"0.5": [[0, 0], [0, 0], [1, 0]]}}
    rows = fidelity.a2_table(stage)
    r = rows[0]
    assert r["n_ok"] == 2 and r["n_seeds"] == 3
    assert r["mean"] == pytest.approx(-0.31)
    assert r["se"] == pytest.approx(np.std([-0.30, -0.32], ddof=1) / np.sqrt(2))
    assert r["margin"] == pytest.approx(-0.31 - (np.sqrt(0.5) - 1))
    assert r["margin_se"] == pytest.approx(r["margin"] / r["se"])
    assert rows[1]["n_ok"] == 3


def test_path_share(fidelity):
    rng = np.random.default_rng(0)
    P, C, V = 4, 6, 16
    base = rng.normal(-0.25, 0.02, size=(V, C))
    runs = {"base": {"g": fidelity._nan_to_none(base), "status": np.zeros((V, C), int).tolist()}}
    path = 1e-3
    for name in fidelity.PERTURBATIONS:
        g = base[:P] + rng.normal(0, path, size=(P, C))
        runs[name] = {"g": fidelity._nan_to_none(g), "status": np.zeros((P, C), int).tolist()}
    g = np.asarray(runs["queue_lanes_8"]["g"])
    g[0, 0] += 0.05
    runs["queue_lanes_8"]["g"] = g.tolist()
    stage = {"pair_seeds": list(range(P)), "var_seeds": list(range(V)), "runs": runs,
             "samples": np.tile([1.08, 0.5, 0.5, 0.5], (C, 1)).tolist()}
    res = fidelity.path_analysis(stage, n_boot=200)
    assert res["pairs_complete"] == P * C
    assert res["pairs_moved_over_0.01"] == 1
    assert res["pairs_moved_by_perturbation"]["queue_lanes_8"] == 1
    seed_var = np.mean(np.var(base, axis=0, ddof=1))
    assert res["mean_seed_var"] == pytest.approx(seed_var)
    assert res["share"] == pytest.approx(res["mean_path_var"] / seed_var)
    assert 0 < res["share_se_bootstrap"] < res["share"]
