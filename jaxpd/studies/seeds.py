"""Seed statistics: what a study reports of the spread of ``g`` over seeds, computed once.

:func:`masked_moments` is the one computation behind every seed mean and spread: the mean and
variance over the leading (seed) axis of the entries that count (:func:`finite_mean`,
:func:`seed_mean`, :func:`seed_stats`, :class:`SeedMeans`, :func:`seed_spread`);
:func:`standard_error` turns a spread and a count into the standard error of the mean.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..model.status import Status

__all__ = [
    "SeedMeans",
    "masked_moments",
    "finite_mean",
    "seed_mean",
    "seed_stats",
    "standard_error",
    "sweep_means",
    "seed_spread",
    "t_half_width",
    "pooled_correlation",
]


class SeedMeans(NamedTuple):
    """Seed means ``g`` (A, D) of the paper's model on the grid ``alpha`` (A,) × ``d`` (D,),
    their standard errors ``se``, and the per-seed values ``per_seed`` (R, A, D) (NaN where a
    simulation did not converge; those are left out of the means and counted in ``n_failed``).
    With ``Settings(derivatives=True)``, ``dg_dalpha`` (A, D) is the seed mean of the AD
    derivative ``∂g/∂α`` (over the seeds where it is finite), else ``None``."""

    alpha: np.ndarray
    d: np.ndarray
    g: np.ndarray
    se: np.ndarray
    per_seed: np.ndarray
    n_failed: int
    dg_dalpha: np.ndarray | None = None

    @classmethod
    def of(cls, alpha, d, per_seed) -> "SeedMeans":
        """The means of ``per_seed`` (R, A, D) (NaN: not converged) on the grid ``alpha`` × ``d``."""
        per_seed = np.asarray(per_seed, float)
        mean, se, _ = finite_mean(per_seed)
        return cls(
            alpha=np.atleast_1d(np.asarray(alpha, float)),
            d=np.atleast_1d(np.asarray(d, float)),
            g=mean,
            se=se,
            per_seed=per_seed,
            n_failed=int((~np.isfinite(per_seed)).sum()),
        )

    def select(self, seeds=None, d=None) -> "SeedMeans":
        """The means over a subset of the seeds (row indices into ``per_seed``) and/or at the death
        fractions ``d`` only (the nearest of ``self.d``). ``dg_dalpha`` is kept (sliced in ``d``)
        only when every seed is kept."""
        per_seed, dg = self.per_seed, self.dg_dalpha
        d_values = self.d
        if d is not None:
            cols = [int(np.argmin(np.abs(self.d - x))) for x in np.atleast_1d(d)]
            per_seed, d_values = per_seed[:, :, cols], self.d[cols]
            dg = None if dg is None else dg[:, cols]
        if seeds is not None:
            per_seed, dg = per_seed[np.asarray(seeds)], None
        mean, se, _ = finite_mean(per_seed)
        return self._replace(
            d=d_values, g=mean, se=se, per_seed=per_seed, dg_dalpha=dg, n_failed=int((~np.isfinite(per_seed)).sum())
        )


def masked_moments(values, ok):
    """Mean and variance (ddof 1) over the leading (seed) axis of the entries where ``ok``, and
    their count: the one computation behind every seed mean (:func:`finite_mean`,
    :func:`seed_stats`). Mean 0 where nothing counts, variance 0 where fewer than
    two entries do; callers mark those as they need."""
    values = np.asarray(values, dtype=float)
    count = ok.sum(axis=0)
    mean = np.where(ok, values, 0).sum(axis=0) / np.maximum(count, 1)
    var = np.where(ok, (values - mean) ** 2, 0).sum(axis=0) / np.maximum(count - 1, 1)
    return mean, var, count


def finite_mean(values):
    """Mean over the leading (seed) axis of the finite entries, its standard error and the count
    (mean 0 and standard error 0 where nothing is finite)."""
    mean, var, count = masked_moments(values, np.isfinite(values))
    return mean, np.sqrt(var / np.maximum(count, 1)), count


def seed_mean(g) -> np.ndarray:
    """The mean of ``g (R, C)`` over the seeds that converged at each sample (NaN where none did)."""
    g = np.asarray(g, dtype=float)
    mean, _, count = masked_moments(g, np.isfinite(g))
    return np.where(count > 0, mean, np.nan)


def seed_stats(g, status):
    """Mean and standard deviation (ddof 1) over the seed axis (axis 0) of the simulations that
    converged; returns ``(mean, std, n_ok, n_failed)``. Non-converged simulations are counted
    in ``n_failed`` and left out (mean NaN where none converged, std NaN where fewer than two)."""
    g = np.asarray(g, dtype=float)
    ok = (np.asarray(status) == Status.CONVERGED) & np.isfinite(g)
    mean, var, n_ok = masked_moments(g, ok)
    n_failed = (~ok).sum(axis=0)
    mean = np.where(n_ok > 0, mean, np.nan)
    std = np.where(n_ok > 1, np.sqrt(var), np.nan)
    return mean, std, n_ok.astype(int), n_failed.astype(int)


def standard_error(std, n_ok):
    """The standard error ``std / sqrt(n_ok)`` of a seed mean from the spread (ddof 1) and the
    count of the seeds that converged (:func:`seed_stats`), NaN where fewer than two did."""
    n_ok = np.asarray(n_ok)
    return np.where(n_ok > 1, np.asarray(std, dtype=float) / np.sqrt(np.maximum(n_ok, 1)), np.nan)


def sweep_means(sweep) -> SeedMeans:
    """The seed means of a Fig. 6 sweep (:class:`jaxpd.studies.sweeps.Sweep` of ``g`` along ``d``,
    one curve per ``α``) as a :class:`SeedMeans` grid ``alpha × d`` (effective; non-converged
    simulations NaN, left out)."""
    curves = sweep.lines["g"]
    per_seed = np.stack(
        [np.where(np.asarray(c.status) == Status.CONVERGED, c.per_seed, np.nan) for c in curves.values()], axis=1
    )  # (R, A, D)
    return SeedMeans.of(list(curves), sweep.x_effective, per_seed)


def seed_spread(means: SeedMeans) -> SeedMeans:
    """The standard deviation of ``g`` over seeds on the grid of ``means`` (as ``g``) with its
    standard error ``s / sqrt(2 (n − 1))`` (as ``se``), to fit a surrogate of the seed spread."""
    ok = np.isfinite(means.per_seed)
    _, var, n = masked_moments(means.per_seed, ok)
    sd = np.sqrt(var)
    return means._replace(g=sd, se=np.maximum(sd, 1e-6) / np.sqrt(2 * np.maximum(n - 1, 1)))


def t_half_width(values, conf_level: float = 0.95, single=np.nan):
    """The Student-t half-width of the mean over the leading (seed) axis of ``values`` (R, ...):
    ``t_{R−1}(0.5 + conf_level / 2) · s / sqrt(R)`` with ``s`` the spread (ddof 1); ``single``
    (NaN unless told, e.g. 0 for a bound that has no sampling part) wherever R = 1."""
    from scipy import stats

    values = np.asarray(values, dtype=float)
    R = len(values)
    if R < 2:
        return np.full(values.shape[1:], single, dtype=float)[()]
    q = stats.t.ppf(0.5 + conf_level / 2, R - 1)
    return q * values.std(axis=0, ddof=1) / np.sqrt(R)


def pooled_correlation(per_seed):
    """The correlation over seeds of ``g`` between death fractions, ``per_seed`` (R, P, D),
    averaged over the P points where it is defined (identity where no point defines it)."""
    per_seed = np.asarray(per_seed, float)
    D = per_seed.shape[-1]
    acc, count = np.zeros((D, D)), 0
    for p in range(per_seed.shape[1]):
        x = per_seed[:, p, :]
        x = x[np.all(np.isfinite(x), axis=1)]
        if len(x) > 2 and np.all(np.std(x, axis=0) > 0):
            acc += np.corrcoef(x, rowvar=False).reshape(D, D)
            count += 1
    return np.eye(D) if count == 0 else acc / count
