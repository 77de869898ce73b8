"""What each mechanism beyond the paper costs a simulation: the 91-cell scene at d = 0.5 and the
default point (δ, α, β) = (1.08, 0.5, 0.5), the neutral study beside each mechanism on
(``alpha_spread`` 0.3, ``necrotic_fraction`` 0.5, ``death_length`` 2, ``dying_stiffness`` 0.5,
``adhesion`` 0.001), in the same run: the wall time per simulation (the median over ``--repeats``
timed repeats, after one run that compiles; the repeats take the cases in turn, so drift in the
machine's load falls on all alike) and the relaxation iterations per simulation. Then the check
that a study fixing every mechanism at its neutral value runs the program of a study that names
none: the lowered HLO text of the lean loop (``cores``) and of the wide queue, equal.

    python -m benchmarks.mechanism_cost [--seeds 4] [--repeats 3] [--out benchmarks/results/mechanism_cost.json]
    python -m benchmarks.mechanism_cost --quick --out /tmp/mechanism_cost.json   # the 19-cell scene: does it run

One worker thread (``--workers``), so the wall time is that of the simulations one after the
other. About 10 minutes on two idle cores (each mechanism compiles its own program once).
"""

from __future__ import annotations

if __name__ == "__main__" and not __package__:  # run as a file: its imports name the package
    raise SystemExit("run it from the repository root as: python -m benchmarks.mechanism_cost")

import argparse
import statistics
import sys
import time

import numpy as np

from benchmarks.common import add_out, fmt, markdown_table, write_record

POINT = (1.08, 0.5, 0.5)
D = 0.5
CASES = {
    "neutral": {},
    "alpha_spread": {"alpha_spread": 0.3},
    "necrotic_fraction": {"necrotic_fraction": 0.5},
    "death_length": {"death_length": 2.0},
    "dying_stiffness": {"dying_stiffness": 0.5},
    "adhesion": {"adhesion": 0.001},
}
"""Each case's fixed inputs (the neutral study fixes none)."""


def _scene(settings, seeds):
    """The noises of ``seeds`` on the scene of ``settings`` and its shared positions."""
    from jaxpd import noises_for_seeds
    from jaxpd.model.scene import scene_cells, shared_positions

    n = scene_cells(settings)
    return noises_for_seeds(list(seeds), n, D, settings.packing, settings.material.r0), shared_positions(settings)


def _run(settings, noises, fixed: dict, workers: int):
    """One study of the case: every seed at the point, ``(seconds, result)``."""
    import jax

    from jaxpd import simulate_batch

    t0 = time.perf_counter()
    batch = simulate_batch(np.array([POINT]), noises, settings, fixed=fixed, layout="cores", workers=workers)
    jax.block_until_ready(batch.result.g)
    return time.perf_counter() - t0, batch.result


def _lowered(settings, fixed) -> tuple[str, str]:
    """The lowered HLO text of the lean loop's program and of the wide queue's for one job of
    seed 0 at the point with the inputs ``fixed`` (``None``: none named)."""
    import jax.numpy as jnp

    from jaxpd.model.params import MaterialParams
    from jaxpd.solve import cores, wide_queue
    from jaxpd.solve.batch import design_jobs
    from jaxpd.solve.layout import start_capacity
    from jaxpd.solve.state import Jobs

    noises, positions = _scene(settings, (0,))
    jobs = design_jobs(np.array([POINT]), noises, fixed=fixed, positions=positions, r0=settings.material.r0)
    one = lambda tree: type(tree)(*(np.broadcast_to(np.asarray(v, np.float64), (1,)) for v in tree))  # noqa: E731
    noise = jobs.noise.of_job(np.asarray(jobs.noise.omega, np.float64), np.asarray(jobs.noise.dying, bool))
    jobs = Jobs(one(jobs.params), noise, one(MaterialParams(*jobs.material).filled(settings.material)))
    capacity = start_capacity(positions, jobs.params, settings)
    lean = cores._start.lower(positions, cores._job(jobs, 0), settings=settings, capacity=capacity, resumable=True)
    queued = Jobs(*(type(t)(*(None if v is None else jnp.asarray(v) for v in t)) for t in jobs))
    queue = wide_queue.run_queue_jit.lower(queued, jnp.asarray(positions), settings, capacity, 1, 1)
    return lean.as_text(), queue.as_text()


def _same_program(settings) -> dict:
    """Whether a study fixing every mechanism at its neutral value lowers to the program of one
    that names none (both layouts), with the programs' lengths in characters."""
    from jaxpd.model.inputs import TABLE
    from jaxpd.model.mechanisms import MECHANISMS

    plain = _lowered(settings, None)
    neutral = _lowered(settings, {name: TABLE[name].default for name in MECHANISMS})
    return {
        layout: {"equal": a == b, "chars_without": len(a), "chars_neutral": len(b)}
        for layout, a, b in zip(("cores", "queue"), plain, neutral)
    }


def _measure(settings, seeds, repeats: int, workers: int) -> list[dict]:
    """Every case's median wall time per simulation and its relaxation iterations."""
    noises, _ = _scene(settings, seeds)
    results = {name: _run(settings, noises, fixed, workers)[1] for name, fixed in CASES.items()}  # compiles
    walls: dict = {name: [] for name in CASES}
    for _ in range(repeats):
        for name, fixed in CASES.items():
            walls[name].append(_run(settings, noises, fixed, workers)[0] / len(seeds))
    rows = []
    for name, fixed in CASES.items():
        r = results[name]
        rows.append(
            {
                "case": name,
                "fixed": fixed,
                "wall_per_simulation_s": statistics.median(walls[name]),
                "walls_per_simulation_s": walls[name],
                "iterations_per_simulation": float(np.mean(np.asarray(r.dr_iterations))),
                "mean_g": float(np.nanmean(np.asarray(r.g))),
                "converged": int(np.sum(np.asarray(r.status) == 0)),
            }
        )
    base = rows[0]
    for row in rows:
        row["wall_over_neutral"] = row["wall_per_simulation_s"] / base["wall_per_simulation_s"]
        row["iterations_over_neutral"] = row["iterations_per_simulation"] / base["iterations_per_simulation"]
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=4, help="seeds, one simulation each per case (default 4)")
    ap.add_argument("--repeats", type=int, default=3, help="timed repeats of every case (default 3, at least 3)")
    ap.add_argument("--workers", type=int, default=1, help="host threads of the cores layout (default 1)")
    ap.add_argument("--quick", action="store_true", help="the 19-cell scene and one seed: only that it runs")
    add_out(ap, "mechanism_cost.json")
    args = ap.parse_args(argv)
    if args.repeats < 3 or args.seeds < 1 or args.workers < 1:
        ap.error("--repeats must be >= 3, --seeds and --workers >= 1")
    from jaxpd import Settings

    settings = Settings(rings=2 if args.quick else 5)
    seeds = range(1 if args.quick else args.seeds)
    rows = _measure(settings, seeds, args.repeats, args.workers)
    program = _same_program(settings)
    record = {"rings": settings.rings, "d": D, "point": POINT, "seeds": len(seeds), "repeats": args.repeats}
    write_record(args.out, record | {"workers": args.workers, "rows": rows, "neutral_program": program}, argv)
    table = [
        [
            r["case"],
            fmt(1e3 * r["wall_per_simulation_s"], ".0f"),
            fmt(r["wall_over_neutral"], ".2f"),
            fmt(r["iterations_per_simulation"], ".0f"),
            fmt(r["iterations_over_neutral"], ".2f"),
            fmt(r["mean_g"], ".4f"),
            f"{r['converged']}/{len(seeds)}",
        ]
        for r in rows
    ]
    header = ["case", "ms / simulation", "× neutral", "iterations / simulation", "× neutral", "mean g", "converged"]
    print(markdown_table(header, table))
    for layout, check in program.items():
        print(
            f"neutral study's {layout} program {'equals' if check['equal'] else 'DIFFERS FROM'} the one without inputs"
        )
    return 0 if all(check["equal"] for check in program.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
