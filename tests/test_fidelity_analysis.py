"""The analysis of benchmarks/fidelity.py on synthetic numbers (no simulation)."""

import importlib
import re
from pathlib import Path

import numpy as np
import pytest


@pytest.fixture(scope="module")
def fidelity():
    return importlib.import_module("benchmarks.fidelity")


def test_a2_table_margin(fidelity):
    g = np.array([[-0.30, -0.20], [-0.32, -0.22], [np.nan, -0.21]])
    stage = {
        "rings": 5,
        "n_cells": 91,
        "alphas": [0.3, 0.5],
        "ds": [0.5],
        "g": {"0.5": fidelity.nan_to_none(g)},
        "status": {"0.5": [[0, 0], [0, 0], [1, 0]]},
    }
    rows = fidelity.a2_table(stage)
    r = rows[0]
    assert r["n_ok"] == 2 and r["n_seeds"] == 3
    assert r["mean"] == pytest.approx(-0.31)
    assert r["se"] == pytest.approx(np.std([-0.30, -0.32], ddof=1) / np.sqrt(2))
    assert r["margin"] == pytest.approx(-0.31 - (np.sqrt(1 - 46 / 91) - 1))  # 46 of 91 cells die at d = 0.5
    assert r["margin_se"] == pytest.approx(r["margin"] / r["se"])
    assert rows[1]["n_ok"] == 3


def test_path_share(fidelity):
    rng = np.random.default_rng(0)
    P, C, V = 4, 6, 16
    base = rng.normal(-0.25, 0.02, size=(V, C))
    runs = {"base": {"g": fidelity.nan_to_none(base), "status": np.zeros((V, C), int).tolist()}}
    path = 1e-3
    for name in fidelity.PERTURBATIONS:
        g = base[:P] + rng.normal(0, path, size=(P, C))
        runs[name] = {"g": fidelity.nan_to_none(g), "status": np.zeros((P, C), int).tolist()}
    g = np.asarray(runs["queue_lanes_8"]["g"])
    g[0, 0] += 0.05
    runs["queue_lanes_8"]["g"] = g.tolist()
    stage = {
        "pair_seeds": list(range(P)),
        "var_seeds": list(range(V)),
        "runs": runs,
        "samples": np.tile([1.08, 0.5, 0.5, 0.5], (C, 1)).tolist(),
    }
    res = fidelity.path_analysis(stage, n_boot=200)
    assert res["pairs_complete"] == P * C
    assert res["pairs_moved_over_0.01"] == 1
    assert res["pairs_moved_by_perturbation"]["queue_lanes_8"] == 1
    seed_var = np.mean(np.var(base, axis=0, ddof=1))
    assert res["mean_seed_var"] == pytest.approx(seed_var)
    assert res["share"] == pytest.approx(res["mean_path_var"] / seed_var)
    assert 0 < res["share_se_bootstrap"] < res["share"]


def test_fig5_trends_sign_and_count(fidelity):
    alphas = [0.3, 0.6, 1.0]
    base = np.array([-0.3, -0.15, 0.0])

    def curve(kind, value, shift, std=0.01):
        c = {
            "delta": 1.08,
            "beta": 0.5,
            "x": alphas,
            "mean": (base + shift).tolist(),
            "std": [std] * 3,
            "n_ok": [16] * 3,
        }
        c[kind] = value
        return c

    stage = {
        "n_cells": 37,
        "seeds": list(range(16)),
        "alphas": alphas,
        "delta_curves": [curve("delta", 1.01, 0.0), curve("delta", 1.15, -0.003)],  # within noise
        "beta_curves": [curve("beta", 0.0, 0.0), curve("beta", 1.0, -0.05)],
    }  # clearly more shrinkage
    res = fidelity.fig5_trends(stage)
    assert res["rises_with_alpha"] and res["g_at_alpha1_beta0"][0] == pytest.approx(0.0)
    assert res["beta"]["more_shrinkage_2se"] == 3 and res["beta"]["less_shrinkage_2se"] == 0
    assert res["delta"]["more_shrinkage_2se"] == 0 and res["delta"]["mean_difference"] == pytest.approx(-0.003)


def test_extend_a2_joins_new_seeds_after_the_old(fidelity, monkeypatch):
    prev = {
        "seeds": [0, 1],
        "g": {"0.5": [[1.0, 2.0], [3.0, 4.0]]},
        "status": {"0.5": [[0, 0], [0, 0]]},
        "seconds": {"0.5": 1.0},
        "layout": "cores",
        "rings": 2,
    }
    calls = []

    def fake(rings, n_seeds, packing, seed0, cache):
        calls.append((rings, n_seeds, packing, seed0))
        return {
            "seeds": list(range(seed0, seed0 + n_seeds)),
            "g": {"0.5": [[5.0, 6.0]] * n_seeds},
            "status": {"0.5": [[0, 0]] * n_seeds},
            "seconds": {"0.5": 2.0},
            "layout": "cores",
        }

    monkeypatch.setattr(fidelity, "a2_stage", fake)
    out = fidelity.extend_a2(prev, 2, 4, "hex", None)
    assert calls == [(2, 2, "hex", 2)]
    assert out["seeds"] == [0, 1, 2, 3] and out["g"]["0.5"][:2] == prev["g"]["0.5"] and len(out["g"]["0.5"]) == 4
    assert fidelity.extend_a2(prev, 2, 2, "hex", None) is prev


def test_fig5_effects_are_paired_over_the_seeds(fidelity):
    """Seeds that differ by much more than the effect: unpaired, a shift of −0.004 is lost in the
    seed spread; paired seed by seed it is resolved, and the averaged effect carries its se."""
    alphas = [0.3, 0.6, 1.0]
    rng = np.random.default_rng(0)
    seeds = rng.normal(0, 0.05, size=(64, 1)) + np.array([-0.3, -0.15, 0.0])

    def curve(kind, value, g):
        c = {
            "delta": 1.08,
            "beta": 0.5,
            "x": alphas,
            "mean": g.mean(0).tolist(),
            "std": g.std(0, ddof=1).tolist(),
            "n_ok": [len(g)] * 3,
            "g_per_seed": g.tolist(),
        }
        c[kind] = value
        return c

    shifted = seeds - 0.004 + rng.normal(0, 0.001, size=seeds.shape)
    stage = {
        "n_cells": 91,
        "seeds": list(range(64)),
        "alphas": alphas,
        "delta_curves": [curve("delta", 1.01, seeds), curve("delta", 1.15, shifted)],
        "beta_curves": [curve("beta", 0.0, seeds), curve("beta", 1.0, seeds)],
    }
    res = fidelity.fig5_trends(stage)
    assert res["delta"]["paired"] and res["delta"]["more_shrinkage_2se"] == 3
    effect, se = res["delta"]["effect"]
    assert effect == pytest.approx(-0.004, abs=5e-4) and 0 < se < 5e-4
    assert res["beta"]["effect"] == [0.0, 0.0]
    for c in (*stage["delta_curves"], *stage["beta_curves"]):
        del c["g_per_seed"]
    assert fidelity.fig5_trends(stage)["delta"]["more_shrinkage_2se"] == 0  # unpaired: within the seed spread


def test_a2_margin_is_at_the_effective_fraction_in_the_scene_dimension(fidelity):
    stage = {
        "rings": None,
        "n_cells": 177,
        "dim": 3,
        "alphas": [0.3],
        "ds": [0.3],
        "g": {"0.3": [[-0.2], [-0.1]]},
        "status": {"0.3": [[0], [0]]},
    }
    (r,) = fidelity.a2_table(stage)
    assert r["a2"] == pytest.approx(np.cbrt(1 - 53 / 177) - 1)  # round(0.3 · 177) = 53 cells die
    assert r["dim"] == 3 and r["margin"] == pytest.approx(-0.15 - r["a2"])


def _fig6_sweep(tmp_path, g, status, ds, alphas, n_cells=91):
    """A sweep.json as ``jaxpd sweep --figure 6`` writes it, of per-seed ``g`` (R, n_alpha, n_d)."""
    import json

    curves = [
        {
            "alpha": a,
            "x": ds,
            "mean": np.nanmean(g[:, i], 0).tolist(),
            "std": [0.0] * len(ds),
            "n_ok": [len(g)] * len(ds),
            "n_failed": [0] * len(ds),
            "g_per_seed": g[:, i].tolist(),
            "status_per_seed": status[:, i].tolist(),
        }
        for i, a in enumerate(alphas)
    ]
    rec = {
        "fig6": {
            "ds": ds,
            "d_effective": [round(d * n_cells) / n_cells for d in ds],
            "alphas": alphas,
            "delta": 1.08,
            "beta": 0.5,
            "seeds": list(range(len(g))),
            "n_cells": n_cells,
            "dim": 2,
            "curves": curves,
            "n_failed": 0,
        }
    }
    (tmp_path / "sweep.json").write_text(json.dumps(rec))
    return tmp_path


def test_fig6_stage_gives_the_a2_points_of_the_sweep(fidelity, tmp_path):
    ds, alphas = [0.1, 0.3, 0.5], [0.3, 0.5, 1.0]
    g = np.arange(4 * 3 * 3, dtype=float).reshape(4, 3, 3) / -100  # (seed, alpha, d): every value its own
    status = np.zeros(g.shape, int)
    status[2, 1, 2] = 3
    stage = fidelity.fig6_stage(_fig6_sweep(tmp_path, g, status, ds, alphas), "hex")
    a2 = fidelity.a2_from_fig6(stage, rings=5)
    assert a2["alphas"] == [0.3, 0.5] and a2["ds"] == [0.3, 0.5]  # the A2 points the sweep has
    assert np.array_equal(a2["g"]["0.5"], g[:, :2, 2]) and np.array_equal(a2["g"]["0.3"], g[:, :2, 1])
    rows = fidelity.a2_table(a2)
    r = next(r for r in rows if r["alpha"] == 0.5 and r["d"] == 0.5)
    assert r["n_ok"] == 3 and r["mean"] == pytest.approx(np.mean(np.delete(g[:, 1, 2], 2)))


def test_fig6_trends_finds_a_rise_and_a_crossing(fidelity, tmp_path):
    rng = np.random.default_rng(1)
    ds, alphas = [0.3, 0.5, 0.7], [0.3, 1.0]
    a2 = np.sqrt(1 - np.round(np.array(ds) * 91) / 91) - 1
    seed = rng.normal(0, 0.01, size=(32, 1, 1))  # a seed's offset, shared by its points
    g = seed + rng.normal(0, 0.002, size=(32, 2, 3))
    g[:, 0] += a2 + np.array([0.05, -0.05, 0.0])  # below A2 at d = 0.5 by about 25 se, falling
    g[:, 1] += np.array([0.0, 0.02, 0.0])  # α = 1: up by 0.02 at d = 0.5, resolved only when paired
    trends = fidelity.fig6_trends(
        fidelity.fig6_stage(_fig6_sweep(tmp_path, g, np.zeros(g.shape, int), ds, alphas), "hex")
    )
    low, one = trends["curves"]["0.3"], trends["curves"]["1.0"]
    assert low["falls_with_d"] and low["rises_2se"] == 0 and low["below_a2_2se"] == 1
    assert low["min_margin"][2] == pytest.approx(46 / 91) and low["min_margin"][0] == pytest.approx(-0.05, abs=0.01)
    assert not one["falls_with_d"] and one["rises_2se"] == 1
    assert one["max_abs_a1"][0] == pytest.approx(abs(g[:, 1, 1].mean()))
    assert np.shape(low["mean"]) == (3,) and np.shape(low["margin_a2"]) == (3,)  # one per d


def test_space_table_marks_an_emulated_interval_that_misses_the_simulated_point():
    from benchmarks import tables

    names = ("delta", "alpha", "beta", "dummy")
    point = {n: {"S1": 0.1, "S1_conf": 0.01, "ST": 0.2, "ST_conf": 0.02} for n in names}
    interval = {n: {"S1": 0.1, "ST": 0.2, "S1_interval": [0.0, 0.3], "ST_interval": [0.1, 0.3]} for n in names}
    interval["alpha"] = {"S1": 0.5, "ST": 0.6, "S1_interval": [0.4, 0.6], "ST_interval": [0.1, 0.3]}
    doc = {
        "sobol": {
            "plane": None,
            "space": {
                "n_cells": 177,
                "N": 64,
                "R": 4,
                "simulated": {"method1": point, "method2": point},
                "emulated": {"16": {"method1": interval, "method2": interval}},
            },
        }
    }
    text = tables.render("fidelity3d_sobol", doc)
    rows = {line.split(" | ")[0].strip("| "): line for line in text.splitlines()[2:]}
    assert "[0.40, 0.60] ✗" in rows["S_α"] and "✗" not in rows["T_α"] and "✗" not in rows["S_δ"]
    assert text.count("✗") == 2  # S_α of both methods


_OWN_A2 = re.compile(
    r"\b(?:sqrt|cbrt)\(\s*1(?:\.0*)?\s*-"  # sqrt(1 - d), cbrt(1.0 - d)
    r"|\(\s*1(?:\.0*)?\s*-\s*\w+\s*\)\s*\*\*"  # (1 - d) ** p
    r"|\bdef\s+_?a2\s*\("  # def a2(
    r"|-\s*(?:\w+\.)*a2\("  # mean - a2(d): a margin by hand
)
"""A benchmark's own curve A2 (``sqrt(1 − d)``, ``cbrt(1 − d)``, ``(1 − d) ** p``, a function
``a2`` of its own) or a margin ``mean − a2(d)`` taken by hand: :func:`jaxpd.model.deformation.a2`
and :func:`jaxpd.studies.sweeps.a2_margin` are the one home of the curve and of the margins."""


def _own_a2(text: str) -> list[str]:
    return [line.strip() for line in text.splitlines() if _OWN_A2.search(line)]


def test_the_own_a2_check_finds_a_planted_curve():
    planted = "ref = np.sqrt(1 - d) - 1\nx = np.cbrt(1.0 -d)\ny = (1 - d_eff) ** 0.5\ndef a2(d, dim=2):\n"
    planted += "margin = mean - deformation.a2(x, dim=dim)\n"
    assert len(_own_a2(planted)) == 5
    assert not _own_a2("reach = horizon(np.cbrt(1.0 + BETA))\nrows = a2_table(stage)\ndef a2_stage(rings):\n")


def test_no_benchmark_computes_its_own_a2():
    """Every A2 of the benchmarks comes from the library (the curve, the margin above it and its z)."""
    root = Path(__file__).resolve().parents[1] / "benchmarks"
    found = {p.name: hits for p in sorted(root.glob("*.py")) if (hits := _own_a2(p.read_text()))}
    assert not found, f"benchmarks compute A2 themselves instead of calling jaxpd.studies.sweeps.a2_margin: {found}"
