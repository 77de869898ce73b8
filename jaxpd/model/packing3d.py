"""Initial packings of a 3-D population: a face-centred-cubic ball and a disordered ball.

``"fcc"``
    the face-centred-cubic lattice of :func:`fcc_ball`, cells touching (spacing ``2 r0``, 12
    touching partners per interior cell), the same for every seed: the lattice sites within a
    ball of ``shells`` lattice spacings around one cell, or the ``n_cells`` sites nearest it;
``"disordered3d"``
    a seeded disordered packing in a ball (:func:`disordered_ball`), made as the disordered
    disc of :mod:`jaxpd.model.packing` is, with the same FIRE relaxation and contact law: ``N``
    centres drawn uniformly in a ball with the lattice's density of centres (one cell per
    ``4√2 r0³``, the volume of a face-centred-cubic cell of spacing ``2 r0``), relaxed under
    the contact repulsion and a weak trap, then without the trap. Its randomness is part of the
    seed's noise, as in 2-D.
"""

from __future__ import annotations

import functools

import numpy as np

from ..checks import ParameterError, is_integer
from .packing import packing_stream, relaxed_packing

__all__ = ["fcc_ball", "n_cells_for_shells", "ball_radius", "disordered_ball", "ball_density"]


def _fcc_sites(reach: int) -> np.ndarray:
    """The face-centred-cubic sites of unit spacing (nearest neighbours at distance 1) with
    integer cube coordinates ``|i|, |j|, |k| <= reach`` and ``i + j + k`` even, scaled by ``1/√2``."""
    r = np.arange(-reach, reach + 1)
    i, j, k = np.meshgrid(r, r, r, indexing="ij")
    even = (i + j + k) % 2 == 0
    return np.stack([i[even], j[even], k[even]], axis=1).astype(np.float64) / np.sqrt(2.0)


def _ordered(x: np.ndarray, decimals: int) -> np.ndarray:
    """Sites ordered by distance from the origin, then by polar and azimuthal angle."""
    rad = np.sqrt(np.sum(x * x, axis=1))
    polar = np.arctan2(np.hypot(x[:, 0], x[:, 1]), x[:, 2])
    order = np.lexsort((np.arctan2(x[:, 1], x[:, 0]), np.round(polar, 9), np.round(rad, decimals)))
    return x[order]


def fcc_ball(shells: int | None = None, n_cells: int | None = None, r0: float = 5.0) -> np.ndarray:
    """Face-centred-cubic lattice of spacing ``2 r0`` (cells touching) in a ball around a cell
    at the origin: with ``shells``, every site closer than ``shells`` spacings (plus rounding:
    ``shells=1`` gives the cell and its 12 touching partners, 13 cells; ``shells=2``, 55);
    with ``n_cells``, the ``n_cells`` sites nearest the origin (ties by angle). Give one.

    Returns float64 positions (N, 3) in μm, ordered by distance from the centre."""
    if (shells is None) == (n_cells is None):
        raise ParameterError("fcc_ball needs exactly one of shells or n_cells")
    if shells is not None and (not is_integer(shells) or shells < 1):
        raise ParameterError(f"shells must be an integer >= 1, got {shells!r}")
    if n_cells is not None and (not is_integer(n_cells) or n_cells < 1):
        raise ParameterError(f"n_cells must be an integer >= 1, got {n_cells!r}")
    if not (np.isfinite(r0) and r0 > 0):
        raise ParameterError(f"r0 must be a finite number > 0, got {r0!r}")
    if shells is not None:
        x = _fcc_sites(int(np.ceil(shells * np.sqrt(2.0))) + 1)
        x = x[np.sum(x * x, axis=1) <= shells * shells * (1.0 + 1e-9)]
        return np.ascontiguousarray(_ordered(x, 9) * (2.0 * r0))
    reach = int(np.ceil(ball_radius(int(n_cells), 0.5) * np.sqrt(2.0) + 2.0))
    x = _ordered(_fcc_sites(reach), 9)[: int(n_cells)]
    return np.ascontiguousarray(x * (2.0 * r0))


def n_cells_for_shells(shells: int) -> int:
    """Cells of :func:`fcc_ball` with ``shells`` shells (13, 55, 177, 381, ... for 1, 2, 3, 4)."""
    return int(len(fcc_ball(shells=shells, r0=1.0)))


def ball_radius(n_cells: int, r0: float = 5.0) -> float:
    """Radius of the ball holding ``n_cells`` centres at the face-centred-cubic density of
    spacing ``2 r0``: ``4/3 π R³ = N · 4√2 r0³``."""
    return float(np.cbrt(n_cells * 4.0 * np.sqrt(2.0) * r0**3 * 3.0 / (4.0 * np.pi)))


def disordered_ball(seed: int, n_cells: int, r0: float = 5.0) -> np.ndarray:
    """The disordered 3-D packing of seed ``seed`` (module docstring): positions (N, 3) in μm,
    float64, ordered by distance from the centre. Deterministic per seed; its random stream is
    that of the disordered disc (:data:`jaxpd.model.packing.PACKING_STREAM`), apart from the
    seed's ω and dying draws."""
    return _disordered_ball(seed, n_cells, r0).copy()


@functools.lru_cache(maxsize=256)
def _disordered_ball(seed, n_cells, r0) -> np.ndarray:
    rng = packing_stream(seed, n_cells, r0)
    radius = ball_radius(int(n_cells), 1.0)
    direction = rng.normal(size=(n_cells, 3))
    direction /= np.maximum(np.sqrt(np.sum(direction * direction, axis=1)), 1e-300)[:, None]
    x = relaxed_packing(direction * (radius * np.cbrt(rng.uniform(0.0, 1.0, n_cells)))[:, None], seed)
    return np.ascontiguousarray(_ordered(x, 9) * float(r0))


def ball_density(positions, r0: float = 5.0) -> float:
    """Centres per volume of their convex hull, relative to the face-centred-cubic ball of as
    many cells (:func:`fcc_ball` with ``n_cells``; 1 for that ball itself)."""
    from scipy.spatial import ConvexHull

    y = np.asarray(positions, float)
    lattice = fcc_ball(n_cells=len(y), r0=r0)
    return float((len(y) / ConvexHull(y).volume) / (len(lattice) / ConvexHull(lattice).volume))
