"""jaxpd: a JAX-vectorised, differentiable peridynamic agent-based model of cell death and
tissue shrinkage (Lejeune et al.).

Importing jaxpd turns on JAX's 64-bit mode for the whole process (``jax_enable_x64``): the
model's default precision is float64, which its tolerance needs (float32 cannot reach
``tol = 1e-7``; see the accuracy table of docs/accuracy.md). Arrays your own JAX code creates without a
dtype are then float64 too; ``Settings(dtype="float32")`` still runs a simulation in float32.
Nothing else is changed globally: matplotlib's backend is left alone (pictures are drawn on
``matplotlib.figure.Figure`` objects, which need no backend).

The names below are loaded when first used (PEP 562), so ``import jaxpd`` and the command line's
parser do not pay for importing JAX: ``jaxpd.simulate`` and ``from jaxpd import simulate`` work
as before. When JAX is not imported yet, 64-bit mode is turned on through ``JAX_ENABLE_X64=1``
in this process's environment, which JAX reads when it is imported (so processes this one
starts inherit it); when JAX is already imported, its config is updated at once."""

import importlib
import os
import sys
from typing import TYPE_CHECKING

from .version import __version__  # noqa: F401 (the package's version)

if TYPE_CHECKING:  # the same names as _HOMES, for readers of the source (type checkers, the API reference)
    from .checks import ParameterError
    from .model.labels import scene_from_labels
    from .model.packing import hex_lattice
    from .model.packing3d import fcc_ball
    from .model.params import Material, MaterialParams, Params, Settings
    from .model.scene import Noise, draw_noise, load_scene, save_scene
    from .model.status import Status
    from .solve.batch import design_jobs, noises_for_seeds, simulate_batch
    from .solve.driver import BatchResult, Result, run_jobs, simulate
    from .studies.adaptive import AdaptiveStudy, run_adaptive_study
    from .studies.design import TABLE1, Design
    from .studies.design_file import load_design
    from .studies.runner import RunOptions, StudyResult, run_study
    from .studies.sobol_study import SobolStudy, run_sobol_study, salib_model
    from .studies.sweeps import Sweep, sweep

if sys.modules.get("jax") is not None:
    sys.modules["jax"].config.update("jax_enable_x64", True)
else:  # JAX reads its flags from the environment when it is first imported: float64 before any array exists
    os.environ["JAX_ENABLE_X64"] = "1"

_HOMES = {
    "ParameterError": ".checks",
    "hex_lattice": ".model.packing",
    "fcc_ball": ".model.packing3d",
    "Material": ".model.params",
    "MaterialParams": ".model.params",
    "Params": ".model.params",
    "Settings": ".model.params",
    "Noise": ".model.scene",
    "draw_noise": ".model.scene",
    "load_scene": ".model.scene",
    "save_scene": ".model.scene",
    "Status": ".model.status",
    "design_jobs": ".solve.batch",
    "noises_for_seeds": ".solve.batch",
    "simulate_batch": ".solve.batch",
    "BatchResult": ".solve.driver",
    "Result": ".solve.driver",
    "run_jobs": ".solve.driver",
    "simulate": ".solve.driver",
    "AdaptiveStudy": ".studies.adaptive",
    "run_adaptive_study": ".studies.adaptive",
    "TABLE1": ".studies.design",
    "Design": ".studies.design",
    "load_design": ".studies.design_file",
    "RunOptions": ".studies.runner",
    "StudyResult": ".studies.runner",
    "run_study": ".studies.runner",
    "SobolStudy": ".studies.sobol_study",
    "run_sobol_study": ".studies.sobol_study",
    "salib_model": ".studies.sobol_study",
    "Sweep": ".studies.sweeps",
    "sweep": ".studies.sweeps",
    "scene_from_labels": ".model.labels",
}
"""Each public name and the module it lives in."""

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
    "scene_from_labels",
]


_SUBPACKAGES = ("checks", "io", "model", "solve", "figures", "studies", "inference", "cli", "experimental")


def __getattr__(name: str):
    """A public name, imported from its module on first use and kept (PEP 562). A subpackage
    (``jaxpd.studies``) comes with every module the public names live in, as when they were
    imported eagerly: ``import jaxpd; jaxpd.studies.sobol.sample`` still works."""
    if name in _SUBPACKAGES:
        for home in set(_HOMES.values()):
            importlib.import_module(home, __name__)
        return importlib.import_module(f".{name}", __name__)
    home = _HOMES.get(name)
    if home is None:
        raise AttributeError(f"module 'jaxpd' has no attribute {name!r}")
    value = getattr(importlib.import_module(home, __name__), name)
    globals()[name] = value
    return value


def __dir__():
    """The module's names, the lazily loaded ones included."""
    return sorted(set(globals()) | set(__all__))
