"""Files written atomically (write to a temporary file, then rename), so a crash never leaves
a half-written result behind. Files get the permissions an ordinary ``open`` would give them
(``0666`` less the umask), not the private ``0600`` of a temporary file."""

from __future__ import annotations

import contextlib
import json
import os
import socket
import tempfile
import time
from pathlib import Path

import numpy as np

__all__ = ["write_json", "write_npz", "to_jsonable", "atomic_path", "save_figure", "check_output_dir", "ChunkClaim"]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _temporary(path: Path) -> str:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp" + path.suffix)
    os.close(fd)
    os.chmod(tmp, 0o666 & ~_umask())
    return tmp


@contextlib.contextmanager
def atomic_path(path):
    """Yield a temporary file name next to ``path`` for a writer that wants a name (matplotlib,
    Pillow); on success it replaces ``path`` in one rename, on any error it is removed."""
    path = Path(path)
    tmp = _temporary(path)
    try:
        yield tmp
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _atomic(path, write):
    path = Path(path)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            write(f)
    return path


def save_figure(fig, path, **kwargs):
    """``fig.savefig`` into ``path`` atomically (the format from ``path``'s suffix)."""
    path = Path(path)
    fmt = kwargs.pop("format", path.suffix.lstrip(".") or "png")
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=fmt, **kwargs)
    return path


def check_output_dir(path, name: str = "out") -> Path:
    """Create the output folder ``path`` and make sure a file can be written there, before any
    work starts. Raises :class:`jaxpd.model.params.ParameterError` naming ``name`` when it cannot."""
    from .checks import ParameterError

    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ParameterError(f"--{name} {path} is a file, not a folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=path, prefix=".write-test.")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise ParameterError(f"--{name} {path} cannot be written to ({exc.strerror or exc})") from None
    return path


def to_jsonable(obj):
    """Arrays and NumPy scalars to lists and floats; non-finite floats to ``None``."""
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if hasattr(obj, "shape") and getattr(obj, "shape", None) != ():
        return to_jsonable(np.asarray(obj).tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)) or hasattr(obj, "dtype"):
        value = np.asarray(obj).item()
        if isinstance(value, float) and not np.isfinite(value):
            return None
        return value
    return obj


def write_json(path, obj):
    data = (json.dumps(to_jsonable(obj), indent=2) + "\n").encode()
    return _atomic(path, lambda f: f.write(data))


def write_npz(path, **arrays):
    return _atomic(path, lambda f: np.savez(f, **arrays))


class ChunkClaim:
    """An atomic claim on one piece of work (a study's chunk) by one process, so that processes
    sharing a folder (without ``jax.distributed``) help each other instead of repeating work: the
    claim file (``chunk_XXXXX.claim``) is created with ``O_CREAT | O_EXCL`` (one winner) and holds the
    claimant's host, pid and time. A claim expires when its process is gone (same host) or when
    it is older than ``timeout`` seconds (any host), so a crash never blocks a chunk for good;
    it is removed when the chunk is written or the process stops."""

    def __init__(self, path: Path, timeout: float):
        self.path, self.timeout, self.held = path, float(timeout), False

    def _stale(self) -> bool:
        try:
            info = json.loads(self.path.read_text())
            age = time.time() - float(info["time"])
            if info.get("host") == socket.gethostname():
                try:
                    os.kill(int(info["pid"]), 0)
                except ProcessLookupError:
                    return True
                except PermissionError:
                    pass
            return age > self.timeout
        except FileNotFoundError:
            return True
        except Exception:  # unreadable (a crash while writing it): judge by the file's age
            try:
                return time.time() - self.path.stat().st_mtime > min(self.timeout, 60.0)
            except FileNotFoundError:
                return True

    def take(self) -> bool:
        """Claim the chunk; ``False`` if another live process holds it."""
        for _ in range(2):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                if not self._stale():
                    return False
                try:
                    self.path.unlink()
                except FileNotFoundError:
                    pass
                continue
            with os.fdopen(fd, "w") as f:
                json.dump({"host": socket.gethostname(), "pid": os.getpid(), "time": time.time()}, f)
            self.held = True
            return True
        return False

    def release(self) -> None:
        if self.held:
            self.held = False
            try:
                self.path.unlink()
            except FileNotFoundError:
                pass
