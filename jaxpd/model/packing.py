"""Initial packings of the population: the hexagonal lattice and a disordered disc.

The paper does not say how its initial population was made (Section 2.1 places cells of radius
``r0``; the authors' earlier model grew populations by proliferation). jaxpd offers two
packings (``Settings.packing``):

``"hex"``
    the hexagonal lattice of :func:`hex_lattice`, cells touching, the same for every
    seed;
``"disordered"``
    a seeded disordered packing (:func:`disordered_packing`), made as a compact population
    would be: ``N`` centres drawn uniformly in a disc with the lattice's density of centres (one
    cell per ``2√3 r0²``, the area of a hexagonal cell of spacing ``2 r0``), then relaxed to
    mechanical equilibrium (FIRE minimisation) under a contact repulsion that pushes apart
    cells closer than ``2 r0`` (harmonic in the overlap) and a weak trap that gathers them into
    one cluster, so that every cell is held by its neighbours; the last overlaps (< 0.5 %) are
    then relaxed away without the trap. A vacancy the relaxation jammed in (an interior point
    farther than :data:`VACANCY` from every centre, :func:`largest_void`) is filled with the
    outermost cell and the packing relaxed again, until none is left. Its randomness is part of
    the seed's noise ω(r): seed ``r`` gives the same packing for every parameter sample
    (Algorithm 1) and for every ``d``.

The relaxation uses a contact law and not the peridynamic forces of :mod:`jaxpd.model.forces`: the
packing *is* the reference configuration of the peridynamic bonds, so every packing is at rest
under them before the growth of Eq. (8). Equal discs that touch at most cannot be disordered at
the lattice's density (the hexagonal packing is the densest); the compact packing ends at
about 0.93–0.96 of it (centres per hull area, :func:`hull_density`). A hard wall at the
lattice's density instead leaves voids and a dense shell of cells on the wall, and cells held
by one or two neighbours. :func:`packing_stats` reports the density, the smallest centre
distance, contacts and horizon partners per cell.
"""

from __future__ import annotations

import functools

import numpy as np

from ..checks import ParameterError, is_integer

__all__ = [
    "PACKINGS",
    "PACKING_DIMS",
    "OWN_PACKINGS",
    "PACKING_STREAM",
    "n_cells_for_rings",
    "hex_lattice",
    "disc_radius",
    "packing_stream",
    "relaxed_packing",
    "disordered_packing",
    "hull_density",
    "VACANCY",
    "largest_void",
    "packing_stats",
]

PACKINGS = ("hex", "disordered", "fcc", "disordered3d")
"""Every packing ``Settings.packing`` may name; the last two are 3-D (:mod:`jaxpd.model.packing3d`)."""
PACKING_DIMS = {"hex": 2, "disordered": 2, "fcc": 3, "disordered3d": 3}
"""The dimension of each packing's positions."""
OWN_PACKINGS = ("disordered", "disordered3d")
"""The packings that give every seed its own positions, drawn with its noise."""
PACKING_STREAM = 1  # spawn key of the packing's random stream, apart from ω and the dying subset
TRAP = 1e-4  # stiffness of the gathering trap against the contact's 1: overlaps below 0.5 %
CONTACT_TOL = 1e-9  # FIRE stops when the largest contact force is below this (units of r0)
MAX_STEPS = 20_000
VACANCY = {2: 1.5, 3: 1.75}
"""A packing has a vacancy where an interior point (:func:`largest_void`) is farther than this
(units of ``r0``, per dimension) from every cell centre. The lattices' own largest gaps are
``2/√3 = 1.155`` (hexagonal) and ``√2 = 1.414`` (face-centred cubic, its octahedral hole); a
missing cell of either leaves 2. The disordered balls' own gaps reach ~1.6 (random close
packing), hence the larger bound in 3-D."""
MAX_FILLS = 20  # vacancies filled per packing before giving up (a few are seen at 331 cells)


def n_cells_for_rings(rings: int) -> int:
    """Cells in a hexagon of ``rings`` rings around one cell: ``1 + 3 rings (rings + 1)``."""
    return 1 + 3 * rings * (rings + 1)


def hex_lattice(rings: int = 5, r0: float = 5.0) -> np.ndarray:
    """Hexagonal lattice of spacing ``2 r0`` (cells touching), ``rings`` rings around the origin.

    Returns float64 positions (N, 2) in μm, ordered by ring."""
    if not is_integer(rings) or rings < 1:
        raise ParameterError(f"rings must be an integer >= 1, got {rings!r}")
    a = 2.0 * r0
    pts = []
    for q in range(-rings, rings + 1):
        for r in range(max(-rings, -q - rings), min(rings, -q + rings) + 1):
            pts.append((a * (q + r / 2.0), a * (r * np.sqrt(3.0) / 2.0)))
    pts = np.asarray(pts, dtype=np.float64)
    order = np.lexsort((np.arctan2(pts[:, 1], pts[:, 0]), np.round(np.hypot(*pts.T), 6)))
    return pts[order]


def disc_radius(n_cells: int, r0: float = 5.0) -> float:
    """Radius of the disc holding ``n_cells`` centres at the hexagonal lattice's density:
    ``π R² = N · 2√3 r0²``."""
    return float(np.sqrt(n_cells * 2.0 * np.sqrt(3.0) * r0 * r0 / np.pi))


def _contact_forces(x):
    """Forces of the contact repulsion in units of ``r0`` (contact distance 2): for every pair
    closer than 2, ``(2 − |x_ij|) x̂_ij`` pushes them apart."""
    from scipy.spatial import cKDTree

    pairs = cKDTree(x).query_pairs(2.0, output_type="ndarray")
    f = np.zeros_like(x)
    if len(pairs):
        i, j = pairs[:, 0], pairs[:, 1]
        d = x[i] - x[j]
        dist = np.sqrt(np.sum(d * d, axis=1))
        push = ((2.0 - dist) / np.maximum(dist, 1e-12))[:, None] * d
        np.add.at(f, i, push)
        np.add.at(f, j, -push)
    return f


def _fire(x, trap: float, max_steps: int = MAX_STEPS, tol: float = CONTACT_TOL):
    """FIRE minimisation (Bitzek et al., PRL 97, 170201, 2006), unit mass, of the contact energy
    plus a weak harmonic trap ``trap |x|² / 2`` that gathers the cells into one compact cluster.
    Returns ``(positions, steps)``; ``steps == max_steps`` if not relaxed."""
    v = np.zeros_like(x)
    dt, dt_max, a, since = 0.05, 0.5, 0.1, 0
    for step in range(max_steps):
        f = _contact_forces(x) - trap * x
        if np.max(np.abs(f)) < tol:
            return x, step
        if float(np.sum(f * v)) > 0:
            v = (1 - a) * v + a * np.sqrt(np.sum(v * v)) * f / np.sqrt(np.sum(f * f))
            since += 1
            if since > 5:
                dt, a = min(dt * 1.1, dt_max), a * 0.99
        else:
            v[:] = 0.0
            dt, a, since = dt * 0.5, 0.1, 0
        v = v + dt * f
        x = x + dt * v
    return x, max_steps


def disordered_packing(seed: int, n_cells: int, r0: float = 5.0) -> np.ndarray:
    """The disordered packing of seed ``seed`` (module docstring): positions (N, 2) in μm,
    float64, ordered by distance from the centre. Deterministic per seed; its random stream is
    spawned apart from the seed's ω and dying draws (:data:`PACKING_STREAM`). Packings already
    made are kept (a study asks for the same seed at every ``d``)."""
    out = _disordered_packing(seed, n_cells, r0)
    return out.copy()


def packing_stream(seed, n_cells, r0) -> np.random.Generator:
    """The random stream of seed ``seed``'s own packing (spawned apart from its ω and dying
    draws, :data:`PACKING_STREAM`), once ``seed``, ``n_cells`` and ``r0`` are checked."""
    if not is_integer(seed) or seed < 0:
        raise ParameterError(f"seed must be an integer >= 0, got {seed!r}")
    if not is_integer(n_cells) or n_cells < 1:
        raise ParameterError(f"n_cells must be an integer >= 1, got {n_cells!r}")
    if not (np.isfinite(r0) and r0 > 0):
        raise ParameterError(f"r0 must be a finite number > 0, got {r0!r}")
    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(PACKING_STREAM,)))


def _relaxed(x, seed) -> np.ndarray:
    """FIRE first with the gathering trap, then without it (the last overlaps open)."""
    x, steps = _fire(x, TRAP)
    if steps >= MAX_STEPS:  # pragma: no cover - never seen up to 1,000 cells
        raise RuntimeError(f"the disordered packing of seed {seed} did not relax in {MAX_STEPS} steps")
    x, _ = _fire(x, 0.0)
    return x


def relaxed_packing(x, seed) -> np.ndarray:
    """Soft contacts of random centres ``x`` (N, D), units of ``r0``, relaxed by FIRE, first
    gathered by the trap, then without it (the last overlaps, < 0.5 %, open: touching at most),
    centred at 0. A vacancy left inside (:func:`largest_void` beyond :data:`VACANCY`) takes the
    cell farthest from the centre, and the packing is relaxed again (a packing without one is
    returned as relaxed)."""
    x = _relaxed(x, seed)
    bound = VACANCY[x.shape[-1]]
    for _ in range(MAX_FILLS):
        gap, where = largest_void(x, 1.0)
        if not gap > bound:
            break
        x = x.copy()
        x[np.argmax(np.sum((x - np.mean(x, axis=0)) ** 2, axis=1))] = where
        x = _relaxed(x, seed)
    x = x - np.mean(x, axis=0)
    return x - np.mean(x, axis=0)


def largest_void(positions, r0: float = 5.0, margin: float = 2.0):
    """The largest gap inside a packing (N, 2) or (N, 3): the greatest distance from a point
    inside it to its nearest cell centre, in units of ``r0``, and that point (in the positions'
    units). The candidates are the centres of the circles (spheres) through each Delaunay
    triangle's (tetrahedron's) corners, each empty of centres, kept where they lie deeper than
    ``margin`` r0 inside the centres' convex hull (the ragged rim is not a vacancy); ``(nan,
    None)`` if none does."""
    from scipy.spatial import ConvexHull, Delaunay

    x = np.asarray(positions, float) / r0
    corners = x[Delaunay(x).simplices]  # (T, D + 1, D)
    A = 2.0 * (corners[:, 1:] - corners[:, :1])
    b = np.sum(corners[:, 1:] ** 2 - corners[:, :1] ** 2, axis=2)
    flat = np.abs(np.linalg.det(A)) <= 1e-9  # a lattice's flat simplices: no circle through them
    centre = np.linalg.solve(np.where(flat[:, None, None], np.eye(x.shape[-1]), A), b[..., None])[..., 0]
    hull = ConvexHull(x).equations
    depth = -np.max(centre @ hull[:, :-1].T + hull[:, -1], axis=1)
    radius = np.sqrt(np.sum((centre - corners[:, 0]) ** 2, axis=1))
    inner = (depth > margin) & ~flat
    if not inner.any():
        return float("nan"), None
    k = np.flatnonzero(inner)[np.argmax(radius[inner])]
    return float(radius[k]), centre[k] * r0


@functools.lru_cache(maxsize=1024)
def _disordered_packing(seed, n_cells, r0) -> np.ndarray:
    rng = packing_stream(seed, n_cells, r0)
    radius = disc_radius(int(n_cells), 1.0)
    rad = radius * np.sqrt(rng.uniform(0.0, 1.0, n_cells))
    phi = rng.uniform(0.0, 2.0 * np.pi, n_cells)
    x = relaxed_packing(np.stack([rad * np.cos(phi), rad * np.sin(phi)], axis=1), seed)
    order = np.lexsort((np.arctan2(x[:, 1], x[:, 0]), np.round(np.hypot(*x.T), 9)))
    return np.ascontiguousarray(x[order] * float(r0))


def hull_density(positions, r0: float = 5.0) -> float:
    """Centres per area of their convex hull, relative to the hexagonal lattice's of as many
    rings (1 for the lattice itself; boundary cells count alike in both)."""
    from scipy.spatial import ConvexHull

    y = np.asarray(positions, float)
    rings = int(round((-3 + np.sqrt(9 + 12 * (len(y) - 1))) / 6))
    lattice = hex_lattice(max(rings, 1), r0)
    return float((len(y) / ConvexHull(y).volume) / (len(lattice) / ConvexHull(lattice).volume))


def packing_stats(positions, r0: float = 5.0, reach: float | None = None) -> dict:
    """What a packing (N, 2) or (N, 3) looks like: in 2-D its density against the lattice's
    (:func:`hull_density`; NaN in 3-D),
    the smallest centre distance over ``2 r0``, the largest
    overlap ``1 − d_ij / 2 r0``, contacts per cell (neighbours closer than ``2.05 r0``), and,
    if ``reach`` (a horizon radius in μm) is given, the horizon partners per cell."""
    y = np.asarray(positions, float)
    d = np.sqrt(np.sum((y[:, None, :] - y[None, :, :]) ** 2, axis=-1))
    np.fill_diagonal(d, np.inf)
    contacts = np.sum(d < 2.05 * r0, axis=1)
    flat = y.shape[-1] == 2  # the density of a 3-D packing: jaxpd.model.packing3d.ball_density
    out = {
        "n_cells": int(len(y)),
        "density_vs_lattice": hull_density(y, r0) if len(y) >= 7 and flat else float("nan"),
        "min_distance_over_2r0": float(np.min(d) / (2 * r0)),
        "max_overlap": float(max(0.0, 1.0 - np.min(d) / (2 * r0))),
        "contacts_mean": float(np.mean(contacts)),
        "contacts_min": int(np.min(contacts)),
        "contacts_max": int(np.max(contacts)),
        "contacts_histogram": {int(k): int(v) for k, v in zip(*np.unique(contacts, return_counts=True))},
    }
    if reach is not None:
        partners = np.sum(d < reach, axis=1)
        out.update(
            partners_mean=float(np.mean(partners)),
            partners_min=int(np.min(partners)),
            partners_max=int(np.max(partners)),
        )
    return out
