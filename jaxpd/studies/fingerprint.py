"""The one cache-key scheme: what makes stored results belong to a computation.

A key hashes the physics code (:func:`code_hash`: every module of :mod:`jaxpd.model` and
:mod:`jaxpd.solve`, the only packages that decide a simulation's numbers), jaxpd's version and
the computation's own parts (arrays by dtype, shape and bytes; anything else by ``repr``). The
studies' checkpoints (:func:`jaxpd.studies.runner.run_study`), the sweeps' caches and the
benchmarks' caches are all keyed by :func:`fingerprint`, so an edit to the physics makes every
old result foreign, and an edit anywhere else (studies, inference, figures, command line) keeps
them.
"""

from __future__ import annotations

import functools
import hashlib
from pathlib import Path

import numpy as np

from ..version import __version__

__all__ = ["physics_modules", "code_hash", "fingerprint", "checksum"]

_PHYSICS_PACKAGES = ("model", "solve")
_ROOT = Path(__file__).resolve().parent.parent


def physics_modules() -> list[Path]:
    """The package's source files that decide a simulation's numbers (sorted): every ``*.py`` of
    the folders :data:`_PHYSICS_PACKAGES`."""
    return sorted(p for name in _PHYSICS_PACKAGES for p in (_ROOT / name).rglob("*.py"))


@functools.lru_cache(maxsize=None)
def code_hash() -> str:
    """SHA-256 of the physics modules (:func:`physics_modules`), paths and contents. Read once
    per process, so it describes the code this process runs even if the files are edited
    meanwhile."""
    h = hashlib.sha256()
    for path in physics_modules():
        h.update(path.relative_to(_ROOT).as_posix().encode() + b"\0")
        h.update(path.read_bytes())
    return h.hexdigest()


def _update(h, part) -> None:
    if isinstance(part, np.ndarray):
        a = np.ascontiguousarray(part)
        h.update(str(a.dtype).encode() + str(a.shape).encode() + a.tobytes())
    else:
        h.update(repr(part).encode())
    h.update(b"\0")


def fingerprint(*parts) -> str:
    """The key of a computation: SHA-256 of :func:`code_hash`, jaxpd's version and ``parts``
    (NumPy arrays by dtype, shape and bytes, so pass arrays in the dtype that defines them;
    everything else by ``repr``: numbers, strings, :class:`jaxpd.Settings`)."""
    h = hashlib.sha256(code_hash().encode())
    for part in (__version__, *parts):
        _update(h, part)
    return h.hexdigest()


def checksum(arrays: dict) -> str:
    """SHA-256 of named arrays (sorted by name): a stored chunk's proof that it is whole."""
    h = hashlib.sha256()
    for key in sorted(arrays):
        h.update(key.encode())
        _update(h, np.asarray(arrays[key]))
    return h.hexdigest()
