"""What the benchmark scripts share: the provenance every result carries (:func:`provenance`:
machine, load, versions, the command and the code that ran), the ``--out`` option, timings, JSON
writing (every script writes its JSON through :func:`write_record`), markdown tables and the
missing numbers of JSON (``null``) read back as NaN.

A script runs from the repository root as ``python -m benchmarks.NAME``, which puts the root
first on ``sys.path``: the scripts import each other as the package ``benchmarks`` and jaxpd as
the checkout's (before any installed copy), so a script measures the code beside it. jax and
jaxpd are imported only where used, so :mod:`benchmarks.tables` (the docs' tables from the
JSON) starts without them.
"""

from __future__ import annotations

import functools
import math
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"

__all__ = [
    "ROOT",
    "RESULTS",
    "PROVENANCE",
    "machine",
    "versions",
    "load_average",
    "command",
    "code",
    "provenance",
    "add_out",
    "write_record",
    "timings",
    "number",
    "fmt",
    "markdown_table",
]

PROVENANCE = (
    "machine",
    "load_average",
    "jax_version",
    "jaxlib_version",
    "numpy_version",
    "jaxpd_version",
    "jax_enable_x64",
    "command",
    "code",
)
"""The keys of :func:`provenance`, in every record :func:`write_record` writes."""


def machine() -> dict:
    """CPU model and counts (all and usable), uname, Python version and the JAX devices."""
    import jax

    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        usable = os.cpu_count()
    model = ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "processor": platform.processor(),
        "cpu_model": model,
        "uname": platform.uname()._asdict(),
        "cpu_count": os.cpu_count(),
        "cpus_usable": usable,
        "python": platform.python_version(),
        "jax_devices": [str(d) for d in jax.devices()],
    }


def versions() -> dict:
    """Versions of jax, jaxlib, numpy and jaxpd."""
    import importlib.metadata

    import jax
    import numpy as np

    import jaxpd

    try:
        jaxlib = importlib.metadata.version("jaxlib")
    except importlib.metadata.PackageNotFoundError:  # pragma: no cover
        jaxlib = None
    return {
        "jax_version": jax.__version__,
        "jaxlib_version": jaxlib,
        "numpy_version": np.__version__,
        "jaxpd_version": getattr(jaxpd, "__version__", None),
    }


def load_average() -> list | None:
    """The 1, 5 and 15 minute load averages (rounded), or ``None`` where there are none."""
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:  # pragma: no cover
        return None


def command(argv=None) -> str:
    """The command line that ran this script (``argv``: its arguments, default ``sys.argv[1:]``):
    ``python -m benchmarks.NAME …`` for a module run so, else ``python PATH …``."""
    spec = getattr(sys.modules.get("__main__"), "__spec__", None)
    args = sys.argv[1:] if argv is None else [str(a) for a in argv]
    if spec is not None and spec.name:
        return " ".join(["python", "-m", spec.name, *args])
    script = Path(sys.argv[0]).resolve()
    try:
        script = script.relative_to(ROOT)
    except ValueError:
        pass
    return " ".join(["python", script.as_posix(), *args])


def _git(*args) -> str:
    try:
        return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True, timeout=10).stdout
    except (OSError, subprocess.SubprocessError):  # pragma: no cover - no git
        return ""


@functools.lru_cache(maxsize=None)
def code() -> dict:
    """Which code ran: ``physics_sha256``, :func:`jaxpd.studies.fingerprint.code_hash` (the physics
    modules, the hash every cache key of the benchmarks and studies is built on), the checkout's
    git ``commit`` and its ``uncommitted_paths`` (``""`` and ``[]`` without git). Read once per
    process, like the code hash, so every record of one run names the same code."""
    from jaxpd.studies.fingerprint import code_hash

    dirty = [line[3:] for line in _git("status", "--porcelain").splitlines() if line.strip()]
    return {"physics_sha256": code_hash(), "commit": _git("rev-parse", "HEAD").strip(), "uncommitted_paths": dirty}


def provenance(argv=None) -> dict:
    """What every result records besides its numbers (the keys :data:`PROVENANCE`): ``machine``,
    the ``load_average`` when it is written, the versions, ``jax_enable_x64`` (whether float64 is
    on), ``command`` and the ``code`` that ran (:func:`code`)."""
    import jax

    return {
        "machine": machine(),
        "load_average": load_average(),
        **versions(),
        "jax_enable_x64": bool(jax.config.jax_enable_x64),
        "command": command(argv),
        "code": code(),
    }


def add_out(parser, default: str, help: str = "JSON output") -> None:
    """The ``--out`` option every benchmark takes: default ``benchmarks/results/<default>``."""
    parser.add_argument("--out", type=Path, default=RESULTS / default, help=f"{help} (default results/{default})")


def write_record(path, record: dict, argv=None) -> Path:
    """``record`` with its :func:`provenance` (the record's own keys win) written atomically as JSON
    (NaN becomes ``null``, arrays lists: :func:`jaxpd.io.write_json`). The one way a benchmark
    writes its JSON, so every result carries the same provenance."""
    from jaxpd.io import write_json

    path = write_json(path, provenance(argv) | record)
    print(f"wrote {path}", flush=True)
    return path


def timings(fn, repeats: int, *args) -> list[float]:
    """Wall seconds of ``repeats`` calls of ``fn(*args)``, each waited for (``jax.block_until_ready``);
    the caller compiles (warms up) first."""
    import jax

    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        out.append(time.perf_counter() - t0)
    return out


def number(x) -> float:
    """A number read from a result's JSON: ``None`` (what NaN is written as) back to NaN."""
    return math.nan if x is None else float(x)


def fmt(x, spec: str = ".2f", missing: str = "–") -> str:
    """``x`` formatted with ``spec``; ``missing`` for ``None`` and NaN."""
    x = number(x)
    return missing if not math.isfinite(x) else format(x, spec)


def markdown_table(header, rows) -> str:
    """A markdown table: ``header`` (cells) then ``rows`` (lists of cells, ``""`` an empty one)."""

    def line(cells):
        return "|" + "|".join(f" {c} " if str(c) else " " for c in cells) + "|"

    return "\n".join([line(header), line(["---"] * len(header))] + [line(r) for r in rows])
