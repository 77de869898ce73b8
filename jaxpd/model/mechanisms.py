"""The death mechanisms beyond the paper (docs/model.md, "Mechanisms beyond the paper"): which
cells die, in which order, and how far each shrinks. Each is an input of the table
(:mod:`jaxpd.model.inputs`) whose neutral value leaves a job's noise as it is, so a study that
leaves every mechanism neutral builds today's jobs and runs today's compiled program.

Everything here is host-side NumPy on a job's noise (fields (J, N)), from the seed's own streams
(:func:`jaxpd.model.scene.draw_noise`: ``u`` U(0, 1), ``z`` N(0, 1), drawn after ω and the death
order, so those never move):

- ``death_length`` ℓ: the death order from the field ``z`` smoothed with a Gaussian kernel of
  width ℓ r0 over the initial positions (:func:`correlated_rank`);
- ``necrotic_fraction`` q: the first ``round(q n_dying)`` cells of the death order die by
  necrosis (:func:`necrotic_cells`), removed at the first load step without shrinking;
- ``alpha_spread`` s: dying cell i shrinks to ``αᵢ = clip(α (1 + s (2uᵢ − 1)), 0.05, 1)``; the job
  carries the factor ``1 + s (2uᵢ − 1)`` (:func:`_shrink_factors`) and the run multiplies its
  traced α by it (:func:`jaxpd.model.weights.cell_alpha`);
- ``dying_stiffness`` k: a dying cell's E is k E from its first death load step on; the job
  carries the factor per cell (k where the cell dies, 1 elsewhere: :func:`_stiffness_factors`);
- ``adhesion`` a: every cell tied to its reference position by a spring of stiffness
  a κ/r0² after growth; the job carries a per cell.

The run reads the last two through :func:`jaxpd.model.forces.cell_moduli` and
:func:`jaxpd.model.forces.substrate_force`.
"""

from __future__ import annotations

import numpy as np

from ..checks import ParameterError
from .inputs import TABLE

__all__ = ["MECHANISMS", "necrotic_cells", "correlated_rank", "active", "with_mechanisms"]

MECHANISMS = ("death_length", "necrotic_fraction", "alpha_spread", "dying_stiffness", "adhesion")
"""The mechanism inputs, in the order :func:`with_mechanisms` applies them (the order first, then
who of the dying dies by necrosis, then how far the rest shrink, then their stiffness, then the
substrate)."""


def active(values: dict) -> dict:
    """The mechanisms of ``values`` (``{input: (J,)}``) that some job sets away from its neutral
    value (the row's default: 0, and 1 for ``dying_stiffness``), as float arrays; the rest are
    left out, so they compile nothing in."""
    on = {name: np.asarray(values[name], float) for name in MECHANISMS if name in values}
    return {name: v for name, v in on.items() if np.any(v != TABLE[name].default)}


def _stiffness_factors(dying, k) -> np.ndarray:
    """Each cell's factor on E once death has begun: ``k`` (J,) where the cell dies (``dying``
    (J, N)), 1 elsewhere."""
    return np.where(np.asarray(dying, bool), np.asarray(k, float)[:, None], 1.0)


def _shrink_factors(u, s) -> np.ndarray:
    """``1 + s (2u − 1)`` per cell: ``u`` (J, N) the seed's U(0, 1) stream, ``s`` (J,) the spread
    of each job (exactly 1 where ``s = 0``)."""
    return 1.0 + np.asarray(s, float)[:, None] * (2.0 * np.asarray(u, float) - 1.0)


def necrotic_cells(rank, dying, q) -> np.ndarray:
    """The dying cells that die by necrosis: the first ``round(q n_dying)`` of the death order
    (``rank`` (J, N), ``dying`` (J, N) its first ``n_dying`` cells, ``q`` (J,)); nested in ``q``
    and, at one ``q``, a subset of the dying set."""
    count = np.round(np.asarray(q, float) * np.sum(dying, axis=-1)).astype(np.int64)
    return np.asarray(rank) < count[:, None]


def _order_rank(values) -> np.ndarray:
    """Each cell's place when the cells of each row of ``values`` (J, N) are sorted ascending
    (ties by index, so a constant field gives the cells' own order)."""
    order = np.argsort(values, axis=-1, kind="stable")
    rank = np.empty_like(order)
    np.put_along_axis(rank, order, np.arange(order.shape[-1])[None], axis=-1)
    return rank


def correlated_rank(rank, z, positions, length, r0: float) -> np.ndarray:
    """The death order of each job from a spatially correlated field: the seed's N(0, 1) stream
    ``z`` (J, N) smoothed over the initial ``positions`` ((N, D) shared, or (J, N, D)) with the
    Gaussian kernel ``exp(−|xᵢ − xⱼ|² / (2 (ℓ r0)²))`` (``length`` ℓ (J,), in units of ``r0``),
    normalised per cell; rank 0 is the lowest value. Jobs with ℓ = 0 keep their ``rank``."""
    rank, z, length = np.asarray(rank), np.asarray(z, float), np.asarray(length, float)
    pos = np.broadcast_to(np.asarray(positions, float), (*z.shape, np.shape(positions)[-1]))
    out = rank.copy()
    kernels, ranks = {}, {}  # a study's jobs share a packing, ℓ and a seed's z: each (N, N) kernel once
    for j in np.flatnonzero(length > 0):
        where = (float(length[j]), pos[j].tobytes())
        if where not in kernels:
            gap = np.sum((pos[j][:, None] - pos[j][None]) ** 2, axis=-1)
            kernel = np.exp(-gap / (2.0 * (length[j] * r0) ** 2))
            kernels[where] = (kernel, np.sqrt(np.sum(kernel * kernel, axis=1)))
        key = (*where, z[j].tobytes())
        if key not in ranks:
            kernel, norm = kernels[where]
            ranks[key] = _order_rank((kernel @ z[j] / norm)[None])[0]
        out[j] = ranks[key]
    return out


def _stream(noise, name: str, needs: str) -> np.ndarray:
    """The noise's stream ``name`` (``u`` or ``z``), refused where the noise lacks it."""
    value = getattr(noise, name)
    if value is None:
        raise ParameterError(
            f"{needs} needs the seed's stream {name} (Noise.{name}, as draw_noise and noises_for_seeds give it); "
            "a noise built by hand or read from a scene file has none: leave it at 0"
        )
    return np.asarray(value)


def with_mechanisms(noise, values: dict, positions=None, r0: float = 5.0):
    """The jobs' ``noise`` (fields (J, N)) with the mechanisms of ``values`` (``{input: (J,)}``,
    any of :data:`MECHANISMS`) applied: a mechanism absent or neutral for every job changes nothing
    (the noise's fields stay as they are; ``shrink``, ``necrotic``, ``stiffness``, ``adhesion``
    ``None``). ``positions``: the initial positions the death order is smoothed over where
    ``noise.positions`` is ``None``."""
    on = active(values)
    if "death_length" in on:
        where = noise.positions if noise.positions is not None else positions
        if where is None or noise.rank is None:
            raise ParameterError("death_length needs the seed's death order and the initial positions")
        rank = correlated_rank(noise.rank, _stream(noise, "z", "death_length"), where, on["death_length"], r0)
        count = np.sum(noise.dying, axis=-1, keepdims=True)  # the job's d, kept: its first cells change
        noise = noise._replace(rank=rank, dying=rank < count)
    if "necrotic_fraction" in on:
        if noise.rank is None:
            raise ParameterError("necrotic_fraction needs the seed's death order (Noise.rank, as draw_noise gives it)")
        noise = noise._replace(necrotic=necrotic_cells(noise.rank, noise.dying, on["necrotic_fraction"]))
    if "alpha_spread" in on:
        noise = noise._replace(shrink=_shrink_factors(_stream(noise, "u", "alpha_spread"), on["alpha_spread"]))
    if "dying_stiffness" in on:
        noise = noise._replace(stiffness=_stiffness_factors(noise.dying, on["dying_stiffness"]))
    if "adhesion" in on:
        noise = noise._replace(adhesion=np.broadcast_to(on["adhesion"][:, None], np.shape(noise.dying)).copy())
    return noise
