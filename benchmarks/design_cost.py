"""The per-simulation cost of a study design: Table 1's default design with the code here against
the same design with the code of a baseline commit, and a design that varies the material and the
death fraction (every input traced), all measured in one run, alternating, one process each.

Each measurement is a fresh process (``PYTHONPATH`` set to the code it measures: this checkout,
or a ``git worktree`` of ``--baseline`` made for the run) that compiles once on the design, then
times ``jaxpd.studies.runner.run_study(samples, seeds, d, settings)`` (nothing on disk) on the
Saltelli design ``sample(N)`` × ``R`` seeds, ``--repeats`` times; the record keeps every time and
reports medians, sims/s and the ratio to the baseline. Compilation is excluded.

Run ``python -m benchmarks.design_cost`` (~10 min on 2 cores, quiet machine). Writes
``benchmarks/results/design_cost.json`` (or ``--out``).
"""

from __future__ import annotations

if __name__ == "__main__" and not __package__:  # run as a file: its imports name the package
    raise SystemExit("run it from the repository root as: python -m benchmarks.design_cost")

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from benchmarks.common import ROOT, add_out, load_average, write_record

OWN = {
    "names": ["nu", "E", "s_max", "d", "alpha"],
    "bounds": [[0.3, 0.49], [0.5, 2.0], [1.1, 1.3], [0.3, 0.7], [0.3, 1.0]],
}

CHILD = r"""
import json, sys, time
import numpy as np
from jaxpd import Settings
from jaxpd.studies import runner
from jaxpd.studies.sobol import sample
N, R, rings, repeats, own = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]), sys.argv[5]
settings = Settings(rings=rings)
kwargs = {}
if own == "own":
    from jaxpd.studies.design import Design
    design = Design(names=tuple(__OWN__["names"]), bounds=tuple(map(tuple, __OWN__["bounds"])))
    samples, kwargs = design.sample(N), {"design": design}
else:
    samples = sample(N)
seeds = np.arange(R)
if hasattr(runner, "RunOptions"):
    kwargs["options"] = runner.RunOptions(chunk_size=10**6, progress=False)
else:  # the baseline's runner takes the run knobs as keywords
    kwargs |= {"chunk_size": 10**6, "progress": False}
study = lambda: runner.run_study(samples, seeds, 0.5, settings, None, **kwargs)
first = study()  # compiles
times = []
for _ in range(repeats):
    t0 = time.perf_counter()
    res = study()
    times.append(time.perf_counter() - t0)
g = np.asarray(res.data["g"])
print(json.dumps({"times": times, "sims": int(g.size), "g_sum": float(np.nansum(g)),
                  "converged": int(np.isfinite(g).sum())}))
"""


def measure(code_dir: Path, N: int, R: int, rings: int, repeats: int, own: str) -> dict:
    env = dict(os.environ, PYTHONPATH=str(code_dir))
    out = subprocess.run(
        [sys.executable, "-c", CHILD.replace("__OWN__", repr(OWN)), str(N), str(R), str(rings), str(repeats), own],
        env=env,
        cwd=tempfile.gettempdir(),
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument(
        "--baseline", default="d923d39", help="commit of the code to compare with (default: before the design object)"
    )
    p.add_argument("--N", type=int, default=4, help="Saltelli base samples (C = 6 N)")
    p.add_argument("--R", type=int, default=2, help="seeds")
    p.add_argument("--rings", type=int, default=5, help="hexagonal rings (5: 91 cells)")
    p.add_argument("--repeats", type=int, default=3, help="timed repeats per process")
    p.add_argument("--rounds", type=int, default=2, help="alternating rounds of (baseline, here, own design)")
    add_out(p, "design_cost.json")
    return p.parse_args(argv)


def main(argv=None):
    import numpy as np

    args = parse_args(argv)
    load_before = load_average()
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp) / "baseline"
        subprocess.run(
            ["git", "-C", str(ROOT), "worktree", "add", "--detach", str(base), args.baseline],
            check=True,
            capture_output=True,
        )
        try:
            runs = {"baseline": [], "here": [], "own_design": []}
            for _ in range(args.rounds):
                runs["baseline"].append(measure(base, args.N, args.R, args.rings, args.repeats, "-"))
                runs["here"].append(measure(ROOT, args.N, args.R, args.rings, args.repeats, "-"))
                runs["own_design"].append(measure(ROOT, args.N, args.R, args.rings, args.repeats, "own"))
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(base)], capture_output=True)
    rows = {}
    for key, rs in runs.items():
        times = [t for r in rs for t in r["times"]]
        median = float(np.median(times))
        rows[key] = {
            "median_seconds": median,
            "sims": rs[0]["sims"],
            "sims_per_second": rs[0]["sims"] / median,
            "ms_per_sim": 1e3 * median / rs[0]["sims"],
            "times": times,
            "g_sum": rs[0]["g_sum"],
            "converged": rs[0]["converged"],
        }
    ratio = rows["here"]["median_seconds"] / rows["baseline"]["median_seconds"]
    record = {
        "baseline_commit": args.baseline,
        "N": args.N,
        "R": args.R,
        "rings": args.rings,
        "repeats": args.repeats,
        "rounds": args.rounds,
        "dtype": "float64",
        "own_design": OWN,
        "rows": rows,
        "here_over_baseline": ratio,
        "same_g": rows["here"]["g_sum"] == rows["baseline"]["g_sum"],
        "load_before": load_before,
        "load_after": load_average(),
    }
    write_record(args.out, record)
    print(f"{'code':<12}{'sims':>6}{'median s':>10}{'ms/sim':>9}{'sims/s':>8}")
    for key, r in rows.items():
        print(f"{key:<12}{r['sims']:>6}{r['median_seconds']:>10.2f}{r['ms_per_sim']:>9.1f}{r['sims_per_second']:>8.2f}")
    print(f"here / baseline (Table 1's design): {ratio:.3f}; the same g: {record['same_g']}")


if __name__ == "__main__":
    main()
