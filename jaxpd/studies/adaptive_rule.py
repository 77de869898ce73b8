"""The adaptive Sobol study's analysis and rule (:mod:`jaxpd.studies.adaptive`): both methods'
indices with the variance terms behind their half-widths, the half-widths those terms predict
for another design, and the doubling (``N`` or ``R``) they favour.

**First-order estimator.** Both methods take ``S1`` from :func:`jaxpd.studies.sobol.first_order_combined`:
per index, the minimum-variance mix of SALib's (Saltelli et al. 2010) and Janon et al.'s (2014)
estimator over the same simulations. On the 91-cell scene ``S_α ≈ 0.86``, where SALib's estimator
is least precise (its error does not vanish as ``S → 1``) and Janon's most: at ``N = 2048, R = 4``
Method 1's ``S_α`` half-width is ±0.012 against SALib's ±0.055, the ``N = 4096`` SALib would need
for ±0.05 made unnecessary. The small indices keep SALib's (weight ≈ 1). Totals stay SALib's
(Jansen). ``jaxpd sobol`` without a target keeps SALib's estimators, the paper's.

**Where the next doubling goes (N or R).** Both double the simulations, so the rule picks the
one predicted to shrink the worst ``half-width / H`` more. The prediction comes from variance
terms measured at the current design for every index ``j`` (``z`` the normal and ``t_{R-1}``
the Student quantile of the interval):

* ``u_j = N · mean_r (c_rj / z)²``: one seed's sampling variance × ``N``, from the bootstrap
  half-widths ``c_rj`` of each seed's own analysis (``sobol.analyze_method2``'s ``*_boot_seeds``);
* ``m_j = N · (h1_j / z)²``: Method 1's sampling variance × ``N`` (``h1_j`` its bootstrap
  half-width), the sampling variance of the seed mean ``ḡ_R``.

Every seed runs the same design, so one seed's sampling error splits into a part ``a/N``
common to all seeds (the design's own error) and a part ``b/N`` that differs between seeds:
``u = a + b`` and, averaged over ``R`` seeds, ``m = a + b/R``; hence ``b = (u − m) R / (R − 1)``
and ``a = m − b/R`` (both clamped at 0). **Method 1** analyses ``ḡ_R``:
**h1(N, R) = z √((a + b/R) / N)**: doubling ``N`` halves the variance, doubling ``R`` only its
``b`` part. **Method 2** averages ``R`` per-seed indices ``S_r``, whose spread is the seed's own
``s²`` (the interaction with ω) plus the seed-specific sampling part: ``var_r(S_r) = s² + b/N``,
so ``s² = max(var_r − b/N, 0)`` and **h2(N, R) = t_{R−1} √((s² + b/N) / R)**: doubling ``R``
halves all of it (and lowers ``t``), doubling ``N`` only the ``b/N`` part. (The common part
``a/N`` is in neither: Method 2's t-interval over seeds cannot see an error every seed shares;
Method 1's bootstrap carries it.) So the rule sends effort to ``N`` while Method 1 (or Method 2's
sampling part) limits, and to ``R`` once the seeds' own spread does: the measured terms decide,
not a fixed split. :func:`plan` walks the same rule on the measured terms to predict the cost
of a tighter target.

**Several outputs.** A design with several outputs (:mod:`jaxpd.studies.outputs`) has indices
and terms per output; the target covers every output that varies over the design, so the rule
takes the worst ratio over all of them (:func:`analyse_outputs`; :func:`choose` and :func:`plan`
take ``{output: terms}``). An output that does not vary is reported as constant, not targeted.
"""

from __future__ import annotations

import math

import numpy as np

from .design import NAMES, D
from .sobol import analyze_method1, analyze_method2

__all__ = [
    "TARGETS",
    "BOOTSTRAP",
    "KEYS",
    "design_cost",
    "analyse",
    "analyse_outputs",
    "predict",
    "worst_index",
    "worst_ratio",
    "choose",
    "plan",
]

TARGETS = ("method1.S1", "method1.ST", "method2.S1", "method2.ST")
"""The index families a target may cover: method × ``S1`` (first order) or ``ST`` (total)."""
BOOTSTRAP = 200  # bootstrap resamples per analysis (SALib's and the combined first-order estimator's)
KEYS = ("S1", "ST")


def design_cost(N: int, R: int, D: int = D) -> int:
    """Simulations of the design ``(N, R)`` of ``D`` sampled columns: ``C R = (D + 2) N R``
    (``6 N R`` for Table 1's four)."""
    return (int(D) + 2) * int(N) * int(R)


def _quantiles(R: int, conf_level: float) -> tuple[float, float]:
    from scipy import stats

    return float(stats.norm.ppf(0.5 + conf_level / 2)), float(stats.t.ppf(0.5 + conf_level / 2, max(R - 1, 1)))


def analyse(g, conf_level: float = 0.95, problem: dict | None = None) -> dict:
    """Both methods on one output ``g`` ``(R, N (D + 2))`` (first-order indices by the combined
    estimator, module docstring) and the variance terms of the module docstring:
    ``{"indices", "half_widths": {method: {key: {name}}}, "terms": {key: {"u", "m", "s2", "a", "b":
    {name}}}, "N", "R"}``. ``problem``: the design's SALib problem
    (:meth:`jaxpd.studies.design.Design.problem`; ``None``: Table 1's). Raises ``ValueError``
    where an analysis is undefined."""
    g = np.asarray(g, dtype=float)
    names = NAMES if problem is None else tuple(problem["names"])
    m1 = analyze_method1(g, conf_level, num_resamples=BOOTSTRAP, first_order="combined", problem=problem)
    m2 = analyze_method2(g, conf_level, num_resamples=BOOTSTRAP, first_order="combined", problem=problem)
    N, R = g.shape[1] // (len(names) + 2), m2["n_seeds_used"]
    z = _quantiles(R, conf_level)[0]
    terms = {key: {k: {} for k in ("u", "m", "s2", "a", "b")} for key in KEYS}
    for key in KEYS:
        for n in names:
            u = N * float(np.mean((np.asarray(m2[key + "_boot_seeds"][n]) / z) ** 2))
            m = N * (m1[key + "_conf"][n] / z) ** 2
            b = max(u - m, 0.0) * R / (R - 1) if R > 1 else 0.0
            s2 = max(m2[key + "_std"][n] ** 2 - b / N, 0.0)
            for k, v in (("u", u), ("m", m), ("s2", s2), ("a", max(m - b / R, 0.0)), ("b", b)):
                terms[key][k][n] = float(v)
    return {
        "N": N,
        "R": R,
        "indices": {"method1": {k: m1[k] for k in KEYS}, "method2": {k: m2[k] for k in KEYS}},
        "half_widths": {"method1": {k: m1[k + "_conf"] for k in KEYS}, "method2": {k: m2[k + "_conf"] for k in KEYS}},
        "terms": terms,
    }


def _constant(y) -> dict:
    from .outputs import constant_record

    return constant_record(y, "not targeted, no indices")


def analyse_outputs(
    values: dict, H: float, targets=TARGETS, conf_level: float = 0.95, problem: dict | None = None
) -> tuple[dict, float, str | None, str | None]:
    """:func:`analyse` of every output ``{name: (R, C)}``: ``(entries, ratio, index, undefined)``.
    ``entries[name]`` holds ``indices``, ``half_widths``, ``terms``, the output's own
    ``worst_ratio``/``worst_index`` and ``undefined`` (``None``, or why its analysis is undefined),
    or, for an output that does not vary (:func:`jaxpd.studies.outputs.is_constant`), its
    ``constant`` value and ``spread``: such an output is not targeted. ``ratio`` and ``index``
    are the worst over the targeted outputs (``inf`` and ``None`` where an analysis is undefined,
    ``0`` and ``None`` where no output varies); with several outputs an index and a reason carry
    the output's name in front (``"J.method1.S1.alpha"``, ``"J: …"``)."""
    from .outputs import is_constant

    several = len(values) > 1
    entries, found, undefined = {}, [], []
    for name, y in values.items():
        if is_constant(y):
            entries[name] = _constant(np.asarray(y, float))
            continue
        try:
            res = analyse(y, conf_level, problem)
        except ValueError as exc:
            entries[name] = {
                "indices": None,
                "half_widths": None,
                "terms": None,
                "worst_ratio": math.inf,
                "worst_index": None,
                "undefined": str(exc),
            }
            undefined.append(f"{name}: {exc}" if several else str(exc))
            continue
        ratio, index = worst_index(res["half_widths"], H, targets)
        index = f"{name}.{index}" if several else index
        entries[name] = {
            "indices": res["indices"],
            "half_widths": res["half_widths"],
            "terms": res["terms"],
            "worst_ratio": ratio,
            "worst_index": index,
            "undefined": None,
        }
        found.append((ratio, index))
    if undefined:
        return entries, math.inf, None, "; ".join(undefined)
    ratio, index = max(found, key=lambda f: f[0], default=(0.0, None))
    return entries, ratio, index, None


def _per_output(terms: dict) -> dict:
    """``{output: terms}``, from one output's terms (keys ``S1``, ``ST``) or several outputs'."""
    return {None: terms} if set(terms) == set(KEYS) else dict(terms)


def predict(terms: dict, N: int, R: int, conf_level: float = 0.95) -> dict:
    """Half-widths ``{method: {key: {name}}}`` one output's terms predict for the design ``(N, R)``
    (the names are the terms' own: any design's columns)."""
    z, t = _quantiles(R, conf_level)
    out = {"method1": {}, "method2": {}}
    for key in KEYS:
        T = terms[key]
        out["method1"][key] = {n: z * math.sqrt((T["a"][n] + T["b"][n] / R) / N) for n in T["a"]}
        out["method2"][key] = {n: t * math.sqrt((T["s2"][n] + T["b"][n] / N) / R) for n in T["a"]}
    return out


def worst_index(half_widths: dict, H: float, targets=TARGETS) -> tuple[float, str]:
    """The largest ``half-width / H`` over the targeted indices of one output (``inf`` where one
    is undefined) and which index it is (``"method1.S1.alpha"``)."""
    ratios = {}
    for target in targets:
        method, key = target.split(".")
        for n, hw in half_widths[method][key].items():
            r = hw / H
            ratios[f"{target}.{n}"] = r if np.isfinite(r) else math.inf
    label = max(ratios, key=ratios.get)
    return ratios[label], label


def worst_ratio(half_widths: dict, H: float, targets=TARGETS) -> float:
    """:func:`worst_index`'s ratio alone."""
    return worst_index(half_widths, H, targets)[0]


def _predicted_ratio(terms: dict, N: int, R: int, H: float, targets, conf_level: float) -> float:
    """The worst ratio the terms (one output's or ``{output: terms}``) predict for ``(N, R)``."""
    return max(
        (worst_ratio(predict(t, N, R, conf_level), H, targets) for t in _per_output(terms).values()), default=0.0
    )


def choose(terms: dict, N: int, R: int, H: float, targets=TARGETS, conf_level: float = 0.95) -> str:
    """``"N"`` or ``"R"``: the doubling predicted to leave the smaller worst ratio (``N`` on a tie).
    ``terms``: one output's, or ``{output: terms}`` of every targeted output (the worst over them)."""
    by_N = _predicted_ratio(terms, 2 * N, R, H, targets, conf_level)
    by_R = _predicted_ratio(terms, N, 2 * R, H, targets, conf_level)
    return "N" if by_N <= by_R else "R"


def plan(
    terms: dict, N: int, R: int, H: float, targets=TARGETS, budget: float = 1e9, conf_level: float = 0.95, D: int = D
) -> list[dict]:
    """The designs the rule would visit from ``(N, R)`` if the terms held (one output's, or
    ``{output: terms}``, as for :func:`choose`; ``D`` sampled columns): ``[{"N", "R",
    "simulations", "worst_ratio"}]`` up to the first predicted to meet ``H`` (or the budget)."""
    path = []
    while True:
        ratio = _predicted_ratio(terms, N, R, H, targets, conf_level)
        path.append({"N": N, "R": R, "simulations": design_cost(N, R, D), "worst_ratio": ratio})
        if ratio <= 1 or 2 * design_cost(N, R, D) > budget or not np.isfinite(ratio):
            return path
        if choose(terms, N, R, H, targets, conf_level) == "N":
            N *= 2
        else:
            R *= 2
