"""jaxpd: a JAX-vectorised, differentiable peridynamic agent-based model of cell death and
tissue shrinkage (Lejeune et al.)."""

import jax

# Physics defaults to float64 (Settings.dtype); float32 remains available per simulation.
jax.config.update("jax_enable_x64", True)

from .params import Material, ParameterError, Params, Settings  # noqa: E402
from .scene import Noise, draw_noise, hex_lattice, load_scene, save_scene  # noqa: E402
from .simulate import Result, run_jobs, simulate  # noqa: E402
from .status import Status  # noqa: E402

__all__ = [
    "Material", "ParameterError", "Params", "Settings", "Noise", "draw_noise", "hex_lattice",
    "load_scene", "save_scene", "Result", "run_jobs", "simulate", "Status",
]
