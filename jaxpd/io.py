"""Files written atomically (write to a temporary file, then rename), so a crash never leaves
a half-written result behind."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["write_json", "write_npz", "to_jsonable"]


def _atomic(path, write):
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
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
