"""The compiled programs of a process: kept within a bound in memory, and kept on disk between
processes.

**The bound.** Every new scene shape (cell count, dimension, neighbour slots) compiles new
programs, and JAX keeps each one, with its code mapped into the process, for the life of the
process: 400 to 2,300 memory maps per shape. At the kernel's ``vm.max_map_count`` (65,530 on
most Linux machines) LLVM cannot map the next program and the process aborts (exit 134, no
Python exception). So before each run :func:`bound_compiled` counts the process's maps and,
past :func:`maps_limit`, drops every compiled program (``jax.clear_caches()``): the next run
compiles what it needs again (from the persistent cache below where that is on), and the maps
and the memory they hold stay flat however many shapes a study, a sweep, a notebook or a Dask
worker meets. ``JAXPD_MAX_MAPS`` sets the limit (a count, or ``off``); where the process has no
``/proc/self/maps`` (macOS, Windows) there is nothing to count and the bound is off.

**The persistent cache.** :func:`use_compile_cache` turns on JAX's persistent compilation
cache, so that a fresh process (the second ``jaxpd simulate``, a new Dask worker) reads the
programs an earlier one compiled instead of compiling them again. The command line and the
studies' Dask workers call it when they start; ``import jaxpd`` does not (a program of your own
chooses: call it before the first simulation). ``JAXPD_COMPILE_CACHE`` moves the folder
(a path) or turns the cache off (``off``); by default it is ``$XDG_CACHE_HOME/jaxpd/jax`` or
``~/.cache/jaxpd/jax``. JAX writes each entry to a temporary file and renames it into place, so
several processes can share the folder."""

from __future__ import annotations

import os
from pathlib import Path

import jax

from ..checks import ParameterError

__all__ = ["bound_compiled", "maps_limit", "memory_maps", "use_compile_cache"]

MAPS_ENV = "JAXPD_MAX_MAPS"
CACHE_ENV = "JAXPD_COMPILE_CACHE"
DEFAULT_MAPS = 20_000
"""The default limit: a third of the usual ``vm.max_map_count`` (65,530), so that the maps of
one more run (at most ~2,300 for a 3-D scene with four slot counts) and of the rest of the
process (~600 for JAX itself) stay far from it."""


def memory_maps() -> int | None:
    """The memory maps of this process (lines of ``/proc/self/maps``), or ``None`` where that
    file does not exist."""
    try:
        with open("/proc/self/maps", "rb") as f:
            return sum(1 for _ in f)
    except OSError:
        return None


def maps_limit() -> int | None:
    """The maps count past which :func:`bound_compiled` drops the compiled programs: ``JAXPD_MAX_MAPS``
    (an integer >= 0, where 0 drops them before every run; or ``off``: ``None``, no bound), by default the smaller of
    :data:`DEFAULT_MAPS` and half of the kernel's ``vm.max_map_count``."""
    text = os.environ.get(MAPS_ENV, "").strip()
    if text.lower() == "off":
        return None
    if text:
        if not text.isdigit():
            raise ParameterError(f"{MAPS_ENV} must be an integer >= 0 or 'off', got {text!r}")
        return int(text)
    try:
        kernel = int(Path("/proc/sys/vm/max_map_count").read_text())
    except (OSError, ValueError):
        return DEFAULT_MAPS
    return min(DEFAULT_MAPS, kernel // 2)


_LEFT = {"maps": 0}
"""The maps count just after the last drop: what dropping could not free (other libraries' code,
programs still in use)."""


def bound_compiled() -> bool:
    """Drop every compiled program (``jax.clear_caches()``) when this process's memory maps
    are past :func:`maps_limit` and have grown by more than ``min(limit, 5000)`` since the last
    drop (so that a process whose other maps alone pass the limit does not recompile every
    run); call it between runs, outside any trace. Returns whether it dropped them."""
    limit = maps_limit()
    count = memory_maps() if limit is not None else None
    if count is None or count <= max(limit, _LEFT["maps"] + min(limit, 5000)):
        return False
    jax.clear_caches()
    _LEFT["maps"] = memory_maps() or 0
    return True


def cache_folder() -> Path | None:
    """The folder of the persistent compilation cache: ``JAXPD_COMPILE_CACHE`` (a path, or ``off``:
    ``None``), by default ``$XDG_CACHE_HOME/jaxpd/jax`` or ``~/.cache/jaxpd/jax``."""
    text = os.environ.get(CACHE_ENV, "").strip()
    if text.lower() == "off":
        return None
    if text:
        return Path(text).expanduser()
    base = os.environ.get("XDG_CACHE_HOME", "").strip() or Path.home() / ".cache"
    return Path(base) / "jaxpd" / "jax"


def use_compile_cache() -> Path | None:
    """Turn on JAX's persistent compilation cache in :func:`cache_folder` for this process, for
    every program however small or quick to compile (a simulation's programs take 0.01 to a few
    seconds each). A cache folder JAX was already given (``JAX_COMPILATION_CACHE_DIR``,
    ``jax.config``) is kept. Call it before the first compile. Returns the folder in use, or
    ``None`` when the cache is off."""
    if jax.config.jax_compilation_cache_dir:
        return Path(jax.config.jax_compilation_cache_dir)
    folder = cache_folder()
    if folder is None:
        return None
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:  # a read-only home: run without the cache rather than refuse the command
        return None
    jax.config.update("jax_compilation_cache_dir", str(folder))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", -1)  # -1: no size floor, and none imposed
    return folder
