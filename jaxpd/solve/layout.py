"""What a run is checked against and how it is laid out, before anything is compiled: the
scene (:func:`prepare_scene`), the arguments of :func:`jaxpd.solve.driver.run_jobs`
(:func:`check_run`), the layout and its workers or lanes, and the neighbour slots a job starts
with (:func:`start_capacity`) or grows to (:func:`grown_capacity`); module docstring of
:mod:`jaxpd.solve.driver`."""

from __future__ import annotations

import os

import jax
import jax.numpy as jnp
import numpy as np

from ..checks import ParameterError, is_integer
from ..model.neighbours import default_capacity, horizon
from ..model.packing import OWN_PACKINGS
from ..model.params import Params, Settings, validate_material, validate_params
from ..model.scene import Noise, check_scene, shared_positions
from ..model.weights import cell_alpha
from .state import Jobs

__all__ = [
    "LAYOUTS",
    "start_capacity",
    "most_within",
    "grown_capacity",
    "prepare_scene",
    "is_concrete",
    "default_layout",
    "choose_layout",
    "default_workers",
    "default_lanes",
    "check_run",
]

LAYOUTS = ("cores", "queue")
_CAPACITY_MARGIN = 2  # slots beyond the partners measured, before rounding up to a multiple of 4


def _round_up4(k: int) -> int:
    return int(-(-int(k) // 4) * 4)


def start_capacity(positions, params: Params, settings: Settings, radius=None) -> int:
    """Slots a job starts with: the most horizon partners (Eqs. 1–3) of any cell of the packing
    (of any packing, for per-job positions (J, N, D)) with every cell at the largest initial
    size ``(1 + max β)^(1/3)`` (times the largest radius ``max ρ`` of a scene with radii,
    ``radius``) and the largest δ of the jobs, plus :data:`_CAPACITY_MARGIN`, rounded up to a
    multiple of 4 (at most ``N − 1``). A fixed ``Settings.capacity`` wins."""
    y = np.asarray(positions, float)
    n = y.shape[-2]
    if settings.capacity is not None:
        return int(settings.capacity)
    delta = float(np.max(np.asarray(params.delta, float)))
    size = float(np.cbrt(1.0 + np.max(np.asarray(params.beta, float))))
    size = size if radius is None else size * float(np.max(radius))
    reach = float(horizon(size, delta, settings.material.r0))
    dim = y.shape[-1]
    packings = np.unique(y.reshape(-1, n * dim), axis=0).reshape(-1, n, dim) if y.ndim == 3 else y[None]
    most = max(most_within(p, reach) for p in packings)
    return int(max(1, min(n - 1, _round_up4(most + _CAPACITY_MARGIN))))


def most_within(y, reach: float) -> int:
    """The most other points any point of ``y`` has closer than ``reach``: dense for small
    scenes, a k-d tree (scipy, which SALib brings) from 2,048 points on, O(N log N)."""
    if len(y) <= 2048:
        d = y[:, None, :] - y[None, :, :]
        return int(np.max(np.sum(np.sum(d * d, axis=-1) < reach * reach, axis=1))) - 1
    from scipy.spatial import cKDTree

    counts = cKDTree(y).query_ball_point(y, np.nextafter(reach, 0.0), return_length=True)
    return int(np.max(counts)) - 1


def grown_capacity(capacity: int, partners: int, n_cells: int) -> int:
    """Slots for a job whose horizon needed ``partners``: that plus :data:`_CAPACITY_MARGIN`,
    rounded up to a multiple of 4, more than ``capacity``, at most ``N − 1``."""
    return int(min(n_cells - 1, max(capacity + 1, _round_up4(partners + _CAPACITY_MARGIN))))


def prepare_scene(noise: Noise, settings: Settings, positions=None):
    """Validate the scene at the boundary; return ``(positions, capacity)`` where ``positions``
    is (N, D), or (B, N, D) when the noise carries every job's own packing (D = 2 or 3), and ``capacity``
    is ``Settings.capacity`` or, when that is ``None``, the fixed capacity of traced calls
    (:func:`jaxpd.model.neighbours.default_capacity`).

    ``noise`` fields have shape (B, N) (positions (B, N, D)); concrete ones are checked lane by
    lane."""
    settings.validate()
    if noise.positions is not None:
        if positions is not None:
            raise ParameterError(
                "positions are given twice, as positions and as the noise's own packing "
                "(Noise.positions); give one of them"
            )
        positions = noise.positions
    elif positions is None:
        if settings.packing in OWN_PACKINGS:
            raise ParameterError(
                f"packing={settings.packing!r} gives every seed its own positions, drawn with its "
                "noise: use draw_noise(..., packing=...) or noises_for_seeds(..., packing=...)"
            )
        positions = shared_positions(settings)
    concrete = is_concrete((noise, positions))
    positions = np.asarray(positions, dtype=np.float64) if concrete else jnp.asarray(positions)
    n = positions.shape[-2] if positions.ndim in (2, 3) else -1
    for name in ("omega", "dying") if noise.radius is None else ("omega", "dying", "radius"):
        shape = np.shape(getattr(noise, name))
        if len(shape) != 2 or shape[1] != n:
            lattice = f"shells={settings.shells}" if settings.packing == "fcc" else f"rings={settings.rings}"
            where = f"the lattice of {lattice}" if n > 0 else "the positions"
            raise ParameterError(f"noise {name} is for {shape[-1] if shape else 0} cells but {where} has {n}")
    if concrete:
        positions, _ = check_scene(positions, noise, settings.material.r0)
    capacity = settings.capacity or default_capacity(n)
    return positions, capacity


def is_concrete(tree) -> bool:
    """Whether every leaf of ``tree`` is a value, not a tracer of an outer jit or vmap: only
    concrete jobs are checked value by value and run on the host's layouts."""
    return not any(isinstance(x, jax.core.Tracer) for x in jax.tree_util.tree_leaves(tree))


def default_layout() -> str:
    """``"cores"`` on a CPU, ``"queue"`` on an accelerator (module docstring)."""
    return "cores" if jax.default_backend() == "cpu" else "queue"


def choose_layout(layout: str | None, lanes) -> str:
    """The layout asked for, else ``"queue"`` when ``lanes`` is given, else :func:`default_layout`."""
    return layout or ("queue" if lanes is not None else default_layout())


def default_workers() -> int:
    """Host threads of the ``"cores"`` layout: the CPU cores this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not on Linux
        return max(1, os.cpu_count() or 1)


def default_lanes(n_jobs: int) -> int:
    """Worker lanes of one queue loop: 16 on a CPU, 1024 on an accelerator."""
    wide = jax.default_backend() != "cpu"
    return int(min(n_jobs, 1024 if wide else 16))


def check_run(jobs: Jobs, settings: Settings, layout: str | None, lanes, workers, concrete: bool) -> str:
    """Refuse bad arguments of a run before any work: the layout's name, ``lanes`` and
    ``workers`` (integers >= 1; ``lanes`` only for the queue), and, for concrete jobs, every
    parameter and material value on its row of the input table (:mod:`jaxpd.model.inputs`) and a
    ``removal_window`` below ``2 α``. Returns the layout that runs (:func:`choose_layout`)."""
    if layout is not None and layout not in LAYOUTS:
        raise ParameterError(f"layout must be one of {', '.join(LAYOUTS)}, got {layout!r}")
    for name, value in (("lanes", lanes), ("workers", workers)):
        if value is not None and (not is_integer(value) or value < 1):
            raise ParameterError(f"{name} must be an integer >= 1, got {value!r}")
    if concrete:
        validate_params(jobs.params)
        validate_material(jobs.material)
        alpha = np.asarray(jobs.params.alpha, float)
        shrink = None if jobs.noise.shrink is None else np.asarray(jobs.noise.shrink, float)
        dying = np.asarray(jobs.noise.dying, bool)
        each = None if shrink is None else np.where(dying, cell_alpha(alpha[:, None], shrink, np), np.inf)
        lowest = alpha if shrink is None else np.min(each, axis=-1)
        if settings.removal_window and np.any(lowest - settings.removal_window / 2 <= 0):
            raise ParameterError(
                f"removal_window={settings.removal_window} must be below 2 alpha, and below twice the "
                "smallest alpha of a dying cell with alpha_spread (dying cells shrink to alpha - w/2 > 0)"
            )
    layout = choose_layout(layout, lanes)
    if layout == "cores" and lanes is not None:
        raise ParameterError(
            "lanes sets the width of the queue layout; the cores layout runs one lane per job "
            "(use workers to set its threads)"
        )
    return layout
