"""jaxpd: a JAX-vectorised, differentiable peridynamic agent-based model of cell death and
tissue shrinkage (Lejeune et al.)."""

import jax

__version__ = "0.1.0"

# Physics defaults to float64 (Settings.dtype); float32 remains available per simulation.
jax.config.update("jax_enable_x64", True)

from .params import Material, ParameterError, Params, Settings  # noqa: E402
from .scene import Noise, draw_noise, hex_lattice, load_scene, save_scene  # noqa: E402
from .simulate import BatchResult, Result, run_jobs, simulate  # noqa: E402
from .batch import noises_for_seeds, simulate_batch  # noqa: E402
from .status import Status  # noqa: E402

__all__ = [
    "Material", "ParameterError", "Params", "Settings", "Noise", "draw_noise", "hex_lattice",
    "load_scene", "save_scene", "BatchResult", "Result", "run_jobs", "simulate", "simulate_batch", "noises_for_seeds", "Status",
]
