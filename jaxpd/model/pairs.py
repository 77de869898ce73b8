"""Observed shrinkage from an image pair: the cells of a tissue before and after cell death matched
(by label, or by nearest centroid once the translation is removed), Eq. (11)'s F and Eq. (12)'s g
of the cells present in both (:func:`jaxpd.model.deformation.population_growth`, the model's own
fit), a standard error from a bootstrap over those cells, and the cells that died (present before,
gone after). docs/own_tissue.md."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..checks import ParameterError

__all__ = ["MATCHES", "MIN_COMMON", "Observation", "match_cells", "observe_pair"]

MATCHES = ("labels", "nearest")
"""How the cells of the two images are paired: by their label, or by the nearest centroid."""

MIN_COMMON = 6
"""The fewest cells present in both images that a pair is measured on: Eq. (11) needs 3 in 2-D
(4 in 3-D) not on a line (plane), and the bootstrap a few more to spread."""

BOOTSTRAP = 200
"""Resamples of the cells in the bootstrap standard error of ``g`` (its own error about 5 %)."""


class Observation(NamedTuple):
    """An image pair measured: ``g`` (Eq. 12), ``se`` its bootstrap standard error over cells, ``F``
    (D × D), ``J``, ``fit_residual`` (how far the motion is from F's affine map), ``status`` (a
    :class:`~jaxpd.model.status.Status` name), ``common`` the matched labels (before's), ``died`` the
    labels present before and gone after, and ``d`` the fraction that died."""

    g: float
    se: float
    F: np.ndarray
    J: float
    fit_residual: float
    status: str
    common: np.ndarray
    died: np.ndarray
    d: float


def match_cells(before, after, labels_before, labels_after, match: str = "labels", reach: float = np.inf):
    """Pairs ``(i, j)`` of cell ``i`` of ``before`` (N, D) and ``j`` of ``after`` (M, D): equal labels
    (``match="labels"``), or (``"nearest"``) each after-cell's nearest before-cell once the
    translation between the two is removed, kept where that is mutual and closer than ``reach``."""
    if match not in MATCHES:
        raise ParameterError(f"match must be one of {', '.join(MATCHES)}, got {match!r}")
    if match == "labels":
        _, i, j = np.intersect1d(labels_before, labels_after, return_indices=True)
        return i, j
    from scipy.spatial import cKDTree

    shift = np.mean(after, axis=0) - np.mean(before, axis=0)
    # the dead move the after-image's centroid: the shift once more, as the median motion of the mutual
    # nearest pairs, before the pairs are kept within reach
    for limit in (np.inf, reach, reach):
        _, i = cKDTree(before).query(after - shift)
        _, back = cKDTree(after - shift).query(before)
        near = np.linalg.norm(after - shift - before[i], axis=1) < limit
        j = np.flatnonzero((back[i] == np.arange(len(after))) & near)
        i = i[j]
        shift = np.median(after[j] - before[i], axis=0) if len(j) else shift
    order = np.argsort(i)
    return i[order], j[order]


def observe_pair(before, after, labels_before, labels_after, match: str = "labels", reach: float = np.inf, seed=0):
    """The :class:`Observation` of the cells ``before`` (N, D) and ``after`` (M, D) (μm, labels
    ``labels_before``, ``labels_after``), paired by :func:`match_cells`; refused with fewer than
    :data:`MIN_COMMON` cells in both. The bootstrap draws :data:`BOOTSTRAP` resamples of the pairs
    (seed ``seed``) and its ``se`` is the spread of their defined ``g``."""
    import jax
    import jax.numpy as jnp

    from .deformation import population_growth
    from .status import Status

    i, j = match_cells(before, after, labels_before, labels_after, match, reach)
    if len(i) < MIN_COMMON:
        raise ParameterError(f"the pair has {len(i)} cells in both images; at least {MIN_COMMON} are needed")
    X0, X1 = jnp.asarray(before[i], float), jnp.asarray(after[j], float)
    ones = jnp.ones(len(i), bool)
    fit = population_growth(X0, X1, ones)
    picks = np.random.default_rng(seed).integers(0, len(i), size=(BOOTSTRAP, len(i)))
    boot = jax.vmap(lambda k: population_growth(X0[k], X1[k], ones).g)(jnp.asarray(picks))
    died = np.setdiff1d(np.asarray(labels_before), np.asarray(labels_before)[i])
    return Observation(
        g=float(fit.g),
        se=float(np.nanstd(np.asarray(boot), ddof=1)),
        F=np.asarray(fit.F),
        J=float(fit.J),
        fit_residual=float(fit.fit_residual),
        status=Status.of(int(fit.status)).name.lower(),
        common=np.asarray(labels_before)[i],
        died=died,
        d=len(died) / len(before),
    )
