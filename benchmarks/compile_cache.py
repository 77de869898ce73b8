"""Does JAX's persistent compilation cache help a fresh worker? The time a fresh process takes to
its first simulation (almost all of it compilation), without the cache, with an empty cache (it
fills it) and with the cache it filled, each in a new process, alternating, one 91-cell job of
the cores layout (what a Dask worker runs for its first chunk) and one chunk of 8 jobs.

A worker that joins a study compiles once for its first chunk; the cache turns that into a
read. The record says how many seconds the warm cache saves of the first chunk, beside the
chunk's own time. The command line and the studies' Dask workers now start with the cache on
(:func:`jaxpd.solve.compiled.use_compile_cache`); the child here runs the study in its own
process without it, so each mode is what its variables say.

Run ``python -m benchmarks.compile_cache`` (~3 min on 2 cores, quiet machine). Writes
``benchmarks/results/compile_cache.json`` (or ``--out``).
"""

from __future__ import annotations

if __name__ == "__main__" and not __package__:  # run as a file: its imports name the package
    raise SystemExit("run it from the repository root as: python -m benchmarks.compile_cache")

import argparse
import os
import subprocess
import sys
import tempfile

from benchmarks.common import ROOT, add_out, load_average, write_record

CHILD = r"""
import sys, time
t0 = time.perf_counter()
import numpy as np
import jaxpd
from jaxpd import Settings
from jaxpd.studies.runner import RunOptions, run_study
from jaxpd.studies.sobol import sample
imported = time.perf_counter() - t0
jobs, rings = int(sys.argv[1]), int(sys.argv[2])
t1 = time.perf_counter()
options = RunOptions(progress=False, workers=1)
study = run_study(sample(2)[:jobs], [0], 0.5, Settings(rings=rings), None, options=options)
first = time.perf_counter() - t1
t2 = time.perf_counter()
run_study(sample(2)[:jobs], [0], 0.5, Settings(rings=rings), None, options=options)
again = time.perf_counter() - t2
print(imported, first, again)
"""


def fresh(jobs: int, rings: int, cache: str | None) -> dict:
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_COMPILATION_CACHE")}
    env["PYTHONPATH"] = str(ROOT)
    if cache is not None:
        env.update(
            JAX_COMPILATION_CACHE_DIR=cache,
            JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="0",
            JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES="0",
        )
    out = subprocess.run(
        [sys.executable, "-c", CHILD, str(jobs), str(rings)],
        env=env,
        capture_output=True,
        text=True,
        check=True,
        cwd=tempfile.gettempdir(),
    )
    imported, first, again = (float(x) for x in out.stdout.split())
    return {
        "import_seconds": imported,
        "first_chunk_seconds": first,
        "warm_chunk_seconds": again,
        "compile_seconds": first - again,
    }


def main(argv=None):
    import numpy as np

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--rings", type=int, default=5, help="hexagonal rings (5: 91 cells)")
    p.add_argument("--rounds", type=int, default=2, help="alternating rounds")
    add_out(p, "compile_cache.json")
    args = p.parse_args(argv)
    load_before = load_average()
    rows = {}
    for jobs in (1, 8):
        runs = {"no cache": [], "empty cache": [], "warm cache": []}
        for _ in range(args.rounds):
            with tempfile.TemporaryDirectory() as cache:
                runs["no cache"].append(fresh(jobs, args.rings, None))
                runs["empty cache"].append(fresh(jobs, args.rings, cache))
                runs["warm cache"].append(fresh(jobs, args.rings, cache))
        rows[jobs] = {k: {m: float(np.median([r[m] for r in v])) for m in v[0]} for k, v in runs.items()}
        rows[jobs]["runs"] = runs
    saving = {
        j: rows[j]["no cache"]["first_chunk_seconds"] - rows[j]["warm cache"]["first_chunk_seconds"] for j in rows
    }
    record = {
        "rings": args.rings,
        "rounds": args.rounds,
        "dtype": "float64",
        "rows": rows,
        "first_chunk_saving_seconds": saving,
        "load_before": load_before,
        "load_after": load_average(),
    }
    write_record(args.out, record)
    print(f"{'jobs':>4} {'cache':<12}{'first chunk s':>14}{'warm chunk s':>13}{'compile s':>10}")
    for j in rows:
        for k in ("no cache", "empty cache", "warm cache"):
            r = rows[j][k]
            print(
                f"{j:>4} {k:<12}{r['first_chunk_seconds']:>14.2f}{r['warm_chunk_seconds']:>13.2f}"
                f"{r['compile_seconds']:>10.2f}"
            )
    print(
        "seconds the warm cache saves of a fresh worker's first chunk: "
        + ", ".join(f"{j} jobs {s:.2f}" for j, s in saving.items())
    )


if __name__ == "__main__":
    main()
