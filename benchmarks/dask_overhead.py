"""What a Dask cluster costs against the local cores layout: the same study on a 2-worker
``LocalCluster`` (one worker process of one thread per core) and locally, in the same process,
one after the other.

The study: ``jaxpd.studies.sobol.sample(N)`` (``C = 6 N`` Saltelli samples of Table 1's box) ×
``R`` seeds at death fraction 0.5 on the 91-cell scene (``--rings 5``), default ``N = 16``,
``R = 4``: 384 simulations in chunks of ``--chunk-size``. Each path runs the study once to
compile (the local process, and each worker process, compiles every neighbour capacity it meets;
those seconds are reported as ``cold``), then ``--repeats`` timed runs with nothing on disk.

Reported: simulations per second of both, the throughput ratio (cluster over local: 1 means no
overhead), the overhead per chunk (the seconds a worker thread holds a chunk beyond the
chunk's own compute time on it, from the study's ``chunk_seconds``), whether the numbers are
bit-identical, and the paper-size study (105,000 simulations) projected on 1, 4 and 16 nodes of
32 cores, assuming the per-core rate measured here and the measured ratio (nodes of the same
CPU; the driver and the network are not the bottleneck at these chunk sizes).

Run ``python -m benchmarks.dask_overhead`` on a quiet machine (~4 min on 2 cores);
``--quick`` (19 cells, 24 simulations) only checks that it works. Writes
``benchmarks/results/dask_overhead.json`` (or ``--out``).
"""

from __future__ import annotations

if __name__ == "__main__" and not __package__:  # run as a file: its imports name the package
    raise SystemExit("run it from the repository root as: python -m benchmarks.dask_overhead")

import argparse
import time

import numpy as np

from benchmarks.common import add_out, load_average, write_record

PAPER_SIMS = 70 * 1500  # R = 70 seeds × C = 1500 Saltelli samples (paper, Table B.1)
NODES = (1, 4, 16)
CORES_PER_NODE = 32


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--N", type=int, default=16, help="Saltelli base samples (C = 6 N)")
    p.add_argument("--R", type=int, default=4, help="seeds: the study holds R × C simulations")
    p.add_argument("--rings", type=int, default=5, help="hexagonal rings (5: 91 cells)")
    p.add_argument("--chunk-size", type=int, default=32, help="simulations per chunk (one Dask task)")
    p.add_argument("--workers", type=int, default=2, help="worker processes of the LocalCluster (one thread each)")
    p.add_argument("--repeats", type=int, default=1, help="timed runs of each path, after one to compile")
    p.add_argument("--quick", action="store_true", help="a check that it runs: N = 2, R = 2, 19 cells, chunks of 4")
    add_out(p, "dask_overhead.json")
    args = p.parse_args(argv)
    if args.quick:
        args.N, args.R, args.rings, args.chunk_size = 2, 2, 2, 4
    return args


def timed(run, repeats):
    """``(cold seconds, [timed seconds], last result)`` of ``repeats`` calls after a first one."""
    t0 = time.perf_counter()
    result = run()
    cold = time.perf_counter() - t0
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = run()
        times.append(time.perf_counter() - t0)
    return cold, times, result


def main(argv=None):
    args = parse_args(argv)
    import distributed

    from jaxpd import Settings
    from jaxpd.model.packing import n_cells_for_rings
    from jaxpd.solve.driver import default_workers
    from jaxpd.studies import sobol
    from jaxpd.studies.runner import RunOptions, run_study

    t_start = time.perf_counter()
    settings = Settings(rings=args.rings)
    samples, seeds = sobol.sample(args.N), list(range(args.R))
    n_sims = len(samples) * len(seeds)
    cores = default_workers()
    quiet = {"load_average_before": load_average()}
    print(
        f"dask overhead: {n_cells_for_rings(args.rings)} cells, {n_sims} simulations in chunks of {args.chunk_size}; "
        f"{args.workers} workers against the local cores layout on {cores} cores",
        flush=True,
    )

    def local():
        return run_study(
            samples, seeds, 0.5, settings, None, options=RunOptions(chunk_size=args.chunk_size, progress=False)
        )

    print("local cores layout", flush=True)
    local_cold, local_times, ref = timed(local, args.repeats)
    share = max(1, cores // args.workers)
    with (
        distributed.LocalCluster(
            n_workers=args.workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            resources={"cores": share},
            silence_logs=40,
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        t0 = time.perf_counter()
        client.wait_for_workers(args.workers)
        startup = time.perf_counter() - t0

        def on_cluster():
            options = RunOptions(chunk_size=args.chunk_size, progress=False, executor=client)
            return run_study(samples, seeds, 0.5, settings, None, options=options)

        print(f"LocalCluster of {args.workers} workers", flush=True)
        dask_cold, dask_times, got = timed(on_cluster, args.repeats)
    identical = all(
        np.asarray(ref.data[k]).tobytes() == np.asarray(got.data[k]).tobytes()
        for k in ("g", "status", "load_steps", "dr_iterations")
    )
    local_s, dask_s = float(np.median(local_times)), float(np.median(dask_times))
    n_chunks = got.n_chunks
    slots = args.workers  # one thread per worker: one chunk at a time each
    chunk_seconds = np.asarray(got.executor["chunk_seconds"], float)
    overhead = (dask_s * slots - float(np.sum(chunk_seconds))) / n_chunks
    per_core = n_sims / local_s / cores  # simulations per second per core, locally
    ratio = local_s / dask_s
    projected = {str(n): PAPER_SIMS / (per_core * CORES_PER_NODE * n * ratio) / 3600.0 for n in NODES}
    record = {
        "benchmark": "dask_overhead",
        "throughput_ratio": ratio,
        "overhead_per_chunk_s": overhead,
        "bit_identical": identical,
        "local": {"sims_per_s": n_sims / local_s, "seconds": local_times, "cold_seconds": local_cold, "threads": cores},
        "dask": {
            "sims_per_s": n_sims / dask_s,
            "seconds": dask_times,
            "cold_seconds": dask_cold,
            "workers": args.workers,
            "threads_per_worker": 1,
            "threads_per_chunk": share,
            "cluster_startup_s": startup,
            "chunk_seconds": chunk_seconds,
            "hosts": got.executor["hosts"],
        },
        "paper_study_projected_h": projected,
        "projection": {
            "nodes": list(NODES),
            "cores_per_node": CORES_PER_NODE,
            "simulations": PAPER_SIMS,
            "assumes": "the local per-core rate of this machine times the measured ratio, on every core of every node",
        },
        "design": {
            "N": args.N,
            "C": len(samples),
            "R": args.R,
            "rings": args.rings,
            "n_cells": n_cells_for_rings(args.rings),
            "d": 0.5,
        },
        "chunk_size": args.chunk_size,
        "n_chunks": n_chunks,
        "repeats": args.repeats,
        "quick": args.quick,
        "quiet": quiet | {"load_average_after": load_average()},
        "wall_s_total": time.perf_counter() - t_start,
    }
    print(
        f"local {n_sims / local_s:.2f} sims/s, cluster {n_sims / dask_s:.2f} sims/s: ratio {ratio:.3f}; "
        f"overhead {overhead * 1000:.0f} ms per chunk; bit-identical {identical}; paper study on "
        + ", ".join(f"{n} nodes {h:.2f} h" for n, h in projected.items()),
        flush=True,
    )
    write_record(args.out, record, argv)
    return 0 if identical else 1


if __name__ == "__main__":
    raise SystemExit(main())
