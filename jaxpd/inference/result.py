"""The one result type of every posterior (:class:`Posterior`, on a grid or from draws) and the one
convention its intervals follow (:data:`INTERVAL`)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .diagnostics import R_HAT_LIMIT, Draws, mixed
from .observations import Observations

__all__ = ["INTERVAL", "Posterior", "prior_sd", "from_draws"]

INTERVAL = (0.05, 0.95)
"""Every posterior reports, per name, its median and the equal-tailed 90% credible interval
between these two quantiles (``ci90``), beside its mean and standard deviation. 90%, not 95%:
the coverage benchmark of docs/posterior.md measures the 90% intervals (with a few dozen
observations a 95% interval's misses are too rare to count), and the median, not the mean, is
the centre of an equal-tailed interval."""


def prior_sd(lo, hi) -> float:
    """Standard deviation of the uniform prior on ``[lo, hi]``."""
    return float((hi - lo) / np.sqrt(12.0))


class Posterior(NamedTuple):
    """Per name of ``names``: ``median``, ``ci90`` (:data:`INTERVAL`, ``[lo, hi]``), ``mean``,
    ``sd`` and the prior's ``prior_sd``; ``observations`` what was observed; ``likelihood`` the
    noise terms and the emulator's errors; ``diagnostics`` of the sampler (its name, chains,
    acceptance, per-name ``r_hat`` and ``ess``, ``mixed``) or of the grid; ``problems`` one
    sentence per reason not to trust the result (empty: none); ``reach`` one record per
    observation (:func:`jaxpd.inference.observations.reach`). A grid posterior (one name) has
    ``grid`` and ``density``; a sampled one ``samples`` (chains × draws, k) and ``draws`` (the
    sampler's :class:`jaxpd.inference.diagnostics.Draws`, chains kept apart)."""

    names: tuple
    median: dict
    ci90: dict
    mean: dict
    sd: dict
    prior_sd: dict
    observations: Observations
    likelihood: dict
    diagnostics: dict
    problems: list
    reach: list
    grid: np.ndarray | None = None
    density: np.ndarray | None = None
    samples: np.ndarray | None = None
    draws: Draws | None = None

    @property
    def observed(self) -> np.ndarray:
        """The observed values (in the order of ``observations``)."""
        return self.observations.values

    @property
    def d(self) -> np.ndarray:
        """The death fraction of each observation (NaN: the design's fixed one)."""
        return self.observations.d

    def record(self) -> dict:
        """The JSON keys of ``posterior.json``: ``<name>_median``, ``_ci90``, ``_mean``, ``_sd``,
        ``_sd_over_prior_sd`` (near 1: the observations do not identify the name), ``_r_hat`` and
        ``_ess`` (sampled), and the rest."""
        rec = {
            "names": list(self.names),
            "interval": {"quantiles": list(INTERVAL), "kind": "equal-tailed"},
            "observations": self.reach or self.observations.records(),
            "likelihood": self.likelihood,
            "diagnostics": self.diagnostics,
            "problems": list(self.problems),
        }
        for n in self.names:
            rec.update(
                {
                    f"{n}_median": self.median[n],
                    f"{n}_ci90": self.ci90[n],
                    f"{n}_mean": self.mean[n],
                    f"{n}_sd": self.sd[n],
                    f"{n}_sd_over_prior_sd": self.sd[n] / self.prior_sd[n],
                }
            )
            if self.draws is not None:
                rec.update({f"{n}_r_hat": self.diagnostics["r_hat"][n], f"{n}_ess": self.diagnostics["ess"][n]})
        if self.grid is not None:
            rec.update(grid=self.grid, density=self.density)
        return rec


def from_draws(names, draws: Draws, prior_sds, observations, likelihood, *, warmup: int, problems=(), reach=()):
    """The :class:`Posterior` of the sampler's ``draws`` over ``names``: per name the median, the
    :data:`INTERVAL` quantiles, mean and sd (``ddof = 1``) of all chains' draws together;
    ``problems`` (beyond the sampler's own) appended to the draws' sentences."""
    names = tuple(names)
    flat = draws.samples.reshape(-1, len(names))
    col = {n: flat[:, i] for i, n in enumerate(names)}
    diagnostics = {
        "sampler": draws.sampler,
        "chains": int(draws.samples.shape[0]),
        "warmup": int(warmup),
        "draws_per_chain": int(draws.samples.shape[1]),
        "acceptance": draws.acceptance,
        "divergences": draws.divergences,
        "r_hat": dict(zip(names, map(float, draws.r_hat))),
        "ess": dict(zip(names, map(float, draws.ess))),
        "mixed": mixed(draws.r_hat),
        "r_hat_limit": R_HAT_LIMIT,
    }
    return Posterior(
        names,
        {n: float(np.median(c)) for n, c in col.items()},
        {n: [float(np.quantile(c, INTERVAL[0])), float(np.quantile(c, INTERVAL[1]))] for n, c in col.items()},
        {n: float(m) for n, m in zip(names, flat.mean(axis=0))},
        {n: float(np.std(c, ddof=1)) for n, c in col.items()},
        dict(zip(names, map(float, prior_sds))),
        observations,
        likelihood,
        diagnostics,
        [*draws.problems(names), *problems],
        list(reach),
        samples=flat,
        draws=draws,
    )
