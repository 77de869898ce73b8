"""Regenerate every benchmark result of ``benchmarks/results`` with one command, then the
docs' tables from them (:mod:`tables`).

    python -m benchmarks.run_all --list                 # each script, its command and duration; runs nothing
    python -m benchmarks.run_all                        # everything (~1 h 50 min on 2 idle cores), then the tables
    python -m benchmarks.run_all --only core_numbers --only relaxation

Each script runs in its own process, one after the other (they time themselves: run nothing
else meanwhile), from the repository root; a failing script is reported and the others still
run (exit 1 at the end). Ctrl-C stops at once (exit 130); scripts with caches (calibration,
fidelity) resume where they stopped. Importing this module runs nothing.
"""

from __future__ import annotations

if __name__ == "__main__" and not __package__:  # run as a file: its imports name the package
    raise SystemExit("run it from the repository root as: python -m benchmarks.run_all")

import argparse
import subprocess
import sys
import time
from pathlib import Path
from typing import NamedTuple

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


class Benchmark(NamedTuple):
    """One script: its arguments (``--out`` included), what it writes under ``benchmarks/results``
    and how long it took on the 2-core development machine (minutes, idle)."""

    script: str
    args: tuple
    writes: tuple
    minutes: float

    @property
    def module(self) -> str:
        """The module that runs it: ``benchmarks.NAME`` (run as ``python -m benchmarks.NAME``)."""
        return "benchmarks." + self.script.removesuffix(".py")

    def command(self) -> list[str]:
        return [sys.executable, "-m", self.module, *self.args]


R = "benchmarks/results"
BENCHMARKS = {
    "core_numbers": Benchmark("core_numbers.py", ("--out", f"{R}/core_numbers.json"), ("core_numbers.json",), 1),
    "batch_throughput": Benchmark(
        "batch_throughput.py",
        ("--queue-jobs", "48", "--out", f"{R}/batch_throughput.json"),
        ("batch_throughput.json",),
        6,
    ),
    "speed_vs_error": Benchmark(
        "speed_vs_error.py", ("--out", R), ("speed_vs_error.json", "speed_vs_error.png", "g_inc_sensitivity.json"), 7
    ),
    "design_cost": Benchmark("design_cost.py", ("--out", f"{R}/design_cost.json"), ("design_cost.json",), 10),
    "density_rule": Benchmark("density_rule.py", ("--out", f"{R}/density_rule.json"), ("density_rule.json",), 5),
    "scaling": Benchmark("scaling.py", ("--out", f"{R}/scaling.json"), ("scaling.json",), 16),
    "relaxation": Benchmark("relaxation.py", ("--out", f"{R}/relaxation.json"), ("relaxation.json",), 10),
    "calibration": Benchmark("calibration.py", ("--out", f"{R}/calibration.json"), ("calibration.json",), 45),
    "fidelity": Benchmark(
        "fidelity.py", ("--out", f"{R}/fidelity.json"), ("fidelity.json", "fidelity_a2.png", "packings.png"), 180
    ),
    "fidelity3d": Benchmark(
        "fidelity3d.py", ("--out", f"{R}/fidelity3d.json"), ("fidelity3d.json", "fidelity3d_a2.png"), 60
    ),
    "emulator": Benchmark(
        "emulator.py",
        ("--study", "out/sobol_n128_r4", "--out", f"{R}/emulator.json"),
        ("emulator.json", "emulator.png"),
        5,
    ),
    "degenerate_reference": Benchmark(
        "degenerate_reference.py", ("--out", f"{R}/degenerate_reference.json"), ("degenerate_reference.json",), 2
    ),
    "label_scene": Benchmark("label_scene.py", ("--out", f"{R}/label_scene.json"), ("label_scene.json",), 1),
    "fit_residual": Benchmark("fit_residual.py", ("--out", f"{R}/fit_residual.json"), ("fit_residual.json",), 25),
    "emulated_coverage": Benchmark(
        "emulated_coverage.py", ("--out", f"{R}/emulated_coverage.json"), ("emulated_coverage.json",), 8
    ),
    "readings": Benchmark("readings.py", ("--out", f"{R}/readings.json"), ("readings.json",), 90),
    "adaptive_sobol": Benchmark(
        "adaptive_sobol.py", ("--out", f"{R}/adaptive_sobol.json"), ("adaptive_sobol.json", "adaptive_sobol.png"), 120
    ),
    "own_study": Benchmark("own_study.py", ("--out", f"{R}/own_study.json"), ("own_study.json", "own_study.png"), 25),
    "mechanisms_study": Benchmark(
        "own_study.py",
        ("--design", "docs/designs/mechanisms.toml", "--study", "out/mechanisms", "--N", "16", "--train-N", "8")
        + ("--out", f"{R}/mechanisms_study.json"),
        ("mechanisms_study.json", "mechanisms_study.png"),
        15,
    ),
    "compile_cache": Benchmark("compile_cache.py", ("--out", f"{R}/compile_cache.json"), ("compile_cache.json",), 3),
    "compiled_code": Benchmark("compiled_code.py", ("--out", f"{R}/compiled_code.json"), ("compiled_code.json",), 15),
    "dask_overhead": Benchmark("dask_overhead.py", ("--out", f"{R}/dask_overhead.json"), ("dask_overhead.json",), 4),
    "posterior": Benchmark(
        "posterior.py", ("--out", f"{R}/posterior.json"), ("posterior.json", "posterior_coverage.png"), 15
    ),
    "scaling3d": Benchmark("scaling3d.py", ("--out", f"{R}/scaling3d.json"), ("scaling3d.json",), 40),
    "kernel_speed": Benchmark("kernel_speed.py", ("--out", f"{R}/kernel_speed.json"), ("kernel_speed.json",), 50),
    "tissue_equilibrium": Benchmark(
        "tissue_equilibrium.py", ("--out", f"{R}/tissue_equilibrium.json"), ("tissue_equilibrium.json",), 2
    ),
    "mechanism_cost": Benchmark(
        "mechanism_cost.py", ("--out", f"{R}/mechanism_cost.json"), ("mechanism_cost.json",), 10
    ),
}
"""Every benchmark that writes a result, in the order they run. ``benchmarks/numpy_baseline.py``
is not one (batch_throughput times it; run alone it prints a demonstration). ``fidelity`` makes
the 91-cell Sobol study ``out/sobol_n128_r4`` that ``emulator`` and ``adaptive_sobol`` read, and
the plane's Table B.1 record that ``fidelity3d`` sets beside space;
``results/g_before_fast_path.json`` holds g of an older version of the code and is kept as it is."""

NOT_BENCHMARKS = {"__init__.py", "common.py", "tables.py", "run_all.py", "numpy_baseline.py"}


def unregistered() -> list[str]:
    """Scripts in ``benchmarks/`` that are in neither :data:`BENCHMARKS` nor :data:`NOT_BENCHMARKS`."""
    known = {b.script for b in BENCHMARKS.values()} | NOT_BENCHMARKS
    return sorted(p.name for p in HERE.glob("*.py") if p.name not in known)


def listing(names) -> str:
    lines = []
    for name in names:
        b = BENCHMARKS[name]
        lines.append(
            f"{name:<17} ~{b.minutes:g} min  python -m {b.module} {' '.join(b.args)}\n"
            f"{'':<17} writes {', '.join(b.writes)}"
        )
    lines.append(f"{'tables':<17} seconds  python -m benchmarks.tables  (the docs' tables from the JSON)")
    lines.append(f"in all ~{sum(BENCHMARKS[n].minutes for n in names):g} min")
    missing = unregistered()
    if missing:
        lines.append("not run by run_all (add them to BENCHMARKS): " + ", ".join(missing))
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--only",
        action="append",
        choices=list(BENCHMARKS),
        metavar="NAME",
        help=f"run only this benchmark (repeatable): {', '.join(BENCHMARKS)}",
    )
    ap.add_argument(
        "--list", action="store_true", help="list the benchmarks, their commands and durations; run nothing"
    )
    ap.add_argument("--no-tables", action="store_true", help="leave the docs' tables as they are")
    args = ap.parse_args(argv)
    names = [n for n in BENCHMARKS if not args.only or n in args.only]
    if args.list:
        print(listing(names))
        return 0
    failed = []
    try:
        for name in names:
            b = BENCHMARKS[name]
            print(f"== {name}: {' '.join(b.command()[1:])} (~{b.minutes:g} min)", flush=True)
            t0 = time.perf_counter()
            rc = subprocess.run(b.command(), cwd=ROOT).returncode
            print(f"== {name}: exit {rc} after {(time.perf_counter() - t0) / 60:.1f} min", flush=True)
            if rc:
                failed.append(name)
        if not args.no_tables:
            subprocess.run([sys.executable, "-m", "benchmarks.tables"], cwd=ROOT, check=False)
    except KeyboardInterrupt:
        print("run_all: interrupted", file=sys.stderr)
        return 130
    if failed:
        print(f"run_all: failed: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
