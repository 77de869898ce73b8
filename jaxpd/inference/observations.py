"""What an observation of ``g`` given to calibration or the posterior may be, checked before any
simulation: its standard error, the tissues it averages, distinct death fractions, the joint
design's size, and (once the model is simulated) whether the model can reach it at all."""

from __future__ import annotations

import numpy as np

from ..checks import ParameterError, is_integer
from ..studies.design import INPUTS, PARAM_RANGES

__all__ = ["REACH_MARGIN", "MIN_DESIGN", "check_observed_se", "check_observed", "check_posterior_args", "joint_design"]

REACH_MARGIN = 3.0
"""An observation is refused when it lies further than this many likelihood standard deviations
(at the nearest end) outside the range of the simulated seed means at its ``d``."""


def check_observed_se(observed_se, n_obs):
    """``observed_se``: ``None`` (no measurement error) or one positive finite number, or one per
    observation; returned as an array of variances (zeros for ``None``)."""
    if observed_se is None:
        return np.zeros(n_obs)
    se = np.atleast_1d(np.asarray(observed_se, float))
    if se.size == 1:
        se = np.full(n_obs, se[0])
    if se.size != n_obs:
        raise ParameterError(f"observed-se: give one value or one per observation ({n_obs}), got {se.size}")
    if not np.all(np.isfinite(se)) or np.any(se <= 0):
        raise ParameterError(f"observed-se must be positive finite numbers (a standard error), got {se.tolist()}")
    return se**2


def _check_observed_n(observed_n):
    if not is_integer(observed_n) or observed_n < 1:
        raise ParameterError(
            f"observed-n (tissues the observation averages) must be an integer >= 1, got {observed_n!r}"
        )
    return int(observed_n)


def check_observed(observed, d, seed_means_at_d, sd_total):
    """Refuse an observation the model cannot reach: further than :data:`REACH_MARGIN` × its
    likelihood standard deviation ``sd_total`` outside the range of the simulated seed means
    ``seed_means_at_d`` (per observation) at its ``d``."""
    for y, dd, m, s in zip(observed, d, seed_means_at_d, sd_total):
        lo, hi = float(np.min(m)), float(np.max(m))
        margin = REACH_MARGIN * float(s)
        if not (lo - margin <= y <= hi + margin):
            raise ParameterError(
                f"observed g = {y:.4f} at d = {dd:.3f} is outside what the model reaches: the simulated seed means "
                f"span [{lo:.4f}, {hi:.4f}] (margin {margin:.4f} = {REACH_MARGIN:g} likelihood sd)"
            )


def _check_distinct(d):
    d = np.atleast_1d(np.asarray(d, float))
    if len(np.unique(d)) != len(d):
        raise ParameterError(
            "d: the posterior takes one observation per death fraction (a curve g(d) of one set "
            f"of tissues); got repeated values {d.tolist()}"
        )
    return d


def _columns(model_d, d):
    d = _check_distinct(d)
    cols = [int(np.argmin(np.abs(model_d - x))) for x in d]
    if np.max(np.abs(model_d[cols] - d)) > 1e-9:
        raise ParameterError(f"d = {d.tolist()} must be among the simulated death fractions {model_d.tolist()}")
    return np.asarray(cols)


def joint_design(n: int, seed: int = 0) -> np.ndarray:
    """``n`` points ``(δ, α, β)`` of a scrambled Sobol sequence on Table 1's box (C, 3)."""
    from scipy.stats import qmc

    u = qmc.Sobol(3, scramble=True, seed=seed).random(n)
    lo, hi = (np.array([PARAM_RANGES[k][i] for k in INPUTS]) for i in (0, 1))
    return lo + u * (hi - lo)


MIN_DESIGN = 16


def check_posterior_args(observed, d, observed_se, observed_n, joint, design, method="surrogate"):
    """Every argument of a posterior that can be checked before any simulation."""
    if method != "surrogate":
        raise ParameterError(f"posterior: needs method 'surrogate', got {method!r}")
    check_observed_se(observed_se, len(np.atleast_1d(observed)))
    _check_observed_n(observed_n)
    _check_distinct(d)
    if joint and (not is_integer(design) or design < MIN_DESIGN):
        raise ParameterError(
            f"design (simulated points of the joint model) must be an integer >= {MIN_DESIGN}, got {design!r}"
        )
