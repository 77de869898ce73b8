"""The simulator against stored numbers of the code before the lean loop (commit in the file):
48 simulations of the 19-cell scene (Saltelli samples of Table 1, N = 4, seeds 0 and 1).

The lean loop and the neighbour slots sized to the scene reproduce the same ADR iterates up to
rounding; the model's path dependence amplifies rounding to ~1e-5 in g (rotating the scene does
as much), so per simulation g must agree within 2e-4 and typically within 1e-5, with the same
statuses and load steps."""

import json
from pathlib import Path

import numpy as np

from jaxpd import Settings, noises_for_seeds, simulate_batch
from jaxpd.studies import sobol

STORED = Path(__file__).resolve().parent / "data" / "g_before_fast_path_rings2.json"


def test_g_matches_the_stored_numbers():
    ref = json.loads(STORED.read_text())
    samples = sobol.sample(ref["N"])
    seeds = sorted({r["seed"] for r in ref["rows"]})
    batch = simulate_batch(samples, noises_for_seeds(seeds, 19, ref["d"]), Settings(rings=ref["rings"]))
    g, status, steps = (np.asarray(getattr(batch.result, f)) for f in ("g", "status", "load_steps"))
    rows = ref["rows"]
    for r in rows:
        np.testing.assert_allclose(samples[r["sample"], :3], r["params"], rtol=0, atol=0)
        assert int(status[r["seed"], r["sample"]]) == r["status"]
        assert int(steps[r["seed"], r["sample"]]) == r["load_steps"]
    diff = np.array([abs(g[r["seed"], r["sample"]] - r["g"]) for r in rows])
    assert np.max(diff) < 2e-4
    assert np.median(diff) < 1e-5
