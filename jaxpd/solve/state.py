"""The pytrees of the death process: what a simulation returns and what a running one holds.

Nothing here computes physics; :mod:`jaxpd.solve.death` advances a :class:`Lane`, :mod:`jaxpd.solve.wide_queue`
runs many of them side by side, :mod:`jaxpd.solve.driver` drives both from the host.

A lane walks through four phases:

``GROW``   initial growth of Eq. (8) in ``growth_steps`` equal increments, each relaxed; the
           relaxed state is the reference ``Y0`` of Eq. (11);
``DEATH``  load steps: (i) measure the horizon, (ii) shrink every alive dying cell,
           ``1 + g ← max((1 + g)(1 + g_inc), α)`` (Eq. 6), (iii) relax, (iv) remove every dying
           cell with ``1 + g ≤ α`` (Eq. 7 at exactly ``r = α r0``);
``FINAL``  after the last removal: measure the horizon once more and relax;
``DONE``.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..model.forces import Bonds
from ..model.params import MaterialParams, Params
from ..model.scene import Noise
from .adr import ADRState

__all__ = [
    "GROW",
    "DEATH",
    "FINAL",
    "DONE",
    "N_DIRECTIONS",
    "Jobs",
    "Result",
    "Frames",
    "BatchResult",
    "JobConst",
    "Tangent",
    "Lane",
    "Finished",
    "no_frames",
    "zero_tangent",
]

GROW, DEATH, FINAL, DONE = 0, 1, 2, 3
N_DIRECTIONS = 4  # δ, α, β, ν: the directions of Result.dg


class Jobs(NamedTuple):
    """What the jobs of a run are, grouped by role: ``params`` (δ, α, β), ``noise`` (ω, the dying
    set; the packing and the death order where it has them) and ``material`` (E, ν, s_max;
    ``None`` fields take ``Settings.material``). A list of jobs has a leading job axis on every
    array (:func:`jaxpd.solve.driver.run_jobs` takes them so); one job, as the lean loop and the
    queue's lanes take it, has scalars and noise fields (N,)."""

    params: Params
    noise: Noise
    material: MaterialParams

    def select(self, index) -> "Jobs":
        """The jobs ``index`` (a slice, an index array): every array indexed."""
        pick = lambda v: None if v is None else np.asarray(v)[index]  # noqa: E731
        return Jobs(
            Params(*(pick(v) for v in self.params)),
            self.noise.select(index),
            MaterialParams(*(pick(v) for v in self.material)),
        )


class Frames(NamedTuple):
    """Recorded relaxed states (``Settings.frames``): ``y`` (F, N, D), ``size`` (F, N),
    ``alive`` (F, N) and the death ``load_step`` of each frame (−1 for an unused slot; the
    reference state after growth is step 0, the last slot is the end of the run)."""

    y: jax.Array
    size: jax.Array
    alive: jax.Array
    load_step: jax.Array


class Result(NamedTuple):
    """Outcome of one simulation (or, batched, of many, with leading axes).

    ``g`` population growth (Eq. 12; NaN unless ``status == Status.CONVERGED``), ``F`` and
    ``J``; ``fit_residual`` how far the survivors' motion is from F's affine map
    (:func:`jaxpd.model.deformation.fit_residual`; 0: a pure shrinkage); ``positions`` final
    and ``reference_positions`` (``Y0``, after initial growth);
    ``alive`` survivors; ``size`` final ``1 + g`` of each cell (its radius over ``r0``: ``ρ (1 + g)``
    for a scene with radii, ``Noise.radius``); ``initial_size`` ``1 + g0`` (``ρ (1 + g0)``);
    ``load_steps`` death load steps taken; ``relaxations`` relaxations solved (growth, death,
    final); ``dr_iterations`` relaxation iterations in all; ``residual`` the last residual
    reached; ``status`` a :class:`~jaxpd.model.status.Status` code; ``max_neighbours`` the most
    horizon partners any cell had (compare with the capacity); ``lane_iterations`` loop
    iterations in which this simulation did work (relaxation iterations plus load-step
    transitions); ``frames`` the recorded states (``Settings.frames``); ``dg``
    ``(∂g/∂δ, ∂g/∂α, ∂g/∂β, ∂g/∂ν)`` and ``floppy_modes`` the zero modes of the final equilibrium
    beyond rigid motions (``Settings.derivatives``; else NaN and −1): where it is > 0 the
    equilibrium is not isolated and ``dg`` is the minimum-norm implicit derivative, not the
    derivative of the solver's path. ``connectivity``: the survivors' mean intact bonds per cell
    at the end, ``reference_connectivity`` the cells' in the reference configuration ``Y0``
    (:func:`jaxpd.solve.death.mean_bonds`)."""

    g: jax.Array
    F: jax.Array
    J: jax.Array
    positions: jax.Array
    reference_positions: jax.Array
    alive: jax.Array
    size: jax.Array
    initial_size: jax.Array
    load_steps: jax.Array
    relaxations: jax.Array
    dr_iterations: jax.Array
    residual: jax.Array
    status: jax.Array
    max_neighbours: jax.Array
    lane_iterations: jax.Array
    frames: Frames
    dg: jax.Array
    floppy_modes: jax.Array
    fit_residual: jax.Array
    connectivity: jax.Array
    reference_connectivity: jax.Array


class BatchResult(NamedTuple):
    """What a batch returns: ``result`` (leading job axis); ``layout`` the way it ran
    (``"cores"``: one lean loop per job on a pool of ``workers`` host threads, one per CPU
    core; ``"queue"``: one wide while loop of ``lanes`` worker lanes per device);
    ``loop_iterations`` of each while loop of the queue (one per device, plus any rerun for
    overflow; for ``"cores"`` the relaxation iterations each worker ran); ``lanes`` worker
    lanes per device (1 for ``"cores"``); ``lane_utilisation`` useful lane-iterations over
    executed ones (1 for ``"cores"``: a lean loop has no idle lanes); ``workers`` host threads
    (1 for ``"queue"``) and ``core_utilisation`` their busy time over ``workers ×`` wall time;
    ``capacities`` the neighbour capacities (slots) the jobs ran with."""

    result: Result
    loop_iterations: np.ndarray
    lanes: int
    lane_utilisation: float
    layout: str = "queue"
    workers: int = 1
    core_utilisation: float = float("nan")
    capacities: tuple = ()


class JobConst(NamedTuple):
    """What a job fixes for the whole run: the initial growth ``g0`` (N,) of Eq. (8) and its
    derivative in β, the dying cells (N,), the parameters δ and α and the job's material
    inputs ``E``, ``ν``, ``s_max`` (a :class:`~jaxpd.model.params.MaterialParams` of traced
    scalars, from which :func:`jaxpd.solve.death.job_material` makes the force density's
    constants; ``None``: those of ``Settings.material``). The mechanisms beyond the paper
    (:mod:`jaxpd.model.mechanisms`): ``shrink`` (N,) each cell's factor on α and ``necrotic``
    (N,) the dying cells removed unshrunk at the first load step; ``None`` (the paper's death)
    compiles neither in, so a study that leaves them neutral runs the paper's program. Likewise
    ``stiffness`` (N,) each cell's factor on E once death has begun and ``adhesion`` (N,) each
    cell's substrate spring after growth (:mod:`jaxpd.solve.mechanics`; ``None``: neither). ``radius``
    (N,) each cell's own radius over ``r0`` (``Noise.radius``; ``None``: all ``r0``, compiled out
    likewise)."""

    g0: jax.Array
    dg0_dbeta: jax.Array
    dying: jax.Array
    delta: jax.Array
    alpha: jax.Array
    material: MaterialParams | None = None
    shrink: jax.Array | None = None
    necrotic: jax.Array | None = None
    stiffness: jax.Array | None = None
    adhesion: jax.Array | None = None
    radius: jax.Array | None = None


class Tangent(NamedTuple):
    """Forward derivatives along the ``P`` directions δ, α, β, ν (``P = 0`` unless
    ``Settings.derivatives``): of the sizes of the running relaxation, of the sizes and positions
    at its horizon measurement, of the reference and of the last equilibrium."""

    size: jax.Array  # (P, N)
    size_meas: jax.Array  # (P, N)
    y_meas: jax.Array  # (P, N, D)
    y_ref: jax.Array  # (P, N, D)
    y: jax.Array  # (P, N, D)


class Lane(NamedTuple):
    """The state of one running simulation (job ``job``; ``job == J`` in a queue lane with
    nothing left to do). ``pending`` marks a converged relaxation whose load-step transition
    has not been taken yet (the lean loop takes it in its next iteration; a transition whose
    horizon overflows the capacity leaves the lane pending, so the host can continue it with
    more slots)."""

    const: JobConst
    job: jax.Array
    y: jax.Array
    size: jax.Array
    alive: jax.Array
    bonds: Bonds
    adr: ADRState
    y_ref: jax.Array
    phase: jax.Array
    grow_k: jax.Array
    load_steps: jax.Array
    relaxations: jax.Array
    iterations: jax.Array
    lane_iterations: jax.Array
    residual: jax.Array
    status: jax.Array
    max_count: jax.Array
    frames: Frames
    n_frames: jax.Array
    size_meas: jax.Array
    tangent: Tangent
    floppy_modes: jax.Array
    pending: jax.Array
    connectivity: jax.Array
    ref_connectivity: jax.Array


_FINISHED_FIELDS = (
    "y",
    "y_ref",
    "alive",
    "size",
    "load_steps",
    "relaxations",
    "iterations",
    "lane_iterations",
    "residual",
    "status",
    "max_count",
    "frames",
    "tangent",
    "floppy_modes",
    "connectivity",
    "ref_connectivity",
)
"""The fields of :class:`Lane` that a finished job keeps (declared once, in :class:`Lane`)."""


class Finished(NamedTuple("FinishedFields", [(name, Lane.__annotations__[name]) for name in _FINISHED_FIELDS])):
    """What a finished job keeps of its lane (leading job axis in a batch): the fields
    :data:`_FINISHED_FIELDS` of :class:`Lane`, with their types there, from which
    :func:`jaxpd.solve.death.results` makes the :class:`Result`."""

    __slots__ = ()

    @classmethod
    def of(cls, lane) -> "Finished":
        """The fields of ``lane`` (a :class:`Lane`, batched or not)."""
        return cls(*(getattr(lane, name) for name in cls._fields))


def no_frames(n, count, dtype, dim: int = 2) -> Frames:
    """``count`` empty frame slots for ``n`` cells in ``dim`` dimensions."""
    return Frames(
        y=jnp.zeros((count, n, dim), dtype),
        size=jnp.zeros((count, n), dtype),
        alive=jnp.zeros((count, n), bool),
        load_step=jnp.full((count,), -1, jnp.int32),
    )


def zero_tangent(n, p, dtype, dim: int = 2) -> Tangent:
    """Tangents along ``p`` directions (0 when derivatives are off), all zero, for ``n`` cells in
    ``dim`` dimensions."""
    return Tangent(
        size=jnp.zeros((p, n), dtype),
        size_meas=jnp.zeros((p, n), dtype),
        y_meas=jnp.zeros((p, n, dim), dtype),
        y_ref=jnp.zeros((p, n, dim), dtype),
        y=jnp.zeros((p, n, dim), dtype),
    )
