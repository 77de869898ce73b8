"""What every benchmark records about the machine it ran on."""

import os
import platform
from pathlib import Path

import jax


def machine() -> dict:
    """CPU model and counts (all and usable), uname, Python version and the JAX devices."""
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
        "processor": platform.processor(), "cpu_model": model, "uname": platform.uname()._asdict(),
        "cpu_count": os.cpu_count(), "cpus_usable": usable, "python": platform.python_version(),
        "jax_devices": [str(d) for d in jax.devices()],
    }
