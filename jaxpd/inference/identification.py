"""Whether the observations inform each name of a sampled posterior, said plainly: the rule, its
thresholds and the sentence that goes with a name they do not inform."""

from __future__ import annotations

import numpy as np

__all__ = ["NOT_IDENTIFIED", "NOISE_DOMINATES", "identification"]

NOT_IDENTIFIED = 0.9
"""A name is not identified by the observations when its posterior sd is above this fraction of
its prior sd: the data narrowed it by less than 10%. (A uniform prior's sd is 0.29 of its range;
a flat posterior reproduces it, and with a few thousand draws the ratio's own Monte Carlo error
is a few per cent, so 0.9 is not reached by sampling noise alone.)"""

NOISE_DOMINATES = 3.0
"""The reason given: when the model's seed spread of an observation (of the mean of its ``n``
tissues, at the posterior median) is above this multiple of the observation's standard error,
the tissue-to-tissue scatter, not the measurement, limits what it says: more tissues, or a mean
of many, inform the names where a more precise measurement does not."""


def _noise_ratio(post, spread):
    """Per observation: the seed spread of the mean of ``n`` tissues over the observation's se
    (``inf`` where it has none, NaN where the spread is 0)."""
    s = np.asarray(spread, float) / np.sqrt(post.observations.n)
    se = np.sqrt(np.asarray(post.observations.variances, float))
    with np.errstate(divide="ignore", invalid="ignore"):
        return s, np.where(se > 0, s / np.where(se > 0, se, 1.0), np.inf)


def _sentence(name, ratio, s, noise, post):
    """The sentence for a name that is not identified, with the likeliest reason."""
    verdict = f"{name} is not identified by these observations (posterior sd / prior sd {ratio:.2f} > {NOT_IDENTIFIED})"
    finite = np.where(np.isfinite(noise), noise, -np.inf)
    i = int(np.argmax(finite)) if len(finite) else 0
    if len(finite) and finite[i] > NOISE_DOMINATES:
        o, d = post.observations.keys()[i]
        at = "" if d is None else f" at d = {d:g}"
        se = float(np.sqrt(post.observations.variances[i]))
        return (
            f"the model's seed spread {s[i]:.2g} is {finite[i]:.0f}x the observation's se {se:.2g} ({o}{at}): "
            f"{verdict}; observe more tissues (observed-n) or a mean"
        )
    return f"{verdict}: the observed outputs vary little with {name} against their noise; observe another output or d"


def identification(post, spread):
    """The rule applied to the :class:`jaxpd.inference.result.Posterior` ``post`` with the
    emulated seed spread ``spread`` of each observation at the posterior median: a record (the
    thresholds, per name its ratio and verdict, per observation the noise ratio) and one
    sentence per name not identified."""
    s, noise = _noise_ratio(post, spread)
    ratios = {n: post.sd[n] / post.prior_sd[n] for n in post.names}
    sentences = [_sentence(n, r, s, noise, post) for n, r in ratios.items() if r > NOT_IDENTIFIED]
    record = {
        "rule": "not identified where posterior sd / prior sd > not_identified; the reason is the tissues' "
        "scatter where seed spread / sqrt(n) / se > noise_dominates",
        "not_identified": NOT_IDENTIFIED,
        "noise_dominates": NOISE_DOMINATES,
        "names": {
            n: {"sd_over_prior_sd": float(r), "identified": bool(r <= NOT_IDENTIFIED)} for n, r in ratios.items()
        },
        "seed_spread": s.tolist(),
        "seed_spread_over_se": [float(x) if np.isfinite(x) else None for x in noise],
    }
    return record, sentences
