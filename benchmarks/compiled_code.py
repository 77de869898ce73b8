"""What a process's compiled programs cost, and what the bound and the persistent cache of
:mod:`jaxpd.solve.compiled` save:

1. **maps and RSS over many scene sizes in one process**: one tiny 2-D simulation of each of
   ``--sizes`` cell counts (7, 8, …; each count compiles its own programs), the memory maps and
   the resident memory after each, in a process with the bound off (``JAXPD_MAX_MAPS=off``:
   the code before the bound) and in one with the default bound, one after the other in this run;
2. **the first and second ``jaxpd simulate``** of the default scene (91 cells) in fresh
   processes sharing a new, empty cache folder (``JAXPD_COMPILE_CACHE``): the first fills it
   (cold), the second reads it (warm); beside them a run with the cache off, and ``jaxpd --help``;
3. **compiles per simulation**: the programs one ``jaxpd simulate`` compiles (``jax_log_compiles``,
   cache off), by name.

Run ``python -m benchmarks.compiled_code`` (~15 min on 2 idle cores; run nothing else meanwhile:
the walls are timings). ``--sizes 3 --rounds 1`` checks the script in ~2 min. Writes
``benchmarks/results/compiled_code.json`` (or ``--out``).
"""

from __future__ import annotations

if __name__ == "__main__" and not __package__:  # run as a file: its imports name the package
    raise SystemExit("run it from the repository root as: python -m benchmarks.compiled_code")

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

from benchmarks.common import ROOT, add_out, load_average, write_record

SIZES = r"""
import json, sys, time
import numpy as np
from jaxpd import Params, Settings, draw_noise, hex_lattice, simulate
from jaxpd.solve.compiled import memory_maps

def rss_mb():
    for line in open("/proc/self/status"):
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024

points = np.asarray(hex_lattice(5))
rows = []
for n in map(int, sys.argv[1].split(",")):
    t0 = time.perf_counter()
    noise = draw_noise(seed=0, n_cells=n, d=0.3)
    simulate(Params(delta=1.08, alpha=0.9, beta=0.5), noise, Settings(max_iterations=2000), positions=points[:n])
    rows.append({"cells": n, "maps": memory_maps(), "rss_mb": rss_mb(), "seconds": time.perf_counter() - t0})
print(json.dumps(rows))
"""

COMPILES = r"""
import collections, json, logging, re, sys
import jax
jax.config.update("jax_log_compiles", True)
names = []

class Count(logging.Handler):
    def emit(self, record):
        found = re.search(r"Finished XLA compilation of (\S+)", record.getMessage())
        if found:
            names.append(found.group(1))

logging.getLogger("jax").addHandler(Count())
from jaxpd.cli import main
rc = main(["simulate", "--out", sys.argv[1]])
print(json.dumps({"rc": rc, "compiles": len(names), "programs": collections.Counter(names)}))
"""


def _env(**extra) -> dict:
    """This process's environment with the checkout first on the path, JAX's own cache
    variables removed, and ``extra`` (``None`` removes a variable)."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_COMPILATION_CACHE")}
    env["PYTHONPATH"] = str(ROOT)
    for key, value in extra.items():
        env.pop(key, None) if value is None else env.__setitem__(key, value)
    return env


def _child(args: list, env: dict, cwd: str) -> tuple[str, float]:
    """Run ``python ARGS`` in a fresh process: its last stdout line and its wall seconds."""
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, *args], env=env, capture_output=True, text=True, check=False, cwd=cwd)
    wall = time.perf_counter() - t0
    if out.returncode != 0:
        raise SystemExit(f"{' '.join(args[:2])} failed (exit {out.returncode}):\n{out.stderr[-3000:]}")
    return (out.stdout.strip().splitlines() or [""])[-1], wall


def maps_over_sizes(n_sizes: int, tmp: str) -> dict:
    """Part 1: per mode (bound off, bound on), the rows of :data:`SIZES` over ``n_sizes`` counts."""
    sizes = ",".join(str(n) for n in range(7, 7 + n_sizes))
    modes = {"bound off": "off", "bound on": None}
    out = {}
    for mode, limit in modes.items():
        line, _ = _child(["-c", SIZES, sizes], _env(JAXPD_MAX_MAPS=limit, JAXPD_COMPILE_CACHE="off"), tmp)
        out[mode] = json.loads(line)
    return out


def command_line(rounds: int, tmp: str) -> dict:
    """Part 2: walls of ``jaxpd --help`` and of ``jaxpd simulate`` with the cache off, cold and warm."""
    runs = {"help": [], "cache off": [], "cold cache": [], "warm cache": []}
    simulate = ["-m", "jaxpd.cli", "simulate", "--out"]
    for r in range(rounds):
        runs["help"].append(_child(["-m", "jaxpd.cli", "--help"], _env(), tmp)[1])
        runs["cache off"].append(_child([*simulate, f"{tmp}/off{r}"], _env(JAXPD_COMPILE_CACHE="off"), tmp)[1])
        cache = tempfile.mkdtemp(dir=tmp)
        for kind in ("cold cache", "warm cache"):
            runs[kind].append(_child([*simulate, f"{tmp}/{kind[:4]}{r}"], _env(JAXPD_COMPILE_CACHE=cache), tmp)[1])
    return runs


def compiles(tmp: str) -> dict:
    """Part 3: the programs one ``jaxpd simulate`` of the default scene compiles (cache off)."""
    line, _ = _child(["-c", COMPILES, f"{tmp}/compiles"], _env(JAXPD_COMPILE_CACHE="off"), tmp)
    return json.loads(line)


def _print(record: dict) -> None:
    print(f"{'cells':>6}" + "".join(f"{m + ' maps':>16}{m + ' RSS MB':>18}" for m in record["maps"]))
    rows = zip(*record["maps"].values())
    for pair in rows:
        print(f"{pair[0]['cells']:>6}" + "".join(f"{r['maps']:>16}{r['rss_mb']:>18.0f}" for r in pair))
    for kind, walls in record["command_line"].items():
        print(f"{kind:<12} median wall {record['command_line_median'][kind]:.2f} s over {len(walls)}")
    print(f"compiles of one jaxpd simulate: {record['compiles']['compiles']} {record['compiles']['programs']}")


def main(argv=None):
    import numpy as np

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--sizes", type=int, default=60, help="distinct scene sizes of part 1 (default 60)")
    p.add_argument("--rounds", type=int, default=3, help="rounds of part 2, each with a new cache (default 3)")
    add_out(p, "compiled_code.json")
    args = p.parse_args(argv)
    load_before = load_average()
    with tempfile.TemporaryDirectory() as tmp:
        maps = maps_over_sizes(args.sizes, tmp)
        runs = command_line(args.rounds, tmp)
        counted = compiles(tmp)
    record = {
        "sizes": args.sizes,
        "rounds": args.rounds,
        "maps": maps,
        "command_line": runs,
        "command_line_median": {k: float(np.median(v)) for k, v in runs.items()},
        "compiles": counted,
        "load_before": load_before,
        "load_after": load_average(),
    }
    write_record(args.out, record)
    _print(record)


if __name__ == "__main__":
    main()
