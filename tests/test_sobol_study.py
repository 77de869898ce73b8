"""The reduced scientific check of the stochastic Sobol study (marked slow: ~8 minutes on one
core; run with ``python -m pytest -m slow tests/test_sobol_study.py``).

N = 64 Saltelli base samples (C = 384) × R = 8 seeds of the 37-cell scene, through the command
line. The paper's qualitative findings (Section 3, Table B.1) must hold: with Method 2, α has the
largest first-order and total index, T ≥ S for every parameter within the confidence
intervals, and the dummy γ is within its interval of 0; Method 1 (analysis of the seed mean)
gives smaller total indices for δ and β than Method 2."""

import json

import pytest

from jaxpd.cli import main

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def indices(tmp_path_factory):
    out = tmp_path_factory.mktemp("sobol")
    assert main(["sobol", "--N", "64", "--R", "8", "--rings", "3", "--out", str(out)]) == 0
    return json.loads((out / "indices.json").read_text())


def test_alpha_dominates_and_total_exceeds_first_order(indices):
    m2 = indices["method2"]
    others = ("delta", "beta", "dummy")
    assert all(m2["S1"]["alpha"] > m2["S1"][p] for p in others)
    assert all(m2["ST"]["alpha"] > m2["ST"][p] for p in others)
    for p in ("delta", "alpha", "beta", "dummy"):
        assert m2["ST"][p] + m2["ST_conf"][p] >= m2["S1"][p] - m2["S1_conf"][p], p


def test_the_dummy_is_zero_within_confidence(indices):
    for m in ("method1", "method2"):
        for key in ("S1", "ST"):
            assert abs(indices[m][key]["dummy"]) <= indices[m][key + "_conf"]["dummy"] + 1e-12, (m, key)


def test_method1_gives_smaller_total_indices_for_delta_and_beta(indices):
    for p in ("delta", "beta"):
        assert indices["method1"]["ST"][p] < indices["method2"]["ST"][p], p
    assert indices["n_failed"] <= 0.01 * 384 * 8
