"""What was observed, as every posterior and calibration takes it: :class:`Observations`, keyed by
``(output, d)`` (the output of :data:`jaxpd.studies.outputs.OUTPUTS` and the death fraction it
was observed at), so a curve ``g(d)`` and several outputs at one ``d`` are the same thing. Each
value may carry a measurement's standard error, and all of them average ``n`` tissues.

Checked before any simulation (:class:`jaxpd.checks.ParameterError` naming the argument), and,
once the model is simulated, refused when the model cannot reach them (:func:`reach`)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..checks import ParameterError, is_integer
from ..studies.design import INPUTS, PARAM_RANGES
from ..studies.outputs import OUTPUTS

__all__ = ["Observations", "g_curve", "check_observations", "reach", "check_posterior_args", "joint_design"]

_REACH_MARGIN = 3.0
"""An observation is refused when it lies further than this many likelihood standard deviations
(at the nearest end) outside the range of the simulated seed means at its ``(output, d)``."""

_MIN_DESIGN = 16
"""The fewest simulated points of the joint (δ, α, β) model."""


class Observations(NamedTuple):
    """``m`` observations, the ``i``-th of output ``outputs[i]`` at death fraction ``d[i]`` (NaN:
    at the design's fixed values) with value ``values[i]`` and measurement variance
    ``variances[i]`` (0: no error beyond the tissues'); each is the mean of ``n`` tissues. No key
    ``(output, d)`` twice."""

    outputs: tuple
    d: np.ndarray
    values: np.ndarray
    variances: np.ndarray
    n: int = 1

    def keys(self) -> list:
        """``(output, d)`` per observation (``d`` ``None`` where NaN: the design's own)."""
        return [(o, None if np.isnan(x) else float(x)) for o, x in zip(self.outputs, self.d)]

    def records(self) -> list:
        """One JSON-ready record per observation: output, d (``None``: the design's), value, se."""
        return [
            {"output": o, "d": x, "observed": float(y), "se": float(np.sqrt(v))}
            for (o, x), y, v in zip(self.keys(), self.values, self.variances)
        ]


def _check_observed_se(observed_se, n_obs):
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


def _check_distinct(d):
    d = np.atleast_1d(np.asarray(d, float))
    if len(np.unique(d)) != len(d):
        raise ParameterError(
            "d: the posterior takes one observation per death fraction (a curve g(d) of one set "
            f"of tissues); got repeated values {d.tolist()}"
        )
    return d


def g_curve(observed, d, observed_se=None, observed_n: int = 1) -> Observations:
    """The observations of ``g`` at distinct death fractions ``d`` (a curve ``g(d)``, or one value),
    with standard error ``observed_se`` (one, or one per value; ``None``: none) of ``observed_n``
    tissues averaged."""
    observed = np.atleast_1d(np.asarray(observed, float))
    variances = _check_observed_se(observed_se, len(observed))
    n = _check_observed_n(observed_n)
    d = _check_distinct(d)
    return Observations(("g",) * len(observed), d, observed, variances, n)


def _number(value) -> bool:
    return not isinstance(value, bool) and isinstance(value, (int, float, np.number)) and bool(np.isfinite(value))


def _key(key):
    """``output`` or ``(output, d)`` → ``(output, d or NaN)``."""
    if isinstance(key, (list, tuple)) and len(key) == 2:
        name, d = key
        if not _number(d) or not 0.0 <= d <= 1.0:
            raise ParameterError(f"observations: the d of {name} must be a number in [0, 1], got {d!r}")
        return name, float(d)
    return key, float("nan")


def _entry(obs):
    """One entry ``(key, value[, se])`` → ``(output, d, value, variance)``."""
    if isinstance(obs, (str, bytes)) or not isinstance(obs, (list, tuple)) or len(obs) not in (2, 3):
        raise ParameterError(f"observations: each entry must be (output, value) or (output, value, se), got {obs!r}")
    key, value, se = (*obs, None)[:3]
    name, d = _key(key)
    if not isinstance(name, str) or name not in OUTPUTS:
        raise ParameterError(f"observations: unknown output {name!r}; the outputs are {', '.join(OUTPUTS)}")
    if not _number(value):
        raise ParameterError(f"observations: the value of {name} must be a finite number, got {value!r}")
    if se is not None and not (_number(se) and se > 0):
        raise ParameterError(
            f"observations: the standard error of {name} must be a positive finite number "
            f"(or left out: no measurement error), got {se!r}"
        )
    return name, d, float(value), 0.0 if se is None else float(se) ** 2


def check_observations(observations, observed_n: int = 1) -> Observations:
    """``observations``: an :class:`Observations`, or a non-empty list of ``(key, value)`` or
    ``(key, value, se)``, ``key`` an output of :data:`jaxpd.studies.outputs.OUTPUTS` (at the
    design's fixed values) or ``(output, d)``, each key once, ``value`` finite, ``se`` (the
    measurement's standard error) ``None`` or positive finite; each the mean of ``observed_n``
    tissues."""
    if isinstance(observations, Observations):
        return observations
    if isinstance(observations, (str, bytes, dict)) or not isinstance(observations, (list, tuple)) or not observations:
        raise ParameterError(
            f"observations must be a non-empty list of (output, value) or (output, value, se), got {observations!r}"
        )
    rows, seen = [], set()
    for obs in observations:
        name, d, value, variance = _entry(obs)
        key = (name, None if np.isnan(d) else d)
        if key in seen:
            at = "" if key[1] is None else f" at d = {d:g}"
            raise ParameterError(
                f"observations: {name} is observed twice{at}; give each (output, d) once (the mean of "
                "repeated measurements, with its standard error, or observed_n tissues)"
            )
        seen.add(key)
        rows.append((name, d, value, variance))
    names, d, values, variances = zip(*rows)
    return Observations(
        tuple(names), np.asarray(d), np.asarray(values), np.asarray(variances), _check_observed_n(observed_n)
    )


def reach(observations: Observations, simulated, sd_total) -> list:
    """Whether the model can reach each observation: per observation, the range of the simulated
    seed means ``simulated[i]`` at its ``(output, d)``, the likelihood sd ``sd_total[i]`` at its
    widest and whether the value lies within :data:`_REACH_MARGIN` of them of that range. One
    record each; refused (:class:`jaxpd.checks.ParameterError`) when one is out of reach."""
    records = []
    for (o, d), y, v, m, s in zip(
        observations.keys(), observations.values, observations.variances, simulated, sd_total
    ):
        lo, hi = float(np.min(m)), float(np.max(m))
        margin = _REACH_MARGIN * float(s)
        records.append(
            {
                "output": o,
                "d": d,
                "observed": float(y),
                "se": float(np.sqrt(v)),
                "simulated_range": [lo, hi],
                "likelihood_sd": float(s),
                "margin": margin,
                "reachable": bool(lo - margin <= y <= hi + margin),
            }
        )
    for r in records:
        if not r["reachable"]:
            at = "" if r["d"] is None else f" at d = {r['d']:.3f}"
            raise ParameterError(
                f"observed {r['output']} = {r['observed']:.4g}{at} is outside what the model reaches: the simulated "
                f"seed means span [{r['simulated_range'][0]:.4g}, {r['simulated_range'][1]:.4g}] (margin "
                f"{r['margin']:.4g} = {_REACH_MARGIN:g} likelihood sd)"
            )
    return records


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


def check_posterior_args(observed, d, observed_se, observed_n, joint, design, method="surrogate"):
    """Every argument of a posterior that can be checked before any simulation."""
    if method != "surrogate":
        raise ParameterError(f"posterior: needs method 'surrogate', got {method!r}")
    g_curve(observed, d, observed_se, observed_n)
    if joint and (not is_integer(design) or design < _MIN_DESIGN):
        raise ParameterError(
            f"design (simulated points of the joint model) must be an integer >= {_MIN_DESIGN}, got {design!r}"
        )
