"""What every sampler returns (:class:`Draws`) and how its chains are judged: the rank-normalised
split ``R̂`` of Vehtari et al. (2021) (the one ``R̂`` of the package, for the random walk and NUTS
alike: numpy and scipy, so the random walk needs no extra) and the bulk effective sample size
(arviz-stats, the ``nuts`` extra; unknown without it)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy import stats

__all__ = ["Draws", "split_r_hat", "bulk_ess", "mixed", "R_HAT_LIMIT", "MIN_ESS_PER_CHAIN"]

R_HAT_LIMIT = 1.01
"""Chains whose rank-normalised split ``R̂`` exceeds this in any dimension have not mixed
(Vehtari et al. 2021)."""

MIN_ESS_PER_CHAIN = 100
"""The bulk effective sample size below which ``R̂`` and the Monte Carlo error are themselves
unreliable: 100 per chain (Vehtari et al. 2021)."""


def _z_scale(x):
    """Normal scores of the ranks of ``x`` (Blom's offset 3/8), its shape kept."""
    rank = stats.rankdata(x, method="average", nan_policy="omit")
    return stats.norm.ppf((rank - 3 / 8) / (rank.size - 2 * (3 / 8) + 1)).reshape(x.shape)


def _r_hat(x):
    """Gelman–Rubin ``R̂`` of the chains ``x`` (chains, draws)."""
    n = x.shape[1]
    between = n * np.var(np.mean(x, axis=1), axis=None, ddof=1)
    within = np.mean(np.var(x, axis=1, ddof=1))
    return np.sqrt((between / within + n - 1) / n)


def _rank_r_hat(x):
    """The larger of the bulk and the folded rank-normalised ``R̂`` of split chains ``x`` (chains, draws)."""
    if np.isnan(x).any() or x.shape[0] < 2 or x.shape[1] < 4:
        return np.nan
    half = x.shape[1] // 2
    split = np.vstack((x[:, :half], x[:, -half:]))
    return max(_r_hat(_z_scale(split)), _r_hat(_z_scale(np.abs(split - np.median(split)))))


def split_r_hat(samples) -> np.ndarray:
    """Rank-normalised split ``R̂`` (the larger of the bulk and the folded one) per dimension of
    ``samples`` (chains, draws, dim): Vehtari et al. (2021), as arviz-stats computes it."""
    samples = np.asarray(samples, float)
    return np.asarray([_rank_r_hat(samples[:, :, i]) for i in range(samples.shape[2])], float)


def bulk_ess(samples) -> np.ndarray:
    """Bulk effective sample size (of the rank-normalised split chains) per dimension of
    ``samples`` (chains, draws, dim), by arviz-stats; NaN (unknown) without it."""
    samples = np.asarray(samples, float)
    try:
        from arviz_stats.base import array_stats
    except ImportError:
        return np.full(samples.shape[2], np.nan)
    return np.asarray(array_stats.ess(samples, chain_axis=0, draw_axis=1, method="bulk"), float)


def mixed(r_hat, limit: float = R_HAT_LIMIT) -> bool:
    """Whether every dimension's ``R̂`` is at most ``limit`` (finite)."""
    r = np.asarray(r_hat, float)
    return bool(np.all(np.isfinite(r)) and np.all(r <= limit))


class Draws(NamedTuple):
    """A sampler's result: ``samples`` (chains, draws, dim) in the original space (inside the
    box); ``r_hat`` (:func:`split_r_hat`) and ``ess`` (bulk) per dimension; ``acceptance`` the
    mean acceptance rate of the draws; ``divergences`` the divergent transitions among them (NUTS;
    0 for the random walk); ``step_size`` (chains,) each chain's adapted step size; ``sampler``
    its name."""

    samples: np.ndarray
    r_hat: np.ndarray
    ess: np.ndarray
    acceptance: float
    divergences: int
    step_size: np.ndarray
    sampler: str = "NUTS (blackjax, window adaptation)"

    def problems(self, names=None) -> list[str]:
        """One sentence per reason not to trust the draws: ``R̂`` above :data:`R_HAT_LIMIT`
        (or not finite), bulk ESS below :data:`MIN_ESS_PER_CHAIN` per chain (when known),
        divergences. Empty when none; ``names`` label the dimensions (default ``x0``, ``x1``, ...)."""
        names = list(names) if names is not None else [f"x{i}" for i in range(self.samples.shape[2])]
        chains, out = self.samples.shape[0], []
        bad = [i for i, r in enumerate(self.r_hat) if not r <= R_HAT_LIMIT]
        if bad:
            worst = max(bad, key=lambda i: self.r_hat[i] if np.isfinite(self.r_hat[i]) else np.inf)
            out.append(
                f"the chains did not mix: R-hat of {names[worst]} = {self.r_hat[worst]:.3f} > {R_HAT_LIMIT} "
                f"({len(bad)} of {len(names)} names above): they may sit in different modes, so the intervals "
                "may miss one"
            )
        low = [i for i, e in enumerate(self.ess) if np.isfinite(e) and not e >= MIN_ESS_PER_CHAIN * chains]
        if low:
            worst = min(low, key=lambda i: self.ess[i])
            out.append(
                f"too few effective draws: bulk ESS of {names[worst]} = {self.ess[worst]:.0f} < "
                f"{MIN_ESS_PER_CHAIN} per chain × {chains} chains"
            )
        if self.divergences:
            out.append(f"{self.divergences} divergent transitions: the draws may miss part of the density")
        return out
