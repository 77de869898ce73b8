"""Initial population and aleatoric noise ω(r) (paper Sections 2.1 and 3.2).

The noise of one seed is drawn *before* the simulation (Algorithm 1) and is an explicit pytree
that a user can also build by hand, so that every parameter sample sees the same noise.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..checks import ParameterError, check_fraction, check_real, is_integer, non_finite, show
from .packing import OWN_PACKINGS, PACKING_DIMS, PACKINGS, disordered_packing, hex_lattice, n_cells_for_rings
from .packing3d import disordered_ball, fcc_ball, n_cells_for_shells

__all__ = [
    "Noise",
    "draw_noise",
    "dying_for",
    "load_scene",
    "save_scene",
    "scene_cells",
    "scene_dim",
    "shared_positions",
]

_DIMENSIONS = (2, 3)
"""The dimensions a scene may have: positions (N, 2) or (N, 3)."""

OVERLAP = 0.5
"""The most two cells of a scene may overlap, as a fraction of a cell's diameter ``2 r0``: centres
closer than ``(1 - OVERLAP) 2 r0 = r0`` (one cell's centre inside the other) are refused; cells of
their own radii ``ρ r0`` (``Noise.radius``), closer than ``(1 - OVERLAP) (ρᵢ + ρⱼ) r0``. Every
generated packing keeps its cells at least ``2 r0`` apart (to 1e-9 relative: the hexagonal and fcc
lattices, and the disordered packings of 7 to 331 cells in 2-D and 7 to 309 in 3-D, many seeds), so
none comes near it; a scene beyond it is a mistake in the file (cells given twice, a wrong unit)."""


def scene_cells(settings) -> int:
    """Cells of the packing ``settings`` describe: ``1 + 3 rings (rings + 1)`` in 2-D
    (``"hex"``, ``"disordered"``), those of the face-centred-cubic ball of ``shells`` shells in
    3-D (``"fcc"``, ``"disordered3d"``)."""
    if PACKING_DIMS[settings.packing] == 3:
        return n_cells_for_shells(settings.shells)
    return n_cells_for_rings(settings.rings)


def scene_dim(settings) -> int:
    """The dimension (2 or 3) of the packing ``settings`` describe."""
    return PACKING_DIMS[settings.packing]


def shared_positions(settings) -> np.ndarray:
    """The positions every seed shares for a lattice packing: the hexagonal lattice of ``rings``
    (``"hex"``) or the face-centred-cubic ball of ``shells`` (``"fcc"``)."""
    if settings.packing == "fcc":
        return fcc_ball(shells=settings.shells, r0=settings.material.r0)
    return hex_lattice(settings.rings, settings.material.r0)


class Noise(NamedTuple):
    """Aleatoric noise of one seed: ``omega`` (N,) the U(0, 1) draws of Eq. (8), ``dying``
    (N,) bool, the cells that undergo cell death, and ``positions`` (N, D) in μm, the seed's own
    initial packing (:mod:`jaxpd.model.packing`), or ``None`` for the scene's shared one (the
    hexagonal lattice, or the positions given to the simulation). ``rank`` (N,) int, each
    cell's place in the seed's death order (:func:`_death_rank`): the cells that die at death
    fraction ``d`` are those of rank below ``round(d N)`` (:func:`dying_for`), so the dying sets
    of one seed are nested across ``d``; ``None`` for a noise built by hand, whose ``dying`` is
    then the only death fraction it has. ``u`` (N,) U(0, 1) and ``z`` (N,) N(0, 1): the seed's
    streams of the mechanisms beyond the paper (:mod:`jaxpd.model.mechanisms`), drawn after ω and
    the death order; ``shrink`` (N,) each cell's factor on α and ``necrotic`` (N,) bool the dying
    cells that die by necrosis, set on a job's noise only where its mechanism is on (``None``:
    the paper's death); likewise ``stiffness`` (N,) each cell's factor on E from its death on and
    ``adhesion`` (N,) each cell's substrate spring after growth (``None``: none). ``radius`` (N,)
    each cell's own radius over ``r0`` (ρᵢ: cell ``i`` starts at radius ``ρᵢ r0``, grows to
    ``ρᵢ (1 + g0ᵢ) r0`` and a dying one shrinks to ``α ρᵢ r0``), part of the scene's geometry like
    ``positions``; ``None``: every cell of radius ``r0``, the paper's. Batched noises carry a
    leading axis on every field."""

    omega: np.ndarray
    dying: np.ndarray
    positions: np.ndarray | None = None
    rank: np.ndarray | None = None
    u: np.ndarray | None = None
    z: np.ndarray | None = None
    shrink: np.ndarray | None = None
    necrotic: np.ndarray | None = None
    stiffness: np.ndarray | None = None
    adhesion: np.ndarray | None = None
    radius: np.ndarray | None = None

    def select(self, index) -> "Noise":
        """The noise of the jobs (or seeds) ``index`` of a batched noise: every field indexed."""
        return Noise(*(None if v is None else v[index] for v in self))

    def of_job(self, omega=None, dying=None) -> "Noise":
        """What a running job reads of its noise: ``omega``, ``dying`` (given: these instead, as
        a caller casts them), the mechanisms' ``shrink``, ``necrotic``, ``stiffness``, ``adhesion``
        and the cells' ``radius``."""
        omega = self.omega if omega is None else omega
        dying = self.dying if dying is None else dying
        mechanisms = dict(shrink=self.shrink, necrotic=self.necrotic, stiffness=self.stiffness, adhesion=self.adhesion)
        return Noise(omega, dying, **mechanisms, radius=self.radius)


def draw_noise(seed: int, n_cells: int, d: float, packing: str = "hex", r0: float = 5.0) -> Noise:
    """ω(r) for seed ``seed``: per-cell U(0, 1) draws for Eq. (8), the cells' death order
    (``rank``, one random permutation) and the dying subset of ``d`` (the ``round(d N)`` cells
    first in that order, so nested across ``d``), and for ``packing="disordered"`` the seed's own
    packing of ``n_cells`` cells of radius ``r0`` (:func:`jaxpd.model.packing.disordered_packing`;
    ``"disordered3d"``: :func:`jaxpd.model.packing3d.disordered_ball`), then the streams of the
    mechanisms beyond the paper, ``u`` U(0, 1) and ``z`` N(0, 1) per cell, drawn last so that ω,
    the death order and the packing of every seed are those drawn before they existed.
    The same seed always gives the same noise (NumPy's PCG64)."""
    check_fraction(d)
    if packing not in PACKINGS:
        raise ParameterError(f"packing must be one of {', '.join(PACKINGS)}, got {packing!r}")
    if not is_integer(seed) or seed < 0:
        raise ParameterError(f"seed must be an integer >= 0, got {seed!r}")
    rng = np.random.default_rng(np.random.SeedSequence(int(seed)))
    omega = rng.uniform(0.0, 1.0, size=n_cells)
    rank = _death_rank(rng.permutation(n_cells))
    own = {"disordered": disordered_packing, "disordered3d": disordered_ball}
    positions = own[packing](int(seed), int(n_cells), r0) if packing in OWN_PACKINGS else None
    u = rng.uniform(0.0, 1.0, size=n_cells)
    z = rng.standard_normal(n_cells)
    return Noise(omega=omega, dying=dying_for(rank, d), positions=positions, rank=rank, u=u, z=z)


def _death_rank(order) -> np.ndarray:
    """Each cell's place in a death order: ``rank[order[i]] = i`` for the permutation ``order``
    of the cells (the first ``k`` cells of ``order`` are those of rank below ``k``)."""
    order = np.asarray(order)
    rank = np.empty(order.shape[-1], dtype=np.int64)
    rank[order] = np.arange(order.shape[-1])
    return rank


def dying_for(rank, d) -> np.ndarray:
    """The cells that undergo cell death at death fraction ``d``: ``rank < round(d N)``.

    ``rank`` (N,) or (J, N) (:func:`_death_rank`); ``d`` a number or one per job (J,), each in
    ``[0, 1]``. Returns bool (N,) or (J, N). The sets of one rank are nested: a cell dying at
    ``d`` dies at every larger ``d``."""
    rank = np.asarray(rank)
    d = np.asarray(d, dtype=float)
    if d.ndim > 1 or (d.ndim == 1 and rank.ndim != 2) or (d.ndim == 1 and d.shape[0] != rank.shape[0]):
        raise ParameterError(f"d must be a number or one value per job of rank {rank.shape}, got shape {d.shape}")
    if not np.all(np.isfinite(d)) or np.any(d < 0.0) or np.any(d > 1.0):
        raise ParameterError(f"d (fraction of dying cells) must lie in [0, 1], got {show(d)}")
    count = np.round(d * rank.shape[-1]).astype(np.int64)
    return rank < (count[..., None] if d.ndim == 1 else count)


def _close_pair(pos: np.ndarray, limit: float) -> tuple[int, int, float] | None:
    """The closest pair ``(i, j, distance)`` of the cells ``pos`` (N, D) if one is closer than
    ``limit``, else ``None``. Linear-logarithmic even when many cells coincide: a bin of side
    ``limit`` holding more than ``2^D`` cells must hold such a pair (its ``2^D`` half-size sub-bins
    are narrower than ``limit``), which is searched among ``2^D + 1`` of them; otherwise no region
    is dense and a k-d tree finds each cell's nearest neighbour."""
    from scipy.spatial import cKDTree

    cap = 2 ** pos.shape[1]
    bins = np.floor((pos - pos.min(axis=0)) / limit).astype(np.int64)
    _, inverse, counts = np.unique(bins, axis=0, return_inverse=True, return_counts=True)
    full = np.flatnonzero(counts > cap)
    if full.size:
        members = np.flatnonzero(inverse.ravel() == full[0])[: cap + 1]
        gaps = np.linalg.norm(pos[members, None] - pos[None, members], axis=-1) + np.diag(np.full(cap + 1, np.inf))
        a, b = np.unravel_index(np.argmin(gaps), gaps.shape)
        i, j, gap = members[a], members[b], gaps[a, b]
    else:
        distance, index = cKDTree(pos).query(pos, k=2)
        i = int(np.argmin(distance[:, 1]))
        j, gap = index[i, 1] if index[i, 1] != i else index[i, 0], distance[i, 1]  # a twin may come first
    return (int(min(i, j)), int(max(i, j)), float(gap)) if gap < limit else None


def _overlapping_pair(pos: np.ndarray, r0: float, radius) -> tuple[int, int, float, float] | None:
    """The pair ``(i, j, distance, limit)`` of the cells ``pos`` (N, D) whose centres are closest
    to each other relative to ``limit = (1 − OVERLAP) (ρᵢ + ρⱼ) r0`` among those closer than it,
    else ``None``; ``radius`` (N,) the cells' ρ, or ``None`` (every ρ 1: one limit, ``r0``). Any
    pair closer than the smallest cells' limit is one (:func:`_close_pair`, fast where cells
    coincide); past it no region is dense, so the pairs within the largest cells' limit are few."""
    from scipy.spatial import cKDTree

    scale = (1.0 - OVERLAP) * r0
    smallest = 2.0 * scale * (1.0 if radius is None else float(np.min(radius)))
    pair = _close_pair(pos, smallest)
    if pair is not None:
        return (*pair, smallest if radius is None else scale * (radius[pair[0]] + radius[pair[1]]))
    if radius is None:
        return None
    pairs = cKDTree(pos).query_pairs(2.0 * scale * float(np.max(radius)), output_type="ndarray")
    gaps = np.linalg.norm(pos[pairs[:, 0]] - pos[pairs[:, 1]], axis=-1)
    limits = scale * (radius[pairs[:, 0]] + radius[pairs[:, 1]])
    if not np.any(gaps < limits):
        return None
    worst = int(np.argmin(gaps / limits))
    return int(pairs[worst, 0]), int(pairs[worst, 1]), float(gaps[worst]), float(limits[worst])


def _check_spacing(pos: np.ndarray, r0: float, radius=None) -> None:
    """Refuse a scene whose cells coincide or overlap beyond :data:`OVERLAP` (of radii ``ρ r0``,
    ``radius`` the cells' ρ or ``None`` for all 1), naming the cells; every distinct packing of a
    batched ``pos`` (J, N, D) (with its radii) is checked once."""
    packings = pos.reshape(-1, *pos.shape[-2:])
    radii = None if radius is None else np.reshape(radius, (-1, pos.shape[-2]))
    if radii is not None:  # a shared packing with radii per job, or one set of radii for every packing
        jobs = max(len(packings), len(radii))
        packings, radii = (
            np.broadcast_to(packings, (jobs, *packings.shape[1:])),
            np.broadcast_to(radii, (jobs, radii.shape[1])),
        )
    new = np.ones(len(packings), bool)
    new[1:] = np.any(packings[1:] != packings[:-1], axis=(1, 2))  # jobs of one seed share a packing
    if radii is not None:
        new[1:] |= np.any(radii[1:] != radii[:-1], axis=1)
    for job in np.flatnonzero(new):
        pair = _overlapping_pair(packings[job], r0, None if radii is None else radii[job])
        if pair is None:
            continue
        i, j, gap, limit = pair
        where = f" of job {job}" if pos.ndim == 3 or np.ndim(radius) == 2 else ""
        if gap == 0.0:
            raise ParameterError(f"positions: cells {i} and {j}{where} coincide, at {packings[job][i].tolist()} μm")
        sizes = (
            f"radius r0 = {r0:g} μm"
            if radii is None
            else f"radii {radii[job][i] * r0:.3g} and {radii[job][j] * r0:.3g} μm"
        )
        raise ParameterError(
            f"positions: cells {i} and {j}{where} overlap: their centres are {gap:.3g} μm apart, closer than "
            f"{limit:g} μm (cells of {sizes} may overlap by at most {OVERLAP:g} of a diameter)"
        )


def check_scene(positions, noise: Noise, r0: float = 5.0) -> tuple[np.ndarray, Noise]:
    """Validate a scene: positions (N, D) finite, D = 2 or 3 (or (J, N, D), one packing per job
    of a batched noise), no two cells of radius ``r0`` coinciding or overlapping beyond
    :data:`OVERLAP`, omega (..., N) in [0, 1], dying (..., N) bool, and the cells' ``radius`` over
    ``r0`` where the noise has one (:func:`_check_radius`); a NaN is named as NaN. Returns
    ``(positions, noise)``; the noise's own ``positions`` field is not checked here
    (:func:`jaxpd.solve.driver.prepare_scene` moves it into ``positions`` first)."""
    pos = check_real("positions", positions)
    if pos.ndim not in (2, 3) or pos.shape[-1] not in _DIMENSIONS or pos.shape[-2] < 1:
        raise ParameterError(
            f"positions must be an array of shape (N, 2) or (N, 3) with N >= 1 (or (J, N, 2) or "
            f"(J, N, 3), one packing per job), got {pos.shape}"
        )
    bad = non_finite(pos, "(job, cell, coordinate)" if pos.ndim == 3 else "(cell, coordinate)")
    if bad is not None:
        raise ParameterError(f"positions must be finite numbers, got {bad}")
    n = pos.shape[-2]
    omega = check_real("omega", noise.omega)
    dying = np.asarray(noise.dying)
    if dying.dtype.kind not in "biuf":
        raise ParameterError(f"dying must be a boolean array (or 0/1), got values of type {dying.dtype}")
    if omega.ndim < 1 or omega.shape[-1] != n:
        raise ParameterError(f"omega must have shape ({n},) to match positions, got {omega.shape}")
    if pos.ndim == 3 and omega.shape[:-1] != pos.shape[:1]:
        raise ParameterError(f"positions of shape {pos.shape} need one packing per job of omega {omega.shape}")
    bad = non_finite(omega, "cell" if omega.ndim == 1 else "(job, cell)")
    if bad is not None:
        raise ParameterError(f"omega (the Eq. 8 draws) must be finite numbers in [0, 1], got {bad}")
    if np.any(omega < 0) or np.any(omega > 1):
        raise ParameterError("omega (the Eq. 8 draws) must lie in [0, 1]")
    if dying.shape != omega.shape:
        raise ParameterError(f"dying must have shape {omega.shape} to match omega, got {dying.shape}")
    if dying.dtype != bool:
        if not np.all(np.isin(dying, (0, 1))):
            raise ParameterError("dying must be a boolean array (or 0/1)")
        dying = dying.astype(bool)
    radius = None if noise.radius is None else _check_radius(noise.radius, omega.shape)
    _check_spacing(pos, r0, radius)  # last: the dearest check, after the cheap ones have named their arrays
    return pos, Noise(omega=omega, dying=dying, radius=radius)


def _check_radius(radius, shape) -> np.ndarray:
    """The cells' radii over ``r0`` (``Noise.radius``) as floats, refused unless of ``shape`` (that
    of omega), finite and positive."""
    rho = check_real("radius", radius)
    if rho.shape != shape:
        raise ParameterError(
            f"radius (each cell's radius over r0) must have shape {shape} to match omega, got {rho.shape}"
        )
    bad = non_finite(rho, "cell" if rho.ndim == 1 else "(job, cell)")
    if bad is not None or np.any(rho <= 0):
        raise ParameterError(f"radius (each cell's radius over r0) must be finite numbers > 0, got {bad or show(rho)}")
    return rho


def load_scene(path) -> tuple[np.ndarray, Noise]:
    """Read a scene file (``.npz`` with ``positions`` (N×2 or N×3, μm), ``omega`` (N), ``dying`` (N),
    and optionally ``radius`` (N), each cell's radius over ``r0``: ``Noise.radius``, ``None`` where
    the file has none, so every cell has radius ``r0``)."""
    try:
        f = np.load(path, allow_pickle=False)
        if not isinstance(f, np.lib.npyio.NpzFile):
            raise ValueError("a single array, not an .npz archive of named arrays")
    except Exception as exc:  # missing, unreadable, not an npz, ...
        raise ParameterError(f"scene file {path} is not a readable .npz file: {exc}") from None
    with f:
        missing = [k for k in ("positions", "omega", "dying") if k not in f.files]
        if missing:
            raise ParameterError(
                f"scene file {path} lacks array(s) {', '.join(missing)}; it needs positions (N×2 or N×3), "
                "omega (N) and dying (N)"
            )
        try:
            positions, omega, dying = f["positions"], f["omega"], f["dying"]
            radius = f["radius"] if "radius" in f.files else None
        except ValueError as exc:
            if "allow_pickle" in str(exc):
                raise ParameterError(
                    f"scene file {path} holds pickled Python objects, which are never loaded; "
                    "save plain number arrays (jaxpd.save_scene)"
                ) from None
            raise ParameterError(f"scene file {path} is not a readable .npz file: {exc}") from None
        except Exception as exc:
            raise ParameterError(f"scene file {path} is not a readable .npz file: {exc}") from None
    try:
        n = len(positions) if np.ndim(positions) == 2 else None
        for name, a in (("omega", omega), ("dying", dying), ("radius", radius)):
            if a is not None and (np.ndim(a) != 1 or (n is not None and len(a) != n)):
                raise ParameterError(
                    f"{name} must have shape ({n if n is not None else 'N'},), one value per cell "
                    f"of positions, got shape {np.shape(a)}"
                )
        return check_scene(positions, Noise(omega=omega, dying=dying, radius=radius))
    except ParameterError as exc:
        raise ParameterError(f"scene file {path}: {exc}") from None


def save_scene(path, positions, noise: Noise) -> None:
    """Write a scene file that :func:`load_scene` (and ``jaxpd simulate --scene``) reads: the noise's
    ``radius`` too where it has one."""
    pos, noise = check_scene(positions, noise)
    radius = {} if noise.radius is None else {"radius": noise.radius}
    np.savez(path, positions=pos, omega=noise.omega, dying=noise.dying, **radius)
