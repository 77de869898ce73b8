"""jaxpd: a JAX-vectorised, differentiable peridynamic agent-based model of cell death and
tissue shrinkage (Lejeune et al.).

Importing jaxpd turns on JAX's 64-bit mode for the whole process (``jax_enable_x64``): the
model's default precision is float64, which its tolerance needs (float32 cannot reach
``tol = 1e-7``; see the accuracy table of docs/accuracy.md). Arrays your own JAX code creates without a
dtype are then float64 too; ``Settings(dtype="float32")`` still runs a simulation in float32.
Nothing else is changed globally: matplotlib's backend is left alone (pictures are drawn on
``matplotlib.figure.Figure`` objects, which need no backend)."""

import jax

from .version import __version__  # noqa: F401 (the package's version)

# Physics defaults to float64 (Settings.dtype), process-wide (see the docstring); float32 remains
# available per simulation.
jax.config.update("jax_enable_x64", True)

from .checks import ParameterError  # noqa: E402
from .model.packing import hex_lattice  # noqa: E402
from .model.packing3d import fcc_ball  # noqa: E402
from .model.params import Material, MaterialParams, Params, Settings  # noqa: E402
from .model.scene import Noise, draw_noise, load_scene, save_scene  # noqa: E402
from .model.status import Status  # noqa: E402
from .solve.batch import design_jobs, noises_for_seeds, simulate_batch  # noqa: E402
from .solve.driver import BatchResult, Result, run_jobs, simulate  # noqa: E402
from .studies.adaptive import AdaptiveStudy, run_adaptive_study  # noqa: E402
from .studies.design import TABLE1, Design  # noqa: E402
from .studies.design_file import load_design  # noqa: E402
from .studies.runner import RunOptions, StudyResult, run_study  # noqa: E402
from .studies.sobol_study import SobolStudy, run_sobol_study, salib_model  # noqa: E402
from .studies.sweeps import Sweep, sweep  # noqa: E402

__all__ = [
    "Material",
    "MaterialParams",
    "ParameterError",
    "Params",
    "Settings",
    "Noise",
    "draw_noise",
    "hex_lattice",
    "fcc_ball",
    "load_scene",
    "save_scene",
    "BatchResult",
    "Result",
    "run_jobs",
    "simulate",
    "simulate_batch",
    "noises_for_seeds",
    "design_jobs",
    "Status",
    "salib_model",
    # studies: the design, the run knobs and the entry points, each named after what it returns
    "Design",
    "TABLE1",
    "load_design",
    "RunOptions",
    "run_study",
    "StudyResult",
    "run_sobol_study",
    "SobolStudy",
    "run_adaptive_study",
    "AdaptiveStudy",
    "sweep",
    "Sweep",
]
