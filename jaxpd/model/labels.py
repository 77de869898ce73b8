"""A tissue of the user's own: a scene (:func:`jaxpd.save_scene`'s positions and noise) from a
segmented microscope image, a label image with one positive integer per cell or nucleus and 0
for background, in 2-D or as a 3-D stack (docs/own_tissue.md).

Positions are the labels' centroids in μm, ``(x, y)`` = (column, row) times the pixel size in
2-D and ``(x, y, z)`` = (column, row, plane) times the voxel size in 3-D; a pixel's centre is at
its index. Sizes are equivalent radii: ``kind="cells"`` the radius of the disc (ball) of the
label's area (volume), ``kind="nuclei"`` that of the cell around each nucleus, its Voronoi region
among the centroids clipped to ``max_radius`` and to the image. Each cell enters the model at
its own measured radius: the scene's ``Noise.radius`` is each radius over the model's ``r0``
(``ρᵢ = rᵢ / r0``), the positions are left in μm as measured. :func:`in_model_units` gives the
older reading instead, every cell of radius ``r0`` and the positions scaled so that the median
measured radius is ``r0``.

Needs the ``images`` extra (``pip install 'jaxpd[images]'``): scikit-image for the labels'
regions, tifffile for TIFF stacks."""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import numpy as np

from ..checks import ParameterError, check_fraction, is_integer
from .params import Material
from .scene import Noise, check_scene, draw_noise

__all__ = ["TissueScene", "in_model_units", "read_labels", "scene_from_labels"]

INSTALL = "pip install 'jaxpd[images]'"
"""The one line that installs what reading label images needs."""

KINDS = ("cells", "nuclei")
"""What a label is: a whole cell (its area is the cell's) or a nucleus (the cell is its Voronoi region)."""

NUCLEUS_REACH = 2.0
"""Default ``max_radius`` of ``kind="nuclei"``: this many times the median nucleus's equivalent
radius, so an isolated nucleus's cell is no larger than that and a packed one is its Voronoi region."""


class TissueScene(NamedTuple):
    """A scene read from a label image: ``positions`` (N, D) μm, ``noise`` (:class:`jaxpd.Noise`,
    ``omega`` drawn from the seed, ``dying`` as asked), ``radii`` (N,) the measured equivalent radii in
    μm (the noise's ``radius`` is them over the model's ``r0``), ``labels`` (N,) each cell's label,
    ``r0`` the median measured radius (μm), ``border`` the labels touching the image's edge (dropped
    or kept), ``isolated`` the labels with no horizon partner and ``pieces`` the separate clusters'
    sizes (largest first), both at the default horizon factor δ and the cells' measured radii."""

    positions: np.ndarray
    noise: Noise
    radii: np.ndarray
    labels: np.ndarray
    r0: float
    border: np.ndarray
    isolated: np.ndarray
    pieces: np.ndarray


def _imports():
    """scikit-image's ``measure``, or a refusal naming the line that installs it."""
    try:
        from skimage import measure
    except ImportError:
        raise ParameterError(f"reading label images needs the images extra: {INSTALL}") from None
    return measure


def read_labels(path) -> np.ndarray:
    """The label image of ``path``: a TIFF (tifffile), PNG (Pillow) or ``.npy`` file; refused unless
    it is one of these and readable."""
    path = Path(path)
    suffix = path.suffix.lower()
    try:
        if suffix == ".npy":
            return np.load(path, allow_pickle=False)
        if suffix in (".tif", ".tiff"):
            _imports()
            import tifffile

            return tifffile.imread(path)
        if suffix == ".png":
            from PIL import Image

            with Image.open(path) as im:
                return np.asarray(im)
    except Exception as exc:  # missing, damaged, not an image
        raise ParameterError(f"labels file {path} is not a readable image: {exc}") from None
    raise ParameterError(f"labels file {path} must be a TIFF (.tif, .tiff), PNG (.png) or .npy file, got {suffix!r}")


def check_labels(labels, pixel_size) -> tuple[np.ndarray, np.ndarray]:
    """The label image as int64 and its spacing per axis (μm, in the image's axis order), checked:
    2-D or 3-D, integer labels >= 0, at least two cells; ``pixel_size`` a positive number (2-D) or one
    per axis ``(Z, Y, X)`` (3-D, which needs it)."""
    a = np.asarray(labels)
    if a.dtype.kind not in "iub" or a.ndim not in (2, 3):
        what = f"values of type {a.dtype}" if a.dtype.kind not in "iub" else f"shape {a.shape}"
        raise ParameterError(f"labels must be a 2-D image or 3-D stack of integer labels, got {what}")
    if a.size and a.min() < 0:
        raise ParameterError(f"labels must be >= 0 (0 for background), got {a.min()}")
    spacing = np.atleast_1d(np.asarray(pixel_size, dtype=object))
    if spacing.size == 1 and a.ndim == 3:
        raise ParameterError("a 3-D stack needs its voxel size Z,Y,X in μm (--voxel-size), not one pixel size")
    spacing = np.broadcast_to(spacing, (a.ndim,)) if spacing.size == 1 else spacing
    try:
        spacing = np.array([float(s) for s in spacing])
        ok = spacing.shape == (a.ndim,) and bool(np.all(np.isfinite(spacing) & (spacing > 0)))
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise ParameterError(f"pixel size must be a positive number of μm (3-D: one per axis Z,Y,X), got {pixel_size}")
    n = np.unique(a[a > 0]).size
    if n < 2:
        what = "no cell (an empty image)" if n == 0 else "a single cell"
        raise ParameterError(f"labels hold {what}; a scene needs 2 or more")
    return a.astype(np.int64), spacing


def _split_labels(a: np.ndarray, measure) -> list[int]:
    """The labels whose pixels form more than one connected region (neighbours across faces,
    edges and corners)."""
    parts = measure.label(a, background=0, connectivity=a.ndim)
    pairs = np.unique(np.stack([parts[a > 0], a[a > 0]]), axis=1)
    values, counts = np.unique(pairs[1], return_counts=True)
    return values[counts > 1].tolist()


def _border_labels(a: np.ndarray) -> np.ndarray:
    """The labels with a pixel on the image's edge."""
    edge = np.concatenate([np.take(a, i, axis=k).ravel() for k in range(a.ndim) for i in (0, -1)])
    return np.unique(edge[edge > 0])


def _regions(a: np.ndarray, spacing: np.ndarray, measure) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each label's value, centroid (μm, axes reversed to x, y(, z)) and area (volume) in μm²
    (μm³)."""
    props = measure.regionprops(a)
    labels = np.array([p.label for p in props], dtype=np.int64)
    centroids = np.array([p.centroid for p in props]) * spacing
    sizes = np.array([p.area for p in props], dtype=float) * float(np.prod(spacing))
    return labels, centroids[:, ::-1], sizes


def equivalent_radius(size, dim: int):
    """The radius of the disc of area ``size`` (dim 2) or the ball of volume ``size`` (dim 3)."""
    size = np.asarray(size, dtype=float)
    return np.sqrt(size / np.pi) if dim == 2 else np.cbrt(3.0 * size / (4.0 * np.pi))


def voronoi_sizes(shape, spacing, centres, max_radius: float) -> np.ndarray:
    """The area (volume) of each centre's Voronoi region within ``max_radius`` of it and inside the
    image of ``shape`` (pixels of ``spacing`` μm, centres in μm as x, y(, z)), counted on the pixels,
    one row (plane) at a time so that a large stack needs no grid of all its voxels."""
    from scipy.spatial import cKDTree

    tree = cKDTree(centres)
    axes = [np.arange(n) * s for n, s in zip(shape[1:], spacing[1:])]
    rest = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, len(shape) - 1)
    counts = np.zeros(len(centres), dtype=np.int64)
    for i in range(shape[0]):
        points = np.column_stack([np.full(len(rest), i * spacing[0]), rest])[:, ::-1]
        distance, owner = tree.query(points, distance_upper_bound=max_radius)
        counts += np.bincount(owner[np.isfinite(distance)], minlength=len(centres))
    return counts * float(np.prod(spacing))


def _dying(labels: np.ndarray, dying, a: np.ndarray, d, seed) -> np.ndarray:
    """Which cells die: the labels listed in ``dying``, those that a second label image ``dying``
    (``a``'s shape) covers on more than half their pixels, or, with ``dying=None``, the ``round(d N)``
    cells of seed ``seed``'s death order (:func:`jaxpd.draw_noise`)."""
    if dying is None:
        return draw_noise(seed, len(labels), check_fraction(d)).dying
    if d is not None:
        raise ParameterError("give the dying cells as labels or an image, or a fraction d with a seed, not both")
    marks = np.asarray(dying)
    if marks.shape == a.shape:
        inside = np.bincount(a.ravel(), weights=(marks.ravel() > 0), minlength=labels.max() + 1)
        total = np.bincount(a.ravel(), minlength=labels.max() + 1)
        return inside[labels] > 0.5 * total[labels]
    if marks.ndim > 1:
        raise ParameterError(f"a dying image must have the labels' shape {a.shape}, got {marks.shape}")
    if marks.dtype.kind not in "iu" and not all(is_integer(m) for m in marks):
        raise ParameterError(f"dying must be labels (integers) or an image of the labels' shape {a.shape}")
    unknown = sorted(set(marks.astype(np.int64).tolist()) - set(labels.tolist()))
    if unknown:
        raise ParameterError(f"dying labels {unknown[:10]} are not cells of the scene (absent, or dropped at the edge)")
    return np.isin(labels, marks)


def _pieces(positions: np.ndarray, radii: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The cells with no partner (a cell within the larger of the two horizons ``2 δ rᵢ``, δ its
    default, ``rᵢ`` each cell's radius: Eqs. 1–3) and the sizes of the connected clusters that the
    horizons link, largest first."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    from .params import Params

    reach = 2.0 * Params().delta * np.asarray(radii, float)
    pairs = cKDTree(positions).query_pairs(float(np.max(reach)), output_type="ndarray")
    gaps = np.linalg.norm(positions[pairs[:, 0]] - positions[pairs[:, 1]], axis=-1)
    pairs = pairs[gaps < np.maximum(reach[pairs[:, 0]], reach[pairs[:, 1]])]
    n = len(positions)
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, piece = connected_components(graph, directed=False)
    degree = np.bincount(pairs.ravel(), minlength=n)
    return np.flatnonzero(degree == 0), np.sort(np.bincount(piece))[::-1]


def scene_from_labels(
    labels,
    pixel_size,
    kind: str = "cells",
    *,
    dying=None,
    d=None,
    seed: int = 0,
    drop_border: bool = False,
    max_radius: float | None = None,
    allow_pieces: bool = False,
    r0: float | None = None,
) -> TissueScene:
    """The scene of a label image (module docstring): every input checked before any work, labels
    that are not one connected region refused naming them, border labels kept unless
    ``drop_border``, and a scene whose horizon links it into more than one piece refused unless
    ``allow_pieces``. ``pixel_size`` μm (2-D) or ``(Z, Y, X)`` μm (3-D); ``dying`` labels, or a
    second image whose positive pixels cover the dying cells, or ``None`` and a fraction ``d``
    (default 0) of seed ``seed``'s death order; ``max_radius`` (μm, ``kind="nuclei"`` only) the
    largest reach of a nucleus's cell (default :data:`NUCLEUS_REACH` times the median nucleus radius);
    ``r0`` (μm) the model's radius unit the cells' radii are given in (``Noise.radius = radii / r0``;
    default ``Material().r0``, that of the default settings)."""
    if kind not in KINDS:
        raise ParameterError(f"kind must be one of {', '.join(KINDS)}, got {kind!r}")
    for name, value in (("max_radius", max_radius), ("r0", r0)):
        if value is not None and not (np.isfinite(value) and value > 0):
            raise ParameterError(f"{name} must be a positive number of μm, got {value}")
    a, spacing = check_labels(labels, pixel_size)
    measure = _imports()
    split = _split_labels(a, measure)
    if split:
        raise ParameterError(f"labels {split[:10]} are not contiguous regions (each cell must be one region)")
    border = _border_labels(a)
    if drop_border:
        a = np.where(np.isin(a, border), 0, a)
        check_labels(a, spacing)  # what is left must still be two cells or more
    ids, positions, sizes = _regions(a, spacing, measure)
    radii = equivalent_radius(sizes, a.ndim)
    if kind == "nuclei":
        reach = NUCLEUS_REACH * float(np.median(radii)) if max_radius is None else float(max_radius)
        radii = equivalent_radius(voronoi_sizes(a.shape, spacing, positions, reach), a.ndim)
    dead = _dying(ids, dying, a, 0.0 if dying is None and d is None else d, seed)
    r0 = Material().r0 if r0 is None else float(r0)
    noise = draw_noise(seed, len(ids), 0.0)
    positions, noise = check_scene(positions, Noise(omega=noise.omega, dying=dead, radius=radii / r0), r0)
    isolated, pieces = _pieces(positions, radii)
    if len(pieces) > 1 and not allow_pieces:
        raise ParameterError(
            f"the scene falls apart into {len(pieces)} pieces of {pieces[:10].tolist()} cells at the horizons "
            f"2 δ r (labels with no partner: {ids[isolated][:10].tolist()}); allow it with --allow-pieces"
        )
    return TissueScene(positions, noise, radii, ids, float(np.median(radii)), border, ids[isolated], pieces)


def in_model_units(scene: TissueScene, r0: float) -> TissueScene:
    """``scene`` read with one radius for every cell, the reading before each cell had its own: its
    lengths (positions, radii, ``r0``) scaled by ``r0 / scene.r0`` so that its median cell has the
    model's radius ``r0``, and no radii in its noise (every cell of radius ``r0``)."""
    scale = r0 / scene.r0
    noise = scene.noise._replace(radius=None)
    return scene._replace(positions=scene.positions * scale, noise=noise, radii=scene.radii * scale, r0=float(r0))
