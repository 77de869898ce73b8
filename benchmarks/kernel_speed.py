"""Cell-iterations per second of one core: ns per cell-iteration and simulations per second of
whole simulations, for this checkout and (``--baseline PATH``) another one, in the same run.

Each scene runs one simulation at (δ, α, β, d) = (1.08, 0.5, 0.5, 0.5), seed 0, the default
:class:`jaxpd.Settings` except ``max_iterations`` (200,000, as in ``benchmarks/scaling.py``), in a
fresh process per tree and scene, pinned to one core (``--core``, default the last one this process
may use) with XLA's single-thread flags: one run compiles (every slot count it grows to), the next
``--repeats`` are timed and their median is reported. The two trees run one after the other for
each scene (this tree first), so a busy machine slows both alike; read ratios below ~1.2× on a
shared machine as noise. ns per cell-iteration is the wall time over the relaxation iterations
times the cells (``cpu_ns_per_cell_iteration``: the process's CPU time instead, which a busy
machine inflates less); ``compile_s`` is the first run's wall time less the median.

Scenes: the 2-D hexagonal lattice of about 91, 1,000 and 10,000 cells (5, 18 and 57 rings) and
the 3-D face-centred-cubic ball of 177 and 1,000 cells; ``--quick``: 19 and 91 cells in 2-D,
55 in 3-D, one timed run (a smoke test, not a timing); `--scenes 2-D:91,3-D:177` picks others.

``--agreement``: instead of timing, g of the 384 simulations of ``benchmarks/batch_throughput.py``
(the Saltelli design N = 16 of Table 1 × seeds 0–3, d = 0.5, 91 cells, every core) in this tree
and in the baseline, and the simulations whose g differs by more than ``--within`` (1e-4).

    python -m benchmarks.kernel_speed --baseline ../jaxpd-before           # ~50 min on an idle core
    python -m benchmarks.kernel_speed --baseline ../jaxpd-before --agreement

Writes ``benchmarks/results/kernel_speed.json`` (``--agreement``: ``kernel_agreement.json``), or ``--out``.
"""

from __future__ import annotations

if __name__ == "__main__" and not __package__:  # run as a file: its imports name the package
    raise SystemExit("run it from the repository root as: python -m benchmarks.kernel_speed")

import argparse
import os
import pickle
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from benchmarks.common import RESULTS, ROOT, load_average, write_record

SCENES = (("2-D", 91), ("2-D", 1000), ("2-D", 10000), ("3-D", 177), ("3-D", 1000))
QUICK_SCENES = (("2-D", 19), ("2-D", 91), ("3-D", 55))
POINT = (1.08, 0.5, 0.5)
D = 0.5
SINGLE_THREAD = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
# The worker is loaded from this file by path inside the tree it measures, so that tree's jaxpd
# (first on its PYTHONPATH) is the one imported; it imports nothing of benchmarks/ and hands its
# numbers back in a pickle file (argv: this file, the pickle's path, the function's arguments).
_LOAD = (
    "import importlib.util, pickle, sys; spec = importlib.util.spec_from_file_location('kernel_speed_worker', "
    "sys.argv[1]); m = importlib.util.module_from_spec(spec); spec.loader.exec_module(m); "
    "pickle.dump(m.{}(*sys.argv[3:]), open(sys.argv[2], 'wb'))"
)


def scene_positions(dim: str, cells: int):
    """The positions of a scene: the hexagonal lattice with the number of cells nearest ``cells``
    (2-D), or the face-centred-cubic ball of ``cells`` cells (3-D)."""
    from jaxpd.model.packing import hex_lattice, n_cells_for_rings
    from jaxpd.model.packing3d import fcc_ball

    if dim == "2-D":
        rings = min(range(1, 200), key=lambda r: abs(n_cells_for_rings(r) - cells))
        return hex_lattice(rings, 5.0)
    return fcc_ball(n_cells=cells, r0=5.0)


def time_scene(dim: str, cells: str, repeats: str, core: str) -> dict:
    """In a worker process: one scene, compiled once and timed ``repeats`` times on ``core``."""
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {int(core)})
    import time

    import jaxpd
    from jaxpd import Params, Settings, draw_noise, simulate

    y0 = scene_positions(dim, int(cells))
    settings = Settings(max_iterations=200_000)
    noise = draw_noise(0, len(y0), D)
    run = lambda: simulate(Params(*POINT), noise, settings, positions=y0)  # noqa: E731
    t0 = time.perf_counter()
    r = run()
    first = time.perf_counter() - t0
    walls, cpu = [], []
    for _ in range(int(repeats)):
        t0, c0 = time.perf_counter(), time.process_time()
        float(run().g)
        walls.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return dict(
        jaxpd_file=jaxpd.__file__,
        cells=len(y0),
        walls=walls,
        cpu=cpu,
        first_s=first,
        dr_iterations=int(r.dr_iterations),
        g=float(r.g),
        status=int(r.status),
        max_neighbours=int(r.max_neighbours),
    )


def design_g(n: str, r: str) -> dict:
    """In a worker process: g of the 384 simulations of ``benchmarks/batch_throughput.py``
    (the Saltelli design ``n`` × seeds ``0 .. r − 1``, every core)."""
    from jaxpd import Settings, noises_for_seeds, simulate_batch
    from jaxpd.studies import sobol

    b = simulate_batch(sobol.sample(int(n)), noises_for_seeds(range(int(r)), 91, D), Settings(rings=5))
    return dict(g=np.asarray(b.result.g))


def in_tree(tree: Path, function: str, args, single_core: bool) -> dict:
    """``function(*args)`` of this file run in a fresh process on the checkout ``tree``."""
    env = dict(os.environ, PYTHONPATH=str(tree), JAXPD_COMPILE_CACHE="off")
    if single_core:
        env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") + " " + SINGLE_THREAD).strip()
    with tempfile.TemporaryDirectory() as tmp:
        back = Path(tmp) / "result.pickle"
        cmd = [sys.executable, "-c", _LOAD.format(function), str(Path(__file__).resolve()), str(back)]
        p = subprocess.run([*cmd, *map(str, args)], cwd=tree, env=env, capture_output=True, text=True)
        if p.returncode or not back.exists():
            raise RuntimeError(f"{function} in {tree} failed (exit {p.returncode}):\n{p.stderr[-3000:]}")
        return pickle.loads(back.read_bytes())


def scene_row(tree_label: str, dim: str, r: dict) -> dict:
    """One row of the table from a worker's result: medians of its timed runs."""
    wall = float(np.median(r["walls"]))
    cpu = float(np.median(r["cpu"]))
    return dict(
        tree=tree_label,
        dim=dim,
        cells=r["cells"],
        s_per_simulation=wall,
        sims_per_s=1.0 / wall,
        ns_per_cell_iteration=1e9 * wall / (r["dr_iterations"] * r["cells"]),
        cpu_ns_per_cell_iteration=1e9 * cpu / (r["dr_iterations"] * r["cells"]),
        compile_s=r["first_s"] - wall,
        **{k: r[k] for k in ("walls", "cpu", "dr_iterations", "g", "status", "max_neighbours", "jaxpd_file")},
    )


def timing(trees: dict, scenes, repeats: int, core: int) -> dict:
    """Rows of every scene and tree, and the speed-up of this tree over the baseline per scene."""
    rows, speedup = [], {}
    for dim, cells in scenes:
        got = {}
        for label, tree in trees.items():
            got[label] = scene_row(label, dim, in_tree(tree, "time_scene", (dim, cells, repeats, core), True))
            rows.append(got[label])
            print(
                f"{dim} {got[label]['cells']:>6} cells  {label:<8} {got[label]['ns_per_cell_iteration']:8.1f} ns/cell-it"
                f" ({got[label]['cpu_ns_per_cell_iteration']:.1f} CPU)  {got[label]['sims_per_s']:8.3f} sims/s"
                f"  {got[label]['dr_iterations']} its  compile {got[label]['compile_s']:.1f} s",
                flush=True,
            )
        if "baseline" in got:
            key = f"{dim} {got['this']['cells']}"
            speedup[key] = got["baseline"]["ns_per_cell_iteration"] / got["this"]["ns_per_cell_iteration"]
    return dict(rows=rows, speedup=speedup)


def agreement(trees: dict, within: float, n: int = 16, r: int = 4) -> dict:
    """g of the design in both trees, and the simulations differing by more than ``within``."""
    g = {label: np.asarray(in_tree(tree, "design_g", (n, r), False)["g"], float) for label, tree in trees.items()}
    a, b = g["this"], g["baseline"]
    diff = np.abs(a - b)
    both_nan = np.isnan(a) & np.isnan(b)
    close = both_nan | (diff <= within)
    apart = [
        dict(seed=int(i), sample=int(j), g_baseline=float(b[i, j]), g_this=float(a[i, j]))
        for i, j in zip(*np.nonzero(~close))
    ]
    return dict(
        simulations=int(a.size),
        within=within,
        agree=int(np.sum(close)),
        share=float(np.mean(close)),
        identical=int(np.sum(both_nan | (a == b))),
        apart=apart,
    )


def _scenes(text: str):
    """``--scenes``: ``DIM:CELLS`` items, comma-separated."""
    out = []
    for item in text.split(","):
        dim, _, cells = item.partition(":")
        if dim not in ("2-D", "3-D") or not cells.isdigit() or int(cells) < 2:
            raise argparse.ArgumentTypeError(f"{item!r}: give DIM:CELLS, DIM 2-D or 3-D, CELLS an integer >= 2")
        out.append((dim, int(cells)))
    return tuple(out)


def parse_args(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--baseline", type=Path, help="another checkout to measure in the same run (default: none)")
    ap.add_argument("--repeats", type=int, default=3, help="timed runs per scene and tree (median; default 3)")
    ap.add_argument("--quick", action="store_true", help="small scenes, one timed run: a smoke test")
    ap.add_argument(
        "--scenes",
        type=_scenes,
        help="the scenes, as DIM:CELLS,... with DIM 2-D or 3-D (default: 2-D:91,2-D:1000,2-D:10000,3-D:177,3-D:1000)",
    )
    ap.add_argument("--core", type=int, help="the core the workers run on (default: the last usable)")
    ap.add_argument("--agreement", action="store_true", help="compare g of 384 simulations instead (needs --baseline)")
    ap.add_argument("--within", type=float, default=1e-4, help="--agreement: the largest |Δg| that agrees (1e-4)")
    ap.add_argument("--out", type=Path, help="JSON output (default results/kernel_speed.json or kernel_agreement.json)")
    args = ap.parse_args(argv)
    if args.agreement and args.baseline is None:
        ap.error("--agreement compares two trees: give --baseline PATH")
    if args.baseline is not None and not (args.baseline / "jaxpd" / "__init__.py").is_file():
        ap.error(f"--baseline {args.baseline}: no jaxpd package there")
    if args.repeats < 1:
        ap.error(f"--repeats must be >= 1, got {args.repeats}")
    return args


def main(argv=None):
    args = parse_args(argv)
    trees = {"this": ROOT} | ({"baseline": args.baseline.resolve()} if args.baseline else {})
    record = dict(benchmark="kernel_speed", trees={k: str(v) for k, v in trees.items()}, load_before=load_average())
    if args.agreement:
        record |= dict(benchmark="kernel_agreement", agreement=agreement(trees, args.within))
        a = record["agreement"]
        print(f"{a['agree']} of {a['simulations']} within {a['within']:g} ({a['identical']} identical)")
        for x in a["apart"]:
            print(f"  seed {x['seed']} sample {x['sample']}: {x['g_baseline']:.6f} -> {x['g_this']:.6f}")
        write_record(args.out or RESULTS / "kernel_agreement.json", record, argv)
        return
    core = args.core if args.core is not None else max(os.sched_getaffinity(0))
    scenes = args.scenes or (QUICK_SCENES if args.quick else SCENES)
    record |= dict(quick=args.quick, core=core, repeats=1 if args.quick else args.repeats, params=POINT, d=D)
    record |= timing(trees, scenes, record["repeats"], core)
    from benchmarks.tables import render

    write_record(args.out or RESULTS / "kernel_speed.json", record, argv)
    print(render("kernel_speed", record))


if __name__ == "__main__":
    main()
