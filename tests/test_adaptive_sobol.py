"""The adaptive Sobol study: the Saltelli prefix property it builds on, the variance model and the
rule for N against R on analytic designs, reuse of every simulation by a continuation (counted),
the stop reasons, and every refusal before anything is simulated."""

import json

import numpy as np
import pytest

from jaxpd import ParameterError, Settings
from jaxpd.cli import main
from jaxpd.solve import driver  # a chunk looks run_jobs up there when it runs
from jaxpd.studies import adaptive as ad
from jaxpd.studies import adaptive_rule as rule
from jaxpd.studies.runner import RunOptions, StudyInterrupted, run_study
from jaxpd.studies.sobol import NAMES, sample

TINY = Settings(rings=1)  # 7 cells
QUIET = RunOptions(progress=False)


@pytest.mark.parametrize("N", [2, 4, 16, 128, 1024])
def test_design_for_N_is_a_prefix_of_the_design_for_2N(N):
    for seed in (0, 3):
        assert np.array_equal(sample(N, seed)[: 6 * N], sample(2 * N, seed)[: 6 * N])
    assert not np.array_equal(sample(N, 0), sample(N, 1))  # the seed does change the design


def test_blocks_double():
    assert ad.blocks(16, 16) == [(0, 16)]
    assert ad.blocks(16, 64) == [(0, 16), (16, 32), (32, 64)]
    assert ad.blocks(2, 8) == [(0, 2), (2, 4), (4, 8)]
    with pytest.raises(ValueError):
        ad.blocks(16, 48)


def _model(N, R, seed_spread, seed=0):
    """g (R, 6N) of g = a_r x_alpha + b_r x_delta on the Saltelli design: the per-seed weights
    a_r, b_r spread by ``seed_spread`` around (1, 0.5) (0: every seed the same function)."""
    x = sample(N, 0)
    rng = np.random.default_rng(seed)
    a = 1 + seed_spread * rng.standard_normal(R)
    b = 0.5 + seed_spread * rng.standard_normal(R)
    scaled = (x - x.min(axis=0)) / np.ptp(x, axis=0)
    return a[:, None] * scaled[None, :, 1] + b[:, None] * scaled[None, :, 0]


def test_terms_reproduce_the_measured_half_widths():
    res = rule.analyse(_model(64, 4, 0.3))
    pred = rule.predict(res["terms"], 64, 4)
    for m in ("method1", "method2"):
        for k in ("S1", "ST"):
            for n in NAMES:
                T = res["terms"][k]
                clamped = (m == "method1" and T["a"][n] == 0) or (m == "method2" and T["s2"][n] == 0)
                if not clamped:
                    assert pred[m][k][n] == pytest.approx(res["half_widths"][m][k][n], rel=1e-9)
    for n in ("dummy",):  # enters nothing: every estimate is exactly 0
        assert res["half_widths"]["method1"]["S1"][n] == 0 and res["terms"]["S1"]["u"][n] == 0


def test_first_order_indices_come_from_the_combined_estimator():
    """g = x_alpha + x_delta / 2 on every seed: S_alpha = 0.8, and SALib's estimator carries an
    error Janon's does not; the study's Method 1 interval is the combined one, several times
    narrower, and both methods agree with the analytic index within it."""
    from jaxpd.studies import sobol

    g = _model(256, 4, 0.0)
    res = rule.analyse(g)
    salib = sobol.analyze_method1(g, num_resamples=rule.BOOTSTRAP)
    for m in ("method1", "method2"):
        assert res["indices"][m]["S1"]["alpha"] == pytest.approx(0.8, abs=0.02)
    assert res["half_widths"]["method1"]["S1"]["alpha"] < salib["S1_conf"]["alpha"] / 3
    assert res["indices"]["method1"]["ST"] == salib["ST"]  # totals: SALib's Jansen estimator


def test_rule_doubles_N_without_seed_spread_and_R_with_a_large_one():
    calm = rule.analyse(_model(32, 4, 0.0))
    assert max(calm["half_widths"]["method2"]["ST"].values()) == 0  # all seeds agree exactly
    assert rule.choose(calm["terms"], 32, 4, 0.01) == "N"
    wild = rule.analyse(_model(512, 4, 0.8))
    assert rule.choose(wild["terms"], 512, 4, 0.01, targets=("method2.S1", "method2.ST")) == "R"
    path = rule.plan(wild["terms"], 512, 4, 0.05, targets=("method2.S1",))
    assert path[-1]["worst_ratio"] <= 1 and all(p["worst_ratio"] > 1 for p in path[:-1])
    assert path[-1]["R"] > 4


def _counting(monkeypatch):
    counted = []
    real = driver.run_jobs

    def run_jobs(params, *args, **kwargs):
        counted.append(len(np.asarray(params.delta)))
        return real(params, *args, **kwargs)

    monkeypatch.setattr(driver, "run_jobs", run_jobs)
    return counted


def test_continuation_reuses_every_simulation_and_stops_on_budget(tmp_path, monkeypatch):
    counted = _counting(monkeypatch)
    first = ad.run_adaptive_study(1e-3, 48, settings=TINY, out=tmp_path, start=(4, 2), options=QUIET, log=None)
    assert first.record["reason"] == "budget" and first.record["simulations"] == 48 == sum(counted)
    assert len(first.record["steps"]) == 1 and first.record["steps"][0]["next"] is None
    longer = ad.run_adaptive_study(1e-3, 100, settings=TINY, out=tmp_path, start=(4, 2), options=QUIET, log=None)
    steps = longer.record["steps"]
    assert longer.record["reason"] == "budget" and [s["simulations"] for s in steps] == [48, 96]
    assert steps[0]["new_simulations"] == 0 and steps[1]["new_simulations"] == 48
    assert sum(counted) == 96  # every simulation once
    again = ad.run_adaptive_study(1e-3, 100, settings=TINY, out=tmp_path, start=(4, 2), options=QUIET, log=None)
    assert sum(counted) == 96 and again.record["steps"][-1]["new_simulations"] == 0
    np.testing.assert_array_equal(again.g, longer.g)
    saved = json.loads((tmp_path / "adaptive.json").read_text())
    assert saved["reason"] == "budget" and len(saved["steps"]) == 2 and (tmp_path / "adaptive.png").stat().st_size
    # the last design's g equals one plain study of the same samples and seeds
    N, R = longer.record["N"], longer.record["R"]
    full = run_study(sample(N), np.arange(R), 0.5, TINY, options=RunOptions(chunk_size=24, progress=False))
    np.testing.assert_array_equal(np.asarray(full.data["g"]), longer.g)


def test_loose_target_stops_at_once(tmp_path):
    res = ad.run_adaptive_study(
        1.0, 10_000, settings=TINY, out=tmp_path, start=(16, 2), targets=("method2.S1",), options=QUIET, log=None
    )
    steps = res.record["steps"]
    assert res.reached and res.record["reason"] == "target" and res.record["simulations"] < 10_000 // 2
    assert steps[-1]["worst_ratio"] <= 1 and all(s["worst_ratio"] > 1 for s in steps[:-1])
    assert steps[-1]["next"] is None and all(s["next"] in ("N", "R") for s in steps[:-1])


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"target_ci": 0}, "target_ci must be a half-width in (0, 1]"),
        ({"target_ci": -0.1}, "target_ci must be a half-width in (0, 1]"),
        ({"target_ci": float("nan")}, "target_ci must be a half-width in (0, 1]"),
        ({"target_ci": "wide"}, "target_ci must be a number"),
        ({"target_ci": True}, "target_ci must be a number"),
        ({"budget": 100.5}, "budget must be an integer number of simulations"),
        ({"budget": "lots"}, "budget must be an integer number of simulations"),
        ({"budget": 47}, "budget 47 is smaller than the starting design N = 4 × R = 2 (48 simulations)"),
        ({"start": (3, 2)}, "N0 (the starting N) must be a power of two >= 2"),
        ({"start": (4, 1)}, "R0 (the starting R) must be an integer >= 2"),
        ({"targets": ("method3.S1",)}, "targets must be a non-empty subset of"),
        ({"d": 1.5}, "d (fraction of dying cells) must lie in [0, 1]"),
    ],
)
def test_refusals_before_any_simulation(kwargs, message, tmp_path, monkeypatch):
    counted = _counting(monkeypatch)
    args = {"target_ci": 0.1, "budget": 1000, "settings": TINY, "out": tmp_path / "x", "start": (4, 2)} | kwargs
    with pytest.raises(ParameterError) as exc:
        ad.run_adaptive_study(**args, options=QUIET, log=None)
    assert message in str(exc.value)
    assert counted == [] and not (tmp_path / "x").exists()


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--target-ci", "0", "--budget", "1000"], "--target-ci must be a half-width in (0, 1], got '0'"),
        (["--target-ci", "abc", "--budget", "1000"], "--target-ci must be a number, got 'abc'"),
        (["--target-ci", "0.1", "--budget", "1e2.5"], "--budget must be an integer number of simulations"),
        (["--target-ci", "0.1", "--budget", "150.5"], "--budget must be an integer number of simulations"),
        (["--target-ci", "0.1", "--budget", "100"], "--budget 100 is smaller than the starting design N = 16 × R = 2"),
        (["--target-ci", "0.1"], "--budget is missing"),
        (["--budget", "1000"], "--target-ci is missing"),
        (["--target-ci", "0.1", "--budget", "1000", "--R", "1"], "--R (the starting R) must be an integer >= 2"),
        (["--target-ci", "0.1", "--budget", "1000", "--targets", "m1"], "--targets must be a non-empty subset"),
    ],
)
def test_cli_refusals_exit_2(argv, message, tmp_path, capsys, monkeypatch):
    counted = _counting(monkeypatch)
    assert main(["sobol", "--rings", "1", "--out", str(tmp_path / "x")] + argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("jaxpd sobol: error: ") and message in err
    assert counted == []


def test_cli_runs_and_accepts_an_integral_float_budget(tmp_path, capsys):
    argv = [
        "sobol",
        "--rings",
        "1",
        "--N",
        "4",
        "--R",
        "2",
        "--target-ci",
        "1e-3",
        "--budget",
        "1e2",
        "--out",
        str(tmp_path),
    ]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "budget reached" in out and "96 simulations" in out
    saved = json.loads((tmp_path / "adaptive.json").read_text())
    assert saved["budget"] == 100 and [s["N"] * s["R"] for s in saved["steps"]] == [8, 16]


def test_ctrl_c_keeps_every_finished_step_and_chunk(tmp_path, monkeypatch):
    real, calls = driver.run_jobs, []

    def interrupted_on_the_fourth_chunk(params, *args, **kwargs):
        calls.append(len(np.asarray(params.delta)))
        if len(calls) == 4:  # step 1 is chunks 1-2, the new block of step 2 chunks 3-4
            raise KeyboardInterrupt
        return real(params, *args, **kwargs)

    monkeypatch.setattr(driver, "run_jobs", interrupted_on_the_fourth_chunk)
    options = RunOptions(chunk_size=24, progress=False)
    kwargs = dict(settings=TINY, out=tmp_path, start=(4, 2), options=options, log=None)
    with pytest.raises(StudyInterrupted, match="run the same command again to resume"):
        ad.run_adaptive_study(1e-3, 200, **kwargs)
    saved = json.loads((tmp_path / "adaptive.json").read_text())
    assert [s["simulations"] for s in saved["steps"]] == [48] and saved["reason"] is None  # step 1 kept
    counted = _counting(monkeypatch)
    resumed = ad.run_adaptive_study(1e-3, 200, **kwargs)
    assert sum(counted) == 192 - 48 - 24  # neither step 1 nor the chunk of step 2 finished before Ctrl-C
    assert resumed.record["reason"] == "budget" and resumed.record["simulations"] == 192
